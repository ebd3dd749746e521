//! Where screen-space occlusion fails, swept and recorded for the benchmark
//! report: noise over a softly occluded floor against the sample count
//! (with and without the blur), and thin occluders, where the depth
//! buffer's assumption that everything seen is solid behind itself makes
//! a rod look like a wall, against the rod's thickness (error against the
//! ray-traced reference).

use glam::Vec3;
use penumbra_passes::ao::{AoMethod, AoSettings};
use penumbra_passes::scene::{Camera, Scene};
use penumbra_passes::{FrameCapture, Renderer};
use penumbra_reference::{AoParams, Reference, Request};
use penumbra_tests::scenes::{cuboid, ground, scene};
use penumbra_tests::sweeps::{self, Sweep};
use penumbra_tests::{assert_no_validation_messages, validated_gpu};

const SIZE: u32 = 128;

fn capture(renderer: &mut Renderer, camera: &Camera, ao: AoSettings) -> FrameCapture {
    penumbra_tests::capture_ao(renderer, camera, &ao, SIZE)
}

/// A unit box on a floor, seen from above at 45°: the floor beside the box
/// is partly occluded, smoothly in the exact answer.
fn box_on_floor() -> Scene {
    let camera = Camera::looking_at(
        "above",
        Vec3::new(0.0, 2.2, 2.6),
        Vec3::new(0.0, 0.0, 0.7),
        0.9,
    );
    scene(
        vec![
            ground(40.0, 0),
            cuboid("box", Vec3::new(0.0, 0.5, 0.0), Vec3::splat(0.5), 0),
        ],
        vec![],
        camera,
    )
}

/// Noise: the RMS of each visibility's difference to the mean of its 5×5
/// neighbourhood, over floor pixels within the occlusion radius of the
/// box's side whose neighbourhood is floor too (there the exact visibility
/// varies slowly, so what remains is the estimator's noise).
fn noise(frame: &FrameCapture, radius: f32) -> f32 {
    let (w, h) = (frame.width as i32, frame.height as i32);
    let vis = frame.ambient_visibility.as_ref().unwrap();
    let floor = |x: i32, y: i32| {
        x >= 0
            && y >= 0
            && x < w
            && y < h
            && frame
                .world_position(x as u32, y as u32)
                .is_some_and(|p| p.y.abs() < 1e-3)
    };
    let (mut sum, mut count) = (0.0f32, 0usize);
    for y in 0..h {
        for x in 0..w {
            let Some(p) = frame.world_position(x as u32, y as u32) else {
                continue;
            };
            // The front face of the box is at z = 0.5.
            let beside = p.y.abs() < 1e-3 && p.x.abs() < 0.4 && (0.55..0.5 + radius).contains(&p.z);
            let inside = (-2..=2).all(|dy| (-2..=2).all(|dx| floor(x + dx, y + dy)));
            if !(beside && inside) {
                continue;
            }
            let mut mean = 0.0;
            for dy in -2..=2 {
                for dx in -2..=2 {
                    mean += vis[((y + dy) * w + x + dx) as usize];
                }
            }
            let d = vis[(y * w + x) as usize] - mean / 25.0;
            sum += d * d;
            count += 1;
        }
    }
    assert!(count > 200, "only {count} floor pixels beside the box");
    (sum / count as f32).sqrt()
}

/// With the blur, every method's noise beside the box is at most 0.02 from
/// 8 samples up; without it the stochastic estimators get less noisy with
/// more samples.
#[test]
fn occlusion_noise_against_sample_count() {
    let gpu = validated_gpu();
    let scene = box_on_floor();
    let camera = scene.cameras[0].clone();
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let mut sweep = Sweep::new(
        "ao-noise",
        "Occlusion noise beside a box against samples per pixel",
        "samples per pixel",
        "RMS deviation from the 5x5 local mean",
    )
    .with_log_x()
    .with_threshold(0.02);
    for method in AoMethod::ENABLED {
        let mut unblurred = Vec::new();
        for samples in [4, 8, 16, 32] {
            for blur in [true, false] {
                let ao = AoSettings {
                    method,
                    samples,
                    slices: (samples / 4).clamp(1, 4),
                    blur,
                    ..AoSettings::default()
                };
                let radius = ao.radius;
                let n = noise(&capture(&mut renderer, &camera, ao), radius);
                let series = format!("{}{}", method.name(), if blur { "" } else { ", no blur" });
                sweep.push(&series, samples.into(), n.into());
                eprintln!("{series}, {samples} samples: noise {n:.4}");
                if blur && samples >= 8 {
                    assert!(n <= 0.02, "{series}, {samples} samples: noise {n}");
                }
                if !blur {
                    unblurred.push(n);
                }
            }
        }
        if matches!(method, AoMethod::Hemisphere | AoMethod::Ssdo) {
            assert!(
                unblurred[3] < unblurred[0],
                "{}: 32 samples are not less noisy than 4: {unblurred:?}",
                method.name()
            );
        }
    }
    sweeps::record(&sweep);
    assert_no_validation_messages(&gpu);
}

/// Thin occluders: a vertical rod half the occlusion radius in front of a
/// wall. The exact occlusion it casts on the wall beside it shrinks with
/// its thickness; the screen-space estimate, which cannot see behind the
/// rod, takes it for a solid slab. The error is the mean |rendered − exact|
/// over wall pixels within the radius of the rod; up to a fifth of the
/// radius wide it stays at most 0.1 for every method (wider rods are
/// swept and recorded, not judged: there the slab guess is nearly right
/// in front and wrong behind, depending on the method).
#[test]
fn thin_occluders_against_thickness() {
    let gpu = validated_gpu();
    let ao_radius = AoSettings::default().radius;
    let mut sweep = Sweep::new(
        "ao-thin-occluders",
        "Thin occluders: wall error beside a rod R/2 in front of it, against the rod's width",
        "rod width (m)",
        "mean |visibility - exact| on the wall",
    )
    .with_log_x()
    .with_threshold(0.1);
    for width in [0.02f32, 0.05, 0.1, 0.2] {
        let rod_z = 0.5 * ao_radius + width * 0.5;
        let camera = Camera::looking_at(
            "front",
            Vec3::new(0.3, 0.0, 3.0),
            Vec3::new(0.0, 0.0, 0.0),
            0.8,
        );
        let scene = scene(
            vec![
                // The wall: a thin slab whose front face is z = 0.
                cuboid(
                    "wall",
                    Vec3::new(0.0, 0.0, -0.05),
                    Vec3::new(10.0, 10.0, 0.05),
                    0,
                ),
                cuboid(
                    "rod",
                    Vec3::new(0.0, 0.0, rod_z),
                    Vec3::new(width * 0.5, 3.0, width * 0.5),
                    0,
                ),
            ],
            vec![],
            camera.clone(),
        );
        let reference = Reference::new(&scene).unwrap();
        let mut renderer = Renderer::new(&gpu, &scene).unwrap();
        for method in AoMethod::ENABLED {
            let ao = AoSettings {
                method,
                ..AoSettings::default()
            };
            let frame = capture(&mut renderer, &camera, ao);
            let request = Request {
                ambient: Some(AoParams::new(ao_radius).with_samples_per_axis(12)),
                ..Request::default()
            };
            let exact = reference
                .evaluate(&frame, &request)
                .unwrap()
                .ambient
                .unwrap()
                .visibility;
            let rendered = frame.ambient_visibility.as_ref().unwrap();
            let (mut sum, mut count) = (0.0f32, 0usize);
            for (i, (r, e)) in rendered.iter().zip(&exact).enumerate() {
                let Some(p) = frame.world_position(i as u32 % SIZE, i as u32 / SIZE) else {
                    continue;
                };
                if p.z.abs() < 1e-3 && p.x.abs() < ao_radius && e.is_finite() {
                    sum += (r - e).abs();
                    count += 1;
                }
            }
            assert!(count > 500, "only {count} wall pixels near the rod");
            let error = sum / count as f32;
            eprintln!("{}, rod {width} m: wall error {error:.4}", method.name());
            sweep.push(method.name(), width.into(), error.into());
            if width <= 0.2 * ao_radius {
                assert!(
                    error <= 0.1,
                    "{}, rod {width} m: wall error {error}",
                    method.name()
                );
            }
        }
    }
    sweeps::record(&sweep);
    assert_no_validation_messages(&gpu);
}
