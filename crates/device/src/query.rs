//! GPU timestamps.

use crate::error::{Result, VkResultExt};
use crate::gpu::{Garbage, Gpu, Shared};
use ash::vk;
use std::sync::Arc;

/// A pool of timestamp queries whose results come back in nanoseconds.
pub struct TimestampPool {
    shared: Arc<Shared>,
    raw: vk::QueryPool,
    capacity: u32,
    period_ns: f64,
    valid_mask: u64,
}

impl TimestampPool {
    /// A pool of `capacity` timestamps. Returns `None` when the queue has no
    /// timestamp support (timings are then simply not reported).
    pub fn new(gpu: &Gpu, name: &str, capacity: u32) -> Result<Option<Self>> {
        let limits = &gpu.info().limits;
        if limits.timestamp_valid_bits == 0 || capacity == 0 {
            return Ok(None);
        }
        let info = vk::QueryPoolCreateInfo::default()
            .query_type(vk::QueryType::TIMESTAMP)
            .query_count(capacity);
        let raw =
            // SAFETY: the device is alive while `gpu` is; `capacity` is non-zero and the queue has
            // timestamps (checked above).
            unsafe { gpu.device().create_query_pool(&info, None) }.vk("vkCreateQueryPool", name)?;
        gpu.set_name(raw, name);
        let valid_mask = if limits.timestamp_valid_bits >= 64 {
            u64::MAX
        } else {
            (1u64 << limits.timestamp_valid_bits) - 1
        };
        Ok(Some(Self {
            shared: gpu.shared.clone(),
            raw,
            capacity,
            period_ns: limits.timestamp_period as f64,
            valid_mask,
        }))
    }

    /// Number of timestamps.
    pub fn capacity(&self) -> u32 {
        self.capacity
    }

    /// Resets all queries; record before the first [`Self::write`] of a frame.
    /// `cmd` must be a command buffer of this device in the recording state
    /// (as for every recording helper of this crate).
    pub fn reset(&self, device: &ash::Device, cmd: vk::CommandBuffer) {
        // SAFETY: the caller records into `cmd`, a command buffer of `device` in the recording
        // state (the contract of the recording helpers; the frame executor hands out only such
        // buffers); the pool is alive (its destruction is deferred past the GPU's use) and the
        // range is the whole pool.
        unsafe { device.cmd_reset_query_pool(cmd, self.raw, 0, self.capacity) };
    }

    /// Writes timestamp `index` once `stage` of all prior commands is done.
    /// `cmd` must be recording, with the pool reset earlier in it.
    pub fn write(
        &self,
        device: &ash::Device,
        cmd: vk::CommandBuffer,
        stage: vk::PipelineStageFlags2,
        index: u32,
    ) {
        if index < self.capacity {
            // SAFETY: the caller records into `cmd`, a command buffer of `device` in the recording
            // state (the contract of the recording helpers; the frame executor hands out only such
            // buffers); `index` is inside the pool (checked above), reset earlier in this command
            // buffer (`reset`'s doc); the queue has timestamp bits (checked in `new`).
            unsafe { device.cmd_write_timestamp2(cmd, stage, self.raw, index) };
        }
    }

    /// Reads the first `count` timestamps in nanoseconds; `None` where a
    /// query was not written. Call after the submission finished.
    pub fn read_ns(&self, count: u32) -> Result<Vec<Option<f64>>> {
        let count = count.min(self.capacity);
        if count == 0 {
            return Ok(vec![]);
        }
        let mut data = vec![[0u64; 2]; count as usize];
        let flags = vk::QueryResultFlags::TYPE_64 | vk::QueryResultFlags::WITH_AVAILABILITY;
        // SAFETY: `self.raw` is alive; `data` has `count` elements of two u64, which is exactly
        // the stride of `TYPE_64 | WITH_AVAILABILITY` results, and `count` is at most the pool's
        // capacity. Without WAIT a query not yet written reads as unavailable instead of blocking.
        let result = unsafe {
            self.shared
                .device
                .get_query_pool_results(self.raw, 0, &mut data, flags)
        };
        match result {
            Ok(()) | Err(vk::Result::NOT_READY) => {}
            Err(e) => return Err(e).vk("vkGetQueryPoolResults", "timestamps"),
        }
        Ok(data
            .iter()
            .map(|[value, available]| {
                (*available != 0).then(|| (value & self.valid_mask) as f64 * self.period_ns)
            })
            .collect())
    }
}

impl Drop for TimestampPool {
    fn drop(&mut self) {
        self.shared.defer_destroy(Garbage::QueryPool(self.raw));
    }
}
