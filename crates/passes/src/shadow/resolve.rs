//! Screen-space shadow resolve (shaders/shadow_resolve.glsl): for each
//! visible pixel and each light, project into the light's tile and filter
//! the comparison. Output: a mask of RGBA8 layers, light `i` in layer
//! `i / 4`, channel `i % 4`. Each (filter, bias) pair is one shader variant,
//! built when first needed (or all up front by the benchmark). The benchmark's floor variant reads the same G-buffer and writes the
//! same mask with no lookup at all.

use super::settings::{BiasMode, ContactShadowSettings, MomentSettings, ShadowFilter, MAX_TAPS};
use crate::frame_inputs::FrameInputs;
use crate::gbuffer::GBuffer;
use crate::lighting::LightingInputs;
use crate::pipelines::{binding, PipelineSet, ShaderVariant};
use crate::ray_scene::RayBindings;
use crate::PassesError;
use penumbra_device::ash::vk;
use penumbra_device::{DescriptorWriter, Gpu, PipelineLayout};
use penumbra_frame::{
    Access, Buffer, BufferDesc, Graph, Handle, Image, ImageDesc, PassBuilder, PassContext,
};
use std::sync::Arc;

/// Format of the shadow mask.
pub const MASK_FORMAT: vk::Format = vk::Format::R8G8B8A8_UNORM;

/// Format of the summed direct light ([`resolve_direct`]): the HDR format.
pub const DIRECT_FORMAT: vk::Format = crate::lighting::HDR_FORMAT;

/// What a resolve writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ResolveOutput {
    /// One visibility per light: the mask of RGBA8 layers.
    Mask,
    /// The direct irradiance of all lights times their visibility, summed
    /// per pixel (one RGBA16F image, whatever the number of lights).
    Direct,
    /// That sum shaded with the base colour and the ambient term (the
    /// environment, with `ao` times the ambient visibility): the frame's
    /// HDR radiance, so that no lighting pass is needed
    /// ([`resolve_radiance`]).
    Radiance {
        /// Whether the ambient term reads the AO pass's visibility.
        ao: bool,
    },
}

impl ResolveOutput {
    /// Every output, for building all variants up front.
    pub const ALL: [ResolveOutput; 4] = [
        ResolveOutput::Mask,
        ResolveOutput::Direct,
        ResolveOutput::Radiance { ao: false },
        ResolveOutput::Radiance { ao: true },
    ];

    /// The mask where a pass reads it, else the shaded radiance where the
    /// resolve shades the pixels itself (reading the AO's visibility when
    /// `ao`), else the summed direct light.
    pub fn choose(mask_wanted: bool, shades: bool, ao: bool) -> Self {
        if mask_wanted {
            ResolveOutput::Mask
        } else if shades {
            ResolveOutput::Radiance { ao }
        } else {
            ResolveOutput::Direct
        }
    }
}

/// The subgroup operations the resolve can use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Subgroups {
    /// Arithmetic: adaptive filters count without a workgroup barrier.
    pub arithmetic: bool,
    /// Votes: adaptive PCSS decides unanimous lit and umbra regions per
    /// subgroup; without them it runs the full kernels everywhere.
    pub vote: bool,
}

impl Subgroups {
    /// What `gpu` offers in compute shaders.
    pub fn of(gpu: &Gpu) -> Self {
        let limits = &gpu.info().limits;
        Self {
            arithmetic: limits.subgroup_arithmetic_compute,
            vote: limits.subgroup_vote_compute,
        }
    }
}

/// Widest PCSS kernel radius in texels (the shader's `MAX_KERNEL_TEXELS`,
/// passed to it as that define): bounds the cost.
pub const MAX_KERNEL_TEXELS: f32 = 24.0;

/// How far from a lookup's centre `filter` reads, in texels: its widest
/// kernel radius plus 1.5 (the 2x2 footprint and rounding), as the resolve
/// shader computes it. A cube face widened by at least this much beyond the
/// directions it owns ([`cube_face_guard_texels`]) lets its taps use the
/// whole tile; any other view clamps them this far inside.
pub fn filter_reach_texels(filter: ShadowFilter, filter_radius: f32) -> f32 {
    let radius = match filter {
        ShadowFilter::Off | ShadowFilter::Hard | ShadowFilter::Hw2x2 => 0.0,
        ShadowFilter::Grid { size } => (size / 2) as f32,
        ShadowFilter::Poisson { .. }
        | ShadowFilter::Jittered { .. }
        | ShadowFilter::Adaptive { .. } => filter_radius.max(0.0),
        ShadowFilter::Pcss { .. } | ShadowFilter::Hybrid { .. } => MAX_KERNEL_TEXELS,
        // One bilinear lookup; the prefilter stays inside the tile.
        ShadowFilter::Moments { .. } => 0.0,
        // No map is read.
        ShadowFilter::RayTraced { .. } => 0.0,
    };
    radius + 1.5
}

/// How many texels a point light's cube faces are widened by beyond the
/// directions they own, for `filter` (see [`super::views::cube_face_fov`]).
///
/// PCSS gets its whole reach: its kernels reach 25 texels, and clamped
/// into a narrower band near a face edge they compare the receiver's plane
/// with other surfaces and find false blockers (full umbrae). The
/// fixed-radius filters keep a two-texel margin: they reach at most a texel
/// or so past it, and widening costs every texel of the face resolution
/// (Poisson 16 on `room` at 128 px: MAE 0.052 with the margin against 0.056
/// widened by its reach).
pub fn cube_face_guard_texels(filter: ShadowFilter, filter_radius: f32) -> f32 {
    match filter {
        ShadowFilter::Pcss { .. } | ShadowFilter::Hybrid { .. } => {
            filter_reach_texels(filter, filter_radius)
        }
        _ => 2.0,
    }
}

/// What selects a resolve variant besides its output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResolveKey {
    /// The filter.
    pub filter: ShadowFilter,
    /// The bias mode.
    pub bias: BiasMode,
    /// The subgroup operations the device has.
    pub subgroups: Subgroups,
    /// Whether tiled light lists ([`crate::light_lists`]) are read.
    pub light_lists: bool,
    /// Samples of the contact-shadow march (0: none).
    pub contact_steps: u32,
    /// Whether the hybrid also writes which lookups it traced (the
    /// `traced` debug view).
    pub traced_output: bool,
}

/// The resolve variant of `key` writing `output`.
pub fn variant(key: ResolveKey, output: ResolveOutput) -> ShaderVariant {
    let ResolveKey {
        filter,
        bias,
        subgroups,
        light_lists,
        contact_steps,
        traced_output,
    } = key;
    let mut defines: Vec<(String, String)> = filter
        .defines()
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
    defines.push(("BIAS_MODE".into(), bias.define().into()));
    defines.push((
        "MAX_KERNEL_TEXELS".into(),
        format!("{MAX_KERNEL_TEXELS:.1}"),
    ));
    defines.push((
        "SUBGROUP_COUNTING".into(),
        u32::from(subgroups.arithmetic).to_string(),
    ));
    defines.push((
        "SUBGROUP_VOTE".into(),
        u32::from(subgroups.vote).to_string(),
    ));
    defines.push(("LIGHT_LISTS".into(), u32::from(light_lists).to_string()));
    if contact_steps > 0 {
        defines.push(("CONTACT_STEPS".into(), contact_steps.to_string()));
    }
    match output {
        ResolveOutput::Direct => defines.push(("OUTPUT_DIRECT".into(), "1".into())),
        ResolveOutput::Radiance { ao } => {
            defines.push(("OUTPUT_DIRECT".into(), "2".into()));
            if ao {
                defines.push(("HAS_AO".into(), "1".into()));
            }
        }
        ResolveOutput::Mask => mask_defines(&mut defines, filter, traced_output),
    }
    ShaderVariant {
        file: "shadow_resolve.glsl",
        defines,
    }
}

/// The defines of the mask output: the hybrid's traced lookups and its
/// deferred tracing.
fn mask_defines(defines: &mut Vec<(String, String)>, filter: ShadowFilter, traced_output: bool) {
    if traced_output {
        defines.push(("TRACED_OUTPUT".into(), "1".into()));
    }
    if defers_tracing(filter) {
        defines.push(("DEFER_TRACING".into(), "1".into()));
    }
}

/// Whether the mask resolve of `filter` lists the lookups it traces for a
/// pass of their own ([`DeferredStage`]) instead of tracing them in place:
/// the hybrid's. On a SIMD device a lane that traces holds up every lane
/// of its row; listed, the traced lookups fill whole rows.
pub fn defers_tracing(filter: ShadowFilter) -> bool {
    matches!(filter, ShadowFilter::Hybrid { .. })
}

/// The passes that trace what the mask resolve listed
/// ([`defers_tracing`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DeferredStage {
    /// One invocation turns the list's length into stage 2's dispatch.
    Dispatch,
    /// Traces the listed lookups into the mask, 64 per workgroup.
    Trace,
}

/// The variant of `key`'s deferred `stage` (the mask resolve's defines, so
/// that both trace alike).
pub fn deferred_variant(key: ResolveKey, stage: DeferredStage) -> ShaderVariant {
    let mut v = variant(key, ResolveOutput::Mask);
    let number = match stage {
        DeferredStage::Dispatch => "1",
        DeferredStage::Trace => "2",
    };
    v.defines.push(("DEFERRED_STAGE".into(), number.into()));
    v
}

/// The floor variant: the same G-buffer reads and mask writes, no lookup.
pub fn floor_variant() -> ShaderVariant {
    ShaderVariant::new("shadow_resolve.glsl", &[("FLOOR", "1")])
}

/// Words of the resolve's push constants (see the shader's `Push`).
const PUSH_WORDS: usize = 12;

/// Bytes of the resolve's push constants.
const PUSH_BYTES: u32 = PUSH_WORDS as u32 * 4;

/// The resolve layout (see the shader's bindings) with [`PUSH_BYTES`] of push constants.
pub fn layout(gpu: &Gpu) -> Result<Arc<PipelineLayout>, PassesError> {
    Ok(Arc::new(PipelineLayout::new(
        gpu,
        "shadow_resolve.layout",
        &[&set0_bindings(gpu)],
        PUSH_BYTES,
    )?))
}

/// The layout of the variants that trace rays ([`ShadowFilter::traces_rays`]):
/// the resolve's set 0 with what alpha-masked casters are tested with
/// (bindings 15–18: the meshes' and materials' records, the scene's indices
/// and attributes) and the deferred lookups (19–21: their list, its length
/// and the dispatch that traces them), and set 1, the scene's
/// `texture_count` textures.
pub fn traced_layout(gpu: &Gpu, texture_count: u32) -> Result<Arc<PipelineLayout>, PassesError> {
    let c = vk::ShaderStageFlags::COMPUTE;
    let storage = vk::DescriptorType::STORAGE_BUFFER;
    let mut set0 = set0_bindings(gpu);
    set0.extend((15..=21).map(|b| binding(b, storage, c)));
    let textures = [
        binding(0, vk::DescriptorType::COMBINED_IMAGE_SAMPLER, c).descriptor_count(texture_count)
    ];
    Ok(Arc::new(PipelineLayout::new(
        gpu,
        "shadow_resolve.traced.layout",
        &[&set0, &textures],
        PUSH_BYTES,
    )?))
}

/// Set 0 of the resolve (see the shader's bindings).
fn set0_bindings(gpu: &Gpu) -> Vec<vk::DescriptorSetLayoutBinding<'static>> {
    let c = vk::ShaderStageFlags::COMPUTE;
    let sampler = vk::DescriptorType::COMBINED_IMAGE_SAMPLER;
    let storage = vk::DescriptorType::STORAGE_BUFFER;
    let bindings = [
        binding(0, vk::DescriptorType::UNIFORM_BUFFER, c),
        binding(1, storage, c),
        binding(2, storage, c),
        binding(3, sampler, c),
        binding(4, sampler, c),
        binding(5, sampler, c),
        binding(6, sampler, c),
        binding(7, vk::DescriptorType::STORAGE_IMAGE, c),
        binding(8, storage, c),
        binding(9, storage, c),
        binding(10, storage, c),
        binding(11, storage, c),
        binding(12, sampler, c),
        binding(14, vk::DescriptorType::STORAGE_IMAGE, c),
        binding(22, sampler, c),
        binding(23, sampler, c),
        binding(24, storage, c),
    ];
    // The scene's acceleration structure (ray-traced filters), a type that
    // exists only where ray queries do.
    let mut bindings = bindings.to_vec();
    if gpu.info().features.ray_query {
        bindings.push(binding(
            13,
            vk::DescriptorType::ACCELERATION_STRUCTURE_KHR,
            c,
        ));
    }
    bindings
}

/// Builds the variants of `key` unless they exist, both outputs, and the
/// floor.
pub fn ensure_pipeline(
    set: &mut PipelineSet,
    layout: &Arc<PipelineLayout>,
    key: ResolveKey,
) -> Result<(), PassesError> {
    set.add_compute(floor_variant(), layout)?;
    for output in ResolveOutput::ALL {
        set.add_compute(variant(key, output), layout)?;
    }
    if defers_tracing(key.filter) {
        for stage in [DeferredStage::Dispatch, DeferredStage::Trace] {
            set.add_compute(deferred_variant(key, stage), layout)?;
        }
    }
    Ok(())
}

/// A Poisson disk of [`MAX_TAPS`] points in the unit disk, deterministic.
/// The first four are spread one per quadrant (the adaptive probes); the
/// rest are dart-thrown with a minimum distance that relaxes until all fit,
/// so any prefix of the list is itself well spread.
pub fn poisson_disk() -> Vec<[f32; 2]> {
    let mut points: Vec<[f32; 2]> =
        vec![[0.55, 0.25], [-0.25, 0.55], [-0.55, -0.25], [0.25, -0.55]];
    let mut state = 0x9e37_79b9u32;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 17;
        state ^= state << 5;
        state as f32 / u32::MAX as f32
    };
    let mut min_distance = 0.35f32;
    let mut failures = 0;
    while points.len() < MAX_TAPS as usize {
        let (x, y) = (next() * 2.0 - 1.0, next() * 2.0 - 1.0);
        if x * x + y * y > 1.0 {
            continue;
        }
        let far_enough = points
            .iter()
            .all(|p| (p[0] - x).powi(2) + (p[1] - y).powi(2) >= min_distance * min_distance);
        if far_enough {
            points.push([x, y]);
            failures = 0;
        } else {
            failures += 1;
            if failures > 200 {
                min_distance *= 0.9;
                failures = 0;
            }
        }
    }
    points
}

/// What the resolve reads besides the G-buffer.
#[derive(Debug, Clone, Copy)]
pub struct ResolveInputs {
    /// The shadow atlas.
    pub atlas: Handle<Image>,
    /// Side of the atlas in texels.
    pub atlas_size: u32,
    /// `ShadowView[]`.
    pub views: Handle<Buffer>,
    /// `ShadowLight[]`, one per light of the frame.
    pub lights: Handle<Buffer>,
    /// The Poisson disk (`vec2[MAX_TAPS]`).
    pub poisson: Handle<Buffer>,
    /// Two counters (full-kernel lookups, all lookups) of adaptive filters.
    pub counters: Handle<Buffer>,
    /// Number of lights.
    pub light_count: u32,
    /// Filter.
    pub filter: ShadowFilter,
    /// Kernel radius in texels (Poisson, jittered, adaptive).
    pub filter_radius: f32,
    /// Bias mode.
    pub bias: BiasMode,
    /// The subgroup operations the variant uses.
    pub subgroups: Subgroups,
    /// Tiled light lists ([`crate::light_lists`]): only listed lights are
    /// looked up.
    pub light_lists: Option<Handle<Buffer>>,
    /// Contact shadows.
    pub contact: ContactShadowSettings,
    /// The moment atlas a filterable map reads, with its settings.
    pub moments: Option<(Handle<Image>, MomentSettings)>,
    /// What filters that trace rays read ([`crate::ray_scene`]).
    pub rays: Option<RayBindings>,
    /// Whether the hybrid writes which lookups it traced.
    pub traced_output: bool,
}

impl ResolveInputs {
    /// The variant key of these inputs.
    pub fn key(&self) -> ResolveKey {
        ResolveKey {
            filter: self.filter,
            bias: self.bias,
            subgroups: self.subgroups,
            light_lists: self.light_lists.is_some(),
            contact_steps: self.contact.shader_steps(),
            traced_output: self.traced_output,
        }
    }
}

/// Adds the resolve pass (and with `floor` its floor, `shadow.resolve.floor`,
/// writing a mask of its own); returns the shadow mask and, with
/// [`ResolveInputs::traced_output`], the hybrid's traced lookups (laid out
/// like the mask, 1 where traced).
pub fn resolve<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    gbuffer: &GBuffer,
    inputs: ResolveInputs,
    pipelines: &'a PipelineSet,
    floor: bool,
) -> (Handle<Image>, Option<Handle<Image>>) {
    if floor {
        let (floor_mask, _) = resolve_pass(g, frame, gbuffer, inputs, pipelines, Pass::Floor);
        g.mark_output(floor_mask);
    }
    resolve_pass(g, frame, gbuffer, inputs, pipelines, Pass::Mask)
}

/// Adds the resolve that writes no mask: each pixel's lights (those in its
/// light list that reach it) are looked up and their shadowed irradiance
/// summed into one image ([`DIRECT_FORMAT`]) that the lighting pass reads
/// instead of evaluating the lights. A frame with many lights then stores
/// one image instead of a layer per four lights.
pub fn resolve_direct<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    gbuffer: &GBuffer,
    inputs: ResolveInputs,
    pipelines: &'a PipelineSet,
) -> Handle<Image> {
    resolve_pass(g, frame, gbuffer, inputs, pipelines, Pass::Direct).0
}

/// Adds the resolve that shades its pixels itself: the direct light as
/// [`resolve_direct`] sums it, times the base colour, plus the ambient term
/// of `lighting` (the lighting pass's inputs: the environment's SH, the
/// ambient parameters and, where given, the AO pass's visibility). Returns
/// the frame's HDR radiance ([`crate::lighting::HDR_FORMAT`]): no lighting
/// pass is needed, and no direct-light image is stored and read again.
/// `lighting` must not ask for SSDO or for no ambient term (the lighting
/// pass handles those), and must carry the environment's SH.
pub fn resolve_radiance<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    gbuffer: &GBuffer,
    inputs: ResolveInputs,
    lighting: &LightingInputs,
    pipelines: &'a PipelineSet,
) -> Result<Handle<Image>, PassesError> {
    let shading = Shading::of(gbuffer, lighting)?;
    Ok(resolve_pass(
        g,
        frame,
        gbuffer,
        inputs,
        pipelines,
        Pass::Radiance(shading),
    )
    .0)
}

/// What the resolve that shades reads besides the resolve's own inputs:
/// the base colour (binding 22), the ambient visibility (23), the
/// environment's SH (24) and the ambient term's push constants.
#[derive(Clone, Copy, PartialEq, Eq)]
struct Shading {
    base_color: Handle<Image>,
    ambient_visibility: Option<Handle<Image>>,
    environment_sh: Handle<Buffer>,
    push: [u32; 2],
}

impl Shading {
    fn of(gbuffer: &GBuffer, lighting: &LightingInputs) -> Result<Self, PassesError> {
        let unsupported = |what: &str| PassesError::MissingInput {
            pass: "shadow.resolve".into(),
            input: what.into(),
        };
        if lighting.no_ambient || lighting.ssdo_irradiance.is_some() {
            return Err(unsupported(
                "an ambient term of its own (SSDO's is the lighting pass's)",
            ));
        }
        let environment_sh = lighting
            .environment_sh
            .ok_or_else(|| unsupported("environment SH coefficients"))?;
        let [flags, sky_intensity, _, _] = lighting.ambient.push_constants();
        Ok(Self {
            base_color: gbuffer.base_color,
            ambient_visibility: lighting.ambient_visibility,
            environment_sh,
            push: [flags, sky_intensity],
        })
    }

    fn output(&self) -> ResolveOutput {
        ResolveOutput::Radiance {
            ao: self.ambient_visibility.is_some(),
        }
    }

    fn declare_reads(&self, pass: &mut PassBuilder<'_, '_>) {
        pass.read(self.base_color, Access::ComputeSampled);
        if let Some(ao) = self.ambient_visibility {
            pass.read(ao, Access::ComputeSampled);
        }
        pass.read(self.environment_sh, Access::ComputeStorageRead);
    }

    fn write(
        &self,
        ctx: &PassContext<'_>,
        writer: DescriptorWriter,
        sampler: vk::Sampler,
    ) -> Result<DescriptorWriter, PassesError> {
        let base = self.base_color;
        let mut writer = writer
            .sampled(22, ctx.image_view(base, None)?, sampler, ctx.layout(base)?)
            .buffer(
                24,
                vk::DescriptorType::STORAGE_BUFFER,
                ctx.buffer(self.environment_sh)?,
                0,
                vk::WHOLE_SIZE,
            );
        if let Some(ao) = self.ambient_visibility {
            writer = writer.sampled(23, ctx.image_view(ao, None)?, sampler, ctx.layout(ao)?);
        }
        Ok(writer)
    }
}

/// Which of the resolve's passes to add.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Pass {
    Mask,
    Direct,
    Radiance(Shading),
    Floor,
}

fn resolve_pass<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    gbuffer: &GBuffer,
    inputs: ResolveInputs,
    pipelines: &'a PipelineSet,
    which: Pass,
) -> (Handle<Image>, Option<Handle<Image>>) {
    let (w, h) = frame.size;
    let floor = which == Pass::Floor;
    let filtered = |output| variant(inputs.key(), output);
    let (name, variant, output, layers) = match which {
        Pass::Floor => (
            "shadow.resolve.floor",
            floor_variant(),
            ResolveOutput::Mask,
            mask_layers(inputs.light_count),
        ),
        Pass::Mask => (
            "shadow.resolve",
            filtered(ResolveOutput::Mask),
            ResolveOutput::Mask,
            mask_layers(inputs.light_count),
        ),
        Pass::Direct => (
            "shadow.resolve",
            filtered(ResolveOutput::Direct),
            ResolveOutput::Direct,
            1,
        ),
        Pass::Radiance(shading) => (
            "shadow.resolve",
            filtered(shading.output()),
            shading.output(),
            1,
        ),
    };
    let shading = match which {
        Pass::Radiance(shading) => Some(shading),
        _ => None,
    };
    let desc = match output {
        ResolveOutput::Mask => ImageDesc::d2(MASK_FORMAT, w, h).with_layers(layers),
        ResolveOutput::Direct | ResolveOutput::Radiance { .. } => {
            ImageDesc::d2(DIRECT_FORMAT, w, h)
        }
    };
    let suffix = match output {
        ResolveOutput::Mask => "mask",
        ResolveOutput::Direct => "direct",
        ResolveOutput::Radiance { .. } => "hdr",
    };
    let target = g.create_image(format!("{name}.{suffix}"), desc);
    let traced = (which == Pass::Mask && inputs.traced_output).then(|| {
        let desc = ImageDesc::d2(MASK_FORMAT, w, h).with_layers(layers);
        g.create_image(format!("{name}.traced"), desc)
    });
    let rays = inputs.rays.filter(|_| !floor);
    // The hybrid's mask resolve lists what it leaves to trace.
    let deferred = (which == Pass::Mask && defers_tracing(inputs.filter) && rays.is_some())
        .then(|| DeferredList::new(g, frame.size));
    let mut pass = g.add_pass(name);
    let target = pass.write(target, Access::ComputeStorageWrite);
    let traced = traced.map(|t| pass.write(t, Access::ComputeStorageWrite));
    let deferred = deferred.map(|list| DeferredList {
        count: pass.write(list.count, Access::ComputeStorageReadWrite),
        items: pass.write(list.items, Access::ComputeStorageWrite),
    });
    pass.read(gbuffer.depth, Access::ComputeSampled);
    pass.read(gbuffer.normal, Access::ComputeSampled);
    pass.read(inputs.atlas, Access::ComputeSampled);
    let moments = inputs.moments.filter(|_| !floor);
    if let Some((moment_atlas, _)) = moments {
        pass.read(moment_atlas, Access::ComputeSampled);
    }
    pass.read(frame.uniforms, Access::ComputeUniformBuffer);
    pass.read(inputs.views, Access::ComputeStorageRead);
    pass.read(inputs.lights, Access::ComputeStorageRead);
    pass.read(inputs.poisson, Access::ComputeStorageRead);
    // The floor does not count, nor read lists.
    let counters = (!floor).then(|| pass.write(inputs.counters, Access::ComputeStorageReadWrite));
    let light_lists = inputs.light_lists.filter(|_| !floor);
    if let Some(lists) = light_lists {
        pass.read(lists, Access::ComputeStorageRead);
    }
    let frame_lights = (output != ResolveOutput::Mask).then_some(frame.lights);
    if let Some(lights) = frame_lights {
        pass.read(lights, Access::ComputeStorageRead);
    }
    if let Some(shading) = &shading {
        shading.declare_reads(&mut pass);
    }
    if let Some(r) = rays {
        r.declare_reads(&mut pass);
    }
    let push = push_words(&inputs, layers, moments, rays, shading.map(|s| s.push));
    let shared = SharedBindings::of(frame, gbuffer, &inputs);
    let arena = frame.arena;
    let nearest = frame.samplers.nearest.raw();
    let compare = frame.samplers.compare.raw();
    let linear = frame.samplers.linear.raw();
    pass.record(move |ctx| {
        let d = ctx.device;
        let (pipeline, set) = pipelines.with_set(&variant, arena)?;
        let atlas_view = ctx.image_view(inputs.atlas, None)?;
        let atlas_layout = ctx.layout(inputs.atlas)?;
        let storage = vk::DescriptorType::STORAGE_BUFFER;
        let mut writer = DescriptorWriter::new();
        for (binding, buffer) in [(9, counters), (10, light_lists), (11, frame_lights)] {
            if let Some(buffer) = buffer {
                writer = writer.buffer(binding, storage, ctx.buffer(buffer)?, 0, vk::WHOLE_SIZE);
            }
        }
        if let Some((moment_atlas, _)) = moments {
            let view = ctx.image_view(moment_atlas, None)?;
            writer = writer.sampled(12, view, linear, ctx.layout(moment_atlas)?);
        }
        if let Some(r) = rays {
            writer = r.write(ctx, writer)?;
        }
        if let Some(traced) = traced {
            writer = writer.storage_image(14, ctx.image_array_view(traced)?);
        }
        if let Some(list) = deferred {
            writer = list.write(ctx, writer)?;
        }
        if let Some(shading) = &shading {
            writer = shading.write(ctx, writer, nearest)?;
        }
        let target_view = match output {
            ResolveOutput::Mask => ctx.image_array_view(target)?,
            ResolveOutput::Direct | ResolveOutput::Radiance { .. } => {
                ctx.image_view(target, None)?
            }
        };
        shared
            .write(ctx, writer)?
            .sampled(5, atlas_view, compare, atlas_layout)
            .sampled(6, atlas_view, nearest, atlas_layout)
            .storage_image(7, target_view)
            .buffer(8, storage, ctx.buffer(inputs.poisson)?, 0, vk::WHOLE_SIZE)
            .write(d, set);
        pipeline.bind(d, ctx.cmd);
        match rays {
            Some(r) => pipeline.bind_sets(d, ctx.cmd, &[set, r.textures]),
            None => pipeline.bind_sets(d, ctx.cmd, &[set]),
        }
        pipeline.push_constants(d, ctx.cmd, bytemuck::cast_slice(&push));
        // SAFETY: `ctx.cmd` is the frame's command buffer, recording while the executor runs this
        // pass, and the executor recorded the pass's barriers first; the compute pipeline and its
        // set (the declared G-buffer, atlas, output and buffers) are bound above; the group counts
        // cover the output's `w`×`h`×`layers`.
        unsafe { d.cmd_dispatch(ctx.cmd, w.div_ceil(8), h.div_ceil(8), layers) };
        Ok(())
    });
    let target = match (deferred, rays) {
        (Some(list), Some(rays)) => {
            let stages = DeferredPasses {
                key: inputs.key(),
                list,
                rays,
                shared,
                push,
            };
            stages.add(g, frame, pipelines, target)
        }
        _ => target,
    };
    (target, traced)
}

/// The resolve's push constants (the shader's `Push`); `shading` is the
/// ambient term's flags and sky scale where the resolve shades.
fn push_words(
    inputs: &ResolveInputs,
    layers: u32,
    moments: Option<(Handle<Image>, MomentSettings)>,
    rays: Option<RayBindings>,
    shading: Option<[u32; 2]>,
) -> [u32; PUSH_WORDS] {
    let [shading_flags, sky_intensity] = shading.unwrap_or([0; 2]);
    let (exponents, bleed_reduction) = match (moments, inputs.filter.moments()) {
        (Some((_, m)), Some((_, bits))) => (m.clamped_exponents(bits), m.bleed_reduction),
        _ => ([0.0; 2], 0.0),
    };
    [
        inputs.light_count,
        layers,
        (inputs.atlas_size as f32).to_bits(),
        inputs.filter_radius.to_bits(),
        inputs.contact.length.to_bits(),
        inputs.contact.thickness.to_bits(),
        exponents[0].to_bits(),
        exponents[1].to_bits(),
        bleed_reduction.to_bits(),
        rays.map_or(0.0, |r| r.offset).to_bits(),
        shading_flags,
        sky_intensity,
    ]
}

/// What every pass of the resolve binds: the frame uniforms (0), the shadow
/// views (1) and lights (2), the G-buffer's depth (3) and normal (4).
#[derive(Clone, Copy)]
struct SharedBindings {
    uniforms: Handle<Buffer>,
    views: Handle<Buffer>,
    lights: Handle<Buffer>,
    depth: Handle<Image>,
    normal: Handle<Image>,
    nearest: vk::Sampler,
}

impl SharedBindings {
    fn of(frame: &FrameInputs<'_>, gbuffer: &GBuffer, inputs: &ResolveInputs) -> Self {
        Self {
            uniforms: frame.uniforms,
            views: inputs.views,
            lights: inputs.lights,
            depth: gbuffer.depth,
            normal: gbuffer.normal,
            nearest: frame.samplers.nearest.raw(),
        }
    }

    /// Declares the reads of a pass other than the mask resolve.
    fn declare_reads(&self, pass: &mut PassBuilder<'_, '_>) {
        pass.read(self.uniforms, Access::ComputeUniformBuffer);
        pass.read(self.views, Access::ComputeStorageRead);
        pass.read(self.lights, Access::ComputeStorageRead);
        pass.read(self.depth, Access::ComputeSampled);
        pass.read(self.normal, Access::ComputeSampled);
    }

    fn write(
        &self,
        ctx: &PassContext<'_>,
        writer: DescriptorWriter,
    ) -> Result<DescriptorWriter, PassesError> {
        let storage = vk::DescriptorType::STORAGE_BUFFER;
        let whole = vk::WHOLE_SIZE;
        let uniform = vk::DescriptorType::UNIFORM_BUFFER;
        let (depth, normal, nearest) = (self.depth, self.normal, self.nearest);
        Ok(writer
            .buffer(0, uniform, ctx.buffer(self.uniforms)?, 0, whole)
            .buffer(1, storage, ctx.buffer(self.views)?, 0, whole)
            .buffer(2, storage, ctx.buffer(self.lights)?, 0, whole)
            .sampled(3, ctx.image_view(depth, None)?, nearest, ctx.layout(depth)?)
            .sampled(
                4,
                ctx.image_view(normal, None)?,
                nearest,
                ctx.layout(normal)?,
            ))
    }
}

/// The hybrid's list of lookups to trace (bindings 19 and 20): at most one
/// item of 8 bytes per pixel, and their count, zeroed by a pass of its own.
#[derive(Clone, Copy)]
struct DeferredList {
    count: Handle<Buffer>,
    items: Handle<Buffer>,
}

impl DeferredList {
    fn new(g: &mut Graph<'_>, (w, h): (u32, u32)) -> Self {
        let count = g.create_buffer("shadow.trace.count", BufferDesc::new(16));
        let mut clear = g.add_pass("shadow.trace.clear");
        let count = clear.write(count, Access::TransferDst);
        clear.record(move |ctx| {
            let buffer = ctx.buffer(count)?;
            // SAFETY: `ctx.cmd` is the frame's command buffer, recording while the executor
            // runs this pass after its barriers; `buffer` is the pass's 16-byte transfer
            // destination.
            unsafe {
                ctx.device
                    .cmd_fill_buffer(ctx.cmd, buffer, 0, vk::WHOLE_SIZE, 0)
            };
            Ok(())
        });
        let items = g.create_buffer(
            "shadow.trace.items",
            BufferDesc::new(u64::from(w) * u64::from(h) * 8),
        );
        Self { count, items }
    }

    fn write(
        &self,
        ctx: &PassContext<'_>,
        writer: DescriptorWriter,
    ) -> Result<DescriptorWriter, PassesError> {
        let storage = vk::DescriptorType::STORAGE_BUFFER;
        Ok(writer
            .buffer(19, storage, ctx.buffer(self.items)?, 0, vk::WHOLE_SIZE)
            .buffer(20, storage, ctx.buffer(self.count)?, 0, vk::WHOLE_SIZE))
    }
}

/// The two passes that trace what the hybrid's mask resolve listed.
struct DeferredPasses {
    key: ResolveKey,
    list: DeferredList,
    rays: RayBindings,
    shared: SharedBindings,
    push: [u32; PUSH_WORDS],
}

impl DeferredPasses {
    /// Adds `shadow.trace.dispatch` and `shadow.trace`; returns the mask
    /// with the traced lookups written in.
    fn add<'a>(
        self,
        g: &mut Graph<'a>,
        frame: &FrameInputs<'a>,
        pipelines: &'a PipelineSet,
        mask: Handle<Image>,
    ) -> Handle<Image> {
        let Self {
            key,
            list,
            rays,
            shared,
            push,
        } = self;
        let arena = frame.arena;
        let storage = vk::DescriptorType::STORAGE_BUFFER;
        let uniforms = frame.uniforms;
        let dispatch = g.create_buffer("shadow.trace.dispatch", BufferDesc::new(16));
        let mut pass = g.add_pass("shadow.trace.dispatch");
        pass.read(list.count, Access::ComputeStorageRead);
        pass.read(uniforms, Access::ComputeUniformBuffer);
        let dispatch = pass.write(dispatch, Access::ComputeStorageWrite);
        let variant = deferred_variant(key, DeferredStage::Dispatch);
        pass.record(move |ctx| {
            let d = ctx.device;
            let (pipeline, set) = pipelines.with_set(&variant, arena)?;
            let whole = vk::WHOLE_SIZE;
            DescriptorWriter::new()
                .buffer(
                    0,
                    vk::DescriptorType::UNIFORM_BUFFER,
                    ctx.buffer(uniforms)?,
                    0,
                    whole,
                )
                .buffer(20, storage, ctx.buffer(list.count)?, 0, whole)
                .buffer(21, storage, ctx.buffer(dispatch)?, 0, whole)
                .write(d, set);
            pipeline.bind(d, ctx.cmd);
            pipeline.bind_sets(d, ctx.cmd, &[set]);
            pipeline.push_constants(d, ctx.cmd, bytemuck::cast_slice(&push));
            // SAFETY: `ctx.cmd` is recording this pass after its barriers; the pipeline and its
            // set (the list's count, the dispatch it writes) are bound above.
            unsafe { d.cmd_dispatch(ctx.cmd, 1, 1, 1) };
            Ok(())
        });
        let mut pass = g.add_pass("shadow.trace");
        pass.read(dispatch, Access::IndirectBuffer);
        pass.read(list.count, Access::ComputeStorageRead);
        pass.read(list.items, Access::ComputeStorageRead);
        shared.declare_reads(&mut pass);
        rays.declare_reads(&mut pass);
        let mask = pass.write(mask, Access::ComputeStorageReadWrite);
        let variant = deferred_variant(key, DeferredStage::Trace);
        pass.record(move |ctx| {
            let d = ctx.device;
            let (pipeline, set) = pipelines.with_set(&variant, arena)?;
            let writer = shared
                .write(ctx, DescriptorWriter::new())?
                .storage_image(7, ctx.image_array_view(mask)?);
            let writer = list.write(ctx, writer)?;
            rays.write(ctx, writer)?.write(d, set);
            pipeline.bind(d, ctx.cmd);
            pipeline.bind_sets(d, ctx.cmd, &[set, rays.textures]);
            pipeline.push_constants(d, ctx.cmd, bytemuck::cast_slice(&push));
            let indirect = ctx.buffer(dispatch)?;
            // SAFETY: `ctx.cmd` is recording this pass after its barriers (the dispatch written
            // by the previous pass, read as indirect arguments); the pipeline and its sets are
            // bound above; the shader bounds its items by the list's count.
            unsafe { d.cmd_dispatch_indirect(ctx.cmd, indirect, 0) };
            Ok(())
        });
        mask
    }
}

/// Layers of the mask for `light_count` lights: four lights per layer.
fn mask_layers(light_count: u32) -> u32 {
    light_count.div_ceil(4).max(1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use penumbra_device::{ShaderCompiler, ShaderStage};

    /// Every filter compiles with every combination of subgroup support,
    /// so a device without votes or arithmetic gets its fallback, and so
    /// does the floor.
    #[test]
    fn every_variant_compiles_with_and_without_subgroups() {
        let compiler = ShaderCompiler::new(crate::pipelines::shader_sources(), None).unwrap();
        let support = [
            Subgroups::default(),
            Subgroups {
                arithmetic: true,
                vote: false,
            },
            Subgroups {
                arithmetic: true,
                vote: true,
            },
        ];
        let mut variants = vec![floor_variant()];
        let key = |filter, subgroups, light_lists, contact_steps| ResolveKey {
            filter,
            bias: BiasMode::Auto,
            subgroups,
            light_lists,
            contact_steps,
            traced_output: false,
        };
        let traced = [
            ShadowFilter::RayTraced { rays: 1 },
            ShadowFilter::RayTraced { rays: 16 },
            ShadowFilter::Hybrid { rays: 8 },
        ];
        for filter in ShadowFilter::all_variants().into_iter().chain(traced) {
            let mask = ResolveOutput::Mask;
            variants.extend(support.map(|s| variant(key(filter, s, false, 0), mask)));
            for output in ResolveOutput::ALL {
                variants.push(variant(key(filter, support[2], true, 0), output));
                variants.push(variant(key(filter, support[2], true, 12), output));
            }
        }
        let classified = ResolveKey {
            traced_output: true,
            ..key(traced[2], support[2], true, 0)
        };
        variants.push(variant(classified, ResolveOutput::Mask));
        // The hybrid's deferred stages, with and without subgroups.
        for s in support {
            for stage in [DeferredStage::Dispatch, DeferredStage::Trace] {
                variants.push(deferred_variant(key(traced[2], s, false, 0), stage));
            }
        }
        for v in variants {
            compiler
                .compile(v.file, ShaderStage::Compute, &v.define_refs())
                .unwrap_or_else(|e| panic!("{}: {e}", v.label()));
        }
        let adaptive_pcss = ShadowFilter::Pcss {
            blocker_taps: 16,
            filter_taps: 16,
            adaptive: true,
        };
        let no_votes = variant(
            key(adaptive_pcss, Subgroups::default(), false, 0),
            ResolveOutput::Mask,
        );
        assert!(no_votes
            .defines
            .contains(&("SUBGROUP_VOTE".to_string(), "0".to_string())));
    }

    #[test]
    fn poisson_disk_is_spread_and_deterministic() {
        let a = poisson_disk();
        assert_eq!(a, poisson_disk());
        assert_eq!(a.len(), MAX_TAPS as usize);
        for (i, p) in a.iter().enumerate() {
            assert!(p[0] * p[0] + p[1] * p[1] <= 1.0 + 1e-6);
            for q in &a[..i] {
                let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
                assert!(d > 0.08, "points {p:?} and {q:?} too close");
            }
        }
        // The first 16 cover all four quadrants evenly enough.
        let quadrant = |p: &[f32; 2]| (p[0] >= 0.0) as usize * 2 + (p[1] >= 0.0) as usize;
        let mut counts = [0; 4];
        a[..16].iter().for_each(|p| counts[quadrant(p)] += 1);
        assert!(counts.iter().all(|&c| c >= 2), "{counts:?}");
    }
}
