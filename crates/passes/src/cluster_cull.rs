//! Cluster culling on the device (shaders/cluster_cull.glsl): one compute
//! dispatch culls every cluster of the scene for every view of the frame
//! (the camera and each shadow tile drawn this frame) and writes indexed
//! indirect draw commands and their counts, so the G-buffer and each tile
//! record one `vkCmdDrawIndexedIndirectCount` per pipeline, whatever the
//! number of clusters (issue 17).
//!
//! A view's commands are split into four lists by pipeline: opaque or
//! alpha-masked, two-sided or one-sided. Views that cull back faces (the
//! camera) keep one-sided clusters apart, drop those whose normal cone
//! faces wholly away, and draw them with hardware back-face culling;
//! shadow views draw every caster two-sided, so their one-sided clusters
//! share the two-sided lists.
//!
//! The commands of a list are in cluster order (the shader scans counts
//! instead of using atomics), so the draw order, and the image, is the
//! same every run. The frustum test is the CPU's (`aabb_in_view`) on the
//! same planes, so both paths draw the same clusters.

use crate::gpu_scene::{GpuScene, NormalCone};
use crate::pipelines::{compute_layout, PipelineSet, ShaderVariant};
use crate::shadow::views::frustum_planes;
use crate::PassesError;
use glam::{Mat4, Vec4};
use penumbra_device::ash::{self, vk};
use penumbra_device::{DescriptorArena, DescriptorWriter, Gpu};
use penumbra_frame::{Access, Buffer, BufferDesc, Graph, Handle, PassContext};
use std::cell::RefCell;

/// Class bit: the cluster's material is alpha-masked.
pub const CLASS_MASKED: usize = 1;
/// Class bit: the cluster is one-sided (its back faces may be culled).
pub const CLASS_ONE_SIDED: usize = 2;
/// Words of counts per view: four list counts, triangles kept, clusters
/// outside the frustum, clusters facing away, and one unused.
pub const COUNT_WORDS: usize = 8;
/// Bytes of one `VkDrawIndexedIndirectCommand`.
const COMMAND_BYTES: u64 = 20;

/// One cluster as the shader reads it (`Cluster` in the shader).
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuCluster {
    min_first: [f32; 4],
    max_count: [f32; 4],
    cone_axis: [f32; 4],
    cone_sphere: [f32; 4],
    info: [u32; 4],
}

/// One view as the shader reads it (`CullView` in the shader).
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuCullView {
    view_proj: [f32; 16],
    planes: [[f32; 4]; 6],
    eye: [f32; 4],
    lists: [u32; 4],
    flags: [u32; 4],
}

/// How a view treats one-sided clusters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Facing {
    /// Every cluster is drawn two-sided (shadow casters: a back face may be
    /// the one nearest the light).
    BothSides,
    /// One-sided clusters are drawn with back faces culled, and dropped
    /// when they face wholly away from this eye: a position (`w` = 1) or,
    /// for an orthographic view, the direction it looks along (`w` = 0).
    CullBackFaces(Vec4),
}

/// A view to cull for.
#[derive(Debug, Clone, Copy)]
pub struct CullView {
    /// World to clip space.
    pub view_proj: Mat4,
    /// Back-face treatment.
    pub facing: Facing,
    /// Whether the view is occlusion-culled (the camera, in two phases).
    pub occlusion: bool,
}

/// Where one view's four lists live in the command buffer.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ViewLists {
    /// Index of the view (its counts are at `view * COUNT_WORDS`).
    pub view: u32,
    /// Per list: first command and capacity.
    pub lists: [(u32, u32); 4],
}

/// The scene's clusters by class, uploaded once per frame with the views.
#[derive(Debug, Clone, Default)]
pub struct ClusterTable {
    /// The records, in draw order.
    pub records: Vec<GpuCluster>,
    /// Clusters of each class (`CLASS_*` bits).
    pub class_counts: [u32; 4],
}

impl ClusterTable {
    /// The records of every draw of `scene`, with their classes from the
    /// materials.
    pub fn of(scene: &GpuScene) -> Self {
        let mut class_counts = [0u32; 4];
        let records = scene
            .draws
            .iter()
            .map(|d| {
                let material = scene.materials.get(d.material);
                let masked = material.is_some_and(|m| m.alpha_cutoff.is_some());
                let one_sided = material.is_some_and(|m| !m.double_sided) && !d.mirrored;
                let class = usize::from(masked) | if one_sided { CLASS_ONE_SIDED } else { 0 };
                class_counts[class] += 1;
                let cone = d.cone.unwrap_or(NormalCone {
                    axis: glam::Vec3::Z,
                    cos_angle: -1.0,
                    sin_angle: 0.0,
                    center: glam::Vec3::ZERO,
                    radius: 0.0,
                });
                GpuCluster {
                    min_first: d.bounds.min.extend(f32::from_bits(d.first_index)).into(),
                    max_count: d.bounds.max.extend(f32::from_bits(d.index_count)).into(),
                    cone_axis: cone.axis.extend(cone.cos_angle).into(),
                    cone_sphere: cone.center.extend(cone.radius).into(),
                    info: [
                        d.material as u32,
                        class as u32,
                        d.vertex_offset as u32,
                        cone.sin_angle.to_bits(),
                    ],
                }
            })
            .collect();
        Self {
            records,
            class_counts,
        }
    }

    /// Number of clusters.
    pub fn len(&self) -> u32 {
        self.records.len() as u32
    }

    /// Whether the scene has no clusters.
    pub fn is_empty(&self) -> bool {
        self.records.is_empty()
    }

    /// The views' records and where their lists go: each view gets room for
    /// every cluster, split by the classes it keeps apart.
    pub fn plan(&self, views: &[CullView]) -> (Vec<GpuCullView>, Vec<ViewLists>) {
        let c = self.class_counts;
        let mut next = 0u32;
        views
            .iter()
            .enumerate()
            .map(|(i, v)| {
                let (capacities, eye, split) = match v.facing {
                    Facing::BothSides => (
                        [c[0] + c[CLASS_ONE_SIDED], c[1] + c[3], 0, 0],
                        Vec4::ZERO,
                        0,
                    ),
                    Facing::CullBackFaces(eye) => (c, eye, 1),
                };
                let mut lists = [(0, 0); 4];
                for (list, &capacity) in lists.iter_mut().zip(&capacities) {
                    *list = (next, capacity);
                    next += capacity;
                }
                let record = GpuCullView {
                    view_proj: v.view_proj.to_cols_array(),
                    planes: frustum_planes(&v.view_proj).map(|p| p.to_array()),
                    eye: eye.to_array(),
                    lists: lists.map(|l| l.0),
                    flags: [split, u32::from(v.occlusion), 0, 0],
                };
                (
                    record,
                    ViewLists {
                        view: i as u32,
                        lists,
                    },
                )
            })
            .unzip()
    }
}

/// The pass's shader variant: `phase` 0 without occlusion culling, else
/// the occlusion phase (1 or 2).
pub fn variant(phase: u32) -> ShaderVariant {
    match phase {
        1 => ShaderVariant::new("cluster_cull.glsl", &[("OCCLUSION_PHASE", "1")]),
        2 => ShaderVariant::new("cluster_cull.glsl", &[("OCCLUSION_PHASE", "2")]),
        _ => ShaderVariant::new("cluster_cull.glsl", &[]),
    }
}

/// The culling pass's push constants (`Push` in the shader).
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct CullPush {
    cluster_count: u32,
    first_view: u32,
    history_valid: u32,
    pyramid_levels: u32,
    screen: [f32; 2],
    pyramid_base: [u32; 2],
}

/// Builds the culling pipeline.
pub fn build_pipelines(set: &mut PipelineSet, gpu: &Gpu) -> Result<(), PassesError> {
    let layout = compute_layout(
        gpu,
        "cluster_cull.layout",
        &[vk::DescriptorType::STORAGE_BUFFER; 6],
        std::mem::size_of::<CullPush>() as u32,
    )?;
    for phase in 0..3 {
        set.add_compute(variant(phase), &layout)?;
    }
    Ok(())
}

/// The camera's visibility of every cluster in the latest frame, kept
/// across frames for occlusion culling's first phase: one u32 per cluster,
/// on the device.
#[derive(Default)]
pub struct OcclusionHistory {
    buffer: Option<penumbra_device::Buffer>,
    /// Whether the buffer holds a finished frame's visibility.
    valid: bool,
}

/// The state the history is left in, and found in, between frames.
const HISTORY_STATE: Access = Access::ComputeStorageReadWrite;

impl OcclusionHistory {
    /// Makes room for `clusters` entries (forgetting the contents when it
    /// grows).
    pub fn ensure(&mut self, gpu: &Gpu, clusters: u32) -> Result<(), PassesError> {
        let bytes = u64::from(clusters.max(1)) * 4;
        if self.buffer.as_ref().is_none_or(|b| b.size() < bytes) {
            self.buffer = Some(penumbra_device::Buffer::new(
                gpu,
                "cluster_cull.visibility",
                bytes,
                vk::BufferUsageFlags::STORAGE_BUFFER,
                penumbra_device::Memory::GpuOnly,
            )?);
            self.valid = false;
        }
        Ok(())
    }

    /// Forgets the contents (a failed frame, a reset).
    pub fn invalidate(&mut self) {
        self.valid = false;
    }

    /// Imports the buffer into `g`; returns it and whether it holds last
    /// frame's visibility. The frame leaves it holding this frame's.
    fn import(&mut self, g: &mut Graph<'_>) -> Option<(Handle<Buffer>, bool)> {
        let buffer = self.buffer.as_ref()?;
        let valid = std::mem::replace(&mut self.valid, true);
        let initial = if valid {
            penumbra_frame::ResourceState::Access(HISTORY_STATE)
        } else {
            penumbra_frame::ResourceState::Undefined
        };
        let handle = g.import_buffer(
            "cluster_cull.visibility",
            BufferDesc::new(buffer.size()),
            penumbra_frame::ImportedBuffer {
                raw: buffer.raw(),
                initial,
                final_state: Some(penumbra_frame::ResourceState::Access(HISTORY_STATE)),
            },
        );
        Some((handle, valid))
    }
}

/// The culled draws of a frame: commands and counts, both read as indirect
/// arguments by the passes that draw.
#[derive(Debug, Clone, Copy)]
pub struct DrawLists {
    /// `VkDrawIndexedIndirectCommand`s of every view's lists.
    pub commands: Handle<Buffer>,
    /// [`COUNT_WORDS`] words per view.
    pub counts: Handle<Buffer>,
}

/// A frame's culling once its first pass is added: the lists so far, and
/// what the occlusion phase needs.
pub struct FrameCulling<'a> {
    /// The draw lists (with occlusion culling: the first phase's so far).
    pub lists: DrawLists,
    buffers: CullBuffers<'a>,
    dispatch: Dispatch,
}

impl<'a> FrameCulling<'a> {
    /// Whether the camera is culled in two phases.
    pub fn occlusion(&self) -> bool {
        self.dispatch.visibility.is_some()
    }

    /// Adds the second phase: the camera's clusters not drawn in the first
    /// are tested against `pyramid` (built from the first phase's depth),
    /// and the visible ones go to the last view's lists; the history gets
    /// this frame's visibility. Returns the lists with both phases.
    pub fn cull_occluded(
        &mut self,
        g: &mut Graph<'a>,
        pyramid: crate::depth_pyramid::DepthPyramid,
        pipelines: &'a PipelineSet,
    ) -> DrawLists {
        let Some(visibility) = self.dispatch.visibility else {
            return self.lists;
        };
        let (first, count) = self.dispatch.views;
        let dispatch = Dispatch {
            phase: 2,
            views: (first + count, 1),
            visibility: Some(visibility),
            pyramid: Some(pyramid),
            ..self.dispatch
        };
        let (commands, counts) = cull_pass(
            g,
            &self.buffers,
            (self.lists.commands, self.lists.counts),
            dispatch,
            pipelines,
        );
        self.lists = DrawLists { commands, counts };
        self.lists
    }
}

/// The buffers the pass reads and writes.
#[derive(Clone, Copy)]
pub struct CullBuffers<'a> {
    /// The frame's [`GpuCluster`] records (host-written).
    pub clusters: Handle<Buffer>,
    /// The frame's [`GpuCullView`] records (host-written).
    pub views: Handle<Buffer>,
    /// Where the counts go ([`COUNT_WORDS`] per view).
    pub counts: Handle<Buffer>,
    /// Descriptor sets for this frame.
    pub arena: &'a RefCell<DescriptorArena>,
}

/// What one culling dispatch covers.
#[derive(Debug, Clone, Copy)]
struct Dispatch {
    /// 0 without occlusion culling, else its phase.
    phase: u32,
    /// The first view and the number of views.
    views: (u32, u32),
    cluster_count: u32,
    /// The visibility history and whether it is valid (occlusion only).
    visibility: Option<(Handle<Buffer>, bool)>,
    /// The depth pyramid (phase 2 only).
    pyramid: Option<crate::depth_pyramid::DepthPyramid>,
    /// Frame size in pixels.
    screen: (u32, u32),
}

/// Adds one culling pass, writing `dispatch`'s views' commands into
/// `commands` and counts into `counts`; returns their new versions.
fn cull_pass<'a>(
    g: &mut Graph<'a>,
    buffers: &CullBuffers<'a>,
    (commands, counts): (Handle<Buffer>, Handle<Buffer>),
    dispatch: Dispatch,
    pipelines: &'a PipelineSet,
) -> (Handle<Buffer>, Handle<Buffer>) {
    let mut pass = g.add_pass(match dispatch.phase {
        2 => "cluster_cull.occlusion",
        _ => "cluster_cull",
    });
    pass.read(buffers.clusters, Access::ComputeStorageRead);
    pass.read(buffers.views, Access::ComputeStorageRead);
    // Phase 2 adds its view's lists and counts to phase 1's.
    let access = if dispatch.phase == 2 {
        Access::ComputeStorageReadWrite
    } else {
        Access::ComputeStorageWrite
    };
    let commands = pass.write(commands, access);
    let counts = pass.write(counts, access);
    let visibility = dispatch.visibility.map(|(v, valid)| {
        let access = if dispatch.phase == 2 {
            Access::ComputeStorageReadWrite
        } else {
            Access::ComputeStorageRead
        };
        let v = if dispatch.phase == 2 {
            pass.write(v, access)
        } else {
            pass.read(v, access);
            v
        };
        (v, valid)
    });
    if let Some(pyramid) = dispatch.pyramid {
        pass.read(pyramid.buffer, Access::ComputeStorageRead);
    }
    let (clusters, views, arena) = (buffers.clusters, buffers.views, buffers.arena);
    pass.record(move |ctx| {
        let pipeline = pipelines.get(&variant(dispatch.phase))?;
        let set = arena
            .borrow_mut()
            .allocate(pipeline.layout().set_layouts()[0])?;
        let storage = vk::DescriptorType::STORAGE_BUFFER;
        let mut writer = DescriptorWriter::new()
            .buffer(0, storage, ctx.buffer(clusters)?, 0, vk::WHOLE_SIZE)
            .buffer(1, storage, ctx.buffer(views)?, 0, vk::WHOLE_SIZE)
            .buffer(2, storage, ctx.buffer(commands)?, 0, vk::WHOLE_SIZE)
            .buffer(3, storage, ctx.buffer(counts)?, 0, vk::WHOLE_SIZE);
        if let Some((v, _)) = visibility {
            writer = writer.buffer(4, storage, ctx.buffer(v)?, 0, vk::WHOLE_SIZE);
        }
        if let Some(pyramid) = dispatch.pyramid {
            writer = writer.buffer(5, storage, ctx.buffer(pyramid.buffer)?, 0, vk::WHOLE_SIZE);
        }
        writer.write(ctx.device, set);
        pipeline.bind(ctx.device, ctx.cmd);
        pipeline.bind_sets(ctx.device, ctx.cmd, &[set]);
        let push = CullPush {
            cluster_count: dispatch.cluster_count,
            first_view: dispatch.views.0,
            history_valid: u32::from(visibility.is_some_and(|(_, valid)| valid)),
            pyramid_levels: dispatch.pyramid.map_or(0, |p| p.levels),
            screen: [dispatch.screen.0 as f32, dispatch.screen.1 as f32],
            pyramid_base: dispatch.pyramid.map_or([0; 2], |p| [p.base.0, p.base.1]),
        };
        pipeline.push_constants(ctx.device, ctx.cmd, bytemuck::bytes_of(&push));
        // SAFETY: `ctx.cmd` is the frame's command buffer, recording while the executor runs this
        // pass, and the executor recorded the pass's barriers first; the compute pipeline, its set
        // (the declared buffers, and the pyramid where the variant reads it) and its push
        // constants are bound above; one workgroup per view of the dispatch, whose lists and
        // counts lie inside the buffers (`ClusterTable::plan` gives each view room for every
        // cluster).
        unsafe { ctx.device.cmd_dispatch(ctx.cmd, dispatch.views.1, 1, 1) };
        Ok(())
    });
    (commands, counts)
}

impl DrawLists {
    /// Declares the lists as indirect arguments of `pass`.
    pub fn read_in(&self, pass: &mut penumbra_frame::PassBuilder<'_, '_>) {
        pass.read(self.commands, Access::IndirectBuffer);
        pass.read(self.counts, Access::IndirectBuffer);
    }

    /// Records the draw of `list` of `view` with the bound pipeline: one
    /// `vkCmdDrawIndexedIndirectCount`, nothing when the list is empty.
    pub fn draw(
        &self,
        ctx: &PassContext<'_>,
        view: &ViewLists,
        list: usize,
    ) -> Result<(), PassesError> {
        let (first, capacity) = view.lists[list];
        if capacity == 0 {
            return Ok(());
        }
        let count_offset = (view.view as usize * COUNT_WORDS + list) as u64 * 4;
        draw_indexed_indirect_count(
            ctx.device,
            ctx.cmd,
            ctx.buffer(self.commands)?,
            u64::from(first) * COMMAND_BYTES,
            ctx.buffer(self.counts)?,
            count_offset,
            capacity,
        );
        Ok(())
    }
}

/// One `vkCmdDrawIndexedIndirectCount` of at most `max_draws` commands at
/// `offset` in `commands`, with the count at `count_offset` in `counts`.
fn draw_indexed_indirect_count(
    device: &ash::Device,
    cmd: vk::CommandBuffer,
    commands: vk::Buffer,
    offset: u64,
    counts: vk::Buffer,
    count_offset: u64,
    max_draws: u32,
) {
    // SAFETY: called only from a pass's recording (`DrawLists::draw`) that declared both buffers
    // as indirect reads, inside an active rendering with a graphics pipeline bound and the scene's
    // geometry bound; the commands were written by the culling pass from the scene's own draws
    // (index ranges inside the index buffer, vertex offsets of their meshes), the range of
    // `max_draws` commands lies inside the view's share of the buffer, and the count word lies
    // inside the counts buffer; the stride is a command's size. The device has
    // `drawIndirectCount` and multi-draw indirect enabled (the renderer uses this path only
    // then).
    unsafe {
        device.cmd_draw_indexed_indirect_count(
            cmd,
            commands,
            offset,
            counts,
            count_offset,
            max_draws,
            COMMAND_BYTES as u32,
        )
    };
}

/// One frame slot's culling buffers: the host-written clusters and views,
/// and the counts, which the CPU reads back once the slot's frame is done.
#[derive(Default)]
pub struct CullSlot {
    clusters: Option<penumbra_device::Buffer>,
    views: Option<penumbra_device::Buffer>,
    counts: Option<penumbra_device::Buffer>,
    view_count: u32,
    cluster_count: u32,
    /// Whether this frame culls the camera in two phases.
    occlusion: bool,
    /// Whether the slot's last frame culled (its counts are worth reading).
    pending: bool,
}

/// A frame's culling, planned: the camera's lists and each tile's.
#[derive(Debug, Clone)]
pub struct CullPlan {
    /// The camera's lists (view 0); with occlusion culling, its first phase.
    pub camera: ViewLists,
    /// Each tile area's lists, in tile order (a scrolling tile has one
    /// per strip drawn).
    pub tiles: Vec<ViewLists>,
    /// With occlusion culling, the camera's second phase (the last view).
    pub occlusion: Option<ViewLists>,
}

/// The counts of one view as the shader wrote them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ViewCounts {
    /// Commands in each list.
    pub lists: [u32; 4],
    /// Triangles kept.
    pub triangles: u32,
    /// Clusters outside the frustum.
    pub outside: u32,
    /// One-sided clusters facing away.
    pub facing_away: u32,
    /// Occlusion culling's first phase: clusters left to the second; the
    /// second: clusters hidden or drawn by the first.
    pub deferred: u32,
}

impl CullSlot {
    /// Writes this frame's clusters and views (the camera first) into the
    /// slot's buffers, growing them when needed, and plans the lists; with
    /// `occlusion`, the camera is culled in two phases (a copy of it goes
    /// last, for the second).
    pub fn upload(
        &mut self,
        gpu: &Gpu,
        table: &ClusterTable,
        views: &[CullView],
        occlusion: bool,
    ) -> Result<CullPlan, PassesError> {
        let mut views = views.to_vec();
        if occlusion {
            if let Some(camera) = views.first_mut() {
                camera.occlusion = true;
                let camera = *camera;
                views.push(camera);
            }
        }
        let views = &views[..];
        let (records, lists) = table.plan(views);
        let host = |buffer: &mut Option<penumbra_device::Buffer>,
                    name: &str,
                    size: u64,
                    usage: vk::BufferUsageFlags,
                    memory: penumbra_device::Memory|
         -> Result<(), PassesError> {
            let size = size.max(16);
            if buffer.as_ref().is_none_or(|b| b.size() < size) {
                *buffer = Some(penumbra_device::Buffer::new(
                    gpu,
                    name,
                    size.next_power_of_two(),
                    usage,
                    memory,
                )?);
            }
            Ok(())
        };
        let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let to_gpu = penumbra_device::Memory::CpuToGpu;
        let cluster_bytes: &[u8] = bytemuck::cast_slice(&table.records);
        let view_bytes: &[u8] = bytemuck::cast_slice(&records);
        host(
            &mut self.clusters,
            "cluster_cull.clusters",
            cluster_bytes.len() as u64,
            storage,
            to_gpu,
        )?;
        host(
            &mut self.views,
            "cluster_cull.views",
            view_bytes.len() as u64,
            storage,
            to_gpu,
        )?;
        host(
            &mut self.counts,
            "cluster_cull.counts",
            (views.len() * COUNT_WORDS * 4) as u64,
            storage | vk::BufferUsageFlags::INDIRECT_BUFFER,
            penumbra_device::Memory::GpuToCpu,
        )?;
        if let (Some(c), Some(v)) = (self.clusters.as_mut(), self.views.as_mut()) {
            c.write(0, cluster_bytes)?;
            v.write(0, view_bytes)?;
        }
        self.view_count = views.len() as u32;
        self.cluster_count = table.len();
        self.occlusion = occlusion && !views.is_empty();
        self.pending = true;
        let mut lists = lists.into_iter();
        let camera = lists.next().unwrap_or_default();
        let mut rest: Vec<ViewLists> = lists.collect();
        let second = if self.occlusion { rest.pop() } else { None };
        Ok(CullPlan {
            camera,
            tiles: rest,
            occlusion: second,
        })
    }

    /// Imports the slot's buffers into `g` and adds the culling pass (with
    /// occlusion culling, its first phase, reading `history`).
    pub fn cull<'a>(
        &'a self,
        g: &mut Graph<'a>,
        arena: &'a RefCell<DescriptorArena>,
        pipelines: &'a PipelineSet,
        history: &mut OcclusionHistory,
        screen: (u32, u32),
    ) -> Option<FrameCulling<'a>> {
        // Declared at the size this frame uses, not the (grown) allocation:
        // frames with the same views then declare the same graph, and the
        // executor reuses its plan.
        let import = |g: &mut Graph<'a>,
                      name: &str,
                      b: &penumbra_device::Buffer,
                      used: usize,
                      final_state: Option<penumbra_frame::ResourceState>| {
            g.import_buffer(
                name,
                BufferDesc::new((used as u64).clamp(16, b.size())),
                penumbra_frame::ImportedBuffer {
                    raw: b.raw(),
                    initial: penumbra_frame::ResourceState::Access(Access::HostWrite),
                    final_state,
                },
            )
        };
        let buffers = CullBuffers {
            clusters: import(
                g,
                "cluster_cull.clusters",
                self.clusters.as_ref()?,
                self.cluster_count as usize * std::mem::size_of::<GpuCluster>(),
                None,
            ),
            views: import(
                g,
                "cluster_cull.views",
                self.views.as_ref()?,
                self.view_count as usize * std::mem::size_of::<GpuCullView>(),
                None,
            ),
            counts: import(
                g,
                "cluster_cull.counts",
                self.counts.as_ref()?,
                self.view_count as usize * COUNT_WORDS * 4,
                Some(penumbra_frame::ResourceState::Access(Access::HostRead)),
            ),
            arena,
        };
        let bytes =
            (u64::from(self.cluster_count) * u64::from(self.view_count) * COMMAND_BYTES).max(16);
        let commands = g.create_buffer("cluster_cull.commands", BufferDesc::new(bytes));
        let visibility = if self.occlusion {
            history.import(g)
        } else {
            None
        };
        let first_phase_views = self.view_count - u32::from(visibility.is_some());
        let dispatch = Dispatch {
            phase: u32::from(visibility.is_some()),
            views: (0, first_phase_views),
            cluster_count: self.cluster_count,
            visibility,
            pyramid: None,
            screen,
        };
        let (commands, counts) =
            cull_pass(g, &buffers, (commands, buffers.counts), dispatch, pipelines);
        Some(FrameCulling {
            lists: DrawLists { commands, counts },
            buffers,
            dispatch,
        })
    }

    /// Whether the slot's latest frame culled the camera in two phases (its
    /// second phase's counts are the last view's).
    pub fn occlusion(&self) -> bool {
        self.occlusion
    }

    /// The counts of the slot's last culling frame, once (the caller
    /// guarantees that frame has finished); `None` when there is none.
    pub fn take_counts(&mut self) -> Result<Option<Vec<ViewCounts>>, PassesError> {
        if !std::mem::take(&mut self.pending) {
            return Ok(None);
        }
        let Some(counts) = &self.counts else {
            return Ok(None);
        };
        let bytes = penumbra_device::transfer::read_mapped(counts)?;
        let words: Vec<u32> = bytes
            .chunks_exact(4)
            .map(|w| u32::from_le_bytes([w[0], w[1], w[2], w[3]]))
            .collect();
        Ok(Some(
            words
                .chunks_exact(COUNT_WORDS)
                .take(self.view_count as usize)
                .map(|w| ViewCounts {
                    lists: [w[0], w[1], w[2], w[3]],
                    triangles: w[4],
                    outside: w[5],
                    facing_away: w[6],
                    deferred: w[7],
                })
                .collect(),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shader_compiles() {
        let compiler =
            penumbra_device::ShaderCompiler::new(crate::pipelines::shader_sources(), None).unwrap();
        for phase in 0..3 {
            let variant = variant(phase);
            compiler
                .compile(
                    variant.file,
                    penumbra_device::ShaderStage::Compute,
                    &variant.define_refs(),
                )
                .unwrap();
        }
    }

    #[test]
    fn views_get_room_for_every_cluster() {
        let table = ClusterTable {
            records: vec![GpuCluster::zeroed(); 10],
            class_counts: [4, 1, 3, 2],
        };
        let views = [
            CullView {
                view_proj: Mat4::IDENTITY,
                facing: Facing::CullBackFaces(Vec4::new(0.0, 0.0, 0.0, 1.0)),
                occlusion: true,
            },
            CullView {
                view_proj: Mat4::IDENTITY,
                facing: Facing::BothSides,
                occlusion: false,
            },
        ];
        let (records, lists) = table.plan(&views);
        assert_eq!(records.len(), 2);
        assert_eq!(lists[0].lists, [(0, 4), (4, 1), (5, 3), (8, 2)]);
        // A shadow view merges the sides: opaque 4 + 3, masked 1 + 2.
        assert_eq!(lists[1].lists, [(10, 7), (17, 3), (20, 0), (20, 0)]);
        assert_eq!(records[0].flags, [1, 1, 0, 0]);
        assert_eq!(records[1].flags, [0, 0, 0, 0]);
        assert_eq!(records[1].lists, [10, 17, 20, 20]);
    }

    use bytemuck::Zeroable;
}
