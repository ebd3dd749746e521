//! Deferred lighting (shaders/lighting.glsl): for each light, base colour ×
//! light colour × max(n·l, 0) × visibility, plus base colour × the ambient
//! irradiance × ambient visibility. The ambient irradiance is the
//! environment's (its L2 SH irradiance from [`crate::ao::environment`], at the
//! normal or at the AO pass's bent normal) or the uniform `ambient` colour;
//! with SSDO it is SSDO's directional irradiance instead. Shadow visibility
//! and ambient visibility are optional inputs; without them the shader
//! variant without the input is used (the neutral value 1).

use crate::frame_inputs::FrameInputs;
use crate::gbuffer::GBuffer;
use crate::pipelines::{binding, PipelineSet, ShaderVariant};
use crate::PassesError;
use penumbra_device::ash::vk;
use penumbra_device::pipeline::GraphicsDesc;
use penumbra_device::{DescriptorWriter, Gpu, PipelineLayout};
use penumbra_frame::{Access, Buffer, Graph, Handle, Image, ImageDesc};
use std::sync::Arc;

/// HDR radiance format written by the lighting pass.
pub const HDR_FORMAT: vk::Format = vk::Format::R16G16B16A16_SFLOAT;

/// Format of the ambient-visibility input: 1 − occlusion in red and, where
/// the AO method gives one, the world-space bent normal (× 0.5 + 0.5) in
/// green, blue and alpha. Four channels because the bent normal then travels
/// (and is blurred) with the visibility; half floats because 8 bits put a
/// rounding step of 1/255 into every pass of the AO chain, which measurably
/// raised its error against the reference. Compute passes write it as a
/// storage image, which this format supports without optional features.
/// Where the lighting does not use the bent normal, the AO passes write the
/// visibility alone in R16F instead ([`crate::ao::AoValue`]).
pub const AMBIENT_VISIBILITY_FORMAT: vk::Format = vk::Format::R16G16B16A16_SFLOAT;

/// How the ambient term is computed (push constants of the lighting pass).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AmbientParams {
    /// Also multiply the direct light by the ambient visibility.
    pub affects_diffuse: bool,
    /// Evaluate the environment at the AO pass's bent normal.
    pub bent_normal: bool,
    /// Use the uniform `ambient` colour instead of the environment.
    pub uniform: bool,
    /// Scale of the environment's irradiance.
    pub sky_intensity: f32,
}

impl Default for AmbientParams {
    fn default() -> Self {
        Self {
            affects_diffuse: false,
            bent_normal: true,
            uniform: false,
            sky_intensity: 1.0,
        }
    }
}

impl AmbientParams {
    /// The push constants of shaders/lighting.glsl: flags and the sky scale
    /// (also the shading resolve's, [`crate::shadow::resolve::resolve_radiance`]).
    pub(crate) fn push_constants(&self) -> [u32; 4] {
        let flags = u32::from(self.affects_diffuse)
            | (u32::from(self.bent_normal) << 1)
            | (u32::from(self.uniform) << 2);
        [flags, self.sky_intensity.to_bits(), 0, 0]
    }
}

/// Optional inputs of the lighting pass.
#[derive(Debug, Clone, Copy, Default)]
pub struct LightingInputs {
    /// Per-light visibility, 4 lights per RGBA layer (light i: layer i/4, channel i%4).
    pub shadow_mask: Option<Handle<Image>>,
    /// The shadowed direct irradiance of every light, summed by the shadow
    /// resolve ([`crate::shadow::resolve::resolve_direct`]); when given, the
    /// pass reads it instead of evaluating the lights (and the mask).
    pub direct_light: Option<Handle<Image>>,
    /// Ambient visibility (1 − occlusion) in the red channel, bent normal in
    /// the others ([`AMBIENT_VISIBILITY_FORMAT`]) or none (R16F).
    pub ambient_visibility: Option<Handle<Image>>,
    /// The environment's irradiance SH coefficients (9 × vec4); required by
    /// every variant that evaluates the environment.
    pub environment_sh: Option<Handle<Buffer>>,
    /// SSDO's irradiance (RGBA16F), which replaces the ambient term; needs
    /// `ambient_visibility` too.
    pub ssdo_irradiance: Option<Handle<Image>>,
    /// No ambient term at all (the direct light that SSDO bounces).
    pub no_ambient: bool,
    /// How the ambient term is computed.
    pub ambient: AmbientParams,
    /// Tiled light lists ([`crate::light_lists`]): only listed lights are
    /// evaluated (the others add nothing).
    pub light_lists: Option<Handle<Buffer>>,
    /// The finished radiance, where the shadow resolve shaded the pixels
    /// itself ([`crate::shadow::resolve::resolve_radiance`]): [`lighting`]
    /// then adds no pass and returns it.
    pub radiance: Option<Handle<Image>>,
}

/// Where the lighting pass's ambient term comes from: one shader variant each.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum AmbientInput {
    /// The environment (or uniform ambient) with full visibility.
    Plain,
    /// The environment times the AO pass's visibility.
    Ao,
    /// SSDO's irradiance.
    Ssdo,
    /// No ambient term.
    None,
}

impl AmbientInput {
    /// Every ambient input, for building all variants up front.
    pub const ALL: [AmbientInput; 4] = [
        AmbientInput::Plain,
        AmbientInput::Ao,
        AmbientInput::Ssdo,
        AmbientInput::None,
    ];

    /// The input a set of lighting inputs selects.
    pub fn of(inputs: &LightingInputs) -> Self {
        if inputs.no_ambient {
            AmbientInput::None
        } else if inputs.ssdo_irradiance.is_some() {
            AmbientInput::Ssdo
        } else if inputs.ambient_visibility.is_some() {
            AmbientInput::Ao
        } else {
            AmbientInput::Plain
        }
    }

    /// Whether the variant reads the environment's SH coefficients.
    fn reads_environment(self) -> bool {
        matches!(self, AmbientInput::Plain | AmbientInput::Ao)
    }
}

/// Where the lighting pass's direct term comes from: one shader variant each.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DirectInput {
    /// Every light evaluated here, unshadowed.
    Unshadowed,
    /// Every light evaluated here, times its shadow-mask channel.
    Mask,
    /// The resolve's summed direct light, read.
    Resolved,
}

impl DirectInput {
    /// Every direct input, for building all variants up front.
    pub const ALL: [DirectInput; 3] = [
        DirectInput::Unshadowed,
        DirectInput::Mask,
        DirectInput::Resolved,
    ];

    /// The input a set of lighting inputs selects.
    pub fn of(inputs: &LightingInputs) -> Self {
        if inputs.direct_light.is_some() {
            DirectInput::Resolved
        } else if inputs.shadow_mask.is_some() {
            DirectInput::Mask
        } else {
            DirectInput::Unshadowed
        }
    }

    /// Whether the pass evaluates the lights itself (and so may use lists).
    fn evaluates_lights(self) -> bool {
        self != DirectInput::Resolved
    }
}

/// The shader variant for a combination of inputs; `light_lists` matters
/// only where the pass evaluates the lights.
pub fn variant(direct: DirectInput, ambient: AmbientInput, light_lists: bool) -> ShaderVariant {
    let mut defines = Vec::new();
    match direct {
        DirectInput::Unshadowed => {}
        DirectInput::Mask => defines.push(("HAS_SHADOW_MASK", "1")),
        DirectInput::Resolved => defines.push(("HAS_DIRECT_LIGHT", "1")),
    }
    if light_lists && direct.evaluates_lights() {
        defines.push(("LIGHT_LISTS", "1"));
    }
    match ambient {
        AmbientInput::Plain => {}
        AmbientInput::Ao => defines.push(("HAS_AO", "1")),
        AmbientInput::Ssdo => {
            defines.push(("HAS_AO", "1"));
            defines.push(("HAS_SSDO", "1"));
        }
        AmbientInput::None => defines.push(("AMBIENT_NONE", "1")),
    }
    ShaderVariant::new("lighting.glsl", &defines)
}

/// The floor variant: reads the same G-buffer, writes the output, no math.
pub fn floor_variant() -> ShaderVariant {
    ShaderVariant::new("lighting.glsl", &[("LIGHTING_FLOOR", "1")])
}

/// The pipeline layout shared by all lighting variants.
pub fn layout(gpu: &Gpu) -> Result<Arc<PipelineLayout>, PassesError> {
    let fragment = vk::ShaderStageFlags::FRAGMENT;
    let sampler = vk::DescriptorType::COMBINED_IMAGE_SAMPLER;
    let bindings = [
        binding(0, vk::DescriptorType::UNIFORM_BUFFER, fragment),
        binding(1, vk::DescriptorType::STORAGE_BUFFER, fragment),
        binding(2, sampler, fragment),
        binding(3, sampler, fragment),
        binding(4, sampler, fragment),
        binding(5, sampler, fragment),
        binding(6, sampler, fragment),
        binding(7, vk::DescriptorType::STORAGE_BUFFER, fragment),
        binding(8, sampler, fragment),
        binding(9, vk::DescriptorType::STORAGE_BUFFER, fragment),
        binding(10, sampler, fragment),
    ];
    Ok(Arc::new(PipelineLayout::new(
        gpu,
        "lighting.layout",
        &[&bindings],
        16,
    )?))
}

/// Builds every lighting variant.
pub fn build_pipelines(
    set: &mut PipelineSet,
    layout: &Arc<PipelineLayout>,
) -> Result<(), PassesError> {
    for direct in DirectInput::ALL {
        for ambient in AmbientInput::ALL {
            for lists in [false, true] {
                if lists && !direct.evaluates_lights() {
                    continue;
                }
                set.add_graphics(variant(direct, ambient, lists), layout, |vs, fs| {
                    GraphicsDesc::fullscreen(vs, fs, HDR_FORMAT)
                })?;
            }
        }
    }
    set.add_graphics(floor_variant(), layout, |vs, fs| {
        GraphicsDesc::fullscreen(vs, fs, HDR_FORMAT)
    })
}

/// Adds the lighting pass; returns the HDR radiance image (the resolve's,
/// with no pass added, where it shaded the pixels: [`LightingInputs::radiance`]).
pub fn lighting<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    gbuffer: &GBuffer,
    inputs: LightingInputs,
    pipelines: &'a PipelineSet,
) -> Handle<Image> {
    if let Some(radiance) = inputs.radiance {
        return radiance;
    }
    let name = if inputs.no_ambient {
        "lighting.direct"
    } else {
        "lighting"
    };
    let variant = variant(
        DirectInput::of(&inputs),
        AmbientInput::of(&inputs),
        inputs.light_lists.is_some(),
    );
    lighting_pass(g, name, variant, frame, gbuffer, inputs, pipelines)
}

/// Adds the lighting floor (benchmark only): the same reads and write as
/// [`lighting`] with no lighting math. Its output is marked as an output
/// so that it is not culled.
pub fn lighting_floor<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    gbuffer: &GBuffer,
    pipelines: &'a PipelineSet,
) -> Handle<Image> {
    let out = lighting_pass(
        g,
        "lighting.floor",
        floor_variant(),
        frame,
        gbuffer,
        LightingInputs::default(),
        pipelines,
    );
    g.mark_output(out);
    out
}

fn lighting_pass<'a>(
    g: &mut Graph<'a>,
    name: &str,
    variant: ShaderVariant,
    frame: &FrameInputs<'a>,
    gbuffer: &GBuffer,
    inputs: LightingInputs,
    pipelines: &'a PipelineSet,
) -> Handle<Image> {
    let (w, h) = frame.size;
    let hdr = g.create_image(format!("{name}.hdr"), ImageDesc::d2(HDR_FORMAT, w, h));
    let mut pass = g.add_pass(name);
    let hdr = pass.write(hdr, Access::ColorAttachmentWrite);
    for image in [gbuffer.depth, gbuffer.normal, gbuffer.base_color] {
        pass.read(image, Access::FragmentShaderSampled);
    }
    let ambient = AmbientInput::of(&inputs);
    let floor = variant == floor_variant();
    let ambient_visibility = inputs.ambient_visibility.filter(|_| !floor);
    let ssdo_irradiance = inputs
        .ssdo_irradiance
        .filter(|_| ambient == AmbientInput::Ssdo && !floor);
    let environment_sh = inputs
        .environment_sh
        .filter(|_| ambient.reads_environment() && !floor);
    let direct = DirectInput::of(&inputs);
    let shadow_mask = inputs
        .shadow_mask
        .filter(|_| direct == DirectInput::Mask && !floor);
    let direct_light = inputs.direct_light.filter(|_| !floor);
    for image in [
        shadow_mask,
        direct_light,
        ambient_visibility,
        ssdo_irradiance,
    ]
    .into_iter()
    .flatten()
    {
        pass.read(image, Access::FragmentShaderSampled);
    }
    if let Some(sh) = environment_sh {
        pass.read(sh, Access::FragmentStorageRead);
    }
    let light_lists = inputs
        .light_lists
        .filter(|_| direct.evaluates_lights() && !floor);
    if let Some(lists) = light_lists {
        pass.read(lists, Access::FragmentStorageRead);
    }
    let needs_environment = ambient.reads_environment() && !floor;
    let push = inputs.ambient.push_constants();
    pass.read(frame.uniforms, Access::FragmentUniformBuffer);
    pass.read(frame.lights, Access::FragmentStorageRead);
    let gbuffer = *gbuffer;
    let frame_uniforms = frame.uniforms;
    let lights = frame.lights;
    let arena = frame.arena;
    let sampler = frame.samplers.nearest.raw();
    pass.record(move |ctx| {
        let d = ctx.device;
        let cmd = ctx.cmd;
        let pipeline = pipelines.get(&variant)?;
        let set = arena
            .borrow_mut()
            .allocate(pipeline.layout().set_layouts()[0])?;
        let mut writer = DescriptorWriter::new()
            .buffer(
                0,
                vk::DescriptorType::UNIFORM_BUFFER,
                ctx.buffer(frame_uniforms)?,
                0,
                vk::WHOLE_SIZE,
            )
            .buffer(
                1,
                vk::DescriptorType::STORAGE_BUFFER,
                ctx.buffer(lights)?,
                0,
                vk::WHOLE_SIZE,
            );
        for (slot, image) in [
            (2, gbuffer.depth),
            (3, gbuffer.normal),
            (4, gbuffer.base_color),
        ] {
            writer = writer.sampled(
                slot,
                ctx.image_view(image, None)?,
                sampler,
                ctx.layout(image)?,
            );
        }
        if let Some(mask) = shadow_mask {
            // The shader reads the mask as an array even with one layer.
            writer = writer.sampled(5, ctx.image_array_view(mask)?, sampler, ctx.layout(mask)?);
        }
        if let Some(light) = direct_light {
            let view = ctx.image_view(light, None)?;
            writer = writer.sampled(10, view, sampler, ctx.layout(light)?);
        }
        if let Some(ao) = ambient_visibility {
            writer = writer.sampled(6, ctx.image_view(ao, None)?, sampler, ctx.layout(ao)?);
        }
        if let Some(e) = ssdo_irradiance {
            writer = writer.sampled(8, ctx.image_view(e, None)?, sampler, ctx.layout(e)?);
        }
        if let Some(lists) = light_lists {
            writer = writer.buffer(
                9,
                vk::DescriptorType::STORAGE_BUFFER,
                ctx.buffer(lists)?,
                0,
                vk::WHOLE_SIZE,
            );
        }
        match environment_sh {
            Some(sh) => {
                writer = writer.buffer(
                    7,
                    vk::DescriptorType::STORAGE_BUFFER,
                    ctx.buffer(sh)?,
                    0,
                    vk::WHOLE_SIZE,
                );
            }
            None if needs_environment => {
                return Err(PassesError::MissingInput {
                    pass: ctx.pass_name().to_string(),
                    input: "environment SH coefficients".into(),
                }
                .into());
            }
            None => {}
        }
        writer.write(d, set);
        crate::gbuffer::draw_fullscreen(
            d,
            cmd,
            ctx.image_view(hdr, None)?,
            (w, h),
            pipeline,
            set,
            bytemuck::cast_slice(&push),
        );
        Ok(())
    });
    hdr
}
