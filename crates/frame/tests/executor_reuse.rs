//! The executor reuses last frame's plan on the GPU (lavapipe, validation
//! on): frames with an unchanged graph count as reused and still run their
//! own closures against their own imports; a changed graph counts as
//! compiled; with reuse off every frame compiles. Each pass's GPU time
//! runs from its start to the next pass's start.

use ash::vk;
use penumbra_device::{Buffer, DeviceOptions, Gpu, Memory};
use penumbra_frame::execute::{Executor, ExecutorOptions, PlanStats};
use penumbra_frame::{Access, BufferDesc, Graph, ImportedBuffer, ResourceState};

/// Fills a transient of `words` u32s with `value` and copies it into the
/// host-visible `readback`.
fn frame(readback: &Buffer, words: u64, value: u32) -> Graph<'static> {
    let bytes = words * 4;
    let mut g = Graph::new();
    let scratch = g.create_buffer("scratch", BufferDesc::new(bytes));
    let host = g.import_buffer(
        "readback",
        BufferDesc::new(readback.size()),
        ImportedBuffer {
            raw: readback.raw(),
            initial: ResourceState::Undefined,
            final_state: Some(Access::HostRead.into()),
        },
    );
    let mut p = g.add_pass("fill");
    let scratch = p.write(scratch, Access::TransferDst);
    p.record(move |ctx| {
        // SAFETY: the buffer is the pass's declared transfer destination,
        // `bytes` is its size and a multiple of 4.
        unsafe {
            ctx.device
                .cmd_fill_buffer(ctx.cmd, ctx.buffer(scratch)?, 0, bytes, value)
        };
        Ok(())
    });
    let mut p = g.add_pass("copy out");
    p.read(scratch, Access::TransferSrc);
    let host = p.write(host, Access::TransferDst);
    p.side_effect();
    p.record(move |ctx| {
        let region = vk::BufferCopy::default().size(bytes);
        // SAFETY: both buffers are the pass's declared transfer source and
        // destination, each at least `bytes` long.
        unsafe {
            ctx.device
                .cmd_copy_buffer(ctx.cmd, ctx.buffer(scratch)?, ctx.buffer(host)?, &[region])
        };
        Ok(())
    });
    g
}

fn first_word(buffer: &Buffer) -> u32 {
    let bytes = buffer.mapped().expect("a host-visible buffer");
    u32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]])
}

#[test]
fn executor_counts_reused_and_compiled_plans() {
    let gpu = Gpu::new(&DeviceOptions::validated()).expect("a validated Vulkan device");
    let readbacks: Vec<Buffer> = (0..2)
        .map(|i| {
            Buffer::new(
                &gpu,
                &format!("readback {i}"),
                1024,
                vk::BufferUsageFlags::TRANSFER_DST,
                Memory::GpuToCpu,
            )
            .unwrap()
        })
        .collect();
    let mut executor = Executor::new(&gpu, ExecutorOptions::default()).unwrap();
    assert_eq!(executor.plan_stats(), PlanStats::default());
    // (scratch size in words, expected counts after the frame). Each frame
    // writes its own value into its own slot's readback buffer.
    let frames = [
        (64, (1, 0)),
        (64, (1, 1)),
        (64, (1, 2)),
        (128, (2, 2)), // a transient's size changed: compiled again
        (128, (2, 3)),
        (64, (3, 3)),
    ];
    for (i, (words, (compiled, reused))) in frames.into_iter().enumerate() {
        let value = 0x1000 + i as u32;
        let slot = i % readbacks.len();
        let submission = executor
            .execute(frame(&readbacks[slot], words, value))
            .unwrap();
        assert_eq!(submission.slot, slot);
        assert_eq!(
            executor.plan_stats(),
            PlanStats { compiled, reused },
            "after frame {i}"
        );
        executor.wait(submission).unwrap();
        assert_eq!(
            first_word(&readbacks[slot]),
            value,
            "frame {i} did not run its own closures into its own import"
        );
    }
    executor.finish().unwrap();
    let reused: Vec<bool> = executor
        .profile()
        .frames
        .iter()
        .map(|f| f.cpu.plan_reused)
        .collect();
    assert_eq!(reused, [false, true, true, false, true, false]);

    let mut no_reuse = Executor::new(
        &gpu,
        ExecutorOptions {
            reuse_plans: false,
            ..ExecutorOptions::default()
        },
    )
    .unwrap();
    for i in 0..3 {
        let submission = no_reuse.execute(frame(&readbacks[i % 2], 64, 7)).unwrap();
        no_reuse.wait(submission).unwrap();
    }
    no_reuse.finish().unwrap();
    assert_eq!(
        no_reuse.plan_stats(),
        PlanStats {
            compiled: 3,
            reused: 0
        }
    );
    let messages = gpu.validation_log().messages();
    assert!(messages.is_empty(), "validation messages: {messages:?}");
}

/// Passes share the timestamps at their boundaries (n + 1 per frame): every
/// pass has a GPU time, and each starts where the one before it ended.
#[test]
fn each_pass_is_timed_from_its_start_to_the_next() {
    let gpu = Gpu::new(&DeviceOptions::validated()).expect("a validated Vulkan device");
    if gpu.info().limits.timestamp_valid_bits == 0 {
        eprintln!("skipped: the queue has no timestamps");
        return;
    }
    let readback = Buffer::new(
        &gpu,
        "readback",
        1024,
        vk::BufferUsageFlags::TRANSFER_DST,
        Memory::GpuToCpu,
    )
    .unwrap();
    let mut executor = Executor::new(&gpu, ExecutorOptions::default()).unwrap();
    for _ in 0..3 {
        let submission = executor.execute(frame(&readback, 64, 1)).unwrap();
        executor.wait(submission).unwrap();
    }
    executor.finish().unwrap();
    let profile = executor.profile();
    assert_eq!(profile.frames.len(), 3);
    for f in &profile.frames {
        let names: Vec<&str> = f.passes.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(names, ["fill", "copy out"]);
        let start = |i: usize| f.passes[i].gpu_start_ms.expect("a start timestamp");
        let time = |i: usize| f.passes[i].gpu_ms.expect("a GPU time");
        assert!(time(0) >= 0.0 && time(1) >= 0.0);
        assert!(
            (start(0) + time(0) - start(1)).abs() < 1e-6,
            "the second pass starts where the first ends: {f:?}"
        );
    }
    let messages = gpu.validation_log().messages();
    assert!(messages.is_empty(), "validation messages: {messages:?}");
}
