//! The GPU executor: runs compiled graphs on a [`Gpu`].
//!
//! - Transients are created with exactly the usage the graph derived and
//!   bound into the aliased memory blocks of the plan. A frame's whole set of
//!   transients is kept and reused by later frames with the same resource
//!   layout, so a steady frame allocates nothing.
//! - Every pass gets a debug label, a GPU time (between the timestamps at
//!   its start and the next pass's: n + 1 per frame) and a CPU recording
//!   time; [`Profile`] turns them into medians, JSON and a Chrome trace.
//! - Frames in flight (default 2) are paced by the device's timeline
//!   semaphore: slot `i` is reused only after its previous frame finished,
//!   and only then are its command pool, timestamps and transients recycled.

use crate::alias::{MemoryRequirement, MemorySizer};
use crate::compile::{CompileOptions, CompiledGraph, ResourceInfo};
use crate::context::{PassContext, ResourceResolver};
use crate::error::{GraphError, PassError};
use crate::graph::Graph;
use crate::hash::{FastHasher, FastMap};
use crate::plan_cache::PlanCache;
use crate::profile::{CpuPhases, FrameTimings, PassTiming, Profile};
use crate::resource::{
    BufferDesc, ImageDesc, ImportedRaw, ResourceDesc, ResourceId, ResourceKind, SubresourceRange,
};
use ash::vk;
use penumbra_device::{self as device, label_text, DeviceError, Gpu, ImageInfo, TimestampPool};
use std::cell::RefCell;
use std::ffi::CString;
use std::rc::Rc;
use std::time::Instant;

/// Errors of executing a frame, naming the pass or resource concerned.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    /// The graph did not compile.
    #[error(transparent)]
    Graph(#[from] GraphError),
    /// A Vulkan or allocation failure.
    #[error(transparent)]
    Device(#[from] DeviceError),
    /// A pass's record closure failed.
    #[error("pass `{pass}` failed while recording: {source}")]
    Pass {
        /// The pass.
        pass: String,
        /// What it returned.
        source: PassError,
    },
    /// An imported resource lacks usage flags its accesses need.
    #[error("imported `{resource}` lacks usage {missing} needed by the graph")]
    ImportUsage {
        /// The resource.
        resource: String,
        /// The missing flags.
        missing: String,
    },
}

/// Executor settings.
#[derive(Debug, Clone, Copy)]
pub struct ExecutorOptions {
    /// Frames the CPU may record ahead of the GPU (at least 1).
    pub frames_in_flight: usize,
    /// Alias the memory of transients whose lifetimes do not overlap.
    pub alias_memory: bool,
    /// Frames of timings kept for [`Executor::profile`].
    pub history: usize,
    /// Reuse last frame's compiled plan when the graph's structure is
    /// unchanged ([`crate::plan_cache`]).
    pub reuse_plans: bool,
}

impl Default for ExecutorOptions {
    fn default() -> Self {
        Self {
            frames_in_flight: 2,
            alias_memory: true,
            history: 240,
            reuse_plans: true,
        }
    }
}

/// What a submitted frame is known by.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Submission {
    /// Sequence number of the frame, from 0.
    pub frame: u64,
    /// Timeline value signalled when its GPU work is done.
    pub timeline_value: u64,
    /// Which frame-in-flight slot it used.
    pub slot: usize,
}

/// One semaphore operation of a submission: a wait or a signal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SemaphoreOp {
    /// The semaphore (binary or timeline).
    pub semaphore: vk::Semaphore,
    /// The timeline value to wait for or signal; ignored (0) for binary semaphores.
    pub value: u64,
    /// For a wait: the stages that wait. For a signal: the stages that
    /// must finish first.
    pub stage: vk::PipelineStageFlags2,
}

impl SemaphoreOp {
    /// A binary semaphore operation at `stage`.
    pub fn binary(semaphore: vk::Semaphore, stage: vk::PipelineStageFlags2) -> Self {
        Self {
            semaphore,
            value: 0,
            stage,
        }
    }

    /// A timeline semaphore operation at `stage` for `value`.
    pub fn timeline(semaphore: vk::Semaphore, value: u64, stage: vk::PipelineStageFlags2) -> Self {
        Self {
            semaphore,
            value,
            stage,
        }
    }

    fn info(&self) -> vk::SemaphoreSubmitInfo<'static> {
        vk::SemaphoreSubmitInfo::default()
            .semaphore(self.semaphore)
            .value(self.value)
            .stage_mask(self.stage)
    }
}

/// Semaphores a frame's submission waits on and signals besides the
/// device's timeline: a swapchain's acquire semaphore (wait at
/// `COLOR_ATTACHMENT_OUTPUT`, matching `ResourceState::swapchain_acquired`)
/// and its present semaphore, or an embedding application's own semaphores.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SubmitSync {
    /// Waited on before the frame's commands run (at each op's stage).
    pub waits: Vec<SemaphoreOp>,
    /// Signalled when the frame's commands are done.
    pub signals: Vec<SemaphoreOp>,
}

/// Memory statistics of the last compiled frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MemoryStats {
    /// Bytes the transients would need without aliasing.
    pub transient_bytes_without_aliasing: u64,
    /// Bytes allocated for them with aliasing.
    pub transient_bytes: u64,
    /// The difference.
    pub bytes_saved: u64,
    /// Transient sets alive (in use or cached for reuse).
    pub transient_sets: usize,
}

/// Frames that compiled their graph against frames that reused last
/// frame's plan ([`ExecutorOptions::reuse_plans`]). A frame that failed
/// before compiling counts in neither.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PlanStats {
    /// Frames whose graph was compiled.
    pub compiled: u64,
    /// Frames that reused the cached plan.
    pub reused: u64,
}

enum Physical {
    Image(device::Image),
    Buffer(device::Buffer),
}

/// All transients of one frame layout, bound into their memory blocks.
struct TransientSet {
    signature: u64,
    _blocks: Vec<device::MemoryBlock>,
    /// Indexed by resource id (`None`: not a transient of this set); a
    /// lookup per barrier and view, so no hashing.
    resources: Vec<Option<Physical>>,
    /// Views made so far, per resource id (a few each).
    views: RefCell<Vec<Vec<ViewEntry>>>,
}

/// One cached view of a transient: its range and type, and the view.
type ViewEntry = ((SubresourceRange, vk::ImageViewType), device::ImageView);

impl TransientSet {
    fn get(&self, id: ResourceId) -> Option<&Physical> {
        self.resources.get(id.index()).and_then(Option::as_ref)
    }
}

struct Slot {
    pool: vk::CommandPool,
    cmd: vk::CommandBuffer,
    timeline_value: u64,
    timestamps: Option<TimestampPool>,
    pending: Option<PendingTimings>,
    /// Names of the passes `pending` timed, in order.
    pass_names: Rc<Vec<String>>,
    transients: Option<TransientSet>,
    import_views: RefCell<Vec<device::ImageView>>,
}

struct PendingTimings {
    frame: u64,
    passes: Vec<f64>,
    cpu_total_ms: f64,
    cpu: CpuPhases,
    counters: Vec<(String, f64)>,
}

/// Memory requirements the device reported, by description and usage
/// (they never change for one device).
#[derive(Default)]
struct SizerCache {
    images: FastMap<(ImageDesc, vk::ImageUsageFlags), MemoryRequirement>,
    buffers: FastMap<(BufferDesc, vk::BufferUsageFlags), MemoryRequirement>,
}

/// Queries memory requirements through the device, remembering answers.
struct DeviceSizer<'g> {
    gpu: &'g Gpu,
    cache: RefCell<SizerCache>,
}

fn requirement(r: vk::MemoryRequirements) -> MemoryRequirement {
    MemoryRequirement {
        size: r.size,
        alignment: r.alignment,
        type_bits: r.memory_type_bits,
    }
}

fn image_info(desc: &ImageDesc, usage: vk::ImageUsageFlags) -> ImageInfo {
    ImageInfo {
        format: desc.format,
        extent: desc.extent,
        mip_levels: desc.mip_levels,
        array_layers: desc.array_layers,
        usage,
        flags: desc.flags,
    }
}

impl MemorySizer for DeviceSizer<'_> {
    fn image_requirements(
        &self,
        desc: &ImageDesc,
        usage: vk::ImageUsageFlags,
    ) -> MemoryRequirement {
        *self
            .cache
            .borrow_mut()
            .images
            .entry((*desc, usage))
            .or_insert_with(|| requirement(self.gpu.image_requirements(&image_info(desc, usage))))
    }

    fn buffer_requirements(
        &self,
        desc: &BufferDesc,
        usage: vk::BufferUsageFlags,
    ) -> MemoryRequirement {
        *self
            .cache
            .borrow_mut()
            .buffers
            .entry((*desc, usage))
            .or_insert_with(|| requirement(self.gpu.buffer_requirements(desc.size, usage)))
    }
}

/// Runs frame graphs on the GPU with frames in flight.
pub struct Executor {
    gpu: Gpu,
    options: ExecutorOptions,
    slots: Vec<Slot>,
    next_slot: usize,
    frame: u64,
    free_sets: Vec<TransientSet>,
    sizer_cache: RefCell<SizerCache>,
    history: Vec<FrameTimings>,
    memory: MemoryStats,
    plan_cache: Option<PlanCache>,
    plans: PlanStats,
    /// Names of the cached plan's passes, shared with the slots that ran it.
    plan_names: Rc<Vec<String>>,
    /// The same names as debug labels.
    plan_labels: Vec<CString>,
}

impl Executor {
    /// Creates the frame slots (command pools) on `gpu`.
    pub fn new(gpu: &Gpu, options: ExecutorOptions) -> Result<Self, FrameError> {
        let frames = options.frames_in_flight.max(1);
        let mut slots = Vec::with_capacity(frames);
        for i in 0..frames {
            // SAFETY: the device is alive while `gpu` is, and `queue_family` is the family of the
            // queue every slot submits to.
            let pool = unsafe {
                gpu.device().create_command_pool(
                    &vk::CommandPoolCreateInfo::default()
                        .queue_family_index(gpu.queue_family())
                        .flags(vk::CommandPoolCreateFlags::TRANSIENT),
                    None,
                )
            }
            .map_err(|result| DeviceError::Vulkan {
                call: "vkCreateCommandPool",
                object: format!("frame slot {i}"),
                result,
            })?;
            gpu.set_name(pool, &format!("frame slot {i} pool"));
            let alloc = vk::CommandBufferAllocateInfo::default()
                .command_pool(pool)
                .level(vk::CommandBufferLevel::PRIMARY)
                .command_buffer_count(1);
            // SAFETY: `pool` was just created here and no other code has it yet,
            // so nothing else allocates from it meanwhile.
            let cmd = match unsafe { gpu.device().allocate_command_buffers(&alloc) } {
                Ok(c) => c[0],
                Err(result) => {
                    // SAFETY: `pool` was just created and nothing was allocated from it.
                    unsafe { gpu.device().destroy_command_pool(pool, None) };
                    return Err(DeviceError::Vulkan {
                        call: "vkAllocateCommandBuffers",
                        object: format!("frame slot {i}"),
                        result,
                    }
                    .into());
                }
            };
            gpu.set_name(cmd, &format!("frame slot {i}"));
            slots.push(Slot {
                pool,
                cmd,
                timeline_value: 0,
                timestamps: None,
                pending: None,
                pass_names: Rc::default(),
                transients: None,
                import_views: RefCell::new(Vec::new()),
            });
        }
        Ok(Self {
            gpu: gpu.clone(),
            options,
            slots,
            next_slot: 0,
            frame: 0,
            free_sets: Vec::new(),
            sizer_cache: RefCell::default(),
            history: Vec::new(),
            memory: MemoryStats::default(),
            plan_cache: None,
            plans: PlanStats::default(),
            plan_names: Rc::default(),
            plan_labels: Vec::new(),
        })
    }

    /// The device.
    pub fn gpu(&self) -> &Gpu {
        &self.gpu
    }

    /// Number of frame-in-flight slots.
    pub fn frames_in_flight(&self) -> usize {
        self.slots.len()
    }

    /// The slot the next [`Self::execute`] will use, after waiting until the
    /// GPU finished the frame that used it last. Per-frame resources owned by
    /// the caller (descriptor arenas, uniform buffers) indexed by this slot
    /// are then free to reuse.
    pub fn begin_frame(&mut self) -> Result<usize, FrameError> {
        let index = self.next_slot;
        self.retire(index)?;
        Ok(index)
    }

    /// Waits for slot `index`'s last frame and recycles what it held.
    fn retire(&mut self, index: usize) -> Result<(), FrameError> {
        let value = self.slots[index].timeline_value;
        let keep_sets = 2 * self.slots.len();
        if value > 0 {
            self.gpu.wait(value)?;
        }
        let slot = &mut self.slots[index];
        if let Some(pending) = slot.pending.take() {
            let gpu_ns = match &slot.timestamps {
                Some(t) => t.read_ns(pending.passes.len() as u32 + 1)?,
                None => vec![],
            };
            let passes = pending
                .passes
                .into_iter()
                .enumerate()
                .map(|(i, cpu_ms)| {
                    // Pass `i` runs between boundaries `i` and `i + 1`.
                    let boundary = |b: usize| gpu_ns.get(b).copied().flatten();
                    let gpu_ms = match (boundary(i), boundary(i + 1)) {
                        (Some(a), Some(b)) => Some(((b - a) / 1e6).max(0.0)),
                        _ => None,
                    };
                    let start_ms = boundary(i).map(|a| a / 1e6);
                    PassTiming {
                        name: slot.pass_names.get(i).cloned().unwrap_or_default(),
                        gpu_ms,
                        cpu_record_ms: cpu_ms,
                        gpu_start_ms: start_ms,
                    }
                })
                .collect();
            self.history.push(FrameTimings {
                frame: pending.frame,
                passes,
                cpu_total_ms: pending.cpu_total_ms,
                cpu: pending.cpu,
                counters: pending.counters,
            });
            let excess = self
                .history
                .len()
                .saturating_sub(self.options.history.max(1));
            self.history.drain(..excess);
        }
        if let Some(set) = slot.transients.take() {
            self.free_sets.push(set);
            // Keep a few layouts for reuse; older ones are destroyed (deferred).
            let excess = self.free_sets.len().saturating_sub(keep_sets);
            self.free_sets.drain(..excess);
        }
        slot.import_views.borrow_mut().clear();
        Ok(())
    }

    /// Compiles `graph`, records it into the next slot's command buffer and
    /// submits it. Call [`Self::begin_frame`] first when the caller keeps
    /// per-slot resources; otherwise this waits for the slot itself.
    pub fn execute(&mut self, graph: Graph<'_>) -> Result<Submission, FrameError> {
        self.execute_synced(graph, &SubmitSync::default())
    }

    /// [`Self::execute`] whose submission also waits on and signals the
    /// semaphores of `sync` (swapchain acquire/present, a host's semaphores).
    pub fn execute_synced(
        &mut self,
        mut graph: Graph<'_>,
        sync: &SubmitSync,
    ) -> Result<Submission, FrameError> {
        let counters = std::mem::take(&mut graph.counters);
        let untimed = graph.untimed;
        let index = self.next_slot;
        if self.slots[index].timeline_value > self.gpu.completed_value()
            || self.slots[index].pending.is_some()
        {
            self.retire(index)?;
        }
        let cpu_start = Instant::now();
        let (mut plan, plan_reused, plan_key) = self.compile_plan(graph)?;
        check_imports(&plan)?;
        let set = self.transients_for(&plan)?;
        let record_start = Instant::now();

        self.memory = MemoryStats {
            transient_bytes_without_aliasing: plan.aliasing.bytes_without_aliasing,
            transient_bytes: plan.aliasing.bytes_with_aliasing,
            bytes_saved: plan.aliasing.bytes_saved,
            transient_sets: self.free_sets.len()
                + self.slots.iter().filter(|s| s.transients.is_some()).count()
                + 1,
        };

        let pass_count = plan.passes.len() as u32;
        let slot = &mut self.slots[index];
        if slot
            .timestamps
            .as_ref()
            .is_none_or(|t| t.capacity() < pass_count + 1)
            && pass_count > 0
        {
            slot.timestamps = TimestampPool::new(
                &self.gpu,
                &format!("frame slot {index} timestamps"),
                (pass_count + 1).next_power_of_two(),
            )?;
        }
        let d = self.gpu.device();
        let cmd = slot.cmd;
        let vk_err = |call: &'static str| {
            move |result| DeviceError::Vulkan {
                call,
                object: format!("frame slot {index}"),
                result,
            }
        };
        // SAFETY: the slot's previous frame has finished: `retire` above waited for its timeline
        // value, so neither the pool nor `cmd` is pending and the pool may be reset; the pool is
        // used by this slot only and `&mut self` keeps other threads out, as command pools
        // require; after the reset `cmd` is in the initial state and may begin.
        unsafe {
            d.reset_command_pool(slot.pool, vk::CommandPoolResetFlags::empty())
                .map_err(vk_err("vkResetCommandPool"))?;
            d.begin_command_buffer(
                cmd,
                &vk::CommandBufferBeginInfo::default()
                    .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT),
            )
            .map_err(vk_err("vkBeginCommandBuffer"))?;
        }
        if let Some(t) = &slot.timestamps {
            t.reset(d, cmd);
        }
        let mut records = plan.take_records();
        // One per pass (a no-op for any plan from `compile`), so the zip below skips no pass.
        records.resize_with(plan.passes.len(), || None);
        let resolver = Resolver {
            gpu: &self.gpu,
            plan_resources: &plan.resources,
            set: &set,
            import_views: &slot.import_views,
        };
        let mut barriers = BarrierScratch::default();
        let (timings, failure) = record_passes(
            &self.gpu,
            cmd,
            &plan,
            &mut records,
            &resolver,
            slot.timestamps.as_ref(),
            &self.plan_labels,
            &mut barriers,
        );
        record_barriers(
            d,
            cmd,
            &plan.final_barriers,
            &plan.resources,
            &resolver,
            &mut barriers,
        );
        // SAFETY: `cmd` is recording: it began above and the passes only record into it (a failing
        // pass stops the loop but leaves it recording).
        unsafe { d.end_command_buffer(cmd) }.map_err(vk_err("vkEndCommandBuffer"))?;
        if let Some(e) = failure {
            // Nothing was submitted: the set can be reused right away.
            self.free_sets.push(set);
            return Err(e);
        }
        let submit_start = Instant::now();
        let waits: Vec<_> = sync.waits.iter().map(SemaphoreOp::info).collect();
        let signals: Vec<_> = sync.signals.iter().map(SemaphoreOp::info).collect();
        let value = self.gpu.submit_with(&[cmd], &waits, &signals)?;
        let done = Instant::now();
        let ms = |d: std::time::Duration| d.as_secs_f64() * 1e3;
        let cpu = CpuPhases {
            compile_ms: ms(record_start - cpu_start),
            record_ms: ms(submit_start - record_start),
            submit_ms: ms(done - submit_start),
            plan_reused,
        };
        let slot = &mut self.slots[index];
        slot.timeline_value = value;
        slot.transients = Some(set);
        slot.pending = (!untimed).then(|| PendingTimings {
            frame: self.frame,
            passes: timings,
            cpu_total_ms: ms(done - cpu_start),
            cpu,
            counters,
        });
        slot.pass_names = self.plan_names.clone();
        self.plan_cache = plan_key.map(|key| plan.into_cache(key));
        let submission = Submission {
            frame: self.frame,
            timeline_value: value,
            slot: index,
        };
        self.frame += 1;
        self.next_slot = (index + 1) % self.slots.len();
        Ok(submission)
    }

    /// Compiles `graph`, or reuses last frame's plan where its structure is
    /// unchanged ([`ExecutorOptions::reuse_plans`]), and keeps the passes'
    /// names and labels. Returns the plan, whether it was reused, and its
    /// key for the next frame's reuse.
    fn compile_plan<'g>(
        &mut self,
        graph: Graph<'g>,
    ) -> Result<(CompiledGraph<'g>, bool, Option<crate::plan_cache::PlanKey>), FrameError> {
        let sizer = DeviceSizer {
            gpu: &self.gpu,
            cache: RefCell::new(std::mem::take(&mut *self.sizer_cache.borrow_mut())),
        };
        let options = CompileOptions {
            alias_memory: self.options.alias_memory,
        };
        let compiled = if self.options.reuse_plans {
            let cache = self.plan_cache.take();
            graph
                .compile_reusing(&sizer, options, cache)
                .map(|(plan, reused, key)| (plan, reused, Some(key)))
        } else {
            // No plan will be reused: skip hashing and copying the structure.
            graph
                .compile_with(&sizer, options)
                .map(|plan| (plan, false, None))
        };
        *self.sizer_cache.borrow_mut() = sizer.cache.into_inner();
        let (plan, plan_reused, plan_key) = compiled?;
        if plan_reused {
            self.plans.reused += 1;
        } else {
            self.plans.compiled += 1;
            // A recompiled graph usually runs the same passes as before: keep
            // their names and labels rather than making them again.
            let same_passes = self.plan_names.len() == plan.passes.len()
                && self
                    .plan_names
                    .iter()
                    .zip(&plan.passes)
                    .all(|(n, p)| *n == p.name);
            if !same_passes {
                self.plan_names = Rc::new(plan.passes.iter().map(|p| p.name.clone()).collect());
                self.plan_labels = plan.passes.iter().map(|p| label_text(&p.name)).collect();
            }
        }
        Ok((plan, plan_reused, plan_key))
    }

    /// Waits for every submitted frame and collects its timings.
    pub fn finish(&mut self) -> Result<(), FrameError> {
        for i in 0..self.slots.len() {
            let index = (self.next_slot + i) % self.slots.len();
            self.retire(index)?;
        }
        Ok(())
    }

    /// Waits until `submission` finished (its timings are collected when its slot is reused or on [`Self::finish`]).
    pub fn wait(&self, submission: Submission) -> Result<(), FrameError> {
        Ok(self.gpu.wait(submission.timeline_value)?)
    }

    /// Timings of the completed frames kept in the history.
    pub fn profile(&self) -> Profile {
        Profile::new(self.history.clone())
    }

    /// Forgets the timing history (e.g. after a warm-up).
    pub fn clear_profile(&mut self) {
        self.history.clear();
    }

    /// Transient memory of the last frame.
    pub fn memory_stats(&self) -> MemoryStats {
        self.memory
    }

    /// How many frames compiled their graph and how many reused last
    /// frame's plan, since the executor was created.
    pub fn plan_stats(&self) -> PlanStats {
        self.plans
    }

    fn transients_for(&mut self, plan: &CompiledGraph<'_>) -> Result<TransientSet, FrameError> {
        let signature = signature(plan);
        if let Some(pos) = self.free_sets.iter().position(|s| s.signature == signature) {
            return Ok(self.free_sets.swap_remove(pos));
        }
        let gpu = &self.gpu;
        let mut blocks = Vec::with_capacity(plan.aliasing.blocks.len());
        for (i, b) in plan.aliasing.blocks.iter().enumerate() {
            let kind = if b.kind == ResourceKind::Image {
                "images"
            } else {
                "buffers"
            };
            blocks.push(device::MemoryBlock::new(
                gpu,
                &format!("transient block {i} ({kind})"),
                b.size,
                b.alignment,
                b.type_bits,
            )?);
        }
        let mut resources: Vec<Option<Physical>> = Vec::new();
        resources.resize_with(plan.resources.len(), || None);
        for p in &plan.aliasing.placements {
            let Some(info) = plan.resource(p.resource) else {
                continue;
            };
            let block = &blocks[p.block];
            let physical = match &info.desc {
                ResourceDesc::Image(desc) => {
                    let (image, _) = device::Image::unbound(
                        gpu,
                        &info.name,
                        image_info(desc, info.image_usage),
                    )?;
                    image.bind(block, p.offset)?;
                    Physical::Image(image)
                }
                ResourceDesc::Buffer(desc) => {
                    let buffer =
                        device::Buffer::unbound(gpu, &info.name, desc.size, info.buffer_usage)?;
                    buffer.bind(block, p.offset)?;
                    Physical::Buffer(buffer)
                }
            };
            if let Some(entry) = resources.get_mut(p.resource.index()) {
                *entry = Some(physical);
            }
        }
        Ok(TransientSet {
            signature,
            _blocks: blocks,
            views: RefCell::new((0..resources.len()).map(|_| Vec::new()).collect()),
            resources,
        })
    }
}

impl Drop for Executor {
    fn drop(&mut self) {
        // Nothing may be destroyed while the GPU still uses it.
        let _ = self.gpu.wait_idle();
        for slot in &self.slots {
            // SAFETY: `wait_idle` above waited for every submission, so no command buffer of these
            // pools is pending; each pool is this executor's and destroyed once.
            unsafe { self.gpu.device().destroy_command_pool(slot.pool, None) };
        }
    }
}

/// A hash of everything that decides the physical transients: descriptions,
/// derived usage and placements. Equal signatures can share one set.
fn signature(plan: &CompiledGraph<'_>) -> u64 {
    use std::hash::{Hash, Hasher};
    let mut h = FastHasher::default();
    for p in &plan.aliasing.placements {
        p.resource.0.hash(&mut h);
        p.block.hash(&mut h);
        p.offset.hash(&mut h);
        if let Some(info) = plan.resource(p.resource) {
            match &info.desc {
                ResourceDesc::Image(d) => d.hash(&mut h),
                ResourceDesc::Buffer(d) => d.hash(&mut h),
            }
            info.image_usage.hash(&mut h);
            info.buffer_usage.hash(&mut h);
        }
    }
    for b in &plan.aliasing.blocks {
        (b.size, b.alignment, b.type_bits).hash(&mut h);
    }
    h.finish()
}

fn check_imports(plan: &CompiledGraph<'_>) -> Result<(), FrameError> {
    // Imported resources carry no usage of their own here: the embedding
    // application is responsible for creating them with at least this usage,
    // which the validation layer checks on use. Report it in debug builds.
    for r in plan.resources.iter().filter(|r| r.import.is_some()) {
        tracing::trace!(
            "imported `{}` needs usage {:?} / {:?}",
            r.name,
            r.image_usage,
            r.buffer_usage
        );
    }
    Ok(())
}

struct Resolver<'r> {
    gpu: &'r Gpu,
    plan_resources: &'r [ResourceInfo],
    set: &'r TransientSet,
    import_views: &'r RefCell<Vec<device::ImageView>>,
}

impl Resolver<'_> {
    fn info(&self, id: ResourceId) -> Option<&ResourceInfo> {
        self.plan_resources.get(id.index())
    }
}

impl ResourceResolver for Resolver<'_> {
    fn image(&self, id: ResourceId) -> vk::Image {
        if let Some(Physical::Image(image)) = self.set.get(id) {
            return image.raw();
        }
        match self
            .info(id)
            .and_then(|i| i.import.as_ref())
            .map(|i| &i.raw)
        {
            Some(ImportedRaw::Image(raw)) => *raw,
            _ => vk::Image::null(),
        }
    }

    fn image_view(&self, id: ResourceId, range: SubresourceRange) -> vk::ImageView {
        let cube = self.info(id).and_then(|i| i.desc.image()).is_some_and(|d| {
            d.flags.contains(vk::ImageCreateFlags::CUBE_COMPATIBLE)
                && range.layer_count == 6
                && range.base_layer.is_multiple_of(6)
        });
        let view_type = if cube {
            vk::ImageViewType::CUBE
        } else if range.layer_count > 1 {
            vk::ImageViewType::TYPE_2D_ARRAY
        } else {
            vk::ImageViewType::TYPE_2D
        };
        self.image_view_typed(id, range, view_type)
    }

    fn image_view_typed(
        &self,
        id: ResourceId,
        range: SubresourceRange,
        view_type: vk::ImageViewType,
    ) -> vk::ImageView {
        let Some(info) = self.info(id) else {
            return vk::ImageView::null();
        };
        let Some(desc) = info.desc.image() else {
            return vk::ImageView::null();
        };
        let image = self.image(id);
        let create = || {
            let vk_range = range.to_vk(crate::access::aspect_mask(desc.format));
            let name = format!("{} view {range} {view_type:?}", info.name);
            device::ImageView::new(
                self.gpu,
                image,
                &image_info(desc, info.image_usage),
                vk_range,
                Some(view_type),
                &name,
            )
        };
        let made = if self.set.get(id).is_some() {
            let mut views = self.set.views.borrow_mut();
            let Some(views) = views.get_mut(id.index()) else {
                return vk::ImageView::null();
            };
            let key = (range, view_type);
            if let Some((_, v)) = views.iter().find(|(k, _)| *k == key) {
                return v.raw();
            }
            create().map(|v| {
                let raw = v.raw();
                views.push((key, v));
                raw
            })
        } else {
            create().map(|v| {
                let raw = v.raw();
                self.import_views.borrow_mut().push(v);
                raw
            })
        };
        made.unwrap_or_else(|e| {
            tracing::error!("{e}");
            vk::ImageView::null()
        })
    }

    fn buffer(&self, id: ResourceId) -> vk::Buffer {
        if let Some(Physical::Buffer(buffer)) = self.set.get(id) {
            return buffer.raw();
        }
        match self
            .info(id)
            .and_then(|i| i.import.as_ref())
            .map(|i| &i.raw)
        {
            Some(ImportedRaw::Buffer(raw)) => *raw,
            _ => vk::Buffer::null(),
        }
    }
}

/// Records each pass of `plan` into `cmd`: its label, the timestamp at its
/// start (and after the last pass, the frame's end), its barriers and its
/// closure (`barriers` is scratch space for the barrier structs). Returns
/// the CPU time each pass took to record, and the first pass's error, after
/// which nothing more is recorded.
#[allow(clippy::too_many_arguments)]
fn record_passes(
    gpu: &Gpu,
    cmd: vk::CommandBuffer,
    plan: &CompiledGraph<'_>,
    records: &mut [Option<crate::RecordFn<'_>>],
    resolver: &Resolver<'_>,
    timestamps: Option<&TimestampPool>,
    labels: &[CString],
    barriers: &mut BarrierScratch,
) -> (Vec<f64>, Option<FrameError>) {
    let d = gpu.device();
    let mut timings = Vec::with_capacity(plan.passes.len());
    let mut failure = None;
    for (i, (pass, record)) in plan.passes.iter().zip(records.iter_mut()).enumerate() {
        let start = Instant::now();
        gpu.begin_label_c(cmd, &labels[i]);
        // One timestamp per boundary between passes: the end of one pass
        // is the start of the next (only labels lie between them), so a
        // frame of n passes writes n + 1, not 2n.
        if let Some(t) = timestamps {
            t.write(d, cmd, vk::PipelineStageFlags2::ALL_COMMANDS, i as u32);
        }
        record_barriers(d, cmd, &pass.barriers, &plan.resources, resolver, barriers);
        if let Some(record) = record.take() {
            let mut ctx = PassContext::new(d, cmd, pass, &plan.resources, resolver);
            if let Err(source) = record(&mut ctx) {
                failure = Some(FrameError::Pass {
                    pass: pass.name.clone(),
                    source,
                });
            }
        }
        if i + 1 == plan.passes.len() {
            if let Some(t) = timestamps {
                t.write(d, cmd, vk::PipelineStageFlags2::ALL_COMMANDS, i as u32 + 1);
            }
        }
        gpu.end_label(cmd);
        timings.push(start.elapsed().as_secs_f64() * 1e3);
        if failure.is_some() {
            break;
        }
    }
    (timings, failure)
}

/// The Vulkan barrier structs of one group, kept across a frame's groups
/// so recording them does not allocate per pass.
#[derive(Default)]
struct BarrierScratch {
    images: Vec<vk::ImageMemoryBarrier2<'static>>,
    buffers: Vec<vk::BufferMemoryBarrier2<'static>>,
}

fn record_barriers(
    d: &ash::Device,
    cmd: vk::CommandBuffer,
    group: &crate::compile::BarrierGroup,
    resources: &[ResourceInfo],
    resolver: &Resolver<'_>,
    scratch: &mut BarrierScratch,
) {
    if group.is_empty() {
        return;
    }
    let BarrierScratch { images, buffers } = scratch;
    images.clear();
    images.extend(group.images.iter().map(|b| {
        let format = resources
            .get(b.resource.index())
            .map(|r| r.desc.format())
            .unwrap_or(vk::Format::UNDEFINED);
        b.to_vk(
            resolver.image(b.resource),
            crate::access::aspect_mask(format),
        )
    }));
    buffers.clear();
    buffers.extend(
        group
            .buffers
            .iter()
            .map(|b| b.to_vk(resolver.buffer(b.resource))),
    );
    let dependency = vk::DependencyInfo::default()
        .image_memory_barriers(images)
        .buffer_memory_barriers(buffers);
    // SAFETY: `cmd` is the slot's command buffer, recording (only called between begin and end in
    // `execute_synced`); the barriers name images and buffers the resolver found in this frame's
    // transients or its checked imports (`check_imports`), which stay alive until the frame
    // finishes; `dependency` borrows the scratch vectors, alive and unchanged for the call.
    unsafe { d.cmd_pipeline_barrier2(cmd, &dependency) };
}
