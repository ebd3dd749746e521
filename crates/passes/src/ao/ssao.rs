//! The SSAO pass (shaders/ssao.glsl): hemisphere, disc or horizon estimate
//! of the ambient visibility at the working resolution, one variant per method.

use super::blur::WorkBuffers;
use super::{ao_image, compute_pass, AoMethod, AoPush, AoSettings, AoValue};
use crate::frame_inputs::FrameInputs;
use crate::pipelines::{PipelineSet, ShaderVariant};
use penumbra_frame::{Graph, Handle, Image};

/// The SSAO methods with a variant of shaders/ssao.glsl.
pub const METHODS: [AoMethod; 3] = [AoMethod::Hemisphere, AoMethod::Disc, AoMethod::Horizon];

/// The variant of `method` (hemisphere for methods without one of their
/// own) writing `value`.
pub fn variant(method: AoMethod, value: AoValue) -> ShaderVariant {
    let define = match method {
        AoMethod::Disc => "AO_DISC",
        AoMethod::Horizon => "AO_HORIZON",
        _ => "AO_HEMISPHERE",
    };
    let [bent, format] = value.defines();
    ShaderVariant::new("ssao.glsl", &[(define, "1"), bent, format])
}

/// The floor variant: the same surface read and visibility write, no estimate.
pub fn floor_variant(value: AoValue) -> ShaderVariant {
    let [bent, format] = value.defines();
    ShaderVariant::new("ssao.glsl", &[("AO_FLOOR", "1"), bent, format])
}

/// Every SSAO variant and the floor for `value`.
pub fn variants(value: AoValue) -> Vec<ShaderVariant> {
    METHODS
        .iter()
        .map(|&m| variant(m, value))
        .chain([floor_variant(value)])
        .collect()
}

/// Adds the AO floor (benchmark only), `ao.floor`: a pass over `size`
/// pixels that reads the working surface like every AO method and writes
/// a visibility image of its own, which is marked as an output.
pub fn floor<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    work: WorkBuffers,
    size: (u32, u32),
    settings: &AoSettings,
    pipelines: &'a PipelineSet,
) {
    let out = ao_image(g, "ao.floor.visibility", work.value.format(), size);
    let out = compute_pass(
        g,
        frame,
        pipelines,
        "ao.floor",
        floor_variant(work.value),
        &[(1, work.surface, frame.samplers.nearest.raw())],
        &[(6, out)],
        AoPush::new(size, settings),
    )[0];
    g.mark_output(out);
}

/// Adds the SSAO pass over `size` pixels of `work`; returns the visibility
/// (red) and, with [`AoValue::WithBentNormal`], bent normal (gba) image at
/// that size.
pub fn ssao<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    work: WorkBuffers,
    size: (u32, u32),
    method: AoMethod,
    settings: &AoSettings,
    pipelines: &'a PipelineSet,
) -> Handle<Image> {
    let out = ao_image(g, "ao.raw", work.value.format(), size);
    let nearest = frame.samplers.nearest.raw();
    let push = AoPush {
        // Horizon reads its slices, hemisphere its points per ray.
        aux: if method == AoMethod::Horizon {
            settings.slices
        } else {
            settings.ray_points
        },
        aux_f3: settings.ray_jitter,
        ..AoPush::new(size, settings)
    };
    compute_pass(
        g,
        frame,
        pipelines,
        "ao.ssao",
        variant(method, work.value),
        &[(1, work.surface, nearest)],
        &[(6, out)],
        push,
    )[0]
}
