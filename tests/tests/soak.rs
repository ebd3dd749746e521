//! The short soak: 200 frames at 128x128 and 96x64 with validation on and
//! the settings changing every second frame (shadow filters, cascades,
//! AO methods and layouts, resolution, atlas budget, light sizes, the
//! camera), sharing the schedule and the judgement of the 1000-frame soak
//! benchmark (`penumbra_passes::soak`). After a warm-up of one period of
//! the schedule, GPU memory and live allocations must not exceed the
//! warm-up's largest sample at all, and host memory only by a little.

use penumbra_passes::soak::{self, SoakConfig};
use penumbra_passes::Renderer;
use penumbra_tests::{assert_no_validation_messages, validated_gpu};

#[test]
fn memory_and_allocations_stay_flat_over_200_frames_of_settings_churn() {
    let gpu = validated_gpu();
    let scene = soak::scene().expect("soak scene");
    let mut renderer = Renderer::new(&gpu, &scene).expect("renderer");
    let config = SoakConfig::short();
    let start = std::time::Instant::now();
    let report = soak::run(&mut renderer, &scene, &config, |s| {
        eprintln!(
            "frame {:>4} at {:>5.1} s: GPU {} bytes in {} allocations, host {} KiB",
            s.frames,
            start.elapsed().as_secs_f64(),
            s.gpu_bytes,
            s.allocations,
            s.host_kib
        );
    })
    .unwrap_or_else(|e| panic!("soak failed: {e}"));
    assert_no_validation_messages(&gpu);
    // The run judged what it claims: every sample taken, most of them after
    // the warm-up, over all the settings changes.
    assert_eq!(report.samples.len(), config.frames / config.sample_every);
    let judged = report
        .samples
        .iter()
        .filter(|s| s.frames > config.warmup_frames)
        .count();
    assert!(judged >= 10, "only {judged} samples after the warm-up");
    assert_eq!(report.rounds, 100);
    assert!(report.baseline.gpu_bytes > 0 && report.baseline.allocations > 0);
}
