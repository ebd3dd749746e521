//! Screen-space ambient and directional occlusion, and the environment light
//! they modulate.
//!
//! # What is estimated
//! The ground truth (tools/reference) defines, per visible surface point,
//! *ambient visibility* = 1 − occlusion, where occlusion is the
//! cosine-weighted fraction of the hemisphere around the normal whose rays
//! hit geometry within [`AoSettings::radius`] (world units, binary, no
//! falloff). Every method here estimates that number from the depth buffer:
//!
//! | method | shader | idea | bent normal |
//! |---|---|---|---|
//! | [`AoMethod::Hemisphere`] | ssao.glsl `AO_HEMISPHERE` | K cosine-weighted rays, one point each at a jittered distance in [R/2, R] | yes |
//! | [`AoMethod::Disc`] | ssao.glsl `AO_DISC` | K taps on the projected disc, Alchemy/SAO-style obscurance with a falloff, rescaled | no |
//! | [`AoMethod::Horizon`] | ssao.glsl `AO_HORIZON` | GTAO: S slices × T steps per side, analytic cosine-weighted arc | yes |
//! | [`AoMethod::Ssdo`] | ssdo.glsl | N uniform directions; open ones gather the sky, blocked ones bounce direct light | yes |
//! | [`AoMethod::RayTraced`] | rtao.glsl | K cosine-weighted rays traced to R against the scene ([`rtao`]; needs ray queries) | yes |
//!
//! # Approximations (shared)
//! - The depth buffer is treated as the boundary of a solid that extends
//!   behind every visible surface; thin occluders therefore occlude more
//!   than they do in the ray-traced truth (behind a pole everything is solid).
//! - Hemisphere tests [`AoSettings::ray_points`] evenly spaced points on
//!   each ray (the last at R unless [`AoSettings::ray_jitter`]), SSDO one,
//!   against the tangent plane of the surface seen at each point's pixel (a
//!   plane test, not a depth compare, so planes at grazing angles never
//!   self-occlude), and count one only when that surface lies above p's
//!   tangent plane (no darkening at convex edges) and within 2R of p (an
//!   object floating far in front of p casts no halo). Under the solid
//!   assumption a point behind a surface means its ray crossed one; an
//!   occluder thinner than the points' spacing can be passed through (one
//!   point at R missed shelf boards, chair legs and the contact under
//!   balls). The default of two (at R/2 and R), with off-screen rays left
//!   out, took the signed error where the truth is below 0.9 from +0.07 to
//!   +0.29 down to +0.04 to +0.25 over the built-in views (issue 16), and
//!   lowered the wall error beside a thin rod; three points reach +0.03 to
//!   +0.23 but take a rod R/5 wide for a slab (wall error 0.108).
//! - Horizon ignores points farther than R from p (faded over the last 10%
//!   of R so the boundary does not flicker) and assumes infinite thickness.
//! - Disc averages per-tap sin² elevations instead of taking each
//!   direction's horizon, then scales by 4 so that the foot of a wall (0.5
//!   true occlusion) comes out right; elsewhere it is only roughly calibrated.
//! - Samples that project off screen carry no information. Disc, horizon
//!   and SSDO count them as open; hemisphere leaves such rays out and
//!   averages over the rest (counted open, they under-occluded every border
//!   band, by up to 0.08 in `crevices`), and a ray that leaves the screen
//!   before any of its points is blocked is one of them.
//! - Screen-space kernels are capped at a quarter of the image height:
//!   surfaces very close to the camera see a smaller effective radius.
//! - Per-pixel noise (interleaved gradient noise for rotations, a 4×4 Bayer
//!   pattern for offsets) decorrelates neighbours; the optional two-pass
//!   bilateral blur ([`AoSettings::blur`]) removes most of it, and
//!   accumulation over frames ([`AoSettings::temporal`]), whose pattern
//!   moves every frame, averages it over time.
//! - Half resolution ([`AoSettings::half_resolution`]) computes from a
//!   min-depth 2×2 downsample and upsamples depth-aware; thin features
//!   narrower than two pixels lose detail.
//!
//! # SSDO specifics
//! SSDO replaces the lighting pass's ambient term: open directions gather
//! the environment's radiance (the sky texture at a mip matched to the
//! sample's solid angle, so a few samples do not alias the sun disk),
//! cosine-weighted; blocked directions whose occluder faces the point add
//! one bounce of the occluder's direct light, which a first lighting pass
//! without ambient term ("lighting.direct") computed. The bounce uses the
//! form factor of a patch of area πR²/N with both cosines and 1/d², clamped
//! to what the sample's solid angle can subtend. Only one bounce, only of
//! direct light, and only from surfaces visible on screen.
//!
//! # Passes of a frame (in order)
//! `ao.downsample` (half resolution only: the G-buffer's normal image, which
//! holds the view-space z beside the normal so that every tap is one fetch,
//! at half resolution); `lighting.direct` (SSDO with bounce only), `ao.ssao`
//! or `ao.ssdo`, `ao.temporal` (accumulated over frames only, [`temporal`]),
//! `ao.blur.x`, `ao.blur.y` (with blur), `ao.upsample` (half resolution
//! only). Their output feeds the lighting pass through
//! [`LightingInputs`]. They hand each other the visibility with the bent
//! normal, or, where the lighting does not use it, the visibility alone
//! ([`AoValue`]): on lavapipe that cuts the blur by a quarter.

#![warn(missing_docs)]

pub mod blur;
pub mod environment;
pub mod rtao;
pub mod ssao;
pub mod ssdo;
pub mod temporal;

pub use environment::Environment;

use crate::frame_inputs::FrameInputs;
use crate::gbuffer::GBuffer;
use crate::lighting::{AmbientParams, LightingInputs, AMBIENT_VISIBILITY_FORMAT};
use crate::pipelines::{binding, PipelineSet, ShaderVariant};
use crate::ray_scene::RayBindings;
use crate::PassesError;
use penumbra_device::ash::vk;
use penumbra_device::{DescriptorWriter, Gpu, PipelineLayout};
use penumbra_frame::{Access, Graph, Handle, Image, ImageDesc};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Format of SSDO's irradiance image (it holds the sun's bounce: HDR).
pub const IRRADIANCE_FORMAT: vk::Format = vk::Format::R16G16B16A16_SFLOAT;

/// Which ambient-occlusion method runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum AoMethod {
    /// No occlusion: ambient light reaches every point.
    #[default]
    Off,
    /// Cosine-weighted hemisphere rays, one test point each.
    Hemisphere,
    /// Screen-space disc obscurance (Alchemy/SAO family), the cheapest.
    Disc,
    /// Horizon-based (GTAO), the most accurate.
    Horizon,
    /// Screen-space directional occlusion with one indirect bounce.
    Ssdo,
    /// Cosine-weighted rays traced against the scene (needs ray queries):
    /// the ground truth's own estimator, with nothing screen space misses.
    RayTraced,
}

impl AoMethod {
    /// Every method.
    pub const ALL: [AoMethod; 6] = [
        AoMethod::Off,
        AoMethod::Hemisphere,
        AoMethod::Disc,
        AoMethod::Horizon,
        AoMethod::Ssdo,
        AoMethod::RayTraced,
    ];

    /// Every screen-space method (each produces an ambient visibility on
    /// any device; [`AoMethod::RayTraced`] needs ray queries).
    pub const ENABLED: [AoMethod; 4] = [
        AoMethod::Hemisphere,
        AoMethod::Disc,
        AoMethod::Horizon,
        AoMethod::Ssdo,
    ];

    /// Lower-case name, as the CLI and serde spell it.
    pub fn name(self) -> &'static str {
        match self {
            AoMethod::Off => "off",
            AoMethod::Hemisphere => "hemisphere",
            AoMethod::Disc => "disc",
            AoMethod::Horizon => "horizon",
            AoMethod::Ssdo => "ssdo",
            AoMethod::RayTraced => "ray-traced",
        }
    }

    /// Whether the method gives a bent normal.
    pub fn has_bent_normal(self) -> bool {
        matches!(
            self,
            AoMethod::Hemisphere | AoMethod::Horizon | AoMethod::Ssdo | AoMethod::RayTraced
        )
    }

    /// Whether the method traces rays (and so needs ray queries).
    pub fn traces_rays(self) -> bool {
        self == AoMethod::RayTraced
    }
}

/// Where the ambient light comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum AmbientSource {
    /// The environment map (the built-in sky), prefiltered to SH irradiance.
    #[default]
    Sky,
    /// The uniform [`crate::RenderSettings::ambient`] irradiance.
    Uniform,
}

/// The default [`AoSettings::sky_intensity`]. The generated sky is bright
/// next to its scenes' 3 lux sun: its irradiance on an upward surface is
/// about (1.1, 1.6, 2.8), where a clear sky gives some 15–25% of daylight.
/// A quarter brings it there, (0.28, 0.39, 0.70) against 2.5 from a sun at
/// 55°: about the former uniform ambient, now with the sky's colour and direction.
pub const DEFAULT_SKY_INTENSITY: f32 = 0.25;

/// Ambient occlusion and ambient light settings (plain data, serde).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AoSettings {
    /// The method.
    pub method: AoMethod,
    /// Samples per pixel, 4..=64: rays (hemisphere), disc taps, SSDO
    /// directions, or depth taps over all slices (horizon: `slices` × 2
    /// sides × `samples / (2 slices)` steps).
    pub samples: u32,
    /// Horizon only: slices per pixel, 1..=8 (at most `samples / 2`).
    pub slices: u32,
    /// Occlusion radius R in world units (meters), as in the ground truth.
    pub radius: f32,
    /// Hemisphere and SSDO: how far each ray's test point may move from R
    /// towards the point, 0..=1. A point at distance t only detects
    /// crossings before t, so 0 (all at R) matches the ground truth best
    /// (mean absolute error on crevices 0.011 against 0.016 for points in
    /// [R/2, R]); 1 is the classic SSDO's random offset in (0, R].
    pub ray_jitter: f32,
    /// Hemisphere only: test points per ray, 1..=4, evenly spaced up to its
    /// length. More points catch thinner occluders and cost more taps.
    pub ray_points: u32,
    /// Compute at half resolution and upsample depth-aware.
    pub half_resolution: bool,
    /// Depth-aware separable blur (two passes) of the noisy estimate.
    pub blur: bool,
    /// Also darken the direct light by the ambient visibility (an artistic
    /// option; physically the direct light has its own shadows).
    pub affects_diffuse: bool,
    /// Evaluate the environment's irradiance at the bent normal where the
    /// method gives one.
    pub bent_normals: bool,
    /// SSDO only: strength of the indirect bounce (0 turns it and its extra
    /// lighting pass off).
    pub bounce: f32,
    /// Where the ambient light comes from.
    pub ambient: AmbientSource,
    /// Scale of the environment's radiance.
    pub sky_intensity: f32,
    /// Accumulate the visibility (and SSDO's irradiance) over frames
    /// ([`temporal`]): the sampling pattern moves every frame and each
    /// frame's estimate is blended into a history that follows the camera.
    pub temporal: bool,
}

impl Default for AoSettings {
    fn default() -> Self {
        Self {
            method: AoMethod::Off,
            samples: 16,
            slices: 2,
            radius: 0.5,
            ray_jitter: 0.0,
            ray_points: 2,
            half_resolution: false,
            blur: true,
            affects_diffuse: false,
            bent_normals: true,
            bounce: 1.0,
            ambient: AmbientSource::Sky,
            sky_intensity: DEFAULT_SKY_INTENSITY,
            temporal: false,
        }
    }
}

impl AoSettings {
    /// Settings with `method` and the defaults otherwise.
    pub fn with_method(method: AoMethod) -> Self {
        Self {
            method,
            ..Self::default()
        }
    }

    /// Checks the settings, naming the first bad one.
    pub fn validate(&self) -> Result<(), PassesError> {
        let bad = |name: &str, reason: String| {
            Err(PassesError::InvalidSetting {
                name: format!("ao.{name}"),
                reason,
            })
        };
        if !(4..=64).contains(&self.samples) {
            return bad("samples", format!("{} is not in 4..=64", self.samples));
        }
        if !(1..=8).contains(&self.slices) || 2 * self.slices > self.samples {
            return bad(
                "slices",
                format!(
                    "{} is not in 1..=8 or exceeds samples / 2 = {}",
                    self.slices,
                    self.samples / 2
                ),
            );
        }
        if !(self.radius.is_finite() && self.radius > 0.0) {
            return bad(
                "radius",
                format!("{} must be a positive number", self.radius),
            );
        }
        if !(0.0..=1.0).contains(&self.ray_jitter) {
            return bad("ray_jitter", format!("{} is not in 0..=1", self.ray_jitter));
        }
        if !(1..=4).contains(&self.ray_points) {
            return bad("ray_points", format!("{} is not in 1..=4", self.ray_points));
        }
        if !(self.bounce.is_finite() && self.bounce >= 0.0) {
            return bad(
                "bounce",
                format!("{} must be a non-negative number", self.bounce),
            );
        }
        if !(self.sky_intensity.is_finite() && self.sky_intensity >= 0.0) {
            return bad(
                "sky_intensity",
                format!("{} must be a non-negative number", self.sky_intensity),
            );
        }
        Ok(())
    }

    /// Whether the frame's AO is accumulated over frames.
    pub fn accumulates(&self) -> bool {
        self.temporal && self.method != AoMethod::Off
    }

    /// The lighting pass's ambient parameters for these settings.
    pub fn ambient_params(&self) -> AmbientParams {
        AmbientParams {
            affects_diffuse: self.affects_diffuse && self.method != AoMethod::Off,
            bent_normal: self.bent_normals && self.method.has_bent_normal(),
            uniform: self.ambient == AmbientSource::Uniform,
            sky_intensity: self.sky_intensity,
        }
    }
}

/// Push constants of every AO compute pass (`AoPush` in shaders/ao_common.glsl).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct AoPush {
    pub size: [u32; 2],
    pub radius: f32,
    pub samples: u32,
    pub aux: u32,
    pub aux_f: f32,
    pub aux_f2: f32,
    pub aux_f3: f32,
}

impl AoPush {
    fn new(size: (u32, u32), settings: &AoSettings) -> Self {
        Self {
            size: [size.0, size.1],
            radius: settings.radius,
            samples: settings.samples,
            ..Self::default()
        }
    }
}

/// The layout every AO compute pass shares (bindings in shaders/ao_common.glsl
/// and each shader's header): one layout keeps the passes' recording code
/// common; each shader uses only the bindings it declares, and only those are
/// written.
pub fn layout(gpu: &Gpu) -> Result<Arc<PipelineLayout>, PassesError> {
    Ok(Arc::new(PipelineLayout::new(
        gpu,
        "ao.layout",
        &[&set0_bindings()],
        std::mem::size_of::<AoPush>() as u32,
    )?))
}

/// Set 0 of [`layout`] (shaders/ao_common.glsl and each shader's header).
fn set0_bindings() -> [vk::DescriptorSetLayoutBinding<'static>; 11] {
    let c = vk::ShaderStageFlags::COMPUTE;
    let sampler = vk::DescriptorType::COMBINED_IMAGE_SAMPLER;
    let storage = vk::DescriptorType::STORAGE_IMAGE;
    [
        binding(0, vk::DescriptorType::UNIFORM_BUFFER, c),
        binding(1, sampler, c),
        binding(2, sampler, c),
        binding(3, sampler, c),
        binding(4, sampler, c),
        binding(5, sampler, c),
        binding(6, storage, c),
        binding(7, storage, c),
        binding(8, sampler, c),
        binding(9, sampler, c),
        binding(10, storage, c),
    ]
}

/// Builds every AO, SSDO, filter and environment pipeline up front, for
/// each value layout the device can use.
pub fn build_pipelines(set: &mut PipelineSet, gpu: &Gpu) -> Result<(), PassesError> {
    let ao_layout = layout(gpu)?;
    let mut variants: Vec<ShaderVariant> = Vec::new();
    for value in AoValue::available(gpu) {
        for variant in ssao::variants(value)
            .into_iter()
            .chain([ssdo::variant(value)])
            .chain(blur::variants(value))
            .chain([
                temporal::variant(value, false),
                temporal::variant(value, true),
            ])
        {
            // The downsample does not depend on the value.
            if !variants.contains(&variant) {
                variants.push(variant);
            }
        }
    }
    for variant in variants {
        set.add_compute(variant, &ao_layout)?;
    }
    environment::build_pipelines(set, gpu)
}

/// One sampled input of an AO pass: binding, image, sampler.
type Sampled = (u32, Handle<Image>, vk::Sampler);

/// What an AO compute pass dispatches: its push constants, whose `size` is
/// the pixel grid, the block of it each workgroup covers (8×8 pixels, one
/// per invocation, unless the shader says otherwise), and for a pass that
/// traces rays, what it traces against.
#[derive(Debug, Clone, Copy)]
struct Dispatch {
    push: AoPush,
    pixels_per_group: [u32; 2],
    rays: Option<RayBindings>,
}

impl From<AoPush> for Dispatch {
    fn from(push: AoPush) -> Self {
        Self {
            push,
            pixels_per_group: [8, 8],
            rays: None,
        }
    }
}

/// Adds one AO compute pass over `size` pixels: declares `sampled` as
/// compute-sampled reads and `outputs` as storage writes, binds them and
/// the frame uniforms, pushes the push constants and dispatches workgroups
/// over the pixels. Returns the written versions of `outputs`, in order.
#[allow(clippy::too_many_arguments)]
fn compute_pass<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    pipelines: &'a PipelineSet,
    name: &str,
    variant: ShaderVariant,
    sampled: &[Sampled],
    outputs: &[(u32, Handle<Image>)],
    dispatch: impl Into<Dispatch>,
) -> Vec<Handle<Image>> {
    let Dispatch {
        push,
        pixels_per_group: [group_w, group_h],
        rays,
    } = dispatch.into();
    let mut pass = g.add_pass(name);
    let written: Vec<(u32, Handle<Image>)> = outputs
        .iter()
        .map(|&(b, h)| (b, pass.write(h, Access::ComputeStorageWrite)))
        .collect();
    for &(_, image, _) in sampled {
        pass.read(image, Access::ComputeSampled);
    }
    pass.read(frame.uniforms, Access::ComputeUniformBuffer);
    if let Some(r) = rays {
        r.declare_reads(&mut pass);
    }
    let sampled = sampled.to_vec();
    let storage = written.clone();
    let uniforms = frame.uniforms;
    let arena = frame.arena;
    pass.record(move |ctx| {
        let d = ctx.device;
        let (pipeline, set) = pipelines.with_set(&variant, arena)?;
        let mut writer = DescriptorWriter::new().buffer(
            0,
            vk::DescriptorType::UNIFORM_BUFFER,
            ctx.buffer(uniforms)?,
            0,
            vk::WHOLE_SIZE,
        );
        for &(b, image, sampler) in &sampled {
            writer = writer.sampled(b, ctx.image_view(image, None)?, sampler, ctx.layout(image)?);
        }
        for &(b, image) in &storage {
            writer = writer.storage_image(b, ctx.image_view(image, None)?);
        }
        if let Some(r) = rays {
            writer = r.write(ctx, writer)?;
        }
        writer.write(d, set);
        pipeline.bind(d, ctx.cmd);
        match rays {
            Some(r) => pipeline.bind_sets(d, ctx.cmd, &[set, r.textures]),
            None => pipeline.bind_sets(d, ctx.cmd, &[set]),
        }
        pipeline.push_constants(d, ctx.cmd, bytemuck::bytes_of(&push));
        // SAFETY: `ctx.cmd` is the frame's command buffer, recording while the executor runs this
        // pass, and the executor recorded the pass's barriers first; the compute pipeline and its
        // set (views of the pass's declared images and its uniforms) are bound above, and the
        // group counts cover the target size.
        unsafe {
            d.cmd_dispatch(
                ctx.cmd,
                push.size[0].div_ceil(group_w),
                push.size[1].div_ceil(group_h),
                1,
            )
        };
        Ok(())
    });
    written.into_iter().map(|(_, h)| h).collect()
}

/// What the AO passes of a frame produced.
#[derive(Debug, Clone, Copy)]
pub struct AoOutput {
    /// Ambient visibility (red) and bent normal (gba), full resolution,
    /// [`AMBIENT_VISIBILITY_FORMAT`].
    pub visibility: Handle<Image>,
    /// SSDO's irradiance (RGBA16F), full resolution.
    pub irradiance: Option<Handle<Image>>,
}

/// Adds this frame's ambient-light passes and fills the ambient part of
/// `inputs`: the environment's SH coefficients, the ambient parameters and,
/// when a method is on, the AO (or SSDO) result. Call after the shadow
/// resolve (SSDO's bounce lights with `inputs.shadow_mask`) and before the
/// lighting pass. With `floor`, also the AO floor ([`ssao::floor`]).
#[allow(clippy::too_many_arguments)]
pub fn ambient<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    gbuffer: &GBuffer,
    environment: &'a Environment,
    settings: &AoSettings,
    inputs: &mut LightingInputs,
    pipelines: &'a PipelineSet,
    floor: bool,
    history: Option<temporal::TemporalFrame>,
    rays: Option<RayBindings>,
) -> Option<AoOutput> {
    inputs.environment_sh = Some(environment.import_sh(g));
    inputs.ambient = settings.ambient_params();
    let output = occlusion(
        g,
        frame,
        gbuffer,
        environment,
        settings,
        *inputs,
        pipelines,
        floor,
        history,
        rays,
    )?;
    inputs.ambient_visibility = Some(output.visibility);
    inputs.ssdo_irradiance = output.irradiance;
    Some(output)
}

/// Adds the passes of `settings.method` (none for [`AoMethod::Off`]).
/// `inputs` gives SSDO's direct-light pass its shadow mask. With `floor`,
/// also the AO floor ([`ssao::floor`]). With `history` (settings that
/// [`AoSettings::accumulates`]), the estimate is blended into it before
/// the blur ([`temporal::accumulate`]). `rays` is what
/// [`AoMethod::RayTraced`] traces against.
#[allow(clippy::too_many_arguments)]
pub fn occlusion<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    gbuffer: &GBuffer,
    environment: &'a Environment,
    settings: &AoSettings,
    inputs: LightingInputs,
    pipelines: &'a PipelineSet,
    floor: bool,
    history: Option<temporal::TemporalFrame>,
    rays: Option<RayBindings>,
) -> Option<AoOutput> {
    if settings.method == AoMethod::Off {
        return None;
    }
    let (work, work_size) = blur::surface(
        g,
        frame,
        gbuffer,
        settings.half_resolution,
        pipelines,
        settings,
    );
    if floor {
        ssao::floor(g, frame, work, work_size, settings, pipelines);
    }
    let (mut visibility, mut irradiance) = match settings.method {
        AoMethod::Ssdo => {
            let direct = (settings.bounce > 0.0).then(|| {
                crate::lighting::lighting(
                    g,
                    frame,
                    gbuffer,
                    LightingInputs {
                        shadow_mask: inputs.shadow_mask,
                        direct_light: inputs.direct_light,
                        light_lists: inputs.light_lists,
                        no_ambient: true,
                        ..LightingInputs::default()
                    },
                    pipelines,
                )
            });
            let (vis, e) = ssdo::ssdo(
                g,
                frame,
                work,
                work_size,
                direct,
                gbuffer,
                environment,
                settings,
                pipelines,
            );
            (vis, Some(e))
        }
        // Refused without ray queries (`Renderer::prepare`): frames that
        // get here have the bindings.
        AoMethod::RayTraced => (
            rtao::rtao(g, frame, work, work_size, settings, pipelines, rays?),
            None,
        ),
        method => (
            ssao::ssao(g, frame, work, work_size, method, settings, pipelines),
            None,
        ),
    };
    if let Some(history) = history {
        (visibility, irradiance) = temporal::accumulate(
            g,
            frame,
            gbuffer.motion,
            work.surface,
            work_size,
            (visibility, irradiance),
            history,
            work.value,
            settings,
            pipelines,
        );
    }
    if settings.blur {
        for axis in 0..2 {
            (visibility, irradiance) = blur::blur(
                g,
                frame,
                work,
                work_size,
                (visibility, irradiance),
                axis,
                settings,
                pipelines,
            );
        }
    }
    if settings.half_resolution {
        (visibility, irradiance) = blur::upsample(
            g,
            frame,
            gbuffer,
            work,
            (visibility, irradiance),
            settings,
            pipelines,
        );
    }
    Some(AoOutput {
        visibility,
        irradiance,
    })
}

/// A new full- or working-resolution AO image of `format`.
fn ao_image(g: &mut Graph<'_>, name: &str, format: vk::Format, size: (u32, u32)) -> Handle<Image> {
    g.create_image(name, ImageDesc::d2(format, size.0, size.1))
}

/// What the AO passes hand to each other and to the lighting pass per pixel
/// (shader defines `AO_BENT_NORMAL`, `AO_VALUE_FORMAT`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum AoValue {
    /// Visibility in red and the world bent normal (× 0.5 + 0.5) in green,
    /// blue and alpha: [`AMBIENT_VISIBILITY_FORMAT`].
    WithBentNormal,
    /// Visibility alone, R16F: a quarter of the bytes each pass stores and
    /// loads, and no bent normal computed or filtered. Needs storage images
    /// in the extended formats.
    Visibility,
}

impl AoValue {
    /// The value for `settings` on a device with or without storage images
    /// in the extended formats: the bent normal travels only when the
    /// lighting uses it; without the formats it always does (the passes then
    /// compute a bent normal nobody reads, which is only slower).
    pub fn choose(settings: &AoSettings, extended_storage_formats: bool) -> Self {
        if settings.ambient_params().bent_normal || !extended_storage_formats {
            Self::WithBentNormal
        } else {
            Self::Visibility
        }
    }

    /// The value for `settings` on `gpu` ([`AoValue::choose`] with its
    /// features).
    pub fn for_device(settings: &AoSettings, gpu: &Gpu) -> Self {
        Self::choose(settings, gpu.info().features.storage_image_extended_formats)
    }

    /// The values the passes can use on `gpu`.
    pub fn available(gpu: &Gpu) -> Vec<Self> {
        if gpu.info().features.storage_image_extended_formats {
            vec![Self::WithBentNormal, Self::Visibility]
        } else {
            vec![Self::WithBentNormal]
        }
    }

    /// The images' format.
    pub fn format(self) -> vk::Format {
        match self {
            Self::WithBentNormal => AMBIENT_VISIBILITY_FORMAT,
            Self::Visibility => vk::Format::R16_SFLOAT,
        }
    }

    /// The shader defines that select it.
    pub fn defines(self) -> [(&'static str, &'static str); 2] {
        match self {
            Self::WithBentNormal => [("AO_BENT_NORMAL", "1"), ("AO_VALUE_FORMAT", "rgba16f")],
            Self::Visibility => [("AO_BENT_NORMAL", "0"), ("AO_VALUE_FORMAT", "r16f")],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bent_normal_travels_only_when_the_lighting_uses_it() {
        let hemisphere = AoSettings::with_method(AoMethod::Hemisphere);
        let without = AoSettings {
            bent_normals: false,
            ..hemisphere.clone()
        };
        let disc = AoSettings::with_method(AoMethod::Disc);
        assert_eq!(AoValue::choose(&hemisphere, true), AoValue::WithBentNormal);
        assert_eq!(AoValue::choose(&without, true), AoValue::Visibility);
        assert_eq!(AoValue::choose(&disc, true), AoValue::Visibility);
        // Without R16F storage images one layout serves every case.
        for s in [&hemisphere, &without, &disc] {
            assert_eq!(AoValue::choose(s, false), AoValue::WithBentNormal);
        }
        assert_eq!(AoValue::Visibility.format(), vk::Format::R16_SFLOAT);
    }

    #[test]
    fn defaults_validate_and_bad_values_are_named() {
        assert!(AoSettings::default().validate().is_ok());
        for method in AoMethod::ALL {
            assert!(AoSettings::with_method(method).validate().is_ok());
        }
        let bad = |s: AoSettings| match s.validate() {
            Err(PassesError::InvalidSetting { name, .. }) => name,
            other => panic!("expected an invalid setting, got {other:?}"),
        };
        let s = AoSettings::default;
        assert_eq!(bad(AoSettings { samples: 3, ..s() }), "ao.samples");
        assert_eq!(bad(AoSettings { samples: 65, ..s() }), "ao.samples");
        assert_eq!(bad(AoSettings { radius: 0.0, ..s() }), "ao.radius");
        assert_eq!(
            bad(AoSettings {
                radius: f32::NAN,
                ..s()
            }),
            "ao.radius"
        );
        assert_eq!(bad(AoSettings { slices: 0, ..s() }), "ao.slices");
        assert_eq!(
            bad(AoSettings {
                samples: 4,
                slices: 3,
                ..s()
            }),
            "ao.slices"
        );
        assert_eq!(
            bad(AoSettings {
                bounce: -1.0,
                ..s()
            }),
            "ao.bounce"
        );
        assert_eq!(
            bad(AoSettings {
                ray_jitter: 1.5,
                ..s()
            }),
            "ao.ray_jitter"
        );
        assert_eq!(
            bad(AoSettings {
                ray_points: 0,
                ..s()
            }),
            "ao.ray_points"
        );
        assert_eq!(
            bad(AoSettings {
                sky_intensity: f32::INFINITY,
                ..s()
            }),
            "ao.sky_intensity"
        );
    }

    #[test]
    fn settings_round_trip_through_serde() {
        let s = AoSettings {
            method: AoMethod::Horizon,
            samples: 32,
            half_resolution: true,
            ambient: AmbientSource::Uniform,
            ..AoSettings::default()
        };
        let json = serde_json::to_string(&s).unwrap();
        assert!(json.contains("\"horizon\""), "{json}");
        assert_eq!(serde_json::from_str::<AoSettings>(&json).unwrap(), s);
        // Missing fields take their defaults.
        let partial: AoSettings = serde_json::from_str(r#"{"method":"ssdo"}"#).unwrap();
        assert_eq!(partial, AoSettings::with_method(AoMethod::Ssdo));
    }

    #[test]
    fn push_constants_fit_the_layout() {
        assert_eq!(std::mem::size_of::<AoPush>(), 32);
    }
}
