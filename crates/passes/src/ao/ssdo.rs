//! The SSDO pass (shaders/ssdo.glsl): directional occlusion of the
//! environment plus one bounce of direct light (see the module docs of
//! [`super`] for the approximations).

use super::blur::WorkBuffers;
use super::{
    ao_image, compute_pass, AmbientSource, AoPush, AoSettings, AoValue, Environment,
    IRRADIANCE_FORMAT,
};
use crate::frame_inputs::FrameInputs;
use crate::gbuffer::GBuffer;
use crate::pipelines::{PipelineSet, ShaderVariant};
use penumbra_frame::{Graph, Handle, Image};

/// `pc.aux` bit: add the indirect bounce.
const FLAG_BOUNCE: u32 = 1;
/// `pc.aux` bit: uniform ambient instead of the environment.
const FLAG_UNIFORM: u32 = 2;

/// The SSDO variant writing `value`.
pub fn variant(value: AoValue) -> ShaderVariant {
    ShaderVariant::new("ssdo.glsl", &value.defines())
}

/// Adds the SSDO pass over `size` pixels of `work`. `direct` is the
/// no-ambient lighting result whose light bounces (`None`: no bounce).
/// Returns (visibility and bent normal, irradiance) at that size.
#[allow(clippy::too_many_arguments)]
pub fn ssdo<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    work: WorkBuffers,
    size: (u32, u32),
    direct: Option<Handle<Image>>,
    gbuffer: &GBuffer,
    environment: &'a Environment,
    settings: &AoSettings,
    pipelines: &'a PipelineSet,
) -> (Handle<Image>, Handle<Image>) {
    let visibility = ao_image(g, "ssdo.visibility", work.value.format(), size);
    let irradiance = ao_image(g, "ssdo.irradiance", IRRADIANCE_FORMAT, size);
    let sky = environment.import_image(g);
    let nearest = frame.samplers.nearest.raw();
    let mut flags = 0;
    if direct.is_some() {
        flags |= FLAG_BOUNCE;
    }
    if settings.ambient == AmbientSource::Uniform {
        flags |= FLAG_UNIFORM;
    }
    let push = AoPush {
        aux: flags,
        aux_f: settings.bounce,
        aux_f2: settings.sky_intensity,
        aux_f3: settings.ray_jitter,
        ..AoPush::new(size, settings)
    };
    // Without a bounce the shader never reads binding 3, but it is
    // declared: any sampled image fills it.
    let direct = direct.unwrap_or(gbuffer.base_color);
    let out = compute_pass(
        g,
        frame,
        pipelines,
        "ao.ssdo",
        variant(work.value),
        &[
            (1, work.surface, nearest),
            (3, direct, nearest),
            (4, sky, environment.sampler()),
        ],
        &[(6, visibility), (7, irradiance)],
        push,
    );
    (out[0], out[1])
}
