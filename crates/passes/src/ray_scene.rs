//! The scene's acceleration structures, which ray-traced shadows
//! ([`crate::shadow::ShadowFilter::RayTraced`], issue 21) query: one
//! compacted bottom-level structure per mesh over its triangles as they lie
//! in the scene's position buffer (moved meshes are stored moved, so every
//! instance has the identity transform), and one top-level structure over
//! them.
//!
//! Built on the first frame that traces rays. A mesh moved since then
//! ([`RayScene::mark_moved`]) is rebuilt before the next frame that traces:
//! from the new positions it was given (the frame copies them into the
//! scene's buffer only later), then the top level over all meshes again.
//! The old structures are destroyed once the frames that read them are
//! done. Meshes of alpha-masked materials are not opaque to the traversal:
//! each candidate hit is tested against the material's alpha at the hit
//! ([`RayMaterials`]), as the shadow maps and the reference cut them out.

use crate::gpu_scene::{GpuScene, MeshUpload, POSITION_STRIDE};
use crate::PassesError;
use penumbra_device::accel::{self, AccelerationStructure, Instance, TriangleGeometry};
use penumbra_device::ash::vk;
use penumbra_device::transfer::upload_buffer;
use penumbra_device::{Buffer, DescriptorArena, Gpu, Image, ImageView, PipelineLayout};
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

/// The identity as the top three rows of a row-major matrix.
const IDENTITY_ROWS: [[f32; 4]; 3] = [
    [1.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
];

/// The acceleration structures of a [`GpuScene`].
pub struct RayScene {
    /// One per scene mesh (`None`: a mesh without triangles).
    meshes: Vec<Option<AccelerationStructure>>,
    top: AccelerationStructure,
    /// Meshes moved since their structure was built.
    stale: Vec<usize>,
}

impl RayScene {
    /// Builds every mesh's structure and the top level over `scene`.
    pub fn build(gpu: &Gpu, scene: &GpuScene) -> Result<Self, PassesError> {
        let meshes = (0..scene.meshes.len())
            .map(|m| mesh_structure(gpu, scene, m, None))
            .collect::<Result<Vec<_>, _>>()?;
        let top = top_level(gpu, &meshes)?;
        Ok(Self {
            meshes,
            top,
            stale: Vec::new(),
        })
    }

    /// Notes that mesh `mesh` moved: its structure is rebuilt by the next
    /// [`Self::refresh`].
    pub fn mark_moved(&mut self, mesh: usize) {
        if !self.stale.contains(&mesh) {
            self.stale.push(mesh);
        }
    }

    /// Rebuilds the structures of the meshes moved since they were built,
    /// and then the top level. `uploads` holds the new vertex data of
    /// meshes whose copy into the scene's buffers has not run yet; the
    /// others are read from the buffers.
    pub fn refresh(
        &mut self,
        gpu: &Gpu,
        scene: &GpuScene,
        uploads: &[(usize, MeshUpload)],
    ) -> Result<(), PassesError> {
        if self.stale.is_empty() {
            return Ok(());
        }
        for mesh in std::mem::take(&mut self.stale) {
            let upload = uploads.iter().find(|(m, _)| *m == mesh).map(|(_, u)| u);
            if let Some(slot) = self.meshes.get_mut(mesh) {
                *slot = mesh_structure(gpu, scene, mesh, upload)?;
            }
        }
        self.top = top_level(gpu, &self.meshes)?;
        Ok(())
    }

    /// The top-level structure, for the resolve's descriptor.
    pub fn top_level(&self) -> vk::AccelerationStructureKHR {
        self.top.raw()
    }
}

/// The structure of mesh `mesh`: over `upload`'s positions when given
/// (uploaded to a buffer of their own), else over the scene's buffer.
fn mesh_structure(
    gpu: &Gpu,
    scene: &GpuScene,
    mesh: usize,
    upload: Option<&MeshUpload>,
) -> Result<Option<AccelerationStructure>, PassesError> {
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
    Ok(Some(accel::build_bottom_level(gpu, &name, &geometry)?))
}

/// The top level over every mesh's structure, identity transforms.
fn top_level(
    gpu: &Gpu,
    meshes: &[Option<AccelerationStructure>],
) -> Result<AccelerationStructure, PassesError> {
    let instances: Vec<Instance> = meshes
        .iter()
        .enumerate()
        .filter_map(|(m, s)| {
            s.as_ref().map(|s| Instance {
                transform: IDENTITY_ROWS,
                custom_index: m as u32,
                structure: s.device_address(),
            })
        })
        .collect();
    Ok(accel::build_top_level(gpu, "ray.scene", &instances)?)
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
            _arena: arena,
            _white: white,
        })
    }
}
