//! Ray-traced AO (issue 21): cosine-weighted rays traced to the radius
//! against the scene, measured like the screen-space methods in the
//! all-views sweep (`penumbra_tests::accuracy::ao_view`: 160×90, the
//! reference at the same points and radius), on every built-in scene and
//! camera. The estimator itself, 64 rays a pixel and no blur, agrees with
//! the reference within its sampling noise everywhere: mean signed error
//! at most 0.01 over the pixels whose true visibility is below 0.9 (a third
//! of the sweep's limit, which screen-space AO misses in most views), MAE
//! at most 0.01, and no 8-pixel border band more than 0.01 worse than the
//! interior. What screen-space AO cannot see (contacts under balls, thin
//! occluders seen edge-on, occluders behind the camera or off screen), rays
//! find.
//!
//! The default pipeline's blur is left out on purpose: it spreads thin
//! dark contacts into their lit surroundings, which this signed error
//! counts as under-occlusion (16 blurred rays measured +0.04 to +0.13 in
//! `bench`, `crevices`, `demo`, `plaza` and `street`, where 64 unblurred
//! rays stay within ±0.003).
//!
//! On a device without ray queries the test says so and checks that the
//! method is refused with a message naming the missing feature.

use penumbra_passes::ao::{AoMethod, AoSettings};
use penumbra_passes::scene::Scene;
use penumbra_passes::shadow::ShadowFilter;
use penumbra_passes::Renderer;
use penumbra_reference::Reference;
use penumbra_tests::accuracy::{ao_view, view_settings, AO_SIZE, MIN_OCCLUDED, SHADOW_TARGETS};
use penumbra_tests::{assert_no_validation_messages, validated_gpu};

/// The largest mean signed error where the truth is below 0.9.
const SIGNED_LIMIT: f64 = 0.01;
/// The largest mean absolute error over the surface: 64 rays have a
/// standard error of at most 1/16 per pixel, most pixels far less.
const MAE_LIMIT: f64 = 0.01;
/// How much worse than the interior a border band may be.
const BAND_LIMIT: f64 = 0.01;

/// Ray-traced AO, 64 rays a pixel, unblurred: the estimator alone.
fn settings() -> AoSettings {
    AoSettings {
        samples: 64,
        blur: false,
        ..AoSettings::with_method(AoMethod::RayTraced)
    }
}

/// Every camera of `name` within the limits (forest's 1.1 million
/// triangles are left to the traced shadows' test).
fn ray_traced_ao_meets_the_sweep_limits(name: &str) {
    let gpu = validated_gpu();
    let scene = Scene::builtin(name).unwrap();
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    if !gpu.info().features.ray_query {
        let settings = view_settings(AO_SIZE, ShadowFilter::Off, settings());
        let Err(error) = renderer.capture_frame(&scene.cameras[0], &settings, &SHADOW_TARGETS[..2])
        else {
            panic!("ray-traced AO is refused without ray queries");
        };
        assert!(error.to_string().contains("VK_KHR_ray_query"), "{error}");
        eprintln!(
            "{} has no ray queries: ray-traced AO is refused (checked)",
            gpu.info().name
        );
        return;
    }
    let reference = Reference::new(&scene).unwrap();
    for camera in 0..scene.cameras.len() {
        let ao = ao_view(&gpu, &mut renderer, &scene, &reference, camera, &settings());
        let worst_band = ao.worst_band();
        eprintln!(
            "{name} camera {camera}: signed {:+.4} over {} px below 0.9, MAE {:.4}, interior \
             {:.4}, worst band {:+.4}",
            ao.occluded_signed, ao.occluded_pixels, ao.mae, ao.interior_mae, worst_band
        );
        if ao.occluded_pixels >= MIN_OCCLUDED {
            assert!(
                ao.occluded_signed.abs() <= SIGNED_LIMIT,
                "{name} camera {camera}: signed error {:+.4} (limit {SIGNED_LIMIT})",
                ao.occluded_signed
            );
        }
        assert!(
            ao.mae <= MAE_LIMIT,
            "{name} camera {camera}: MAE {:.4} (limit {MAE_LIMIT})",
            ao.mae
        );
        assert!(
            worst_band <= BAND_LIMIT,
            "{name} camera {camera}: a border band is {worst_band:.4} worse than the interior \
             (limit {BAND_LIMIT})"
        );
    }
    assert_no_validation_messages(&gpu);
}

#[test]
fn bench() {
    ray_traced_ao_meets_the_sweep_limits("bench");
}

#[test]
fn crevices() {
    ray_traced_ao_meets_the_sweep_limits("crevices");
}

#[test]
fn demo() {
    ray_traced_ao_meets_the_sweep_limits("demo");
}

#[test]
fn room() {
    ray_traced_ao_meets_the_sweep_limits("room");
}

#[test]
fn street() {
    ray_traced_ao_meets_the_sweep_limits("street");
}

#[test]
fn plaza() {
    ray_traced_ao_meets_the_sweep_limits("plaza");
}

#[test]
fn foliage() {
    ray_traced_ao_meets_the_sweep_limits("foliage");
}
