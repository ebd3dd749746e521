//! The scene on the GPU: one position buffer (all that depth-only passes
//! read), one attribute buffer (normal, uv, vertex colour), one index buffer, and per-mesh
//! draw records with world bounds for culling. Meshes can be moved after
//! upload ([`GpuScene::move_mesh`]): each keeps its loaded geometry, and its
//! draws a version that cached shadow tiles compare. Materials keep their base
//! colour factor and, when they have one, a sampled texture.

use crate::scene::{Aabb, Scene};
use crate::PassesError;
use glam::Vec4;
use penumbra_device::ash::{self, vk};
use penumbra_device::transfer::{upload_buffer, upload_image};
use penumbra_device::{Buffer, Gpu, Image, ImageInfo, ImageView};

/// Bytes per vertex in the position stream.
pub const POSITION_STRIDE: u32 = 12;
/// Bytes per vertex in the attribute stream (normal xyz, uv as floats,
/// then the vertex colour as RGBA8 unorm).
pub const ATTRIBUTE_STRIDE: u32 = 24;

/// Which vertex streams a pipeline reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VertexInputs {
    /// Positions only (location 0): depth-only passes.
    Positions,
    /// Positions, uv (location 2) and colour (location 3): alpha-masked
    /// shadow casters.
    PositionsUvColor,
    /// Everything: normal (location 1) too: the G-buffer.
    All,
}

impl VertexInputs {
    /// The pipeline's vertex bindings and attributes for these streams:
    /// binding 0 the positions, binding 1 the attribute stream.
    pub fn describe(
        self,
    ) -> (
        Vec<vk::VertexInputBindingDescription>,
        Vec<vk::VertexInputAttributeDescription>,
    ) {
        let stream = |binding, stride| vk::VertexInputBindingDescription {
            binding,
            stride,
            input_rate: vk::VertexInputRate::VERTEX,
        };
        let input = |location, binding, format, offset| vk::VertexInputAttributeDescription {
            location,
            binding,
            format,
            offset,
        };
        let position = input(0, 0, vk::Format::R32G32B32_SFLOAT, 0);
        let normal = input(1, 1, vk::Format::R32G32B32_SFLOAT, 0);
        let uv = input(2, 1, vk::Format::R32G32_SFLOAT, 12);
        let color = input(3, 1, vk::Format::R8G8B8A8_UNORM, 20);
        let positions = stream(0, POSITION_STRIDE);
        let attributes = stream(1, ATTRIBUTE_STRIDE);
        match self {
            VertexInputs::Positions => (vec![positions], vec![position]),
            VertexInputs::PositionsUvColor => {
                (vec![positions, attributes], vec![position, uv, color])
            }
            VertexInputs::All => (
                vec![positions, attributes],
                vec![position, normal, uv, color],
            ),
        }
    }
}

/// One vertex's attributes as stored: normal, uv, packed RGBA8 colour.
fn attribute_words(n: glam::Vec3, uv: glam::Vec2, color: Vec4) -> [u32; 6] {
    let c = (color.clamp(Vec4::ZERO, Vec4::ONE) * 255.0).round();
    let packed = u32::from_le_bytes([c.x as u8, c.y as u8, c.z as u8, c.w as u8]);
    [
        n.x.to_bits(),
        n.y.to_bits(),
        n.z.to_bits(),
        uv.x.to_bits(),
        uv.y.to_bits(),
        packed,
    ]
}

/// Triangles per draw cluster, meshlet-sized: clusters are spatially
/// coherent (see [`coherent_triangles`]), so their bounds stay tight for
/// per-tile culling, and a 54k-triangle model is some 420 draws instead of
/// the 6,700 that clusters of 8 consecutive triangles made (issue 17).
pub const CLUSTER_TRIANGLES: usize = 128;

/// One indexed draw.
#[derive(Debug, Clone, Copy)]
pub struct Draw {
    /// First index in the shared index buffer.
    pub first_index: u32,
    /// Number of indices.
    pub index_count: u32,
    /// Added to every index (the mesh's first vertex).
    pub vertex_offset: i32,
    /// Index into [`GpuScene::materials`].
    pub material: usize,
    /// World-space bounds.
    pub bounds: Aabb,
    /// Bumped each time the draw's mesh moves ([`GpuScene::move_mesh`]):
    /// cached shadow tiles holding it must be drawn again.
    pub version: u32,
    /// The cone holding its triangles' facing directions, when they all
    /// face within 90° of one axis: what lets a view skip a cluster that
    /// faces wholly away from it.
    pub cone: Option<NormalCone>,
    /// Whether its mesh was moved by a mirroring transform, which turns its
    /// front faces clockwise: it is then drawn two-sided.
    pub mirrored: bool,
}

/// The facing directions of a cluster's triangles (their geometric
/// normals, counter-clockwise front faces), bounded by a cone, and the
/// sphere holding its vertices.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormalCone {
    /// Unit axis.
    pub axis: glam::Vec3,
    /// Cosine of the half-angle (above 0: narrower than a hemisphere).
    pub cos_angle: f32,
    /// Sine of the half-angle.
    pub sin_angle: f32,
    /// Centre of the bounding sphere.
    pub center: glam::Vec3,
    /// Radius of the bounding sphere.
    pub radius: f32,
}

impl NormalCone {
    /// The cone of the triangles `indices` over `positions`; `None` when
    /// they face more than a hemisphere apart (or are all degenerate).
    pub fn of(positions: &[glam::Vec3], indices: &[u32]) -> Option<Self> {
        let vertex = |i: u32| positions.get(i as usize).copied();
        let normals: Vec<glam::Vec3> = indices
            .chunks_exact(3)
            .filter_map(|t| {
                let (a, b, c) = (vertex(t[0])?, vertex(t[1])?, vertex(t[2])?);
                (b - a).cross(c - a).try_normalize()
            })
            .collect();
        let axis = normals
            .iter()
            .fold(glam::Vec3::ZERO, |sum, &n| sum + n)
            .try_normalize()?;
        let cos_angle = normals
            .iter()
            .map(|n| n.dot(axis))
            .fold(f32::INFINITY, f32::min);
        // Rounding in the normals: widen slightly so no front face is culled.
        let cos_angle = cos_angle - 1e-3;
        if cos_angle <= 0.0 {
            return None;
        }
        let points: Vec<glam::Vec3> = indices.iter().filter_map(|&i| vertex(i)).collect();
        let bounds = Aabb::from_points(points.iter());
        let center = 0.5 * (bounds.min + bounds.max);
        let radius = points
            .iter()
            .map(|p| p.distance(center))
            .fold(0.0f32, f32::max);
        Some(Self {
            axis,
            cos_angle,
            sin_angle: (1.0 - cos_angle * cos_angle).max(0.0).sqrt(),
            center,
            radius,
        })
    }

    /// The cone after `transform`, when it keeps angles and winding (a
    /// rotation, translation and uniform positive scale); `None` otherwise.
    fn transformed(&self, transform: glam::Mat4) -> Option<Self> {
        let linear = glam::Mat3::from_mat4(transform);
        let scale = linear.x_axis.length();
        let similar = [linear.y_axis, linear.z_axis]
            .iter()
            .all(|a| (a.length() - scale).abs() <= 1e-4 * scale)
            && linear.x_axis.dot(linear.y_axis).abs() <= 1e-4 * scale * scale
            && linear.y_axis.dot(linear.z_axis).abs() <= 1e-4 * scale * scale
            && linear.z_axis.dot(linear.x_axis).abs() <= 1e-4 * scale * scale
            && linear.determinant() > 0.0;
        similar.then(|| Self {
            axis: (linear * self.axis).normalize_or(self.axis),
            center: transform.transform_point3(self.center),
            radius: self.radius * scale * (1.0 + 1e-4),
            ..*self
        })
    }
}

/// The triangles of `indices` (over `positions`) in Morton order of their
/// centroids within the mesh's bounds: consecutive runs are compact in
/// space whatever order the file stored them in. The sort is stable, so
/// the result is deterministic; a trailing partial triangle stays last.
pub fn coherent_triangles(positions: &[glam::Vec3], indices: &[u32]) -> Vec<u32> {
    let triangles = indices.chunks_exact(3);
    let rest = triangles.remainder();
    let centroid = |t: &[u32]| {
        t.iter()
            .filter_map(|&i| positions.get(i as usize))
            .fold(glam::Vec3::ZERO, |a, &p| a + p)
            / 3.0
    };
    let bounds = Aabb::from_points(positions.iter());
    let extent = (bounds.max - bounds.min).max(glam::Vec3::splat(1e-20));
    let mut keyed: Vec<(u32, &[u32])> = triangles
        .map(|t| {
            let unit =
                ((centroid(t) - bounds.min) / extent).clamp(glam::Vec3::ZERO, glam::Vec3::ONE);
            let cell = (unit * 1023.0).as_uvec3();
            (morton3(cell.x, cell.y, cell.z), t)
        })
        .collect();
    keyed.sort_by_key(|&(code, _)| code);
    let mut out: Vec<u32> = keyed
        .into_iter()
        .flat_map(|(_, t)| t.iter().copied())
        .collect();
    out.extend_from_slice(rest);
    out
}

/// The box holding `b`'s eight corners moved by `transform`.
fn transformed_bounds(b: &Aabb, transform: glam::Mat4) -> Aabb {
    if b.is_empty() {
        return *b;
    }
    let corners: Vec<glam::Vec3> = (0..8)
        .map(|i| {
            let pick = |bit: usize, lo: f32, hi: f32| if i & bit == 0 { lo } else { hi };
            transform.transform_point3(glam::Vec3::new(
                pick(1, b.min.x, b.max.x),
                pick(2, b.min.y, b.max.y),
                pick(4, b.min.z, b.max.z),
            ))
        })
        .collect();
    Aabb::from_points(corners.iter())
}

/// Interleaves the low 10 bits of x, y and z (x lowest).
fn morton3(x: u32, y: u32, z: u32) -> u32 {
    fn spread(v: u32) -> u32 {
        let mut v = v & 0x3ff;
        v = (v | (v << 16)) & 0x0300_00ff;
        v = (v | (v << 8)) & 0x0300_f00f;
        v = (v | (v << 4)) & 0x030c_30c3;
        (v | (v << 2)) & 0x0924_9249
    }
    spread(x) | (spread(y) << 1) | (spread(z) << 2)
}

/// A material as the G-buffer pass uses it.
pub struct GpuMaterial {
    /// Linear RGBA factor.
    pub base_color: Vec4,
    /// The base colour texture and its view, when the material has one.
    pub texture: Option<(Image, ImageView)>,
    /// Whether both faces are drawn (otherwise back faces are culled).
    pub double_sided: bool,
    /// Alpha-tested: texels whose alpha is below this are cut out.
    pub alpha_cutoff: Option<f32>,
}

/// One scene mesh as loaded, so that it can be moved: where its vertices
/// and draws are, and its geometry before any move.
pub struct MeshRecord {
    /// Index of its first vertex in the shared buffers.
    pub first_vertex: u32,
    /// Its draws: `draws[first_draw..first_draw + draw_count]`.
    pub first_draw: usize,
    /// Number of draws (clusters).
    pub draw_count: usize,
    /// Positions, normals, uvs and colours as loaded.
    positions: Vec<glam::Vec3>,
    normals: Vec<glam::Vec3>,
    uvs: Vec<glam::Vec2>,
    colors: Vec<Vec4>,
    /// Each draw's bounds and normal cone as loaded.
    draw_bounds: Vec<(Aabb, Option<NormalCone>)>,
    /// Where [`GpuScene::move_mesh`] last put it (the identity as loaded).
    pub transform: glam::Mat4,
}

impl MeshRecord {
    /// Number of vertices.
    pub fn vertex_count(&self) -> u32 {
        self.positions.len() as u32
    }
}

/// New vertex data for one moved mesh: bytes for the position and the
/// attribute buffers at these byte offsets.
#[derive(Debug, Clone)]
pub struct MeshUpload {
    /// Byte offset in [`GpuScene::positions`].
    pub position_offset: u64,
    /// Positions, `POSITION_STRIDE` bytes each.
    pub positions: Vec<u8>,
    /// Byte offset in [`GpuScene::attributes`].
    pub attribute_offset: u64,
    /// Normals, uvs and colours, `ATTRIBUTE_STRIDE` bytes each.
    pub attributes: Vec<u8>,
}

/// Scene geometry and materials in GPU memory.
pub struct GpuScene {
    /// Positions, `POSITION_STRIDE` bytes per vertex.
    pub positions: Buffer,
    /// Normals, uvs and colours, `ATTRIBUTE_STRIDE` bytes per vertex.
    pub attributes: Buffer,
    /// u32 indices.
    pub indices: Buffer,
    /// One per cluster of up to [`CLUSTER_TRIANGLES`] triangles of a mesh.
    pub draws: Vec<Draw>,
    /// One per scene material.
    pub materials: Vec<GpuMaterial>,
    /// Bounds of all draws.
    pub bounds: Aabb,
    /// Total triangles.
    pub triangles: usize,
    /// One per scene mesh, in scene order.
    pub meshes: Vec<MeshRecord>,
}

impl GpuScene {
    /// Uploads `scene` through staging buffers.
    pub fn upload(gpu: &Gpu, scene: &Scene) -> Result<Self, PassesError> {
        let mut positions: Vec<f32> = Vec::new();
        let mut attributes: Vec<u32> = Vec::new();
        let mut indices: Vec<u32> = Vec::new();
        let mut draws = Vec::new();
        let mut records = Vec::new();
        // Scene materials whose texture-less twin some mesh uses, in twin order.
        let mut untextured_twins: Vec<usize> = Vec::new();
        for mesh in &scene.meshes {
            // An index past the mesh's vertices would make the GPU fetch
            // past the end of the vertex buffers.
            if let Some(&bad) = mesh
                .indices
                .iter()
                .find(|&&i| i as usize >= mesh.positions.len())
            {
                return Err(PassesError::InvalidSetting {
                    name: format!("mesh `{}`", mesh.name),
                    reason: format!("index {bad} but only {} vertices", mesh.positions.len()),
                });
            }
            let base = (positions.len() / 3) as i32;
            for (i, p) in mesh.positions.iter().enumerate() {
                positions.extend_from_slice(&p.to_array());
                let n = mesh.normals.get(i).copied().unwrap_or(glam::Vec3::Y);
                let uv = mesh
                    .uvs
                    .as_ref()
                    .and_then(|u| u.get(i).copied())
                    .unwrap_or_default();
                let color = mesh
                    .colors
                    .as_ref()
                    .and_then(|c| c.get(i).copied())
                    .unwrap_or(Vec4::ONE);
                attributes.extend_from_slice(&attribute_words(n, uv, color));
            }
            // Clusters of nearby triangles, each with its own bounds, so
            // shadow tiles cull the parts of large meshes outside their frusta.
            let mut material = mesh.material.min(scene.materials.len().saturating_sub(1));
            // A textured material on a mesh without uvs reads as untextured
            // (as the loader and the reference take it): such meshes get
            // the material's twin without its texture.
            let textured = scene
                .materials
                .get(material)
                .is_some_and(|m| m.base_color_texture.is_some());
            if textured && mesh.uvs.is_none() {
                let twin = match untextured_twins.iter().position(|&m| m == material) {
                    Some(i) => i,
                    None => {
                        untextured_twins.push(material);
                        untextured_twins.len() - 1
                    }
                };
                material = scene.materials.len() + twin;
            }
            let first_draw = draws.len();
            let ordered = coherent_triangles(&mesh.positions, &mesh.indices);
            for cluster in ordered.chunks(CLUSTER_TRIANGLES * 3) {
                let bounds = Aabb::from_points(
                    cluster
                        .iter()
                        .filter_map(|&i| mesh.positions.get(i as usize)),
                );
                draws.push(Draw {
                    first_index: indices.len() as u32,
                    index_count: cluster.len() as u32,
                    vertex_offset: base,
                    material,
                    bounds,
                    version: 0,
                    cone: NormalCone::of(&mesh.positions, cluster),
                    mirrored: false,
                });
                indices.extend_from_slice(cluster);
            }
            records.push(MeshRecord {
                first_vertex: base as u32,
                first_draw,
                draw_count: draws.len() - first_draw,
                positions: mesh.positions.clone(),
                normals: mesh.normals.clone(),
                uvs: mesh.uvs.clone().unwrap_or_default(),
                colors: mesh.colors.clone().unwrap_or_default(),
                draw_bounds: draws[first_draw..]
                    .iter()
                    .map(|d| (d.bounds, d.cone))
                    .collect(),
                transform: glam::Mat4::IDENTITY,
            });
        }
        // Vulkan buffers cannot be empty: an empty scene gets one dummy element.
        if positions.is_empty() {
            positions.extend_from_slice(&[0.0; 3]);
            attributes.extend_from_slice(&[0; 6]);
            indices.push(0);
        }
        // Where rays can be traced, the positions and indices are also
        // acceleration-structure build inputs (crate::ray_scene).
        let build_input = if gpu.info().features.ray_query {
            penumbra_device::accel::BUILD_INPUT_USAGE
        } else {
            vk::BufferUsageFlags::empty()
        };
        let vertex = vk::BufferUsageFlags::VERTEX_BUFFER | vk::BufferUsageFlags::STORAGE_BUFFER;
        let positions = upload_buffer(
            gpu,
            "scene.positions",
            bytemuck::cast_slice(&positions),
            vertex | build_input,
        )?;
        let attributes = upload_buffer(
            gpu,
            "scene.attributes",
            bytemuck::cast_slice(&attributes),
            vertex,
        )?;
        let indices = upload_buffer(
            gpu,
            "scene.indices",
            bytemuck::cast_slice(&indices),
            vk::BufferUsageFlags::INDEX_BUFFER | vk::BufferUsageFlags::STORAGE_BUFFER | build_input,
        )?;
        let mut materials = Vec::new();
        for m in &scene.materials {
            let texture = match &m.base_color_texture {
                Some(t) => {
                    let info = ImageInfo::d2(
                        vk::Format::R8G8B8A8_SRGB,
                        t.width,
                        t.height,
                        vk::ImageUsageFlags::SAMPLED | vk::ImageUsageFlags::TRANSFER_DST,
                    );
                    let image = Image::new(gpu, &format!("texture `{}`", t.name), info)?;
                    upload_image(gpu, &image, 0, &t.rgba8)?;
                    let view = ImageView::of(gpu, &image)?;
                    Some((image, view))
                }
                None => None,
            };
            materials.push(GpuMaterial {
                base_color: m.base_color,
                texture,
                double_sided: m.double_sided,
                alpha_cutoff: m.alpha.cutoff(),
            });
        }
        for &m in &untextured_twins {
            let m = &scene.materials[m];
            materials.push(GpuMaterial {
                base_color: m.base_color,
                texture: None,
                double_sided: m.double_sided,
                alpha_cutoff: m.alpha.cutoff(),
            });
        }
        if materials.is_empty() {
            materials.push(GpuMaterial {
                base_color: Vec4::ONE,
                texture: None,
                double_sided: true,
                alpha_cutoff: None,
            });
        }
        Ok(Self {
            positions,
            attributes,
            indices,
            draws,
            materials,
            bounds: scene.bounds(),
            triangles: scene.triangle_count(),
            meshes: records,
        })
    }

    /// Places mesh `mesh` at `transform` applied to its geometry as loaded
    /// (the identity puts it back): updates its draws' bounds and versions
    /// and grows the scene's bounds if it leaves them, and returns the vertex data the GPU buffers
    /// need (the renderer copies it in before the next frame draws).
    pub fn move_mesh(
        &mut self,
        mesh: usize,
        transform: glam::Mat4,
    ) -> Result<MeshUpload, PassesError> {
        let bad = |reason: String| PassesError::InvalidSetting {
            name: format!("mesh {mesh}"),
            reason,
        };
        if !transform.is_finite() || transform.determinant().abs() < 1e-12 {
            return Err(bad(format!("transform {transform} is not invertible")));
        }
        let record = self.meshes.get(mesh).ok_or_else(|| {
            bad(format!(
                "does not exist (the scene has {})",
                self.meshes.len()
            ))
        })?;
        let normal_matrix = glam::Mat3::from_mat4(transform).inverse().transpose();
        let mut positions = Vec::with_capacity(record.positions.len() * 12);
        let mut attributes = Vec::with_capacity(record.positions.len() * ATTRIBUTE_STRIDE as usize);
        for (i, p) in record.positions.iter().enumerate() {
            let moved = transform.transform_point3(*p);
            positions.extend_from_slice(bytemuck::cast_slice(&moved.to_array()));
            let n = record.normals.get(i).copied().unwrap_or(glam::Vec3::Y);
            let n = (normal_matrix * n).normalize_or(glam::Vec3::Y);
            let uv = record.uvs.get(i).copied().unwrap_or_default();
            let color = record.colors.get(i).copied().unwrap_or(Vec4::ONE);
            attributes.extend_from_slice(bytemuck::cast_slice(&attribute_words(n, uv, color)));
        }
        let first = u64::from(record.first_vertex);
        self.meshes[mesh].transform = transform;
        let record = &self.meshes[mesh];
        let upload = MeshUpload {
            position_offset: first * u64::from(POSITION_STRIDE),
            positions,
            attribute_offset: first * u64::from(ATTRIBUTE_STRIDE),
            attributes,
        };
        for (draw, loaded) in self.draws[record.first_draw..record.first_draw + record.draw_count]
            .iter_mut()
            .zip(&record.draw_bounds)
        {
            draw.bounds = transformed_bounds(&loaded.0, transform);
            draw.cone = loaded.1.and_then(|c| c.transformed(transform));
            draw.mirrored = transform.determinant() < 0.0;
            draw.version = draw.version.wrapping_add(1);
        }
        // The scene's bounds only grow: shadow views fitted to them (and so
        // every cached tile) stay put while objects move inside them.
        self.bounds = self
            .draws
            .iter()
            .fold(self.bounds, |b, d| b.union(d.bounds));
        Ok(upload)
    }

    /// Binds the position and attribute streams and the index buffer in
    /// `cmd`, a command buffer of the scene's device in the recording state.
    pub fn bind_geometry(
        &self,
        device: &ash::Device,
        cmd: vk::CommandBuffer,
        with_attributes: bool,
    ) {
        // SAFETY: the caller passes a recording command buffer of this scene's device (the
        // G-buffer and shadow passes pass the executor's); the buffers are owned by `self`, which
        // outlives the frame (the renderer keeps the scene), were created with vertex and index
        // usage, and the offsets are 0.
        unsafe {
            if with_attributes {
                device.cmd_bind_vertex_buffers(
                    cmd,
                    0,
                    &[self.positions.raw(), self.attributes.raw()],
                    &[0, 0],
                );
            } else {
                device.cmd_bind_vertex_buffers(cmd, 0, &[self.positions.raw()], &[0]);
            }
            device.cmd_bind_index_buffer(cmd, self.indices.raw(), 0, vk::IndexType::UINT32);
        }
    }

    /// Records one draw, which must be one of [`Self::draws`] (their vertex
    /// offsets are what keeps every fetched vertex inside the buffers).
    ///
    /// # Panics
    /// When the draw's index range is not inside the index buffer.
    pub fn draw(&self, device: &ash::Device, cmd: vk::CommandBuffer, draw: &Draw) {
        assert!(
            u64::from(draw.first_index) + u64::from(draw.index_count) <= self.indices.size() / 4,
            "draw of indices {}..+{} past the scene's {} indices",
            draw.first_index,
            draw.index_count,
            self.indices.size() / 4
        );
        // SAFETY: the caller passes a recording command buffer inside an
        // active rendering with a graphics pipeline bound and `bind_geometry`
        // recorded (both passes that draw do so). The index range lies in the
        // index buffer (asserted above), and `draw` is one of `self.draws`,
        // whose indices `upload` checked against their mesh and whose vertex
        // offset is that mesh's first vertex, so every vertex fetched is
        // inside the vertex buffers.
        unsafe {
            device.cmd_draw_indexed(
                cmd,
                draw.index_count,
                1,
                draw.first_index,
                draw.vertex_offset,
                0,
            )
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    /// A flat patch facing +Z has a narrow cone around +Z; a closed box's
    /// faces span more than a hemisphere, so it has none; a rotation turns
    /// the cone with the patch, a mirror or a shear drops it.
    #[test]
    fn normal_cones_bound_the_facing_and_follow_rigid_moves() {
        let patch = [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 0.1),
            Vec3::new(0.0, 1.0, 0.0),
        ];
        let cone = NormalCone::of(&patch, &[0, 1, 2, 0, 2, 3]).unwrap();
        assert!(cone.axis.dot(Vec3::Z) > 0.99, "{cone:?}");
        assert!(cone.cos_angle > 0.9 && cone.cos_angle < 1.0, "{cone:?}");
        assert!((cone.cos_angle.powi(2) + cone.sin_angle.powi(2) - 1.0).abs() < 1e-5);
        for p in patch {
            assert!(p.distance(cone.center) <= cone.radius + 1e-6);
        }
        let corners: Vec<Vec3> = (0..8)
            .map(|i| Vec3::new((i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32))
            .collect();
        let faces = [
            0, 2, 1, 1, 2, 3, 4, 5, 6, 5, 7, 6, 0, 1, 4, 1, 5, 4, 2, 6, 3, 3, 6, 7, 0, 4, 2, 2, 4,
            6, 1, 3, 5, 3, 7, 5,
        ];
        assert_eq!(NormalCone::of(&corners, &faces), None);
        let turn = glam::Mat4::from_rotation_x(std::f32::consts::FRAC_PI_2)
            * glam::Mat4::from_scale(Vec3::splat(2.0));
        let turned = cone.transformed(turn).unwrap();
        assert!((turned.axis - turn.transform_vector3(cone.axis).normalize()).length() < 1e-5);
        assert_eq!(turned.cos_angle, cone.cos_angle);
        assert!(turned.radius >= 2.0 * cone.radius);
        let mirror = glam::Mat4::from_scale(Vec3::new(-1.0, 1.0, 1.0));
        assert_eq!(cone.transformed(mirror), None);
        let shear = glam::Mat4::from_cols_array(&[
            1.0, 0.0, 0.0, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
        ]);
        assert_eq!(cone.transformed(shear), None);
    }

    #[test]
    fn morton_codes_interleave_the_axes() {
        assert_eq!(morton3(1, 0, 0), 0b001);
        assert_eq!(morton3(0, 1, 0), 0b010);
        assert_eq!(morton3(0, 0, 1), 0b100);
        assert_eq!(morton3(3, 0, 0), 0b001_001);
        assert_eq!(morton3(1023, 1023, 1023), (1 << 30) - 1);
    }

    /// A row of 1000 unit triangles along x, stored in a scrambled order:
    /// the reordered clusters must each span a short stretch of the row,
    /// with every triangle kept exactly once.
    #[test]
    fn clusters_of_a_scrambled_mesh_are_compact() {
        let n = 1000u32;
        let positions: Vec<Vec3> = (0..n)
            .flat_map(|i| {
                let x = i as f32;
                [
                    Vec3::new(x, 0.0, 0.0),
                    Vec3::new(x + 1.0, 0.0, 0.0),
                    Vec3::new(x, 1.0, 0.0),
                ]
            })
            .collect();
        // A fixed permutation: multiplying by a unit modulo n.
        let indices: Vec<u32> = (0..n)
            .flat_map(|i| {
                let t = (i * 367) % n;
                [3 * t, 3 * t + 1, 3 * t + 2]
            })
            .collect();
        let ordered = coherent_triangles(&positions, &indices);
        let mut seen: Vec<u32> = ordered.chunks(3).map(|t| t[0] / 3).collect();
        seen.sort_unstable();
        assert_eq!(seen, (0..n).collect::<Vec<_>>());
        for cluster in ordered.chunks(CLUSTER_TRIANGLES * 3) {
            let b = Aabb::from_points(cluster.iter().map(|&i| &positions[i as usize]));
            // 128 triangles side by side span 129 units; allow a split cell.
            assert!(
                b.max.x - b.min.x <= 2.0 * CLUSTER_TRIANGLES as f32 + 1.0,
                "{b:?}"
            );
        }
        let scrambled = Aabb::from_points(
            indices[..CLUSTER_TRIANGLES * 3]
                .iter()
                .map(|&i| &positions[i as usize]),
        );
        assert!(
            scrambled.max.x - scrambled.min.x > 900.0,
            "the input was not scrambled"
        );
    }
}
