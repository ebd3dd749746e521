//! The scene's acceleration structures, which ray-traced shadows
//! ([`crate::shadow::ShadowFilter::RayTraced`], issue 21) query: one
//! compacted bottom-level structure per mesh over its triangles as they lie
//! in the scene's position buffer when it is built, and per frame slot a
//! top-level structure over them.
//!
//! The bottom levels are built once, on the first frame that traces rays
//! (resource creation, outside the frame: compaction reads the built size
//! back). A mesh moved after that keeps its structure: its instance carries
//! the move (its transform now after the inverse of the one it was built
//! at), so a move costs a top-level rebuild, which the frame itself runs as
//! a graph pass before its ray queries ([`RayScene::top_level_pass`]). Each
//! frame slot has its own top level, rebuilt when the scene moved since its
//! last build, so no frame rebuilds what a frame in flight reads. Meshes of
//! alpha-masked materials are not opaque to the traversal: each candidate
//! hit is tested against the material's alpha at the hit
//! ([`RayMaterials`]), as the shadow maps and the reference cut them out.

use crate::gpu_scene::{GpuScene, MeshUpload, POSITION_STRIDE};
use crate::PassesError;
use glam::Mat4;
use penumbra_device::accel::{self, AccelerationStructure, Instance, TopLevel, TriangleGeometry};
use penumbra_device::ash::vk;
use penumbra_device::transfer::upload_buffer;
use penumbra_device::DescriptorWriter;
use penumbra_device::{Buffer, DescriptorArena, Gpu, Image, ImageView, PipelineLayout};
use penumbra_frame::{
    Access, BufferDesc, Graph, Handle, ImportedBuffer, PassBuilder, PassContext, ResourceState,
};
use std::sync::Arc;

/// How far off the surface, along its normal, shadow rays start: this
/// fraction of the scene's bounding-box diagonal, the reference's ε
/// (tools/reference), so that both judge receivers at corners and grazing
/// light alike.
pub const RAY_OFFSET_SCALE: f32 = 1e-4;

/// The ray offset ([`RAY_OFFSET_SCALE`]) for `scene`, at least 10⁻⁶.
pub fn ray_offset(scene: &GpuScene) -> f32 {
    let b = scene.bounds;
    let diagonal = if b.is_empty() {
        0.0
    } else {
        (b.max - b.min).length()
    };
    (diagonal * RAY_OFFSET_SCALE).max(1e-6)
}

/// What the passes that trace rays (the shadow resolve's traced filters,
/// RTAO) bind besides their usual inputs (shaders/common/ray_queries.glsl):
/// the frame's top-level structure, the alpha tables (made outside frames,
/// outliving the frames that read them), and the scene's index and
/// attribute buffers of the frame (alpha-masked hits read uvs).
#[derive(Debug, Clone, Copy)]
pub struct RayBindings {
    /// The top-level structure's storage in the frame graph
    /// ([`crate::ray_scene::RayScene::top_level_pass`]).
    pub top: Handle<penumbra_frame::Buffer>,
    /// The top-level acceleration structure.
    pub structure: vk::AccelerationStructureKHR,
    /// [`crate::ray_scene::RayMaterials::meshes`].
    pub meshes: vk::Buffer,
    /// [`crate::ray_scene::RayMaterials::materials`].
    pub materials: vk::Buffer,
    /// Set 1: the textures.
    pub textures: vk::DescriptorSet,
    /// The scene's indices.
    pub indices: Handle<penumbra_frame::Buffer>,
    /// The scene's vertex attributes.
    pub attributes: Handle<penumbra_frame::Buffer>,
    /// How far off the surface rays start ([`ray_offset`]).
    pub offset: f32,
}

impl RayBindings {
    /// Declares what a pass that traces reads of the frame: the top level
    /// and the scene's indices and attributes.
    pub fn declare_reads(&self, pass: &mut PassBuilder<'_, '_>) {
        pass.read(self.top, Access::ComputeAccelerationStructureRead);
        pass.read(self.indices, Access::ComputeStorageRead);
        pass.read(self.attributes, Access::ComputeStorageRead);
    }

    /// Adds the traced layout's ray bindings of set 0 to `writer`
    /// (shaders/common/ray_queries.glsl: 13, 15–18).
    pub fn write(
        &self,
        ctx: &PassContext<'_>,
        writer: DescriptorWriter,
    ) -> Result<DescriptorWriter, PassesError> {
        let storage = vk::DescriptorType::STORAGE_BUFFER;
        let whole = vk::WHOLE_SIZE;
        Ok(writer
            .acceleration_structure(13, self.structure)
            .buffer(15, storage, self.meshes, 0, whole)
            .buffer(16, storage, ctx.buffer(self.indices)?, 0, whole)
            .buffer(17, storage, ctx.buffer(self.attributes)?, 0, whole)
            .buffer(18, storage, self.materials, 0, whole))
    }
}

/// A mesh's bottom level and the mesh transform its triangles had when it
/// was built.
struct MeshStructure {
    structure: AccelerationStructure,
    built_at: Mat4,
}

/// A frame slot's top level and the scene version it was last built for.
struct SlotTopLevel {
    top: TopLevel,
    built: Option<u64>,
    /// Whether this slot's current frame rebuilds it.
    rebuild: bool,
}

/// The acceleration structures of a [`GpuScene`].
pub struct RayScene {
    /// One per scene mesh (`None`: a mesh without triangles).
    meshes: Vec<Option<MeshStructure>>,
    /// One per frame slot, made on its first frame that traces.
    tops: Vec<Option<SlotTopLevel>>,
    /// Counts the moves: a top level built for an older version is stale.
    version: u64,
}

impl RayScene {
    /// Builds every mesh's structure over `scene` for `slots` frame slots.
    /// `uploads` holds the new vertex data of meshes whose copy into the
    /// scene's buffers has not run yet; the others are read from the
    /// buffers.
    pub fn build(
        gpu: &Gpu,
        scene: &GpuScene,
        uploads: &[(usize, MeshUpload)],
        slots: usize,
    ) -> Result<Self, PassesError> {
        let meshes = (0..scene.meshes.len())
            .map(|m| {
                let upload = uploads.iter().find(|(u, _)| *u == m).map(|(_, u)| u);
                mesh_structure(gpu, scene, m, upload)
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            meshes,
            tops: (0..slots).map(|_| None).collect(),
            version: 0,
        })
    }

    /// Notes that a mesh moved: every slot's top level is rebuilt on its
    /// next frame that traces.
    pub fn mark_moved(&mut self) {
        self.version += 1;
    }

    /// Forgets what every slot's top level holds (after a frame that may
    /// not have run its build): each is rebuilt on its next frame.
    pub fn invalidate(&mut self) {
        for top in self.tops.iter_mut().flatten() {
            top.built = None;
        }
    }

    /// Readies slot `slot`'s top level for its frame, whose previous frame
    /// has finished: where the scene moved since it was built, writes the
    /// instances at the meshes' current transforms (`scene`), for the
    /// frame's [`Self::top_level_pass`] to rebuild it.
    pub fn prepare_slot(
        &mut self,
        gpu: &Gpu,
        scene: &GpuScene,
        slot: usize,
    ) -> Result<(), PassesError> {
        let entry = match &mut self.tops[slot] {
            Some(entry) => entry,
            empty => empty.insert(SlotTopLevel {
                top: TopLevel::new(
                    gpu,
                    &format!("ray.scene (slot {slot})"),
                    self.meshes.len() as u32,
                )?,
                built: None,
                rebuild: false,
            }),
        };
        entry.rebuild = entry.built != Some(self.version);
        if !entry.rebuild {
            return Ok(());
        }
        let instances: Vec<Instance> = self
            .meshes
            .iter()
            .enumerate()
            .filter_map(|(m, s)| {
                let s = s.as_ref()?;
                let now = scene.meshes[m].transform;
                let moved = now * s.built_at.inverse();
                let rows = moved.transpose().to_cols_array_2d();
                Some(Instance {
                    transform: [rows[0], rows[1], rows[2]],
                    custom_index: m as u32,
                    structure: s.structure.device_address(),
                })
            })
            .collect();
        entry.top.write_instances(&instances)?;
        entry.built = Some(self.version);
        Ok(())
    }

    /// Slot `slot`'s top level in frame graph `g`, after
    /// [`Self::prepare_slot`]: rebuilt by a pass of its own where that
    /// wrote new instances. Returns its handle (the storage buffer, which
    /// ray queries declare as [`Access::ComputeAccelerationStructureRead`])
    /// and the structure for descriptors.
    pub fn top_level_pass<'a>(
        &'a self,
        g: &mut Graph<'a>,
        slot: usize,
    ) -> Option<(Handle<penumbra_frame::Buffer>, vk::AccelerationStructureKHR)> {
        let entry = self.tops.get(slot)?.as_ref()?;
        let import = |g: &mut Graph<'a>, name: &str, buffer: &Buffer, last: Access| {
            g.import_buffer(
                name,
                BufferDesc::new(buffer.size()),
                ImportedBuffer {
                    raw: buffer.raw(),
                    initial: ResourceState::Access(last),
                    final_state: None,
                },
            )
        };
        let top = &entry.top;
        // Its last use: traced by this slot's previous frame.
        let storage = import(
            g,
            "ray.scene",
            top.storage(),
            Access::ComputeAccelerationStructureRead,
        );
        if !entry.rebuild {
            return Some((storage, top.raw()));
        }
        let instances = import(g, "ray.instances", top.instances(), Access::HostWrite);
        let scratch = import(
            g,
            "ray.scratch",
            top.scratch(),
            Access::AccelerationStructureScratch,
        );
        let mut pass = g.add_pass("ray.top_level");
        pass.read(instances, Access::AccelerationStructureBuildInput);
        let _ = pass.write(scratch, Access::AccelerationStructureScratch);
        let storage = pass.write(storage, Access::AccelerationStructureWrite);
        pass.record(move |ctx| {
            // SAFETY: `ctx.cmd` is the frame's command buffer, recording while the executor runs
            // this pass after the barriers of its declared accesses (instances as build input,
            // scratch and storage written by the build); the instances name this scene's
            // bottom levels, built before any frame and alive as long as the scene.
            unsafe { top.record_build(ctx.cmd) }?;
            Ok(())
        });
        Some((storage, top.raw()))
    }
}

/// The structure of mesh `mesh`: over `upload`'s positions when given
/// (uploaded to a buffer of their own), else over the scene's buffer.
fn mesh_structure(
    gpu: &Gpu,
    scene: &GpuScene,
    mesh: usize,
    upload: Option<&MeshUpload>,
) -> Result<Option<MeshStructure>, PassesError> {
    let record = &scene.meshes[mesh];
    let draws = &scene.draws[record.first_draw..record.first_draw + record.draw_count];
    let (Some(first), index_count) = (
        draws.first(),
        draws.iter().map(|d| d.index_count).sum::<u32>(),
    ) else {
        return Ok(None);
    };
    if index_count < 3 || record.vertex_count() == 0 {
        return Ok(None);
    }
    let name = format!("ray.mesh{mesh}");
    let moved = upload
        .map(|u| {
            upload_buffer(
                gpu,
                &format!("{name}.positions"),
                &u.positions,
                accel::BUILD_INPUT_USAGE,
            )
        })
        .transpose()?;
    let (vertices, vertex_offset) = match &moved {
        Some(buffer) => (buffer, 0),
        None => (
            &scene.positions,
            u64::from(record.first_vertex) * u64::from(POSITION_STRIDE),
        ),
    };
    // Alpha-masked meshes are tested hit by hit (shadow_resolve.glsl).
    let opaque = scene
        .materials
        .get(first.material)
        .is_none_or(|m| m.alpha_cutoff.is_none());
    // A mesh's clusters hold consecutive ranges of the index buffer.
    let geometry = TriangleGeometry {
        opaque,
        vertices,
        vertex_offset,
        vertex_stride: u64::from(POSITION_STRIDE),
        max_vertex: record.vertex_count() - 1,
        indices: &scene.indices,
        index_offset: u64::from(first.first_index) * 4,
        triangle_count: index_count / 3,
    };
    Ok(Some(MeshStructure {
        structure: accel::build_bottom_level(gpu, &name, &geometry)?,
        // Both the buffer and a pending upload hold the mesh as its
        // transform places it now.
        built_at: record.transform,
    }))
}

/// What traced rays test alpha-masked casters with
/// ([`crate::shadow::resolve::traced_layout`]): per mesh its first index,
/// first vertex and material; per material its alpha factor, cutoff (0: opaque) and
/// texture; the textures' descriptor set. Made once per scene.
pub struct RayMaterials {
    /// `uvec4` per mesh: first index, first vertex, material, 0.
    pub meshes: Buffer,
    /// `vec4` per material: alpha factor, cutoff, texture index (as bits;
    /// `u32::MAX`: none), 0.
    pub materials: Buffer,
    /// Set 1 of the traced layout: the scene's textures in order.
    pub textures: vk::DescriptorSet,
    /// The layout of the resolve variants that trace rays.
    pub layout: Arc<PipelineLayout>,
    /// The layout of ray-traced AO ([`crate::ao::rtao::layout`]), whose set
    /// 1 is defined as `layout`'s: `textures` serves both.
    pub ao_layout: Arc<PipelineLayout>,
    /// How far off the surface rays start ([`ray_offset`]).
    pub offset: f32,
    _arena: DescriptorArena,
    _white: Option<(Image, ImageView)>,
}

impl RayMaterials {
    /// The tables of `scene`, its textures sampled with `sampler`.
    pub fn new(gpu: &Gpu, scene: &GpuScene, sampler: vk::Sampler) -> Result<Self, PassesError> {
        let meshes: Vec<[u32; 4]> = scene
            .meshes
            .iter()
            .map(|m| {
                let draw = scene.draws.get(m.first_draw);
                [
                    draw.map_or(0, |d| d.first_index),
                    m.first_vertex,
                    draw.map_or(0, |d| d.material as u32),
                    0,
                ]
            })
            .chain(std::iter::once([0; 4]))
            .collect();
        let mut next_texture = 0u32;
        let materials: Vec<[f32; 4]> = scene
            .materials
            .iter()
            .map(|m| {
                let texture = match m.texture {
                    Some(_) => {
                        next_texture += 1;
                        next_texture - 1
                    }
                    None => u32::MAX,
                };
                [
                    m.base_color.w,
                    m.alpha_cutoff.unwrap_or(0.0),
                    f32::from_bits(texture),
                    0.0,
                ]
            })
            .collect();
        let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let meshes = upload_buffer(gpu, "ray.meshes", bytemuck::cast_slice(&meshes), storage)?;
        let materials = upload_buffer(
            gpu,
            "ray.materials",
            bytemuck::cast_slice(&materials),
            storage,
        )?;
        // The array holds at least one texture: a scene without any binds
        // one white texel, never read, so every descriptor is valid.
        let white = if next_texture == 0 {
            Some(crate::gbuffer::white_texel(gpu, "ray.white")?)
        } else {
            None
        };
        let views: Vec<&ImageView> = match &white {
            Some((_, view)) => vec![view],
            None => scene
                .materials
                .iter()
                .filter_map(|m| m.texture.as_ref().map(|(_, v)| v))
                .collect(),
        };
        let layout = crate::shadow::resolve::traced_layout(gpu, views.len() as u32)?;
        let ao_layout = crate::ao::rtao::layout(gpu, views.len() as u32)?;
        let mut arena = DescriptorArena::new(gpu, "ray.textures");
        let textures = crate::gbuffer::texture_array_set(
            gpu,
            &mut arena,
            layout.set_layouts()[1],
            &views,
            sampler,
        )?;
        Ok(Self {
            meshes,
            materials,
            textures,
            layout,
            ao_layout,
            offset: ray_offset(scene),
            _arena: arena,
            _white: white,
        })
    }
}
