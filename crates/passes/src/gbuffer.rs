//! G-buffer pass: depth (D32), world normal and base colour of the visible
//! surfaces, from the scene's meshes (shaders/gbuffer.glsl), and where the
//! temporal passes ask for them, motion vectors: each visible point's
//! place in the previous frame, by the camera's motion and by its mesh's
//! ([`MovedMesh`]).

use crate::cluster_cull::{DrawLists, ViewLists, CLASS_MASKED, CLASS_ONE_SIDED};
use crate::frame_inputs::FrameInputs;
use crate::gpu_scene::{Draw, GpuScene, VertexInputs};
use crate::pipelines::{binding, PipelineSet, ShaderVariant};
use crate::shadow::views::aabb_in_view;
use crate::PassesError;
use penumbra_device::ash::vk;
use penumbra_device::pipeline::GraphicsDesc;
use penumbra_device::{DescriptorWriter, Gpu, ImageInfo, PipelineLayout};
use penumbra_frame::{Access, Graph, Handle, Image, ImageDesc};
use std::sync::Arc;

/// Depth format of the G-buffer.
pub const DEPTH_FORMAT: vk::Format = vk::Format::D32_SFLOAT;
/// Format of the world-space normal (xyz) and view-space z (w; 0 where no
/// surface is), which the AO passes read together in one fetch. Half floats
/// hold z to 0.05% of the distance, well inside the AO tests' tolerances
/// (0.2% and up).
pub const NORMAL_FORMAT: vk::Format = vk::Format::R16G16B16A16_SFLOAT;
/// Base colour format (stored sRGB-encoded for precision in dark tones).
pub const BASE_COLOR_FORMAT: vk::Format = vk::Format::R8G8B8A8_SRGB;
/// Format of the motion vectors: uv in the previous frame minus uv now
/// (xy), view-space z in the previous frame (z), and 1 where only the
/// camera moved the point, 2 where its mesh moved too (w; 0: background).
pub const MOTION_FORMAT: vk::Format = vk::Format::R16G16B16A16_SFLOAT;

/// A mesh moved since the previous frame, as the G-buffer's motion
/// variants read it (`MovedMesh` in shaders/gbuffer.glsl).
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct MovedMesh {
    /// First vertex and vertex count of the mesh; two words of padding.
    pub range: [u32; 4],
    /// From where its vertices are now to where they were.
    pub previous_from_now: [f32; 16],
}

/// Bytes of the moved-mesh list's header (the count, padded to 16).
pub const MOVED_HEADER_BYTES: u64 = 16;

/// The G-buffer images, as written by [`gbuffer`].
#[derive(Debug, Clone, Copy)]
pub struct GBuffer {
    /// Hardware depth, 0 near .. 1 far (1: background).
    pub depth: Handle<Image>,
    /// World-space unit normal, facing the camera.
    pub normal: Handle<Image>,
    /// Linear base colour (sRGB-encoded storage).
    pub base_color: Handle<Image>,
    /// Motion vectors ([`MOTION_FORMAT`]), when asked for.
    pub motion: Option<Handle<Image>>,
    /// What the pass draws.
    pub stats: GeometryStats,
}

/// The G-buffer's draws in one frame: clusters outside the camera's
/// frustum, and one-sided clusters facing wholly away, are skipped.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct GeometryStats {
    /// Clusters in the scene.
    pub clusters: usize,
    /// Clusters drawn.
    pub draws: usize,
    /// Triangles drawn.
    pub triangles: u64,
    /// Draw calls recorded: one per cluster on the CPU path, one per
    /// pipeline on the device path.
    pub draw_calls: usize,
    /// Clusters outside the camera's frustum.
    pub outside: usize,
    /// One-sided clusters whose normal cone faces away from the camera.
    pub facing_away: usize,
    /// Clusters hidden behind what occlusion culling's first phase drew.
    pub occluded: usize,
    /// Whether the device culled and the draws were indirect.
    pub device_culled: bool,
}

impl GeometryStats {
    /// These stats after a frame that recorded `recorded`. The device's
    /// counts arrive when its frame has finished, so while the device culls
    /// the latest finished frame's counts stand beside this frame's
    /// clusters and draw calls.
    pub fn updated_by(self, recorded: GeometryStats) -> GeometryStats {
        if recorded.device_culled && self.device_culled {
            GeometryStats {
                clusters: recorded.clusters,
                draw_calls: recorded.draw_calls,
                ..self
            }
        } else {
            recorded
        }
    }
}

/// A G-buffer pipeline of the CPU path: with or without a texture, opaque
/// or alpha-masked, two- or one-sided (back faces culled).
pub fn cpu_variant(textured: bool, masked: bool, one_sided: bool) -> ShaderVariant {
    let mut defines = Vec::new();
    if textured {
        defines.push(("HAS_TEXTURE", "1"));
    }
    if masked {
        defines.push(("ALPHA_MASK", "1"));
    }
    if one_sided {
        defines.push(("ONE_SIDED", "1"));
    }
    ShaderVariant::new("gbuffer.glsl", &defines)
}

/// `variant` writing motion vectors too.
pub fn with_motion(mut variant: ShaderVariant) -> ShaderVariant {
    variant.defines.push(("MOTION".into(), "1".into()));
    variant
}

/// `variant`, with motion vectors when `motion`.
fn motion_if(variant: ShaderVariant, motion: bool) -> ShaderVariant {
    if motion {
        with_motion(variant)
    } else {
        variant
    }
}

fn has_define(variant: &ShaderVariant, define: &str) -> bool {
    variant.defines.iter().any(|(name, _)| name == define)
}

/// Whether a variant's pipeline culls back faces.
fn culls_back_faces(variant: &ShaderVariant) -> bool {
    has_define(variant, "ONE_SIDED")
}

/// The pipeline of the device path for draw list `list` (its
/// `cluster_cull::CLASS_*` bits: masked, one-sided).
pub fn indirect_variant(list: usize) -> ShaderVariant {
    let mut variant = cpu_variant(false, list & CLASS_MASKED != 0, list & CLASS_ONE_SIDED != 0);
    variant.defines.insert(0, ("INDIRECT".into(), "1".into()));
    variant
}

/// One material in the device path's table (`MaterialRecord` in
/// shaders/gbuffer.glsl).
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct MaterialRecord {
    base_color: [f32; 4],
    texture_index: u32,
    alpha_cutoff: f32,
    pad: [u32; 2],
}

/// `texture_index` of a material without a texture.
const NO_TEXTURE: u32 = u32::MAX;

/// The device path's material table: factors, texture indices and alpha
/// cutoffs in one buffer, every texture in one descriptor array.
pub struct BindlessMaterials {
    /// The [`MaterialRecord`]s.
    pub records: penumbra_device::Buffer,
    /// Set 1 of [`indirect_layout`]: the textures, in table order.
    pub textures: vk::DescriptorSet,
    /// The layout the indirect pipelines are built with.
    pub layout: Arc<PipelineLayout>,
    _arena: penumbra_device::DescriptorArena,
    _white: Option<(penumbra_device::Image, penumbra_device::ImageView)>,
}

/// Allocates from `arena` a set of `layout` whose binding 0 is an array of
/// `views` in order, sampled with `sampler`.
pub(crate) fn texture_array_set(
    gpu: &Gpu,
    arena: &mut penumbra_device::DescriptorArena,
    layout: vk::DescriptorSetLayout,
    views: &[&penumbra_device::ImageView],
    sampler: vk::Sampler,
) -> Result<vk::DescriptorSet, PassesError> {
    let set = arena.allocate(layout)?;
    let mut writer = DescriptorWriter::new();
    for (i, view) in views.iter().enumerate() {
        writer = writer.sampled_element(
            0,
            i as u32,
            view.raw(),
            sampler,
            vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
        );
    }
    writer.write(gpu.device(), set);
    Ok(set)
}

/// A 1×1 white texture: what a texture array holds where a scene has no
/// texture, so that every descriptor is valid.
pub(crate) fn white_texel(
    gpu: &Gpu,
    name: &str,
) -> Result<(penumbra_device::Image, penumbra_device::ImageView), PassesError> {
    let info = ImageInfo::d2(
        vk::Format::R8G8B8A8_UNORM,
        1,
        1,
        vk::ImageUsageFlags::SAMPLED | vk::ImageUsageFlags::TRANSFER_DST,
    );
    let image = penumbra_device::Image::new(gpu, name, info)?;
    penumbra_device::transfer::upload_image(gpu, &image, 0, &[255; 4])?;
    let view = penumbra_device::ImageView::of(gpu, &image)?;
    Ok((image, view))
}

/// Most textures the device path binds at once; a scene with more is
/// drawn by the CPU path.
pub const MAX_BINDLESS_TEXTURES: usize = 1024;

impl BindlessMaterials {
    /// The table of `scene`'s materials, and the indirect pipelines built
    /// for it; `None` when the scene has more than
    /// [`MAX_BINDLESS_TEXTURES`] textures.
    pub fn new(
        gpu: &Gpu,
        scene: &GpuScene,
        sampler: vk::Sampler,
        pipelines: &mut PipelineSet,
    ) -> Result<Option<Self>, PassesError> {
        let textured: Vec<&penumbra_device::ImageView> = scene
            .materials
            .iter()
            .filter_map(|m| m.texture.as_ref().map(|(_, view)| view))
            .collect();
        if textured.len() > MAX_BINDLESS_TEXTURES {
            return Ok(None);
        }
        let mut next_texture = 0u32;
        let records: Vec<MaterialRecord> = scene
            .materials
            .iter()
            .map(|m| MaterialRecord {
                base_color: m.base_color.to_array(),
                texture_index: match m.texture {
                    Some(_) => {
                        next_texture += 1;
                        next_texture - 1
                    }
                    None => NO_TEXTURE,
                },
                alpha_cutoff: m.alpha_cutoff.unwrap_or(0.0),
                pad: [0; 2],
            })
            .collect();
        let records = penumbra_device::transfer::upload_buffer(
            gpu,
            "gbuffer.materials",
            bytemuck::cast_slice(&records),
            vk::BufferUsageFlags::STORAGE_BUFFER,
        )?;
        // The array holds at least one texture: a scene without any binds
        // one white texel there, never read, so every descriptor is valid.
        let white = if textured.is_empty() {
            Some(white_texel(gpu, "gbuffer.white")?)
        } else {
            None
        };
        let textured: Vec<&penumbra_device::ImageView> = match &white {
            Some((_, view)) => vec![view],
            None => textured,
        };
        let layout = indirect_layout(gpu, textured.len() as u32)?;
        let mut arena = penumbra_device::DescriptorArena::new(gpu, "gbuffer.textures");
        let textures =
            texture_array_set(gpu, &mut arena, layout.set_layouts()[1], &textured, sampler)?;
        crate::shadow::render::build_indirect_pipelines(pipelines, &layout)?;
        for list in 0..4 {
            add_pipeline(pipelines, indirect_variant(list), &layout)?;
            add_pipeline(pipelines, with_motion(indirect_variant(list)), &layout)?;
        }
        Ok(Some(Self {
            records,
            textures,
            layout,
            _arena: arena,
            _white: white,
        }))
    }
}

/// The moved-mesh list's binding in set 0 of either path (read by the
/// motion variants only).
fn moved_binding() -> vk::DescriptorSetLayoutBinding<'static> {
    binding(
        2,
        vk::DescriptorType::STORAGE_BUFFER,
        vk::ShaderStageFlags::VERTEX,
    )
}

/// The device path's layout: set 0 the frame uniforms, the material
/// table and the moved meshes, set 1 `texture_count` textures; a
/// view-projection as push constant (read by the masked shadow casters
/// that share it).
pub fn indirect_layout(gpu: &Gpu, texture_count: u32) -> Result<Arc<PipelineLayout>, PassesError> {
    let stages = vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT;
    let frame = [
        binding(0, vk::DescriptorType::UNIFORM_BUFFER, stages),
        binding(
            1,
            vk::DescriptorType::STORAGE_BUFFER,
            vk::ShaderStageFlags::FRAGMENT,
        ),
        moved_binding(),
    ];
    let textures = [binding(
        0,
        vk::DescriptorType::COMBINED_IMAGE_SAMPLER,
        vk::ShaderStageFlags::FRAGMENT,
    )
    .descriptor_count(texture_count)];
    Ok(Arc::new(PipelineLayout::new(
        gpu,
        "gbuffer.indirect.layout",
        &[&frame, &textures],
        64,
    )?))
}

/// Builds the graphics pipeline description of one G-buffer variant (the
/// motion variants add [`MOTION_FORMAT`] to the colour formats).
pub fn pipeline_desc<'a>(vertex: &'a [u32], fragment: &'a [u32]) -> GraphicsDesc<'a> {
    let (vertex_bindings, vertex_attributes) = VertexInputs::All.describe();
    GraphicsDesc {
        vertex,
        fragment: Some(fragment),
        vertex_bindings,
        vertex_attributes,
        color_formats: vec![NORMAL_FORMAT, BASE_COLOR_FORMAT],
        depth_format: Some(DEPTH_FORMAT),
        depth_test: true,
        depth_write: true,
        depth_compare: vk::CompareOp::LESS,
        depth_clamp: false,
        depth_bias: false,
        // Scenes may contain open or single-sided geometry: draw both sides.
        cull_mode: vk::CullModeFlags::NONE,
        front_face: vk::FrontFace::COUNTER_CLOCKWISE,
    }
}

/// The CPU path's pipeline layout: set 0 the frame uniforms (and, at
/// binding 2, the moved meshes), set 1 the material texture (bound only
/// by the textured variants); the base colour factor and the alpha cutoff
/// are push constants.
pub fn layout(gpu: &Gpu) -> Result<Arc<PipelineLayout>, PassesError> {
    let stages = vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT;
    let frame = [
        binding(0, vk::DescriptorType::UNIFORM_BUFFER, stages),
        moved_binding(),
    ];
    let texture = [binding(
        0,
        vk::DescriptorType::COMBINED_IMAGE_SAMPLER,
        vk::ShaderStageFlags::FRAGMENT,
    )];
    Ok(Arc::new(PipelineLayout::new(
        gpu,
        "gbuffer.layout",
        &[&frame, &texture],
        32,
    )?))
}

/// Builds the CPU path's eight variants, each with and without motion
/// vectors.
pub fn build_pipelines(
    set: &mut PipelineSet,
    layout: &Arc<PipelineLayout>,
) -> Result<(), PassesError> {
    for bits in 0..8 {
        let variant = cpu_variant(bits & 1 != 0, bits & 2 != 0, bits & 4 != 0);
        add_pipeline(set, with_motion(variant.clone()), layout)?;
        add_pipeline(set, variant, layout)?;
    }
    Ok(())
}

/// Builds one variant, culling back faces where it says so.
fn add_pipeline(
    set: &mut PipelineSet,
    variant: ShaderVariant,
    layout: &Arc<PipelineLayout>,
) -> Result<(), PassesError> {
    let one_sided = culls_back_faces(&variant);
    let motion = has_define(&variant, "MOTION");
    set.add_graphics(variant, layout, |vs, fs| {
        let mut desc = pipeline_desc(vs, fs);
        if one_sided {
            desc.cull_mode = vk::CullModeFlags::BACK;
        }
        if motion {
            desc.color_formats.push(MOTION_FORMAT);
        }
        desc
    })
}

/// How the G-buffer gets its draws.
#[derive(Clone, Copy)]
pub enum GeometryPath<'a> {
    /// The CPU culls clusters by frustum and draws each one, binding
    /// each material's pipeline, set and colour where the material changes.
    Cpu,
    /// The device culled ([`crate::cluster_cull`]): one indirect draw per
    /// pipeline, materials read from the table.
    Device {
        /// The frame's draw lists.
        lists: DrawLists,
        /// The camera's lists in them.
        view: ViewLists,
        /// The material table.
        materials: &'a BindlessMaterials,
        /// The material table's buffer, imported into the frame.
        records: Handle<penumbra_frame::Buffer>,
    },
}

/// Adds the G-buffer pass. With `previous`, it draws on top of that
/// G-buffer (occlusion culling's second phase) instead of clearing. With
/// `moved` (the meshes moved since the previous frame: a count, then
/// [`MovedMesh`]es) it writes motion vectors too.
pub fn gbuffer<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    scene: &'a GpuScene,
    pipelines: &'a PipelineSet,
    path: GeometryPath<'a>,
    previous: Option<&GBuffer>,
    moved: Option<Handle<penumbra_frame::Buffer>>,
) -> GBuffer {
    let (w, h) = frame.size;
    let motion = moved.is_some();
    let (mut pass, targets) = match previous {
        None => {
            let depth = g.create_image("gbuffer.depth", ImageDesc::d2(DEPTH_FORMAT, w, h));
            let normal = g.create_image("gbuffer.normal", ImageDesc::d2(NORMAL_FORMAT, w, h));
            let base_color =
                g.create_image("gbuffer.base_color", ImageDesc::d2(BASE_COLOR_FORMAT, w, h));
            let motion_vectors = motion
                .then(|| g.create_image("gbuffer.motion", ImageDesc::d2(MOTION_FORMAT, w, h)));
            let mut pass = g.add_pass("gbuffer");
            let targets = Targets {
                depth: pass.write(depth, Access::DepthAttachmentWrite),
                normal: pass.write(normal, Access::ColorAttachmentWrite),
                base_color: pass.write(base_color, Access::ColorAttachmentWrite),
                motion: motion_vectors.map(|m| pass.write(m, Access::ColorAttachmentWrite)),
                size: (w, h),
                load: false,
            };
            (pass, targets)
        }
        Some(previous) => {
            let mut pass = g.add_pass("gbuffer.occluded");
            let targets = Targets {
                depth: pass.write(previous.depth, Access::DepthAttachmentReadWrite),
                normal: pass.write(previous.normal, Access::ColorAttachmentReadWrite),
                base_color: pass.write(previous.base_color, Access::ColorAttachmentReadWrite),
                motion: previous
                    .motion
                    .map(|m| pass.write(m, Access::ColorAttachmentReadWrite)),
                size: (w, h),
                load: true,
            };
            (pass, targets)
        }
    };
    if let Some(moved) = moved {
        pass.read(moved, Access::VertexStorageRead);
    }
    pass.read(frame.uniforms, Access::VertexUniformBuffer);
    pass.read(frame.positions, Access::VertexBuffer);
    pass.read(frame.attributes, Access::VertexBuffer);
    pass.read(frame.indices, Access::IndexBuffer);
    let uniforms = frame.uniforms;
    let arena = frame.arena;
    let stats = match path {
        GeometryPath::Cpu => {
            let material_sets = frame.material_sets;
            // Clusters outside the camera's frustum are not drawn.
            let visible: Vec<&'a Draw> = scene
                .draws
                .iter()
                .filter(|d| aabb_in_view(&frame.view_proj, d.bounds.min, d.bounds.max))
                .collect();
            let stats = GeometryStats {
                clusters: scene.draws.len(),
                draws: visible.len(),
                triangles: visible.iter().map(|d| u64::from(d.index_count / 3)).sum(),
                draw_calls: visible.len(),
                outside: scene.draws.len() - visible.len(),
                ..GeometryStats::default()
            };
            pass.record(move |ctx| {
                let (d, cmd) = (ctx.device, ctx.cmd);
                let plain = pipelines.get(&cpu_variant(false, false, false))?;
                let set = frame_set(ctx, arena, plain.layout(), uniforms, None, moved)?;
                targets.begin(ctx)?;
                scene.bind_geometry(d, cmd, true);
                // Pipeline, sets and colour change only where the material
                // does (a mesh's clusters are consecutive): one bind per
                // run, not per draw.
                let mut bound: Option<(usize, bool)> = None;
                for &draw in &visible {
                    if bound != Some((draw.material, draw.mirrored)) {
                        let material = &scene.materials[draw.material];
                        let texture_set = material_sets.get(draw.material).copied().flatten();
                        let pipeline = pipelines.get(&motion_if(
                            cpu_variant(
                                texture_set.is_some(),
                                material.alpha_cutoff.is_some(),
                                // A mirrored mesh's front faces are clockwise.
                                !material.double_sided && !draw.mirrored,
                            ),
                            motion,
                        ))?;
                        pipeline.bind(d, cmd);
                        match texture_set {
                            Some(texture_set) => pipeline.bind_sets(d, cmd, &[set, texture_set]),
                            None => pipeline.bind_sets(d, cmd, &[set]),
                        }
                        let push = CpuPush {
                            base_color: material.base_color.to_array(),
                            alpha_cutoff: material.alpha_cutoff.unwrap_or(0.0),
                            pad: [0.0; 3],
                        };
                        pipeline.push_constants(d, cmd, bytemuck::bytes_of(&push));
                        bound = Some((draw.material, draw.mirrored));
                    }
                    scene.draw(d, cmd, draw);
                }
                targets.end(ctx);
                Ok(())
            });
            stats
        }
        GeometryPath::Device {
            lists,
            view,
            materials,
            records,
        } => {
            lists.read_in(&mut pass);
            pass.read(records, Access::FragmentStorageRead);
            let stats = GeometryStats {
                clusters: scene.draws.len(),
                draw_calls: view.lists.iter().filter(|l| l.1 > 0).count(),
                device_culled: true,
                ..GeometryStats::default()
            };
            pass.record(move |ctx| {
                let (d, cmd) = (ctx.device, ctx.cmd);
                let set = frame_set(
                    ctx,
                    arena,
                    &materials.layout,
                    uniforms,
                    Some(records),
                    moved,
                )?;
                targets.begin(ctx)?;
                scene.bind_geometry(d, cmd, true);
                for (list, &(_, capacity)) in view.lists.iter().enumerate() {
                    if capacity == 0 {
                        continue;
                    }
                    let pipeline = pipelines.get(&motion_if(indirect_variant(list), motion))?;
                    pipeline.bind(d, cmd);
                    pipeline.bind_sets(d, cmd, &[set, materials.textures]);
                    lists.draw(ctx, &view, list)?;
                }
                targets.end(ctx);
                Ok(())
            });
            stats
        }
    };
    GBuffer {
        depth: targets.depth,
        normal: targets.normal,
        base_color: targets.base_color,
        motion: targets.motion,
        stats,
    }
}

/// Adds the G-buffer's floor (benchmark only): the triangles the G-buffer
/// draws, drawn depth-only with the shadow passes' empty-fragment pipeline
/// into a depth image of the same size, one call per list on the device
/// path (one per cluster on the CPU path). Its output is marked so that it
/// is not culled.
pub fn gbuffer_floor<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    scene: &'a GpuScene,
    pipelines: &'a PipelineSet,
    path: GeometryPath<'a>,
) -> Handle<Image> {
    let (w, h) = frame.size;
    let depth = g.create_image("gbuffer.floor.depth", ImageDesc::d2(DEPTH_FORMAT, w, h));
    let mut pass = g.add_pass("gbuffer.floor");
    let depth = pass.write(depth, Access::DepthAttachmentWrite);
    pass.read(frame.positions, Access::VertexBuffer);
    pass.read(frame.indices, Access::IndexBuffer);
    let view_proj = frame.view_proj;
    let visible: Vec<&'a Draw> = match path {
        GeometryPath::Cpu => scene
            .draws
            .iter()
            .filter(|d| aabb_in_view(&view_proj, d.bounds.min, d.bounds.max))
            .collect(),
        GeometryPath::Device { lists, .. } => {
            lists.read_in(&mut pass);
            Vec::new()
        }
    };
    pass.record(move |ctx| {
        let (d, cmd) = (ctx.device, ctx.cmd);
        let pipeline = pipelines.get(&crate::shadow::render::floor_variant())?;
        let area = full_area(w, h);
        crate::shadow::render::begin_depth_rendering(ctx, depth, area, area, (0.0, 0.0))?;
        pipeline.bind(d, cmd);
        pipeline.push_constants(d, cmd, bytemuck::bytes_of(&view_proj));
        scene.bind_geometry(d, cmd, false);
        match path {
            GeometryPath::Cpu => {
                for &draw in &visible {
                    scene.draw(d, cmd, draw);
                }
            }
            GeometryPath::Device { lists, view, .. } => {
                for list in 0..view.lists.len() {
                    lists.draw(ctx, &view, list)?;
                }
            }
        }
        // SAFETY: the rendering begun above is still active in `cmd`.
        unsafe { d.cmd_end_rendering(cmd) };
        Ok(())
    });
    g.mark_output(depth);
    depth
}

/// The CPU path's push constants (`Push` in shaders/gbuffer.glsl).
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct CpuPush {
    base_color: [f32; 4],
    alpha_cutoff: f32,
    pad: [f32; 3],
}

/// Set 0 of either path: the frame uniforms, the material table on the
/// device path, and the moved meshes for the motion variants.
pub(crate) fn frame_set(
    ctx: &penumbra_frame::PassContext<'_>,
    arena: &std::cell::RefCell<penumbra_device::DescriptorArena>,
    layout: &PipelineLayout,
    uniforms: Handle<penumbra_frame::Buffer>,
    records: Option<Handle<penumbra_frame::Buffer>>,
    moved: Option<Handle<penumbra_frame::Buffer>>,
) -> Result<vk::DescriptorSet, PassesError> {
    let set = arena.borrow_mut().allocate(layout.set_layouts()[0])?;
    let mut writer = DescriptorWriter::new().buffer(
        0,
        vk::DescriptorType::UNIFORM_BUFFER,
        ctx.buffer(uniforms)?,
        0,
        vk::WHOLE_SIZE,
    );
    if let Some(records) = records {
        writer = writer.buffer(
            1,
            vk::DescriptorType::STORAGE_BUFFER,
            ctx.buffer(records)?,
            0,
            vk::WHOLE_SIZE,
        );
    }
    if let Some(moved) = moved {
        writer = writer.buffer(
            2,
            vk::DescriptorType::STORAGE_BUFFER,
            ctx.buffer(moved)?,
            0,
            vk::WHOLE_SIZE,
        );
    }
    writer.write(ctx.device, set);
    Ok(set)
}

/// The pass's attachments: depth, normal, base colour and, when asked
/// for, motion.
#[derive(Clone, Copy)]
struct Targets {
    depth: Handle<Image>,
    normal: Handle<Image>,
    base_color: Handle<Image>,
    motion: Option<Handle<Image>>,
    size: (u32, u32),
    /// Keep what an earlier pass drew (else clear).
    load: bool,
}

impl Targets {
    /// Begins rendering into the cleared attachments, viewport set.
    fn begin(&self, ctx: &penumbra_frame::PassContext<'_>) -> Result<(), PassesError> {
        let clear_color = |c: [f32; 4]| vk::ClearValue {
            color: vk::ClearColorValue { float32: c },
        };
        let mut colors = vec![
            attachment(
                ctx.image_view(self.normal, None)?,
                vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL,
                clear_color([0.0; 4]),
            ),
            attachment(
                ctx.image_view(self.base_color, None)?,
                vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL,
                clear_color([0.0; 4]),
            ),
        ];
        if let Some(motion) = self.motion {
            colors.push(attachment(
                ctx.image_view(motion, None)?,
                vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL,
                clear_color([0.0; 4]),
            ));
        }
        let depth_attachment = crate::shadow::render::far_depth_attachment(
            ctx.image_view(self.depth, None)?,
            vk::ImageLayout::DEPTH_ATTACHMENT_OPTIMAL,
        );
        let (colors, depth_attachment) = if self.load {
            (
                colors
                    .into_iter()
                    .map(|c| c.load_op(vk::AttachmentLoadOp::LOAD))
                    .collect(),
                depth_attachment.load_op(vk::AttachmentLoadOp::LOAD),
            )
        } else {
            (colors, depth_attachment)
        };
        let area = full_area(self.size.0, self.size.1);
        // SAFETY: `ctx.cmd` is the frame's command buffer, recording while the executor runs the
        // G-buffer pass, and the executor's barriers put the three attachments, declared writes of
        // this pass (read-writes when loaded), in the attachment layouts named; their views live
        // until the frame finishes; the rendering info borrows `colors` and `depth_attachment`,
        // locals alive for the call, and `area` is the attachments' full extent. No rendering is active yet in this command
        // buffer.
        unsafe {
            ctx.device.cmd_begin_rendering(
                ctx.cmd,
                &vk::RenderingInfo::default()
                    .render_area(area)
                    .layer_count(1)
                    .color_attachments(&colors)
                    .depth_attachment(&depth_attachment),
            );
            set_viewport(ctx.device, ctx.cmd, area);
        }
        Ok(())
    }

    /// Ends the rendering [`Self::begin`] began.
    fn end(&self, ctx: &penumbra_frame::PassContext<'_>) {
        // SAFETY: called after `begin` in the same recording; nothing in between ended the
        // rendering.
        unsafe { ctx.device.cmd_end_rendering(ctx.cmd) };
    }
}

/// A cleared, stored attachment.
pub(crate) fn attachment(
    view: vk::ImageView,
    layout: vk::ImageLayout,
    clear: vk::ClearValue,
) -> vk::RenderingAttachmentInfo<'static> {
    vk::RenderingAttachmentInfo::default()
        .image_view(view)
        .image_layout(layout)
        .load_op(vk::AttachmentLoadOp::CLEAR)
        .store_op(vk::AttachmentStoreOp::STORE)
        .clear_value(clear)
}

/// Records one full-screen triangle into `target` (cleared to zero, `w`×`h`)
/// with `pipeline`, its descriptor `set` and `push` constants (may be empty):
/// the body of every full-screen pass.
pub(crate) fn draw_fullscreen(
    d: &penumbra_device::ash::Device,
    cmd: vk::CommandBuffer,
    target: vk::ImageView,
    (w, h): (u32, u32),
    pipeline: &penumbra_device::Pipeline,
    set: vk::DescriptorSet,
    push: &[u8],
) {
    let clear = vk::ClearValue {
        color: vk::ClearColorValue { float32: [0.0; 4] },
    };
    let colors = [attachment(
        target,
        vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL,
        clear,
    )];
    let area = full_area(w, h);
    // SAFETY: every caller passes the recording command buffer of the pass it records (the
    // executor's) and a view of a declared colour-attachment write in COLOR_ATTACHMENT_OPTIMAL,
    // sized `w`×`h`; `colors` outlives the call; no rendering is active in `cmd` (each pass begins
    // and ends its own).
    unsafe {
        d.cmd_begin_rendering(
            cmd,
            &vk::RenderingInfo::default()
                .render_area(area)
                .layer_count(1)
                .color_attachments(&colors),
        );
        set_viewport(d, cmd, area);
    }
    pipeline.bind(d, cmd);
    pipeline.bind_sets(d, cmd, &[set]);
    if !push.is_empty() {
        pipeline.push_constants(d, cmd, push);
    }
    // SAFETY: the rendering begun above is active, the pipeline (full-screen, no vertex input) and
    // its set are bound, so the draw of 3 vertices reads nothing else; then the rendering ends in
    // the same command buffer.
    unsafe {
        d.cmd_draw(cmd, 3, 1, 0, 0);
        d.cmd_end_rendering(cmd);
    }
}

/// The whole `w`×`h` target.
pub(crate) fn full_area(w: u32, h: u32) -> vk::Rect2D {
    vk::Rect2D {
        offset: vk::Offset2D::default(),
        extent: vk::Extent2D {
            width: w,
            height: h,
        },
    }
}

/// Sets the viewport and scissor to `area`.
///
/// # Safety
/// `cmd` must be recording.
pub(crate) unsafe fn set_viewport(
    d: &penumbra_device::ash::Device,
    cmd: vk::CommandBuffer,
    area: vk::Rect2D,
) {
    let viewport = vk::Viewport {
        x: area.offset.x as f32,
        y: area.offset.y as f32,
        width: area.extent.width as f32,
        height: area.extent.height as f32,
        min_depth: 0.0,
        max_depth: 1.0,
    };
    // SAFETY: the caller guarantees (this function's # Safety) that `cmd` is recording; `viewport`
    // and `area` are locals alive for the calls, and every pipeline here has one viewport and one
    // scissor as dynamic state.
    unsafe {
        d.cmd_set_viewport(cmd, 0, &[viewport]);
        d.cmd_set_scissor(cmd, 0, &[area]);
    }
}
