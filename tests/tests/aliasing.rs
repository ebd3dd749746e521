//! The aliasing sweep: hard-shadow error against the exact reference as the
//! ratio of eye to light sample size changes — a spot light at the eye
//! ("miner's lamp"), a sun facing the camera ("dueling frusta"), with and
//! without cascades, stable against tight fit, several atlas resolutions.
//! The error is the fraction of pixels (away from the exact shadow's edge)
//! whose rendered shadow disagrees with the traced one.

use glam::Vec3;
use penumbra_passes::scene::{Camera, Light, LightKind, Scene};
use penumbra_passes::shadow::{CascadeFit, ShadowFilter, ShadowSettings};
use penumbra_passes::RenderSettings;
use penumbra_tests::reference::compare_hard_shadows;
use penumbra_tests::scenes::{cuboid, ground, scene, sun_at};
use penumbra_tests::sweeps::{self, Sweep};
use std::cell::RefCell;

const SIZE: u32 = 160;

fn settings() -> RenderSettings {
    RenderSettings {
        width: SIZE,
        height: SIZE,
        shadows: ShadowSettings::with_filter(ShadowFilter::Hard),
        ..RenderSettings::default()
    }
}

fn error(scene: &Scene, settings: &RenderSettings) -> f32 {
    compare_hard_shadows(scene, 0, SIZE, settings, 0).0.error()
}

/// The miner's lamp: a spot light at the eye looking where the camera looks
/// samples the scene like the eye does, so even a small map is accurate.
#[test]
fn miners_lamp_matches_eye_sampling() {
    let mut scene = Scene::builtin("bench").unwrap();
    let camera = scene.cameras[0].clone();
    let lamp = Light {
        name: "miner's lamp".into(),
        kind: LightKind::Spot {
            position: camera.position + Vec3::new(0.3, 0.2, 0.0),
            direction: camera.forward(),
            range: None,
            inner_cone: 0.6,
            outer_cone: 0.7,
        },
        color: Vec3::ONE,
        intensity: 200.0,
        source_radius: 0.0,
    };
    scene.lights = vec![lamp];
    let e = error(&scene, &settings());
    eprintln!("miner's lamp: error {:.4}", e);
    assert!(e < 0.01, "miner's lamp error {e}");
}

/// Dueling frusta: the sun shines towards the camera, so a shadow texel
/// covers many pixels near the eye. Cascades and a tighter fit reduce the
/// error; more resolution reduces it further.
#[test]
fn dueling_frusta_sweep() {
    let mut scene = Scene::builtin("bench").unwrap();
    let camera = scene.cameras[0].clone();
    // The sun travels towards the camera, 25° above the horizon.
    let towards = -camera.forward() * Vec3::new(1.0, 0.0, 1.0);
    let direction = (towards.normalize() * 25f32.to_radians().cos()
        - Vec3::Y * 25f32.to_radians().sin())
    .normalize();
    scene.lights = vec![Light {
        name: "facing sun".into(),
        kind: LightKind::Directional { direction },
        color: Vec3::ONE,
        intensity: 3.0,
        source_radius: 0.0,
    }];
    let sweep = RefCell::new(
        Sweep::new(
            "aliasing-dueling-frusta",
            "Aliasing: sun facing the camera, error against shadow resolution",
            "shadow resolution scale",
            "pixels wrong (%)",
        )
        .with_log_x(),
    );
    let run = |count: u32, fit: CascadeFit, scale: f32| {
        let mut s = settings();
        s.shadows.cascades.count = count;
        s.shadows.cascades.fit = fit;
        s.shadows.resolution_scale = scale;
        let e = error(&scene, &s);
        eprintln!("dueling frusta: {count} cascade(s), {fit:?}, resolution x{scale}: error {e:.4}");
        let series = format!("{count} cascade(s), {fit:?} fit").to_lowercase();
        sweep
            .borrow_mut()
            .push(&series, scale.into(), f64::from(e) * 100.0);
        e
    };
    let scales: Vec<f32> = [0.25, 0.5, 1.0, 2.0]
        .iter()
        .map(|&s| run(4, CascadeFit::Stable, s))
        .collect();
    let four = scales[2];
    let one = run(1, CascadeFit::Stable, 1.0);
    let tight = run(4, CascadeFit::Tight, 1.0);
    for scale in [0.25, 0.5, 2.0] {
        run(1, CascadeFit::Stable, scale);
        run(4, CascadeFit::Tight, scale);
    }
    sweeps::record(&sweep.borrow());
    assert!(
        four <= one,
        "cascades should not be worse than one slice: {four} > {one}"
    );
    assert!(
        tight <= four * 1.5 + 0.002,
        "the tight fit should not be much worse: {tight} vs {four}"
    );
    assert!(
        scales[3] <= scales[0],
        "more resolution should not be worse: {scales:?}"
    );
    assert!(
        scales[3] < 0.02,
        "error at twice the resolution {:.4}",
        scales[3]
    );
}

/// Grazing receivers near the eye: the camera 20 cm above the ground
/// looking along it past a row of posts whose shadows cross the ground in
/// front of it, seen at 5–15°, so each shadow texel covers many pixels.
/// Cascades put resolution near the eye; more resolution reduces the error.
#[test]
fn grazing_receivers_near_the_eye() {
    let eye = Vec3::new(0.0, 0.2, 0.0);
    let camera = Camera::looking_at("low", eye, Vec3::new(0.0, 0.05, -4.0), 0.9);
    let mut meshes = vec![ground(40.0, 0)];
    for (i, z) in [-0.9f32, -1.7, -2.6, -3.6].into_iter().enumerate() {
        let x = if i % 2 == 0 { 0.45 } else { 0.6 };
        meshes.push(cuboid(
            &format!("post{i}"),
            Vec3::new(x, 0.15, z),
            Vec3::new(0.04, 0.15, 0.2),
            1,
        ));
    }
    let scene = scene(meshes, vec![sun_at(20.0, 0.0)], camera);
    let sweep = RefCell::new(
        Sweep::new(
            "aliasing-grazing",
            "Aliasing: grazing receivers near the eye, error against shadow resolution",
            "shadow resolution scale",
            "pixels wrong (%)",
        )
        .with_log_x(),
    );
    let run = |count: u32, scale: f32| {
        let mut s = settings();
        s.shadows.cascades.count = count;
        s.shadows.resolution_scale = scale;
        let (c, _) = compare_hard_shadows(&scene, 0, SIZE, &s, 0);
        let shadowed = c.exact_shadowed;
        assert!(shadowed > 300, "only {shadowed} shadowed pixels to judge");
        let e = c.error();
        eprintln!(
            "grazing: {count} cascade(s), resolution x{scale}: error {e:.4} ({shadowed} of {} scored pixels shadowed)",
            c.scored.len()
        );
        sweep.borrow_mut().push(
            &format!("{count} cascade(s)"),
            scale.into(),
            f64::from(e) * 100.0,
        );
        e
    };
    let one: Vec<f32> = [0.5, 1.0, 2.0].iter().map(|&s| run(1, s)).collect();
    let four: Vec<f32> = [0.5, 1.0, 2.0].iter().map(|&s| run(4, s)).collect();
    sweeps::record(&sweep.borrow());
    assert!(
        four[1] <= one[1],
        "cascades should not be worse near the eye: {four:?} vs {one:?}"
    );
    assert!(
        four[2] <= four[0],
        "more resolution should not be worse: {four:?}"
    );
    // One slice over the whole view is where this fails; resolution helps it.
    assert!(one[0] > 0.02 && one[2] < one[0], "one cascade: {one:?}");
    assert!(four[1] < 0.02, "error with 4 cascades {:.4}", four[1]);
}
