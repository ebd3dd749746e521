//! Soak run (benchmark mode, not a test): 1000 frames with validation and
//! synchronization validation on, the settings, the camera and the
//! resolution changing every few frames (`penumbra_passes::soak`, which the
//! test suite's 200-frame soak shares). GPU memory (gpu-allocator), live
//! allocations and host memory must stay flat after the first 300 frames,
//! with zero validation messages.
//!
//! `cargo bench -p penumbra-passes --bench soak` (`SOAK_FRAMES=N` to change the length)

use penumbra_device::{DeviceOptions, Gpu};
use penumbra_passes::soak::{self, SoakConfig};
use penumbra_passes::Renderer;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let frames: usize = std::env::var("SOAK_FRAMES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1000);
    let gpu = Gpu::new(&DeviceOptions::validated())?;
    let scene = soak::scene()?;
    let mut renderer = Renderer::new(&gpu, &scene)?;
    let report = soak::run(&mut renderer, &scene, &SoakConfig::bench(frames), |s| {
        println!(
            "frame {:>5}: GPU {:>7} KiB in {} allocations, host {} KiB, {} validation messages",
            s.frames,
            s.gpu_bytes / 1024,
            s.allocations,
            s.host_kib,
            s.validation_messages
        );
    })?;
    println!(
        "soak: {frames} frames, {} settings changes, memory flat (baseline GPU {} KiB in {} allocations), zero validation messages",
        report.rounds,
        report.baseline.gpu_bytes / 1024,
        report.baseline.allocations
    );
    Ok(())
}
