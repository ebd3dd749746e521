//! Frame captures of the built-in scenes at 256×256 against goldens (FLIP),
//! with validation on. `PENUMBRA_BLESS=1` rewrites the goldens.

use penumbra_passes::scene::Scene;
use penumbra_passes::settings::{AoMethod, AoSettings};
use penumbra_passes::shadow::ShadowSettings;
use penumbra_passes::{CaptureTarget, RenderSettings, Renderer};
use penumbra_tests::{assert_no_validation_messages, golden, validated_gpu};

fn settings() -> RenderSettings {
    RenderSettings {
        width: 256,
        height: 256,
        ..RenderSettings::default()
    }
}

#[test]
fn builtin_scenes_without_shadows_or_occlusion() {
    let gpu = validated_gpu();
    let mut goldens = golden::Checks::new();
    for name in ["demo", "bench", "room", "street", "crevices"] {
        let scene = Scene::builtin(name).expect("built-in scene loads");
        let mut renderer = Renderer::new(&gpu, &scene).expect("renderer");
        let capture = renderer
            .capture(&scene.cameras[0], &settings())
            .expect("capture");
        goldens.check(
            &format!("{name}-plain"),
            &capture.rgba,
            capture.width,
            capture.height,
        );
    }
    goldens.finish();
    assert_no_validation_messages(&gpu);
}

/// The scenes of real size with shadows (PCSS) and AO (hemisphere) on
/// (the library's defaults have both off): `foliage`'s leaf-shaped
/// shadows, `forest`'s million instanced triangles and `gallery`'s dense
/// meshes under a spot light, small.
#[test]
fn scenes_of_real_size() {
    let gpu = validated_gpu();
    let mut goldens = golden::Checks::new();
    for name in ["foliage", "forest", "gallery"] {
        let scene = Scene::builtin(name).expect("built-in scene loads");
        let mut renderer = Renderer::new(&gpu, &scene).expect("renderer");
        let settings = RenderSettings {
            width: 256,
            height: 192,
            shadows: ShadowSettings {
                filter: penumbra_tests::accuracy::PCSS,
                ..ShadowSettings::default()
            },
            ao: AoSettings {
                method: AoMethod::Hemisphere,
                ..AoSettings::default()
            },
            ..RenderSettings::default()
        };
        let capture = renderer
            .capture(&scene.cameras[0], &settings)
            .expect("capture");
        goldens.check(name, &capture.rgba, capture.width, capture.height);
    }
    goldens.finish();
    assert_no_validation_messages(&gpu);
}

/// Frames in flight: many frames on one renderer reuse their transients and
/// descriptor pools (memory stays flat) with no validation messages.
#[test]
fn steady_frames_allocate_nothing() {
    let gpu = validated_gpu();
    let scene = Scene::builtin("demo").unwrap();
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let camera = scene.cameras[0].clone();
    for _ in 0..3 {
        renderer
            .render(&camera, &settings(), &[CaptureTarget::Display])
            .unwrap();
    }
    renderer.finish().unwrap();
    let allocations = gpu.live_allocations();
    for _ in 0..6 {
        renderer
            .render(&camera, &settings(), &[CaptureTarget::Display])
            .unwrap();
    }
    renderer.finish().unwrap();
    assert_eq!(
        gpu.live_allocations(),
        allocations,
        "steady frames allocated GPU memory"
    );
    let profile = renderer.executor().profile();
    assert!(profile.frames.len() >= 6);
    assert!(profile
        .summary()
        .iter()
        .any(|p| p.name == "lighting" && p.gpu_ms_median.is_some()));
    assert_no_validation_messages(&gpu);
}
