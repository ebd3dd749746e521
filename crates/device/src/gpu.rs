//! The Vulkan context: instance, validation, device choice, queue, allocator,
//! submissions on a timeline semaphore and deferred destruction.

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

/// Optional capabilities: detected and reported, never required.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct OptionalFeatures {
    /// Descriptor indexing with runtime-sized arrays (Vulkan 1.2 feature).
    pub descriptor_indexing: bool,
    /// `VK_KHR_ray_query` with acceleration structures.
    pub ray_query: bool,
    /// `VK_KHR_push_descriptor`.
    pub push_descriptor: bool,
    /// Buffer device address (Vulkan 1.2 feature).
    pub buffer_device_address: bool,
    /// Geometry shaders.
    pub geometry_shader: bool,
    /// Multiview rendering (Vulkan 1.1 feature).
    pub multiview: bool,
    /// Depth clamping (used by shadow passes for casters behind the near plane).
    pub depth_clamp: bool,
    /// A clamp on the depth bias.
    pub depth_bias_clamp: bool,
    /// Anisotropic sampling.
    pub sampler_anisotropy: bool,
    /// More than one viewport per draw.
    pub multi_viewport: bool,
    /// Storage images in the extended formats (R16F and others), which the
    /// AO passes write when no bent normal travels with the visibility.
    pub storage_image_extended_formats: bool,
}

/// Limits that matter to the renderer.
#[derive(Debug, Clone, Default)]
pub struct KeyLimits {
    /// Largest 2D image side.
    pub max_image_dimension_2d: u32,
    /// Largest image array layer count.
    pub max_image_array_layers: u32,
    /// Push constant bytes.
    pub max_push_constants_size: u32,
    /// Descriptor sets bound at once.
    pub max_bound_descriptor_sets: u32,
    /// Colour attachments per pass.
    pub max_color_attachments: u32,
    /// Viewports per draw.
    pub max_viewports: u32,
    /// Compute workgroup invocations.
    pub max_compute_work_group_invocations: u32,
    /// Nanoseconds per timestamp tick.
    pub timestamp_period: f32,
    /// Valid bits of timestamps on the graphics queue (0: no timestamps).
    pub timestamp_valid_bits: u32,
    /// Invocations per subgroup.
    pub subgroup_size: u32,
    /// Compute shaders may use subgroup arithmetic (`subgroupAdd`, ...)
    /// and `subgroupElect`: a device property, nothing to enable.
    pub subgroup_arithmetic_compute: bool,
    /// Compute shaders may use subgroup votes (`subgroupAny`, `subgroupAll`).
    pub subgroup_vote_compute: bool,
    /// Memory heaps: (bytes, device-local).
    pub heaps: Vec<(u64, bool)>,
}

/// What `penumbra info` prints: the chosen device and its capabilities.
#[derive(Debug, Clone, Default)]
pub struct DeviceInfo {
    /// Device name, e.g. `llvmpipe (LLVM 19.1.7, 256 bits)`.
    pub name: String,
    /// Discrete, integrated, virtual, CPU or other.
    pub device_type: String,
    /// Driver name, e.g. `llvmpipe`.
    pub driver_name: String,
    /// Driver version text, e.g. `Mesa 25.0.7`.
    pub driver_info: String,
    /// Vulkan API version of the device (major, minor, patch).
    pub api_version: (u32, u32, u32),
    /// Index among the instance's physical devices.
    pub index: usize,
    /// Limits the renderer reads.
    pub limits: KeyLimits,
    /// Optional capabilities.
    pub features: OptionalFeatures,
    /// Whether validation (with synchronization validation) is active.
    pub validation: bool,
    /// The other devices that were considered, with the reason each was not chosen.
    pub alternatives: Vec<String>,
}

impl fmt::Display for DeviceInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (ma, mi, pa) = self.api_version;
        writeln!(
            f,
            "device:        {} [{}] (index {})",
            self.name, self.device_type, self.index
        )?;
        writeln!(
            f,
            "driver:        {} ({})",
            self.driver_name, self.driver_info
        )?;
        writeln!(f, "api version:   {ma}.{mi}.{pa}")?;
        writeln!(
            f,
            "validation:    {}",
            if self.validation {
                "on (with synchronization validation)"
            } else {
                "off"
            }
        )?;
        let l = &self.limits;
        writeln!(f, "limits:")?;
        writeln!(f, "  max image 2D:           {}", l.max_image_dimension_2d)?;
        writeln!(f, "  max array layers:       {}", l.max_image_array_layers)?;
        writeln!(
            f,
            "  push constants:         {} bytes",
            l.max_push_constants_size
        )?;
        writeln!(
            f,
            "  bound descriptor sets:  {}",
            l.max_bound_descriptor_sets
        )?;
        writeln!(f, "  colour attachments:     {}", l.max_color_attachments)?;
        writeln!(f, "  viewports:              {}", l.max_viewports)?;
        writeln!(
            f,
            "  compute invocations:    {}",
            l.max_compute_work_group_invocations
        )?;
        writeln!(
            f,
            "  timestamp period:       {} ns, {} valid bits",
            l.timestamp_period, l.timestamp_valid_bits
        )?;
        writeln!(
            f,
            "  subgroups:              {} invocations; in compute: arithmetic {}, vote {}",
            l.subgroup_size,
            yes_no(l.subgroup_arithmetic_compute),
            yes_no(l.subgroup_vote_compute)
        )?;
        for (i, (size, local)) in l.heaps.iter().enumerate() {
            let kind = if *local { "device-local" } else { "host" };
            writeln!(f, "  heap {i}:                 {} MiB {kind}", size >> 20)?;
        }
        let o = &self.features;
        writeln!(f, "optional features:")?;
        for (name, on) in [
            ("descriptor indexing", o.descriptor_indexing),
            ("ray query", o.ray_query),
            ("push descriptor", o.push_descriptor),
            ("buffer device address", o.buffer_device_address),
            ("geometry shader", o.geometry_shader),
            ("multiview", o.multiview),
            ("depth clamp", o.depth_clamp),
            ("depth bias clamp", o.depth_bias_clamp),
            ("sampler anisotropy", o.sampler_anisotropy),
            ("multi viewport", o.multi_viewport),
            ("ext. storage formats", o.storage_image_extended_formats),
        ] {
            writeln!(f, "  {name:<22} {}", yes_no(on))?;
        }
        for alt in &self.alternatives {
            writeln!(f, "also found:    {alt}")?;
        }
        Ok(())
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

fn env_flag(name: &str) -> Option<bool> {
    match std::env::var(name).ok()?.trim() {
        "" => None,
        "0" | "false" | "off" | "no" => Some(false),
        _ => Some(true),
    }
}

struct Candidate {
    physical: vk::PhysicalDevice,
    index: usize,
    name: String,
    device_type: vk::PhysicalDeviceType,
    queue_family: u32,
}

fn type_rank(t: vk::PhysicalDeviceType) -> u32 {
    match t {
        vk::PhysicalDeviceType::DISCRETE_GPU => 0,
        vk::PhysicalDeviceType::INTEGRATED_GPU => 1,
        vk::PhysicalDeviceType::VIRTUAL_GPU => 2,
        vk::PhysicalDeviceType::CPU => 3,
        _ => 4,
    }
}

fn type_name(t: vk::PhysicalDeviceType) -> &'static str {
    match t {
        vk::PhysicalDeviceType::DISCRETE_GPU => "discrete GPU",
        vk::PhysicalDeviceType::INTEGRATED_GPU => "integrated GPU",
        vk::PhysicalDeviceType::VIRTUAL_GPU => "virtual GPU",
        vk::PhysicalDeviceType::CPU => "CPU",
        _ => "other",
    }
}

fn has_extension(names: &[vk::ExtensionProperties], wanted: &CStr) -> bool {
    names
        .iter()
        .any(|e| e.extension_name_as_c_str().is_ok_and(|n| n == wanted))
}

/// An application's own Vulkan objects, for [`Gpu::from_raw`].
///
/// The application keeps ownership: the [`Gpu`] never destroys the entry,
/// instance, device or queue, and they must outlive it and everything made
/// from it (renderers, resources, executors).
///
/// What the application must have enabled on `device`:
/// - API version 1.3 (instance `apiVersion` and physical device);
/// - `VkPhysicalDeviceVulkan13Features::dynamicRendering` and `synchronization2`;
/// - `VkPhysicalDeviceVulkan12Features::timelineSemaphore`;
/// - recommended: `VkPhysicalDeviceVulkan13Features::maintenance4` (without
///   it the validation layer warns that full-screen passes' vertex outputs
///   are not all consumed);
/// - a queue of `queue_family` that supports graphics and compute (and
///   timestamps, for per-pass timings);
/// - optionally the core features listed in `enabled_features` (depth clamp
///   and the rest): the renderer uses one only when it is declared there;
/// - for presentation, `VK_KHR_swapchain` (list it in `device_extensions`) and
///   the surface extensions on the instance.
#[derive(Clone)]
pub struct RawDevice {
    /// The loader the instance was created with.
    pub entry: ash::Entry,
    /// The application's instance.
    pub instance: ash::Instance,
    /// The physical device `device` was created on.
    pub physical_device: vk::PhysicalDevice,
    /// The application's device.
    pub device: ash::Device,
    /// Family of `queue`.
    pub queue_family: u32,
    /// The queue the renderer submits to. Vulkan requires queue access to be
    /// externally synchronized: while the renderer may submit, the
    /// application submits to this queue only through [`Gpu::with_queue`].
    pub queue: vk::Queue,
    /// Optional features the application enabled on `device` (only these
    /// are used; a feature the device supports but was not enabled stays off).
    pub enabled_features: OptionalFeatures,
    /// Device extensions the application enabled that the renderer may use
    /// (e.g. `VK_KHR_swapchain`).
    pub device_extensions: Vec<&'static CStr>,
    /// Whether `VK_EXT_debug_utils` is enabled on the instance: then objects
    /// get debug names, passes get labels, and, with `capture_messages`, the
    /// context creates its own messenger that fills [`Gpu::validation_log`].
    pub debug_utils: bool,
    /// Record validation messages in [`Gpu::validation_log`] through a
    /// messenger owned (and destroyed) by the context. Needs `debug_utils`;
    /// [`DeviceInfo::validation`] then reads `true` (the context cannot tell
    /// whether the application enabled the validation layer).
    pub capture_messages: bool,
}

impl fmt::Debug for RawDevice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("RawDevice")
            .field("physical_device", &self.physical_device)
            .field("device", &self.device.handle())
            .field("queue_family", &self.queue_family)
            .field("queue", &self.queue)
            .finish_non_exhaustive()
    }
}

impl Gpu {
    /// Wraps an application's instance, device and queue without taking
    /// ownership of them (see [`RawDevice`] for what must be enabled). The
    /// context creates its own allocator, timeline semaphore, command pool
    /// and (optionally) debug messenger on that device and destroys only
    /// those; dropping the last clone waits for the context's own
    /// submissions, not for the whole device.
    ///
    /// # Safety
    /// Every handle in `raw` must be valid, `device` must have been created
    /// from `instance` on `physical_device` with the features above, and all
    /// of them must outlive the returned context and every object made from
    /// it. The application must not use `queue` concurrently with the
    /// renderer except through [`Gpu::with_queue`].
    pub unsafe fn from_raw(raw: RawDevice) -> Result<Self> {
        let RawDevice {
            entry,
            instance,
            physical_device,
            device,
            queue_family,
            queue,
            enabled_features,
            device_extensions,
            debug_utils,
            capture_messages,
        } = raw;
        // SAFETY: the caller of `from_raw` guarantees (its # Safety) that `instance` and
        // `physical_device` are valid handles of one instance; the call only reads properties.
        let props = unsafe { instance.get_physical_device_properties(physical_device) };
        let name = props
            .device_name_as_c_str()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let unsuitable = |reason: String| DeviceError::NoSuitableDevice {
            found: format!("application device {name}: {reason}"),
        };
        if props.api_version < vk::API_VERSION_1_3 {
            return Err(unsuitable("Vulkan < 1.3".into()));
        }
        let mut f12 = vk::PhysicalDeviceVulkan12Features::default();
        let mut f13 = vk::PhysicalDeviceVulkan13Features::default();
        let mut f2 = vk::PhysicalDeviceFeatures2::default()
            .push_next(&mut f12)
            .push_next(&mut f13);
        // SAFETY: the caller of `from_raw` guarantees (its # Safety) that `instance` and
        // `physical_device` are valid handles of one instance; `f2`'s chain points to `f12` and
        // `f13`, locals alive for the call.
        unsafe { instance.get_physical_device_features2(physical_device, &mut f2) };
        if f13.dynamic_rendering == 0 || f13.synchronization2 == 0 || f12.timeline_semaphore == 0 {
            return Err(unsuitable(
                "no dynamic rendering, synchronization2 or timeline semaphores".into(),
            ));
        }
        let families =
            // SAFETY: the caller of `from_raw` guarantees (its # Safety) that `instance` and
            // `physical_device` are valid handles of one instance; the call only reads properties.
            unsafe { instance.get_physical_device_queue_family_properties(physical_device) };
        let graphics = families.get(queue_family as usize).is_some_and(|q| {
            q.queue_flags
                .contains(vk::QueueFlags::GRAPHICS | vk::QueueFlags::COMPUTE)
        });
        if !graphics {
            return Err(unsuitable(format!(
                "queue family {queue_family} is not a graphics+compute family"
            )));
        }
        let mut info = Self::describe(
            &instance,
            physical_device,
            0,
            queue_family,
            false,
            Vec::new(),
        )?;
        // SAFETY: `instance` is valid (the caller's `from_raw` contract).
        info.index = unsafe { instance.enumerate_physical_devices() }
            .ok()
            .and_then(|all| all.iter().position(|&p| p == physical_device))
            .unwrap_or(0);
        // Only what the application enabled; the device may support more.
        let supported = info.features.clone();
        info.features = OptionalFeatures {
            descriptor_indexing: enabled_features.descriptor_indexing
                && supported.descriptor_indexing,
            ray_query: enabled_features.ray_query && supported.ray_query,
            push_descriptor: enabled_features.push_descriptor && supported.push_descriptor,
            buffer_device_address: enabled_features.buffer_device_address
                && supported.buffer_device_address,
            geometry_shader: enabled_features.geometry_shader && supported.geometry_shader,
            multiview: enabled_features.multiview && supported.multiview,
            depth_clamp: enabled_features.depth_clamp && supported.depth_clamp,
            depth_bias_clamp: enabled_features.depth_bias_clamp && supported.depth_bias_clamp,
            sampler_anisotropy: enabled_features.sampler_anisotropy && supported.sampler_anisotropy,
            multi_viewport: enabled_features.multi_viewport && supported.multi_viewport,
            storage_image_extended_formats: enabled_features.storage_image_extended_formats
                && supported.storage_image_extended_formats,
        };
        let log = ValidationLog::default();
        let debug_instance = if debug_utils && capture_messages {
            let loader = ash::ext::debug_utils::Instance::new(&entry, &instance);
            let messenger =
                // SAFETY: `instance` is valid (the caller's `from_raw` contract) and was created
                // with debug utils (`debug_utils`); the messenger's user data points into `log`,
                // which is moved into `Shared` and so outlives the messenger, destroyed in
                // `Shared::drop` or below.
                unsafe { loader.create_debug_utils_messenger(&messenger_info(&log), None) }
                    .vk("vkCreateDebugUtilsMessengerEXT", "application instance")?;
            info.validation = true;
            Some((loader, messenger))
        } else {
            None
        };
        let parts = Self::finish_parts(
            &instance,
            physical_device,
            &device,
            queue_family,
            queue,
            debug_utils,
            info,
            log,
            device_extensions
                .iter()
                .map(|e| CString::from(*e))
                .collect(),
        );
        match parts {
            Ok(parts) => Ok(Self::assemble(
                entry,
                instance,
                debug_instance,
                parts,
                false,
            )),
            Err(e) => {
                if let Some((loader, messenger)) = debug_instance {
                    // SAFETY: `messenger` was created above on this instance and nothing else has
                    // seen it yet.
                    unsafe { loader.destroy_debug_utils_messenger(messenger, None) };
                }
                Err(e)
            }
        }
    }

    /// The raw handles behind this context, e.g. to hand the renderer's
    /// device to code that expects a [`RawDevice`]. The returned value does
    /// not own anything; `enabled_features` and `device_extensions` are
    /// what this context uses.
    pub fn raw_handles(&self) -> RawDevice {
        RawDevice {
            entry: self.shared.entry.clone(),
            instance: self.shared.instance.clone(),
            physical_device: self.shared.physical,
            device: self.shared.device.clone(),
            queue_family: self.shared.queue_family,
            queue: *lock(&self.shared.queue),
            enabled_features: self.shared.info.features.clone(),
            device_extensions: Vec::new(),
            debug_utils: self.shared.debug_device.is_some(),
            capture_messages: false,
        }
    }

    /// Whether this context created (and will destroy) its instance and device.
    pub fn owns_device(&self) -> bool {
        self.shared.owns_device
    }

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

    /// Creates the instance (with validation when asked), picks a device and
    /// creates it with the Vulkan 1.3 features the renderer requires.
    pub fn new(options: &DeviceOptions) -> Result<Self> {
        let entry =
            // SAFETY: loading libvulkan runs its initialisers; the loader is the system's Vulkan
            // loader, which supports being loaded into a process like this.
            unsafe { ash::Entry::load() }.map_err(|e| DeviceError::Loader(e.to_string()))?;
        let validation = options
            .validation
            .or_else(|| env_flag(VALIDATION_ENV))
            .unwrap_or(false);

        // SAFETY: `entry` holds the loaded global entry points; the call takes no handles.
        let layers = unsafe { entry.enumerate_instance_layer_properties() }
            .vk("vkEnumerateInstanceLayerProperties", "instance")?;
        let has_layer = layers
            .iter()
            .any(|l| l.layer_name_as_c_str().is_ok_and(|n| n == VALIDATION_LAYER));
        if validation && !has_layer {
            return Err(DeviceError::ValidationLayerMissing);
        }
        // SAFETY: `entry` holds the loaded global entry points; `None` asks for the
        // implementation's own extensions.
        let instance_exts = unsafe { entry.enumerate_instance_extension_properties(None) }
            .vk("vkEnumerateInstanceExtensionProperties", "instance")?;
        let debug_utils = has_extension(&instance_exts, ash::ext::debug_utils::NAME);

        let mut ext_names = Vec::new();
        if debug_utils {
            ext_names.push(ash::ext::debug_utils::NAME.as_ptr());
        }
        for &wanted in &options.instance_extensions {
            if !has_extension(&instance_exts, wanted) {
                return Err(DeviceError::MissingExtension {
                    name: wanted.to_string_lossy().into_owned(),
                    on: "the Vulkan instance".into(),
                });
            }
            if !ext_names.contains(&wanted.as_ptr()) {
                ext_names.push(wanted.as_ptr());
            }
        }
        let layer_names = if validation {
            vec![VALIDATION_LAYER.as_ptr()]
        } else {
            vec![]
        };
        if validation {
            ext_names.push(ash::ext::validation_features::NAME.as_ptr());
        }
        let app = vk::ApplicationInfo::default()
            .application_name(c"penumbra")
            .engine_name(c"penumbra")
            .api_version(vk::API_VERSION_1_3);
        let enables = [vk::ValidationFeatureEnableEXT::SYNCHRONIZATION_VALIDATION];
        let mut features =
            vk::ValidationFeaturesEXT::default().enabled_validation_features(&enables);
        let log = ValidationLog::default();
        let mut messenger_ci = messenger_info(&log);
        let mut create = vk::InstanceCreateInfo::default()
            .application_info(&app)
            .enabled_layer_names(&layer_names)
            .enabled_extension_names(&ext_names);
        if validation {
            create = create.push_next(&mut features).push_next(&mut messenger_ci);
        }
        let instance =
            // SAFETY: `create` and its chain borrow locals (`app`, the name arrays, `features`,
            // `messenger_ci`) that outlive the call; every layer and extension named was checked
            // to be present above; `messenger_ci`'s user data points into `log`, which lives on in
            // `Shared` until the instance is destroyed.
            unsafe { entry.create_instance(&create, None) }.vk("vkCreateInstance", "instance")?;

        let debug_instance = if debug_utils && validation {
            let loader = ash::ext::debug_utils::Instance::new(&entry, &instance);
            // SAFETY: `instance` was just created with `VK_EXT_debug_utils` enabled
            // (`debug_utils`); the user data points into `log`, which `Shared` keeps until the
            // messenger is destroyed.
            match unsafe { loader.create_debug_utils_messenger(&messenger_info(&log), None) } {
                Ok(m) => Some((loader, m)),
                Err(e) => {
                    // SAFETY: the instance was created above, nothing created from it survives
                    // (the messenger failed) and no other thread has it.
                    unsafe { instance.destroy_instance(None) };
                    return Err(e).vk("vkCreateDebugUtilsMessengerEXT", "instance");
                }
            }
        } else {
            None
        };

        let result = Self::create_device(
            entry.clone(),
            instance.clone(),
            options,
            validation,
            debug_utils,
            log.clone(),
        );
        match result {
            Ok(parts) => Ok(Self::assemble(entry, instance, debug_instance, parts, true)),
            Err(e) => {
                // SAFETY: creating the device failed, so nothing else was made from this instance;
                // the messenger and the instance were created above and are destroyed once, child
                // first.
                unsafe {
                    if let Some((d, m)) = debug_instance {
                        d.destroy_debug_utils_messenger(m, None);
                    }
                    instance.destroy_instance(None);
                }
                Err(e)
            }
        }
    }

    fn select(
        instance: &ash::Instance,
        wanted: Option<&str>,
        required_extensions: &[&'static CStr],
    ) -> Result<(Candidate, Vec<String>)> {
        // SAFETY: `instance` is the live instance `new` created and passed down.
        let physicals = unsafe { instance.enumerate_physical_devices() }
            .vk("vkEnumeratePhysicalDevices", "instance")?;
        let mut suitable = Vec::new();
        let mut rejected = Vec::new();
        for (index, &physical) in physicals.iter().enumerate() {
            // SAFETY: `physical` was just enumerated from the live `instance`; the call only
            // reads.
            let props = unsafe { instance.get_physical_device_properties(physical) };
            let name = props
                .device_name_as_c_str()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            let mut f12 = vk::PhysicalDeviceVulkan12Features::default();
            let mut f13 = vk::PhysicalDeviceVulkan13Features::default();
            let mut f2 = vk::PhysicalDeviceFeatures2::default()
                .push_next(&mut f12)
                .push_next(&mut f13);
            // SAFETY: `physical` was enumerated from the live `instance`; `f2`'s chain points to
            // `f12` and `f13`, locals alive for the call.
            unsafe { instance.get_physical_device_features2(physical, &mut f2) };
            let families =
                // SAFETY: `physical` was enumerated from the live `instance`; the call only reads.
                unsafe { instance.get_physical_device_queue_family_properties(physical) };
            let family = families.iter().position(|q| {
                q.queue_flags
                    .contains(vk::QueueFlags::GRAPHICS | vk::QueueFlags::COMPUTE)
            });
            // SAFETY: `physical` was enumerated from the live `instance`; `None`-layer query of
            // its extensions.
            let exts = unsafe { instance.enumerate_device_extension_properties(physical) }
                .unwrap_or_default();
            let missing = required_extensions
                .iter()
                .find(|e| !has_extension(&exts, e))
                .map(|e| format!("no {}", e.to_string_lossy()));
            let reason = if props.api_version < vk::API_VERSION_1_3 {
                Some("Vulkan < 1.3")
            } else if f13.dynamic_rendering == 0 || f13.synchronization2 == 0 {
                Some("no dynamic rendering or synchronization2")
            } else if f12.timeline_semaphore == 0 {
                Some("no timeline semaphores")
            } else if family.is_none() {
                Some("no graphics+compute queue")
            } else {
                missing.as_deref()
            };
            match (reason, family) {
                (None, Some(family)) => suitable.push(Candidate {
                    physical,
                    index,
                    name,
                    device_type: props.device_type,
                    queue_family: family as u32,
                }),
                (reason, _) => rejected.push(format!(
                    "#{index} {name}: {}",
                    reason.unwrap_or("unsuitable")
                )),
            }
        }
        suitable.sort_by_key(|c| (type_rank(c.device_type), c.index));
        let describe =
            |c: &Candidate| format!("#{} {} ({})", c.index, c.name, type_name(c.device_type));
        let chosen = match wanted {
            Some(w) => {
                let lower = w.to_lowercase();
                let pos = suitable.iter().position(|c| {
                    w.parse::<usize>().is_ok_and(|i| i == c.index)
                        || c.name.to_lowercase().contains(&lower)
                });
                match pos {
                    Some(p) => p,
                    None => {
                        return Err(DeviceError::DeviceNotFound {
                            wanted: w.to_string(),
                            available: suitable.iter().map(describe).collect::<Vec<_>>().join(", "),
                        })
                    }
                }
            }
            None if suitable.is_empty() => {
                return Err(DeviceError::NoSuitableDevice {
                    found: if rejected.is_empty() {
                        "none".into()
                    } else {
                        rejected.join("; ")
                    },
                })
            }
            None => 0,
        };
        let candidate = suitable.remove(chosen);
        let mut alternatives: Vec<String> = suitable
            .iter()
            .map(|c| format!("{} (lower rank)", describe(c)))
            .collect();
        alternatives.extend(rejected);
        Ok((candidate, alternatives))
    }

    /// What `physical` is and can do; `queue_family` is the family used.
    fn describe(
        instance: &ash::Instance,
        physical: vk::PhysicalDevice,
        index: usize,
        queue_family: u32,
        validation: bool,
        alternatives: Vec<String>,
    ) -> Result<DeviceInfo> {
        // SAFETY: `physical` belongs to the live `instance` (chosen by `select`, or the `from_raw`
        // caller's handle).
        let props0 = unsafe { instance.get_physical_device_properties(physical) };
        let name = props0
            .device_name_as_c_str()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        // SAFETY: `physical` belongs to the live `instance`; the call only reads.
        let exts = unsafe { instance.enumerate_device_extension_properties(physical) }
            .vk("vkEnumerateDeviceExtensionProperties", name.clone())?;
        let mut f11 = vk::PhysicalDeviceVulkan11Features::default();
        let mut f12 = vk::PhysicalDeviceVulkan12Features::default();
        let mut f2 = vk::PhysicalDeviceFeatures2::default()
            .push_next(&mut f11)
            .push_next(&mut f12);
        // SAFETY: `physical` belongs to the live `instance`; `f2`'s chain points to `f11` and
        // `f12`, locals alive for the call.
        unsafe { instance.get_physical_device_features2(physical, &mut f2) };
        let core = f2.features;
        let features = OptionalFeatures {
            descriptor_indexing: f12.descriptor_indexing != 0 && f12.runtime_descriptor_array != 0,
            ray_query: has_extension(&exts, ash::khr::ray_query::NAME)
                && has_extension(&exts, ash::khr::acceleration_structure::NAME),
            push_descriptor: has_extension(&exts, ash::khr::push_descriptor::NAME),
            buffer_device_address: f12.buffer_device_address != 0,
            geometry_shader: core.geometry_shader != 0,
            multiview: f11.multiview != 0,
            depth_clamp: core.depth_clamp != 0,
            depth_bias_clamp: core.depth_bias_clamp != 0,
            sampler_anisotropy: core.sampler_anisotropy != 0,
            multi_viewport: core.multi_viewport != 0,
            storage_image_extended_formats: core.shader_storage_image_extended_formats != 0,
        };

        let mut props11 = vk::PhysicalDeviceVulkan11Properties::default();
        let mut props12 = vk::PhysicalDeviceVulkan12Properties::default();
        let mut props2 = vk::PhysicalDeviceProperties2::default()
            .push_next(&mut props11)
            .push_next(&mut props12);
        // SAFETY: `physical` belongs to the live `instance` and supports Vulkan 1.3 (checked
        // before `describe` is called), so the 1.1 and 1.2 property structs in `props2`'s chain
        // are known to it; they are locals alive for the call.
        unsafe { instance.get_physical_device_properties2(physical, &mut props2) };
        let props = props2.properties;
        // SAFETY: `physical` belongs to the live `instance`; the call only reads.
        let families = unsafe { instance.get_physical_device_queue_family_properties(physical) };
        // SAFETY: the same physical device of the live `instance`; the call only reads.
        let mem = unsafe { instance.get_physical_device_memory_properties(physical) };
        let limits = KeyLimits {
            max_image_dimension_2d: props.limits.max_image_dimension2_d,
            max_image_array_layers: props.limits.max_image_array_layers,
            max_push_constants_size: props.limits.max_push_constants_size,
            max_bound_descriptor_sets: props.limits.max_bound_descriptor_sets,
            max_color_attachments: props.limits.max_color_attachments,
            max_viewports: props.limits.max_viewports,
            max_compute_work_group_invocations: props.limits.max_compute_work_group_invocations,
            timestamp_period: props.limits.timestamp_period,
            timestamp_valid_bits: families
                .get(queue_family as usize)
                .map(|f| f.timestamp_valid_bits)
                .unwrap_or(0),
            subgroup_size: props11.subgroup_size,
            subgroup_arithmetic_compute: subgroup_compute(
                &props11,
                vk::SubgroupFeatureFlags::BASIC | vk::SubgroupFeatureFlags::ARITHMETIC,
            ),
            subgroup_vote_compute: subgroup_compute(
                &props11,
                vk::SubgroupFeatureFlags::BASIC | vk::SubgroupFeatureFlags::VOTE,
            ),
            heaps: mem.memory_heaps[..mem.memory_heap_count as usize]
                .iter()
                .map(|h| (h.size, h.flags.contains(vk::MemoryHeapFlags::DEVICE_LOCAL)))
                .collect(),
        };
        let c_text = |r: std::result::Result<&CStr, _>| -> String {
            r.map(|s: &CStr| s.to_string_lossy().into_owned())
                .unwrap_or_default()
        };
        Ok(DeviceInfo {
            name,
            device_type: type_name(props.device_type).to_string(),
            driver_name: c_text(props12.driver_name_as_c_str()),
            driver_info: c_text(props12.driver_info_as_c_str()),
            api_version: (
                vk::api_version_major(props.api_version),
                vk::api_version_minor(props.api_version),
                vk::api_version_patch(props.api_version),
            ),
            index,
            limits,
            features,
            validation,
            alternatives,
        })
    }

    fn create_device(
        _entry: ash::Entry,
        instance: ash::Instance,
        options: &DeviceOptions,
        validation: bool,
        debug_utils: bool,
        log: ValidationLog,
    ) -> Result<DeviceParts> {
        let wanted = options
            .device
            .clone()
            .or_else(|| std::env::var(DEVICE_ENV).ok().filter(|s| !s.is_empty()));
        let (c, alternatives) =
            Self::select(&instance, wanted.as_deref(), &options.device_extensions)?;
        let physical = c.physical;
        let info = Self::describe(
            &instance,
            physical,
            c.index,
            c.queue_family,
            validation,
            alternatives,
        )?;
        let features = info.features.clone();

        // Required core features, plus the optional ones the passes use when present.
        let enabled_core = vk::PhysicalDeviceFeatures::default()
            .depth_clamp(features.depth_clamp)
            .depth_bias_clamp(features.depth_bias_clamp)
            .sampler_anisotropy(features.sampler_anisotropy)
            .multi_viewport(features.multi_viewport)
            .geometry_shader(features.geometry_shader)
            .shader_storage_image_extended_formats(features.storage_image_extended_formats);
        let mut e12 = vk::PhysicalDeviceVulkan12Features::default().timeline_semaphore(true);
        let mut e13 = vk::PhysicalDeviceVulkan13Features::default()
            .dynamic_rendering(true)
            .synchronization2(true)
            .maintenance4(true);
        let mut f13 = vk::PhysicalDeviceVulkan13Features::default();
        let mut q2 = vk::PhysicalDeviceFeatures2::default().push_next(&mut f13);
        // SAFETY: `physical` was chosen from the live `instance`; `q2`'s chain points to `f13`, a
        // local alive for the call.
        unsafe { instance.get_physical_device_features2(physical, &mut q2) };
        if f13.maintenance4 == 0 {
            e13 = e13.maintenance4(false);
        }
        let priorities = [1.0f32];
        let queues = [vk::DeviceQueueCreateInfo::default()
            .queue_family_index(c.queue_family)
            .queue_priorities(&priorities)];
        let extension_names: Vec<_> = options
            .device_extensions
            .iter()
            .map(|e| e.as_ptr())
            .collect();
        let create = vk::DeviceCreateInfo::default()
            .queue_create_infos(&queues)
            .enabled_extension_names(&extension_names)
            .enabled_features(&enabled_core)
            .push_next(&mut e12)
            .push_next(&mut e13);
        // SAFETY: `physical` supports Vulkan 1.3 with dynamic rendering, synchronization2 and
        // timeline semaphores (checked by `select`), and maintenance4 is enabled only when
        // supported; the optional core features requested come from `describe`'s supported set;
        // `create` borrows locals that outlive the call; the extensions were checked by `select`.
        let device = unsafe { instance.create_device(physical, &create, None) }
            .vk("vkCreateDevice", c.name.clone())?;
        // SAFETY: queue 0 of `c.queue_family` exists: `create` asked for one queue of that family.
        let queue = unsafe { device.get_device_queue(c.queue_family, 0) };
        let parts = Self::finish_parts(
            &instance,
            physical,
            &device,
            c.queue_family,
            queue,
            debug_utils,
            info,
            log,
            options
                .device_extensions
                .iter()
                .map(|e| CString::from(*e))
                .collect(),
        );
        if parts.is_err() {
            // SAFETY: `finish_parts` failed and destroyed what it created, so nothing else uses
            // the device we created above.
            unsafe { device.destroy_device(None) };
        }
        parts
    }

    /// Creates what the context adds to a device: allocator, timeline
    /// semaphore, one-shot command pool. On failure everything created here
    /// is destroyed again (the device is the caller's to destroy).
    #[allow(clippy::too_many_arguments)]
    fn finish_parts(
        instance: &ash::Instance,
        physical: vk::PhysicalDevice,
        device: &ash::Device,
        queue_family: u32,
        queue: vk::Queue,
        debug_utils: bool,
        info: DeviceInfo,
        log: ValidationLog,
        device_extensions: Vec<CString>,
    ) -> Result<DeviceParts> {
        let debug_device =
            debug_utils.then(|| ash::ext::debug_utils::Device::new(instance, device));
        let allocator = Allocator::new(&AllocatorCreateDesc {
            instance: instance.clone(),
            device: device.clone(),
            physical_device: physical,
            debug_settings: {
                // Leaks are reported through tracing by `Shared::drop` instead.
                let mut settings = gpu_allocator::AllocatorDebugSettings::default();
                settings.log_leaks_on_shutdown = false;
                settings
            },
            buffer_device_address: false,
            allocation_sizes: Default::default(),
        })
        .map_err(|source| DeviceError::Allocation {
            name: "allocator".into(),
            bytes: 0,
            source,
        })?;
        let mut timeline_type = vk::SemaphoreTypeCreateInfo::default()
            .semaphore_type(vk::SemaphoreType::TIMELINE)
            .initial_value(0);
        // SAFETY: `device` is a live device with timeline semaphores enabled (required of both
        // `create_device` and `from_raw`); the type info in the chain is a local alive for the
        // call.
        let timeline = unsafe {
            device.create_semaphore(
                &vk::SemaphoreCreateInfo::default().push_next(&mut timeline_type),
                None,
            )
        };
        let timeline = match timeline {
            Ok(t) => t,
            Err(e) => {
                drop(allocator);
                return Err(e).vk("vkCreateSemaphore", "timeline");
            }
        };
        // SAFETY: `device` is live and `queue_family` is one of its queue families (the queue was
        // taken from it).
        let pool = unsafe {
            device.create_command_pool(
                &vk::CommandPoolCreateInfo::default()
                    .queue_family_index(queue_family)
                    .flags(
                        vk::CommandPoolCreateFlags::TRANSIENT
                            | vk::CommandPoolCreateFlags::RESET_COMMAND_BUFFER,
                    ),
                None,
            )
        };
        let once_pool = match pool {
            Ok(p) => p,
            Err(e) => {
                // SAFETY: the timeline was created just above and has not been used.
                unsafe { device.destroy_semaphore(timeline, None) };
                drop(allocator);
                return Err(e).vk("vkCreateCommandPool", "one-shot pool");
            }
        };
        tracing::info!(
            "device: {} ({}), validation {}",
            info.name,
            info.driver_info,
            if info.validation { "on" } else { "off" }
        );
        Ok(DeviceParts {
            physical,
            device: device.clone(),
            queue_family,
            queue,
            debug_device,
            allocator,
            timeline,
            once_pool,
            info,
            log,
            device_extensions,
        })
    }

    fn assemble(
        entry: ash::Entry,
        instance: ash::Instance,
        debug_instance: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
        p: DeviceParts,
        owns_device: bool,
    ) -> Self {
        let shared = Shared {
            entry,
            owns_device,
            device_extensions: p.device_extensions,
            instance,
            debug_instance,
            debug_device: p.debug_device,
            physical: p.physical,
            device: p.device,
            queue_family: p.queue_family,
            queue: Mutex::new(p.queue),
            allocator: Mutex::new(Some(p.allocator)),
            timeline: p.timeline,
            last_submitted: Mutex::new(0),
            garbage: Mutex::new(Vec::new()),
            once_pool: Mutex::new(p.once_pool),
            info: p.info,
            log: p.log,
        };
        shared.set_name(shared.timeline, "gpu.timeline");
        shared.set_name(*lock(&shared.once_pool), "gpu.one-shot-pool");
        Self {
            shared: Arc::new(shared),
        }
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

struct DeviceParts {
    physical: vk::PhysicalDevice,
    device: ash::Device,
    queue_family: u32,
    queue: vk::Queue,
    debug_device: Option<ash::ext::debug_utils::Device>,
    allocator: Allocator,
    timeline: vk::Semaphore,
    once_pool: vk::CommandPool,
    info: DeviceInfo,
    log: ValidationLog,
    device_extensions: Vec<CString>,
}

/// Whether compute shaders have every subgroup operation of `ops`.
fn subgroup_compute(
    props: &vk::PhysicalDeviceVulkan11Properties<'_>,
    ops: vk::SubgroupFeatureFlags,
) -> bool {
    props
        .subgroup_supported_stages
        .contains(vk::ShaderStageFlags::COMPUTE)
        && props.subgroup_supported_operations.contains(ops)
}

fn yes_no(on: bool) -> &'static str {
    if on {
        "yes"
    } else {
        "no"
    }
}

/// `name` as a debug label: a C string, any NUL replaced by a space.
pub fn label_text(name: &str) -> CString {
    CString::new(name.replace('\0', " ")).unwrap_or_default()
}
