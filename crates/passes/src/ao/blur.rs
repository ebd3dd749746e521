//! AO filters (shaders/ao_blur.glsl): the working surface (the G-buffer's
//! normal image, which holds the view-space z beside the world normal, or
//! its nearest-depth half-resolution downsample), the depth-aware separable
//! blur, and the depth-aware upsample.

use super::{ao_image, compute_pass, AoPush, AoSettings, AoValue, Dispatch, IRRADIANCE_FORMAT};
use crate::frame_inputs::FrameInputs;
use crate::gbuffer::{GBuffer, NORMAL_FORMAT};
use crate::pipelines::{PipelineSet, ShaderVariant};
use penumbra_frame::{Graph, Handle, Image};

/// The surface the AO passes read at their working resolution, in the
/// G-buffer normal image's encoding ([`NORMAL_FORMAT`]): xyz = world
/// normal, w = view-space z (negative; 0 where no surface is).
#[derive(Debug, Clone, Copy)]
pub struct WorkBuffers {
    /// The G-buffer's normal image (full resolution) or its downsample.
    pub surface: Handle<Image>,
    /// What the AO passes hand to each other.
    pub value: AoValue,
}

/// Half of `size`, rounded up (every full-res pixel has a parent).
pub fn half_size((w, h): (u32, u32)) -> (u32, u32) {
    (w.div_ceil(2), h.div_ceil(2))
}

/// One of the filter passes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Filter {
    /// One direction of the bilateral blur.
    Blur,
    /// Full to half resolution depth and normals.
    Downsample,
    /// Half to full resolution AO.
    Upsample,
}

/// Pixels one blur invocation filters along the blur axis: neighbouring
/// pixels share four of their five taps, so a run fetches each tap once.
pub const BLUR_RUN: u32 = 8;

/// Invocations in a blur workgroup, all in one row (`local_size_x` of
/// ao_blur.glsl's AO_BLUR).
const BLUR_GROUP: u32 = 64;

/// The variant of `filter` for `value`, with SSDO's irradiance filtered too
/// when `irradiance`.
pub fn variant(filter: Filter, irradiance: bool, value: AoValue) -> ShaderVariant {
    let define = match filter {
        Filter::Blur => "AO_BLUR",
        Filter::Downsample => "AO_DOWNSAMPLE",
        Filter::Upsample => "AO_UPSAMPLE",
    };
    let run = BLUR_RUN.to_string();
    let mut defines = vec![(define, "1")];
    if filter == Filter::Blur {
        defines.push(("BLUR_RUN", &run));
    }
    if matches!(filter, Filter::Blur | Filter::Upsample) {
        defines.extend(value.defines());
        if irradiance {
            defines.push(("HAS_IRRADIANCE", "1"));
        }
    }
    ShaderVariant::new("ao_blur.glsl", &defines)
}

/// Every filter variant for `value`.
pub fn variants(value: AoValue) -> Vec<ShaderVariant> {
    vec![
        variant(Filter::Blur, false, value),
        variant(Filter::Blur, true, value),
        variant(Filter::Downsample, false, value),
        variant(Filter::Upsample, false, value),
        variant(Filter::Upsample, true, value),
    ]
}

/// The working surface with its size: the G-buffer's normal image at full
/// resolution, no pass needed, or, with `half`, the nearest-depth
/// half-resolution downsample (`ao.downsample`).
pub fn surface<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    gbuffer: &GBuffer,
    half: bool,
    pipelines: &'a PipelineSet,
    settings: &AoSettings,
) -> (WorkBuffers, (u32, u32)) {
    let value = AoValue::for_device(settings, pipelines.gpu());
    if !half {
        return (
            WorkBuffers {
                surface: gbuffer.normal,
                value,
            },
            frame.size,
        );
    }
    let size = half_size(frame.size);
    let surface = ao_image(g, "ao.downsample.surface", NORMAL_FORMAT, size);
    let nearest = frame.samplers.nearest.raw();
    let out = compute_pass(
        g,
        frame,
        pipelines,
        "ao.downsample",
        variant(Filter::Downsample, false, value),
        &[(4, gbuffer.normal, nearest)],
        &[(6, surface)],
        AoPush::new(size, settings),
    );
    (
        WorkBuffers {
            surface: out[0],
            value,
        },
        size,
    )
}

/// Adds one direction (`axis` 0: x, 1: y) of the bilateral blur.
#[allow(clippy::too_many_arguments)]
pub fn blur<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    work: WorkBuffers,
    size: (u32, u32),
    (visibility, irradiance): (Handle<Image>, Option<Handle<Image>>),
    axis: u32,
    settings: &AoSettings,
    pipelines: &'a PipelineSet,
) -> (Handle<Image>, Option<Handle<Image>>) {
    let name = if axis == 0 { "ao.blur.x" } else { "ao.blur.y" };
    let nearest = frame.samplers.nearest.raw();
    let out_visibility = ao_image(g, name, work.value.format(), size);
    let mut sampled = vec![(1, work.surface, nearest), (3, visibility, nearest)];
    let mut outputs = vec![(6, out_visibility)];
    if let Some(e) = irradiance {
        sampled.push((4, e, nearest));
        let out_e = ao_image(g, &format!("{name}.irradiance"), IRRADIANCE_FORMAT, size);
        outputs.push((7, out_e));
    }
    let push = AoPush {
        aux: axis,
        ..AoPush::new(size, settings)
    };
    // A workgroup is one row of BLUR_GROUP invocations (ao_blur.glsl): long
    // rows of texels, which lavapipe reads much faster than tall columns.
    let group = if axis == 0 {
        [BLUR_GROUP * BLUR_RUN, 1]
    } else {
        [BLUR_GROUP, BLUR_RUN]
    };
    let out = compute_pass(
        g,
        frame,
        pipelines,
        name,
        variant(Filter::Blur, irradiance.is_some(), work.value),
        &sampled,
        &outputs,
        Dispatch {
            pixels_per_group: group,
            ..push.into()
        },
    );
    (out[0], out.get(1).copied())
}

/// Adds the depth-aware upsample of half-resolution AO to the frame size.
pub fn upsample<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    gbuffer: &GBuffer,
    work: WorkBuffers,
    (visibility, irradiance): (Handle<Image>, Option<Handle<Image>>),
    settings: &AoSettings,
    pipelines: &'a PipelineSet,
) -> (Handle<Image>, Option<Handle<Image>>) {
    let size = frame.size;
    let nearest = frame.samplers.nearest.raw();
    // Filtered where one surface covers all four half-res texels.
    let linear = frame.samplers.linear.raw();
    let out_visibility = ao_image(g, "ao.visibility", work.value.format(), size);
    let mut sampled = vec![
        (1, work.surface, nearest),
        (3, visibility, linear),
        (5, gbuffer.normal, nearest),
    ];
    let mut outputs = vec![(6, out_visibility)];
    if let Some(e) = irradiance {
        sampled.push((4, e, linear));
        outputs.push((7, ao_image(g, "ao.irradiance", IRRADIANCE_FORMAT, size)));
    }
    let out = compute_pass(
        g,
        frame,
        pipelines,
        "ao.upsample",
        variant(Filter::Upsample, irradiance.is_some(), work.value),
        &sampled,
        &outputs,
        AoPush::new(size, settings),
    );
    (out[0], out.get(1).copied())
}
