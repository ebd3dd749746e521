//! Per-frame descriptor sets from growable pools that are reset as a whole.

use crate::error::{Result, VkResultExt};
use crate::gpu::{Garbage, Gpu, Shared};
use ash::vk;
use std::sync::Arc;

const SETS_PER_POOL: u32 = 256;

/// Hands out descriptor sets for one frame in flight; [`Self::reset`] frees
/// them all at once when the frame's GPU work is done.
pub struct DescriptorArena {
    shared: Arc<Shared>,
    pools: Vec<vk::DescriptorPool>,
    current: usize,
    name: String,
}

impl DescriptorArena {
    /// An empty arena; pools are created on demand.
    pub fn new(gpu: &Gpu, name: &str) -> Self {
        Self {
            shared: gpu.shared.clone(),
            pools: Vec::new(),
            current: 0,
            name: name.into(),
        }
    }

    fn new_pool(&mut self) -> Result<()> {
        let mut sizes = vec![
            (vk::DescriptorType::COMBINED_IMAGE_SAMPLER, 8),
            (vk::DescriptorType::SAMPLED_IMAGE, 8),
            (vk::DescriptorType::SAMPLER, 4),
            (vk::DescriptorType::STORAGE_IMAGE, 4),
            (vk::DescriptorType::UNIFORM_BUFFER, 4),
            (vk::DescriptorType::STORAGE_BUFFER, 4),
        ];
        // The type exists only where the extension is enabled.
        if self.shared.acceleration.is_some() {
            sizes.push((vk::DescriptorType::ACCELERATION_STRUCTURE_KHR, 1));
        }
        let sizes: Vec<vk::DescriptorPoolSize> = sizes
            .into_iter()
            .map(|(ty, per_set)| vk::DescriptorPoolSize {
                ty,
                descriptor_count: per_set * SETS_PER_POOL,
            })
            .collect();
        let info = vk::DescriptorPoolCreateInfo::default()
            .max_sets(SETS_PER_POOL)
            .pool_sizes(&sizes);
        // SAFETY: the device is alive while `shared` is; `info` borrows `sizes`, a local alive for
        // the call.
        let pool = unsafe { self.shared.device.create_descriptor_pool(&info, None) }
            .vk("vkCreateDescriptorPool", self.name.clone())?;
        self.shared
            .set_name(pool, &format!("{}.pool{}", self.name, self.pools.len()));
        self.pools.push(pool);
        Ok(())
    }

    /// Allocates one set of `layout`, creating a new pool when the current one is full.
    pub fn allocate(&mut self, layout: vk::DescriptorSetLayout) -> Result<vk::DescriptorSet> {
        loop {
            if self.current >= self.pools.len() {
                self.new_pool()?;
            }
            let layouts = [layout];
            let info = vk::DescriptorSetAllocateInfo::default()
                .descriptor_pool(self.pools[self.current])
                .set_layouts(&layouts);
            // SAFETY: `info` names one of our live pools and borrows `layouts` for the call; the
            // caller passes a live descriptor set layout of this device (the layout of the
            // pipeline the set will be bound with). `&mut self` keeps other threads out of the
            // pool, as Vulkan requires.
            match unsafe { self.shared.device.allocate_descriptor_sets(&info) } {
                Ok(sets) => return Ok(sets[0]),
                Err(vk::Result::ERROR_OUT_OF_POOL_MEMORY | vk::Result::ERROR_FRAGMENTED_POOL)
                    if self.current + 1 >= self.pools.len() || self.current < self.pools.len() =>
                {
                    self.current += 1;
                }
                Err(e) => return Err(e).vk("vkAllocateDescriptorSets", self.name.clone()),
            }
        }
    }

    /// Frees every set; the caller guarantees the GPU no longer uses them.
    pub fn reset(&mut self) -> Result<()> {
        for &pool in &self.pools {
            // SAFETY: every pool is ours and `&mut self` keeps other threads out of it; `reset`'s
            // documented contract is that the GPU no longer uses the sets (the renderer resets a
            // frame slot's arena only after that slot's frame finished).
            unsafe {
                self.shared
                    .device
                    .reset_descriptor_pool(pool, vk::DescriptorPoolResetFlags::empty())
            }
            .vk("vkResetDescriptorPool", self.name.clone())?;
        }
        self.current = 0;
        Ok(())
    }
}

impl Drop for DescriptorArena {
    fn drop(&mut self) {
        // Deferred like every other object, so an arena dropped while its
        // last frame is in flight does not free sets the GPU still reads.
        for pool in self.pools.drain(..) {
            self.shared.defer_destroy(Garbage::DescriptorPool(pool));
        }
    }
}

/// Writes descriptors into a set, binding by binding.
#[derive(Default)]
pub struct DescriptorWriter {
    /// Binding, array element, type and image.
    images: Vec<(u32, u32, vk::DescriptorType, vk::DescriptorImageInfo)>,
    buffers: Vec<(u32, vk::DescriptorType, vk::DescriptorBufferInfo)>,
    /// Binding and top-level acceleration structure.
    structures: Vec<(u32, vk::AccelerationStructureKHR)>,
}

impl DescriptorWriter {
    /// A writer with no bindings.
    pub fn new() -> Self {
        Self::default()
    }

    /// A combined image sampler at `binding`.
    pub fn sampled(
        self,
        binding: u32,
        view: vk::ImageView,
        sampler: vk::Sampler,
        layout: vk::ImageLayout,
    ) -> Self {
        self.sampled_element(binding, 0, view, sampler, layout)
    }

    /// A combined image sampler at element `element` of the array at `binding`.
    pub fn sampled_element(
        mut self,
        binding: u32,
        element: u32,
        view: vk::ImageView,
        sampler: vk::Sampler,
        layout: vk::ImageLayout,
    ) -> Self {
        let info = vk::DescriptorImageInfo {
            sampler,
            image_view: view,
            image_layout: layout,
        };
        self.images.push((
            binding,
            element,
            vk::DescriptorType::COMBINED_IMAGE_SAMPLER,
            info,
        ));
        self
    }

    /// A storage image at `binding` (layout `GENERAL`).
    pub fn storage_image(mut self, binding: u32, view: vk::ImageView) -> Self {
        let info = vk::DescriptorImageInfo {
            sampler: vk::Sampler::null(),
            image_view: view,
            image_layout: vk::ImageLayout::GENERAL,
        };
        self.images
            .push((binding, 0, vk::DescriptorType::STORAGE_IMAGE, info));
        self
    }

    /// A buffer range at `binding`, as a uniform or storage buffer.
    pub fn buffer(
        mut self,
        binding: u32,
        ty: vk::DescriptorType,
        buffer: vk::Buffer,
        offset: u64,
        range: u64,
    ) -> Self {
        self.buffers.push((
            binding,
            ty,
            vk::DescriptorBufferInfo {
                buffer,
                offset,
                range,
            },
        ));
        self
    }

    /// An acceleration structure at `binding` (ray queries).
    pub fn acceleration_structure(
        mut self,
        binding: u32,
        structure: vk::AccelerationStructureKHR,
    ) -> Self {
        self.structures.push((binding, structure));
        self
    }

    /// Writes all bindings into `set`, a set of this device whose layout has
    /// these bindings with these types; the views, samplers and buffers must
    /// be alive.
    pub fn write(&self, device: &ash::Device, set: vk::DescriptorSet) {
        let mut writes = Vec::with_capacity(self.images.len() + self.buffers.len());
        for (binding, element, ty, info) in &self.images {
            writes.push(
                vk::WriteDescriptorSet::default()
                    .dst_set(set)
                    .dst_binding(*binding)
                    .dst_array_element(*element)
                    .descriptor_type(*ty)
                    .image_info(std::slice::from_ref(info)),
            );
        }
        for (binding, ty, info) in &self.buffers {
            writes.push(
                vk::WriteDescriptorSet::default()
                    .dst_set(set)
                    .dst_binding(*binding)
                    .descriptor_type(*ty)
                    .buffer_info(std::slice::from_ref(info)),
            );
        }
        let mut structure_infos: Vec<vk::WriteDescriptorSetAccelerationStructureKHR<'_>> = self
            .structures
            .iter()
            .map(|(_, s)| {
                vk::WriteDescriptorSetAccelerationStructureKHR::default()
                    .acceleration_structures(std::slice::from_ref(s))
            })
            .collect();
        for ((binding, _), info) in self.structures.iter().zip(structure_infos.iter_mut()) {
            writes.push(
                vk::WriteDescriptorSet::default()
                    .dst_set(set)
                    .dst_binding(*binding)
                    .descriptor_type(vk::DescriptorType::ACCELERATION_STRUCTURE_KHR)
                    .descriptor_count(1)
                    .push_next(info),
            );
        }
        // SAFETY: every write borrows one element of `self.images`, `self.buffers` or
        // `structure_infos` (which borrow `self.structures`), all outliving the call; the caller passes a set of this device whose layout has these bindings
        // with these types, and live views, samplers and buffers (the contract of
        // `DescriptorWriter`: the passes write sets they just allocated, with resources of the
        // frame).
        unsafe { device.update_descriptor_sets(&writes, &[]) };
    }
}
