//! Degenerate cases render without errors, panics or validation messages:
//! an empty scene, a light inside geometry, the camera inside a caster, a
//! zero-radius light with PCSS, a 1×1 output and a large output.

use glam::Vec3;
use penumbra_passes::scene::{Camera, Light, LightKind, Scene};
use penumbra_passes::shadow::{ShadowFilter, ShadowSettings};
use penumbra_passes::{CaptureTarget, RenderSettings, Renderer};
use penumbra_tests::scenes::{cuboid, ground, scene, sun_at};
use penumbra_tests::{assert_no_validation_messages, validated_gpu};

fn settings(w: u32, h: u32, filter: ShadowFilter) -> RenderSettings {
    RenderSettings {
        width: w,
        height: h,
        shadows: ShadowSettings::with_filter(filter),
        ..RenderSettings::default()
    }
}

fn pcss() -> ShadowFilter {
    ShadowFilter::Pcss {
        blocker_taps: 16,
        filter_taps: 16,
        adaptive: true,
    }
}

#[test]
fn empty_scene() {
    let gpu = validated_gpu();
    let camera = Camera::looking_at("c", Vec3::new(0.0, 1.0, 5.0), Vec3::ZERO, 0.8);
    let empty = Scene {
        name: "empty".into(),
        cameras: vec![camera.clone()],
        ..Scene::default()
    };
    let mut renderer = Renderer::new(&gpu, &empty).unwrap();
    let capture = renderer
        .capture(&camera, &settings(32, 32, ShadowFilter::Hw2x2))
        .unwrap();
    // Only background: every pixel equal.
    assert!(capture
        .rgba
        .chunks_exact(4)
        .all(|p| p == &capture.rgba[..4]));
    assert_no_validation_messages(&gpu);
}

#[test]
fn light_inside_geometry_and_camera_inside_a_caster() {
    let gpu = validated_gpu();
    let point_inside_box = Light {
        name: "buried".into(),
        kind: LightKind::Point {
            position: Vec3::new(0.0, 0.5, 0.0),
            range: Some(10.0),
        },
        color: Vec3::ONE,
        intensity: 10.0,
        source_radius: 0.1,
    };
    let meshes = vec![
        ground(20.0, 0),
        cuboid("box", Vec3::new(0.0, 0.5, 0.0), Vec3::splat(0.5), 1),
        cuboid("hut", Vec3::new(4.0, 1.0, 0.0), Vec3::splat(1.0), 1),
    ];
    // The camera sits inside the hut, looking out through its wall.
    let camera = Camera::looking_at("inside", Vec3::new(4.0, 1.0, 0.0), Vec3::ZERO, 1.0);
    let scene = scene(
        meshes,
        vec![point_inside_box, sun_at(30.0, 40.0)],
        camera.clone(),
    );
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    for filter in [ShadowFilter::Hard, pcss()] {
        let frame = renderer
            .capture_frame(
                &camera,
                &settings(64, 64, filter),
                &[CaptureTarget::Display, CaptureTarget::ShadowMask],
            )
            .unwrap();
        let mask = frame.shadow_visibility.clone().unwrap();
        // The buried light reaches nothing outside its closed box: no
        // visible surface (the ground and the box seen from outside; the
        // hut's walls are one-sided, so from inside the camera sees out) is
        // lit by it. Background pixels have no surface to light.
        let lit = mask[0]
            .iter()
            .enumerate()
            .filter(|&(i, v)| {
                let (x, y) = (i as u32 % frame.width, i as u32 / frame.width);
                *v > 0.5 && frame.world_position(x, y).is_some()
            })
            .count();
        assert_eq!(
            lit, 0,
            "{filter:?}: {lit} pixels lit by a light inside a closed box"
        );
    }
    assert_no_validation_messages(&gpu);
}

#[test]
fn zero_radius_light_with_pcss_is_hard() {
    let gpu = validated_gpu();
    let camera = Camera::looking_at("c", Vec3::new(3.0, 4.0, 5.0), Vec3::ZERO, 0.9);
    // The shadow falls towards the camera.
    let mut sun = sun_at(40.0, 210.0);
    sun.source_radius = 0.2;
    let scene = scene(
        vec![
            ground(20.0, 0),
            cuboid("box", Vec3::new(0.0, 0.5, 0.0), Vec3::splat(0.5), 1),
        ],
        vec![sun],
        camera.clone(),
    );
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let mut s = settings(128, 128, pcss());
    s.shadows.light_radius_scale = 0.0;
    let frame = renderer
        .capture_frame(&camera, &s, &[CaptureTarget::ShadowMask])
        .unwrap();
    let mask = &frame.shadow_visibility.unwrap()[0];
    // Without a source there is no penumbra: almost every value is 0 or 1.
    let partial = mask.iter().filter(|v| **v > 0.05 && **v < 0.95).count();
    assert!(
        partial * 50 < mask.len(),
        "{partial} partially lit pixels with a zero-radius light"
    );
    assert!(mask.iter().any(|v| *v < 0.05), "no shadow at all");
    // The same light with its 11° radius does have a penumbra.
    s.shadows.light_radius_scale = 1.0;
    let soft = renderer
        .capture_frame(&camera, &s, &[CaptureTarget::ShadowMask])
        .unwrap()
        .shadow_visibility
        .unwrap()
        .swap_remove(0);
    let soft_partial = soft.iter().filter(|v| **v > 0.05 && **v < 0.95).count();
    assert!(
        soft_partial > 2 * partial.max(1),
        "soft {soft_partial} vs hard {partial} partially lit pixels"
    );
    assert_no_validation_messages(&gpu);
}

#[test]
fn one_pixel_and_large_outputs() {
    let gpu = validated_gpu();
    let scene = Scene::builtin("demo").unwrap();
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let one = renderer
        .capture(&scene.cameras[0], &settings(1, 1, ShadowFilter::Hw2x2))
        .unwrap();
    assert_eq!(one.rgba.len(), 4);
    // Large but affordable on a CPU device in CI: 4096×2048.
    let large = renderer
        .capture(
            &scene.cameras[0],
            &settings(4096, 2048, ShadowFilter::Hw2x2),
        )
        .unwrap();
    assert_eq!(large.rgba.len(), 4096 * 2048 * 4);
    // Beyond the device limit: a clear error, not a crash.
    let limit = gpu.info().limits.max_image_dimension_2d;
    let err = renderer
        .capture(
            &scene.cameras[0],
            &settings(limit + 1, 16, ShadowFilter::Off),
        )
        .unwrap_err()
        .to_string();
    assert!(err.contains("size") && err.contains("limit"), "{err}");
    assert_no_validation_messages(&gpu);
}

#[test]
fn impossible_settings_are_named() {
    let gpu = validated_gpu();
    let scene = Scene::builtin("demo").unwrap();
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let cases: Vec<(&str, RenderSettings)> = vec![
        ("size", settings(0, 16, ShadowFilter::Off)),
        (
            "shadows.filter",
            settings(16, 16, ShadowFilter::Grid { size: 4 }),
        ),
        (
            "shadows.filter",
            settings(16, 16, ShadowFilter::Poisson { taps: 1000 }),
        ),
        ("shadows.atlas_size", {
            let mut s = settings(16, 16, ShadowFilter::Hard);
            s.shadows.atlas_size = 1000;
            s
        }),
        ("shadows.cascades.count", {
            let mut s = settings(16, 16, ShadowFilter::Hard);
            s.shadows.cascades.count = 9;
            s
        }),
        ("exposure", {
            let mut s = settings(16, 16, ShadowFilter::Off);
            s.exposure = f32::NAN;
            s
        }),
    ];
    for (name, s) in cases {
        let err = renderer
            .capture(&scene.cameras[0], &s)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains(name),
            "expected an error naming `{name}`, got: {err}"
        );
    }
    // The renderer still works afterwards.
    renderer
        .capture(&scene.cameras[0], &settings(16, 16, ShadowFilter::Hard))
        .unwrap();
    assert_no_validation_messages(&gpu);
}
