//! Tiled light lists (issue 18): the shadow resolve and the lighting visit
//! only the lights listed for a pixel's screen tile. The lists must be
//! conservative (no lit pixel changes when they are on) and must cull (a
//! street pixel lists a few of the 21 lights, not all of them).

use penumbra_passes::scene::Scene;
use penumbra_passes::shadow::ShadowSettings;
use penumbra_passes::{CaptureTarget, DebugView, RenderSettings, Renderer};
use penumbra_tests::{
    assert_no_validation_messages, display_difference as difference, validated_gpu,
};

const SIZE: (u32, u32) = (256, 144);

/// The default filter (PCSS) with lists on or off. (The library's default
/// settings have shadows off: a comparison without them would not see what
/// the resolve does with the lists.)
fn settings(light_lists: bool) -> RenderSettings {
    RenderSettings {
        width: SIZE.0,
        height: SIZE.1,
        shadows: ShadowSettings {
            filter: penumbra_tests::accuracy::PCSS,
            ..ShadowSettings::default()
        },
        light_lists,
        ..RenderSettings::default()
    }
}

/// Every built-in scene with local lights, at every camera: the lit image
/// with lists equals the one without, both when the resolve sums the
/// direct light itself and when it writes the mask (a mask capture).
/// Lights left out of a tile add exactly zero, so the only differences
/// allowed are a code value of rounding between two compiled variants.
#[test]
fn light_lists_change_no_lit_pixel() {
    let gpu = validated_gpu();
    for name in ["street", "room", "demo"] {
        let scene = Scene::builtin(name).unwrap();
        let mut renderer = Renderer::new(&gpu, &scene).unwrap();
        for (c, camera) in scene.cameras.iter().enumerate() {
            for captures in [
                &[CaptureTarget::Display][..],
                &[CaptureTarget::Display, CaptureTarget::ShadowMask][..],
            ] {
                let mut render = |lists| {
                    renderer.reset_shadow_history();
                    renderer
                        .capture_frame(camera, &settings(lists), captures)
                        .unwrap()
                };
                let (with, without) = (render(true), render(false));
                let (largest, pixels) = difference(&with, &without);
                assert!(
                    largest <= 1,
                    "{name} camera {c} ({captures:?}): lists change {pixels} pixels by up to {largest}"
                );
            }
        }
    }
    assert_no_validation_messages(&gpu);
}

/// The resolve that sums the direct light (no mask) and the one that
/// writes a mask for the lighting to read give the same image, but for the
/// mask's 8-bit rounding of each visibility.
#[test]
fn summed_direct_light_matches_the_mask_path() {
    let gpu = validated_gpu();
    let scene = Scene::builtin("street").unwrap();
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let camera = &scene.cameras[0];
    let mut render = |captures: &[CaptureTarget]| {
        renderer.reset_shadow_history();
        renderer
            .capture_frame(camera, &settings(true), captures)
            .unwrap()
    };
    let direct = render(&[CaptureTarget::Display]);
    let masked = render(&[CaptureTarget::Display, CaptureTarget::ShadowMask]);
    let (largest, pixels) = difference(&direct, &masked);
    assert!(
        largest <= 2,
        "the two resolve paths differ in {pixels} pixels by up to {largest}"
    );
    assert_no_validation_messages(&gpu);
}

/// On `street` (20 spot lamps 20 m apart and a sun) a surface pixel lists
/// the sun and the lamps whose cones reach its tile: never none, and on
/// average under a quarter of the lights (3.3 at this size, where a 16-px
/// tile spans more of the street than at 1280×720, where it is 1.9).
#[test]
fn street_tiles_list_only_nearby_lamps() {
    let gpu = validated_gpu();
    let scene = Scene::builtin("street").unwrap();
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let lights = renderer.light_count();
    assert_eq!(lights, 21);
    let settings = RenderSettings {
        debug_view: Some(DebugView::LightLists),
        ..settings(true)
    };
    for (c, camera) in scene.cameras.iter().enumerate() {
        let frame = renderer
            .capture_frame(
                camera,
                &settings,
                &[CaptureTarget::Display, CaptureTarget::Depth],
            )
            .unwrap();
        let display = frame.display.as_ref().unwrap();
        let depth = frame.depth.as_ref().unwrap();
        let mut total = 0u32;
        let mut surface = 0u32;
        for (pixel, &d) in display.chunks_exact(4).zip(depth) {
            let listed = (f32::from(pixel[0]) * lights as f32 / 255.0).round() as u32;
            if d < 1.0 {
                assert!(listed >= 1, "camera {c}: a surface pixel lists no light");
                total += listed;
                surface += 1;
            }
        }
        let mean = total as f32 / surface.max(1) as f32;
        println!("camera {c}: {mean:.2} of {lights} lights listed per surface pixel");
        assert!(
            mean < lights as f32 / 4.0,
            "camera {c}: surface pixels list {mean:.2} of {lights} lights on average"
        );
    }
    assert_no_validation_messages(&gpu);
}
