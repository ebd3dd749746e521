//! What a device is and can do: optional features, key limits and the
//! report `penumbra info` prints.

use super::*;

/// Optional capabilities: detected and reported, never required.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct OptionalFeatures {
    /// Descriptor indexing with runtime-sized arrays (Vulkan 1.2 feature).
    pub descriptor_indexing: bool,
    /// `VK_KHR_ray_query` with acceleration structures (and
    /// `VK_KHR_deferred_host_operations`, buffer device addresses, runtime
    /// descriptor arrays with non-uniform sampled-image indexing): the
    /// context enables them all where the device has them; an application
    /// handing in its own device ([`crate::RawDevice`]) must have enabled
    /// them all to set this.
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
    /// What device-driven drawing needs: `vkCmdDrawIndexedIndirectCount`
    /// (Vulkan 1.2 `drawIndirectCount`), multi-draw indirect, a first
    /// instance in indirect commands (the passes carry the material index
    /// there), and sampled-image arrays indexed non-uniformly (the bindless
    /// material textures).
    pub indirect_draws: bool,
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
    /// Alignment of acceleration-structure build scratch addresses (0
    /// without ray queries).
    pub acceleration_scratch_alignment: u32,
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
            ("indirect draws", o.indirect_draws),
        ] {
            writeln!(f, "  {name:<22} {}", yes_no(on))?;
        }
        for alt in &self.alternatives {
            writeln!(f, "also found:    {alt}")?;
        }
        Ok(())
    }
}

pub(super) fn type_name(t: vk::PhysicalDeviceType) -> &'static str {
    match t {
        vk::PhysicalDeviceType::DISCRETE_GPU => "discrete GPU",
        vk::PhysicalDeviceType::INTEGRATED_GPU => "integrated GPU",
        vk::PhysicalDeviceType::VIRTUAL_GPU => "virtual GPU",
        vk::PhysicalDeviceType::CPU => "CPU",
        _ => "other",
    }
}

fn yes_no(on: bool) -> &'static str {
    if on {
        "yes"
    } else {
        "no"
    }
}
