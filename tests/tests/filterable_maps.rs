//! Filterable shadow maps (issue 20): VSM, EVSM2, EVSM4 and moment shadow
//! maps at 16 and 32 bits, scored against the reference tracer.
//!
//! - Light bleeding, where these methods are known to fail: a small slab
//!   under a wide one, both above the ground under a near-vertical sun, at
//!   growing separations. Deep inside the wide slab's shadow the truth is
//!   0; the bounds let light through at the small slab's shadow edge, the
//!   more the farther apart the two depths are. Recorded as the
//!   `light-bleeding` sweep; EVSM4 and MSM at 32 bits must stay below 1 %.
//! - Precision: EVSM4's error against the exponent at 16 and 32 bits
//!   (16-bit floats hold exponents up to 5.54 only), recorded as the
//!   `moment-precision` sweep.
//! - Accuracy on the built-in scenes: every variant's mean absolute error
//!   on `bench` (sun, cascades) and `room` (point light, cube faces) next
//!   to 5×5 PCF, which blurs as wide as their default prefilter.
//! - The kept moment atlas: with the tile cache on and one mesh moving, the
//!   moments of the tiles not drawn are reused, and every frame matches a
//!   renderer that makes every tile's moments afresh.

use glam::{Mat4, Vec3};
use penumbra_device::Gpu;
use penumbra_passes::scene::{Camera, Scene};
use penumbra_passes::shadow::{MomentKind, ShadowFilter, ShadowSettings};
use penumbra_passes::{CaptureTarget, FrameCapture, RenderSettings, Renderer};
use penumbra_reference::{Reference, Request, SoftShadowParams};
use penumbra_tests::accuracy::{capture, view_settings, SHADOW_SIZE, SHADOW_TARGETS};
use penumbra_tests::scenes::{cuboid, ground, scene, sun};
use penumbra_tests::sweeps::{self, Sweep};
use penumbra_tests::{assert_no_validation_messages, validated_gpu};

/// Every filterable variant, 32-bit first.
fn variants() -> Vec<ShadowFilter> {
    [32, 16]
        .into_iter()
        .flat_map(|bits| MomentKind::ALL.map(|kind| ShadowFilter::Moments { kind, bits }))
        .collect()
}

/// Height of the lower slab above the ground, meters.
const LOWER_HEIGHT: f32 = 1.0;

/// Half the side of both slabs, meters.
const SLAB_HALF: f32 = 1.5;

/// The direction the bleeding scene's sun travels (45 degrees elevation,
/// its shadows cast toward the camera).
const BLEED_SUN: Vec3 = Vec3::new(0.7, -1.0, 0.7);

/// The bleeding scene: the ground and two 3 m slabs, the lower one at
/// [`LOWER_HEIGHT`] and the upper one `separation` meters above it, placed
/// so that the light sees both: the upper slab's shadow covers half of the
/// lower one's, and its edge crosses the middle of it. Along that edge
/// every shadow-map texel sees one slab or the other, and a filter window
/// holding both depths lets light through there where the truth has none.
fn bleeding_scene(separation: f32) -> Scene {
    let upper = LOWER_HEIGHT + separation;
    // Where a point at `height` above the origin casts its shadow.
    let along = |height: f32| Vec3::new(BLEED_SUN.x, 0.0, BLEED_SUN.z) * height / -BLEED_SUN.y;
    let shadow_centre = along(LOWER_HEIGHT);
    let upper_centre = shadow_centre - along(upper) + Vec3::new(0.0, upper, -SLAB_HALF);
    let slab = Vec3::new(SLAB_HALF, 0.05, SLAB_HALF);
    scene(
        vec![
            ground(40.0, 0),
            cuboid("lower", Vec3::new(0.0, LOWER_HEIGHT, 0.0), slab, 1),
            cuboid("upper", upper_centre, slab, 1),
        ],
        vec![sun(BLEED_SUN)],
        Camera::looking_at(
            "above",
            shadow_centre + Vec3::new(3.5, 4.0, 3.5),
            shadow_centre + Vec3::new(0.5, 0.0, 0.5),
            0.9,
        ),
    )
}

/// Size of the bleeding views.
const BLEED_SIZE: u32 = 256;

/// Pixels this far (in pixels) from any exactly lit pixel count as deep
/// shadow: a filter's own blur cannot reach them.
const DEEP: i32 = 6;

/// Light bleeding of one render: the fraction of deep-shadow ground pixels
/// (exact visibility 0, every pixel within [`DEEP`] too) rendered brighter
/// than 0.1; and the mean absolute error over every receiver.
fn bleeding(frame: &FrameCapture, exact: &[f32], receives: &[bool]) -> (f64, f64) {
    let (w, h) = (frame.width as i32, frame.height as i32);
    let rendered = &frame.shadow_visibility.as_ref().unwrap()[0];
    let shadowed = |x: i32, y: i32| {
        x >= 0 && y >= 0 && x < w && y < h && {
            let i = (y * w + x) as usize;
            receives[i] && exact[i] < 0.5
        }
    };
    let (mut deep, mut bled, mut abs_sum, mut receivers) = (0usize, 0usize, 0.0f64, 0usize);
    for y in 0..h {
        for x in 0..w {
            let i = (y * w + x) as usize;
            if !receives[i] {
                continue;
            }
            receivers += 1;
            abs_sum += f64::from((rendered[i] - exact[i]).abs());
            let is_deep =
                (-DEEP..=DEEP).all(|dy| (-DEEP..=DEEP).all(|dx| shadowed(x + dx, y + dy)));
            if is_deep {
                deep += 1;
                bled += usize::from(rendered[i] > 0.1);
            }
        }
    }
    assert!(deep > 2000, "only {deep} deep-shadow pixels in view");
    (bled as f64 / deep as f64, abs_sum / receivers.max(1) as f64)
}

/// The visibility of `scene`'s sun with `shadows` at [`BLEED_SIZE`], with
/// its exact hard visibility and receivers.
struct BleedView {
    frame: FrameCapture,
    exact: Vec<f32>,
    receives: Vec<bool>,
}

fn render_bleed_view(gpu: &Gpu, scene: &Scene, shadows: ShadowSettings) -> BleedView {
    let mut renderer = Renderer::new(gpu, scene).unwrap();
    let settings = RenderSettings {
        width: BLEED_SIZE,
        height: BLEED_SIZE,
        shadows,
        ..RenderSettings::default()
    };
    let frame = capture(gpu, &mut renderer, scene, 0, &settings, &SHADOW_TARGETS);
    let maps = Reference::new(scene)
        .unwrap()
        .evaluate(&frame, &Request::hard())
        .unwrap();
    let exact = maps.hard.unwrap().swap_remove(0);
    let receives = maps.receives[0]
        .iter()
        .zip(&maps.foreground)
        .map(|(r, f)| *r && *f)
        .collect();
    BleedView {
        frame,
        exact,
        receives,
    }
}

/// The sweep's configurations: every variant with the default bleeding
/// reduction, and the 32-bit ones without it.
fn bleeding_configs() -> Vec<(String, ShadowSettings)> {
    let mut configs: Vec<(String, ShadowSettings)> = variants()
        .into_iter()
        .map(|f| (f.label(), ShadowSettings::with_filter(f)))
        .collect();
    for kind in MomentKind::ALL {
        let mut s = ShadowSettings::with_filter(ShadowFilter::Moments { kind, bits: 32 });
        s.moments.bleed_reduction = 0.0;
        configs.push((format!("{}, no reduction", s.filter.label()), s));
    }
    configs
}

/// The light-bleeding sweep.
#[test]
fn light_bleeding_sweep() {
    let gpu = validated_gpu();
    let mut sweep = Sweep::new(
        "light-bleeding",
        "Light bleeding of filterable maps: two slabs the light sees side by side",
        "separation of the two slabs (m)",
        "deep-shadow pixels brighter than 0.1 (fraction)",
    )
    .with_threshold(0.01);
    let configs = bleeding_configs();
    let mut worst = vec![0.0f64; configs.len()];
    for separation in [0.25, 0.5, 1.0, 2.0, 4.0, 8.0] {
        let scene = bleeding_scene(separation);
        for (c, (label, shadows)) in configs.iter().enumerate() {
            let view = render_bleed_view(&gpu, &scene, *shadows);
            let (bled, mae) = bleeding(&view.frame, &view.exact, &view.receives);
            eprintln!(
                "separation {separation} m: {label}: bleeding {:.3} %, MAE {mae:.4}",
                bled * 100.0
            );
            sweep.push(label, separation.into(), bled);
            worst[c] = worst[c].max(bled);
        }
    }
    sweeps::record(&sweep);
    let worst_of = |label: &str| {
        let c = configs.iter().position(|(l, _)| l == label).unwrap();
        worst[c]
    };
    for ((label, _), worst) in configs.iter().zip(&worst) {
        eprintln!("{label}: worst bleeding {:.3} %", worst * 100.0);
    }
    // Measured: 0 % for both (VSM 6.4 %, EVSM2 0.31 %).
    for label in ["evsm4", "msm"] {
        assert!(
            worst_of(label) < 0.01,
            "{label}: {:.3} % of deep-shadow pixels bleed",
            worst_of(label) * 100.0
        );
    }
    // The reduction must help where VSM bleeds.
    assert!(
        worst_of("vsm") < worst_of("vsm, no reduction"),
        "VSM bleeds {:.3} % with the reduction, {:.3} % without",
        worst_of("vsm") * 100.0,
        worst_of("vsm, no reduction") * 100.0
    );
    assert_no_validation_messages(&gpu);
}

/// The precision sweep: EVSM's light bleeding against its exponents (both
/// warps alike), at 16 and 32 bits, on the bleeding scene at its worst
/// separation (8 m); MSM, which has no exponent, at both widths for
/// comparison. The mean absolute errors are printed.
#[test]
fn moment_precision_sweep() {
    let gpu = validated_gpu();
    let mut sweep = Sweep::new(
        "moment-precision",
        "Filterable maps: light bleeding against the EVSM exponent, 16 and 32 bits",
        "EVSM exponent (clamped to 5.54 at 16 bits)",
        "deep-shadow pixels brighter than 0.1 (fraction)",
    );
    let scene = bleeding_scene(8.0);
    let exponents = [1.0, 2.5, 5.0, 10.0, 20.0, 40.0];
    let mut results = std::collections::HashMap::new();
    for bits in [32, 16] {
        for kind in [MomentKind::Evsm2, MomentKind::Evsm4, MomentKind::Msm] {
            for exponent in exponents {
                let mut s = ShadowSettings::with_filter(ShadowFilter::Moments { kind, bits });
                s.moments.exponents = [exponent; 2];
                let label = s.filter.label();
                // MSM has no exponent: one render stands for every x.
                let (bled, mae) = match results.get(&(label.clone(), 0.0f32.to_bits())) {
                    Some(&r) if kind == MomentKind::Msm => r,
                    _ => {
                        let view = render_bleed_view(&gpu, &scene, s);
                        bleeding(&view.frame, &view.exact, &view.receives)
                    }
                };
                let key = if kind == MomentKind::Msm {
                    0.0
                } else {
                    exponent
                };
                results.insert((label.clone(), f32::to_bits(key)), (bled, mae));
                eprintln!(
                    "{label} exponent {exponent}: MAE {mae:.4}, bleeding {:.3} %",
                    bled * 100.0
                );
                sweep.push(&label, exponent.into(), bled);
            }
        }
    }
    sweeps::record(&sweep);
    let at = |label: &str, exponent: f32| results[&(label.to_string(), exponent.to_bits())];
    // 16-bit floats cannot hold a larger warp: every exponent above 5.54
    // gives the same map.
    assert_eq!(at("evsm4-16", 20.0), at("evsm4-16", 40.0));
    // At 32 bits the default warp separates the slabs' depths: EVSM4
    // bleeds less than with the gentlest one.
    assert!(
        at("evsm4", 40.0).0 < at("evsm4", 1.0).0,
        "evsm4: bleeding {:.3} % at exponent 40, {:.3} % at 1",
        at("evsm4", 40.0).0 * 100.0,
        at("evsm4", 1.0).0 * 100.0
    );
    assert_no_validation_messages(&gpu);
}

/// Every filterable variant against the reference on `bench` (the sun's
/// cascades) and `room` (a point light's cube faces), next to 5×5 PCF.
#[test]
fn filterable_maps_on_the_builtin_scenes() {
    let gpu = validated_gpu();
    for name in ["bench", "room"] {
        let scene = Scene::builtin(name).unwrap();
        let mut renderer = Renderer::new(&gpu, &scene).unwrap();
        let reference = Reference::new(&scene).unwrap();
        let no_ao = Default::default();
        let grid5 = ShadowFilter::Grid { size: 5 };
        let score = |renderer: &mut Renderer, filter: ShadowFilter| {
            let settings = view_settings(SHADOW_SIZE, filter, Clone::clone(&no_ao));
            let frame = capture(&gpu, renderer, &scene, 0, &settings, &SHADOW_TARGETS);
            let maps = reference
                .evaluate(
                    &frame,
                    &Request::hard().with_soft(SoftShadowParams {
                        samples_per_axis: 12,
                    }),
                )
                .unwrap();
            let truth = &maps.soft.as_ref().unwrap()[0];
            let rendered = &frame.shadow_visibility.as_ref().unwrap()[0];
            let scored: Vec<usize> = (0..truth.len())
                .filter(|&i| maps.foreground[i] && maps.receives[0][i])
                .collect();
            let sum: f64 = scored
                .iter()
                .map(|&i| f64::from((rendered[i] - truth[i]).abs()))
                .sum();
            sum / scored.len().max(1) as f64
        };
        let pcf = score(&mut renderer, grid5);
        for filter in variants() {
            let mae = score(&mut renderer, filter);
            eprintln!("{name}: {}: MAE {mae:.4} (grid5 {pcf:.4})", filter.label());
            // Measured: at most 0.74x grid5's on bench, 0.48x on room.
            assert!(
                mae <= pcf,
                "{name}: {} MAE {mae:.4}, worse than grid5's {pcf:.4}",
                filter.label()
            );
        }
    }
    assert_no_validation_messages(&gpu);
}

/// With the tile cache on, one mesh moving redraws only the tiles it
/// reaches, and the moments of the others are kept: every frame's mask
/// (every light of `street`) matches a renderer that draws every tile and
/// makes every tile's moments afresh, and so does a frame after the
/// prefilter changed (which must make every tile's moments again).
#[test]
fn kept_moments_match_fresh_ones() {
    let gpu = validated_gpu();
    let scene = Scene::builtin("street").unwrap();
    let mesh = scene
        .meshes
        .iter()
        .position(|m| m.name.contains("lamp"))
        .expect("a lamp mesh");
    let mut cached = Renderer::new(&gpu, &scene).unwrap();
    let mut fresh = Renderer::new(&gpu, &scene).unwrap();
    let mut settings = RenderSettings {
        width: 192,
        height: 108,
        shadows: ShadowSettings::with_filter(ShadowFilter::Moments {
            kind: MomentKind::Evsm4,
            bits: 32,
        }),
        ..RenderSettings::default()
    };
    let mut fresh_settings = settings.clone();
    fresh_settings.shadows.cache_tiles = false;
    let camera = &scene.cameras[0];
    let targets = [CaptureTarget::ShadowMask];
    let mut reused = 0;
    for frame in 0..5 {
        if frame == 4 {
            settings.shadows.moments.blur = 3;
            fresh_settings.shadows.moments.blur = 3;
        }
        if (1..4).contains(&frame) {
            let offset = Mat4::from_translation(Vec3::new(0.3 * frame as f32, 0.0, 0.0));
            cached.set_mesh_transform(mesh, offset).unwrap();
            fresh.set_mesh_transform(mesh, offset).unwrap();
        }
        let a = cached.capture_frame(camera, &settings, &targets).unwrap();
        let b = fresh
            .capture_frame(camera, &fresh_settings, &targets)
            .unwrap();
        if frame > 0 {
            reused += cached.shadow_stats().tiles_reused;
        }
        let (a, b) = (
            a.shadow_visibility.as_ref().unwrap(),
            b.shadow_visibility.as_ref().unwrap(),
        );
        for (light, (a, b)) in a.iter().zip(b).enumerate() {
            let differing = a
                .iter()
                .zip(b)
                .filter(|(x, y)| (*x - *y).abs() > 1.5 / 255.0)
                .count();
            assert_eq!(
                differing, 0,
                "frame {frame}, light {light}: {differing} pixels differ from fresh moments"
            );
        }
    }
    assert!(reused > 0, "no tile was reused: the test proves nothing");
    assert_no_validation_messages(&gpu);
}
