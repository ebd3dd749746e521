//! Tonemapping (shaders/tonemap.glsl): exposure and a filmic curve from HDR
//! radiance to an sRGB RGBA8 image.

use crate::frame_inputs::FrameInputs;
use crate::pipelines::{binding, PipelineSet, ShaderVariant};
use crate::PassesError;
use penumbra_device::ash::vk;
use penumbra_device::pipeline::GraphicsDesc;
use penumbra_device::{DescriptorWriter, Gpu, PipelineLayout};
use penumbra_frame::{Access, Graph, Handle, Image, ImageDesc};
use std::sync::Arc;

/// Display image format (the hardware applies the sRGB transfer function).
pub const OUTPUT_FORMAT: vk::Format = vk::Format::R8G8B8A8_SRGB;

/// The tonemap shader variant.
pub fn variant() -> ShaderVariant {
    ShaderVariant::new("tonemap.glsl", &[])
}

/// The pipeline layout: one sampled image and the exposure push constant.
pub fn layout(gpu: &Gpu) -> Result<Arc<PipelineLayout>, PassesError> {
    let bindings = [binding(
        0,
        vk::DescriptorType::COMBINED_IMAGE_SAMPLER,
        vk::ShaderStageFlags::FRAGMENT,
    )];
    Ok(Arc::new(PipelineLayout::new(
        gpu,
        "tonemap.layout",
        &[&bindings],
        4,
    )?))
}

/// Builds the tonemap pipeline.
pub fn build_pipelines(
    set: &mut PipelineSet,
    layout: &Arc<PipelineLayout>,
) -> Result<(), PassesError> {
    set.add_graphics(variant(), layout, |vs, fs| {
        GraphicsDesc::fullscreen(vs, fs, OUTPUT_FORMAT)
    })
}

/// Adds the tonemap pass; returns the display image.
pub fn tonemap<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    hdr: Handle<Image>,
    exposure: f32,
    pipelines: &'a PipelineSet,
) -> Handle<Image> {
    let (w, h) = frame.size;
    let output = g.create_image("tonemap.output", ImageDesc::d2(OUTPUT_FORMAT, w, h));
    let mut pass = g.add_pass("tonemap");
    let output = pass.write(output, Access::ColorAttachmentWrite);
    pass.read(hdr, Access::FragmentShaderSampled);
    let arena = frame.arena;
    let sampler = frame.samplers.nearest.raw();
    pass.record(move |ctx| {
        let d = ctx.device;
        let cmd = ctx.cmd;
        let pipeline = pipelines.get(&variant())?;
        let set = arena
            .borrow_mut()
            .allocate(pipeline.layout().set_layouts()[0])?;
        DescriptorWriter::new()
            .sampled(0, ctx.image_view(hdr, None)?, sampler, ctx.layout(hdr)?)
            .write(d, set);
        crate::gbuffer::draw_fullscreen(
            d,
            cmd,
            ctx.image_view(output, None)?,
            (w, h),
            pipeline,
            set,
            &exposure.to_le_bytes(),
        );
        Ok(())
    });
    output
}
