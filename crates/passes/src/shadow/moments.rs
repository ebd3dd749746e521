//! Filterable shadow maps (shaders/shadow_moments.glsl, the bounds in
//! shaders/common/moments.glsl): after the tiles are drawn, each tile whose
//! depth changed this frame is turned into moments of depth (VSM, EVSM with
//! two or four components, or four moments for MSM), box-filtered separably
//! within the tile, and stored in a moment atlas with the depth atlas's
//! layout, so a view's `atlas_rect` addresses both. The resolve then reads
//! one bilinear lookup per light instead of a kernel of compares.
//!
//! With the tile cache on, the moment atlas is kept across frames like the
//! depth atlas ([`MomentAtlas`]): tiles that were not drawn keep their
//! moments, and only a change of the moment settings or the atlas size
//! refreshes every tile. Without the cache it is a transient of the frame.

use super::settings::{MomentKind, ShadowFilter, ShadowSettings};
use crate::frame_inputs::FrameInputs;
use crate::pipelines::{compute_layout, PipelineSet, ShaderVariant};
use crate::PassesError;
use glam::Vec4;
use penumbra_device::ash::vk;
use penumbra_device::{DescriptorWriter, Gpu, Image, ImageInfo, PipelineLayout};
use penumbra_frame::{Access, Graph, Handle, ImageDesc, ImportedImage, ResourceState};
use std::sync::Arc;

/// Format of the scratch image between the two blur directions.
pub const SCRATCH_FORMAT: vk::Format = vk::Format::R32G32B32A32_SFLOAT;

/// The state the moment atlas is left in at the end of a frame: read by the resolve.
const MOMENT_STATE: Access = Access::ComputeSampled;

/// What selects the moments and their shaders.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MomentKey {
    /// Which moments.
    pub kind: MomentKind,
    /// Bits per channel, 16 or 32.
    pub bits: u32,
    /// Box prefilter side in texels.
    pub blur: u32,
    /// EVSM exponents, clamped to what the format holds.
    pub exponents: [f32; 2],
}

impl MomentKey {
    /// The key of `settings`, if their filter is a filterable map.
    pub fn of(settings: &ShadowSettings) -> Option<Self> {
        let (kind, bits) = settings.filter.moments()?;
        Some(Self {
            kind,
            bits,
            blur: settings.moments.blur,
            exponents: settings.moments.clamped_exponents(bits),
        })
    }

    /// Format of the moment atlas: four channels (two of them unused by VSM
    /// and EVSM2, for one storage format everywhere); 16-bit MSM stores its
    /// quantized moments as unsigned normalized integers, the others floats.
    pub fn format(&self) -> vk::Format {
        match (self.bits, self.kind) {
            (16, MomentKind::Msm) => vk::Format::R16G16B16A16_UNORM,
            (16, _) => vk::Format::R16G16B16A16_SFLOAT,
            _ => vk::Format::R32G32B32A32_SFLOAT,
        }
    }

    /// The shader variant of blur direction `pass` (0: along x from depth, 1: along y).
    pub fn variant(&self, pass: u32) -> ShaderVariant {
        let storage = match self.format() {
            vk::Format::R16G16B16A16_UNORM => "rgba16",
            vk::Format::R16G16B16A16_SFLOAT => "rgba16f",
            _ => "rgba32f",
        };
        let defines = [
            ("PASS", pass.to_string()),
            ("BLUR", self.blur.to_string()),
            ("MOMENT_KIND", self.kind.define().to_string()),
            ("MOMENT_BITS", self.bits.to_string()),
            ("MOMENT_FORMAT", storage.to_string()),
        ];
        ShaderVariant {
            file: "shadow_moments.glsl",
            defines: defines.map(|(k, v)| (k.to_string(), v)).to_vec(),
        }
    }
}

/// Bytes of the moments pass's push constants (the shader's `Push`).
const PUSH_BYTES: u32 = 40;

/// The moments pass's layout: the depth atlas, the scratch image, the moment atlas.
pub fn layout(gpu: &Gpu) -> Result<Arc<PipelineLayout>, PassesError> {
    use vk::DescriptorType as D;
    let types = [
        D::COMBINED_IMAGE_SAMPLER,
        D::STORAGE_IMAGE,
        D::STORAGE_IMAGE,
    ];
    compute_layout(gpu, "shadow_moments.layout", &types, PUSH_BYTES)
}

/// Builds the two passes' pipelines of `key` unless they exist, after
/// checking that the device can store and filter its format.
pub fn ensure_pipelines(
    set: &mut PipelineSet,
    layout: &Arc<PipelineLayout>,
    gpu: &Gpu,
    key: MomentKey,
) -> Result<(), PassesError> {
    check_format(gpu, key)?;
    for pass in [0, 1] {
        set.add_compute(key.variant(pass), layout)?;
    }
    Ok(())
}

/// Refuses a filterable map whose format the device cannot write from
/// compute shaders or filter linearly (32-bit float filtering is optional
/// in Vulkan), naming the 16-bit form as the way out.
fn check_format(gpu: &Gpu, key: MomentKey) -> Result<(), PassesError> {
    let format = key.format();
    // SAFETY: the instance and physical device are `gpu`'s, alive while it is; the call only
    // queries.
    let props = unsafe {
        gpu.instance()
            .get_physical_device_format_properties(gpu.physical_device(), format)
    };
    let needed =
        vk::FormatFeatureFlags::STORAGE_IMAGE | vk::FormatFeatureFlags::SAMPLED_IMAGE_FILTER_LINEAR;
    if props.optimal_tiling_features.contains(needed) {
        return Ok(());
    }
    let label = ShadowFilter::Moments {
        kind: key.kind,
        bits: key.bits,
    }
    .label();
    Err(PassesError::InvalidSetting {
        name: "shadows.filter".into(),
        reason: format!(
            "{label} needs {format:?} as a storage image with linear filtering, which {} lacks{}",
            gpu.info().name,
            if key.bits == 32 {
                "; its 16-bit form may work"
            } else {
                ""
            }
        ),
    })
}

/// One tile whose moments are made this frame.
#[derive(Debug, Clone, PartialEq)]
pub struct MomentTile {
    /// Pass names start with it (the tile's, e.g. `shadow.light0.cascade0`).
    pub name: String,
    /// The tile's texels in both atlases: x, y, width, height.
    pub rect: [u32; 4],
    /// Its view's parameters (`ShadowView.params`: orthographic, near, far).
    pub params: Vec4,
}

/// The images the moments pass reads and writes.
#[derive(Debug, Clone, Copy)]
pub struct MomentTargets {
    /// The depth atlas, drawn this frame.
    pub depth_atlas: Handle<penumbra_frame::Image>,
    /// The moment atlas.
    pub moment_atlas: Handle<penumbra_frame::Image>,
    /// Whether the moment atlas holds other tiles' moments from earlier
    /// frames (otherwise it is a new transient).
    pub kept: bool,
}

/// Adds the passes that make `tiles`' moments from the depth atlas into
/// the moment atlas and returns the moment atlas. Per tile: along x into a
/// scratch image the size of the largest tile, then along y into the
/// moment atlas.
pub fn moment_passes<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    pipelines: &'a PipelineSet,
    targets: MomentTargets,
    tiles: &[MomentTile],
    key: MomentKey,
) -> Handle<penumbra_frame::Image> {
    let MomentTargets {
        depth_atlas: atlas,
        moment_atlas: mut moments,
        kept,
    } = targets;
    let Some(width) = tiles.iter().map(|t| t.rect[2]).max() else {
        return moments;
    };
    let height = tiles.iter().map(|t| t.rect[3]).max().unwrap_or(1);
    let mut scratch = g.create_image(
        "shadow.moments.scratch",
        ImageDesc::d2(SCRATCH_FORMAT, width, height),
    );
    for (i, tile) in tiles.iter().enumerate() {
        let push = Push::new(tile, key);
        let mut pass = g.add_pass(format!("{}.moments.x", tile.name));
        pass.read(atlas, Access::ComputeSampled);
        scratch = pass.write(scratch, Access::ComputeStorageWrite);
        let (arena, nearest, written) = (frame.arena, frame.samplers.nearest.raw(), scratch);
        pass.record(move |ctx| {
            let pipeline = pipelines.get(&key.variant(0))?;
            let set = arena
                .borrow_mut()
                .allocate(pipeline.layout().set_layouts()[0])?;
            DescriptorWriter::new()
                .sampled(0, ctx.image_view(atlas, None)?, nearest, ctx.layout(atlas)?)
                .storage_image(1, ctx.image_view(written, None)?)
                .write(ctx.device, set);
            push.dispatch(ctx, pipeline, set);
            Ok(())
        });
        let mut pass = g.add_pass(format!("{}.moments.y", tile.name));
        pass.read(atlas, Access::ComputeSampled);
        pass.read(scratch, Access::ComputeStorageRead);
        // Read-write keeps the other tiles' texels.
        let access = if i == 0 && !kept {
            Access::ComputeStorageWrite
        } else {
            Access::ComputeStorageReadWrite
        };
        moments = pass.write(moments, access);
        let (read, written) = (scratch, moments);
        pass.record(move |ctx| {
            let pipeline = pipelines.get(&key.variant(1))?;
            let set = arena
                .borrow_mut()
                .allocate(pipeline.layout().set_layouts()[0])?;
            DescriptorWriter::new()
                .sampled(0, ctx.image_view(atlas, None)?, nearest, ctx.layout(atlas)?)
                .storage_image(1, ctx.image_view(read, None)?)
                .storage_image(2, ctx.image_view(written, None)?)
                .write(ctx.device, set);
            push.dispatch(ctx, pipeline, set);
            Ok(())
        });
    }
    moments
}

/// The shader's push constants for one tile.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Push {
    rect: [u32; 4],
    params: [f32; 4],
    exponents: [f32; 2],
}

impl Push {
    fn new(tile: &MomentTile, key: MomentKey) -> Self {
        Self {
            rect: tile.rect,
            params: tile.params.to_array(),
            exponents: key.exponents,
        }
    }

    /// Binds `pipeline` and `set`, pushes, and dispatches over the tile.
    fn dispatch(
        &self,
        ctx: &penumbra_frame::PassContext<'_>,
        pipeline: &penumbra_device::Pipeline,
        set: vk::DescriptorSet,
    ) {
        pipeline.bind(ctx.device, ctx.cmd);
        pipeline.bind_sets(ctx.device, ctx.cmd, &[set]);
        pipeline.push_constants(ctx.device, ctx.cmd, bytemuck::bytes_of(self));
        let [_, _, w, h] = self.rect;
        // SAFETY: `ctx.cmd` is the frame's command buffer, recording while the executor runs this
        // pass, and the executor recorded the pass's barriers first; the compute pipeline and its
        // set (the declared atlas, scratch and moment images) are bound above; the group counts
        // cover the tile, and the shader skips invocations beyond it.
        unsafe {
            ctx.device
                .cmd_dispatch(ctx.cmd, w.div_ceil(8), h.div_ceil(8), 1)
        };
    }
}

/// The moment atlas kept across frames beside the persistent depth atlas.
#[derive(Default)]
pub struct MomentAtlas {
    image: Option<Image>,
    /// What its moments were made with; `None`: nothing valid.
    key: Option<MomentKey>,
    /// Whether the image's contents and layout are undefined.
    undefined: bool,
}

impl MomentAtlas {
    /// Makes the moment atlas `size`² texels for `key`, replacing one of
    /// another size or format (which goes to `retired`). Returns whether
    /// every tile's moments must be made afresh: the image is new, or its
    /// moments were made with other settings, or forgotten.
    pub fn ensure(
        &mut self,
        gpu: &Gpu,
        size: u32,
        key: MomentKey,
        retired: &mut Vec<Image>,
    ) -> Result<bool, PassesError> {
        let fits = self
            .image
            .as_ref()
            .is_some_and(|i| i.info().extent.width == size && i.info().format == key.format());
        if !fits {
            let usage = vk::ImageUsageFlags::STORAGE | vk::ImageUsageFlags::SAMPLED;
            let image = Image::new(
                gpu,
                "shadow.moments",
                ImageInfo::d2(key.format(), size, size, usage),
            )?;
            retired.extend(self.image.replace(image));
            self.undefined = true;
            self.key = None;
        }
        let refresh_all = self.key != Some(key);
        self.key = Some(key);
        Ok(refresh_all)
    }

    /// Imports the moment atlas into a frame graph; `None` before [`Self::ensure`].
    pub fn import(&mut self, g: &mut Graph<'_>) -> Option<Handle<penumbra_frame::Image>> {
        let image = self.image.as_ref()?;
        let info = image.info();
        let initial = if std::mem::take(&mut self.undefined) {
            ResourceState::Undefined
        } else {
            ResourceState::Access(MOMENT_STATE)
        };
        Some(g.import_image(
            "shadow.moments",
            ImageDesc::d2(info.format, info.extent.width, info.extent.height),
            ImportedImage {
                raw: image.raw(),
                initial,
                final_state: Some(ResourceState::Access(MOMENT_STATE)),
            },
        ))
    }

    /// Forgets the contents: after a reset, or when a frame that used the
    /// atlas failed (its layout is then unknown too).
    pub fn invalidate(&mut self) {
        self.key = None;
        self.undefined = true;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use penumbra_device::{ShaderCompiler, ShaderStage};

    /// Both passes of every kind and width compile, at the default blur and without one.
    #[test]
    fn every_moment_variant_compiles() {
        let compiler = ShaderCompiler::new(crate::pipelines::shader_sources(), None).unwrap();
        for kind in MomentKind::ALL {
            for bits in [16, 32] {
                for blur in [1, 5] {
                    let key = MomentKey {
                        kind,
                        bits,
                        blur,
                        exponents: [40.0, 5.0],
                    };
                    for pass in [0, 1] {
                        let v = key.variant(pass);
                        compiler
                            .compile(v.file, ShaderStage::Compute, &v.define_refs())
                            .unwrap_or_else(|e| panic!("{}: {e}", v.label()));
                    }
                }
            }
        }
    }

    #[test]
    fn exponents_are_clamped_to_the_format() {
        let mut settings = ShadowSettings::with_filter(ShadowFilter::Moments {
            kind: MomentKind::Evsm4,
            bits: 16,
        });
        let key = MomentKey::of(&settings).unwrap();
        assert_eq!(key.exponents, [5.54, 5.0]);
        assert_eq!(key.format(), vk::Format::R16G16B16A16_SFLOAT);
        settings.filter = ShadowFilter::Moments {
            kind: MomentKind::Msm,
            bits: 16,
        };
        assert_eq!(
            MomentKey::of(&settings).unwrap().format(),
            vk::Format::R16G16B16A16_UNORM
        );
        settings.filter = ShadowFilter::Hard;
        assert!(MomentKey::of(&settings).is_none());
    }
}
