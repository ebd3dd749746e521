//! Binding resources into memory blocks at caller-given offsets, and other
//! caller-given ranges, on the real device with validation on: what would
//! let a resource reach memory it does not own is refused with an error that
//! names it, and nothing reaches the driver.

use penumbra_device::ash::vk;
use penumbra_device::pipeline::compute_pipeline;
use penumbra_device::transfer::upload_image;
use penumbra_device::{
    BindProblem, Buffer, DeviceError, DeviceOptions, Gpu, Image, ImageInfo, MemoryBlock,
    PipelineCache, PipelineLayout, ShaderCompiler, ShaderSources, ShaderStage,
};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::Arc;

fn gpu() -> Gpu {
    Gpu::new(&DeviceOptions::validated()).expect("a Vulkan 1.3 device with validation")
}

fn assert_clean(gpu: &Gpu) {
    let messages = gpu.validation_log().messages();
    assert!(messages.is_empty(), "validation messages: {messages:#?}");
}

fn problem(result: penumbra_device::Result<()>, resource: &str) -> BindProblem {
    match result {
        Err(DeviceError::Bind {
            name,
            block,
            problem,
        }) => {
            assert_eq!(name, resource);
            assert_eq!(block, "test block");
            problem
        }
        other => panic!("expected a refused binding of `{resource}`, got {other:?}"),
    }
}

#[test]
fn misaligned_oversize_and_repeated_bindings_are_refused() {
    let gpu = gpu();
    let info = ImageInfo::d2(
        vk::Format::R8G8B8A8_UNORM,
        64,
        64,
        vk::ImageUsageFlags::SAMPLED | vk::ImageUsageFlags::COLOR_ATTACHMENT,
    );
    let (image, req) = Image::unbound(&gpu, "probe image", info).unwrap();
    assert!(
        req.alignment > 1,
        "the device needs no image alignment: {req:?}"
    );
    let block = MemoryBlock::new(
        &gpu,
        "test block",
        4 * req.size,
        req.alignment,
        req.memory_type_bits,
    )
    .unwrap();

    // One byte off the alignment.
    assert!(matches!(
        problem(image.bind(&block, req.alignment + 1), "probe image"),
        BindProblem::Misaligned { alignment, .. } if alignment == req.alignment
    ));
    // Aligned, but the image would end one alignment step past the block.
    let past = block.size() - req.size + req.alignment;
    assert_eq!(
        problem(image.bind(&block, past), "probe image"),
        BindProblem::OutOfRange {
            offset: past,
            size: req.size,
            block_size: block.size(),
        }
    );
    // The last offset that fits is accepted, and only once.
    let last = (block.size() - req.size) / req.alignment * req.alignment;
    image.bind(&block, last).unwrap();
    assert_eq!(
        problem(image.bind(&block, 0), "probe image"),
        BindProblem::AlreadyBound
    );

    let buffer = Buffer::unbound(
        &gpu,
        "probe buffer",
        256,
        vk::BufferUsageFlags::STORAGE_BUFFER,
    )
    .unwrap();
    assert!(matches!(
        problem(buffer.bind(&block, block.size()), "probe buffer"),
        BindProblem::OutOfRange { .. }
    ));
    // Aliasing the image's memory is allowed: that is what blocks are for.
    buffer.bind(&block, 0).unwrap();

    // A resource whose memory is its own cannot be bound again.
    let owned = Image::new(&gpu, "owned image", info).unwrap();
    assert_eq!(
        problem(owned.bind(&block, 0), "owned image"),
        BindProblem::AlreadyBound
    );
    drop(owned);
    gpu.wait_idle().unwrap();

    // Dropping the block does not free memory that resources are bound to.
    let with_block = gpu.live_allocations();
    drop(block);
    gpu.wait_idle().unwrap();
    assert_eq!(gpu.live_allocations(), with_block);
    drop(image);
    drop(buffer);
    gpu.wait_idle().unwrap();
    assert_eq!(gpu.live_allocations(), with_block - 1);
    assert_clean(&gpu);
}

#[test]
fn upload_to_a_missing_layer_is_refused() {
    let gpu = gpu();
    let image = Image::new(
        &gpu,
        "one layer",
        ImageInfo::d2(
            vk::Format::R8G8B8A8_UNORM,
            4,
            4,
            vk::ImageUsageFlags::SAMPLED | vk::ImageUsageFlags::TRANSFER_DST,
        ),
    )
    .unwrap();
    let texels = [0u8; 4 * 4 * 4];
    match upload_image(&gpu, &image, 1, &texels) {
        Err(DeviceError::InvalidDescription { name, reason }) => {
            assert_eq!(name, "one layer");
            assert!(reason.contains("layer 1"), "{reason}");
        }
        other => panic!("expected the missing layer to be refused, got {other:?}"),
    }
    upload_image(&gpu, &image, 0, &texels).unwrap();
    assert_clean(&gpu);
}

#[test]
fn push_constants_past_the_layout_are_refused() {
    let gpu = gpu();
    let mut sources = ShaderSources::default();
    sources.insert(
        "push.comp",
        "#version 460\nlayout(local_size_x = 1) in;\n\
         layout(push_constant) uniform Push { vec4 v; } pc;\nvoid main() {}\n",
    );
    let compiler = ShaderCompiler::new(sources, None).expect("shaderc");
    let code = compiler
        .compile("push.comp", ShaderStage::Compute, &[])
        .expect("compute shader");
    let cache = PipelineCache::new(&gpu, None).unwrap();
    let layout = Arc::new(PipelineLayout::new(&gpu, "push.layout", &[], 16).unwrap());
    let pipeline = compute_pipeline(&gpu, &cache, "push", &layout, &code).unwrap();
    let mut refused = Vec::new();
    gpu.run_once("push constants", |d, cmd| {
        pipeline.bind(d, cmd);
        // Past the layout's 16 bytes, not a multiple of 4, and empty.
        for bytes in [&[0u8; 20][..], &[0u8; 6][..], &[][..]] {
            let pushed = catch_unwind(AssertUnwindSafe(|| pipeline.push_constants(d, cmd, bytes)));
            refused.push(pushed.is_err());
        }
        pipeline.push_constants(d, cmd, &[0u8; 16]);
    })
    .unwrap();
    assert_eq!(refused, [true, true, true]);
    assert_clean(&gpu);
}
