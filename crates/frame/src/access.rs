//! The access table: one place that says what every kind of resource use
//! means to Vulkan.
//!
//! Everything else in the crate (barriers, usage flags, conflict checks,
//! dependency edges) is derived from [`Access::info`], so a mistake can only
//! live here, and the tests at the bottom check this table against the
//! Khronos synchronization examples.
//!
//! Layout choices, made once and used everywhere:
//! - depth attachments use `DEPTH_ATTACHMENT_OPTIMAL` / `DEPTH_READ_ONLY_OPTIMAL`
//!   for depth-only formats and the `DEPTH_STENCIL_*` layouts for formats with
//!   a stencil aspect;
//! - a *sampled* depth image uses the depth read-only layout (not
//!   `SHADER_READ_ONLY_OPTIMAL`), so one pass may depth-test read-only and
//!   sample the same depth image (soft particles, decals) without a conflict;
//! - storage images use `GENERAL`.

use ash::vk;

/// One way a pass (or the outside world, for imported resources) uses a resource.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Access {
    /// Sampled image read in a vertex shader.
    VertexShaderSampled,
    /// Sampled image read in a fragment shader.
    FragmentShaderSampled,
    /// Sampled image read in a compute shader.
    ComputeSampled,
    /// Sampled image read in any of the vertex, fragment and compute stages.
    AnyShaderSampled,
    /// Storage image or storage buffer read in a compute shader.
    ComputeStorageRead,
    /// Storage image or storage buffer written (not read) in a compute shader.
    /// The pass overwrites the subresources it declares.
    ComputeStorageWrite,
    /// Storage image or storage buffer read and written in a compute shader;
    /// depends on the previous contents.
    ComputeStorageReadWrite,
    /// Storage image or storage buffer read in a fragment shader.
    FragmentStorageRead,
    /// Storage buffer read in a vertex shader.
    VertexStorageRead,
    /// Colour attachment written with load op CLEAR or DONT_CARE: the previous
    /// contents are not needed.
    ColorAttachmentWrite,
    /// Colour attachment loaded and written (load op LOAD, or blending).
    ColorAttachmentReadWrite,
    /// Depth attachment, depth test and write, with load op CLEAR or
    /// DONT_CARE: the pass overwrites the whole subresource.
    DepthAttachmentWrite,
    /// Depth attachment, depth test and write with load op LOAD: keeps part of
    /// the previous contents (e.g. one tile of a shared atlas layer).
    DepthAttachmentReadWrite,
    /// Read-only depth test (depth attachment in a read-only layout).
    DepthAttachmentRead,
    /// Source of a copy or blit.
    TransferSrc,
    /// Destination of a copy, blit or clear; the pass overwrites what it declares.
    TransferDst,
    /// Vertex buffer.
    VertexBuffer,
    /// Index buffer.
    IndexBuffer,
    /// Indirect draw or dispatch arguments.
    IndirectBuffer,
    /// Uniform buffer read in a vertex shader.
    VertexUniformBuffer,
    /// Uniform buffer read in a fragment shader.
    FragmentUniformBuffer,
    /// Uniform buffer read in a compute shader.
    ComputeUniformBuffer,
    /// Read by an acceleration-structure build: its vertices, indices or
    /// instances.
    AccelerationStructureBuildInput,
    /// The storage of an acceleration structure a build writes from scratch
    /// (build mode `BUILD`: nothing of the old contents is kept).
    AccelerationStructureWrite,
    /// An acceleration-structure build's scratch memory (read and written
    /// by the build, contents not needed before or after it).
    AccelerationStructureScratch,
    /// An acceleration structure traced by ray queries in a compute shader.
    ComputeAccelerationStructureRead,
    /// Read by the host after the frame's fence (readback). As a pass access it
    /// makes the graph emit the device-to-host barrier before that pass.
    HostRead,
    /// Written by the host before submission. Only valid as an imported state.
    HostWrite,
    /// Any access in the `GENERAL` layout (all commands, memory read and
    /// write); the catch-all for uses the table does not name.
    General,
    /// Handed to the presentation engine. Only valid as an imported state
    /// (typically the `final_state` of a swapchain image); signal the present
    /// semaphore at `ALL_COMMANDS` so the layout transition is covered.
    Present,
}

/// Which kinds of resource an [`Access`] applies to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AccessTarget {
    /// Images only.
    Image,
    /// Buffers only.
    Buffer,
    /// Images and buffers.
    Any,
}

/// What an [`Access`] means to Vulkan, for one image format.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AccessInfo {
    /// Pipeline stages that perform the access.
    pub stage: vk::PipelineStageFlags2,
    /// Memory accesses performed at those stages.
    pub access: vk::AccessFlags2,
    /// Required image layout (`UNDEFINED` for buffer-only accesses).
    pub layout: vk::ImageLayout,
    /// Image usage the image must be created with.
    pub image_usage: vk::ImageUsageFlags,
    /// Buffer usage the buffer must be created with.
    pub buffer_usage: vk::BufferUsageFlags,
    /// The access depends on the previous contents (a data dependency on the
    /// last writer, used for culling and read-before-write checks).
    pub reads: bool,
    /// The access modifies the resource (produces a new version).
    pub writes: bool,
}

/// Every write bit of `vk::AccessFlags2` this crate can produce. Only these
/// need an availability operation, so only these go into a barrier's source
/// access mask (read bits there would be meaningless).
pub const WRITE_ACCESS_MASK: vk::AccessFlags2 = vk::AccessFlags2::from_raw(
    vk::AccessFlags2::SHADER_WRITE.as_raw()
        | vk::AccessFlags2::SHADER_STORAGE_WRITE.as_raw()
        | vk::AccessFlags2::COLOR_ATTACHMENT_WRITE.as_raw()
        | vk::AccessFlags2::DEPTH_STENCIL_ATTACHMENT_WRITE.as_raw()
        | vk::AccessFlags2::TRANSFER_WRITE.as_raw()
        | vk::AccessFlags2::HOST_WRITE.as_raw()
        | vk::AccessFlags2::ACCELERATION_STRUCTURE_WRITE_KHR.as_raw()
        | vk::AccessFlags2::MEMORY_WRITE.as_raw(),
);

impl Access {
    /// Every access kind, for exhaustive tests and tools.
    pub const ALL: [Access; 30] = [
        Access::VertexShaderSampled,
        Access::FragmentShaderSampled,
        Access::ComputeSampled,
        Access::AnyShaderSampled,
        Access::ComputeStorageRead,
        Access::ComputeStorageWrite,
        Access::ComputeStorageReadWrite,
        Access::FragmentStorageRead,
        Access::VertexStorageRead,
        Access::ColorAttachmentWrite,
        Access::ColorAttachmentReadWrite,
        Access::DepthAttachmentWrite,
        Access::DepthAttachmentReadWrite,
        Access::DepthAttachmentRead,
        Access::TransferSrc,
        Access::TransferDst,
        Access::VertexBuffer,
        Access::IndexBuffer,
        Access::IndirectBuffer,
        Access::VertexUniformBuffer,
        Access::FragmentUniformBuffer,
        Access::ComputeUniformBuffer,
        Access::AccelerationStructureBuildInput,
        Access::AccelerationStructureWrite,
        Access::AccelerationStructureScratch,
        Access::ComputeAccelerationStructureRead,
        Access::HostRead,
        Access::HostWrite,
        Access::General,
        Access::Present,
    ];

    /// The stage, access mask, layout, usage and read/write nature of this
    /// access. `format` only matters for image layouts (depth formats get the
    /// depth layouts); pass `vk::Format::UNDEFINED` for buffers.
    pub fn info(self, format: vk::Format) -> AccessInfo {
        use vk::AccessFlags2 as A;
        use vk::BufferUsageFlags as BU;
        use vk::ImageLayout as L;
        use vk::ImageUsageFlags as IU;
        use vk::PipelineStageFlags2 as S;

        let depth = is_depth_stencil_format(format);
        let stencil = has_stencil(format);
        // Sampled depth shares the read-only depth layout (see module docs).
        let sampled_layout = if !depth {
            L::SHADER_READ_ONLY_OPTIMAL
        } else if stencil {
            L::DEPTH_STENCIL_READ_ONLY_OPTIMAL
        } else {
            L::DEPTH_READ_ONLY_OPTIMAL
        };
        let depth_rw_layout = if stencil {
            L::DEPTH_STENCIL_ATTACHMENT_OPTIMAL
        } else {
            L::DEPTH_ATTACHMENT_OPTIMAL
        };
        let depth_ro_layout = if stencil {
            L::DEPTH_STENCIL_READ_ONLY_OPTIMAL
        } else {
            L::DEPTH_READ_ONLY_OPTIMAL
        };
        let fragment_tests = S::EARLY_FRAGMENT_TESTS | S::LATE_FRAGMENT_TESTS;

        // (stage, access, layout, image usage, buffer usage, reads, writes)
        let (stage, access, layout, image_usage, buffer_usage, reads, writes) = match self {
            Access::VertexShaderSampled => (
                S::VERTEX_SHADER,
                A::SHADER_SAMPLED_READ,
                sampled_layout,
                IU::SAMPLED,
                BU::empty(),
                true,
                false,
            ),
            Access::FragmentShaderSampled => (
                S::FRAGMENT_SHADER,
                A::SHADER_SAMPLED_READ,
                sampled_layout,
                IU::SAMPLED,
                BU::empty(),
                true,
                false,
            ),
            Access::ComputeSampled => (
                S::COMPUTE_SHADER,
                A::SHADER_SAMPLED_READ,
                sampled_layout,
                IU::SAMPLED,
                BU::empty(),
                true,
                false,
            ),
            Access::AnyShaderSampled => (
                S::VERTEX_SHADER | S::FRAGMENT_SHADER | S::COMPUTE_SHADER,
                A::SHADER_SAMPLED_READ,
                sampled_layout,
                IU::SAMPLED,
                BU::empty(),
                true,
                false,
            ),
            Access::ComputeStorageRead => (
                S::COMPUTE_SHADER,
                A::SHADER_STORAGE_READ,
                L::GENERAL,
                IU::STORAGE,
                BU::STORAGE_BUFFER,
                true,
                false,
            ),
            Access::ComputeStorageWrite => (
                S::COMPUTE_SHADER,
                A::SHADER_STORAGE_WRITE,
                L::GENERAL,
                IU::STORAGE,
                BU::STORAGE_BUFFER,
                false,
                true,
            ),
            Access::ComputeStorageReadWrite => (
                S::COMPUTE_SHADER,
                A::SHADER_STORAGE_READ | A::SHADER_STORAGE_WRITE,
                L::GENERAL,
                IU::STORAGE,
                BU::STORAGE_BUFFER,
                true,
                true,
            ),
            Access::FragmentStorageRead => (
                S::FRAGMENT_SHADER,
                A::SHADER_STORAGE_READ,
                L::GENERAL,
                IU::STORAGE,
                BU::STORAGE_BUFFER,
                true,
                false,
            ),
            Access::VertexStorageRead => (
                S::VERTEX_SHADER,
                A::SHADER_STORAGE_READ,
                L::UNDEFINED,
                IU::empty(),
                BU::STORAGE_BUFFER,
                true,
                false,
            ),
            Access::ColorAttachmentWrite => (
                S::COLOR_ATTACHMENT_OUTPUT,
                A::COLOR_ATTACHMENT_WRITE,
                L::COLOR_ATTACHMENT_OPTIMAL,
                IU::COLOR_ATTACHMENT,
                BU::empty(),
                false,
                true,
            ),
            Access::ColorAttachmentReadWrite => (
                S::COLOR_ATTACHMENT_OUTPUT,
                A::COLOR_ATTACHMENT_READ | A::COLOR_ATTACHMENT_WRITE,
                L::COLOR_ATTACHMENT_OPTIMAL,
                IU::COLOR_ATTACHMENT,
                BU::empty(),
                true,
                true,
            ),
            // The depth test reads the attachment even after a clear, hence
            // the READ bit; `reads` is about depending on earlier contents.
            Access::DepthAttachmentWrite => (
                fragment_tests,
                A::DEPTH_STENCIL_ATTACHMENT_READ | A::DEPTH_STENCIL_ATTACHMENT_WRITE,
                depth_rw_layout,
                IU::DEPTH_STENCIL_ATTACHMENT,
                BU::empty(),
                false,
                true,
            ),
            Access::DepthAttachmentReadWrite => (
                fragment_tests,
                A::DEPTH_STENCIL_ATTACHMENT_READ | A::DEPTH_STENCIL_ATTACHMENT_WRITE,
                depth_rw_layout,
                IU::DEPTH_STENCIL_ATTACHMENT,
                BU::empty(),
                true,
                true,
            ),
            Access::DepthAttachmentRead => (
                fragment_tests,
                A::DEPTH_STENCIL_ATTACHMENT_READ,
                depth_ro_layout,
                IU::DEPTH_STENCIL_ATTACHMENT,
                BU::empty(),
                true,
                false,
            ),
            Access::TransferSrc => (
                S::TRANSFER,
                A::TRANSFER_READ,
                L::TRANSFER_SRC_OPTIMAL,
                IU::TRANSFER_SRC,
                BU::TRANSFER_SRC,
                true,
                false,
            ),
            Access::TransferDst => (
                S::TRANSFER,
                A::TRANSFER_WRITE,
                L::TRANSFER_DST_OPTIMAL,
                IU::TRANSFER_DST,
                BU::TRANSFER_DST,
                false,
                true,
            ),
            Access::VertexBuffer => (
                S::VERTEX_ATTRIBUTE_INPUT,
                A::VERTEX_ATTRIBUTE_READ,
                L::UNDEFINED,
                IU::empty(),
                BU::VERTEX_BUFFER,
                true,
                false,
            ),
            Access::IndexBuffer => (
                S::INDEX_INPUT,
                A::INDEX_READ,
                L::UNDEFINED,
                IU::empty(),
                BU::INDEX_BUFFER,
                true,
                false,
            ),
            Access::IndirectBuffer => (
                S::DRAW_INDIRECT,
                A::INDIRECT_COMMAND_READ,
                L::UNDEFINED,
                IU::empty(),
                BU::INDIRECT_BUFFER,
                true,
                false,
            ),
            Access::VertexUniformBuffer => (
                S::VERTEX_SHADER,
                A::UNIFORM_READ,
                L::UNDEFINED,
                IU::empty(),
                BU::UNIFORM_BUFFER,
                true,
                false,
            ),
            Access::FragmentUniformBuffer => (
                S::FRAGMENT_SHADER,
                A::UNIFORM_READ,
                L::UNDEFINED,
                IU::empty(),
                BU::UNIFORM_BUFFER,
                true,
                false,
            ),
            Access::ComputeUniformBuffer => (
                S::COMPUTE_SHADER,
                A::UNIFORM_READ,
                L::UNDEFINED,
                IU::empty(),
                BU::UNIFORM_BUFFER,
                true,
                false,
            ),
            // Builds read their inputs as shader reads (the Vulkan spec's
            // rule for geometry and instance buffers).
            Access::AccelerationStructureBuildInput => (
                S::ACCELERATION_STRUCTURE_BUILD_KHR,
                A::SHADER_READ,
                L::UNDEFINED,
                IU::empty(),
                BU::ACCELERATION_STRUCTURE_BUILD_INPUT_READ_ONLY_KHR,
                true,
                false,
            ),
            Access::AccelerationStructureWrite => (
                S::ACCELERATION_STRUCTURE_BUILD_KHR,
                A::ACCELERATION_STRUCTURE_WRITE_KHR,
                L::UNDEFINED,
                IU::empty(),
                BU::ACCELERATION_STRUCTURE_STORAGE_KHR,
                false,
                true,
            ),
            Access::AccelerationStructureScratch => (
                S::ACCELERATION_STRUCTURE_BUILD_KHR,
                A::ACCELERATION_STRUCTURE_READ_KHR | A::ACCELERATION_STRUCTURE_WRITE_KHR,
                L::UNDEFINED,
                IU::empty(),
                BU::STORAGE_BUFFER,
                false,
                true,
            ),
            Access::ComputeAccelerationStructureRead => (
                S::COMPUTE_SHADER,
                A::ACCELERATION_STRUCTURE_READ_KHR,
                L::UNDEFINED,
                IU::empty(),
                BU::ACCELERATION_STRUCTURE_STORAGE_KHR,
                true,
                false,
            ),
            Access::HostRead => (
                S::HOST,
                A::HOST_READ,
                L::UNDEFINED,
                IU::empty(),
                BU::empty(),
                true,
                false,
            ),
            Access::HostWrite => (
                S::HOST,
                A::HOST_WRITE,
                L::UNDEFINED,
                IU::empty(),
                BU::empty(),
                false,
                true,
            ),
            Access::General => (
                S::ALL_COMMANDS,
                A::MEMORY_READ | A::MEMORY_WRITE,
                L::GENERAL,
                IU::empty(),
                BU::empty(),
                true,
                true,
            ),
            // Presentation waits on a semaphore, not on a pipeline stage.
            Access::Present => (
                S::NONE,
                A::NONE,
                L::PRESENT_SRC_KHR,
                IU::empty(),
                BU::empty(),
                false,
                false,
            ),
        };
        AccessInfo {
            stage,
            access,
            layout,
            image_usage,
            buffer_usage,
            reads,
            writes,
        }
    }

    /// The image layout this access needs for an image of `format`.
    pub fn image_layout(self, format: vk::Format) -> vk::ImageLayout {
        self.info(format).layout
    }

    /// Whether the access modifies the resource.
    pub fn writes(self) -> bool {
        self.info(vk::Format::UNDEFINED).writes
    }

    /// Which kinds of resource the access applies to.
    pub fn target(self) -> AccessTarget {
        match self {
            Access::VertexShaderSampled
            | Access::FragmentShaderSampled
            | Access::ComputeSampled
            | Access::AnyShaderSampled
            | Access::ColorAttachmentWrite
            | Access::ColorAttachmentReadWrite
            | Access::DepthAttachmentWrite
            | Access::DepthAttachmentReadWrite
            | Access::DepthAttachmentRead
            | Access::Present => AccessTarget::Image,
            Access::VertexBuffer
            | Access::IndexBuffer
            | Access::IndirectBuffer
            | Access::VertexUniformBuffer
            | Access::FragmentUniformBuffer
            | Access::ComputeUniformBuffer
            | Access::VertexStorageRead
            | Access::AccelerationStructureBuildInput
            | Access::AccelerationStructureWrite
            | Access::AccelerationStructureScratch
            | Access::ComputeAccelerationStructureRead
            | Access::HostRead
            | Access::HostWrite => AccessTarget::Buffer,
            Access::ComputeStorageRead
            | Access::ComputeStorageWrite
            | Access::ComputeStorageReadWrite
            | Access::FragmentStorageRead
            | Access::TransferSrc
            | Access::TransferDst
            | Access::General => AccessTarget::Any,
        }
    }

    /// Whether a pass may declare this access (the others only describe the
    /// state of an imported resource before or after the graph).
    pub fn is_pass_access(self) -> bool {
        !matches!(self, Access::HostWrite | Access::Present)
    }

    /// Why this access cannot be used on an image of `format`, if it cannot
    /// (attachment kinds must match the format's aspects).
    pub fn format_mismatch(self, format: vk::Format) -> Option<&'static str> {
        let depth = is_depth_stencil_format(format);
        match self {
            Access::ColorAttachmentWrite | Access::ColorAttachmentReadWrite if depth => {
                Some("a depth/stencil format cannot be a colour attachment")
            }
            Access::DepthAttachmentWrite
            | Access::DepthAttachmentReadWrite
            | Access::DepthAttachmentRead
                if !depth =>
            {
                Some("only depth/stencil formats can be depth attachments")
            }
            _ => None,
        }
    }
}

/// Whether `format` has a depth or a stencil aspect.
pub fn is_depth_stencil_format(format: vk::Format) -> bool {
    has_depth(format) || has_stencil(format)
}

/// Whether `format` has a depth aspect.
pub fn has_depth(format: vk::Format) -> bool {
    matches!(
        format,
        vk::Format::D16_UNORM
            | vk::Format::X8_D24_UNORM_PACK32
            | vk::Format::D32_SFLOAT
            | vk::Format::D16_UNORM_S8_UINT
            | vk::Format::D24_UNORM_S8_UINT
            | vk::Format::D32_SFLOAT_S8_UINT
    )
}

/// Whether `format` has a stencil aspect.
pub fn has_stencil(format: vk::Format) -> bool {
    matches!(
        format,
        vk::Format::S8_UINT
            | vk::Format::D16_UNORM_S8_UINT
            | vk::Format::D24_UNORM_S8_UINT
            | vk::Format::D32_SFLOAT_S8_UINT
    )
}

/// The aspect mask a barrier on a whole image of `format` needs:
/// DEPTH and/or STENCIL for depth/stencil formats, COLOR otherwise.
pub fn aspect_mask(format: vk::Format) -> vk::ImageAspectFlags {
    let mut mask = vk::ImageAspectFlags::empty();
    if has_depth(format) {
        mask |= vk::ImageAspectFlags::DEPTH;
    }
    if has_stencil(format) {
        mask |= vk::ImageAspectFlags::STENCIL;
    }
    if mask.is_empty() {
        mask = vk::ImageAspectFlags::COLOR;
    }
    mask
}

/// Whether an access mask contains any write.
pub fn is_write_access(access: vk::AccessFlags2) -> bool {
    access.intersects(WRITE_ACCESS_MASK)
}

#[cfg(test)]
mod tests {
    use super::*;
    use vk::AccessFlags2 as A;
    use vk::ImageLayout as L;
    use vk::PipelineStageFlags2 as S;

    const COLOR: vk::Format = vk::Format::R8G8B8A8_UNORM;
    const DEPTH: vk::Format = vk::Format::D32_SFLOAT;

    #[test]
    fn depth_layouts_follow_the_format() {
        assert_eq!(
            Access::DepthAttachmentWrite.image_layout(DEPTH),
            L::DEPTH_ATTACHMENT_OPTIMAL
        );
        assert_eq!(
            Access::DepthAttachmentWrite.image_layout(vk::Format::D24_UNORM_S8_UINT),
            L::DEPTH_STENCIL_ATTACHMENT_OPTIMAL
        );
        assert_eq!(
            Access::DepthAttachmentRead.image_layout(DEPTH),
            L::DEPTH_READ_ONLY_OPTIMAL
        );
        // Sampled depth and read-only depth test share one layout.
        assert_eq!(
            Access::FragmentShaderSampled.image_layout(DEPTH),
            Access::DepthAttachmentRead.image_layout(DEPTH)
        );
        assert_eq!(
            Access::FragmentShaderSampled.image_layout(COLOR),
            L::SHADER_READ_ONLY_OPTIMAL
        );
    }

    #[test]
    fn aspect_masks() {
        assert_eq!(aspect_mask(DEPTH), vk::ImageAspectFlags::DEPTH);
        assert_eq!(
            aspect_mask(vk::Format::D32_SFLOAT_S8_UINT),
            vk::ImageAspectFlags::DEPTH | vk::ImageAspectFlags::STENCIL
        );
        assert_eq!(
            aspect_mask(vk::Format::S8_UINT),
            vk::ImageAspectFlags::STENCIL
        );
        assert_eq!(aspect_mask(COLOR), vk::ImageAspectFlags::COLOR);
    }

    #[test]
    fn usage_flags() {
        let i = |a: Access| a.info(COLOR).image_usage;
        let b = |a: Access| a.info(vk::Format::UNDEFINED).buffer_usage;
        assert_eq!(
            i(Access::FragmentShaderSampled),
            vk::ImageUsageFlags::SAMPLED
        );
        assert_eq!(i(Access::ComputeStorageWrite), vk::ImageUsageFlags::STORAGE);
        assert_eq!(
            i(Access::ColorAttachmentWrite),
            vk::ImageUsageFlags::COLOR_ATTACHMENT
        );
        assert_eq!(
            Access::DepthAttachmentRead.info(DEPTH).image_usage,
            vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT
        );
        assert_eq!(i(Access::TransferSrc), vk::ImageUsageFlags::TRANSFER_SRC);
        assert_eq!(b(Access::TransferDst), vk::BufferUsageFlags::TRANSFER_DST);
        assert_eq!(
            b(Access::IndirectBuffer),
            vk::BufferUsageFlags::INDIRECT_BUFFER
        );
        assert_eq!(b(Access::VertexBuffer), vk::BufferUsageFlags::VERTEX_BUFFER);
        assert_eq!(b(Access::IndexBuffer), vk::BufferUsageFlags::INDEX_BUFFER);
        assert_eq!(
            b(Access::ComputeUniformBuffer),
            vk::BufferUsageFlags::UNIFORM_BUFFER
        );
        assert_eq!(
            b(Access::ComputeStorageRead),
            vk::BufferUsageFlags::STORAGE_BUFFER
        );
        assert_eq!(b(Access::HostRead), vk::BufferUsageFlags::empty());
    }

    #[test]
    fn table_is_consistent() {
        for a in Access::ALL {
            let info = a.info(COLOR);
            // Write accesses carry write bits and vice versa (Present and
            // HostRead carry none / only reads).
            assert_eq!(
                info.writes,
                is_write_access(info.access),
                "{a:?}: writes flag and access mask disagree"
            );
            match a.target() {
                AccessTarget::Image => {
                    assert!(info.buffer_usage.is_empty(), "{a:?}");
                    assert_ne!(info.layout, L::UNDEFINED, "{a:?}");
                }
                AccessTarget::Buffer => {
                    assert!(info.image_usage.is_empty(), "{a:?}");
                    assert_eq!(info.layout, L::UNDEFINED, "{a:?}");
                }
                AccessTarget::Any => assert_ne!(info.layout, L::UNDEFINED, "{a:?}"),
            }
        }
    }

    #[test]
    fn format_mismatches() {
        assert!(Access::DepthAttachmentWrite
            .format_mismatch(COLOR)
            .is_some());
        assert!(Access::ColorAttachmentWrite
            .format_mismatch(DEPTH)
            .is_some());
        assert!(Access::FragmentShaderSampled
            .format_mismatch(DEPTH)
            .is_none());
        assert!(Access::DepthAttachmentRead.format_mismatch(DEPTH).is_none());
    }

    #[test]
    fn khronos_stage_and_access_masks() {
        // The masks the Khronos synchronization examples use (sync2 spelling).
        let d = Access::DepthAttachmentWrite.info(DEPTH);
        assert_eq!(d.stage, S::EARLY_FRAGMENT_TESTS | S::LATE_FRAGMENT_TESTS);
        assert_eq!(
            d.access & WRITE_ACCESS_MASK,
            A::DEPTH_STENCIL_ATTACHMENT_WRITE
        );
        let f = Access::FragmentShaderSampled.info(COLOR);
        assert_eq!(
            (f.stage, f.access),
            (S::FRAGMENT_SHADER, A::SHADER_SAMPLED_READ)
        );
        let c = Access::ComputeStorageWrite.info(COLOR);
        assert_eq!(
            (c.stage, c.access),
            (S::COMPUTE_SHADER, A::SHADER_STORAGE_WRITE)
        );
        let t = Access::TransferDst.info(COLOR);
        assert_eq!((t.stage, t.access), (S::TRANSFER, A::TRANSFER_WRITE));
        let i = Access::IndirectBuffer.info(vk::Format::UNDEFINED);
        assert_eq!(
            (i.stage, i.access),
            (S::DRAW_INDIRECT, A::INDIRECT_COMMAND_READ)
        );
        let v = Access::VertexBuffer.info(vk::Format::UNDEFINED);
        assert_eq!(
            (v.stage, v.access),
            (S::VERTEX_ATTRIBUTE_INPUT, A::VERTEX_ATTRIBUTE_READ)
        );
        let h = Access::HostRead.info(vk::Format::UNDEFINED);
        assert_eq!((h.stage, h.access), (S::HOST, A::HOST_READ));
        let p = Access::Present.info(COLOR);
        assert_eq!(
            (p.stage, p.access, p.layout),
            (S::NONE, A::NONE, L::PRESENT_SRC_KHR)
        );
    }
}
