//! Application-owned render targets (shaders/target_blit.glsl): the
//! embedding API's way to put a frame into an image the renderer did not
//! create — a host's offscreen image or a swapchain image.
//!
//! The target is imported into the frame graph with the state the host
//! says it is in and the state it wants it left in, so the graph derives
//! the transitions in and out (there are no barriers outside the graph).
//! One full-screen pass copies the display image into it: a texel-exact
//! copy when the sizes match, a bilinear scale otherwise, with the sRGB
//! transfer function applied in the shader for UNORM targets. A pass rather
//! than `vkCmdBlitImage` because a blit converts an sRGB source into a UNORM
//! target as linear values (too dark) and needs blit support of the format.

use crate::frame_inputs::FrameInputs;
use crate::pipelines::{binding, PipelineSet, ShaderVariant};
use crate::scene::Camera;
use crate::{CaptureTarget, PassesError, RenderSettings, Renderer};
use penumbra_device::ash::vk;
use penumbra_device::pipeline::GraphicsDesc;
use penumbra_device::{DescriptorWriter, Gpu, PipelineLayout};
use penumbra_frame::execute::{Submission, SubmitSync};
use penumbra_frame::{Access, Graph, Handle, Image, ImageDesc, ImportedImage, ResourceState};
use std::sync::Arc;

/// An image owned by the application that a frame is rendered into.
///
/// The image must be a single-sample 2D colour image with at least one mip
/// and layer (mip 0, layer 0 is written), created with
/// `VK_IMAGE_USAGE_COLOR_ATTACHMENT_BIT` plus the usage its final state
/// needs (`SAMPLED` for `FragmentShaderSampled`, `TRANSFER_SRC` for
/// `TransferSrc`, none for `Present`), in a format that supports colour
/// attachments with optimal tiling, on the renderer's device. It must not
/// be in use by other work while the frame runs unless that work is ordered
/// with the frame through [`penumbra_frame::execute::SubmitSync`] semaphores.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ExternalTarget {
    /// The image.
    pub image: vk::Image,
    /// Its format (sRGB, UNORM or float colour formats).
    pub format: vk::Format,
    /// Its size; the frame is scaled to it when it differs from the
    /// settings' size.
    pub extent: vk::Extent2D,
    /// The state the image is in when the frame starts (`Undefined` when
    /// its contents do not matter; [`ResourceState::swapchain_acquired`] for
    /// a swapchain image).
    pub initial: ResourceState,
    /// The state the frame leaves it in, e.g. `Access::FragmentShaderSampled`
    /// for a host that samples it, `Access::TransferSrc` to copy it,
    /// `Access::Present` for a swapchain image.
    pub final_state: ResourceState,
}

impl ExternalTarget {
    /// A target whose old contents are discarded and that is left ready for
    /// sampling in fragment shaders.
    pub fn new(image: vk::Image, format: vk::Format, extent: vk::Extent2D) -> Self {
        Self {
            image,
            format,
            extent,
            initial: ResourceState::Undefined,
            final_state: ResourceState::Access(Access::FragmentShaderSampled),
        }
    }

    /// A swapchain image just acquired, left ready to present.
    pub fn swapchain(image: vk::Image, format: vk::Format, extent: vk::Extent2D) -> Self {
        Self {
            image,
            format,
            extent,
            initial: ResourceState::swapchain_acquired(),
            final_state: ResourceState::Access(Access::Present),
        }
    }

    /// The same target with another final state.
    pub fn with_final_state(self, final_state: ResourceState) -> Self {
        Self {
            final_state,
            ..self
        }
    }

    /// The same target with another initial state.
    pub fn with_initial_state(self, initial: ResourceState) -> Self {
        Self { initial, ..self }
    }
}

/// Whether the shader must apply the sRGB transfer function itself: UNORM
/// targets store what the shader writes, sRGB ones encode in hardware and
/// float ones keep linear values.
pub fn encodes_srgb(format: vk::Format) -> bool {
    format!("{format:?}").contains("UNORM")
}

/// The copy variant for a target format.
pub fn variant(format: vk::Format) -> ShaderVariant {
    let raw = format.as_raw().to_string();
    let encode = if encodes_srgb(format) { "1" } else { "0" };
    ShaderVariant::new(
        "target_blit.glsl",
        &[("ENCODE_SRGB", encode), ("TARGET_FORMAT", &raw)],
    )
}

/// The layout: the display image and a 4-byte push constant.
pub fn layout(gpu: &Gpu) -> Result<Arc<PipelineLayout>, PassesError> {
    let bindings = [binding(
        0,
        vk::DescriptorType::COMBINED_IMAGE_SAMPLER,
        vk::ShaderStageFlags::FRAGMENT,
    )];
    Ok(Arc::new(PipelineLayout::new(
        gpu,
        "target_blit.layout",
        &[&bindings],
        4,
    )?))
}

/// Checks the target and builds its pipeline unless it exists.
pub fn ensure_pipeline(
    set: &mut PipelineSet,
    gpu: &Gpu,
    target: &ExternalTarget,
) -> Result<(), PassesError> {
    let bad = |reason: String| {
        Err(PassesError::InvalidSetting {
            name: "target".into(),
            reason,
        })
    };
    if target.image == vk::Image::null() {
        return bad("the target image is VK_NULL_HANDLE".into());
    }
    let vk::Extent2D { width, height } = target.extent;
    let max = gpu.info().limits.max_image_dimension_2d;
    if width == 0 || height == 0 || width > max || height > max {
        return bad(format!("extent {width}x{height} is empty or above {max}"));
    }
    // SAFETY: the instance and physical device are `gpu`'s, alive while it is; the call only
    // queries.
    let props = unsafe {
        gpu.instance()
            .get_physical_device_format_properties(gpu.physical_device(), target.format)
    };
    if !props
        .optimal_tiling_features
        .contains(vk::FormatFeatureFlags::COLOR_ATTACHMENT)
    {
        return bad(format!(
            "format {:?} cannot be a colour attachment on {}",
            target.format,
            gpu.info().name
        ));
    }
    let variant = variant(target.format);
    if set.get(&variant).is_ok() {
        return Ok(());
    }
    let layout = layout(gpu)?;
    let format = target.format;
    set.add_graphics(variant, &layout, |vs, fs| {
        GraphicsDesc::fullscreen(vs, fs, format)
    })
}

/// Imports `target` and adds the pass that copies `display` into it.
/// Returns the target's handle after the write (kept by the graph: its
/// final state makes the write escape the frame).
pub fn write_target<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    display: Handle<Image>,
    target: &ExternalTarget,
    pipelines: &'a PipelineSet,
) -> Handle<Image> {
    let vk::Extent2D { width, height } = target.extent;
    let imported = g.import_image(
        "target",
        ImageDesc::d2(target.format, width, height),
        ImportedImage {
            raw: target.image,
            initial: target.initial,
            final_state: Some(target.final_state),
        },
    );
    let mut pass = g.add_pass("target.blit");
    let written = pass.write(imported, Access::ColorAttachmentWrite);
    pass.read(display, Access::FragmentShaderSampled);
    let arena = frame.arena;
    let sampler = frame.samplers.linear.raw();
    let scaled = u32::from(frame.size != (width, height));
    let variant = variant(target.format);
    pass.record(move |ctx| {
        let d = ctx.device;
        let cmd = ctx.cmd;
        let pipeline = pipelines.get(&variant)?;
        let set = arena
            .borrow_mut()
            .allocate(pipeline.layout().set_layouts()[0])?;
        DescriptorWriter::new()
            .sampled(
                0,
                ctx.image_view(display, None)?,
                sampler,
                ctx.layout(display)?,
            )
            .write(d, set);
        let view = ctx.image_view(written, Some(penumbra_frame::SubresourceRange::layer(0)))?;
        crate::gbuffer::draw_fullscreen(
            d,
            cmd,
            view,
            (width, height),
            pipeline,
            set,
            &scaled.to_le_bytes(),
        );
        Ok(())
    });
    written
}

impl Renderer {
    /// Renders one frame into an application-owned image: the display image
    /// (or the debug view of `settings.debug_view`) is written into
    /// `target`, which is left in `target.final_state`. The frame graph
    /// imports the image and derives every transition; timings of the
    /// frame's passes appear in `renderer.executor().profile()` once the
    /// frame's slot is reused or after `renderer.finish()`.
    ///
    /// The returned [`Submission`]'s `timeline_value` is signalled on the
    /// context's timeline semaphore when the frame is done (wait with
    /// `renderer.executor().wait(submission)`).
    pub fn render_into(
        &mut self,
        camera: &Camera,
        settings: &RenderSettings,
        target: &ExternalTarget,
    ) -> Result<Submission, PassesError> {
        self.render_frame(camera, settings, &[], Some(target), &SubmitSync::default())
    }

    /// [`Self::render_into`] that also reads back `captures` (see
    /// [`Renderer::render`]) and whose submission waits on and signals the
    /// semaphores of `sync` — a swapchain's acquire and present semaphores,
    /// or the host's own.
    pub fn render_into_with(
        &mut self,
        camera: &Camera,
        settings: &RenderSettings,
        target: &ExternalTarget,
        captures: &[CaptureTarget],
        sync: &SubmitSync,
    ) -> Result<Submission, PassesError> {
        self.render_frame(camera, settings, captures, Some(target), sync)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_encoding_by_format() {
        assert!(encodes_srgb(vk::Format::B8G8R8A8_UNORM));
        assert!(encodes_srgb(vk::Format::A2B10G10R10_UNORM_PACK32));
        assert!(!encodes_srgb(vk::Format::B8G8R8A8_SRGB));
        assert!(!encodes_srgb(vk::Format::R16G16B16A16_SFLOAT));
        assert_ne!(
            variant(vk::Format::B8G8R8A8_SRGB),
            variant(vk::Format::R8G8B8A8_SRGB)
        );
    }
}
