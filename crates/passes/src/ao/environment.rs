//! The environment light: an equirectangular HDR sky on the GPU, its mip
//! chain, and its diffuse prefilter (9 L2 spherical-harmonics irradiance
//! coefficients), all computed on the GPU once at load (shaders/environment.glsl).
//!
//! Direction convention (that of `tools/scenegen/src/sky.rs`, which writes
//! `assets/sky.hdr`): texel (i, j) of a W × H image covers azimuth
//! φ = 2π(i + 0.5)/W − π and polar angle θ = π(j + 0.5)/H from +Y, i.e. the
//! world direction d = (sin θ sin φ, cos θ, −sin θ cos φ): the centre column
//! looks along −Z, a quarter to the right +X, the top row is the zenith.
//! Inverse: u = atan2(d.x, −d.z)/(2π) + 0.5, v = acos(d.y)/π (see
//! [`direction`] and [`uv`], and shaders/environment_common.glsl).
//!
//! The lighting pass evaluates E(n) = Σ cᵢ Yᵢ(n) with cᵢ = Aₗ Lᵢ, where
//! Lᵢ = ∫ L(ω) Yᵢ(ω) dω (each texel weighted by its solid angle) and
//! A₀ = π, A₁ = 2π/3, A₂ = π/4 are the cosine lobe's band factors
//! (Ramamoorthi & Hanrahan 2001). In the renderer's units (no 1/π: the
//! diffuse term is albedo × irradiance) that E is the ambient irradiance.
//! SSDO reads the texture itself, by direction, at a mip matched to its
//! sample density; the mips are solid-angle weighted 2×2 means.

use crate::pipelines::{binding, PipelineSet, ShaderVariant};
use crate::PassesError;
use glam::Vec3;
use penumbra_device::ash::vk;
use penumbra_device::{
    Buffer, DescriptorArena, DescriptorWriter, Gpu, Image, ImageInfo, Memory, PipelineLayout,
    Sampler,
};
use penumbra_frame::execute::Executor;
use penumbra_frame::{
    Access, BufferDesc, Graph, Handle, ImageDesc, ImportedBuffer, ImportedImage, ResourceState,
    SubresourceRange,
};
use std::cell::RefCell;
use std::f32::consts::PI;
use std::sync::Arc;

/// Texel format of the environment map: half floats keep the sun disk
/// (radiance 150) and are linearly filterable on every device.
pub const FORMAT: vk::Format = vk::Format::R16G16B16A16_SFLOAT;
/// Number of SH coefficients (bands 0..=2).
pub const SH_COEFFICIENTS: usize = 9;
/// Bytes of the SH buffer: one vec4 (rgb, unused) per coefficient.
pub const SH_BYTES: u64 = (SH_COEFFICIENTS * 16) as u64;

/// The state the environment image is left in after load and read in
/// every frame.
const IMAGE_STATE: Access = Access::AnyShaderSampled;
/// The state of the SH buffer after load and in every frame.
const SH_STATE: Access = Access::FragmentStorageRead;

/// Which prefilter pass.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Prefilter {
    /// One mip from the previous.
    Mip,
    /// The SH projection of mip 0.
    Sh,
}

/// The variant of a prefilter pass.
pub fn variant(pass: Prefilter) -> ShaderVariant {
    match pass {
        Prefilter::Mip => ShaderVariant::new("environment.glsl", &[("ENV_MIP", "1")]),
        Prefilter::Sh => ShaderVariant::new("environment.glsl", &[("ENV_SH", "1")]),
    }
}

/// The prefilter layout: 0 the source (sampled), 1 the destination mip
/// (storage image), 2 the SH buffer; 16 bytes of sizes as push constants.
pub fn layout(gpu: &Gpu) -> Result<Arc<PipelineLayout>, PassesError> {
    let c = vk::ShaderStageFlags::COMPUTE;
    let bindings = [
        binding(0, vk::DescriptorType::COMBINED_IMAGE_SAMPLER, c),
        binding(1, vk::DescriptorType::STORAGE_IMAGE, c),
        binding(2, vk::DescriptorType::STORAGE_BUFFER, c),
    ];
    Ok(Arc::new(PipelineLayout::new(
        gpu,
        "environment.layout",
        &[&bindings],
        16,
    )?))
}

/// Builds both prefilter variants.
pub fn build_pipelines(set: &mut PipelineSet, gpu: &Gpu) -> Result<(), PassesError> {
    let layout = layout(gpu)?;
    set.add_compute(variant(Prefilter::Mip), &layout)?;
    set.add_compute(variant(Prefilter::Sh), &layout)
}

/// World direction at the centre of texel-space point `(u, v)` (0..1).
pub fn direction(u: f32, v: f32) -> Vec3 {
    let phi = 2.0 * PI * u - PI;
    let theta = PI * v;
    Vec3::new(
        theta.sin() * phi.sin(),
        theta.cos(),
        -theta.sin() * phi.cos(),
    )
}

/// Texel-space point `(u, v)` (0..1) of unit world direction `d`.
pub fn uv(d: Vec3) -> (f32, f32) {
    (
        d.x.atan2(-d.z) / (2.0 * PI) + 0.5,
        d.y.clamp(-1.0, 1.0).acos() / PI,
    )
}

/// A decoded equirectangular map: linear RGB, rows top (zenith) to bottom.
#[derive(Debug, Clone)]
pub struct EnvironmentImage {
    /// Width in texels.
    pub width: u32,
    /// Height in texels.
    pub height: u32,
    /// Linear RGB radiance per texel.
    pub texels: Vec<[f32; 3]>,
}

impl EnvironmentImage {
    /// Decodes a Radiance HDR (`.hdr`) file.
    pub fn decode_hdr(name: &str, bytes: &[u8]) -> Result<Self, PassesError> {
        let image = image::load_from_memory_with_format(bytes, image::ImageFormat::Hdr)
            .map_err(|e| PassesError::Environment {
                name: name.into(),
                reason: format!("not a readable Radiance HDR image: {e}"),
            })?
            .into_rgb32f();
        let (width, height) = image.dimensions();
        let texels: Vec<[f32; 3]> = image.pixels().map(|p| p.0).collect();
        if width < 2 || height < 1 || width != 2 * height {
            return Err(PassesError::Environment {
                name: name.into(),
                reason: format!("{width}x{height} is not an equirectangular 2:1 image"),
            });
        }
        if texels.iter().flatten().any(|c| !c.is_finite() || *c < 0.0) {
            return Err(PassesError::Environment {
                name: name.into(),
                reason: "holds negative or non-finite radiance".into(),
            });
        }
        Ok(Self {
            width,
            height,
            texels,
        })
    }

    /// Reads a Radiance HDR file; errors name it.
    pub fn read_hdr(path: &std::path::Path) -> Result<Self, PassesError> {
        let name = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|e| PassesError::Environment {
            name: name.clone(),
            reason: format!("cannot be read: {e}"),
        })?;
        Self::decode_hdr(&name, &bytes)
    }

    /// The map turned about +Y by `degrees`: every direction's azimuth
    /// grows by that much, from -Z toward +X (clockwise seen from above),
    /// so a feature at texel-space `u` moves to `u + degrees / 360`.
    /// Columns are resampled linearly, wrapping around; whole-texel turns
    /// move them exactly.
    pub fn rotated(&self, degrees: f32) -> Self {
        let w = self.width as usize;
        let shift = (f64::from(degrees) / 360.0 * w as f64).rem_euclid(w as f64);
        let whole = shift.floor() as usize;
        let fraction = (shift - shift.floor()) as f32;
        let mut texels = Vec::with_capacity(self.texels.len());
        for row in self.texels.chunks_exact(w) {
            for i in 0..w {
                // Output column i shows source column i - shift.
                let a = row[(i + w - whole) % w];
                let b = row[(i + 2 * w - whole - 1) % w];
                texels.push(std::array::from_fn(|k| {
                    a[k] * (1.0 - fraction) + b[k] * fraction
                }));
            }
        }
        Self {
            width: self.width,
            height: self.height,
            texels,
        }
    }

    /// The built-in sky (`assets/sky.hdr`).
    pub fn builtin_sky() -> Result<Self, PassesError> {
        Self::decode_hdr("sky.hdr", crate::scene::builtin_sky_hdr())
    }

    /// The irradiance SH coefficients on the CPU, exactly as the GPU pass
    /// computes them (a reference for tests).
    pub fn irradiance_sh(&self) -> [Vec3; SH_COEFFICIENTS] {
        let (w, h) = (self.width as f32, self.height as f32);
        let texel_area = (2.0 * PI / w) * (PI / h);
        let mut sh = [Vec3::ZERO; SH_COEFFICIENTS];
        for (k, t) in self.texels.iter().enumerate() {
            let (x, y) = (k as u32 % self.width, k as u32 / self.width);
            let (u, v) = ((x as f32 + 0.5) / w, (y as f32 + 0.5) / h);
            let radiance = Vec3::from_array(*t) * (texel_area * (PI * v).sin());
            for (c, b) in sh.iter_mut().zip(sh_basis(direction(u, v))) {
                *c += radiance * b;
            }
        }
        for (i, c) in sh.iter_mut().enumerate() {
            *c *= band_factor(i);
        }
        sh
    }

    /// Number of mip levels of the full chain.
    pub fn mip_levels(&self) -> u32 {
        32 - self.width.max(self.height).leading_zeros()
    }
}

/// Real SH basis for bands 0..=2 at unit direction `d`
/// (order 00, 1−1, 10, 11, 2−2, 2−1, 20, 21, 22).
pub fn sh_basis(d: Vec3) -> [f32; SH_COEFFICIENTS] {
    [
        0.282_095,
        0.488_603 * d.y,
        0.488_603 * d.z,
        0.488_603 * d.x,
        1.092_548 * d.x * d.y,
        1.092_548 * d.y * d.z,
        0.315_392 * (3.0 * d.z * d.z - 1.0),
        1.092_548 * d.x * d.z,
        0.546_274 * (d.x * d.x - d.y * d.y),
    ]
}

/// Cosine-lobe convolution factor of coefficient `i`'s band.
pub fn band_factor(i: usize) -> f32 {
    match i {
        0 => PI,
        1..=3 => 2.0 * PI / 3.0,
        _ => PI / 4.0,
    }
}

/// Irradiance at unit normal `n` from SH coefficients (not clamped).
pub fn eval_sh(sh: &[Vec3; SH_COEFFICIENTS], n: Vec3) -> Vec3 {
    sh.iter()
        .zip(sh_basis(n))
        .fold(Vec3::ZERO, |e, (c, b)| e + *c * b)
}

/// IEEE binary16 bits of `value`, rounded to nearest even (overflow → ∞).
pub fn f32_to_f16(value: f32) -> u16 {
    let bits = value.to_bits();
    let sign = ((bits >> 16) & 0x8000) as u16;
    let exponent = ((bits >> 23) & 0xff) as i32;
    let mantissa = bits & 0x7f_ffff;
    if exponent == 0xff {
        return sign | 0x7c00 | if mantissa != 0 { 0x200 } else { 0 };
    }
    let e = exponent - 127 + 15;
    if e >= 0x1f {
        return sign | 0x7c00;
    }
    let round = |r: u32, rem: u32, half: u32| {
        if rem > half || (rem == half && r & 1 == 1) {
            r + 1
        } else {
            r
        }
    };
    if e <= 0 {
        if e < -10 {
            return sign;
        }
        // Subnormal: the implicit one becomes explicit and shifts out.
        let m = mantissa | 0x80_0000;
        let shift = (14 - e) as u32;
        let r = round(m >> shift, m & ((1 << shift) - 1), 1 << (shift - 1));
        return sign | r as u16;
    }
    // A carry out of the mantissa correctly bumps the exponent.
    let r = round(
        ((e as u32) << 10) | (mantissa >> 13),
        mantissa & 0x1fff,
        0x1000,
    );
    sign | r as u16
}

/// The environment on the GPU: the equirectangular map with its mips, a
/// sampler for it, and the irradiance SH coefficients.
pub struct Environment {
    name: String,
    image: Image,
    desc: ImageDesc,
    sh: Buffer,
    sampler: Sampler,
}

impl Environment {
    /// Uploads `source` and prefilters it on the GPU: the mip chain and the
    /// SH projection run as one frame of `executor`, which this waits for;
    /// its timings are then cleared so that profiles show frames only.
    pub fn load(
        gpu: &Gpu,
        executor: &mut Executor,
        pipelines: &PipelineSet,
        name: &str,
        source: &EnvironmentImage,
    ) -> Result<Self, PassesError> {
        let (w, h) = (source.width, source.height);
        // The upload copies w×h texels from the staging buffer: fewer would
        // make the GPU read past its end.
        if source.texels.len() as u64 != u64::from(w) * u64::from(h) {
            return Err(PassesError::Environment {
                name: name.into(),
                reason: format!("{} texels for a {w}x{h} map", source.texels.len()),
            });
        }
        let mips = source.mip_levels();
        let image = Image::new(
            gpu,
            &format!("environment {name}"),
            ImageInfo {
                mip_levels: mips,
                ..ImageInfo::d2(
                    FORMAT,
                    w,
                    h,
                    vk::ImageUsageFlags::SAMPLED
                        | vk::ImageUsageFlags::STORAGE
                        | vk::ImageUsageFlags::TRANSFER_DST,
                )
            },
        )?;
        let sh = Buffer::new(
            gpu,
            &format!("environment {name} SH"),
            SH_BYTES,
            vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_SRC,
            Memory::GpuOnly,
        )?;
        let texels: Vec<u16> = source
            .texels
            .iter()
            .flat_map(|t| [t[0], t[1], t[2], 1.0])
            .map(f32_to_f16)
            .collect();
        let mut staging = Buffer::new(
            gpu,
            &format!("environment {name} staging"),
            (texels.len() * 2) as u64,
            vk::BufferUsageFlags::TRANSFER_SRC,
            Memory::CpuToGpu,
        )?;
        staging.write(0, bytemuck::cast_slice(&texels))?;
        let sampler = Sampler::new(
            gpu,
            &format!("environment {name} sampler"),
            &vk::SamplerCreateInfo::default()
                .mag_filter(vk::Filter::LINEAR)
                .min_filter(vk::Filter::LINEAR)
                .mipmap_mode(vk::SamplerMipmapMode::LINEAR)
                // Azimuth wraps around; the poles clamp.
                .address_mode_u(vk::SamplerAddressMode::REPEAT)
                .address_mode_v(vk::SamplerAddressMode::CLAMP_TO_EDGE)
                .address_mode_w(vk::SamplerAddressMode::CLAMP_TO_EDGE)
                .max_lod(vk::LOD_CLAMP_NONE),
        )?;
        let desc = ImageDesc::d2(FORMAT, w, h).with_mips(mips);
        let env = Self {
            name: name.into(),
            image,
            desc,
            sh,
            sampler,
        };
        let arena = RefCell::new(DescriptorArena::new(gpu, "environment prefilter"));
        {
            let mut g = Graph::new();
            let staging_h = g.import_buffer(
                "environment.staging",
                BufferDesc::new(staging.size()),
                ImportedBuffer {
                    raw: staging.raw(),
                    initial: ResourceState::Access(Access::HostWrite),
                    final_state: None,
                },
            );
            let image_h = g.import_image(
                "environment.sky",
                desc,
                ImportedImage {
                    raw: env.image.raw(),
                    initial: ResourceState::Undefined,
                    final_state: Some(ResourceState::Access(IMAGE_STATE)),
                },
            );
            let sh_h = g.import_buffer(
                "environment.sh",
                BufferDesc::new(SH_BYTES),
                ImportedBuffer {
                    raw: env.sh.raw(),
                    initial: ResourceState::Undefined,
                    final_state: Some(ResourceState::Access(SH_STATE)),
                },
            );
            let mut image_h = upload_pass(&mut g, staging_h, image_h, (w, h));
            for mip in 1..mips {
                image_h = mip_pass(&mut g, image_h, mip, (w, h), &env, pipelines, &arena);
            }
            sh_pass(&mut g, image_h, sh_h, (w, h), &env, pipelines, &arena);
            let submission = executor.execute(g)?;
            executor.wait(submission)?;
        }
        executor.finish()?;
        executor.clear_profile();
        drop(staging);
        Ok(env)
    }

    /// Loads the built-in sky (`assets/sky.hdr`).
    pub fn builtin_sky(
        gpu: &Gpu,
        executor: &mut Executor,
        pipelines: &PipelineSet,
    ) -> Result<Self, PassesError> {
        Self::load(
            gpu,
            executor,
            pipelines,
            "sky.hdr",
            &EnvironmentImage::builtin_sky()?,
        )
    }

    /// The environment's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Size of mip 0 and the number of mips.
    pub fn size(&self) -> (u32, u32, u32) {
        (
            self.desc.extent.width,
            self.desc.extent.height,
            self.desc.mip_levels,
        )
    }

    /// The sampler SSDO reads the map with (linear, mipmapped, wrapping in azimuth).
    pub fn sampler(&self) -> vk::Sampler {
        self.sampler.raw()
    }

    /// Imports the map into a frame graph, for reading.
    pub fn import_image(&self, g: &mut Graph<'_>) -> Handle<penumbra_frame::Image> {
        g.import_image(
            "environment.sky",
            self.desc,
            ImportedImage {
                raw: self.image.raw(),
                initial: ResourceState::Access(IMAGE_STATE),
                final_state: None,
            },
        )
    }

    /// Imports the SH buffer into a frame graph, for reading.
    pub fn import_sh(&self, g: &mut Graph<'_>) -> Handle<penumbra_frame::Buffer> {
        g.import_buffer(
            "environment.sh",
            BufferDesc::new(SH_BYTES),
            ImportedBuffer {
                raw: self.sh.raw(),
                initial: ResourceState::Access(SH_STATE),
                final_state: None,
            },
        )
    }

    /// Reads the GPU's irradiance SH coefficients back (blocking; tests).
    pub fn read_sh(&self, gpu: &Gpu) -> Result<[Vec3; SH_COEFFICIENTS], PassesError> {
        let bytes = penumbra_device::transfer::read_buffer(gpu, &self.sh)?;
        let floats: Vec<f32> = bytes
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        let mut sh = [Vec3::ZERO; SH_COEFFICIENTS];
        for (i, c) in sh.iter_mut().enumerate() {
            *c = Vec3::new(floats[4 * i], floats[4 * i + 1], floats[4 * i + 2]);
        }
        Ok(sh)
    }
}

/// Copies the staging texels into mip 0.
fn upload_pass<'a>(
    g: &mut Graph<'a>,
    staging: Handle<penumbra_frame::Buffer>,
    image: Handle<penumbra_frame::Image>,
    (w, h): (u32, u32),
) -> Handle<penumbra_frame::Image> {
    let mut pass = g.add_pass("environment.upload");
    pass.read(staging, Access::TransferSrc);
    let image = pass.write_range(image, SubresourceRange::mip(0), Access::TransferDst);
    pass.record(move |ctx| {
        let region = vk::BufferImageCopy {
            image_subresource: vk::ImageSubresourceLayers {
                aspect_mask: vk::ImageAspectFlags::COLOR,
                mip_level: 0,
                base_array_layer: 0,
                layer_count: 1,
            },
            image_extent: vk::Extent3D {
                width: w,
                height: h,
                depth: 1,
            },
            ..Default::default()
        };
        let layout = ctx.layout(image)?;
        // SAFETY: `ctx.cmd` is the frame's command buffer, recording while the executor runs this
        // pass, and the executor recorded the pass's barriers first; so mip 0 of `image` is in
        // `layout` (TRANSFER_DST) and the staging buffer ready for transfer reads; both are
        // declared by this pass and alive until the frame finishes; the staging buffer holds
        // exactly the w×h RGBA16F texels the region covers (`load` checked the texel count and
        // sized it from them).
        unsafe {
            ctx.device.cmd_copy_buffer_to_image(
                ctx.cmd,
                ctx.buffer(staging)?,
                ctx.image(image)?,
                layout,
                &[region],
            )
        };
        Ok(())
    });
    image
}

fn mip_size((w, h): (u32, u32), mip: u32) -> (u32, u32) {
    ((w >> mip).max(1), (h >> mip).max(1))
}

/// Computes mip `mip` from mip `mip − 1`.
fn mip_pass<'a>(
    g: &mut Graph<'a>,
    image: Handle<penumbra_frame::Image>,
    mip: u32,
    size: (u32, u32),
    env: &'a Environment,
    pipelines: &'a PipelineSet,
    arena: &'a RefCell<DescriptorArena>,
) -> Handle<penumbra_frame::Image> {
    let src = SubresourceRange::mip(mip - 1);
    let dst = SubresourceRange::mip(mip);
    let mut pass = g.add_pass(format!("environment.mip{mip}"));
    pass.read_range(image, src, Access::ComputeSampled);
    let image = pass.write_range(image, dst, Access::ComputeStorageWrite);
    let (src_w, src_h) = mip_size(size, mip - 1);
    let (dst_w, dst_h) = mip_size(size, mip);
    pass.record(move |ctx| {
        let d = ctx.device;
        let pipeline = pipelines.get(&variant(Prefilter::Mip))?;
        let set = arena
            .borrow_mut()
            .allocate(pipeline.layout().set_layouts()[0])?;
        DescriptorWriter::new()
            .sampled(
                0,
                ctx.image_view(image, Some(src))?,
                env.sampler(),
                vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
            )
            .storage_image(1, ctx.image_view(image, Some(dst))?)
            .write(d, set);
        pipeline.bind(d, ctx.cmd);
        pipeline.bind_sets(d, ctx.cmd, &[set]);
        let push = [src_w, src_h, dst_w, dst_h];
        pipeline.push_constants(d, ctx.cmd, bytemuck::cast_slice(&push));
        // SAFETY: `ctx.cmd` is the frame's command buffer, recording while the executor runs this
        // pass, and the executor recorded the pass's barriers first; the compute pipeline and its
        // set (views of the two declared mips) are bound above; the group counts cover the
        // destination mip.
        unsafe { d.cmd_dispatch(ctx.cmd, dst_w.div_ceil(8), dst_h.div_ceil(8), 1) };
        Ok(())
    });
    image
}

/// Projects mip 0 onto the SH basis.
fn sh_pass<'a>(
    g: &mut Graph<'a>,
    image: Handle<penumbra_frame::Image>,
    sh: Handle<penumbra_frame::Buffer>,
    (w, h): (u32, u32),
    env: &'a Environment,
    pipelines: &'a PipelineSet,
    arena: &'a RefCell<DescriptorArena>,
) {
    let mut pass = g.add_pass("environment.sh");
    pass.read_range(image, SubresourceRange::mip(0), Access::ComputeSampled);
    let sh = pass.write(sh, Access::ComputeStorageWrite);
    pass.record(move |ctx| {
        let d = ctx.device;
        let pipeline = pipelines.get(&variant(Prefilter::Sh))?;
        let set = arena
            .borrow_mut()
            .allocate(pipeline.layout().set_layouts()[0])?;
        DescriptorWriter::new()
            .sampled(
                0,
                ctx.image_view(image, Some(SubresourceRange::mip(0)))?,
                env.sampler(),
                vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
            )
            .buffer(
                2,
                vk::DescriptorType::STORAGE_BUFFER,
                ctx.buffer(sh)?,
                0,
                vk::WHOLE_SIZE,
            )
            .write(d, set);
        pipeline.bind(d, ctx.cmd);
        pipeline.bind_sets(d, ctx.cmd, &[set]);
        pipeline.push_constants(d, ctx.cmd, bytemuck::cast_slice(&[w, h, 0u32, 0u32]));
        // SAFETY: `ctx.cmd` is the frame's command buffer, recording while the executor runs this
        // pass, and the executor recorded the pass's barriers first; the compute pipeline and its
        // set (the declared mip 0 and SH buffer) are bound above; one workgroup computes all
        // coefficients.
        unsafe { d.cmd_dispatch(ctx.cmd, 1, 1, 1) };
        Ok(())
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::f16_to_f32;

    #[test]
    fn half_floats_round_trip() {
        for (v, bits) in [
            (1.0f32, 0x3c00u16),
            (0.5, 0x3800),
            (-2.0, 0xc000),
            (65504.0, 0x7bff),
            (1e6, 0x7c00),
            (0.0, 0),
            (5.960_464_5e-8, 1),
        ] {
            assert_eq!(f32_to_f16(v), bits, "{v}");
        }
        for v in [150.0f32, 0.12, 0.75, 0.09, 3.3e-5, 1234.5] {
            let back = f16_to_f32(f32_to_f16(v));
            assert!((back - v).abs() <= v * 1e-3, "{v} -> {back}");
        }
    }

    #[test]
    fn direction_convention_matches_the_scene_generator() {
        // Centre column looks along -Z, a quarter to the right +X, top row up.
        assert!((direction(0.5, 0.5) - Vec3::NEG_Z).length() < 1e-5);
        assert!((direction(0.75, 0.5) - Vec3::X).length() < 1e-5);
        assert!((direction(0.5, 0.0) - Vec3::Y).length() < 1e-5);
        for (u, v) in [(0.1, 0.2), (0.6, 0.7), (0.9, 0.4)] {
            let (u2, v2) = uv(direction(u, v));
            assert!((u - u2).abs() < 1e-4 && (v - v2).abs() < 1e-4);
        }
    }

    #[test]
    fn rotation_moves_columns_by_the_azimuth() {
        let sky = EnvironmentImage::builtin_sky().unwrap();
        let w = sky.width as usize;
        // A whole-texel turn moves columns exactly.
        let turned = sky.rotated(360.0 * 3.0 / w as f32);
        for (j, (a, b)) in sky
            .texels
            .chunks_exact(w)
            .zip(turned.texels.chunks_exact(w))
            .enumerate()
        {
            for i in 0..w {
                let moved = b[(i + 3) % w];
                for k in 0..3 {
                    assert!(
                        (a[i][k] - moved[k]).abs() <= 1e-5 * a[i][k].max(1.0),
                        "row {j}"
                    );
                }
            }
        }
        // Half a texel is the mean of two neighbours; a full turn is the map.
        let half = sky.rotated(180.0 / w as f32);
        let expect = (sky.texels[0][0] + sky.texels[w - 1][0]) * 0.5;
        assert!((half.texels[0][0] - expect).abs() < 1e-5);
        assert_eq!(sky.rotated(360.0).texels, sky.texels);
        // The sun's glow moves with it: the brightest texel's column shifts by a quarter.
        let brightest = |m: &EnvironmentImage| {
            (0..m.texels.len())
                .max_by(|&a, &b| m.texels[a][0].total_cmp(&m.texels[b][0]))
                .unwrap()
                % w
        };
        assert_eq!(brightest(&sky.rotated(90.0)), (brightest(&sky) + w / 4) % w);
    }

    #[test]
    fn a_missing_or_malformed_map_is_refused_by_name() {
        let missing = EnvironmentImage::read_hdr(std::path::Path::new("no/such/sky.hdr"));
        let message = missing.unwrap_err().to_string();
        assert!(message.contains("no/such/sky.hdr"), "{message}");
        let garbage = EnvironmentImage::decode_hdr("bad.hdr", b"not an image");
        assert!(garbage.unwrap_err().to_string().contains("bad.hdr"));
    }

    #[test]
    fn builtin_sky_decodes_and_its_irradiance_is_plausible() {
        let sky = EnvironmentImage::builtin_sky().unwrap();
        assert_eq!((sky.width, sky.height), (256, 128));
        assert_eq!(sky.mip_levels(), 9);
        let sh = sky.irradiance_sh();
        let up = eval_sh(&sh, Vec3::Y);
        let down = eval_sh(&sh, Vec3::NEG_Y);
        // The sky above is much brighter than the dark ground below, and blue.
        assert!(up.z > 4.0 * down.z, "{up} vs {down}");
        assert!(up.z > up.x, "{up}");
        // A uniform map of radiance 1 gives irradiance pi everywhere.
        let white = EnvironmentImage {
            width: 64,
            height: 32,
            texels: vec![[1.0; 3]; 64 * 32],
        };
        let sh = white.irradiance_sh();
        for n in [
            Vec3::Y,
            Vec3::X,
            Vec3::NEG_Z,
            Vec3::new(1.0, 1.0, 1.0).normalize(),
        ] {
            let e = eval_sh(&sh, n);
            assert!((e.x - PI).abs() < 0.01, "{n}: {e}");
        }
    }

    #[test]
    fn bad_hdr_is_a_typed_error() {
        match EnvironmentImage::decode_hdr("junk", b"not an image") {
            Err(PassesError::Environment { name, .. }) => assert_eq!(name, "junk"),
            other => panic!("{other:?}"),
        }
    }
}
