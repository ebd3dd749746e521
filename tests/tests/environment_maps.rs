//! Environment maps other than the built-in sky (issue 22's first step):
//! a map set through `Renderer::set_environment` lights the ambient term
//! from the next frame on, with validation on.

use glam::Vec3;
use penumbra_passes::ao::environment::EnvironmentImage;
use penumbra_passes::scene::Camera;
use penumbra_passes::settings::{AoMethod, AoSettings};
use penumbra_passes::shadow::{ShadowFilter, ShadowSettings};
use penumbra_passes::{CaptureTarget, RenderSettings, Renderer};
use penumbra_tests::scenes::{cuboid, ground, scene, sun_at, to_pixel};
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

/// A 64×32 map of radiance 0.1 with a lamp of radiance 200 and 0.15 rad
/// radius toward `lamp`.
fn lamp_map(lamp: Vec3) -> EnvironmentImage {
    let (width, height) = (64u32, 32u32);
    let texels = (0..width * height)
        .map(|k| {
            let (u, v) = (
                ((k % width) as f32 + 0.5) / width as f32,
                ((k / width) as f32 + 0.5) / height as f32,
            );
            let d = penumbra_passes::ao::environment::direction(u, v);
            [if d.dot(lamp).acos() < 0.15 {
                200.0
            } else {
                0.1
            }; 3]
        })
        .collect();
    EnvironmentImage {
        width,
        height,
        texels,
    }
}

/// An environment's bright region cast as a light: a box under a lamp 45
/// degrees up toward +X shadows the ground on its -X side, where the same
/// map as ambient light alone lights both sides alike.
#[test]
fn an_environments_bright_region_casts_a_shadow() {
    let gpu = validated_gpu();
    // A scene light of no intensity, so that no default sun is added.
    let mut dark = sun_at(60.0, 0.0);
    dark.intensity = 0.0;
    let camera = Camera::looking_at(
        "above",
        Vec3::new(0.0, 6.0, 4.0),
        Vec3::new(0.0, 0.0, 0.0),
        0.9,
    );
    let s = scene(
        vec![
            ground(20.0, 0),
            cuboid("box", Vec3::new(0.0, 0.5, 0.0), Vec3::splat(0.5), 1),
        ],
        vec![dark],
        camera.clone(),
    );
    let lamp = Vec3::new(1.0, 1.0, 0.0).normalize();
    let map = lamp_map(lamp);
    let mut renderer = Renderer::new(&gpu, &s).unwrap();
    let settings = RenderSettings {
        width: 128,
        height: 128,
        shadows: ShadowSettings::with_filter(ShadowFilter::Pcss {
            blocker_taps: 16,
            filter_taps: 16,
            adaptive: false,
        }),
        ..RenderSettings::default()
    };
    // Mean display value around ground points 1 m to either side of the box.
    let sides = |renderer: &mut Renderer| {
        let frame = renderer
            .capture_frame(&camera, &settings, &[CaptureTarget::Display])
            .unwrap();
        let display = frame.display.as_ref().unwrap();
        let at = |x: f32| {
            let (px, py) = to_pixel(frame.view_proj, Vec3::new(x, 0.0, 0.0), 128, 128).unwrap();
            let mut sum = 0.0;
            for dy in -2i32..=2 {
                for dx in -2i32..=2 {
                    let i = (((py as i32 + dy) * 128 + px as i32 + dx) * 4) as usize;
                    sum += f64::from(display[i])
                        + f64::from(display[i + 1])
                        + f64::from(display[i + 2]);
                }
            }
            sum / 75.0
        };
        (at(-1.0), at(1.0))
    };
    renderer.set_environment("lamp", &map).unwrap();
    let (shadow_side, lamp_side) = sides(&mut renderer);
    eprintln!("ambient only: -X side {shadow_side:.1}, +X side {lamp_side:.1}");
    assert!((shadow_side - lamp_side).abs() < 3.0);
    let lights = renderer
        .set_environment_with_lights("lamp", &map, 1, 1.0)
        .unwrap();
    assert_eq!(lights.len(), 1);
    assert!(lights[0].toward.dot(lamp) > 0.999, "{:?}", lights[0].toward);
    assert_eq!(renderer.light_count(), 2);
    let (shadow_side, lamp_side) = sides(&mut renderer);
    eprintln!("with the lamp as a light: -X side {shadow_side:.1}, +X side {lamp_side:.1}");
    // Measured: 45 against 225.
    assert!(
        shadow_side < 0.6 * lamp_side,
        "the lamp's light casts no shadow: {shadow_side:.1} against {lamp_side:.1}"
    );
    // Up to sixteen lights (pieces of the lamp: as many as its dozen
    // texels allow): two cascades each, and the scene's own light keeps
    // its tiles.
    let own_tiles = |renderer: &Renderer| -> Vec<u32> {
        let stats = renderer.shadow_stats();
        stats
            .tiles
            .iter()
            .filter(|t| t.light == 0)
            .map(|t| t.size)
            .collect()
    };
    let before = own_tiles(&renderer);
    let lights = renderer
        .set_environment_with_lights("lamp", &map, 16, 1.0)
        .unwrap();
    assert!((4..=16).contains(&lights.len()), "{} lights", lights.len());
    sides(&mut renderer);
    let stats = renderer.shadow_stats();
    assert_eq!(stats.dropped, 0);
    assert_eq!(own_tiles(&renderer), before);
    for light in 1..=lights.len() {
        let tiles = stats.tiles.iter().filter(|t| t.light == light).count();
        assert_eq!(tiles, 2, "environment light {light} has {tiles} tiles");
    }
    // Back to no lights: the scene's own light again, and alike sides.
    renderer
        .set_environment_with_lights("lamp", &map, 0, 1.0)
        .unwrap();
    assert_eq!(renderer.light_count(), 1);
    let (shadow_side, lamp_side) = sides(&mut renderer);
    assert!((shadow_side - lamp_side).abs() < 3.0);
    assert_no_validation_messages(&gpu);
}

/// Environment lighting against the truth (issue 22): a map's irradiance
/// with visibility, importance-sampled by the reference at the
/// rasterizer's surface points, against the renderer's with the whole map
/// as ambient light and with N = 1..16 of its lights cut out as shadowed
/// lights (the rest ambient), the ambient term either SH times hemisphere
/// AO or SSDO (without its bounce: the truth has no interreflection), for
/// the high-contrast studio map and the built-in sky. Recorded as the
/// `environment-lights` sweep (mean absolute error relative to the
/// unshadowed irradiance); `penumbra
/// bench --scaling environment` charts the same against cost on every
/// scene up to 64 lights.
#[test]
fn environment_lights_approach_the_truth() {
    let gpu = validated_gpu();
    let studio = EnvironmentImage::read_hdr(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/studio.hdr"),
    )
    .unwrap();
    let sky = EnvironmentImage::builtin_sky().unwrap();
    let mut sweep = penumbra_tests::sweeps::Sweep::new(
        "environment-lights",
        "Environment lighting against the truth: the map as N shadowed lights plus ambient",
        "environment lights N (0: all ambient)",
        "mean absolute error of the irradiance / the unshadowed irradiance",
    );
    let shadows = ShadowSettings::with_filter(ShadowFilter::Pcss {
        blocker_taps: 16,
        filter_taps: 16,
        adaptive: false,
    });
    let ambient_methods = [
        ("SH x AO", AoSettings::with_method(AoMethod::Hemisphere)),
        (
            "SSDO",
            AoSettings {
                bounce: 0.0,
                ..AoSettings::with_method(AoMethod::Ssdo)
            },
        ),
    ];
    for (name, environment, map) in [
        ("demo", "studio", &studio),
        ("crevices", "studio", &studio),
        ("demo", "sky", &sky),
    ] {
        let threshold = 4.0 * penumbra_passes::environment_lights::mean_luminance(map);
        let scene = penumbra_passes::scene::Scene::builtin(name).unwrap();
        let mut renderer = Renderer::new(&gpu, &scene).unwrap();
        let own = renderer.light_count() as usize;
        let reference = penumbra_reference::Reference::new(&scene).unwrap();
        let mut truth: Option<Vec<Vec3>> = None;
        let mut scale: Option<Vec<Option<Vec3>>> = None;
        let mut errors = vec![Vec::new(); ambient_methods.len()];
        for count in [0usize, 1, 2, 4, 8, 16] {
            let lights = renderer
                .set_environment_with_lights(environment, map, count, threshold)
                .unwrap();
            let sh = renderer.environment().read_sh(&gpu).unwrap();
            for ((method, ao), errors) in ambient_methods.iter().zip(&mut errors) {
                let settings = RenderSettings {
                    width: 160,
                    height: 90,
                    shadows,
                    ao: ao.clone(),
                    ..RenderSettings::default()
                };
                let frame = renderer
                    .capture_frame(
                        &scene.cameras[0],
                        &settings,
                        &penumbra_passes::environment_lights::IRRADIANCE_CAPTURES,
                    )
                    .unwrap();
                let truth = truth.get_or_insert_with(|| {
                    let points = reference.surface_points(&frame).unwrap();
                    reference
                        .environment_map_irradiance(&points, map, 16)
                        .unwrap()
                });
                let rendered = penumbra_passes::environment_lights::rendered_irradiance(
                    &frame,
                    &sh,
                    &lights,
                    own,
                    ao.sky_intensity,
                );
                // N = 0 comes first: its SH is the whole map's.
                let scale = scale.get_or_insert_with(|| {
                    penumbra_passes::environment_lights::unshadowed_irradiance(&frame, &sh)
                });
                let relative =
                    penumbra_passes::environment_lights::relative_error(&rendered, truth, scale);
                eprintln!(
                    "{name}, {environment}, {method}: {} environment lights: relative MAE {relative:.4}",
                    lights.len()
                );
                sweep.push(
                    &format!("{name}, {environment}, {method}"),
                    count as f64,
                    relative,
                );
                errors.push(relative);
            }
        }
        // Measured (error / unshadowed irradiance), all ambient → best of
        // 1..16 lights: demo/studio SH x AO 0.065 → 0.022, SSDO 0.274 →
        // 0.021 (SSDO samples the small lamp with a few directions);
        // crevices/studio 0.093 → 0.035, 0.265 → 0.033; demo/sky 0.063 and
        // 0.050 → 0.066 and 0.067 (the sky's bright part is broad: a few
        // lights shadow it worse than AO does).
        if environment != "studio" {
            continue; // recorded; the target is the high-contrast map's
        }
        for ((method, _), errors) in ambient_methods.iter().zip(&errors) {
            let best = errors[1..].iter().copied().fold(f64::INFINITY, f64::min);
            assert!(
                best <= 0.5 * errors[0],
                "{name}, {method}: the best of N = 1..16 lights has {best:.4}, ambient alone {:.4}",
                errors[0]
            );
        }
    }
    penumbra_tests::sweeps::record(&sweep);
    assert_no_validation_messages(&gpu);
}
