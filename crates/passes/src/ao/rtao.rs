//! Ray-traced ambient occlusion (shaders/rtao.glsl, issue 21): K
//! cosine-weighted rays per pixel traced to the radius against the scene's
//! acceleration structures ([`crate::ray_scene`]), at the working
//! resolution, in the hemisphere method's stratified pattern, so the blur,
//! the temporal accumulation and half resolution treat it like SSAO. It
//! estimates what the reference computes, without the depth buffer's
//! guesses: no thickness to assume, nothing off screen or behind the camera
//! missing. Needs ray queries; [`crate::Renderer::prepare`] refuses it
//! without them.

use super::blur::WorkBuffers;
use super::{ao_image, compute_pass, AoPush, AoSettings, AoValue, Dispatch};
use crate::frame_inputs::FrameInputs;
use crate::pipelines::{binding, PipelineSet, ShaderVariant};
use crate::ray_scene::RayBindings;
use crate::PassesError;
use penumbra_device::ash::vk;
use penumbra_device::{Gpu, PipelineLayout};
use penumbra_frame::{Graph, Handle, Image};
use std::sync::Arc;

/// The variant writing `value`.
pub fn variant(value: AoValue) -> ShaderVariant {
    let [bent, format] = value.defines();
    ShaderVariant::new("rtao.glsl", &[bent, format])
}

/// The layout of the RTAO pass: the AO layout's set 0 ([`super::layout`])
/// with the traced bindings (the structure and the alpha tables,
/// shaders/common/ray_queries.glsl), and set 1, the scene's
/// `texture_count` textures.
pub fn layout(gpu: &Gpu, texture_count: u32) -> Result<Arc<PipelineLayout>, PassesError> {
    let c = vk::ShaderStageFlags::COMPUTE;
    let sampler = vk::DescriptorType::COMBINED_IMAGE_SAMPLER;
    let storage = vk::DescriptorType::STORAGE_BUFFER;
    let mut set0 = super::set0_bindings().to_vec();
    set0.push(binding(
        13,
        vk::DescriptorType::ACCELERATION_STRUCTURE_KHR,
        c,
    ));
    set0.extend((15..=18).map(|b| binding(b, storage, c)));
    let textures = [binding(0, sampler, c).descriptor_count(texture_count)];
    Ok(Arc::new(PipelineLayout::new(
        gpu,
        "ao.rtao.layout",
        &[&set0, &textures],
        std::mem::size_of::<AoPush>() as u32,
    )?))
}

/// Builds the variants for every value the device can use, with `layout`.
pub fn ensure_pipelines(
    set: &mut PipelineSet,
    gpu: &Gpu,
    layout: &Arc<PipelineLayout>,
) -> Result<(), PassesError> {
    for value in AoValue::available(gpu) {
        set.add_compute(variant(value), layout)?;
    }
    Ok(())
}

/// Adds the RTAO pass over `size` pixels of `work`, tracing against
/// `rays`; returns the visibility (red) and, with
/// [`AoValue::WithBentNormal`], bent normal (gba) image at that size.
pub fn rtao<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    work: WorkBuffers,
    size: (u32, u32),
    settings: &AoSettings,
    pipelines: &'a PipelineSet,
    rays: RayBindings,
) -> Handle<Image> {
    let out = ao_image(g, "ao.raw", work.value.format(), size);
    let push = AoPush {
        aux_f: rays.offset,
        ..AoPush::new(size, settings)
    };
    compute_pass(
        g,
        frame,
        pipelines,
        "ao.rtao",
        variant(work.value),
        &[(1, work.surface, frame.samplers.nearest.raw())],
        &[(6, out)],
        Dispatch {
            rays: Some(rays),
            ..push.into()
        },
    )[0]
}
