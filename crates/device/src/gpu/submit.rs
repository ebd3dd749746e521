//! Work on the queue: submissions on the timeline semaphore, waits,
//! deferred destruction and one-off command buffers.

use super::*;

impl Gpu {
    /// Submits command buffers; the submission signals the next timeline value,
    /// which is returned so the caller can wait for it or pace frames with it.
    /// The command buffers must be of this device and fully recorded.
    pub fn submit(
        &self,
        commands: &[vk::CommandBuffer],
        waits: &[vk::SemaphoreSubmitInfo<'_>],
    ) -> Result<u64> {
        self.submit_with(commands, waits, &[])
    }

    /// [`Self::submit`] that also signals `signals` (e.g. the binary
    /// semaphore a swapchain present waits on, or an application's own
    /// timeline) when the commands are done; the context's timeline is
    /// signalled as well and its value returned.
    pub fn submit_with(
        &self,
        commands: &[vk::CommandBuffer],
        waits: &[vk::SemaphoreSubmitInfo<'_>],
        signals: &[vk::SemaphoreSubmitInfo<'_>],
    ) -> Result<u64> {
        let queue = lock(&self.shared.queue);
        let mut last = lock(&self.shared.last_submitted);
        let value = *last + 1;
        let cmds: Vec<_> = commands
            .iter()
            .map(|&c| vk::CommandBufferSubmitInfo::default().command_buffer(c))
            .collect();
        let mut signal = vec![vk::SemaphoreSubmitInfo::default()
            .semaphore(self.shared.timeline)
            .value(value)
            .stage_mask(vk::PipelineStageFlags2::ALL_COMMANDS)];
        signal.extend_from_slice(signals);
        let submit = vk::SubmitInfo2::default()
            .command_buffer_infos(&cmds)
            .wait_semaphore_infos(waits)
            .signal_semaphore_infos(&signal);
        // SAFETY: `queue` is our queue, locked so no other thread submits at once (Vulkan requires
        // external synchronisation); the caller passes command buffers of this device that have
        // finished recording and semaphores it owns; `submit` borrows `cmds` and `signal`, locals
        // alive for the call; the timeline value is one past the last one, as timeline signals
        // must increase.
        unsafe {
            self.shared
                .device
                .queue_submit2(*queue, &[submit], vk::Fence::null())
        }
        .vk("vkQueueSubmit2", "graphics queue")?;
        *last = value;
        Ok(value)
    }

    /// Blocks until the submission that signalled `value` has finished, then
    /// destroys the objects that were waiting for it.
    pub fn wait(&self, value: u64) -> Result<()> {
        let semaphores = [self.shared.timeline];
        let values = [value];
        let info = vk::SemaphoreWaitInfo::default()
            .semaphores(&semaphores)
            .values(&values);
        // SAFETY: the timeline is alive while `self` is, and `info` borrows local arrays that
        // outlive the wait.
        unsafe { self.shared.device.wait_semaphores(&info, u64::MAX) }
            .vk("vkWaitSemaphores", "timeline")?;
        self.collect_garbage();
        Ok(())
    }

    /// Blocks until every submission so far has finished.
    pub fn wait_idle(&self) -> Result<()> {
        let last = *lock(&self.shared.last_submitted);
        self.wait(last)
    }

    /// The highest timeline value whose submission has finished.
    pub fn completed_value(&self) -> u64 {
        self.shared.completed()
    }

    /// Destroys deferred objects whose last possible use has finished.
    pub fn collect_garbage(&self) {
        self.shared.collect(self.shared.completed());
    }

    /// Objects still waiting for the GPU (for tests and leak checks).
    pub fn pending_destroy_count(&self) -> usize {
        lock(&self.shared.garbage).len()
    }

    /// Live allocations in gpu-allocator (0 once everything is dropped and collected).
    pub fn live_allocations(&self) -> usize {
        self.shared
            .allocator()
            .as_ref()
            .map(|a| a.generate_report().allocations.len())
            .unwrap_or(0)
    }

    /// Bytes currently allocated through gpu-allocator.
    pub fn allocated_bytes(&self) -> u64 {
        self.shared
            .allocator()
            .as_ref()
            .map(|a| a.generate_report().total_allocated_bytes)
            .unwrap_or(0)
    }

    /// Memory requirements of an image with this description, without creating it.
    pub fn image_requirements(&self, info: &crate::ImageInfo) -> vk::MemoryRequirements {
        let create = crate::resources::image_create_info(info);
        let query = vk::DeviceImageMemoryRequirements::default().create_info(&create);
        let mut out = vk::MemoryRequirements2::default();
        // SAFETY: `query` borrows `create`, a valid image description (`image_create_info`), and
        // `out` is a local; the call creates nothing. Vulkan 1.3 makes this entry point core.
        unsafe {
            self.shared
                .device
                .get_device_image_memory_requirements(&query, &mut out)
        };
        out.memory_requirements
    }

    /// Memory requirements of a buffer, without creating it.
    pub fn buffer_requirements(
        &self,
        size: u64,
        usage: vk::BufferUsageFlags,
    ) -> vk::MemoryRequirements {
        let create = vk::BufferCreateInfo::default()
            .size(size)
            .usage(usage)
            .sharing_mode(vk::SharingMode::EXCLUSIVE);
        let query = vk::DeviceBufferMemoryRequirements::default().create_info(&create);
        let mut out = vk::MemoryRequirements2::default();
        // SAFETY: `query` borrows `create`, a valid buffer description, and `out` is a local; the
        // call creates nothing. Vulkan 1.3 makes this entry point core.
        unsafe {
            self.shared
                .device
                .get_device_buffer_memory_requirements(&query, &mut out)
        };
        out.memory_requirements
    }

    /// Records commands with `record` into a fresh command buffer, submits them
    /// and waits. For load-time uploads and test readbacks; frames go through
    /// the frame graph.
    pub fn run_once<F>(&self, label: &str, record: F) -> Result<()>
    where
        F: FnOnce(&ash::Device, vk::CommandBuffer),
    {
        let d = &self.shared.device;
        let pool = lock(&self.shared.once_pool);
        let alloc = vk::CommandBufferAllocateInfo::default()
            .command_pool(*pool)
            .level(vk::CommandBufferLevel::PRIMARY)
            .command_buffer_count(1);
        let cmd =
            // SAFETY: `pool` is our one-shot pool, locked for the whole of `run_once`, so no other
            // thread allocates from or records in it meanwhile (command pools need external
            // synchronisation).
            unsafe { d.allocate_command_buffers(&alloc) }.vk("vkAllocateCommandBuffers", label)?[0];
        let result = (|| {
            // SAFETY: `cmd` was just allocated from `pool` and is in the initial state.
            unsafe {
                d.begin_command_buffer(
                    cmd,
                    &vk::CommandBufferBeginInfo::default()
                        .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT),
                )
                .vk("vkBeginCommandBuffer", label)?;
            }
            self.begin_label(cmd, label);
            record(d, cmd);
            self.end_label(cmd);
            // SAFETY: `cmd` is recording: it began above and `record` only records into it.
            unsafe { d.end_command_buffer(cmd) }.vk("vkEndCommandBuffer", label)?;
            let value = self.submit(&[cmd], &[])?;
            let semaphores = [self.shared.timeline];
            let values = [value];
            let info = vk::SemaphoreWaitInfo::default()
                .semaphores(&semaphores)
                .values(&values);
            // SAFETY: the timeline is alive while `self` is; `info` borrows local arrays that
            // outlive the wait.
            unsafe { d.wait_semaphores(&info, u64::MAX) }.vk("vkWaitSemaphores", label)
        })();
        // SAFETY: `cmd` is not pending: either the wait above saw it finish,
        // or recording or submission failed so the GPU never got it (a failed
        // wait means a lost device, where nothing is pending any more).
        // `pool` is still locked and `cmd` came from it.
        unsafe { d.free_command_buffers(*pool, &[cmd]) };
        drop(pool);
        self.collect_garbage();
        result
    }
}
