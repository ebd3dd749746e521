//! An application's own Vulkan objects wrapped without taking ownership.

use super::*;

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
            indirect_draws: enabled_features.indirect_draws && supported.indirect_draws,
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
}
