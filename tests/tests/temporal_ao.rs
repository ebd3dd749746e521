//! Ambient occlusion accumulated over frames (`AoSettings::temporal`,
//! issue 19), with validation on: a few samples per frame converge under a
//! moving camera to the error of many; the first frame of a history, after
//! a reset or a resize, is exactly the plain estimate; a camera cut is no
//! worse than starting afresh; an object moving across the floor leaves no
//! ghost behind.

use glam::{Mat4, Vec3};
use penumbra_passes::ao::{AoMethod, AoSettings};
use penumbra_passes::scene::{Camera, Scene};
use penumbra_passes::{CaptureTarget, FrameCapture, RenderSettings, Renderer};
use penumbra_reference::{AoParams, Reference, Request};
use penumbra_tests::scenes::{cuboid, ground, scene};
use penumbra_tests::sweeps::{self, Sweep};
use penumbra_tests::{assert_no_validation_messages, capture_ao as capture, validated_gpu};

const SIZE: u32 = 128;

fn hemisphere(samples: u32, temporal: bool, blur: bool) -> AoSettings {
    AoSettings {
        samples,
        temporal,
        blur,
        ..AoSettings::with_method(AoMethod::Hemisphere)
    }
}

/// The exact ambient visibility at `frame`'s surface points.
fn exact(reference: &Reference, frame: &FrameCapture) -> Vec<f32> {
    let request = Request {
        ambient: Some(AoParams::new(AoSettings::default().radius).with_samples_per_axis(12)),
        ..Request::default()
    };
    reference
        .evaluate(frame, &request)
        .unwrap()
        .ambient
        .unwrap()
        .visibility
}

/// Mean |rendered − exact| over the pixels the reference scored.
fn error(frame: &FrameCapture, exact: &[f32]) -> f64 {
    let rendered = frame.ambient_visibility.as_ref().unwrap();
    let (mut sum, mut count) = (0.0f64, 0usize);
    for (r, e) in rendered.iter().zip(exact) {
        if e.is_finite() {
            sum += f64::from((r - e).abs());
            count += 1;
        }
    }
    assert!(count > 1000, "only {count} scored pixels");
    sum / count as f64
}

/// Under a slow orbit (0.5° a frame about a point 4 m ahead), 4 samples a
/// frame without the blur, accumulated, reach by the 8th frame at most the
/// error of 64 samples with the blur in one frame (issue 19's target) with
/// two test points per ray, the default; with one (half the taps) it is
/// recorded too. The benchmark's `hemisphere4-temporal` against
/// `hemisphere64` gives the cost. Recorded as the `ao-temporal` sweep: the error frame by
/// frame, beside the plain 4- and 64-sample estimates at the same cameras.
#[test]
fn accumulation_under_a_slow_orbit_reaches_the_error_of_many_samples() {
    let gpu = validated_gpu();
    let mut sweep = Sweep::new(
        "ao-temporal",
        "Hemisphere AO accumulated over frames under a slow orbit, against the plain estimates",
        "frame",
        "mean |visibility - exact|",
    );
    let accumulated = [
        ("hemisphere4, accumulated", hemisphere(4, true, false)),
        (
            "hemisphere4-points1, accumulated",
            AoSettings {
                ray_points: 1,
                ..hemisphere(4, true, false)
            },
        ),
    ];
    for name in ["bench", "crevices"] {
        let scene = Scene::builtin(name).unwrap();
        let reference = Reference::new(&scene).unwrap();
        let mut temporal: Vec<Renderer> = accumulated
            .iter()
            .map(|_| Renderer::new(&gpu, &scene).unwrap())
            .collect();
        let mut plain = Renderer::new(&gpu, &scene).unwrap();
        let start = scene.cameras[0].clone();
        let mut last = Vec::new();
        for frame in 0..=8u32 {
            let camera = start.orbited(0.5 * frame as f32, 4.0);
            let frames: Vec<FrameCapture> = temporal
                .iter_mut()
                .zip(&accumulated)
                .map(|(r, (_, ao))| capture(r, &camera, ao, SIZE))
                .collect();
            let truth = exact(&reference, &frames[0]);
            let few = error(
                &capture(&mut plain, &camera, &hemisphere(4, false, true), SIZE),
                &truth,
            );
            let many = error(
                &capture(&mut plain, &camera, &hemisphere(64, false, true), SIZE),
                &truth,
            );
            sweep.push(&format!("{name}, hemisphere4"), frame.into(), few);
            sweep.push(&format!("{name}, hemisphere64"), frame.into(), many);
            last.clear();
            for (f, (label, _)) in frames.iter().zip(&accumulated) {
                let e = error(f, &truth);
                eprintln!(
                    "{name}, frame {frame}: {label} {e:.4}, plain 4 {few:.4}, plain 64 {many:.4}"
                );
                sweep.push(&format!("{name}, {label}"), frame.into(), e);
                last.push((label, e, many));
            }
        }
        // Measured at frame 8: bench 0.0054 (both) against 0.0071;
        // crevices 0.0114 against 0.0118, and 0.0146 with one point per
        // ray, which misses the thin occluders a second point catches
        // (recorded, not judged: it is the cheaper variant).
        let (label, e, many) = last[0];
        assert!(
            e <= many,
            "{name}: after 8 frames {label} has error {e:.4}, 64 samples {many:.4}"
        );
    }
    sweeps::record(&sweep);
    assert_no_validation_messages(&gpu);
}

fn max_difference(a: &FrameCapture, b: &FrameCapture) -> f32 {
    let (a, b) = (
        a.ambient_visibility.as_ref().unwrap(),
        b.ambient_visibility.as_ref().unwrap(),
    );
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

/// A history's first frame has nothing to blend: after a reset, after a
/// resize and after a frame that did not accumulate (whose camera the
/// history would be reprojected with) the accumulated result is the plain
/// estimate, pixel for pixel; the frame after it blends.
#[test]
fn the_first_frame_of_a_history_is_the_plain_estimate() {
    let gpu = validated_gpu();
    let scene = Scene::builtin("bench").unwrap();
    let camera = scene.cameras[0].clone();
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let mut reference = Renderer::new(&gpu, &scene).unwrap();
    let accumulating = hemisphere(4, true, false);
    let plain = hemisphere(4, false, false);
    let accumulate = |renderer: &mut Renderer, frames: u32| {
        for frame in 0..frames {
            capture(
                renderer,
                &camera.orbited(frame as f32, 4.0),
                &accumulating,
                SIZE,
            );
        }
    };
    let expected = capture(&mut reference, &camera, &plain, SIZE);
    accumulate(&mut renderer, 6);
    renderer.reset_temporal_history();
    let after_reset = max_difference(
        &capture(&mut renderer, &camera, &accumulating, SIZE),
        &expected,
    );
    accumulate(&mut renderer, 3);
    capture(&mut renderer, &camera, &plain, SIZE);
    let after_plain = max_difference(
        &capture(&mut renderer, &camera, &accumulating, SIZE),
        &expected,
    );
    // A resize: the history was made at SIZE.
    accumulate(&mut renderer, 3);
    let expected = capture(&mut reference, &camera, &plain, SIZE - 32);
    let after_resize = max_difference(
        &capture(&mut renderer, &camera, &accumulating, SIZE - 32),
        &expected,
    );
    eprintln!(
        "largest difference to the plain estimate: {after_reset} after a reset, {after_plain} after a plain frame, {after_resize} after a resize"
    );
    assert!(after_reset <= 1e-3, "after a reset: {after_reset}");
    assert!(after_plain <= 1e-3, "after a plain frame: {after_plain}");
    assert!(after_resize <= 1e-3, "after a resize: {after_resize}");
    // And the second frame does blend: it differs.
    let second = capture(&mut renderer, &camera, &accumulating, SIZE - 32);
    assert!(max_difference(&second, &expected) > 0.05);
    assert_no_validation_messages(&gpu);
}

/// A camera cut (a jump to another of the scene's views, without a reset)
/// after eight accumulated frames: the first frame after it is no worse
/// against the truth than the plain estimate there. Pixels whose surface
/// the earlier view saw may keep their history (it belongs to the same
/// surface point); the rest start afresh.
#[test]
fn a_camera_cut_is_no_worse_than_starting_afresh() {
    let gpu = validated_gpu();
    let scene = Scene::builtin("bench").unwrap();
    assert!(scene.cameras.len() >= 2, "bench has one camera");
    let reference = Reference::new(&scene).unwrap();
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let accumulating = hemisphere(4, true, false);
    for frame in 0..8 {
        capture(
            &mut renderer,
            &scene.cameras[0].orbited(0.5 * frame as f32, 4.0),
            &accumulating,
            SIZE,
        );
    }
    let cut = capture(&mut renderer, &scene.cameras[1], &accumulating, SIZE);
    let truth = exact(&reference, &cut);
    let after_cut = error(&cut, &truth);
    let afresh = error(
        &capture(
            &mut renderer,
            &scene.cameras[1],
            &hemisphere(4, false, false),
            SIZE,
        ),
        &truth,
    );
    eprintln!("after the cut {after_cut:.4}, the plain estimate {afresh:.4}");
    assert!(
        after_cut <= afresh,
        "the first frame after a cut has error {after_cut:.4}, starting afresh {afresh:.4}"
    );
    assert_no_validation_messages(&gpu);
}

/// A 0.8 m box at `x` on a floor, seen from 3 m up and 3 m back; the box
/// is mesh 1.
fn box_on_floor(x: f32) -> Scene {
    let camera = Camera::looking_at("above", Vec3::new(0.0, 3.0, 3.0), Vec3::ZERO, 0.9);
    scene(
        vec![
            ground(40.0, 0),
            cuboid("box", Vec3::new(x, 0.4, 0.0), Vec3::splat(0.4), 0),
        ],
        vec![],
        camera,
    )
}

/// A box slides across the floor at 5 pixels a frame for 12 frames. Each
/// frame the accumulated 4-sample estimate is compared with the converged
/// one (64 samples with the blur, in a renderer without history, of the
/// same frame), which isolates what the history adds from the method's
/// own error: no pixel differs by more than 0.2 for more than 4 frames in
/// a row (issue 19's ghosting target), neither where the box uncovers the
/// floor nor beside it, where its occlusion moves.
#[test]
fn a_moving_box_leaves_no_ghost() {
    let gpu = validated_gpu();
    let scene = box_on_floor(-1.0);
    let camera = scene.cameras[0].clone();
    let box_mesh = 1;
    // World distance per pixel at the box (3√2 m away, 0.9 rad of view).
    let per_pixel = 2.0 * (18.0f32).sqrt() * (0.45f32).tan() / SIZE as f32;
    let mut temporal = Renderer::new(&gpu, &scene).unwrap();
    let mut converged = Renderer::new(&gpu, &scene).unwrap();
    let mut run = vec![0u32; (SIZE * SIZE) as usize];
    let mut longest = 0u32;
    for frame in 0..12u32 {
        let shift = Mat4::from_translation(Vec3::X * (5.0 * per_pixel * frame as f32));
        temporal.set_mesh_transform(box_mesh, shift).unwrap();
        converged.set_mesh_transform(box_mesh, shift).unwrap();
        let a = capture(&mut temporal, &camera, &hemisphere(4, true, false), SIZE);
        let c = capture(&mut converged, &camera, &hemisphere(64, false, true), SIZE);
        let (a, c) = (
            a.ambient_visibility.as_ref().unwrap(),
            c.ambient_visibility.as_ref().unwrap(),
        );
        let mut wrong = 0;
        for (i, r) in run.iter_mut().enumerate() {
            if (a[i] - c[i]).abs() > 0.2 {
                *r += 1;
                wrong += 1;
            } else {
                *r = 0;
            }
            longest = longest.max(*r);
        }
        eprintln!("frame {frame}: {wrong} pixels off by more than 0.2");
    }
    eprintln!("longest run off by more than 0.2: {longest} frames");
    assert!(
        longest <= 4,
        "a pixel stayed off by more than 0.2 for {longest} frames"
    );
    assert_no_validation_messages(&gpu);
}

/// A box jumps 0.5 m sideways after eight accumulated frames: on the floor
/// it uncovered (box in the frame before, floor now, within the occlusion
/// radius of the box's new side, where the box's own surfaces had other
/// values) the first frame after the jump is no worse against the truth
/// than the plain estimate.
#[test]
fn a_disocclusion_is_no_worse_than_starting_afresh() {
    let gpu = validated_gpu();
    let scene = box_on_floor(-0.75);
    let jump = Mat4::from_translation(Vec3::X * 0.5);
    let camera = scene.cameras[0].clone();
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let accumulating = hemisphere(4, true, false);
    let mut before = None;
    for _ in 0..8 {
        before = Some(capture(&mut renderer, &camera, &accumulating, SIZE));
    }
    let before = before.unwrap();
    renderer.set_mesh_transform(1, jump).unwrap();
    let after = capture(&mut renderer, &camera, &accumulating, SIZE);
    let plain = capture(&mut renderer, &camera, &hemisphere(4, false, false), SIZE);
    let reference = Reference::new(&box_on_floor(-0.25)).unwrap();
    let truth = exact(&reference, &after);
    // Uncovered: the box's top or sides (above the floor) before, floor now.
    let uncovered: Vec<usize> = (0..(SIZE * SIZE) as usize)
        .filter(|&i| {
            let (x, y) = (i as u32 % SIZE, i as u32 / SIZE);
            let was_box = before.world_position(x, y).is_some_and(|p| p.y > 0.01);
            let is_floor = after.world_position(x, y).is_some_and(|p| p.y.abs() < 0.01);
            was_box && is_floor && truth[i].is_finite()
        })
        .collect();
    assert!(
        uncovered.len() > 200,
        "only {} uncovered pixels",
        uncovered.len()
    );
    let mean_error = |frame: &FrameCapture| {
        let v = frame.ambient_visibility.as_ref().unwrap();
        uncovered
            .iter()
            .map(|&i| f64::from((v[i] - truth[i]).abs()))
            .sum::<f64>()
            / uncovered.len() as f64
    };
    let (temporal, afresh) = (mean_error(&after), mean_error(&plain));
    eprintln!(
        "{} uncovered pixels: error {temporal:.4} accumulated, {afresh:.4} plain",
        uncovered.len()
    );
    // Both are a 4-sample estimate there, the accumulated one at another
    // offset of the pattern in time (other noise, the same mean): within
    // 10 %. (Measured 0.0375 against 0.0371; with neither the surface test
    // nor the clamp, the box's history stays and gives 0.0486.)
    assert!(
        temporal <= 1.1 * afresh,
        "uncovered floor: {temporal:.4} against {afresh:.4} afresh"
    );
    assert_no_validation_messages(&gpu);
}

/// SSDO accumulates its irradiance with its visibility: the first frame of
/// a history is the plain estimate, irradiance included; after eight
/// frames of a slow orbit the irradiance is less noisy than the plain
/// (unblurred) estimate's: its mean difference to the 3×3 mean around
/// each pixel is smaller.
#[test]
fn ssdo_accumulates_its_irradiance_too() {
    let gpu = validated_gpu();
    let scene = Scene::builtin("demo").unwrap();
    let start = scene.cameras[0].clone();
    let mut temporal = Renderer::new(&gpu, &scene).unwrap();
    let mut plain = Renderer::new(&gpu, &scene).unwrap();
    let ssdo = |temporal: bool| AoSettings {
        temporal,
        blur: false,
        ..AoSettings::with_method(AoMethod::Ssdo)
    };
    let irradiance = |renderer: &mut Renderer, camera: &Camera, ao: &AoSettings| {
        let settings = RenderSettings {
            width: SIZE,
            height: SIZE,
            ao: ao.clone(),
            ..RenderSettings::default()
        };
        renderer
            .capture_frame(camera, &settings, &[CaptureTarget::SsdoIrradiance])
            .unwrap()
            .ssdo_irradiance
            .unwrap()
    };
    let first = irradiance(&mut temporal, &start, &ssdo(true));
    let expected = irradiance(&mut plain, &start, &ssdo(false));
    let largest = first
        .iter()
        .zip(&expected)
        .map(|(a, b)| (*a - *b).abs().max_element())
        .fold(0.0, f32::max);
    assert!(
        largest <= 1e-3,
        "the first frame differs from the plain estimate by {largest}"
    );
    let noise = |e: &[Vec3]| {
        let n = SIZE as usize;
        let mut sum = 0.0f64;
        for y in 1..n - 1 {
            for x in 1..n - 1 {
                let mut mean = Vec3::ZERO;
                for (dx, dy) in (0..9).map(|k| (k % 3, k / 3)) {
                    mean += e[(y + dy - 1) * n + x + dx - 1];
                }
                sum += f64::from((e[y * n + x] - mean / 9.0).abs().element_sum());
            }
        }
        sum / ((n - 2) * (n - 2)) as f64
    };
    let camera = start.orbited(4.0, 4.0);
    for frame in 1..=8 {
        irradiance(
            &mut temporal,
            &start.orbited(0.5 * frame as f32, 4.0),
            &ssdo(true),
        );
    }
    let accumulated = noise(&irradiance(&mut temporal, &camera, &ssdo(true)));
    let single = noise(&irradiance(&mut plain, &camera, &ssdo(false)));
    eprintln!("irradiance noise after 8 frames: accumulated {accumulated:.4}, plain {single:.4}");
    assert!(
        accumulated < 0.7 * single,
        "accumulated noise {accumulated:.4} against plain {single:.4}"
    );
    assert_no_validation_messages(&gpu);
}

/// A box spinning 10° a frame about its vertical axis: its sides leave
/// their planes of the frame before (by up to 7 cm, beyond the surface
/// test's 4 cm here), so only its motion vectors (the G-buffer's, from the
/// moved mesh) find their history; its occlusion, from the floor, does not
/// change. After 8 frames the accumulated 4-sample estimate on the box's
/// pixels is closer to the converged one (64 samples with the blur, in a
/// renderer without history) than the plain 4-sample estimate is: the
/// history followed the box: measured 0.0058 against 0.0284 at frame 8.
/// With the camera's motion alone the sides start afresh every frame and
/// only the top keeps a history: 0.0177, which fails the bound of 0.4x.
#[test]
fn a_moving_object_keeps_its_history() {
    let gpu = validated_gpu();
    let scene = box_on_floor(0.0);
    let camera = scene.cameras[0].clone();
    let mut temporal = Renderer::new(&gpu, &scene).unwrap();
    let mut plain = Renderer::new(&gpu, &scene).unwrap();
    let mut converged = Renderer::new(&gpu, &scene).unwrap();
    let mut errors = (0.0, 0.0);
    for frame in 0..9u32 {
        let spin = Mat4::from_rotation_y((10.0 * frame as f32).to_radians());
        for r in [&mut temporal, &mut plain, &mut converged] {
            r.set_mesh_transform(1, spin).unwrap();
        }
        let settings = RenderSettings {
            width: SIZE,
            height: SIZE,
            ao: hemisphere(4, true, false),
            ..RenderSettings::default()
        };
        let a = temporal
            .capture_frame(
                &camera,
                &settings,
                &[CaptureTarget::AmbientVisibility, CaptureTarget::Motion],
            )
            .unwrap();
        let p = capture(&mut plain, &camera, &hemisphere(4, false, false), SIZE);
        let c = capture(&mut converged, &camera, &hemisphere(64, false, true), SIZE);
        let moving: Vec<usize> = a
            .motion
            .as_ref()
            .unwrap()
            .iter()
            .enumerate()
            .filter(|(_, m)| m.w == 2.0)
            .map(|(i, _)| i)
            .collect();
        let error = |f: &FrameCapture| {
            let (v, t) = (
                f.ambient_visibility.as_ref().unwrap(),
                c.ambient_visibility.as_ref().unwrap(),
            );
            moving
                .iter()
                .map(|&i| f64::from((v[i] - t[i]).abs()))
                .sum::<f64>()
                / moving.len().max(1) as f64
        };
        if frame > 0 {
            assert!(moving.len() > 300, "only {} moving pixels", moving.len());
        }
        errors = (error(&a), error(&p));
        eprintln!(
            "frame {frame}: {} moving pixels, error {:.4} accumulated, {:.4} plain",
            moving.len(),
            errors.0,
            errors.1
        );
    }
    assert!(
        errors.0 < 0.4 * errors.1,
        "on the moving box: {:.4} accumulated against {:.4} plain",
        errors.0,
        errors.1
    );
    assert_no_validation_messages(&gpu);
}
