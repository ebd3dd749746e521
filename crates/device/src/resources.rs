//! Named RAII GPU resources. Memory comes only from gpu-allocator; dropping a
//! resource defers its destruction until the GPU has finished the work that
//! was submitted before the drop.

use crate::error::{BindProblem, DeviceError, Result, VkResultExt};
use crate::gpu::{Garbage, Gpu, Shared};
use ash::vk;
use gpu_allocator::vulkan::{Allocation, AllocationCreateDesc, AllocationScheme};
use gpu_allocator::MemoryLocation;
use std::sync::{Arc, Mutex, MutexGuard};

/// Where a resource's memory lives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Memory {
    /// Device-local memory, written by transfers or shaders.
    GpuOnly,
    /// Host-visible memory the CPU writes (staging, per-frame uniforms).
    CpuToGpu,
    /// Host-visible memory the CPU reads (readback).
    GpuToCpu,
}

impl Memory {
    fn location(self) -> MemoryLocation {
        match self {
            Memory::GpuOnly => MemoryLocation::GpuOnly,
            Memory::CpuToGpu => MemoryLocation::CpuToGpu,
            Memory::GpuToCpu => MemoryLocation::GpuToCpu,
        }
    }
}

pub(crate) fn allocate(
    shared: &Shared,
    name: &str,
    requirements: vk::MemoryRequirements,
    memory: Memory,
    linear: bool,
) -> Result<Allocation> {
    let mut guard = shared.allocator();
    let allocator = guard
        .as_mut()
        .ok_or_else(|| DeviceError::InvalidDescription {
            name: name.to_string(),
            reason: "the device is shutting down".into(),
        })?;
    allocator
        .allocate(&AllocationCreateDesc {
            name,
            requirements,
            location: memory.location(),
            linear,
            allocation_scheme: AllocationScheme::GpuAllocatorManaged,
        })
        .map_err(|source| DeviceError::Allocation {
            name: name.to_string(),
            bytes: requirements.size,
            source,
        })
}

/// A buffer with its memory.
pub struct Buffer {
    shared: Arc<Shared>,
    raw: vk::Buffer,
    allocation: Option<Allocation>,
    /// What the buffer needs of the memory it is bound to.
    requirements: vk::MemoryRequirements,
    /// The block an unbound buffer was bound into, kept alive while the
    /// buffer lives so its memory is never freed under it.
    block: Mutex<Option<Arc<BlockMemory>>>,
    size: u64,
    name: String,
}

impl std::fmt::Debug for Buffer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Buffer")
            .field("name", &self.name)
            .field("size", &self.size)
            .finish()
    }
}

impl Buffer {
    /// Creates a buffer of `size` bytes with the given usage and memory.
    pub fn new(
        gpu: &Gpu,
        name: &str,
        size: u64,
        usage: vk::BufferUsageFlags,
        memory: Memory,
    ) -> Result<Self> {
        if size == 0 {
            return Err(DeviceError::InvalidDescription {
                name: name.into(),
                reason: "buffer size is 0".into(),
            });
        }
        let shared = &gpu.shared;
        let d = &shared.device;
        let info = vk::BufferCreateInfo::default()
            .size(size)
            .usage(usage)
            .sharing_mode(vk::SharingMode::EXCLUSIVE);
        // SAFETY: the device is alive while `gpu` is; `info` describes a non-empty exclusive
        // buffer (size checked above).
        let raw = unsafe { d.create_buffer(&info, None) }.vk("vkCreateBuffer", name)?;
        // SAFETY: `raw` was just created on this device.
        let requirements = unsafe { d.get_buffer_memory_requirements(raw) };
        let allocation = match allocate(shared, name, requirements, memory, true) {
            Ok(a) => a,
            Err(e) => {
                // SAFETY: `raw` was just created, has no memory and was never used.
                unsafe { d.destroy_buffer(raw, None) };
                return Err(e);
            }
        };
        if let Err(e) =
            // SAFETY: `allocation` was made for `requirements` of this very buffer, so its memory
            // type, offset alignment and size suit it, and the buffer has no memory yet; the
            // allocation is kept with the buffer and freed only after it (see `Drop`).
            unsafe { d.bind_buffer_memory(raw, allocation.memory(), allocation.offset()) }
        {
            shared.defer_destroy(Garbage::Buffer(raw, Some(allocation)));
            return Err(e).vk("vkBindBufferMemory", name);
        }
        shared.set_name(raw, name);
        Ok(Self {
            shared: shared.clone(),
            raw,
            allocation: Some(allocation),
            requirements,
            block: Mutex::new(None),
            size,
            name: name.to_string(),
        })
    }

    /// Creates a buffer without memory, for binding into a shared block with
    /// [`Buffer::bind`] (transient aliasing).
    pub fn unbound(gpu: &Gpu, name: &str, size: u64, usage: vk::BufferUsageFlags) -> Result<Self> {
        if size == 0 {
            return Err(DeviceError::InvalidDescription {
                name: name.into(),
                reason: "buffer size is 0".into(),
            });
        }
        let shared = &gpu.shared;
        let info = vk::BufferCreateInfo::default()
            .size(size)
            .usage(usage)
            .sharing_mode(vk::SharingMode::EXCLUSIVE);
        // SAFETY: the device is alive while `gpu` is; `info` describes a non-empty exclusive
        // buffer (size checked above).
        let raw = unsafe { shared.device.create_buffer(&info, None) }.vk("vkCreateBuffer", name)?;
        // SAFETY: `raw` was just created on this device.
        let requirements = unsafe { shared.device.get_buffer_memory_requirements(raw) };
        shared.set_name(raw, name);
        Ok(Self {
            shared: shared.clone(),
            raw,
            allocation: None,
            requirements,
            block: Mutex::new(None),
            size,
            name: name.to_string(),
        })
    }

    /// Binds an unbound buffer into `block` at `offset`. Refuses, with
    /// [`DeviceError::Bind`], a buffer that already has memory, an offset
    /// that breaks the buffer's alignment, a range past the block's end and
    /// a block whose memory type the buffer may not accept. The block's
    /// memory then lives at least as long as the buffer.
    pub fn bind(&self, block: &MemoryBlock, offset: u64) -> Result<()> {
        let mut slot = lock(&self.block);
        let already = self.allocation.is_some() || slot.is_some();
        let (memory, at) = block.place(&self.name, &self.requirements, already, offset)?;
        // SAFETY: `place` checked what vkBindBufferMemory requires: the
        // buffer has no memory yet, `at` (the allocation's offset plus ours)
        // is aligned and leaves the buffer's size inside the block, and the
        // block's memory type suits it. The buffer is alive (we own it) and
        // the allocation is not freed while the buffer lives: the buffer
        // keeps the block's memory alive from here on (`slot`).
        unsafe {
            let raw_memory = memory.memory();
            self.shared
                .device
                .bind_buffer_memory(self.raw, raw_memory, at)
        }
        .vk("vkBindBufferMemory", self.name.clone())?;
        *slot = Some(block.inner.clone());
        Ok(())
    }

    /// The Vulkan handle.
    pub fn raw(&self) -> vk::Buffer {
        self.raw
    }

    /// Size in bytes.
    pub fn size(&self) -> u64 {
        self.size
    }

    /// Its device address. The buffer must have been made with
    /// `SHADER_DEVICE_ADDRESS` usage on a device with buffer device
    /// addresses enabled (where ray queries are on).
    pub fn device_address(&self) -> u64 {
        let info = vk::BufferDeviceAddressInfo::default().buffer(self.raw);
        // SAFETY: `raw` is a live buffer of this device, bound to memory; the usage and feature
        // are the caller's contract (stated above).
        unsafe { self.shared.device.get_buffer_device_address(&info) }
    }

    /// Debug name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The mapped bytes, for host-visible buffers.
    pub fn mapped(&self) -> Option<&[u8]> {
        self.allocation
            .as_ref()?
            .mapped_slice()
            .map(|s| &s[..self.size as usize])
    }

    /// The mapped bytes for writing, for host-visible buffers.
    pub fn mapped_mut(&mut self) -> Option<&mut [u8]> {
        let size = self.size as usize;
        self.allocation
            .as_mut()?
            .mapped_slice_mut()
            .map(|s| &mut s[..size])
    }

    /// Copies `data` into a host-visible buffer at `offset`.
    pub fn write(&mut self, offset: u64, data: &[u8]) -> Result<()> {
        let name = self.name.clone();
        let size = self.size;
        let end = offset.checked_add(data.len() as u64).filter(|&e| e <= size);
        let Some(end) = end else {
            return Err(DeviceError::SizeMismatch {
                name,
                expected: size,
                actual: offset + data.len() as u64,
            });
        };
        let mapped = self
            .mapped_mut()
            .ok_or_else(|| DeviceError::InvalidDescription {
                name: name.clone(),
                reason: "buffer is not host-visible".into(),
            })?;
        mapped[offset as usize..end as usize].copy_from_slice(data);
        Ok(())
    }
}

impl Drop for Buffer {
    fn drop(&mut self) {
        self.shared
            .defer_destroy(Garbage::Buffer(self.raw, self.allocation.take()));
    }
}

/// What an image is: everything but its usage and memory.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ImageInfo {
    /// Texel format.
    pub format: vk::Format,
    /// Width and height.
    pub extent: vk::Extent2D,
    /// Mip levels (1 for none).
    pub mip_levels: u32,
    /// Array layers (6 per cube).
    pub array_layers: u32,
    /// Usage flags the image was created with.
    pub usage: vk::ImageUsageFlags,
    /// Creation flags, e.g. `CUBE_COMPATIBLE`.
    pub flags: vk::ImageCreateFlags,
}

impl ImageInfo {
    /// A single-mip, single-layer 2D image.
    pub fn d2(format: vk::Format, width: u32, height: u32, usage: vk::ImageUsageFlags) -> Self {
        Self {
            format,
            extent: vk::Extent2D { width, height },
            mip_levels: 1,
            array_layers: 1,
            usage,
            flags: vk::ImageCreateFlags::empty(),
        }
    }

    /// The aspect of the whole format (depth, depth+stencil or colour).
    pub fn aspect(&self) -> vk::ImageAspectFlags {
        format_aspect(self.format)
    }

    /// The whole image as a subresource range.
    pub fn full_range(&self) -> vk::ImageSubresourceRange {
        vk::ImageSubresourceRange {
            aspect_mask: self.aspect(),
            base_mip_level: 0,
            level_count: self.mip_levels,
            base_array_layer: 0,
            layer_count: self.array_layers,
        }
    }
}

/// The aspect flags of a format: depth and/or stencil, or colour.
pub fn format_aspect(format: vk::Format) -> vk::ImageAspectFlags {
    match format {
        vk::Format::D16_UNORM | vk::Format::D32_SFLOAT | vk::Format::X8_D24_UNORM_PACK32 => {
            vk::ImageAspectFlags::DEPTH
        }
        vk::Format::D16_UNORM_S8_UINT
        | vk::Format::D24_UNORM_S8_UINT
        | vk::Format::D32_SFLOAT_S8_UINT => {
            vk::ImageAspectFlags::DEPTH | vk::ImageAspectFlags::STENCIL
        }
        vk::Format::S8_UINT => vk::ImageAspectFlags::STENCIL,
        _ => vk::ImageAspectFlags::COLOR,
    }
}

/// Bytes per texel of the uncompressed formats the renderer reads back.
pub fn format_texel_size(format: vk::Format) -> Option<u32> {
    Some(match format {
        vk::Format::R8_UNORM => 1,
        vk::Format::R8G8_UNORM | vk::Format::R16_SFLOAT | vk::Format::D16_UNORM => 2,
        vk::Format::R8G8B8A8_UNORM
        | vk::Format::R8G8B8A8_SRGB
        | vk::Format::B8G8R8A8_UNORM
        | vk::Format::B8G8R8A8_SRGB
        | vk::Format::A2B10G10R10_UNORM_PACK32
        | vk::Format::R16G16_SFLOAT
        | vk::Format::R32_SFLOAT
        | vk::Format::R32_UINT
        | vk::Format::D32_SFLOAT
        | vk::Format::B10G11R11_UFLOAT_PACK32 => 4,
        vk::Format::R16G16B16A16_SFLOAT | vk::Format::R32G32_SFLOAT => 8,
        vk::Format::R32G32B32A32_SFLOAT => 16,
        _ => return None,
    })
}

/// An image with its memory (or an image owned by someone else, imported).
pub struct Image {
    shared: Arc<Shared>,
    raw: vk::Image,
    allocation: Option<Allocation>,
    /// What the image needs of the memory it is bound to (zero for imports).
    requirements: vk::MemoryRequirements,
    /// The block an unbound image was bound into, kept alive with the image.
    block: Mutex<Option<Arc<BlockMemory>>>,
    owned: bool,
    info: ImageInfo,
    name: String,
}

impl std::fmt::Debug for Image {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Image")
            .field("name", &self.name)
            .field("info", &self.info)
            .finish()
    }
}

/// The `VkImageCreateInfo` the resources of this crate use for `info`.
pub fn image_create_info(info: &ImageInfo) -> vk::ImageCreateInfo<'static> {
    vk::ImageCreateInfo::default()
        .image_type(vk::ImageType::TYPE_2D)
        .format(info.format)
        .extent(vk::Extent3D {
            width: info.extent.width,
            height: info.extent.height,
            depth: 1,
        })
        .mip_levels(info.mip_levels)
        .array_layers(info.array_layers)
        .samples(vk::SampleCountFlags::TYPE_1)
        .tiling(vk::ImageTiling::OPTIMAL)
        .usage(info.usage)
        .flags(info.flags)
        .sharing_mode(vk::SharingMode::EXCLUSIVE)
        .initial_layout(vk::ImageLayout::UNDEFINED)
}

impl Image {
    /// Checks a description against the device's limits.
    pub fn validate(gpu: &Gpu, name: &str, info: &ImageInfo) -> Result<()> {
        let limits = &gpu.info().limits;
        let bad = |reason: String| {
            Err(DeviceError::InvalidDescription {
                name: name.into(),
                reason,
            })
        };
        let max = limits.max_image_dimension_2d;
        if info.extent.width == 0 || info.extent.height == 0 {
            return bad(format!(
                "extent {}x{} is empty",
                info.extent.width, info.extent.height
            ));
        }
        if info.extent.width > max || info.extent.height > max {
            return bad(format!(
                "extent {}x{} exceeds the device limit {max}",
                info.extent.width, info.extent.height
            ));
        }
        let max_mips = 32 - info.extent.width.max(info.extent.height).leading_zeros();
        if info.mip_levels == 0 || info.mip_levels > max_mips {
            return bad(format!(
                "{} mip levels (1..={max_mips} allowed)",
                info.mip_levels
            ));
        }
        if info.array_layers == 0 || info.array_layers > limits.max_image_array_layers {
            return bad(format!(
                "{} array layers (1..={} allowed)",
                info.array_layers, limits.max_image_array_layers
            ));
        }
        if info.usage.is_empty() {
            return bad("no usage flags".into());
        }
        // SAFETY: the instance and physical device are `gpu`'s own, alive while it is; the call
        // only queries.
        let props = unsafe {
            gpu.instance().get_physical_device_image_format_properties(
                gpu.physical_device(),
                info.format,
                vk::ImageType::TYPE_2D,
                vk::ImageTiling::OPTIMAL,
                info.usage,
                info.flags,
            )
        };
        if props.is_err() {
            return bad(format!(
                "format {:?} does not support usage {:?}",
                info.format, info.usage
            ));
        }
        Ok(())
    }

    /// Creates an image in device-local memory.
    pub fn new(gpu: &Gpu, name: &str, info: ImageInfo) -> Result<Self> {
        Self::validate(gpu, name, &info)?;
        let shared = &gpu.shared;
        let d = &shared.device;
        let raw =
            // SAFETY: `validate` checked the description against the device's limits and format
            // support, so the create info is valid; the device is alive while `gpu` is.
            unsafe { d.create_image(&image_create_info(&info), None) }.vk("vkCreateImage", name)?;
        // SAFETY: `raw` was just created on this device.
        let requirements = unsafe { d.get_image_memory_requirements(raw) };
        let allocation = match allocate(shared, name, requirements, Memory::GpuOnly, false) {
            Ok(a) => a,
            Err(e) => {
                // SAFETY: `raw` was just created, has no memory and was never used.
                unsafe { d.destroy_image(raw, None) };
                return Err(e);
            }
        };
        if let Err(e) =
            // SAFETY: `allocation` was made for `requirements` of this very image, so its memory
            // type, offset alignment and size suit it, and the image has no memory yet; the
            // allocation is kept with the image and freed only after it (see `Drop`).
            unsafe { d.bind_image_memory(raw, allocation.memory(), allocation.offset()) }
        {
            shared.defer_destroy(Garbage::Image(raw, Some(allocation)));
            return Err(e).vk("vkBindImageMemory", name);
        }
        shared.set_name(raw, name);
        Ok(Self {
            shared: shared.clone(),
            raw,
            allocation: Some(allocation),
            requirements,
            block: Mutex::new(None),
            owned: true,
            info,
            name: name.into(),
        })
    }

    /// Creates an image without memory, for binding into an aliased block
    /// with [`Image::bind`]. Returns the memory requirements too.
    pub fn unbound(
        gpu: &Gpu,
        name: &str,
        info: ImageInfo,
    ) -> Result<(Self, vk::MemoryRequirements)> {
        Self::validate(gpu, name, &info)?;
        let shared = &gpu.shared;
        // SAFETY: `validate` checked the description against the device's limits and format
        // support, so the create info is valid; the device is alive while `gpu` is.
        let raw = unsafe { shared.device.create_image(&image_create_info(&info), None) }
            .vk("vkCreateImage", name)?;
        // SAFETY: `raw` was just created on this device.
        let requirements = unsafe { shared.device.get_image_memory_requirements(raw) };
        shared.set_name(raw, name);
        Ok((
            Self {
                shared: shared.clone(),
                raw,
                allocation: None,
                requirements,
                block: Mutex::new(None),
                owned: true,
                info,
                name: name.into(),
            },
            requirements,
        ))
    }

    /// Binds an unbound image into `block` at `offset` (memory aliasing).
    /// Refuses, with [`DeviceError::Bind`], an image that already has memory
    /// (its own or, for an import, its owner's), an offset that breaks the
    /// image's alignment, a range past the block's end and a block whose
    /// memory type the image may not accept. The block's memory then lives
    /// at least as long as the image.
    pub fn bind(&self, block: &MemoryBlock, offset: u64) -> Result<()> {
        let mut slot = lock(&self.block);
        let already = self.allocation.is_some() || !self.owned || slot.is_some();
        let (memory, at) = block.place(&self.name, &self.requirements, already, offset)?;
        // SAFETY: `place` checked what vkBindImageMemory requires: the image
        // is ours and has no memory yet, `at` (the allocation's offset plus
        // ours) is aligned and leaves the image's size inside the block, and
        // the block's memory type suits it. The image is alive (we own it)
        // and the allocation is not freed while the image lives: the image
        // keeps the block's memory alive from here on (`slot`).
        unsafe {
            let raw_memory = memory.memory();
            self.shared
                .device
                .bind_image_memory(self.raw, raw_memory, at)
        }
        .vk("vkBindImageMemory", self.name.clone())?;
        *slot = Some(block.inner.clone());
        Ok(())
    }

    /// Wraps an image owned by the application (not destroyed on drop).
    pub fn import(gpu: &Gpu, name: &str, raw: vk::Image, info: ImageInfo) -> Self {
        Self {
            shared: gpu.shared.clone(),
            raw,
            allocation: None,
            requirements: vk::MemoryRequirements::default(),
            block: Mutex::new(None),
            owned: false,
            info,
            name: name.into(),
        }
    }

    /// The Vulkan handle.
    pub fn raw(&self) -> vk::Image {
        self.raw
    }

    /// The image's description.
    pub fn info(&self) -> &ImageInfo {
        &self.info
    }

    /// Debug name.
    pub fn name(&self) -> &str {
        &self.name
    }
}

impl Drop for Image {
    fn drop(&mut self) {
        if self.owned {
            self.shared
                .defer_destroy(Garbage::Image(self.raw, self.allocation.take()));
        }
    }
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// A block of device memory that transient resources are bound into at offsets.
/// Resources bound into it share its memory, which is freed (after the GPU
/// is done) when the block and every resource bound into it are dropped.
pub struct MemoryBlock {
    inner: Arc<BlockMemory>,
}

/// The memory of a [`MemoryBlock`], shared with the resources bound into it.
struct BlockMemory {
    shared: Arc<Shared>,
    allocation: Option<Allocation>,
    size: u64,
    type_bits: u32,
    name: String,
}

impl MemoryBlock {
    /// Allocates `size` bytes of device-local memory from memory types `type_bits`.
    pub fn new(gpu: &Gpu, name: &str, size: u64, alignment: u64, type_bits: u32) -> Result<Self> {
        let requirements = vk::MemoryRequirements {
            size,
            alignment,
            memory_type_bits: type_bits,
        };
        let allocation = allocate(&gpu.shared, name, requirements, Memory::GpuOnly, false)?;
        Ok(Self {
            inner: Arc::new(BlockMemory {
                shared: gpu.shared.clone(),
                allocation: Some(allocation),
                size,
                type_bits,
                name: name.into(),
            }),
        })
    }

    /// Size in bytes.
    pub fn size(&self) -> u64 {
        self.inner.size
    }

    /// The memory and the offset in it at which a resource named `name` with
    /// `requirements` may be bound at `offset` of this block.
    fn place(
        &self,
        name: &str,
        requirements: &vk::MemoryRequirements,
        already_bound: bool,
        offset: u64,
    ) -> Result<(&Allocation, u64)> {
        let b = &self.inner;
        let refuse = |problem| DeviceError::Bind {
            name: name.into(),
            block: b.name.clone(),
            problem,
        };
        let memory = b.allocation.as_ref();
        let base = memory.map(|m| m.offset());
        let at = check_bind(
            requirements,
            already_bound,
            base,
            b.size,
            b.type_bits,
            offset,
        )
        .map_err(refuse)?;
        Ok((
            memory.ok_or_else(|| refuse(BindProblem::BlockReleased))?,
            at,
        ))
    }
}

impl Drop for BlockMemory {
    fn drop(&mut self) {
        if let Some(a) = self.allocation.take() {
            self.shared.defer_destroy(Garbage::Memory(a));
        }
    }
}

/// Checks a binding against the rules of `vkBind*Memory`: a resource with
/// `requirements`, not yet bound, goes at `offset` of a block of `block_size`
/// bytes that starts at byte `block_base` of its device memory (`None`: the
/// block was released) and was allocated from memory types `block_types`.
/// Returns the offset inside the device memory.
fn check_bind(
    requirements: &vk::MemoryRequirements,
    already_bound: bool,
    block_base: Option<u64>,
    block_size: u64,
    block_types: u32,
    offset: u64,
) -> std::result::Result<u64, BindProblem> {
    if already_bound {
        return Err(BindProblem::AlreadyBound);
    }
    let base = block_base.ok_or(BindProblem::BlockReleased)?;
    let size = requirements.size;
    if offset.checked_add(size).is_none_or(|end| end > block_size) {
        return Err(BindProblem::OutOfRange {
            offset,
            size,
            block_size,
        });
    }
    // `offset + size` fits in the block, so this sum fits in the memory.
    let absolute = base + offset;
    let alignment = requirements.alignment.max(1);
    if !absolute.is_multiple_of(alignment) {
        return Err(BindProblem::Misaligned {
            offset,
            absolute,
            alignment,
        });
    }
    // The allocator picked one type among `block_types`: only a resource
    // that accepts all of them is sure to accept that one.
    if block_types & !requirements.memory_type_bits != 0 {
        return Err(BindProblem::MemoryType {
            block_types,
            resource_types: requirements.memory_type_bits,
        });
    }
    Ok(absolute)
}

/// A view of an image's subresource range.
pub struct ImageView {
    shared: Arc<Shared>,
    raw: vk::ImageView,
}

impl std::fmt::Debug for ImageView {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ImageView").field("raw", &self.raw).finish()
    }
}

impl ImageView {
    /// A view of `range` of `image`; the view type follows from the layer count
    /// unless `view_type` is given (e.g. `CUBE`). `image` must be a live image
    /// of this device described by `info`, and `range` inside it.
    pub fn new(
        gpu: &Gpu,
        image: vk::Image,
        info: &ImageInfo,
        range: vk::ImageSubresourceRange,
        view_type: Option<vk::ImageViewType>,
        name: &str,
    ) -> Result<Self> {
        let view_type = view_type.unwrap_or(if range.layer_count > 1 {
            vk::ImageViewType::TYPE_2D_ARRAY
        } else {
            vk::ImageViewType::TYPE_2D
        });
        let create = vk::ImageViewCreateInfo::default()
            .image(image)
            .view_type(view_type)
            .format(info.format)
            .subresource_range(range);
        // SAFETY: the caller passes a live image of this device described by `info` (the contract
        // of `ImageView::new`: `of` passes an `Image` it borrows, the executor its own transients
        // and imports) and a `range` inside it; the create info borrows only locals.
        let raw = unsafe { gpu.device().create_image_view(&create, None) }
            .vk("vkCreateImageView", name)?;
        gpu.set_name(raw, name);
        Ok(Self {
            shared: gpu.shared.clone(),
            raw,
        })
    }

    /// A view of the whole image.
    pub fn of(gpu: &Gpu, image: &Image) -> Result<Self> {
        Self::new(
            gpu,
            image.raw(),
            image.info(),
            image.info().full_range(),
            None,
            &format!("{}.view", image.name()),
        )
    }

    /// The Vulkan handle.
    pub fn raw(&self) -> vk::ImageView {
        self.raw
    }
}

impl Drop for ImageView {
    fn drop(&mut self) {
        self.shared.defer_destroy(Garbage::ImageView(self.raw));
    }
}

/// A sampler.
pub struct Sampler {
    shared: Arc<Shared>,
    raw: vk::Sampler,
}

impl std::fmt::Debug for Sampler {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Sampler").field("raw", &self.raw).finish()
    }
}

impl Sampler {
    /// Creates a sampler from a full description.
    pub fn new(gpu: &Gpu, name: &str, info: &vk::SamplerCreateInfo<'_>) -> Result<Self> {
        // SAFETY: the device is alive while `gpu` is; `info` is a borrowed create info, so every
        // pointer in it (a `push_next` chain) is alive for the call.
        let raw = unsafe { gpu.device().create_sampler(info, None) }.vk("vkCreateSampler", name)?;
        gpu.set_name(raw, name);
        Ok(Self {
            shared: gpu.shared.clone(),
            raw,
        })
    }

    /// Clamped sampling with `filter` (nearest or linear), no mips.
    pub fn clamped(gpu: &Gpu, name: &str, filter: vk::Filter) -> Result<Self> {
        let info = vk::SamplerCreateInfo::default()
            .mag_filter(filter)
            .min_filter(filter)
            .mipmap_mode(vk::SamplerMipmapMode::NEAREST)
            .address_mode_u(vk::SamplerAddressMode::CLAMP_TO_EDGE)
            .address_mode_v(vk::SamplerAddressMode::CLAMP_TO_EDGE)
            .address_mode_w(vk::SamplerAddressMode::CLAMP_TO_EDGE)
            .max_lod(0.0);
        Self::new(gpu, name, &info)
    }

    /// A depth-comparison sampler (`LESS_OR_EQUAL`); with `LINEAR` filtering
    /// the hardware returns 2x2 percentage-closer filtering.
    pub fn comparison(gpu: &Gpu, name: &str, filter: vk::Filter) -> Result<Self> {
        let info = vk::SamplerCreateInfo::default()
            .mag_filter(filter)
            .min_filter(filter)
            .mipmap_mode(vk::SamplerMipmapMode::NEAREST)
            .address_mode_u(vk::SamplerAddressMode::CLAMP_TO_EDGE)
            .address_mode_v(vk::SamplerAddressMode::CLAMP_TO_EDGE)
            .address_mode_w(vk::SamplerAddressMode::CLAMP_TO_EDGE)
            .compare_enable(true)
            .compare_op(vk::CompareOp::LESS_OR_EQUAL)
            .max_lod(0.0);
        Self::new(gpu, name, &info)
    }

    /// The Vulkan handle.
    pub fn raw(&self) -> vk::Sampler {
        self.raw
    }
}

impl Drop for Sampler {
    fn drop(&mut self) {
        self.shared.defer_destroy(Garbage::Sampler(self.raw));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 4 KiB that must sit on 256-byte boundaries, in memory types 0 or 1.
    const REQ: vk::MemoryRequirements = vk::MemoryRequirements {
        size: 4096,
        alignment: 256,
        memory_type_bits: 0b11,
    };

    #[test]
    fn aligned_offset_inside_the_block_is_accepted() {
        assert_eq!(check_bind(&REQ, false, Some(0), 8192, 0b1, 0), Ok(0));
        assert_eq!(check_bind(&REQ, false, Some(0), 8192, 0b1, 4096), Ok(4096));
        // The offset is returned inside the device memory the block lives in.
        assert_eq!(
            check_bind(&REQ, false, Some(1024), 8192, 0b11, 256),
            Ok(1280)
        );
    }

    #[test]
    fn misaligned_offset_is_refused() {
        assert_eq!(
            check_bind(&REQ, false, Some(0), 8192, 0b1, 100),
            Err(BindProblem::Misaligned {
                offset: 100,
                absolute: 100,
                alignment: 256
            })
        );
        // Aligned inside the block but not in the memory: the block starts
        // off the resource's alignment.
        assert_eq!(
            check_bind(&REQ, false, Some(64), 8192, 0b1, 256),
            Err(BindProblem::Misaligned {
                offset: 256,
                absolute: 320,
                alignment: 256
            })
        );
    }

    #[test]
    fn oversize_offset_is_refused() {
        let out = |offset| BindProblem::OutOfRange {
            offset,
            size: 4096,
            block_size: 8192,
        };
        // One alignment step too far: the last 256 bytes would spill over.
        assert_eq!(
            check_bind(&REQ, false, Some(0), 8192, 0b1, 4352),
            Err(out(4352))
        );
        assert_eq!(
            check_bind(&REQ, false, Some(0), 8192, 0b1, 8192),
            Err(out(8192))
        );
        // An offset near u64::MAX must not wrap around into the block.
        let huge = u64::MAX - 255;
        assert_eq!(
            check_bind(&REQ, false, Some(0), 8192, 0b1, huge),
            Err(out(huge))
        );
    }

    #[test]
    fn wrong_memory_type_rebinding_and_released_blocks_are_refused() {
        assert_eq!(
            check_bind(&REQ, false, Some(0), 8192, 0b100, 0),
            Err(BindProblem::MemoryType {
                block_types: 0b100,
                resource_types: 0b11
            })
        );
        assert_eq!(
            check_bind(&REQ, true, Some(0), 8192, 0b1, 0),
            Err(BindProblem::AlreadyBound)
        );
        assert_eq!(
            check_bind(&REQ, false, None, 8192, 0b1, 0),
            Err(BindProblem::BlockReleased)
        );
    }
}
