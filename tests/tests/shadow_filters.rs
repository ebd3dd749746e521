//! Shadow filters on lavapipe with validation on: a golden of the sun's
//! visibility mask per filter variant on `bench`, PCSS penumbrae that widen
//! with the blocker-to-receiver distance, and adaptive kernels that match
//! their full kernels.

use glam::Vec3;
use penumbra_device::Gpu;
use penumbra_passes::scene::{Camera, Scene};
use penumbra_passes::shadow::{ShadowFilter, ShadowSettings};
use penumbra_passes::{CaptureTarget, FrameCapture, RenderSettings, Renderer};
use penumbra_tests::scenes::{cuboid, ground, scene, sun_at, to_pixel};
use penumbra_tests::{assert_no_validation_messages, golden, validated_gpu};

fn settings(size: u32, filter: ShadowFilter) -> RenderSettings {
    RenderSettings {
        width: size,
        height: size,
        shadows: ShadowSettings::with_filter(filter),
        ..RenderSettings::default()
    }
}

/// Light `light`'s visibility as a grey RGBA8 image.
fn mask_image(frame: &FrameCapture, light: usize) -> Vec<u8> {
    let mask = &frame.shadow_visibility.as_ref().expect("mask captured")[light];
    mask.iter()
        .flat_map(|v| {
            let g = (v * 255.0).round() as u8;
            [g, g, g, 255]
        })
        .collect()
}

/// The golden of `filter`'s mask. Adaptive PCSS decides lit and umbra
/// regions per subgroup where the device has votes, so its mask depends on
/// the subgroup width (lavapipe: 8 lanes with AVX2, 4 with SSE only) and
/// has one golden per width.
fn mask_golden_name(gpu: &Gpu, filter: ShadowFilter) -> String {
    let limits = &gpu.info().limits;
    match filter {
        ShadowFilter::Pcss { adaptive: true, .. } if limits.subgroup_vote_compute => {
            format!("mask-bench-{}-sg{}", filter.label(), limits.subgroup_size)
        }
        _ => format!("mask-bench-{}", filter.label()),
    }
}

/// Every filter variant's visibility mask of the sun on `bench`, against
/// goldens (the mask, not the lit image, so lighting changes do not touch it).
#[test]
fn golden_mask_per_filter() {
    let gpu = validated_gpu();
    let scene = Scene::builtin("bench").unwrap();
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let mut goldens = golden::Checks::new();
    for filter in ShadowFilter::all_variants() {
        let mut s = settings(256, filter);
        // A sun of 1° radius: penumbrae wide enough for PCSS to show contact hardening.
        s.shadows.light_radius_scale = 4.0;
        let frame = renderer
            .capture_frame(&scene.cameras[0], &s, &[CaptureTarget::ShadowMask])
            .unwrap();
        goldens.check(
            &mask_golden_name(&gpu, filter),
            &mask_image(&frame, 0),
            256,
            256,
        );
    }
    goldens.finish();
    assert_no_validation_messages(&gpu);
}

/// Visibility along a ground line from `from` to `to`, sampled every pixel-ish.
fn profile(frame: &FrameCapture, from: Vec3, to: Vec3, samples: usize) -> Vec<f32> {
    let mask = &frame.shadow_visibility.as_ref().unwrap()[0];
    (0..samples)
        .map(|i| {
            let p = from.lerp(to, i as f32 / (samples - 1) as f32);
            let (x, y) =
                to_pixel(frame.view_proj, p, frame.width, frame.height).expect("on screen");
            mask[(y * frame.width + x) as usize]
        })
        .collect()
}

/// Width of the transition from shadow to light along a profile: the
/// distance between the last sample below 0.1 and the first above 0.9.
fn penumbra_width(profile: &[f32], length: f32) -> f32 {
    let step = length / (profile.len() - 1) as f32;
    let dark = profile.iter().rposition(|v| *v < 0.1).unwrap_or(0);
    let lit = profile
        .iter()
        .skip(dark)
        .position(|v| *v > 0.9)
        .map(|i| i + dark)
        .unwrap_or(profile.len() - 1);
    (lit - dark) as f32 * step
}

/// PCSS contact hardening: the shadow of a tall post is sharp at its base
/// and its penumbra widens with the distance between blocker and receiver.
#[test]
fn pcss_penumbra_grows_with_blocker_distance() {
    let gpu = validated_gpu();
    // A 4 m post; a sun at 45° elevation casting along +x; 3° angular radius.
    let mut sun = sun_at(45.0, 180.0);
    sun.source_radius = 0.05;
    let camera = Camera::looking_at(
        "top",
        Vec3::new(2.0, 12.0, 0.01),
        Vec3::new(2.0, 0.0, 0.0),
        0.8,
    );
    let scene = scene(
        vec![
            ground(40.0, 0),
            cuboid(
                "post",
                Vec3::new(0.0, 2.0, 0.0),
                Vec3::new(0.15, 2.0, 0.15),
                1,
            ),
        ],
        vec![sun],
        camera.clone(),
    );
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let s = settings(
        384,
        ShadowFilter::Pcss {
            blocker_taps: 32,
            filter_taps: 32,
            adaptive: false,
        },
    );
    let frame = renderer
        .capture_frame(&camera, &s, &[CaptureTarget::ShadowMask])
        .unwrap();
    // Across the shadow (along z) at 1 m and at 3 m from the post.
    let widths: Vec<f32> = [1.0f32, 3.0]
        .iter()
        .map(|&x| {
            penumbra_width(
                &profile(&frame, Vec3::new(x, 0.0, 0.0), Vec3::new(x, 0.0, 1.0), 120),
                1.0,
            )
        })
        .collect();
    // Expected full widths 2·d·tan(0.05) with d the distance along the light
    // to the occluding edge: ≈ 0.14 m and ≈ 0.42 m.
    eprintln!("penumbra widths: {widths:?}");
    assert!(
        widths[1] > 1.8 * widths[0],
        "penumbra does not widen: {widths:?}"
    );
    assert!(
        widths[0] < 0.3 && widths[1] > 0.2,
        "implausible penumbra widths: {widths:?}"
    );
    assert_no_validation_messages(&gpu);
}

/// Adaptive kernels skip work only where the probes agree: the result
/// stays within a FLIP threshold of the full kernel, and only a fraction
/// of the lookups take the full path.
#[test]
fn adaptive_matches_full_kernel() {
    let gpu = validated_gpu();
    let scene = Scene::builtin("bench").unwrap();
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let pairs = [
        (
            ShadowFilter::Poisson { taps: 16 },
            ShadowFilter::Adaptive { taps: 16 },
        ),
        (
            ShadowFilter::Pcss {
                blocker_taps: 16,
                filter_taps: 16,
                adaptive: false,
            },
            ShadowFilter::Pcss {
                blocker_taps: 16,
                filter_taps: 16,
                adaptive: true,
            },
        ),
    ];
    for (full, adaptive) in pairs {
        let mut s = settings(256, full);
        s.shadows.light_radius_scale = 4.0;
        let reference = renderer
            .capture_frame(&scene.cameras[0], &s, &[CaptureTarget::ShadowMask])
            .unwrap();
        s.shadows.filter = adaptive;
        let submission = renderer
            .render(&scene.cameras[0], &s, &[CaptureTarget::ShadowMask])
            .unwrap();
        let (full_path, lookups) = renderer.shadow_kernel_counts(submission).unwrap();
        let test = renderer.read_capture(submission).unwrap();
        let (flip, _) =
            golden::flip_error(&mask_image(&reference, 0), &mask_image(&test, 0), 256, 256);
        let fraction = full_path as f32 / lookups.max(1) as f32;
        eprintln!(
            "{}: FLIP {flip:.5} against {}, full kernel on {:.1}% of {lookups} lookups",
            adaptive.label(),
            full.label(),
            fraction * 100.0
        );
        assert!(lookups > 0);
        assert!(
            fraction < 0.5,
            "{}: the full kernel ran on {:.0}% of lookups",
            adaptive.label(),
            fraction * 100.0
        );
        assert!(
            flip < 0.01,
            "{}: FLIP {flip} against the full kernel",
            adaptive.label()
        );
    }
    assert_no_validation_messages(&gpu);
}
