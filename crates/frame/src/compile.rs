//! Turning a declared [`Graph`] into an executable plan.
//!
//! Steps, in order:
//!
//! 1. **Cull.** Roots are side-effect passes, the producers of resources
//!    passed to [`Graph::mark_output`], and the last writers of every
//!    imported resource (those writes leave the graph). A pass survives if
//!    a root reads its output, directly or through other passes (data
//!    dependencies only: a pass whose every output is overwritten before
//!    anyone reads it is culled).
//! 2. **Order.** Among survivors, per subresource and in declaration order,
//!    a reader depends on the last writer (RAW), a writer on the last writer
//!    (WAW) and on every reader since (WAR). The order is a topological sort
//!    that always picks, among the ready passes, the one with the smallest
//!    name, then the smallest declaration index. So declaring independent,
//!    uniquely named passes in any order yields the same plan.
//! 3. **Lifetimes and usage.** Each resource's usage flags are the union over
//!    its accesses in surviving passes; its lifetime spans its first and last
//!    use in the compiled order (outputs live to the end).
//! 4. **Aliasing** (see [`crate::alias`]).
//! 5. **Barriers.** Per subresource (mip × layer; buffers are one), the
//!    tracker keeps the layout, the last write (stages, write bits), the
//!    stages that read since, and the (stage × access) rectangle the last
//!    write was made visible to. Before each pass, for each subresource:
//!    - a read in the current layout that is already visible needs nothing;
//!      one that is not gets `last write -> (this reader ∪ earlier visible)`,
//!      so the visible set stays a rectangle and containment is exact;
//!    - a write or a layout change waits for the readers since the last write
//!      (execution dependency only, `src_access = NONE`: that write was made
//!      available when they were), or if none, for the last write itself
//!      (with its write bits). A layout change always emits a barrier.
//!
//!    A transient starts `UNDEFINED` with nothing to wait for, unless it
//!    takes over aliased memory: then it starts as if the previous residents'
//!    last accesses were a write to it. Imported resources start in their
//!    declared initial state and get a trailing barrier group to their final
//!    state. Subresources of one resource with identical transitions are
//!    merged into rectangles (e.g. all six cube faces in one barrier).

use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::fmt;

use ash::vk;

use crate::access::WRITE_ACCESS_MASK;
use crate::alias::{self, AliasPlan, Candidate, Lifetime, MemorySizer};
use crate::error::GraphError;
use crate::graph::{subresources, Graph, PassAccess, RecordFn, ResourceDecl};
use crate::resource::{Import, ResourceDesc, ResourceId, ResourceKind, SubresourceRange};

/// Knobs for [`Graph::compile_with`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CompileOptions {
    /// Let transients with disjoint lifetimes share memory (default). Off:
    /// one block per transient, useful to rule aliasing out when debugging.
    pub alias_memory: bool,
}

impl Default for CompileOptions {
    fn default() -> Self {
        CompileOptions { alias_memory: true }
    }
}

/// One image memory barrier, with the image left symbolic.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ImageBarrier {
    /// The image.
    pub resource: ResourceId,
    /// The subresources it covers.
    pub range: SubresourceRange,
    /// Stages to wait for.
    pub src_stage: vk::PipelineStageFlags2,
    /// Writes to make available.
    pub src_access: vk::AccessFlags2,
    /// Stages that wait.
    pub dst_stage: vk::PipelineStageFlags2,
    /// Accesses the data is made visible to.
    pub dst_access: vk::AccessFlags2,
    /// Layout before.
    pub old_layout: vk::ImageLayout,
    /// Layout after.
    pub new_layout: vk::ImageLayout,
}

impl ImageBarrier {
    /// The Vulkan struct for `image`; `aspect` usually comes from
    /// [`crate::aspect_mask`] of the image's format. No queue family transfer.
    pub fn to_vk(
        &self,
        image: vk::Image,
        aspect: vk::ImageAspectFlags,
    ) -> vk::ImageMemoryBarrier2<'static> {
        vk::ImageMemoryBarrier2::default()
            .src_stage_mask(self.src_stage)
            .src_access_mask(self.src_access)
            .dst_stage_mask(self.dst_stage)
            .dst_access_mask(self.dst_access)
            .old_layout(self.old_layout)
            .new_layout(self.new_layout)
            .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
            .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
            .image(image)
            .subresource_range(self.range.to_vk(aspect))
    }
}

/// One buffer memory barrier over the whole buffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct BufferBarrier {
    /// The buffer.
    pub resource: ResourceId,
    /// Stages to wait for.
    pub src_stage: vk::PipelineStageFlags2,
    /// Writes to make available.
    pub src_access: vk::AccessFlags2,
    /// Stages that wait.
    pub dst_stage: vk::PipelineStageFlags2,
    /// Accesses the data is made visible to.
    pub dst_access: vk::AccessFlags2,
}

impl BufferBarrier {
    /// The Vulkan struct for `buffer` (offset 0, `WHOLE_SIZE`).
    pub fn to_vk(&self, buffer: vk::Buffer) -> vk::BufferMemoryBarrier2<'static> {
        vk::BufferMemoryBarrier2::default()
            .src_stage_mask(self.src_stage)
            .src_access_mask(self.src_access)
            .dst_stage_mask(self.dst_stage)
            .dst_access_mask(self.dst_access)
            .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
            .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
            .buffer(buffer)
            .offset(0)
            .size(vk::WHOLE_SIZE)
    }
}

/// The barriers of one `vkCmdPipelineBarrier2` call.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct BarrierGroup {
    /// Image barriers.
    pub images: Vec<ImageBarrier>,
    /// Buffer barriers.
    pub buffers: Vec<BufferBarrier>,
}

impl BarrierGroup {
    /// True when no call is needed.
    pub fn is_empty(&self) -> bool {
        self.images.is_empty() && self.buffers.is_empty()
    }
}

/// A surviving pass, in execution order.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CompiledPass {
    /// The pass's name.
    pub name: String,
    /// Its position in declaration order.
    pub declaration_index: usize,
    /// Declared with [`crate::PassBuilder::side_effect`].
    pub side_effect: bool,
    /// Its declared accesses, in declaration order.
    pub accesses: Vec<PassAccess>,
    /// Barriers to record before it.
    pub barriers: BarrierGroup,
}

impl CompiledPass {
    /// Whether the pass declared any access of `id` (any version).
    pub fn declares(&self, id: ResourceId) -> bool {
        self.accesses.iter().any(|a| a.resource == id)
    }

    /// The resource's plan entry if the pass declared it, else
    /// [`GraphError::Undeclared`] (or `UnknownResource` for a foreign handle).
    pub fn check_declared<'r>(
        &self,
        id: ResourceId,
        kind: ResourceKind,
        resources: &'r [ResourceInfo],
    ) -> Result<&'r ResourceInfo, GraphError> {
        let info = resources
            .get(id.index())
            .filter(|r| r.desc.kind() == kind)
            .ok_or_else(|| GraphError::UnknownResource {
                pass: self.name.clone(),
                id: id.0,
            })?;
        if !self.declares(id) {
            return Err(GraphError::Undeclared {
                pass: self.name.clone(),
                resource: info.name.clone(),
            });
        }
        Ok(info)
    }
}

/// Everything the executor needs to know about one resource.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ResourceInfo {
    /// Its id (its index in [`CompiledGraph::resources`]).
    pub id: ResourceId,
    /// Its name.
    pub name: String,
    /// Its description.
    pub desc: ResourceDesc,
    /// Import details, `None` for transients.
    pub import: Option<Import>,
    /// Union of the image usage of its accesses in surviving passes: create
    /// transients with exactly this, check imports contain it.
    pub image_usage: vk::ImageUsageFlags,
    /// Same for buffers.
    pub buffer_usage: vk::BufferUsageFlags,
    /// First and last use in compiled order; `None` if no surviving pass
    /// uses it (then a transient needs no memory at all).
    pub lifetime: Option<Lifetime>,
    /// Marked with [`Graph::mark_output`].
    pub output: bool,
}

impl ResourceInfo {
    /// Created by the graph (not imported).
    pub fn is_transient(&self) -> bool {
        self.import.is_none()
    }
}

/// The executable plan of one frame.
pub struct CompiledGraph<'a> {
    /// Surviving passes in execution order.
    pub passes: Vec<CompiledPass>,
    /// Barriers after the last pass (imports to their final states).
    pub final_barriers: BarrierGroup,
    /// Names of culled passes, sorted (so they do not depend on declaration order).
    pub culled: Vec<String>,
    /// Every declared resource, indexed by [`ResourceId`].
    pub resources: Vec<ResourceInfo>,
    /// Memory blocks and transient placements.
    pub aliasing: AliasPlan,
    records: Vec<Option<RecordFn<'a>>>,
}

impl<'a> CompiledGraph<'a> {
    /// The same plan with other record closures (one per pass, in plan
    /// order, or none), for [`crate::plan_cache`].
    pub(crate) fn with_records<'b>(self, records: Vec<Option<RecordFn<'b>>>) -> CompiledGraph<'b> {
        CompiledGraph {
            passes: self.passes,
            final_barriers: self.final_barriers,
            culled: self.culled,
            resources: self.resources,
            aliasing: self.aliasing,
            records,
        }
    }

    /// Takes the record closure of the pass at position `index` of
    /// [`CompiledGraph::passes`]; `None` if it had none or was taken.
    pub fn take_record(&mut self, index: usize) -> Option<RecordFn<'a>> {
        self.records.get_mut(index)?.take()
    }

    /// Takes every record closure at once, in plan order, so the executor
    /// can call them while it reads the plan without collecting them into
    /// a new vector each frame.
    pub(crate) fn take_records(&mut self) -> Vec<Option<RecordFn<'a>>> {
        std::mem::take(&mut self.records)
    }

    /// The plan entry of a resource.
    pub fn resource(&self, id: ResourceId) -> Option<&ResourceInfo> {
        self.resources.get(id.index())
    }

    /// Position in [`CompiledGraph::passes`] of the first pass named `name`.
    pub fn pass_position(&self, name: &str) -> Option<usize> {
        self.passes.iter().position(|p| p.name == name)
    }

    /// Names of the surviving passes in execution order.
    pub fn pass_names(&self) -> Vec<&str> {
        self.passes.iter().map(|p| p.name.as_str()).collect()
    }
}

impl<'a> Graph<'a> {
    /// Compiles with default options (memory aliasing on). Returns the first
    /// declaration error, if any was recorded.
    pub fn compile(self, sizer: &dyn MemorySizer) -> Result<CompiledGraph<'a>, GraphError> {
        self.compile_with(sizer, CompileOptions::default())
    }

    /// Compiles: cull, order, derive usage and lifetimes, place transients,
    /// derive barriers (see the module docs for each rule).
    pub fn compile_with(
        mut self,
        sizer: &dyn MemorySizer,
        options: CompileOptions,
    ) -> Result<CompiledGraph<'a>, GraphError> {
        // The graph is read in place (its flat arrays are shared by all the
        // steps below); its counters go to the timings, not the plan.
        if let Some(e) = std::mem::take(&mut self.errors).into_iter().next() {
            return Err(e);
        }

        let alive = cull(&self);
        let order = order(&self, &alive);

        // The names move into the plan: nothing after this reads the
        // declarations' names.
        let mut infos: Vec<ResourceInfo> = self
            .resources
            .iter_mut()
            .enumerate()
            .map(|(i, r)| ResourceInfo {
                id: ResourceId(i as u32),
                name: std::mem::take(&mut r.name),
                desc: r.desc,
                import: r.import,
                image_usage: vk::ImageUsageFlags::empty(),
                buffer_usage: vk::BufferUsageFlags::empty(),
                lifetime: None,
                output: false,
            })
            .collect();
        for (pos, &p) in order.iter().enumerate() {
            for a in &self.accesses[self.passes[p].accesses.range()] {
                let info = &mut infos[a.resource.index()];
                info.image_usage |= a.info.image_usage;
                info.buffer_usage |= a.info.buffer_usage;
                let life = info.lifetime.get_or_insert(Lifetime {
                    first: pos,
                    last: pos,
                });
                life.last = pos;
            }
        }
        for &id in &self.outputs {
            let info = &mut infos[id.index()];
            info.output = true;
            if let Some(life) = &mut info.lifetime {
                // Outputs are read after the graph: never hand their memory on.
                life.last = order.len().saturating_sub(1);
            }
        }

        let mut candidates = Vec::new();
        for info in infos.iter().filter(|i| i.is_transient()) {
            let Some(lifetime) = info.lifetime else {
                continue;
            };
            let requirement = match &info.desc {
                ResourceDesc::Image(d) => sizer.image_requirements(d, info.image_usage),
                ResourceDesc::Buffer(d) => sizer.buffer_requirements(d, info.buffer_usage),
            };
            alias::check_requirement(&info.name, &requirement)?;
            candidates.push(Candidate {
                id: info.id,
                name: &info.name,
                kind: info.desc.kind(),
                lifetime,
                requirement,
            });
        }
        let aliasing = alias::plan(candidates, options.alias_memory);

        let (groups, final_barriers) = derive_barriers(&self, &order, &aliasing, &infos);

        // Names and closures move out of the declarations in place; `order`
        // holds each survivor once.
        let mut compiled = Vec::with_capacity(order.len());
        let mut records = Vec::with_capacity(order.len());
        for (&p, barriers) in order.iter().zip(groups) {
            let decl = &mut self.passes[p];
            records.push(decl.record.take());
            compiled.push(CompiledPass {
                name: std::mem::take(&mut decl.name),
                declaration_index: p,
                side_effect: decl.side_effect,
                accesses: self.accesses[decl.accesses.range()].to_vec(),
                barriers,
            });
        }
        // Every survivor is in `order`, so the passes not alive are the
        // culled ones: their names move into the plan.
        let mut culled: Vec<String> = self
            .passes
            .iter_mut()
            .zip(&alive)
            .filter(|(_, alive)| !**alive)
            .map(|(d, _)| std::mem::take(&mut d.name))
            .collect();
        culled.sort();

        Ok(CompiledGraph {
            passes: compiled,
            final_barriers,
            culled,
            resources: infos,
            aliasing,
            records,
        })
    }
}

/// Marks the passes reachable from the roots through data dependencies.
fn cull(g: &Graph<'_>) -> Vec<bool> {
    let mut stack: Vec<u32> = g.output_roots.clone();
    stack.extend(
        g.passes
            .iter()
            .enumerate()
            .filter(|(_, p)| p.side_effect)
            .map(|(i, _)| i as u32),
    );
    for r in g.resources.iter().filter(|r| r.import.is_some()) {
        stack.extend(g.subs[r.subs.range()].iter().filter_map(|s| s.last_writer));
    }
    let mut alive = vec![false; g.passes.len()];
    while let Some(p) = stack.pop() {
        let p = p as usize;
        if !alive[p] {
            alive[p] = true;
            stack.extend(&g.producers[g.passes[p].producers.range()]);
        }
    }
    alive
}

/// End of a list in [`order`]'s reader lists.
const NO_READER: u32 = u32::MAX;

/// Topological order of the surviving passes (rule in the module docs).
///
/// Per-subresource arrays here are indexed like the graph's `subs` (a
/// resource's start is its `subs.start`), so tracking needs a few
/// allocations per compile rather than a few per resource.
fn order(g: &Graph<'_>, alive: &[bool]) -> Vec<usize> {
    let (resources, passes) = (&g.resources, &g.passes);
    // Per-subresource tracking restricted to survivors, so culled passes
    // cannot hide a WAR/WAW edge between two survivors.
    let total = g.subs.len();
    let mut last_writer: Vec<Option<u32>> = vec![None; total];
    // The readers since the last write, per subresource: linked lists
    // (head per subresource, then (pass, next) links) in shared storage.
    let mut reader_head: Vec<u32> = vec![NO_READER; total];
    let mut reader_links: Vec<(u32, u32)> = Vec::new();
    // Every survivor's predecessors, deduplicated, as one list
    // (`pred_start[p]..pred_start[p + 1]`).
    let mut pred_start: Vec<usize> = Vec::with_capacity(passes.len() + 1);
    let mut pred_list: Vec<u32> = Vec::new();
    let mut deps: Vec<u32> = Vec::new();

    for (p, pass) in passes.iter().enumerate() {
        pred_start.push(pred_list.len());
        if !alive[p] {
            continue;
        }
        let me = p as u32;
        let pass_accesses = &g.accesses[pass.accesses.range()];
        deps.clear();
        for a in pass_accesses {
            let r = &resources[a.resource.index()];
            let base = r.subs.start as usize;
            for s in subresources(a.range, r.layers()).map(|s| base + s) {
                if let Some(w) = last_writer[s] {
                    if a.info.reads || a.info.writes {
                        deps.push(w);
                    }
                }
                if a.info.writes {
                    let mut link = reader_head[s];
                    while link != NO_READER {
                        let (q, next) = reader_links[link as usize];
                        deps.push(q);
                        link = next;
                    }
                }
            }
        }
        for a in pass_accesses {
            let r = &resources[a.resource.index()];
            let base = r.subs.start as usize;
            for s in subresources(a.range, r.layers()).map(|s| base + s) {
                if a.info.writes {
                    last_writer[s] = Some(me);
                    reader_head[s] = NO_READER;
                } else {
                    reader_links.push((me, reader_head[s]));
                    reader_head[s] = (reader_links.len() - 1) as u32;
                }
            }
        }
        deps.retain(|&q| q != me);
        deps.sort_unstable();
        deps.dedup();
        pred_list.extend_from_slice(&deps);
    }
    pred_start.push(pred_list.len());

    // Successors in the same shared-list form, filled in pass order.
    let mut indegree = vec![0usize; passes.len()];
    let mut succ_start = vec![0usize; passes.len() + 1];
    for &q in &pred_list {
        succ_start[q as usize + 1] += 1;
    }
    for p in 0..passes.len() {
        indegree[p] = pred_start[p + 1] - pred_start[p];
        succ_start[p + 1] += succ_start[p];
    }
    let mut succ_fill = succ_start.clone();
    let mut succ_list = vec![0usize; pred_list.len()];
    for p in 0..passes.len() {
        for &q in &pred_list[pred_start[p]..pred_start[p + 1]] {
            succ_list[succ_fill[q as usize]] = p;
            succ_fill[q as usize] += 1;
        }
    }
    let mut ready: BinaryHeap<Reverse<(&str, usize)>> = passes
        .iter()
        .enumerate()
        .filter(|(p, _)| alive[*p] && indegree[*p] == 0)
        .map(|(p, pass)| Reverse((pass.name.as_str(), p)))
        .collect();
    let mut out = Vec::with_capacity(passes.len());
    while let Some(Reverse((_, p))) = ready.pop() {
        out.push(p);
        for &s in &succ_list[succ_start[p]..succ_start[p + 1]] {
            indegree[s] -= 1;
            if indegree[s] == 0 {
                ready.push(Reverse((passes[s].name.as_str(), s)));
            }
        }
    }
    out
}

/// Tracked synchronization state of one subresource.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct SubState {
    layout: vk::ImageLayout,
    /// Stages of the last write (or of the layout transition's waiters).
    write_stage: vk::PipelineStageFlags2,
    /// Write bits of the last write not yet known to be available.
    write_access: vk::AccessFlags2,
    /// Stages that read since the last write.
    read_stages: vk::PipelineStageFlags2,
    /// The last write is visible to `visible_access` at `visible_stages`.
    visible_stages: vk::PipelineStageFlags2,
    visible_access: vk::AccessFlags2,
}

impl SubState {
    fn new(
        stage: vk::PipelineStageFlags2,
        access: vk::AccessFlags2,
        layout: vk::ImageLayout,
        writes: bool,
    ) -> Self {
        if writes {
            SubState {
                layout,
                write_stage: stage,
                write_access: access & WRITE_ACCESS_MASK,
                ..Default::default()
            }
        } else {
            SubState {
                layout,
                read_stages: stage,
                visible_stages: stage,
                visible_access: access,
                ..Default::default()
            }
        }
    }

    /// What a following write (or memory reuse) must wait for.
    fn last_use(&self) -> (vk::PipelineStageFlags2, vk::AccessFlags2) {
        if self.read_stages.is_empty() {
            (self.write_stage, self.write_access)
        } else {
            (self.read_stages, vk::AccessFlags2::NONE)
        }
    }
}

/// One subresource's combined use within a pass (or a final state).
#[derive(Clone, Copy, Debug)]
struct Want {
    stage: vk::PipelineStageFlags2,
    access: vk::AccessFlags2,
    layout: vk::ImageLayout,
    writes: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Transition {
    src_stage: vk::PipelineStageFlags2,
    src_access: vk::AccessFlags2,
    dst_stage: vk::PipelineStageFlags2,
    dst_access: vk::AccessFlags2,
    old_layout: vk::ImageLayout,
    new_layout: vk::ImageLayout,
}

/// Applies one use to a subresource; returns the barrier it needs, if any.
fn step(s: &mut SubState, w: Want) -> Option<Transition> {
    let layout_change = s.layout != w.layout;
    if !w.writes && !layout_change {
        s.read_stages |= w.stage;
        let visible = s.visible_stages.contains(w.stage) && s.visible_access.contains(w.access);
        let nothing_pending = s.write_stage.is_empty() && s.write_access.is_empty();
        if visible || nothing_pending {
            return None;
        }
        // Widen to what was visible before so the visible set stays a
        // (stages × accesses) rectangle.
        s.visible_stages |= w.stage;
        s.visible_access |= w.access;
        return Some(Transition {
            src_stage: s.write_stage,
            src_access: s.write_access,
            dst_stage: s.visible_stages,
            dst_access: s.visible_access,
            old_layout: s.layout,
            new_layout: s.layout,
        });
    }

    let (src_stage, src_access) = s.last_use();
    let barrier =
        (layout_change || !src_stage.is_empty() || !src_access.is_empty()).then_some(Transition {
            src_stage,
            src_access,
            dst_stage: w.stage,
            dst_access: w.access,
            old_layout: s.layout,
            new_layout: w.layout,
        });
    *s = if w.writes {
        SubState::new(w.stage, w.access, w.layout, true)
    } else {
        // A read behind a layout transition: the transition's writes are
        // visible to this reader; later readers chain through its stages.
        SubState {
            layout: w.layout,
            write_stage: w.stage,
            write_access: vk::AccessFlags2::NONE,
            read_stages: w.stage,
            visible_stages: w.stage,
            visible_access: w.access,
        }
    };
    barrier
}

/// Barrier groups before each pass (in `order`) and the final group.
fn derive_barriers(
    g: &Graph<'_>,
    order: &[usize],
    aliasing: &AliasPlan,
    infos: &[ResourceInfo],
) -> (Vec<BarrierGroup>, BarrierGroup) {
    // Barriers list resources by (name, id), independent of creation order.
    let by_name = |&i: &usize, &j: &usize| infos[i].name.cmp(&infos[j].name).then(i.cmp(&j));
    let buffer_layout = |r: &ResourceDecl, layout| {
        if r.desc.kind() == ResourceKind::Buffer {
            vk::ImageLayout::UNDEFINED
        } else {
            layout
        }
    };
    let resources = &g.resources;
    // One flat array of subresource states, indexed like the graph's
    // `subs`; `states_of(i)` is resource i's. Imports start in their
    // initial state, transients at their first use.
    let states_of = |i: usize| resources[i].subs.range();
    let mut states = vec![SubState::default(); g.subs.len()];
    let mut started: Vec<bool> = resources.iter().map(|r| r.import.is_some()).collect();
    for (i, r) in resources.iter().enumerate() {
        if let Some(import) = &r.import {
            let (stage, access, layout, writes) = import.initial.resolve(r.desc.format());
            states[states_of(i)].fill(SubState::new(
                stage,
                access,
                buffer_layout(r, layout),
                writes,
            ));
        }
    }

    let mut want: Vec<Option<Want>> = Vec::new();
    let mut changes: Vec<(usize, Transition)> = Vec::new();
    let mut touched: Vec<ResourceId> = Vec::new();
    let mut groups = Vec::with_capacity(order.len());

    for &p in order {
        let pass = &g.passes[p];
        let pass_accesses = &g.accesses[pass.accesses.range()];
        let mut group = BarrierGroup::default();
        touched.clear();
        touched.extend(g.touched[pass.touched.range()].iter().map(|t| t.resource));
        touched.sort_unstable_by(|a, b| by_name(&a.index(), &b.index()));
        for &id in &touched {
            let r = &resources[id.index()];
            let subs = r.subs.len();
            if !started[id.index()] {
                // First use of a transient: wait for whoever used its memory
                // before (a resident not yet started adds nothing).
                started[id.index()] = true;
                let mut init = SubState::default();
                for prev in aliasing.placement(id).map_or(&[][..], |pl| &pl.takes_over) {
                    for st in &states[states_of(prev.index())] {
                        let (stage, access) = st.last_use();
                        init.write_stage |= stage;
                        init.write_access |= access;
                    }
                }
                states[states_of(id.index())].fill(init);
            }
            want.clear();
            want.resize(subs, None);
            for a in pass_accesses.iter().filter(|a| a.resource == id) {
                let layout = buffer_layout(r, a.info.layout);
                for s in subresources(a.range, r.layers()) {
                    want[s] = Some(match want[s] {
                        // Only compatible reads share a subresource (checked at declaration).
                        Some(w) => Want {
                            stage: w.stage | a.info.stage,
                            access: w.access | a.info.access,
                            layout: w.layout,
                            writes: w.writes || a.info.writes,
                        },
                        None => Want {
                            stage: a.info.stage,
                            access: a.info.access,
                            layout,
                            writes: a.info.writes,
                        },
                    });
                }
            }
            changes.clear();
            let state = &mut states[states_of(id.index())];
            for (s, w) in want.iter().enumerate() {
                if let Some(w) = *w {
                    if let Some(t) = step(&mut state[s], w) {
                        changes.push((s, t));
                    }
                }
            }
            emit(&mut group, id, r, &changes);
        }
        groups.push(group);
    }

    let mut final_group = BarrierGroup::default();
    let mut imports: Vec<usize> = (0..resources.len())
        .filter(|&i| {
            resources[i]
                .import
                .is_some_and(|imp| imp.final_state.is_some())
        })
        .collect();
    imports.sort_unstable_by(by_name);
    for i in imports {
        let r = &resources[i];
        let Some(final_state) = r.import.and_then(|imp| imp.final_state) else {
            continue;
        };
        let (stage, access, layout, writes) = final_state.resolve(r.desc.format());
        let w = Want {
            stage,
            access,
            layout: buffer_layout(r, layout),
            writes,
        };
        changes.clear();
        for (s, st) in states[states_of(i)].iter_mut().enumerate() {
            if let Some(t) = step(st, w) {
                changes.push((s, t));
            }
        }
        emit(&mut final_group, ResourceId(i as u32), r, &changes);
    }
    (groups, final_group)
}

/// Adds the barriers for one resource's changed subresources, merging
/// subresources with identical transitions into rectangles.
fn emit(
    group: &mut BarrierGroup,
    id: ResourceId,
    r: &ResourceDecl,
    changes: &[(usize, Transition)],
) {
    if r.desc.kind() == ResourceKind::Buffer {
        for (_, t) in changes {
            group.buffers.push(BufferBarrier {
                resource: id,
                src_stage: t.src_stage,
                src_access: t.src_access,
                dst_stage: t.dst_stage,
                dst_access: t.dst_access,
            });
        }
        return;
    }
    let layers = r.layers() as usize;
    let image_barrier = |range, t: &Transition| ImageBarrier {
        resource: id,
        range,
        src_stage: t.src_stage,
        src_access: t.src_access,
        dst_stage: t.dst_stage,
        dst_access: t.dst_access,
        old_layout: t.old_layout,
        new_layout: t.new_layout,
    };
    if let [(cell, t)] = changes {
        // One subresource (the common case): its own rectangle, no merging.
        let (mip, layer) = ((cell / layers) as u32, (cell % layers) as u32);
        group
            .images
            .push(image_barrier(SubresourceRange::new(mip, 1, layer, 1), t));
        return;
    }
    let mut distinct: Vec<Transition> = Vec::new();
    for (_, t) in changes {
        if !distinct.contains(t) {
            distinct.push(*t);
        }
    }
    for t in distinct {
        let cells = changes.iter().filter(|(_, c)| *c == t).map(|(s, _)| *s);
        for range in rectangles(cells, layers) {
            group.images.push(image_barrier(range, &t));
        }
    }
}

/// Covers ascending flat subresource indices with rectangles: runs of
/// consecutive layers per mip, stacked across consecutive mips when equal.
fn rectangles(cells: impl Iterator<Item = usize>, layers: usize) -> Vec<SubresourceRange> {
    let mut runs: Vec<(u32, u32, u32)> = Vec::new(); // (mip, first layer, count)
    for cell in cells {
        let (mip, layer) = ((cell / layers) as u32, (cell % layers) as u32);
        match runs.last_mut() {
            Some((m, l, n)) if *m == mip && *l + *n == layer => *n += 1,
            _ => runs.push((mip, layer, 1)),
        }
    }
    let mut out: Vec<SubresourceRange> = Vec::new();
    for (mip, layer, count) in runs {
        match out.iter_mut().find(|r| {
            r.base_layer == layer && r.layer_count == count && r.base_mip + r.mip_count == mip
        }) {
            Some(r) => r.mip_count += 1,
            None => out.push(SubresourceRange::new(mip, 1, layer, count)),
        }
    }
    out
}

/// Debug output of ash flags, with `NONE` for empty masks.
fn flags<T: fmt::Debug + Default + PartialEq>(f: T) -> String {
    if f == T::default() {
        "NONE".to_owned()
    } else {
        format!("{f:?}")
    }
}

impl CompiledGraph<'_> {
    fn name(&self, id: ResourceId) -> &str {
        self.resources
            .get(id.index())
            .map_or("?", |r| r.name.as_str())
    }

    fn write_group(&self, f: &mut fmt::Formatter<'_>, group: &BarrierGroup) -> fmt::Result {
        for b in &group.images {
            writeln!(
                f,
                "    barrier image `{}` {}: {:?} -> {:?}, {}/{} -> {}/{}",
                self.name(b.resource),
                b.range,
                b.old_layout,
                b.new_layout,
                flags(b.src_stage),
                flags(b.src_access),
                flags(b.dst_stage),
                flags(b.dst_access)
            )?;
        }
        for b in &group.buffers {
            writeln!(
                f,
                "    barrier buffer `{}`: {}/{} -> {}/{}",
                self.name(b.resource),
                flags(b.src_stage),
                flags(b.src_access),
                flags(b.dst_stage),
                flags(b.dst_access)
            )?;
        }
        Ok(())
    }
}

/// A stable, human-readable dump: names instead of ids and declaration
/// indices, resources sorted by name, so it can be compared across
/// declaration orders.
impl fmt::Display for CompiledGraph<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, pass) in self.passes.iter().enumerate() {
            let side = if pass.side_effect {
                " [side effect]"
            } else {
                ""
            };
            writeln!(f, "pass {i} `{}`{side}", pass.name)?;
            self.write_group(f, &pass.barriers)?;
            for a in &pass.accesses {
                match self
                    .resources
                    .get(a.resource.index())
                    .map(|r| r.desc.kind())
                {
                    Some(ResourceKind::Image) => writeln!(
                        f,
                        "    use `{}` {} {:?}",
                        self.name(a.resource),
                        a.range,
                        a.access
                    )?,
                    _ => writeln!(f, "    use `{}` {:?}", self.name(a.resource), a.access)?,
                }
            }
        }
        writeln!(f, "final")?;
        self.write_group(f, &self.final_barriers)?;
        writeln!(f, "culled: {}", self.culled.join(", "))?;
        let mut sorted: Vec<&ResourceInfo> = self.resources.iter().collect();
        sorted.sort_by(|a, b| a.name.cmp(&b.name));
        for r in sorted {
            let origin = if r.is_transient() {
                "transient"
            } else {
                "imported"
            };
            match &r.desc {
                ResourceDesc::Image(d) => write!(
                    f,
                    "resource `{}` image {}x{} {:?} mips {} layers {} {origin} usage {}",
                    r.name,
                    d.extent.width,
                    d.extent.height,
                    d.format,
                    d.mip_levels,
                    d.array_layers,
                    flags(r.image_usage)
                )?,
                ResourceDesc::Buffer(d) => write!(
                    f,
                    "resource `{}` buffer {} bytes {origin} usage {}",
                    r.name,
                    d.size,
                    flags(r.buffer_usage)
                )?,
            }
            match r.lifetime {
                Some(l) => write!(f, " life {}..={}", l.first, l.last)?,
                None => write!(f, " unused")?,
            }
            if let Some(p) = self.aliasing.placement(r.id) {
                write!(
                    f,
                    " block {} @{} size {}",
                    p.block, p.offset, p.requirement.size
                )?;
                if !p.takes_over.is_empty() {
                    let mut names: Vec<&str> =
                        p.takes_over.iter().map(|id| self.name(*id)).collect();
                    names.sort_unstable();
                    write!(f, " takes over {}", names.join(", "))?;
                }
            }
            writeln!(f)?;
        }
        for (i, b) in self.aliasing.blocks.iter().enumerate() {
            writeln!(
                f,
                "block {i} {:?} size {} align {} types {:#b}",
                b.kind, b.size, b.alignment, b.type_bits
            )?;
        }
        writeln!(
            f,
            "memory without aliasing {} with aliasing {} saved {}",
            self.aliasing.bytes_without_aliasing,
            self.aliasing.bytes_with_aliasing,
            self.aliasing.bytes_saved
        )
    }
}

impl fmt::Debug for CompiledGraph<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(self, f)
    }
}
