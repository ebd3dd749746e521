//! Acceleration structures for ray queries (`VK_KHR_acceleration_structure`,
//! issue 21): bottom-level structures over triangle geometry, built once and
//! compacted, and top-level structures over instances of them, rebuilt in
//! place.
//!
//! A bottom-level build is resource creation: a one-shot submission (the
//! compaction needs the built size read back) that ends in a barrier making
//! the structure visible to every later command, so frames only read it. A
//! [`TopLevel`] is rebuilt by a frame's own pass: it only records the
//! build, and the frame graph derives its barriers from the accesses the
//! pass declares on the three buffers it exposes. All their memory (the
//! structures' storage, scratch and instance buffers) comes from
//! gpu-allocator like every other buffer.

use crate::error::{DeviceError, Result, VkResultExt};
use crate::gpu::{Garbage, Gpu, Shared};
use crate::resources::{Buffer, Memory};
use ash::vk;
use std::sync::Arc;

/// Usage flags of buffers that acceleration-structure builds read
/// (vertices, indices, instances).
pub const BUILD_INPUT_USAGE: vk::BufferUsageFlags = vk::BufferUsageFlags::from_raw(
    vk::BufferUsageFlags::ACCELERATION_STRUCTURE_BUILD_INPUT_READ_ONLY_KHR.as_raw()
        | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS.as_raw(),
);

/// A built acceleration structure and the buffer that stores it.
pub struct AccelerationStructure {
    shared: Arc<Shared>,
    raw: vk::AccelerationStructureKHR,
    address: u64,
    /// Kept alive while the structure lives; dropped after it.
    _storage: Buffer,
}

impl std::fmt::Debug for AccelerationStructure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AccelerationStructure")
            .field("address", &self.address)
            .finish()
    }
}

impl AccelerationStructure {
    /// The Vulkan handle, for descriptors.
    pub fn raw(&self) -> vk::AccelerationStructureKHR {
        self.raw
    }

    /// Its device address, which instances of a top-level structure name.
    pub fn device_address(&self) -> u64 {
        self.address
    }

    /// The buffer that stores it: what a frame graph tracks for its builds
    /// and reads.
    pub fn storage(&self) -> &Buffer {
        &self._storage
    }

    /// Creates an (unbuilt) structure of `ty` with `size` bytes of storage.
    fn new(gpu: &Gpu, name: &str, ty: vk::AccelerationStructureTypeKHR, size: u64) -> Result<Self> {
        let loader = loader(gpu, name)?;
        let storage = Buffer::new(
            gpu,
            &format!("{name}.storage"),
            size,
            vk::BufferUsageFlags::ACCELERATION_STRUCTURE_STORAGE_KHR
                | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS,
            Memory::GpuOnly,
        )?;
        let info = vk::AccelerationStructureCreateInfoKHR::default()
            .buffer(storage.raw())
            .size(size)
            .ty(ty);
        // SAFETY: ray queries are enabled (the loader exists), and `storage` is a live buffer of
        // at least `size` bytes with acceleration-structure storage usage, bound to memory.
        let raw = unsafe { loader.create_acceleration_structure(&info, None) }
            .vk("vkCreateAccelerationStructureKHR", name)?;
        gpu.shared.set_name(raw, name);
        let address_info =
            vk::AccelerationStructureDeviceAddressInfoKHR::default().acceleration_structure(raw);
        // SAFETY: `raw` was just created on this device.
        let address = unsafe { loader.get_acceleration_structure_device_address(&address_info) };
        Ok(Self {
            shared: gpu.shared.clone(),
            raw,
            address,
            _storage: storage,
        })
    }
}

impl Drop for AccelerationStructure {
    fn drop(&mut self) {
        // Queued before the storage buffer (dropped after this body), so it
        // is destroyed first.
        self.shared
            .defer_destroy(Garbage::AccelerationStructure(self.raw));
    }
}

/// The acceleration-structure entry points, or an error naming `what` when
/// ray queries are not enabled on the device.
fn loader<'a>(gpu: &'a Gpu, what: &str) -> Result<&'a ash::khr::acceleration_structure::Device> {
    gpu.shared
        .acceleration
        .as_ref()
        .ok_or_else(|| DeviceError::MissingFeature {
            feature: "ray query (VK_KHR_ray_query with acceleration structures)",
            on: format!("{} (needed by `{what}`)", gpu.info().name),
        })
}

/// Sizes the build `build` of one geometry of `count` primitives, creates
/// its destination structure (named `name`, of the build's type) and
/// scratch buffer, and points the build at them; returns both (the scratch
/// must live until the build has run).
fn prepare_build(
    gpu: &Gpu,
    name: &str,
    build: &mut vk::AccelerationStructureBuildGeometryInfoKHR<'_>,
    count: u32,
) -> Result<(AccelerationStructure, Buffer)> {
    let loader = loader(gpu, name)?;
    let counts = [count];
    let mut sizes = vk::AccelerationStructureBuildSizesInfoKHR::default();
    // SAFETY: ray queries are enabled; `build` describes one geometry and `counts` holds its
    // one primitive count; the call only reads them.
    unsafe {
        loader.get_acceleration_structure_build_sizes(
            vk::AccelerationStructureBuildTypeKHR::DEVICE,
            build,
            &counts,
            &mut sizes,
        )
    };
    let structure =
        AccelerationStructure::new(gpu, name, build.ty, sizes.acceleration_structure_size)?;
    let (scratch, scratch_address) = scratch(gpu, name, sizes.build_scratch_size)?;
    build.dst_acceleration_structure = structure.raw;
    build.scratch_data = vk::DeviceOrHostAddressKHR {
        device_address: scratch_address,
    };
    Ok((structure, scratch))
}

/// A scratch buffer of at least `size` bytes whose device address suits
/// the device's scratch alignment; returns it with that address.
fn scratch(gpu: &Gpu, name: &str, size: u64) -> Result<(Buffer, u64)> {
    let alignment = gpu.info().limits.acceleration_scratch_alignment.max(1) as u64;
    let buffer = Buffer::new(
        gpu,
        &format!("{name}.scratch"),
        size + alignment,
        vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS,
        Memory::GpuOnly,
    )?;
    let address = buffer.device_address().next_multiple_of(alignment);
    Ok((buffer, address))
}

/// Records a barrier after which what the builds wrote is visible to any
/// later command: shader reads (ray queries), builds and copies.
///
/// # Safety
/// `cmd` is a command buffer of this device in the recording state.
unsafe fn barrier_after_build(d: &ash::Device, cmd: vk::CommandBuffer, before_build: bool) {
    let barrier = if before_build {
        // Earlier writes (uploads of the inputs) before the builds read them.
        vk::MemoryBarrier2::default()
            .src_stage_mask(vk::PipelineStageFlags2::ALL_COMMANDS)
            .src_access_mask(vk::AccessFlags2::MEMORY_WRITE)
            .dst_stage_mask(vk::PipelineStageFlags2::ACCELERATION_STRUCTURE_BUILD_KHR)
            .dst_access_mask(
                vk::AccessFlags2::ACCELERATION_STRUCTURE_READ_KHR | vk::AccessFlags2::SHADER_READ,
            )
    } else {
        vk::MemoryBarrier2::default()
            .src_stage_mask(
                vk::PipelineStageFlags2::ACCELERATION_STRUCTURE_BUILD_KHR
                    | vk::PipelineStageFlags2::ACCELERATION_STRUCTURE_COPY_KHR,
            )
            .src_access_mask(vk::AccessFlags2::ACCELERATION_STRUCTURE_WRITE_KHR)
            .dst_stage_mask(vk::PipelineStageFlags2::ALL_COMMANDS)
            .dst_access_mask(
                vk::AccessFlags2::ACCELERATION_STRUCTURE_READ_KHR
                    | vk::AccessFlags2::ACCELERATION_STRUCTURE_WRITE_KHR,
            )
    };
    let barriers = [barrier];
    // SAFETY: the caller passes a recording command buffer of this device; `barriers` is a local
    // alive for the call.
    unsafe {
        d.cmd_pipeline_barrier2(
            cmd,
            &vk::DependencyInfo::default().memory_barriers(&barriers),
        )
    };
}

/// Triangles for a bottom-level structure: 32-bit float positions and
/// 32-bit indices in buffers made with [`BUILD_INPUT_USAGE`].
#[derive(Debug, Clone, Copy)]
pub struct TriangleGeometry<'a> {
    /// The positions (xyz, f32).
    pub vertices: &'a Buffer,
    /// Byte offset of the first vertex the indices count from.
    pub vertex_offset: u64,
    /// Bytes between vertices.
    pub vertex_stride: u64,
    /// Highest index used.
    pub max_vertex: u32,
    /// The indices (u32).
    pub indices: &'a Buffer,
    /// Byte offset of the first index (a multiple of 4).
    pub index_offset: u64,
    /// Number of triangles.
    pub triangle_count: u32,
    /// Whether every triangle blocks rays (else the traversal hands each
    /// candidate hit to the shader, which confirms it or not: alpha
    /// cut-outs).
    pub opaque: bool,
}

/// Builds a bottom-level structure over `geometry` (optimised for
/// tracing) and compacts it, with one-shot submissions.
pub fn build_bottom_level(
    gpu: &Gpu,
    name: &str,
    geometry: &TriangleGeometry<'_>,
) -> Result<AccelerationStructure> {
    let loader = loader(gpu, name)?;
    let triangles = vk::AccelerationStructureGeometryTrianglesDataKHR::default()
        .vertex_format(vk::Format::R32G32B32_SFLOAT)
        .vertex_data(vk::DeviceOrHostAddressConstKHR {
            device_address: geometry.vertices.device_address() + geometry.vertex_offset,
        })
        .vertex_stride(geometry.vertex_stride)
        .max_vertex(geometry.max_vertex)
        .index_type(vk::IndexType::UINT32)
        .index_data(vk::DeviceOrHostAddressConstKHR {
            device_address: geometry.indices.device_address() + geometry.index_offset,
        });
    let geometries = [vk::AccelerationStructureGeometryKHR::default()
        .geometry_type(vk::GeometryTypeKHR::TRIANGLES)
        .geometry(vk::AccelerationStructureGeometryDataKHR { triangles })
        .flags(if geometry.opaque {
            vk::GeometryFlagsKHR::OPAQUE
        } else {
            vk::GeometryFlagsKHR::NO_DUPLICATE_ANY_HIT_INVOCATION
        })];
    let mut build = vk::AccelerationStructureBuildGeometryInfoKHR::default()
        .ty(vk::AccelerationStructureTypeKHR::BOTTOM_LEVEL)
        .flags(
            vk::BuildAccelerationStructureFlagsKHR::PREFER_FAST_TRACE
                | vk::BuildAccelerationStructureFlagsKHR::ALLOW_COMPACTION,
        )
        .mode(vk::BuildAccelerationStructureModeKHR::BUILD)
        .geometries(&geometries);
    let (full, _scratch) = prepare_build(
        gpu,
        &format!("{name}.uncompacted"),
        &mut build,
        geometry.triangle_count,
    )?;
    let ranges = [vk::AccelerationStructureBuildRangeInfoKHR::default()
        .primitive_count(geometry.triangle_count)];
    let query_info = vk::QueryPoolCreateInfo::default()
        .query_type(vk::QueryType::ACCELERATION_STRUCTURE_COMPACTED_SIZE_KHR)
        .query_count(1);
    let d = gpu.device();
    // SAFETY: the device is alive; `query_info` is a valid one-query pool description.
    let pool = unsafe { d.create_query_pool(&query_info, None) }
        .vk("vkCreateQueryPool", format!("{name}.compacted-size"))?;
    let built = gpu.run_once(name, |d, cmd| {
        // SAFETY: `cmd` is recording (run_once); `build` names a live destination and scratch
        // buffer sized by the build-sizes query for these very counts, and input addresses of
        // live buffers with build-input usage; the query pool was just created with one query of
        // the compacted-size type, reset before it is written.
        unsafe {
            barrier_after_build(d, cmd, true);
            d.cmd_reset_query_pool(cmd, pool, 0, 1);
            loader.cmd_build_acceleration_structures(cmd, &[build], &[&ranges]);
            barrier_after_build(d, cmd, false);
            loader.cmd_write_acceleration_structures_properties(
                cmd,
                &[full.raw],
                vk::QueryType::ACCELERATION_STRUCTURE_COMPACTED_SIZE_KHR,
                pool,
                0,
            );
        }
    });
    let mut compacted_size = [0u64];
    let read = built.and_then(|()| {
        // SAFETY: the submission that wrote query 0 finished (run_once waits); the result is one
        // u64, the size of `compacted_size`.
        unsafe {
            d.get_query_pool_results(
                pool,
                0,
                &mut compacted_size,
                vk::QueryResultFlags::TYPE_64 | vk::QueryResultFlags::WAIT,
            )
        }
        .vk("vkGetQueryPoolResults", format!("{name}.compacted-size"))
    });
    gpu.shared.defer_destroy(Garbage::QueryPool(pool));
    read?;
    let compact = AccelerationStructure::new(
        gpu,
        name,
        vk::AccelerationStructureTypeKHR::BOTTOM_LEVEL,
        compacted_size[0].max(1),
    )?;
    let copy = vk::CopyAccelerationStructureInfoKHR::default()
        .src(full.raw)
        .dst(compact.raw)
        .mode(vk::CopyAccelerationStructureModeKHR::COMPACT);
    gpu.run_once(&format!("{name}.compact"), |d, cmd| {
        // SAFETY: `cmd` is recording; `full` was built (and made visible) by the finished
        // submission above with ALLOW_COMPACTION, and `compact` has the compacted size it
        // reported.
        unsafe {
            loader.cmd_copy_acceleration_structure(cmd, &copy);
            barrier_after_build(d, cmd, false);
        }
    })?;
    Ok(compact)
}

/// One instance of a bottom-level structure in a top-level one.
#[derive(Debug, Clone, Copy)]
pub struct Instance {
    /// Object-to-world transform, the top three rows of a row-major 4×4
    /// matrix.
    pub transform: [[f32; 4]; 3],
    /// What shaders read as the instance's custom index (24 bits).
    pub custom_index: u32,
    /// The bottom-level structure's device address.
    pub structure: u64,
}

/// Bytes of one `VkAccelerationStructureInstanceKHR`.
const INSTANCE_BYTES: usize = 64;

impl Instance {
    /// The instance as the device reads it: visible to every ray (mask
    /// 0xff), both faces, no hit shaders.
    fn bytes(&self) -> [u8; INSTANCE_BYTES] {
        let mut out = [0u8; INSTANCE_BYTES];
        for (i, v) in self.transform.iter().flatten().enumerate() {
            out[i * 4..i * 4 + 4].copy_from_slice(&v.to_le_bytes());
        }
        let index_and_mask = (self.custom_index & 0x00ff_ffff) | (0xff << 24);
        let flags = vk::GeometryInstanceFlagsKHR::TRIANGLE_FACING_CULL_DISABLE.as_raw();
        out[48..52].copy_from_slice(&index_and_mask.to_le_bytes());
        out[52..56].copy_from_slice(&(flags << 24).to_le_bytes());
        out[56..64].copy_from_slice(&self.structure.to_le_bytes());
        out
    }
}

/// The geometry of a top-level build over the instances at `address`.
fn instance_geometry(address: u64) -> vk::AccelerationStructureGeometryKHR<'static> {
    let data = vk::AccelerationStructureGeometryInstancesDataKHR::default().data(
        vk::DeviceOrHostAddressConstKHR {
            device_address: address,
        },
    );
    vk::AccelerationStructureGeometryKHR::default()
        .geometry_type(vk::GeometryTypeKHR::INSTANCES)
        .geometry(vk::AccelerationStructureGeometryDataKHR { instances: data })
}

/// A top-level structure for up to a fixed number of instances, with its
/// scratch and host-visible instance buffers, rebuilt in place by
/// [`TopLevel::record_build`] inside a frame. Until its first build it
/// holds nothing; with no instances every ray misses.
pub struct TopLevel {
    name: String,
    structure: AccelerationStructure,
    scratch: Buffer,
    scratch_address: u64,
    instances: Buffer,
    capacity: u32,
    count: u32,
}

impl std::fmt::Debug for TopLevel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TopLevel")
            .field("capacity", &self.capacity)
            .field("count", &self.count)
            .finish()
    }
}

impl TopLevel {
    /// Creates an unbuilt structure sized for `capacity` instances.
    pub fn new(gpu: &Gpu, name: &str, capacity: u32) -> Result<Self> {
        // Buffers cannot be empty.
        let instances = Buffer::new(
            gpu,
            &format!("{name}.instances"),
            (capacity.max(1) as usize * INSTANCE_BYTES) as u64,
            BUILD_INPUT_USAGE,
            Memory::CpuToGpu,
        )?;
        let geometries = [instance_geometry(instances.device_address())];
        let mut build = Self::build_info(&geometries);
        let (structure, scratch) = prepare_build(gpu, name, &mut build, capacity)?;
        // SAFETY: `prepare_build` wrote the device address variant of the union.
        let scratch_address = unsafe { build.scratch_data.device_address };
        Ok(Self {
            name: name.to_owned(),
            structure,
            scratch,
            scratch_address,
            instances,
            capacity,
            count: 0,
        })
    }

    fn build_info<'a>(
        geometries: &'a [vk::AccelerationStructureGeometryKHR<'a>],
    ) -> vk::AccelerationStructureBuildGeometryInfoKHR<'a> {
        vk::AccelerationStructureBuildGeometryInfoKHR::default()
            .ty(vk::AccelerationStructureTypeKHR::TOP_LEVEL)
            .flags(vk::BuildAccelerationStructureFlagsKHR::PREFER_FAST_TRACE)
            .mode(vk::BuildAccelerationStructureModeKHR::BUILD)
            .geometries(geometries)
    }

    /// Writes the instances the next build reads (from the host: no build
    /// that reads this buffer may be in flight). Fails where there are more
    /// than the structure was made for.
    pub fn write_instances(&mut self, instances: &[Instance]) -> Result<()> {
        if instances.len() > self.capacity as usize {
            return Err(DeviceError::InvalidDescription {
                name: self.name.clone(),
                reason: format!(
                    "{} instances for a top-level structure made for {}",
                    instances.len(),
                    self.capacity
                ),
            });
        }
        let bytes: Vec<u8> = instances.iter().flat_map(|i| i.bytes()).collect();
        self.instances.write(0, &bytes)?;
        self.count = instances.len() as u32;
        Ok(())
    }

    /// Records the build over the instances last written.
    ///
    /// # Safety
    /// `cmd` is a recording command buffer of this device, and barriers
    /// recorded before make the instance buffer readable
    /// (`AccelerationStructureBuildInput`), and the storage and scratch
    /// buffers writable (after every earlier read and build), by the build
    /// stage; every instance names a live, built bottom-level structure.
    pub unsafe fn record_build(&self, cmd: vk::CommandBuffer) -> Result<()> {
        let loader = self.structure.shared.acceleration.as_ref().ok_or_else(|| {
            DeviceError::MissingFeature {
                feature: "ray query (VK_KHR_ray_query with acceleration structures)",
                on: format!("this device (needed by `{}`)", self.name),
            }
        })?;
        let geometries = [instance_geometry(self.instances.device_address())];
        let mut build = Self::build_info(&geometries);
        build.dst_acceleration_structure = self.structure.raw;
        build.scratch_data = vk::DeviceOrHostAddressKHR {
            device_address: self.scratch_address,
        };
        let ranges =
            [vk::AccelerationStructureBuildRangeInfoKHR::default().primitive_count(self.count)];
        // SAFETY: the caller's contract: `cmd` records, and the barriers are in place; the
        // destination and scratch were sized by the build-sizes query for `capacity` >= `count`
        // instances of this very geometry.
        unsafe { loader.cmd_build_acceleration_structures(cmd, &[build], &[&ranges]) };
        Ok(())
    }

    /// The Vulkan handle, for descriptors.
    pub fn raw(&self) -> vk::AccelerationStructureKHR {
        self.structure.raw
    }

    /// The structure's storage, which builds write and ray queries read.
    pub fn storage(&self) -> &Buffer {
        self.structure.storage()
    }

    /// The scratch memory builds use.
    pub fn scratch(&self) -> &Buffer {
        &self.scratch
    }

    /// The host-written instances builds read.
    pub fn instances(&self) -> &Buffer {
        &self.instances
    }
}
