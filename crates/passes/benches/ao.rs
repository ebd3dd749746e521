//! Ambient occlusion cost: `crevices` at 1280×720, median GPU milliseconds
//! of the AO passes (`ao.*`, plus SSDO's `lighting.direct`) per method,
//! sample count and resolution, after a warm-up, on one renderer. Columns:
//! the estimator pass, the two blur passes, the surface passes (packing at
//! full resolution; the downsample and upsample at half), SSDO's no-ambient
//! lighting pass, their sum, and the whole frame.
//!
//! `AO_BENCH_METHODS=horizon,ssdo` and `AO_BENCH_SAMPLES=8,16` restrict the sweep.
//!
//! `cargo bench -p penumbra-passes --bench ao` (`AO_BENCH_FRAMES=N` for more
//! frames per configuration; default 10).

use penumbra_device::{DeviceOptions, Gpu};
use penumbra_frame::profile::Profile;
use penumbra_passes::ao::{AoMethod, AoSettings};
use penumbra_passes::scene::Scene;
use penumbra_passes::{RenderSettings, Renderer};

/// Sum of the medians of the passes that belong to ambient occlusion.
fn ao_ms(profile: &Profile) -> f64 {
    profile
        .summary()
        .into_iter()
        .filter(|s| s.name.starts_with("ao.") || s.name == "lighting.direct")
        .filter_map(|s| s.gpu_ms_median)
        .sum::<f64>()
        + 0.0
}

/// Median GPU time of the pass `name`.
fn pass_ms(profile: &Profile, name: &str) -> Option<f64> {
    profile
        .summary()
        .into_iter()
        .find(|s| s.name == name)
        .and_then(|s| s.gpu_ms_median)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let frames: usize = std::env::var("AO_BENCH_FRAMES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(10);
    let gpu = Gpu::new(&DeviceOptions::default())?;
    let scene = Scene::builtin("crevices")?;
    let mut renderer = Renderer::new(&gpu, &scene)?;
    let camera = &scene.cameras[0];
    println!("device: {} ({})", gpu.info().name, gpu.info().driver_info);
    println!("scene: crevices, 1280x720, median of {frames} frames after 3 warm-up frames");
    println!(
        "{:<11} {:>7} {:>5} {:>8} {:>8} {:>9} {:>8} {:>8} {:>9}",
        "method", "samples", "res", "main ms", "blur ms", "resample", "direct", "ao ms", "frame ms"
    );
    let list = |var: &str| -> Option<Vec<String>> {
        std::env::var(var)
            .ok()
            .map(|v| v.split(',').map(|s| s.trim().to_string()).collect())
    };
    let methods: Vec<AoMethod> = match list("AO_BENCH_METHODS") {
        Some(names) => AoMethod::ENABLED
            .into_iter()
            .filter(|m| names.iter().any(|n| n == m.name()))
            .collect(),
        None => AoMethod::ENABLED.to_vec(),
    };
    let sample_counts: Vec<u32> = list("AO_BENCH_SAMPLES")
        .map(|v| v.iter().filter_map(|s| s.parse().ok()).collect())
        .unwrap_or_else(|| vec![8, 16, 32, 64]);
    let mut configs = vec![(AoMethod::Off, 16, false)];
    for &method in &methods {
        for &samples in &sample_counts {
            for half in [false, true] {
                configs.push((method, samples, half));
            }
        }
    }
    for (method, samples, half) in configs {
        let settings = RenderSettings {
            width: 1280,
            height: 720,
            ao: AoSettings {
                method,
                samples,
                half_resolution: half,
                ..AoSettings::default()
            },
            ..RenderSettings::default()
        };
        for _ in 0..3 {
            renderer.render(camera, &settings, &[])?;
        }
        renderer.finish()?;
        renderer.executor_mut().clear_profile();
        for _ in 0..frames {
            renderer.render(camera, &settings, &[])?;
        }
        renderer.finish()?;
        let profile = renderer.executor().profile();
        let mut totals: Vec<f64> = profile
            .frames
            .iter()
            .map(|f| f.passes.iter().filter_map(|p| p.gpu_ms).sum())
            .collect();
        let frame_ms = penumbra_frame::profile::median(&mut totals).unwrap_or(f64::NAN);
        let ms = |names: &[&str]| -> f64 {
            names
                .iter()
                .filter_map(|n| pass_ms(&profile, n))
                .sum::<f64>()
                + 0.0 // an empty sum is -0.0
        };
        println!(
            "{:<11} {:>7} {:>5} {:>8.2} {:>8.2} {:>9.2} {:>8.2} {:>8.2} {:>9.2}",
            method.name(),
            if method == AoMethod::Off {
                "-".to_string()
            } else {
                samples.to_string()
            },
            if half { "half" } else { "full" },
            ms(&["ao.ssao", "ao.ssdo"]),
            ms(&["ao.blur.x", "ao.blur.y"]),
            ms(&["ao.downsample", "ao.upsample"]),
            ms(&["lighting.direct"]),
            ao_ms(&profile),
            frame_ms
        );
    }
    Ok(())
}
