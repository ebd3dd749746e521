//! Staging uploads and readbacks to the CPU.
//!
//! These are one-shot, blocking transfers for load time (meshes, textures)
//! and for tests. They are the only place outside the frame graph that
//! records barriers, because the resources they touch are not part of any
//! frame yet (uploads) or are handed back in the layout they came in (readbacks).

use crate::error::{DeviceError, Result};
use crate::gpu::Gpu;
use crate::resources::{format_texel_size, Buffer, Image, Memory};
use ash::vk;

fn image_barrier(
    image: &Image,
    range: vk::ImageSubresourceRange,
    (src_stage, src_access, old): (vk::PipelineStageFlags2, vk::AccessFlags2, vk::ImageLayout),
    (dst_stage, dst_access, new): (vk::PipelineStageFlags2, vk::AccessFlags2, vk::ImageLayout),
) -> vk::ImageMemoryBarrier2<'static> {
    vk::ImageMemoryBarrier2::default()
        .image(image.raw())
        .subresource_range(range)
        .src_stage_mask(src_stage)
        .src_access_mask(src_access)
        .old_layout(old)
        .dst_stage_mask(dst_stage)
        .dst_access_mask(dst_access)
        .new_layout(new)
}

fn barrier(d: &ash::Device, cmd: vk::CommandBuffer, b: vk::ImageMemoryBarrier2<'_>) {
    let barriers = [b];
    // SAFETY: every caller passes the recording command buffer `run_once` gave it and a barrier on
    // an image it borrows for the whole `run_once`; the dependency info borrows `barriers`, a
    // local alive for the call.
    unsafe {
        d.cmd_pipeline_barrier2(
            cmd,
            &vk::DependencyInfo::default().image_memory_barriers(&barriers),
        )
    };
}

fn staging(gpu: &Gpu, name: &str, data: &[u8]) -> Result<Buffer> {
    let mut buffer = Buffer::new(
        gpu,
        &format!("{name}.staging"),
        data.len() as u64,
        vk::BufferUsageFlags::TRANSFER_SRC,
        Memory::CpuToGpu,
    )?;
    buffer.write(0, data)?;
    Ok(buffer)
}

/// Creates a device-local buffer holding `data` (through a staging buffer).
pub fn upload_buffer(
    gpu: &Gpu,
    name: &str,
    data: &[u8],
    usage: vk::BufferUsageFlags,
) -> Result<Buffer> {
    let buffer = Buffer::new(
        gpu,
        name,
        data.len() as u64,
        usage | vk::BufferUsageFlags::TRANSFER_DST,
        Memory::GpuOnly,
    )?;
    let stage = staging(gpu, name, data)?;
    gpu.run_once(&format!("upload {name}"), |d, cmd| {
        let region = [vk::BufferCopy {
            src_offset: 0,
            dst_offset: 0,
            size: data.len() as u64,
        }];
        // SAFETY: `cmd` is the recording command buffer `run_once` handed to this closure; `stage`
        // (TRANSFER_SRC) and `buffer` (TRANSFER_DST) are alive until `run_once` has waited for the
        // copy, and both hold `data.len()` bytes, the size of the region.
        unsafe { d.cmd_copy_buffer(cmd, stage.raw(), buffer.raw(), &region) };
        // Make the copy visible to every later reader of the buffer.
        let barriers = [vk::MemoryBarrier2::default()
            .src_stage_mask(vk::PipelineStageFlags2::COPY)
            .src_access_mask(vk::AccessFlags2::TRANSFER_WRITE)
            .dst_stage_mask(vk::PipelineStageFlags2::ALL_COMMANDS)
            .dst_access_mask(vk::AccessFlags2::MEMORY_READ)];
        // SAFETY: `cmd` is the recording command buffer `run_once` handed to this closure; the
        // dependency info borrows `barriers`, a local alive for the call.
        unsafe {
            d.cmd_pipeline_barrier2(
                cmd,
                &vk::DependencyInfo::default().memory_barriers(&barriers),
            )
        };
    })?;
    Ok(buffer)
}

fn tight_size(image: &Image, name: &str) -> Result<u64> {
    let info = image.info();
    let texel = format_texel_size(info.format).ok_or_else(|| DeviceError::InvalidDescription {
        name: name.into(),
        reason: format!("no transfer support for format {:?}", info.format),
    })?;
    Ok(info.extent.width as u64 * info.extent.height as u64 * texel as u64)
}

/// Refuses a layer the image does not have: the copy would reach past its memory.
fn check_layer(image: &Image, layer: u32) -> Result<()> {
    let layers = image.info().array_layers;
    if layer >= layers {
        return Err(DeviceError::InvalidDescription {
            name: image.name().into(),
            reason: format!("layer {layer} of an image with {layers} layers"),
        });
    }
    Ok(())
}

fn layer_range(image: &Image, layer: u32) -> vk::ImageSubresourceRange {
    vk::ImageSubresourceRange {
        aspect_mask: image.info().aspect(),
        base_mip_level: 0,
        level_count: 1,
        base_array_layer: layer,
        layer_count: 1,
    }
}

fn copy_region(image: &Image, layer: u32) -> vk::BufferImageCopy {
    let e = image.info().extent;
    vk::BufferImageCopy {
        buffer_offset: 0,
        buffer_row_length: 0,
        buffer_image_height: 0,
        image_subresource: vk::ImageSubresourceLayers {
            aspect_mask: image.info().aspect(),
            mip_level: 0,
            base_array_layer: layer,
            layer_count: 1,
        },
        image_offset: vk::Offset3D::default(),
        image_extent: vk::Extent3D {
            width: e.width,
            height: e.height,
            depth: 1,
        },
    }
}

/// Fills mip 0 of one layer of a freshly created image with tightly packed
/// texels and leaves it in `SHADER_READ_ONLY_OPTIMAL` for fragment and compute sampling.
pub fn upload_image(gpu: &Gpu, image: &Image, layer: u32, data: &[u8]) -> Result<()> {
    check_layer(image, layer)?;
    let expected = tight_size(image, image.name())?;
    if data.len() as u64 != expected {
        return Err(DeviceError::SizeMismatch {
            name: image.name().into(),
            expected,
            actual: data.len() as u64,
        });
    }
    let stage = staging(gpu, image.name(), data)?;
    let range = layer_range(image, layer);
    gpu.run_once(&format!("upload {}", image.name()), |d, cmd| {
        barrier(
            d,
            cmd,
            image_barrier(
                image,
                range,
                (
                    vk::PipelineStageFlags2::NONE,
                    vk::AccessFlags2::NONE,
                    vk::ImageLayout::UNDEFINED,
                ),
                (
                    vk::PipelineStageFlags2::COPY,
                    vk::AccessFlags2::TRANSFER_WRITE,
                    vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                ),
            ),
        );
        // SAFETY: `cmd` is the recording command buffer `run_once` handed to this closure; the
        // barrier before moved the layer to TRANSFER_DST_OPTIMAL; `stage` holds exactly the
        // tightly packed texels of mip 0 of that layer (checked against `tight_size` above),
        // `layer` is one of the image's layers (checked above), and both resources are borrowed
        // until `run_once` has waited.
        unsafe {
            d.cmd_copy_buffer_to_image(
                cmd,
                stage.raw(),
                image.raw(),
                vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                &[copy_region(image, layer)],
            )
        };
        barrier(
            d,
            cmd,
            image_barrier(
                image,
                range,
                (
                    vk::PipelineStageFlags2::COPY,
                    vk::AccessFlags2::TRANSFER_WRITE,
                    vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                ),
                (
                    vk::PipelineStageFlags2::FRAGMENT_SHADER
                        | vk::PipelineStageFlags2::COMPUTE_SHADER,
                    vk::AccessFlags2::SHADER_SAMPLED_READ,
                    vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
                ),
            ),
        );
    })
}

/// Reads mip 0 of one layer of `image`, which must be in `layout` after all
/// submitted work; the image is returned to `layout`. Texels come back tightly packed.
pub fn read_image(
    gpu: &Gpu,
    image: &Image,
    layer: u32,
    layout: vk::ImageLayout,
) -> Result<Vec<u8>> {
    check_layer(image, layer)?;
    let size = tight_size(image, image.name())?;
    let readback = Buffer::new(
        gpu,
        &format!("{}.readback", image.name()),
        size,
        vk::BufferUsageFlags::TRANSFER_DST,
        Memory::GpuToCpu,
    )?;
    let range = layer_range(image, layer);
    let all = (
        vk::PipelineStageFlags2::ALL_COMMANDS,
        vk::AccessFlags2::MEMORY_READ | vk::AccessFlags2::MEMORY_WRITE,
        layout,
    );
    gpu.run_once(&format!("read back {}", image.name()), |d, cmd| {
        barrier(
            d,
            cmd,
            image_barrier(
                image,
                range,
                all,
                (
                    vk::PipelineStageFlags2::COPY,
                    vk::AccessFlags2::TRANSFER_READ,
                    vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                ),
            ),
        );
        // SAFETY: `cmd` is the recording command buffer `run_once` handed to this closure; the
        // barrier before moved the layer to TRANSFER_SRC_OPTIMAL; `layer` exists (checked above)
        // and `readback` holds exactly its tightly packed texels (`tight_size`); both are alive
        // until `run_once` has waited.
        unsafe {
            d.cmd_copy_image_to_buffer(
                cmd,
                image.raw(),
                vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                readback.raw(),
                &[copy_region(image, layer)],
            )
        };
        barrier(
            d,
            cmd,
            image_barrier(
                image,
                range,
                (
                    vk::PipelineStageFlags2::COPY,
                    vk::AccessFlags2::TRANSFER_READ,
                    vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                ),
                all,
            ),
        );
        let to_host = [vk::MemoryBarrier2::default()
            .src_stage_mask(vk::PipelineStageFlags2::COPY)
            .src_access_mask(vk::AccessFlags2::TRANSFER_WRITE)
            .dst_stage_mask(vk::PipelineStageFlags2::HOST)
            .dst_access_mask(vk::AccessFlags2::HOST_READ)];
        // SAFETY: `cmd` is the recording command buffer `run_once` handed to this closure; the
        // dependency info borrows `to_host`, a local alive for the call.
        unsafe {
            d.cmd_pipeline_barrier2(
                cmd,
                &vk::DependencyInfo::default().memory_barriers(&to_host),
            )
        };
    })?;
    read_mapped(&readback)
}

/// Copies the contents of a host-visible buffer (after the GPU wrote it and the
/// submission finished).
pub fn read_mapped(buffer: &Buffer) -> Result<Vec<u8>> {
    buffer
        .mapped()
        .map(<[u8]>::to_vec)
        .ok_or_else(|| DeviceError::InvalidDescription {
            name: buffer.name().into(),
            reason: "buffer is not host-visible".into(),
        })
}

/// Reads a device-local buffer back to the CPU. All prior work must have
/// been submitted; the copy waits for it.
pub fn read_buffer(gpu: &Gpu, buffer: &Buffer) -> Result<Vec<u8>> {
    let readback = Buffer::new(
        gpu,
        &format!("{}.readback", buffer.name()),
        buffer.size(),
        vk::BufferUsageFlags::TRANSFER_DST,
        Memory::GpuToCpu,
    )?;
    gpu.run_once(&format!("read back {}", buffer.name()), |d, cmd| {
        let before = [vk::MemoryBarrier2::default()
            .src_stage_mask(vk::PipelineStageFlags2::ALL_COMMANDS)
            .src_access_mask(vk::AccessFlags2::MEMORY_WRITE)
            .dst_stage_mask(vk::PipelineStageFlags2::COPY)
            .dst_access_mask(vk::AccessFlags2::TRANSFER_READ)];
        // SAFETY: `cmd` is the recording command buffer `run_once` handed to this closure; the
        // dependency info borrows `before`, a local alive for the call.
        unsafe {
            d.cmd_pipeline_barrier2(cmd, &vk::DependencyInfo::default().memory_barriers(&before))
        };
        let region = [vk::BufferCopy {
            src_offset: 0,
            dst_offset: 0,
            size: buffer.size(),
        }];
        // SAFETY: `cmd` is the recording command buffer `run_once` handed to this closure;
        // `buffer` and `readback` both hold `buffer.size()` bytes, the size of the region, and are
        // alive until `run_once` has waited.
        unsafe { d.cmd_copy_buffer(cmd, buffer.raw(), readback.raw(), &region) };
        let after = [vk::MemoryBarrier2::default()
            .src_stage_mask(vk::PipelineStageFlags2::COPY)
            .src_access_mask(vk::AccessFlags2::TRANSFER_WRITE)
            .dst_stage_mask(vk::PipelineStageFlags2::HOST)
            .dst_access_mask(vk::AccessFlags2::HOST_READ)];
        // SAFETY: `cmd` is the recording command buffer `run_once` handed to this closure; the
        // dependency info borrows `after`, a local alive for the call.
        unsafe {
            d.cmd_pipeline_barrier2(cmd, &vk::DependencyInfo::default().memory_barriers(&after))
        };
    })?;
    read_mapped(&readback)
}
