//! Environment maps other than the built-in sky (issue 22's first step):
//! a map set through `Renderer::set_environment` lights the ambient term
//! from the next frame on, with validation on.

use glam::Vec3;
use penumbra_passes::ao::environment::EnvironmentImage;
use penumbra_passes::scene::Camera;
use penumbra_passes::shadow::{ShadowFilter, ShadowSettings};
use penumbra_passes::{CaptureTarget, RenderSettings, Renderer};
use penumbra_tests::scenes::{cuboid, ground, scene, sun_at};
use penumbra_tests::{assert_no_validation_messages, validated_gpu};

/// A 64×32 map of radiance `upper` above the horizon and `lower` below.
fn two_tone(upper: f32, lower: f32) -> EnvironmentImage {
    let (width, height) = (64u32, 32u32);
    let texels = (0..width * height)
        .map(|i| {
            let row = i / width;
            [if row < height / 2 { upper } else { lower }; 3]
        })
        .collect();
    EnvironmentImage {
        width,
        height,
        texels,
    }
}

/// Mean display value (0..255, all channels) of the ground in the lower
/// quarter of the image, in front of the box.
fn ground_brightness(renderer: &mut Renderer, camera: &Camera) -> f64 {
    let settings = RenderSettings {
        width: 128,
        height: 128,
        shadows: ShadowSettings::with_filter(ShadowFilter::Hard),
        ..RenderSettings::default()
    };
    let frame = renderer
        .capture_frame(camera, &settings, &[CaptureTarget::Display])
        .unwrap();
    let display = frame.display.unwrap();
    let (w, h) = (frame.width as usize, frame.height as usize);
    let rows = (h * 3 / 4)..h;
    let sum: f64 = rows
        .clone()
        .flat_map(|y| (0..w).map(move |x| (y * w + x) * 4))
        .map(|i| display[i..i + 3].iter().map(|&c| f64::from(c)).sum::<f64>() / 3.0)
        .sum();
    sum / (rows.len() * w) as f64
}

#[test]
fn a_loaded_environment_lights_the_ambient_term() {
    let gpu = validated_gpu();
    // A weak low sun, so the ambient term dominates the ground's colour.
    let mut sun = sun_at(20.0, 30.0);
    sun.intensity = 0.2;
    let camera = Camera::looking_at(
        "front",
        Vec3::new(0.0, 2.0, 5.0),
        Vec3::new(0.0, 0.3, 0.0),
        0.9,
    );
    let s = scene(
        vec![
            ground(20.0, 0),
            cuboid("box", Vec3::new(0.0, 0.5, 0.0), Vec3::splat(0.5), 1),
        ],
        vec![sun],
        camera.clone(),
    );
    let mut renderer = Renderer::new(&gpu, &s).unwrap();
    let builtin = ground_brightness(&mut renderer, &camera);
    renderer
        .set_environment("from above", &two_tone(4.0, 0.0))
        .unwrap();
    assert_eq!(renderer.environment().name(), "from above");
    let above = ground_brightness(&mut renderer, &camera);
    renderer
        .set_environment("from below", &two_tone(0.0, 4.0))
        .unwrap();
    let below = ground_brightness(&mut renderer, &camera);
    eprintln!(
        "ground: built-in sky {builtin:.1}, lit from above {above:.1}, from below {below:.1}"
    );
    // The ground faces up: light from below cannot reach it, light from
    // above does (measured: 35 against 238 code values; the built-in sky 149).
    assert!(above > below + 40.0, "above {above:.1}, below {below:.1}");
    assert!(
        (above - builtin).abs() > 5.0,
        "the map did not replace the sky"
    );
    assert_no_validation_messages(&gpu);
}
