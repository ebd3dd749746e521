//! Temporal accumulation of the shadow mask (issue 19,
//! shaders/shadow_temporal.glsl): with [`super::ShadowSettings::temporal`]
//! the resolve's rotated filter patterns (Poisson, jittered, adaptive, the
//! PCSS blocker search, the contact march's offsets) move every frame, and
//! each frame's mask is blended into a history kept across frames, so that
//! the rotations' grain averages out.
//!
//! The history is two sets of images at the screen's size, read and written
//! in turn ([`crate::history::PingPong`]): the accumulated visibility, a
//! layer per four lights like the mask but in RGBA16F (a weight of 1/16
//! must still move it), and the surface it belongs to. Each pixel follows
//! the camera's motion into the previous frame and keeps the history only
//! where the same surface was seen there; a clamp to this frame's 3x3
//! neighbourhood bounds what the test cannot see (a shadow moving over a
//! static floor). The history starts afresh when the size, the number of
//! lights or the shadow settings change, after [`ShadowHistory::invalidate`]
//! (the renderer's reset, a frame that does not accumulate, a failed
//! frame), and per pixel wherever the surface test fails.

use super::resolve::MASK_FORMAT;
use super::ShadowSettings;
use crate::frame_inputs::FrameInputs;
use crate::gbuffer::GBuffer;
use crate::history::{HistoryFrame, HistoryImage, PingPong};
use crate::pipelines::{compute_layout, PipelineSet, ShaderVariant};
use crate::PassesError;
use penumbra_device::ash::vk;
use penumbra_device::{DescriptorWriter, Gpu, Image, ImageInfo, PipelineLayout};
use penumbra_frame::{Access, Graph, Handle, ImageDesc};
use std::sync::Arc;

/// Most frames the running mean averages; beyond them each frame weighs
/// 1 / this, so the history keeps following slow changes.
pub const MAX_FRAMES: u32 = 16;

/// Format of the accumulated visibility.
const HISTORY_FORMAT: vk::Format = vk::Format::R16G16B16A16_SFLOAT;

/// The history's images, in this order.
const IMAGE_NAMES: [&str; 2] = ["visibility", "surface"];

/// Bytes of the pass's push constants (see the shader's `Push`).
const PUSH_BYTES: u32 = 20;

/// The temporal pass's shader.
pub fn variant() -> ShaderVariant {
    ShaderVariant::new("shadow_temporal.glsl", &[])
}

/// The pass's layout: uniforms, four sampled images, three storage images,
/// the motion vectors.
pub fn layout(gpu: &Gpu) -> Result<Arc<PipelineLayout>, PassesError> {
    let sampled = vk::DescriptorType::COMBINED_IMAGE_SAMPLER;
    let storage = vk::DescriptorType::STORAGE_IMAGE;
    compute_layout(
        gpu,
        "shadow_temporal.layout",
        &[
            vk::DescriptorType::UNIFORM_BUFFER,
            sampled,
            sampled,
            sampled,
            sampled,
            storage,
            storage,
            storage,
            sampled,
        ],
        PUSH_BYTES,
    )
}

/// What the history was accumulated with: a change starts it afresh.
#[derive(Debug, Clone, PartialEq)]
struct HistoryKey {
    size: (u32, u32),
    layers: u32,
    settings: ShadowSettings,
}

/// The accumulated shadow mask kept across frames.
#[derive(Default)]
pub struct ShadowHistory {
    images: PingPong,
    key: Option<HistoryKey>,
}

/// The history images of one frame, imported into its graph.
#[derive(Debug, Clone)]
pub struct TemporalFrame(HistoryFrame);

impl ShadowHistory {
    /// Makes the history `size` pixels with `layers` mask layers for
    /// `settings`, replacing images of another size (the old ones go to
    /// `retired`), and forgets it when anything changed. Call once per
    /// frame that accumulates, before [`Self::import`].
    pub fn ensure(
        &mut self,
        gpu: &Gpu,
        size: (u32, u32),
        layers: u32,
        settings: &ShadowSettings,
        retired: &mut Vec<Image>,
    ) -> Result<(), PassesError> {
        let key = HistoryKey {
            size,
            layers,
            settings: *settings,
        };
        let usage = vk::ImageUsageFlags::STORAGE | vk::ImageUsageFlags::SAMPLED;
        let visibility = ImageInfo {
            array_layers: layers,
            ..ImageInfo::d2(HISTORY_FORMAT, size.0, size.1, usage)
        };
        let surface = ImageInfo::d2(crate::ao::temporal::SURFACE_FORMAT, size.0, size.1, usage);
        let images = [
            HistoryImage {
                name: IMAGE_NAMES[0],
                info: visibility,
            },
            HistoryImage {
                name: IMAGE_NAMES[1],
                info: surface,
            },
        ];
        let same = self.key.as_ref() == Some(&key);
        self.images
            .ensure(gpu, "shadow.history", &images, same, retired)?;
        self.key = Some(key);
        Ok(())
    }

    /// The filter patterns' frame index for this frame (0 for the first
    /// frame of a history), to be put in the frame's uniforms.
    pub fn frame_index(&self) -> u32 {
        self.images.frame_index()
    }

    /// Imports this frame's history images; `None` before [`Self::ensure`].
    pub fn import(&mut self, g: &mut Graph<'_>) -> Option<TemporalFrame> {
        self.images
            .import(g, "shadow.history", &IMAGE_NAMES)
            .map(TemporalFrame)
    }

    /// Forgets the history: the next frame starts afresh.
    pub fn invalidate(&mut self) {
        self.images.invalidate();
    }

    /// Forgets the history and its images' layouts (after a failed frame).
    pub fn invalidate_layouts(&mut self) {
        self.images.invalidate_layouts();
    }
}

/// Adds the temporal pass: blends `mask` (this frame's resolve, `layers`
/// layers) into the history of `temporal`; returns the accumulated mask
/// (the resolve's format), which the lighting and captures read.
pub fn accumulate<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    gbuffer: &GBuffer,
    mask: Handle<penumbra_frame::Image>,
    layers: u32,
    temporal: TemporalFrame,
    pipelines: &'a PipelineSet,
) -> Handle<penumbra_frame::Image> {
    let (w, h) = frame.size;
    let TemporalFrame(HistoryFrame { history, out }) = temporal;
    let valid = history.is_some();
    // Without a history the pass reads this frame's images in its place
    // (the shader ignores them): a never-written image has no layout to read.
    let (history_mask, history_surface) = match history {
        Some(h) => (h[0], h[1]),
        None => (mask, gbuffer.normal),
    };
    // Without motion vectors the camera's motion alone moves the history
    // (and the normal stands in for the binding, unread).
    let motion = gbuffer.motion.unwrap_or(gbuffer.normal);
    let flags = u32::from(valid) | (u32::from(gbuffer.motion.is_some()) << 1);
    let target = g.create_image(
        "shadow.temporal.mask",
        ImageDesc::d2(MASK_FORMAT, w, h).with_layers(layers),
    );
    let mut pass = g.add_pass("shadow.temporal");
    let out_history = pass.write(out[0], Access::ComputeStorageWrite);
    let out_surface = pass.write(out[1], Access::ComputeStorageWrite);
    let target = pass.write(target, Access::ComputeStorageWrite);
    pass.read(frame.uniforms, Access::ComputeUniformBuffer);
    for image in [gbuffer.normal, mask, history_mask, history_surface, motion] {
        pass.read(image, Access::ComputeSampled);
    }
    let (arena, uniforms, normal) = (frame.arena, frame.uniforms, gbuffer.normal);
    let nearest = frame.samplers.nearest.raw();
    let linear = frame.samplers.linear.raw();
    pass.record(move |ctx| {
        let d = ctx.device;
        let pipeline = pipelines.get(&variant())?;
        let set = arena
            .borrow_mut()
            .allocate(pipeline.layout().set_layouts()[0])?;
        DescriptorWriter::new()
            .buffer(
                0,
                vk::DescriptorType::UNIFORM_BUFFER,
                ctx.buffer(uniforms)?,
                0,
                vk::WHOLE_SIZE,
            )
            .sampled(
                1,
                ctx.image_view(normal, None)?,
                nearest,
                ctx.layout(normal)?,
            )
            .sampled(2, ctx.image_array_view(mask)?, nearest, ctx.layout(mask)?)
            .sampled(
                3,
                ctx.image_array_view(history_mask)?,
                linear,
                ctx.layout(history_mask)?,
            )
            .sampled(
                4,
                ctx.image_view(history_surface, None)?,
                nearest,
                ctx.layout(history_surface)?,
            )
            .storage_image(5, ctx.image_array_view(out_history)?)
            .storage_image(6, ctx.image_view(out_surface, None)?)
            .storage_image(7, ctx.image_array_view(target)?)
            .sampled(
                8,
                ctx.image_view(motion, None)?,
                nearest,
                ctx.layout(motion)?,
            )
            .write(d, set);
        pipeline.bind(d, ctx.cmd);
        pipeline.bind_sets(d, ctx.cmd, &[set]);
        let push = [w, h, layers, flags, MAX_FRAMES];
        pipeline.push_constants(d, ctx.cmd, bytemuck::cast_slice(&push));
        // SAFETY: `ctx.cmd` is the frame's command buffer, recording while the executor runs this
        // pass, and the executor recorded the pass's barriers first; the compute pipeline and its
        // set (views of the pass's declared images and its uniforms) are bound above; the group
        // counts cover `w`×`h`×`layers`.
        unsafe { d.cmd_dispatch(ctx.cmd, w.div_ceil(8), h.div_ceil(8), layers) };
        Ok(())
    });
    target
}
