//! CPU cost per frame of building, compiling and recording a 20-pass and a
//! 100-pass graph on a real device (the executor: compile, transient reuse,
//! barriers, labels, timestamps, recording, submission). Each pass clears a
//! small colour attachment after sampling the previous pass's output, so
//! every pass carries a real layout transition. Medians over 200 frames
//! after a warm-up, each with the device idle (lavapipe's "GPU" threads
//! share the CPU cores with the recording thread), with the executor's
//! plan reuse off (every frame compiled) and on. The phases come from the
//! executor's own profile ([`penumbra_frame::profile::CpuPhases`]): build
//! (declaring the graph), compile (or reuse) with transients, record
//! (pool reset to command buffer end), and apart from the target, the
//! queue submission.
//!
//! Run: `cargo bench -p penumbra-frame --bench record`

use ash::vk;
use penumbra_device::{DeviceOptions, Gpu};
use penumbra_frame::execute::{Executor, ExecutorOptions};
use penumbra_frame::*;
use std::time::Instant;

fn frame(passes: usize) -> Graph<'static> {
    let mut g = Graph::new();
    let desc = ImageDesc::d2(vk::Format::R8G8B8A8_UNORM, 64, 64);
    let mut previous: Option<Handle<Image>> = None;
    for i in 0..passes {
        let image = g.create_image(format!("image{i}"), desc);
        let mut p = g.add_pass(format!("pass{i:03}"));
        if let Some(prev) = previous {
            p.read(prev, Access::FragmentShaderSampled);
        }
        let image = p.write(image, Access::ColorAttachmentWrite);
        p.record(move |ctx| {
            let attachment = [vk::RenderingAttachmentInfo::default()
                .image_view(ctx.image_view(image, None)?)
                .image_layout(ctx.layout(image)?)
                .load_op(vk::AttachmentLoadOp::CLEAR)
                .store_op(vk::AttachmentStoreOp::STORE)];
            let area = vk::Rect2D {
                offset: vk::Offset2D::default(),
                extent: vk::Extent2D {
                    width: 64,
                    height: 64,
                },
            };
            unsafe {
                ctx.device.cmd_begin_rendering(
                    ctx.cmd,
                    &vk::RenderingInfo::default()
                        .render_area(area)
                        .layer_count(1)
                        .color_attachments(&attachment),
                );
                ctx.device.cmd_end_rendering(ctx.cmd);
            }
            Ok(())
        });
        previous = Some(image);
    }
    if let Some(last) = previous {
        g.mark_output(last);
    }
    g
}

struct FakeSizer;
impl MemorySizer for FakeSizer {
    fn image_requirements(&self, d: &ImageDesc, _: vk::ImageUsageFlags) -> MemoryRequirement {
        MemoryRequirement {
            size: u64::from(d.extent.width * d.extent.height * 4),
            alignment: 4096,
            type_bits: 1,
        }
    }
    fn buffer_requirements(&self, d: &BufferDesc, _: vk::BufferUsageFlags) -> MemoryRequirement {
        MemoryRequirement {
            size: d.size,
            alignment: 256,
            type_bits: 1,
        }
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Medians over the timed frames of one run.
struct Run {
    build: f64,
    execute: f64,
    compile: f64,
    record: f64,
    submit: f64,
    reused: usize,
}

fn run(gpu: &Gpu, passes: usize, reuse_plans: bool) -> Result<Run, Box<dyn std::error::Error>> {
    let options = ExecutorOptions {
        reuse_plans,
        ..ExecutorOptions::default()
    };
    let mut executor = Executor::new(gpu, options)?;
    let mut build = Vec::new();
    let mut execute = Vec::new();
    for i in 0..260 {
        // Wait for the device to go idle outside the timed region: on
        // lavapipe the "GPU" runs on the same two CPU cores, and a frame
        // still executing would be timed as recording cost.
        executor.begin_frame()?;
        gpu.wait_idle()?;
        let start = Instant::now();
        let g = frame(passes);
        let built = Instant::now();
        executor.execute(g)?;
        let done = Instant::now();
        if i >= 60 {
            build.push((built - start).as_secs_f64() * 1e6);
            execute.push((done - built).as_secs_f64() * 1e6);
        }
    }
    executor.finish()?;
    let frames = &executor.profile().frames;
    let phase = |f: fn(&penumbra_frame::profile::CpuPhases) -> f64| {
        median(frames.iter().skip(20).map(|t| f(&t.cpu) * 1e3).collect())
    };
    Ok(Run {
        build: median(build),
        execute: median(execute),
        compile: phase(|c| c.compile_ms),
        record: phase(|c| c.record_ms),
        submit: phase(|c| c.submit_ms),
        reused: frames.iter().filter(|t| t.cpu.plan_reused).count(),
    })
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let gpu = Gpu::new(&DeviceOptions::default())?;
    println!("device: {} ({})", gpu.info().name, gpu.info().driver_info);
    for passes in [20usize, 100] {
        let compile: Vec<f64> = (0..200)
            .map(|_| {
                let g = frame(passes);
                let t = Instant::now();
                std::hint::black_box(g.compile(&FakeSizer).map(|p| p.passes.len()).ok());
                t.elapsed().as_secs_f64() * 1e6
            })
            .collect();
        println!(
            "{passes:>3} passes: compile alone (fake sizer) {:.1} µs",
            median(compile)
        );
        let target = if passes == 20 { 50 } else { 250 };
        for reuse in [false, true] {
            let r = run(&gpu, passes, reuse)?;
            println!(
                "{passes:>3} passes, plan reuse {}: build {:.1} + compile {:.1} + record {:.1} = {:.1} µs \
                 (target {target}); submit {:.1}; whole execute {:.1} µs; {} frames reused the plan",
                if reuse { "on " } else { "off" },
                r.build,
                r.compile,
                r.record,
                r.build + r.compile + r.record,
                r.submit,
                r.execute,
                r.reused
            );
        }
    }
    Ok(())
}
