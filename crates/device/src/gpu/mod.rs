//! The Vulkan context: instance, validation, device choice, queue, allocator,
//! submissions on a timeline semaphore and deferred destruction.
//!
//! Here: the options, the shared state and its teardown, accessors and debug
//! labels. `info` describes a device, `create` chooses and creates one,
//! `raw` wraps an application's own, `submit` runs work on the queue.

use crate::error::{DeviceError, Result, VkResultExt};
use crate::validation::{messenger_info, ValidationLog};
use ash::vk;
use gpu_allocator::vulkan::{Allocation, Allocator, AllocatorCreateDesc};
use std::ffi::{CStr, CString};
use std::fmt;
use std::sync::{Arc, Mutex, MutexGuard};

/// Environment variable that enables validation (`1`) or disables it (`0`)
/// when [`DeviceOptions::validation`] is `None`.
pub const VALIDATION_ENV: &str = "PENUMBRA_VALIDATION";
/// Environment variable that picks the device by index or by a fragment of its
/// name, overriding the automatic choice (discrete, integrated, then CPU).
pub const DEVICE_ENV: &str = "PENUMBRA_DEVICE";

const VALIDATION_LAYER: &CStr = c"VK_LAYER_KHRONOS_validation";

/// How to create the context.
#[derive(Debug, Clone, Default)]
pub struct DeviceOptions {
    /// `Some(true)` requires the validation layer with synchronization
    /// validation; `Some(false)` disables it; `None` follows `PENUMBRA_VALIDATION`.
    pub validation: Option<bool>,
    /// Device index or a fragment of its name; `None` follows `PENUMBRA_DEVICE`,
    /// then the automatic ranking.
    pub device: Option<String>,
    /// Extra instance extensions the caller needs, e.g. the window-system
    /// surface extensions ([`crate::surface::required_instance_extensions`]).
    /// Creation fails with [`DeviceError::MissingExtension`] when one is absent.
    pub instance_extensions: Vec<&'static CStr>,
    /// Extra device extensions the caller needs, e.g. `VK_KHR_swapchain`;
    /// devices that lack one are not chosen.
    pub device_extensions: Vec<&'static CStr>,
}

impl DeviceOptions {
    /// Options for tests: validation required, automatic device choice.
    pub fn validated() -> Self {
        Self {
            validation: Some(true),
            ..Self::default()
        }
    }
}

/// A Vulkan object waiting for the GPU to finish with it.
pub(crate) enum Garbage {
    Buffer(vk::Buffer, Option<Allocation>),
    Image(vk::Image, Option<Allocation>),
    ImageView(vk::ImageView),
    Sampler(vk::Sampler),
    Pipeline(vk::Pipeline),
    PipelineLayout(vk::PipelineLayout),
    DescriptorSetLayout(vk::DescriptorSetLayout),
    QueryPool(vk::QueryPool),
    DescriptorPool(vk::DescriptorPool),
    Memory(Allocation),
    AccelerationStructure(vk::AccelerationStructureKHR),
}

/// State shared by the context and every resource it created, so that a
/// resource outliving the `Gpu` handle still destroys itself safely.
pub(crate) struct Shared {
    pub(crate) entry: ash::Entry,
    /// Whether the instance and device were created here (and are destroyed
    /// here); `false` for [`Gpu::from_raw`].
    owns_device: bool,
    /// Device extensions enabled beyond the core ones.
    device_extensions: Vec<CString>,
    pub(crate) instance: ash::Instance,
    debug_instance: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
    pub(crate) debug_device: Option<ash::ext::debug_utils::Device>,
    /// `VK_KHR_acceleration_structure`'s entry points, where ray queries are on.
    pub(crate) acceleration: Option<ash::khr::acceleration_structure::Device>,
    pub(crate) physical: vk::PhysicalDevice,
    pub(crate) device: ash::Device,
    pub(crate) queue_family: u32,
    queue: Mutex<vk::Queue>,
    pub(crate) allocator: Mutex<Option<Allocator>>,
    timeline: vk::Semaphore,
    /// Last timeline value handed to a submission.
    last_submitted: Mutex<u64>,
    garbage: Mutex<Vec<(u64, Garbage)>>,
    once_pool: Mutex<vk::CommandPool>,
    pub(crate) info: DeviceInfo,
    pub(crate) log: ValidationLog,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Shared {
    pub(crate) fn allocator(&self) -> MutexGuard<'_, Option<Allocator>> {
        lock(&self.allocator)
    }

    /// Queues `object` for destruction once all work submitted so far is done.
    pub(crate) fn defer_destroy(&self, object: Garbage) {
        let tag = *lock(&self.last_submitted);
        lock(&self.garbage).push((tag, object));
    }

    fn completed(&self) -> u64 {
        // SAFETY: `timeline` is the timeline semaphore `finish_parts` created on `device`; only
        // `Shared::drop` destroys it, so it is alive while `self` is.
        unsafe { self.device.get_semaphore_counter_value(self.timeline) }.unwrap_or(0)
    }

    fn collect(&self, completed: u64) {
        let ready: Vec<Garbage> = {
            let mut garbage = lock(&self.garbage);
            let (ready, keep): (Vec<_>, Vec<_>) =
                garbage.drain(..).partition(|(tag, _)| *tag <= completed);
            *garbage = keep;
            ready.into_iter().map(|(_, g)| g).collect()
        };
        for object in ready {
            self.destroy_now(object);
        }
    }

    fn destroy_now(&self, object: Garbage) {
        let d = &self.device;
        let free = |a: Option<Allocation>| {
            if let (Some(a), Some(alloc)) = (a, self.allocator().as_mut()) {
                if let Err(e) = alloc.free(a) {
                    tracing::error!("freeing GPU memory failed: {e}");
                }
            }
        };
        // SAFETY: the timeline shows the GPU finished every submission that
        // could reference the object (it was queued with the last submitted
        // value when its owner dropped it), and each object is queued once,
        // by the one owner that created it, so it is destroyed exactly once.
        unsafe {
            match object {
                Garbage::Buffer(b, a) => {
                    d.destroy_buffer(b, None);
                    free(a);
                }
                Garbage::Image(i, a) => {
                    d.destroy_image(i, None);
                    free(a);
                }
                Garbage::ImageView(v) => d.destroy_image_view(v, None),
                Garbage::Sampler(s) => d.destroy_sampler(s, None),
                Garbage::Pipeline(p) => d.destroy_pipeline(p, None),
                Garbage::PipelineLayout(p) => d.destroy_pipeline_layout(p, None),
                Garbage::DescriptorSetLayout(l) => d.destroy_descriptor_set_layout(l, None),
                Garbage::QueryPool(q) => d.destroy_query_pool(q, None),
                Garbage::DescriptorPool(p) => d.destroy_descriptor_pool(p, None),
                Garbage::Memory(a) => free(Some(a)),
                Garbage::AccelerationStructure(a) => {
                    if let Some(loader) = &self.acceleration {
                        loader.destroy_acceleration_structure(a, None);
                    }
                }
            }
        }
    }

    pub(crate) fn set_name<H: vk::Handle>(&self, handle: H, name: &str) {
        let Some(debug) = &self.debug_device else {
            return;
        };
        let Ok(name) = CString::new(name.replace('\0', " ")) else {
            return;
        };
        let info = vk::DebugUtilsObjectNameInfoEXT::default()
            .object_handle(handle)
            .object_name(&name);
        // Naming is best effort: a failure only loses a debug label.
        // SAFETY: every caller passes a handle it just created on this device, and `info` borrows
        // `name`, a CString that outlives the call.
        let _ = unsafe { debug.set_debug_utils_object_name(&info) };
    }
}

impl Drop for Shared {
    fn drop(&mut self) {
        if self.owns_device {
            // SAFETY: we own the device and the last `Arc<Shared>` is dropping, so no other thread
            // can be using it.
            unsafe {
                let _ = self.device.device_wait_idle();
            }
        } else {
            // The host's device may run other work: wait for ours only.
            let last = *lock(&self.last_submitted);
            let semaphores = [self.timeline];
            let values = [last];
            let info = vk::SemaphoreWaitInfo::default()
                .semaphores(&semaphores)
                .values(&values);
            // SAFETY: the timeline is ours and alive until the end of this drop; `info` borrows
            // local arrays that outlive the wait.
            let _ = unsafe { self.device.wait_semaphores(&info, u64::MAX) };
        }
        self.collect(u64::MAX);
        if let Some(allocator) = self.allocator().take() {
            let report = allocator.generate_report();
            for a in &report.allocations {
                tracing::error!(
                    "GPU memory leaked at shutdown: `{}` ({} bytes)",
                    a.name,
                    a.size
                );
            }
            drop(allocator);
        }
        // SAFETY: the waits above mean the GPU is done with everything we submitted and
        // `collect(u64::MAX)` destroyed every deferred object; the allocator is dropped, so
        // nothing uses the pool, the timeline or (when we own them) the device and instance any
        // more. Children go before their parents: pool and semaphore, device, messenger, instance.
        // The messenger's user data, `self.log`, is a field still alive here.
        unsafe {
            self.device
                .destroy_command_pool(*lock(&self.once_pool), None);
            self.device.destroy_semaphore(self.timeline, None);
            if self.owns_device {
                self.device.destroy_device(None);
            }
            if let Some((debug, messenger)) = self.debug_instance.take() {
                debug.destroy_debug_utils_messenger(messenger, None);
            }
            if self.owns_device {
                self.instance.destroy_instance(None);
            }
        }
    }
}

/// The renderer's handle on one Vulkan device and its graphics+compute queue.
/// Cheap to clone; resources keep the device alive until they are destroyed.
#[derive(Clone)]
pub struct Gpu {
    pub(crate) shared: Arc<Shared>,
}

impl fmt::Debug for Gpu {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Gpu")
            .field("device", &self.shared.info.name)
            .finish()
    }
}

impl Gpu {
    /// Whether device extension `name` is enabled (beyond the core ones).
    pub fn has_device_extension(&self, name: &CStr) -> bool {
        self.shared
            .device_extensions
            .iter()
            .any(|e| e.as_c_str() == name)
    }

    /// The Vulkan loader entry points.
    pub fn entry(&self) -> &ash::Entry {
        &self.shared.entry
    }

    /// Runs `f` with the queue locked: the one way to use the queue (present,
    /// an application's own submissions) while the renderer may submit from
    /// another thread.
    pub fn with_queue<R>(&self, f: impl FnOnce(vk::Queue) -> R) -> R {
        let queue = lock(&self.shared.queue);
        f(*queue)
    }

    /// The logical device, for recording commands.
    pub fn device(&self) -> &ash::Device {
        &self.shared.device
    }

    /// The instance.
    pub fn instance(&self) -> &ash::Instance {
        &self.shared.instance
    }

    /// The physical device.
    pub fn physical_device(&self) -> vk::PhysicalDevice {
        self.shared.physical
    }

    /// Family index of the one queue used for everything.
    pub fn queue_family(&self) -> u32 {
        self.shared.queue_family
    }

    /// What was chosen and what it can do.
    pub fn info(&self) -> &DeviceInfo {
        &self.shared.info
    }

    /// Validation messages recorded so far (empty when validation is off).
    pub fn validation_log(&self) -> &ValidationLog {
        &self.shared.log
    }

    /// Gives a Vulkan object a debug name (no-op without VK_EXT_debug_utils).
    pub fn set_name<H: vk::Handle>(&self, handle: H, name: &str) {
        self.shared.set_name(handle, name);
    }

    /// Opens a debug label region in `cmd` (shown by RenderDoc and the validation layer).
    /// `cmd` must be a command buffer of this device in the recording state.
    pub fn begin_label(&self, cmd: vk::CommandBuffer, name: &str) {
        if self.shared.debug_device.is_some() {
            self.begin_label_c(cmd, &label_text(name));
        }
    }

    /// [`Self::begin_label`] with the text already a C string (see
    /// [`label_text`]), for callers that label the same passes every frame.
    pub fn begin_label_c(&self, cmd: vk::CommandBuffer, name: &CStr) {
        if let Some(debug) = &self.shared.debug_device {
            // SAFETY: `debug_device` exists only when the instance has debug utils; the caller
            // records into `cmd`, a command buffer of this device in the recording state (the
            // contract of `begin_label`), and `name` outlives the call.
            unsafe {
                debug.cmd_begin_debug_utils_label(
                    cmd,
                    &vk::DebugUtilsLabelEXT::default().label_name(name),
                )
            };
        }
    }

    /// Closes the label region opened by [`Self::begin_label`] in the same
    /// recording command buffer.
    pub fn end_label(&self, cmd: vk::CommandBuffer) {
        if let Some(debug) = &self.shared.debug_device {
            // SAFETY: `cmd` is the recording command buffer in which the caller opened the label
            // (the contract of `end_label`).
            unsafe { debug.cmd_end_debug_utils_label(cmd) };
        }
    }
}

/// `name` as a debug label: a C string, any NUL replaced by a space.
pub fn label_text(name: &str) -> CString {
    CString::new(name.replace('\0', " ")).unwrap_or_default()
}

mod create;
mod info;
mod raw;
mod submit;

pub use info::{DeviceInfo, KeyLimits, OptionalFeatures};
pub use raw::RawDevice;
