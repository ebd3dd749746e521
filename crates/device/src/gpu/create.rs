//! Choosing and creating a device: instance, validation layer, device
//! selection by type or name, features and the context's own objects.

use super::info::type_name;
use super::*;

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

/// The device extensions ray queries need, enabled together where the
/// device has them all (and their features).
const RAY_QUERY_EXTENSIONS: [&CStr; 3] = [
    ash::khr::acceleration_structure::NAME,
    ash::khr::ray_query::NAME,
    ash::khr::deferred_host_operations::NAME,
];

fn has_extension(names: &[vk::ExtensionProperties], wanted: &CStr) -> bool {
    names
        .iter()
        .any(|e| e.extension_name_as_c_str().is_ok_and(|n| n == wanted))
}

impl Gpu {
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
    pub(super) fn describe(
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
        let mut accel = vk::PhysicalDeviceAccelerationStructureFeaturesKHR::default();
        let mut query = vk::PhysicalDeviceRayQueryFeaturesKHR::default();
        let ray_extensions = RAY_QUERY_EXTENSIONS
            .iter()
            .all(|&e| has_extension(&exts, e));
        let mut f2 = vk::PhysicalDeviceFeatures2::default()
            .push_next(&mut f11)
            .push_next(&mut f12);
        if ray_extensions {
            f2 = f2.push_next(&mut accel).push_next(&mut query);
        }
        // SAFETY: `physical` belongs to the live `instance`; `f2`'s chain points to `f11`, `f12`
        // and, where the device has their extensions, the acceleration-structure and ray-query
        // feature structs: locals alive for the call.
        unsafe { instance.get_physical_device_features2(physical, &mut f2) };
        let core = f2.features;
        let features = OptionalFeatures {
            descriptor_indexing: f12.descriptor_indexing != 0 && f12.runtime_descriptor_array != 0,
            // Traced alpha cut-outs index the scene's textures.
            ray_query: ray_extensions
                && accel.acceleration_structure != 0
                && query.ray_query != 0
                && f12.buffer_device_address != 0
                && f12.runtime_descriptor_array != 0
                && f12.shader_sampled_image_array_non_uniform_indexing != 0,
            push_descriptor: has_extension(&exts, ash::khr::push_descriptor::NAME),
            buffer_device_address: f12.buffer_device_address != 0,
            geometry_shader: core.geometry_shader != 0,
            multiview: f11.multiview != 0,
            depth_clamp: core.depth_clamp != 0,
            depth_bias_clamp: core.depth_bias_clamp != 0,
            sampler_anisotropy: core.sampler_anisotropy != 0,
            multi_viewport: core.multi_viewport != 0,
            storage_image_extended_formats: core.shader_storage_image_extended_formats != 0,
            indirect_draws: f12.draw_indirect_count != 0
                && core.multi_draw_indirect != 0
                && core.draw_indirect_first_instance != 0
                && f12.runtime_descriptor_array != 0
                && f12.shader_sampled_image_array_non_uniform_indexing != 0,
        };

        let mut props11 = vk::PhysicalDeviceVulkan11Properties::default();
        let mut props12 = vk::PhysicalDeviceVulkan12Properties::default();
        let mut accel_props = vk::PhysicalDeviceAccelerationStructurePropertiesKHR::default();
        let mut props2 = vk::PhysicalDeviceProperties2::default()
            .push_next(&mut props11)
            .push_next(&mut props12);
        if features.ray_query {
            props2 = props2.push_next(&mut accel_props);
        }
        // SAFETY: `physical` belongs to the live `instance` and supports Vulkan 1.3 (checked
        // before `describe` is called), so the 1.1 and 1.2 property structs in `props2`'s chain
        // are known to it, and the acceleration-structure one is chained only where it has the
        // extension; they are locals alive for the call.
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
            acceleration_scratch_alignment: accel_props
                .min_acceleration_structure_scratch_offset_alignment,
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
            .shader_storage_image_extended_formats(features.storage_image_extended_formats)
            .multi_draw_indirect(features.indirect_draws)
            .draw_indirect_first_instance(features.indirect_draws);
        let mut e12 = vk::PhysicalDeviceVulkan12Features::default()
            .timeline_semaphore(true)
            .draw_indirect_count(features.indirect_draws)
            .runtime_descriptor_array(features.indirect_draws || features.ray_query)
            .shader_sampled_image_array_non_uniform_indexing(
                features.indirect_draws || features.ray_query,
            );
        // Ray queries need device addresses for their build inputs.
        e12 = e12.buffer_device_address(features.ray_query);
        let mut e13 = vk::PhysicalDeviceVulkan13Features::default()
            .dynamic_rendering(true)
            .synchronization2(true)
            .maintenance4(true);
        let mut e_accel = vk::PhysicalDeviceAccelerationStructureFeaturesKHR::default()
            .acceleration_structure(true);
        let mut e_query = vk::PhysicalDeviceRayQueryFeaturesKHR::default().ray_query(true);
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
        let mut enabled_extensions = options.device_extensions.clone();
        if features.ray_query {
            enabled_extensions.extend(RAY_QUERY_EXTENSIONS);
        }
        let extension_names: Vec<_> = enabled_extensions.iter().map(|e| e.as_ptr()).collect();
        let mut create = vk::DeviceCreateInfo::default()
            .queue_create_infos(&queues)
            .enabled_extension_names(&extension_names)
            .enabled_features(&enabled_core)
            .push_next(&mut e12)
            .push_next(&mut e13);
        if features.ray_query {
            create = create.push_next(&mut e_accel).push_next(&mut e_query);
        }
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
            enabled_extensions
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
    pub(super) fn finish_parts(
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
        let acceleration = info
            .features
            .ray_query
            .then(|| ash::khr::acceleration_structure::Device::new(instance, device));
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
            // Ray queries' build inputs and structures are addressed.
            buffer_device_address: info.features.ray_query,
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
            acceleration,
            allocator,
            timeline,
            once_pool,
            info,
            log,
            device_extensions,
        })
    }

    pub(super) fn assemble(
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
            acceleration: p.acceleration,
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
}

pub(super) struct DeviceParts {
    physical: vk::PhysicalDevice,
    device: ash::Device,
    queue_family: u32,
    queue: vk::Queue,
    debug_device: Option<ash::ext::debug_utils::Device>,
    acceleration: Option<ash::khr::acceleration_structure::Device>,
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
