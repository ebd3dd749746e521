//! The shadow resolve that shades its pixels itself (issues 17 and 18:
//! one full-screen pass where two are not needed): where nothing reads the
//! shadows apart, the frame has no lighting pass, and its image is the
//! two-pass frame's (the resolve's summed direct light, lit by the
//! lighting pass) within a code value, with and without AO, under the
//! environment and under a uniform ambient colour, for a soft and a grid
//! filter.

use penumbra_passes::scene::Scene;
use penumbra_passes::settings::{AmbientSource, AoMethod, AoSettings};
use penumbra_passes::shadow::{ShadowFilter, ShadowSettings};
use penumbra_passes::{CaptureTarget, RenderSettings, Renderer};
use penumbra_tests::{assert_no_validation_messages, display_difference, validated_gpu};

const SIZE: (u32, u32) = (256, 144);

/// Names of the passes a renderer has run.
fn pass_names(renderer: &mut Renderer) -> Vec<String> {
    renderer.finish().unwrap();
    let summary = renderer.executor().profile().summary();
    summary.iter().map(|p| p.name.clone()).collect()
}

#[test]
fn the_resolve_shades_like_the_lighting_pass() {
    let gpu = validated_gpu();
    // (The library's default AO is off.)
    let hemisphere = AoSettings {
        method: AoMethod::Hemisphere,
        ..AoSettings::default()
    };
    let ao_variants = [
        AoSettings::default(),
        hemisphere.clone(),
        AoSettings {
            ambient: AmbientSource::Uniform,
            ..hemisphere
        },
    ];
    let filters = [
        penumbra_tests::accuracy::PCSS,
        ShadowFilter::Grid { size: 3 },
    ];
    for (name, filter) in [
        ("gallery", filters[1]),
        ("street", filters[0]),
        ("demo", filters[0]),
    ] {
        let scene = Scene::builtin(name).unwrap();
        for ao in &ao_variants {
            let render = |shade_in_resolve| {
                let settings = RenderSettings {
                    width: SIZE.0,
                    height: SIZE.1,
                    shadows: ShadowSettings {
                        filter,
                        ..ShadowSettings::default()
                    },
                    ao: ao.clone(),
                    shade_in_resolve,
                    ..RenderSettings::default()
                };
                let mut renderer = Renderer::new(&gpu, &scene).unwrap();
                // Builds the resolve's variants: a frame before they exist has no shadows.
                renderer.prepare(&settings).unwrap();
                let frame = renderer
                    .capture_frame(&scene.cameras[0], &settings, &[CaptureTarget::Display])
                    .unwrap();
                (frame, pass_names(&mut renderer))
            };
            let (fused, fused_passes) = render(true);
            let (separate, separate_passes) = render(false);
            let label = format!("{name}, AO {:?}, ambient {:?}", ao.method, ao.ambient);
            assert!(
                !fused_passes.iter().any(|p| p == "lighting"),
                "{label}: a lighting pass ran beside the shading resolve: {fused_passes:?}"
            );
            assert!(
                separate_passes.iter().any(|p| p == "lighting"),
                "{label}: the baseline ran no lighting pass: {separate_passes:?}"
            );
            let (largest, pixels) = display_difference(&fused, &separate);
            assert!(
                largest <= 1,
                "{label}: {pixels} pixels differ, by up to {largest} code values"
            );
        }
    }
    assert_no_validation_messages(&gpu);
}

/// SSDO's ambient term bounces the direct light, so its frame keeps the
/// lighting pass (and the resolve's summed direct light).
#[test]
fn ssdo_keeps_the_lighting_pass() {
    let gpu = validated_gpu();
    let scene = Scene::builtin("demo").unwrap();
    let settings = RenderSettings {
        width: SIZE.0,
        height: SIZE.1,
        shadows: ShadowSettings {
            filter: penumbra_tests::accuracy::PCSS,
            ..ShadowSettings::default()
        },
        ao: AoSettings {
            method: AoMethod::Ssdo,
            ..AoSettings::default()
        },
        ..RenderSettings::default()
    };
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    renderer.prepare(&settings).unwrap();
    renderer
        .capture_frame(&scene.cameras[0], &settings, &[CaptureTarget::Display])
        .unwrap();
    let passes = pass_names(&mut renderer);
    assert!(
        passes.iter().any(|p| p == "lighting"),
        "SSDO ran no lighting pass: {passes:?}"
    );
    assert_no_validation_messages(&gpu);
}
