//! Soak runs: many frames with the settings changing every few frames
//! (shadow filters, cascades, AO methods, resolution, atlas budget, light
//! sizes and the camera, which changes every light's tile size and which
//! point-light faces are drawn), checking that GPU memory (gpu-allocator's
//! report), live allocations and host memory stay flat once every
//! combination has been seen, with no validation message.
//!
//! The 1000-frame benchmark (`benches/soak.rs`) and the test suite's short
//! run share this module, so both churn the same way and judge by the same
//! rule: every sample after the warm-up must stay within a slack of the
//! largest footprint sampled during it.
//!
//! The schedule repeats every [`PERIOD_ROUNDS`] rounds. A warm-up of at least
//! one period has seen every combination, so a renderer that caches by
//! descriptor has reached its peak; growth after that is a leak.

use crate::ao::{AoMethod, AoSettings};
use crate::scene::{Camera, Light, LightKind, Scene};
use crate::shadow::{CascadeFit, ShadowFilter, ShadowSettings};
use crate::{CaptureTarget, PassesError, RenderSettings, Renderer};
use glam::Vec3;

/// Rounds after which the settings schedule repeats.
pub const PERIOD_ROUNDS: usize = 20;

/// How long a soak runs, how it churns and what growth it tolerates.
#[derive(Debug, Clone, PartialEq)]
pub struct SoakConfig {
    /// Frames to render.
    pub frames: usize,
    /// Frames rendered with the same settings before the next round's.
    pub frames_per_round: usize,
    /// Output sizes cycled through; the count must divide [`PERIOD_ROUNDS`]
    /// so that the schedule keeps its period.
    pub sizes: Vec<(u32, u32)>,
    /// Take a sample (after waiting for the GPU) every this many frames, and
    /// after the last frame.
    pub sample_every: usize,
    /// Frames whose samples set the baseline; at least one period
    /// (`PERIOD_ROUNDS * frames_per_round`) so that every combination is in it.
    pub warmup_frames: usize,
    /// Capture the display image every this many frames (0: never), so
    /// capture buffers churn too.
    pub capture_every: usize,
    /// What a sample after the warm-up may exceed the baseline by.
    pub slack: Slack,
}

/// Tolerated growth over the warm-up's largest sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Slack {
    /// GPU bytes, as a fraction of the baseline.
    pub gpu_fraction: f64,
    /// Live allocations, as a count.
    pub allocations: usize,
    /// Host resident memory: a fraction of the baseline plus this many KiB
    /// (the allocator and the driver keep freed host pages for reuse).
    pub host_fraction: f64,
    /// See [`Self::host_fraction`].
    pub host_kib: u64,
}

impl SoakConfig {
    /// The benchmark's run: `frames` frames (1000 by default) at up to
    /// 512x256, three frames per round, a warm-up of five periods.
    pub fn bench(frames: usize) -> Self {
        Self {
            frames,
            frames_per_round: 3,
            sizes: vec![(128, 128), (256, 144), (320, 240), (512, 256)],
            sample_every: 100,
            warmup_frames: 300,
            capture_every: 7,
            slack: Slack {
                gpu_fraction: 0.1,
                allocations: 4,
                host_fraction: 0.1,
                host_kib: 8192,
            },
        }
    }

    /// The test suite's run: 200 small frames, a new round every second
    /// frame (100 settings changes), a warm-up of one period and samples
    /// every 10 frames.
    pub fn short() -> Self {
        Self {
            frames: 200,
            frames_per_round: 2,
            sizes: vec![(128, 128), (96, 64)],
            sample_every: 10,
            warmup_frames: PERIOD_ROUNDS * 2,
            capture_every: 7,
            // Measured here: live allocations repeat exactly from period to
            // period; GPU bytes at the same point of the schedule vary by up
            // to 0.7% (tile sizes follow the depth range read back from the
            // frame in flight, which depends on timing).
            slack: Slack {
                gpu_fraction: 0.02,
                allocations: 2,
                host_fraction: 0.1,
                host_kib: 16384,
            },
        }
    }
}

/// One measurement, taken with the GPU idle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sample {
    /// Frames rendered so far.
    pub frames: usize,
    /// Bytes allocated through gpu-allocator.
    pub gpu_bytes: u64,
    /// Live gpu-allocator allocations.
    pub allocations: usize,
    /// Host resident memory in KiB (0 where unknown).
    pub host_kib: u64,
    /// Validation messages recorded so far.
    pub validation_messages: usize,
}

/// What a finished soak saw.
#[derive(Debug, Clone, PartialEq)]
pub struct SoakReport {
    /// Every sample, in order.
    pub samples: Vec<Sample>,
    /// The largest footprint sampled during the warm-up (field by field).
    pub baseline: Sample,
    /// Settings changes (rounds) rendered.
    pub rounds: usize,
}

/// Why a soak failed.
#[derive(Debug, thiserror::Error)]
pub enum SoakError {
    /// Rendering failed.
    #[error("frame {frame}: {source}")]
    Render {
        /// The frame (0-based).
        frame: usize,
        /// The renderer's error (boxed: it is large, and soaks fail rarely).
        source: Box<PassesError>,
    },
    /// GPU memory grew past the baseline and its slack.
    #[error("GPU memory grew after {frames} frames: {bytes} bytes > baseline {baseline} (+{slack} allowed)")]
    GpuMemoryGrew {
        /// Frames rendered at the sample.
        frames: usize,
        /// Bytes at the sample.
        bytes: u64,
        /// The warm-up's largest.
        baseline: u64,
        /// Allowed growth in bytes.
        slack: u64,
    },
    /// Live allocations grew past the baseline and its slack.
    #[error(
        "allocations grew after {frames} frames: {count} > baseline {baseline} (+{slack} allowed)"
    )]
    AllocationsGrew {
        /// Frames rendered at the sample.
        frames: usize,
        /// Live allocations at the sample.
        count: usize,
        /// The warm-up's largest.
        baseline: usize,
        /// Allowed growth.
        slack: usize,
    },
    /// Host memory grew past the baseline and its slack.
    #[error("host memory grew after {frames} frames: {kib} KiB > baseline {baseline} KiB (+{slack} KiB allowed)")]
    HostMemoryGrew {
        /// Frames rendered at the sample.
        frames: usize,
        /// Resident KiB at the sample.
        kib: u64,
        /// The warm-up's largest.
        baseline: u64,
        /// Allowed growth in KiB.
        slack: u64,
    },
    /// The validation layer reported something.
    #[error("{count} validation message(s) after {frames} frames; first: {first}")]
    Validation {
        /// Frames rendered at the sample.
        frames: usize,
        /// Messages recorded.
        count: usize,
        /// The first message's id and text.
        first: String,
    },
    /// The configuration cannot judge flatness.
    #[error("invalid soak configuration: {0}")]
    Config(String),
}

/// The soak scene: the built-in `bench` scene (a sun, so cascades) plus a
/// point light (cube-map faces) and a spot light near its objects, and four
/// cameras: the scene's two and two close to the local lights' receivers,
/// so the lights' tiles change size as the camera changes.
pub fn scene() -> Result<Scene, PassesError> {
    let mut scene = Scene::builtin("bench")?;
    scene.lights.push(Light {
        name: "soak point".into(),
        kind: LightKind::Point {
            position: Vec3::new(1.5, 2.5, 2.0),
            range: Some(12.0),
        },
        color: Vec3::new(1.0, 0.9, 0.7),
        intensity: 8.0,
        source_radius: 0.1,
    });
    scene.lights.push(Light {
        name: "soak spot".into(),
        kind: LightKind::Spot {
            position: Vec3::new(-3.0, 5.0, -2.0),
            direction: Vec3::new(0.4, -1.0, 0.3).normalize(),
            range: Some(15.0),
            inner_cone: 0.4,
            outer_cone: 0.7,
        },
        color: Vec3::new(0.8, 0.9, 1.0),
        intensity: 20.0,
        source_radius: 0.15,
    });
    let fov = 0.9;
    scene.cameras.push(Camera::looking_at(
        "soak near point",
        Vec3::new(4.0, 2.0, 5.0),
        Vec3::new(1.0, 0.5, 1.0),
        fov,
    ));
    scene.cameras.push(Camera::looking_at(
        "soak under spot",
        Vec3::new(2.0, 3.0, 3.0),
        Vec3::new(-2.0, 0.0, -1.0),
        fov,
    ));
    Ok(scene)
}

/// The settings and the camera (an index into the scene's cameras) of
/// `round`; every choice is a function of `round % PERIOD_ROUNDS`.
pub fn round_settings(
    round: usize,
    sizes: &[(u32, u32)],
    cameras: usize,
) -> (RenderSettings, usize) {
    let i = round % PERIOD_ROUNDS;
    let filters = [
        ShadowFilter::Off,
        ShadowFilter::Hard,
        ShadowFilter::Hw2x2,
        ShadowFilter::Poisson { taps: 16 },
        ShadowFilter::Pcss {
            blocker_taps: 16,
            filter_taps: 16,
            adaptive: true,
        },
    ];
    let mut shadows = ShadowSettings::with_filter(filters[i % filters.len()]);
    shadows.cascades.count = [1, 2, 4, 8][i % 4];
    shadows.cascades.fit = if i.is_multiple_of(2) {
        CascadeFit::Stable
    } else {
        CascadeFit::Tight
    };
    // The atlas budget and the lights' resolution and size change the tile
    // layout; i / 4 pairs each with all five filters over a period.
    shadows.atlas_size = [2048, 4096][(i / 4) % 2];
    shadows.resolution_scale = [1.0, 0.5, 2.0, 1.0, 0.75][i / 4];
    shadows.light_radius_scale = [1.0, 0.0, 2.0, 1.0, 0.5][i / 4];
    // The shadow history is made, resized and dropped with them.
    shadows.temporal = (i / 4) % 2 == 1;
    let ao = match i / 4 {
        0 => AoSettings::with_method(AoMethod::Hemisphere),
        // Accumulated over frames: the history is made, resized and
        // dropped as the sizes and settings change.
        1 => AoSettings {
            half_resolution: true,
            samples: 8,
            temporal: true,
            ..AoSettings::with_method(AoMethod::Disc)
        },
        2 => AoSettings {
            slices: 4,
            ..AoSettings::with_method(AoMethod::Horizon)
        },
        3 => AoSettings::with_method(AoMethod::Ssdo),
        // Without bent normals the AO chain uses its visibility-only layout.
        _ => AoSettings {
            bent_normals: false,
            blur: false,
            temporal: true,
            ..AoSettings::with_method(AoMethod::Hemisphere)
        },
    };
    let (width, height) = sizes[i % sizes.len()];
    let camera = if cameras == 0 { 0 } else { (i / 5) % cameras };
    (
        RenderSettings {
            width,
            height,
            shadows,
            ao,
            ..RenderSettings::default()
        },
        camera,
    )
}

/// Resident host memory in KiB (Linux), 0 elsewhere.
pub fn host_kib() -> u64 {
    std::fs::read_to_string("/proc/self/statm")
        .ok()
        .and_then(|s| {
            s.split_whitespace()
                .nth(1)
                .and_then(|v| v.parse::<u64>().ok())
        })
        .map_or(0, |pages| pages * 4)
}

/// Checks `sample`, taken after the warm-up, against `baseline`.
pub fn check(sample: &Sample, baseline: &Sample, slack: &Slack) -> Result<(), SoakError> {
    let gpu_slack = (baseline.gpu_bytes as f64 * slack.gpu_fraction) as u64;
    if sample.gpu_bytes > baseline.gpu_bytes + gpu_slack {
        return Err(SoakError::GpuMemoryGrew {
            frames: sample.frames,
            bytes: sample.gpu_bytes,
            baseline: baseline.gpu_bytes,
            slack: gpu_slack,
        });
    }
    if sample.allocations > baseline.allocations + slack.allocations {
        return Err(SoakError::AllocationsGrew {
            frames: sample.frames,
            count: sample.allocations,
            baseline: baseline.allocations,
            slack: slack.allocations,
        });
    }
    let host_slack = (baseline.host_kib as f64 * slack.host_fraction) as u64 + slack.host_kib;
    if sample.host_kib > baseline.host_kib + host_slack {
        return Err(SoakError::HostMemoryGrew {
            frames: sample.frames,
            kib: sample.host_kib,
            baseline: baseline.host_kib,
            slack: host_slack,
        });
    }
    Ok(())
}

/// Renders `config.frames` frames of `scene` with `renderer` (made from
/// that scene) on the churning schedule, calling `on_sample` with every
/// sample, and fails at the first sample that shows growth past the
/// warm-up's baseline or any validation message.
pub fn run(
    renderer: &mut Renderer,
    scene: &Scene,
    config: &SoakConfig,
    mut on_sample: impl FnMut(&Sample),
) -> Result<SoakReport, SoakError> {
    let period = PERIOD_ROUNDS * config.frames_per_round;
    if config.frames_per_round == 0 || config.sample_every == 0 {
        return Err(SoakError::Config(
            "frames_per_round and sample_every must be positive".into(),
        ));
    }
    if config.sizes.is_empty() || !PERIOD_ROUNDS.is_multiple_of(config.sizes.len()) {
        return Err(SoakError::Config(format!(
            "{} sizes do not divide the period of {PERIOD_ROUNDS} rounds",
            config.sizes.len()
        )));
    }
    if config.warmup_frames < period || config.warmup_frames >= config.frames {
        return Err(SoakError::Config(format!(
            "the warm-up ({} frames) must cover one period ({period} frames) and end before the run ({} frames)",
            config.warmup_frames, config.frames
        )));
    }
    if scene.cameras.is_empty() {
        return Err(SoakError::Config(format!(
            "scene `{}` has no camera",
            scene.name
        )));
    }
    let gpu = renderer.gpu().clone();
    let mut samples = Vec::new();
    let mut baseline = Sample {
        frames: 0,
        gpu_bytes: 0,
        allocations: 0,
        host_kib: 0,
        validation_messages: 0,
    };
    for frame in 0..config.frames {
        let round = frame / config.frames_per_round;
        let (settings, camera) = round_settings(round, &config.sizes, scene.cameras.len());
        let captures: &[CaptureTarget] =
            if config.capture_every > 0 && frame.is_multiple_of(config.capture_every) {
                &[CaptureTarget::Display]
            } else {
                &[]
            };
        let render = renderer
            .render(&scene.cameras[camera], &settings, captures)
            .and_then(|_| {
                // A sample waits for the GPU, so that deferred releases ran.
                let rendered = frame + 1;
                if rendered.is_multiple_of(config.sample_every) || rendered == config.frames {
                    renderer.finish()
                } else {
                    Ok(())
                }
            });
        render.map_err(|source| SoakError::Render {
            frame,
            source: Box::new(source),
        })?;
        let rendered = frame + 1;
        if !rendered.is_multiple_of(config.sample_every) && rendered != config.frames {
            continue;
        }
        let messages = gpu.validation_log().messages();
        let sample = Sample {
            frames: rendered,
            gpu_bytes: gpu.allocated_bytes(),
            allocations: gpu.live_allocations(),
            host_kib: host_kib(),
            validation_messages: messages.len(),
        };
        on_sample(&sample);
        samples.push(sample);
        if let Some(m) = messages.first() {
            return Err(SoakError::Validation {
                frames: rendered,
                count: messages.len(),
                first: format!("{}: {}", m.id_name, m.text),
            });
        }
        if rendered <= config.warmup_frames {
            baseline = Sample {
                frames: rendered,
                gpu_bytes: baseline.gpu_bytes.max(sample.gpu_bytes),
                allocations: baseline.allocations.max(sample.allocations),
                host_kib: baseline.host_kib.max(sample.host_kib),
                validation_messages: 0,
            };
        } else {
            check(&sample, &baseline, &config.slack)?;
        }
    }
    Ok(SoakReport {
        samples,
        baseline,
        rounds: config.frames.div_ceil(config.frames_per_round),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(frames: usize, gpu_bytes: u64, allocations: usize, host_kib: u64) -> Sample {
        Sample {
            frames,
            gpu_bytes,
            allocations,
            host_kib,
            validation_messages: 0,
        }
    }

    #[test]
    fn growth_past_the_slack_fails_and_within_it_passes() {
        let base = sample(40, 1000, 10, 100_000);
        let slack = Slack {
            gpu_fraction: 0.1,
            allocations: 2,
            host_fraction: 0.0,
            host_kib: 1000,
        };
        assert!(check(&sample(50, 1100, 12, 101_000), &base, &slack).is_ok());
        assert!(matches!(
            check(&sample(50, 1101, 10, 0), &base, &slack),
            Err(SoakError::GpuMemoryGrew { bytes: 1101, .. })
        ));
        assert!(matches!(
            check(&sample(50, 0, 13, 0), &base, &slack),
            Err(SoakError::AllocationsGrew { count: 13, .. })
        ));
        assert!(matches!(
            check(&sample(50, 0, 0, 101_001), &base, &slack),
            Err(SoakError::HostMemoryGrew { kib: 101_001, .. })
        ));
    }

    #[test]
    fn the_schedule_repeats_every_period_and_sees_every_filter_with_every_ao() {
        let sizes = [(128, 128), (96, 64)];
        let mut pairs = std::collections::HashSet::new();
        for round in 0..PERIOD_ROUNDS {
            let (a, ca) = round_settings(round, &sizes, 4);
            let (b, cb) = round_settings(round + PERIOD_ROUNDS, &sizes, 4);
            assert_eq!((a.clone(), ca), (b, cb), "round {round}");
            a.shadows.validate().unwrap();
            a.ao.validate().unwrap();
            pairs.insert((format!("{:?}", a.shadows.filter), format!("{:?}", a.ao)));
        }
        // Five filters; each AO variant meets four of them (20 rounds).
        assert_eq!(pairs.len(), PERIOD_ROUNDS);
        let (r0, _) = round_settings(0, &sizes, 4);
        let (r1, _) = round_settings(1, &sizes, 4);
        assert_ne!(r0, r1, "consecutive rounds differ");
    }
}
