//! Ray-traced shadows (issue 21): the resolve's ray queries against the
//! scene's acceleration structures, measured against the CPU reference at
//! the same surface points, on every built-in scene and camera that the
//! reference can check here.
//!
//! - Hard (one ray per light): at most 0.05 % of each scene's lit
//!   receivers misclassified, all its cameras and lights pooled (issue 21's
//!   target). Both trace the same triangles from the same snapped points and
//!   offset, so only rounding differs: rays that graze the smooth-shaded
//!   poles of `street` and `plaza` toward a nearby lamp (columns of 1 to 10
//!   pixels, all traced as shadowed) flip with the intersection arithmetic;
//!   so do single pixels in `forest`'s canopy, where a sun ray crosses
//!   dozens of leaf cards (moving the reference's points by 10⁻⁶ of their
//!   distance flips as many). Both snap their points along the pixel
//!   centre's ray: snapped toward the point rebuilt from depth, whose
//!   rounding moves it sideways by millimetres, `forest` disagreed on 0.39 %.
//! - Soft (64 rays per light over its source, the sun 4× its size as the
//!   benchmark draws it): within the sampling noise of the reference's soft
//!   truth in the penumbrae.
//! - A moved mesh: its structure is rebuilt, so the next frame's shadows
//!   follow it.
//!
//! On a device without ray queries the tests say so and check that the
//! filter is refused with a message naming the missing feature.

use glam::{Mat4, Vec3};
use penumbra_device::Gpu;
use penumbra_passes::ao::AoSettings;
use penumbra_passes::debug_view::DebugView;
use penumbra_passes::scene::Scene;
use penumbra_passes::shadow::ShadowFilter;
use penumbra_passes::{CaptureTarget, FrameCapture, Renderer};
use penumbra_reference::{Reference, ReferenceMaps, Request, SoftShadowParams};
use penumbra_tests::accuracy::{
    capture, save_comparison, view_settings, SHADOW_SIZE, SHADOW_TARGETS,
};
use penumbra_tests::{assert_no_validation_messages, validated_gpu};

/// Hard: the largest misclassified fraction of a scene's lit receivers.
const HARD_LIMIT: f64 = 0.0005;
/// Soft: rays per light per pixel.
const SOFT_RAYS: u32 = 64;
/// Soft: the lights' source radius scale (the benchmark's).
const SOFT_RADIUS_SCALE: f32 = 4.0;
/// Soft: the largest mean absolute error against the soft truth over the
/// penumbra (truth strictly between 0.02 and 0.98). 64 rays in a Hammersley
/// set have a standard error of at most 1/16 there, and the reference's
/// 144 samples about 0.04.
const SOFT_LIMIT: f64 = 0.05;

/// The device, or `None` (with the refusal checked) where it cannot trace.
fn tracing_gpu() -> Option<Gpu> {
    let gpu = validated_gpu();
    if gpu.info().features.ray_query {
        return Some(gpu);
    }
    let scene = Scene::builtin("demo").unwrap();
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let settings = view_settings(
        SHADOW_SIZE,
        ShadowFilter::RayTraced { rays: 1 },
        AoSettings::default(),
    );
    let Err(error) = renderer.capture_frame(&scene.cameras[0], &settings, &SHADOW_TARGETS) else {
        panic!("a ray-traced filter is refused without ray queries");
    };
    assert!(error.to_string().contains("VK_KHR_ray_query"), "{error}");
    eprintln!(
        "{} has no ray queries: ray-traced shadows are refused (checked); nothing to trace",
        gpu.info().name
    );
    None
}

/// Each light's (misclassified lit receivers, receivers) of `traced` against
/// the hard truth of `maps`.
fn hard_misses(traced: &FrameCapture, maps: &ReferenceMaps) -> Vec<(usize, usize)> {
    let exact = maps.hard.as_ref().unwrap();
    let vis = traced.shadow_visibility.as_ref().unwrap();
    (0..exact.len())
        .map(|light| {
            let scored: Vec<usize> = (0..maps.receives[light].len())
                .filter(|&i| maps.foreground[i] && maps.receives[light][i])
                .collect();
            let wrong = scored
                .iter()
                .filter(|&&i| (vis[light][i] > 0.5) != (exact[light][i] > 0.5))
                .count();

            (wrong, scored.len())
        })
        .collect()
}

/// Writes each light's traced | exact | difference images of one view as
/// `traced-{scene}-{camera}-{light}` (see [`save_comparison`]).
fn save_traced_views(name: &str, camera: usize, traced: &FrameCapture, maps: &ReferenceMaps) {
    let exact = maps.hard.as_ref().unwrap();
    let vis = traced.shadow_visibility.as_ref().unwrap();
    for (light, exact) in exact.iter().enumerate() {
        let masked: Vec<f32> = (0..exact.len())
            .map(|i| {
                if maps.foreground[i] {
                    exact[i]
                } else {
                    f32::NAN
                }
            })
            .collect();
        save_comparison(
            &format!("traced-{name}-{camera}-{light}"),
            &vis[light],
            &masked,
            traced.width,
            traced.height,
        );
    }
}

/// Traces every camera of `name` with one ray per light and checks the
/// scene's misclassified fraction of lit receivers.
fn hard_shadows_match_the_reference(name: &str) {
    let Some(gpu) = tracing_gpu() else {
        return;
    };
    let scene = Scene::builtin(name).unwrap();
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let reference = Reference::new(&scene).unwrap();
    let settings = view_settings(
        SHADOW_SIZE,
        ShadowFilter::RayTraced { rays: 1 },
        AoSettings::default(),
    );
    let (mut scene_wrong, mut scene_receivers) = (0usize, 0usize);
    for camera in 0..scene.cameras.len() {
        let traced = capture(
            &gpu,
            &mut renderer,
            &scene,
            camera,
            &settings,
            &SHADOW_TARGETS,
        );
        let maps = reference.evaluate(&traced, &Request::hard()).unwrap();
        let misses = hard_misses(&traced, &maps);
        save_traced_views(name, camera, &traced, &maps);
        for (light, &(wrong, receivers)) in misses.iter().enumerate() {
            if wrong > 0 {
                eprintln!(
                    "{name} camera {camera} light {light} ({}): {wrong} of {receivers} lit \
                     receivers misclassified",
                    scene.lights[light].name
                );
            }
        }
        let wrong: usize = misses.iter().map(|m| m.0).sum();
        let receivers: usize = misses.iter().map(|m| m.1).sum();
        eprintln!(
            "{name} camera {camera}: {wrong} of {receivers} lit receivers misclassified \
             ({:.3} %)",
            100.0 * wrong as f64 / receivers.max(1) as f64
        );
        scene_wrong += wrong;
        scene_receivers += receivers;
    }
    let fraction = scene_wrong as f64 / scene_receivers.max(1) as f64;
    eprintln!(
        "{name}: {scene_wrong} of {scene_receivers} lit receivers misclassified ({:.3} %)",
        100.0 * fraction
    );
    assert!(
        fraction <= HARD_LIMIT,
        "{name}: {:.3} % misclassified (limit {:.3} %)",
        100.0 * fraction,
        100.0 * HARD_LIMIT
    );
    assert_no_validation_messages(&gpu);
}

#[test]
fn hard_bench() {
    hard_shadows_match_the_reference("bench");
}

#[test]
fn hard_demo() {
    hard_shadows_match_the_reference("demo");
}

#[test]
fn hard_crevices() {
    hard_shadows_match_the_reference("crevices");
}

#[test]
fn hard_room() {
    hard_shadows_match_the_reference("room");
}

#[test]
fn hard_street() {
    hard_shadows_match_the_reference("street");
}

#[test]
fn hard_plaza() {
    hard_shadows_match_the_reference("plaza");
}

/// Soft shadows from 64 rays over each light's source against the
/// reference's soft truth (12×12 samples), on the scenes with sized lights.
#[test]
fn soft_shadows_agree_within_sampling_noise() {
    let Some(gpu) = tracing_gpu() else {
        return;
    };
    for name in ["bench", "crevices", "demo"] {
        let mut scene = Scene::builtin(name).unwrap();
        for light in &mut scene.lights {
            light.source_radius *= SOFT_RADIUS_SCALE;
        }
        let mut renderer = Renderer::new(&gpu, &scene).unwrap();
        let reference = Reference::new(&scene).unwrap();
        let settings = view_settings(
            SHADOW_SIZE,
            ShadowFilter::RayTraced { rays: SOFT_RAYS },
            AoSettings::default(),
        );
        let traced = capture(&gpu, &mut renderer, &scene, 0, &settings, &SHADOW_TARGETS);
        let request = Request::hard().with_soft(SoftShadowParams {
            samples_per_axis: 12,
        });
        let maps = reference.evaluate(&traced, &request).unwrap();
        for (light, l) in scene.lights.iter().enumerate() {
            let Some(p) = penumbra_error(&traced, &maps, light).filter(|_| l.source_radius > 0.0)
            else {
                continue;
            };
            eprintln!(
                "{name} light {light} ({}): penumbra MAE {:.4}, signed {:+.4}, over {} pixels",
                l.name, p.mae, p.signed, p.pixels
            );
            assert!(
                p.mae <= SOFT_LIMIT,
                "{name} light {light}: MAE {:.4}",
                p.mae
            );
        }
    }
    assert_no_validation_messages(&gpu);
}

/// The error of a traced soft shadow in a light's penumbra.
struct PenumbraError {
    mae: f64,
    signed: f64,
    pixels: usize,
}

/// `traced`'s error against the soft truth of `maps` for `light` over its
/// penumbra (truth strictly between 0.02 and 0.98); `None` where that is
/// under 100 pixels.
fn penumbra_error(
    traced: &FrameCapture,
    maps: &ReferenceMaps,
    light: usize,
) -> Option<PenumbraError> {
    let soft = &maps.soft.as_ref()?[light];
    let vis = &traced.shadow_visibility.as_ref()?[light];
    let penumbra: Vec<usize> = (0..maps.receives[light].len())
        .filter(|&i| maps.foreground[i] && maps.receives[light][i])
        .filter(|&i| soft[i] > 0.02 && soft[i] < 0.98)
        .collect();
    if penumbra.len() < 100 {
        return None;
    }
    let mean = |f: &dyn Fn(usize) -> f64| {
        penumbra.iter().map(|&i| f(i)).sum::<f64>() / penumbra.len() as f64
    };
    Some(PenumbraError {
        mae: mean(&|i| f64::from((vis[i] - soft[i]).abs())),
        signed: mean(&|i| f64::from(vis[i] - soft[i])),
        pixels: penumbra.len(),
    })
}

/// Few rays a frame, accumulated over frames (the shadow history of issue
/// 19, whose pattern moves every frame): with the camera still, the sun's
/// traced penumbra after 12 frames of 4 rays is at most 0.6× as far from
/// the soft truth as one frame's, on the scenes the hybrid is judged on.
#[test]
fn accumulated_traced_soft_shadows_converge() {
    let Some(gpu) = tracing_gpu() else {
        return;
    };
    const FRAMES: usize = 12;
    for name in ["bench", "crevices"] {
        let mut scene = Scene::builtin(name).unwrap();
        for light in &mut scene.lights {
            light.source_radius *= SOFT_RADIUS_SCALE;
        }
        let mut renderer = Renderer::new(&gpu, &scene).unwrap();
        let reference = Reference::new(&scene).unwrap();
        let mut settings = view_settings(
            SHADOW_SIZE,
            ShadowFilter::RayTraced { rays: 4 },
            AoSettings::default(),
        );
        settings.shadows.temporal = true;
        let camera = &scene.cameras[0];
        let frames: Vec<FrameCapture> = (0..FRAMES)
            .map(|_| {
                renderer
                    .capture_frame(camera, &settings, &SHADOW_TARGETS)
                    .unwrap()
            })
            .collect();
        let request = Request::hard().with_soft(SoftShadowParams {
            samples_per_axis: 12,
        });
        let maps = reference.evaluate(&frames[0], &request).unwrap();
        let first = penumbra_error(&frames[0], &maps, 0).unwrap();
        let last = penumbra_error(&frames[FRAMES - 1], &maps, 0).unwrap();
        eprintln!(
            "{name}: 4 rays, penumbra MAE {:.4} in the first frame, {:.4} after {FRAMES} \
             (ratio {:.2}; signed {:+.4} -> {:+.4})",
            first.mae,
            last.mae,
            last.mae / first.mae,
            first.signed,
            last.signed
        );
        assert!(
            last.mae <= 0.6 * first.mae,
            "{name}: accumulating did not converge: MAE {:.4} -> {:.4}",
            first.mae,
            last.mae
        );
    }
    assert_no_validation_messages(&gpu);
}

/// A mesh moved between frames: the next frames' traced shadows match the
/// reference of the moved scene, not the old one, in every frame slot (each
/// rebuilds its own top level), and again the old one once it moves back.
#[test]
fn a_moved_mesh_moves_its_traced_shadow() {
    let Some(gpu) = tracing_gpu() else {
        return;
    };
    let scene = Scene::builtin("demo").unwrap();
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let settings = view_settings(
        SHADOW_SIZE,
        ShadowFilter::RayTraced { rays: 1 },
        AoSettings::default(),
    );
    // The first frame builds the structures; then the largest mesh but the
    // ground moves, and back.
    capture(&gpu, &mut renderer, &scene, 0, &settings, &SHADOW_TARGETS);
    let mesh = (1..scene.meshes.len())
        .max_by_key(|&m| scene.meshes[m].indices.len())
        .expect("demo has props");
    let offset = Vec3::new(0.6, 0.0, 0.4);
    let mut moved = scene.clone();
    moved.translate_mesh(mesh, offset);
    let moved = Reference::new(&moved).unwrap();
    let unmoved = Reference::new(&scene).unwrap();
    let misses = |traced: &FrameCapture, reference: &Reference| -> usize {
        let maps = reference.evaluate(traced, &Request::hard()).unwrap();
        hard_misses(traced, &maps).iter().map(|m| m.0).sum()
    };
    for (translation, now, before, what) in [
        (offset, &moved, &unmoved, "moved"),
        (Vec3::ZERO, &unmoved, &moved, "moved back"),
    ] {
        renderer
            .set_mesh_transform(mesh, Mat4::from_translation(translation))
            .unwrap();
        for frame in 0..3 {
            let traced = capture(&gpu, &mut renderer, &scene, 0, &settings, &SHADOW_TARGETS);
            let (against_now, against_before) = (misses(&traced, now), misses(&traced, before));
            eprintln!(
                "mesh {mesh} {what}, frame {frame}: {against_now} pixels disagree with the \
                 scene as it is, {against_before} with the scene before"
            );
            assert!(
                against_before > 50 * (against_now + 1),
                "{what}, frame {frame}: the traced shadow did not follow the mesh: \
                 {against_now} misses against the scene as it is, {against_before} against \
                 the scene before"
            );
        }
    }
    assert_no_validation_messages(&gpu);
}

/// One frame of `settings` afresh (no shadow history): its capture and its
/// resolve's counters (traced lookups, all lookups).
fn render_counted(
    renderer: &mut Renderer,
    camera: &penumbra_passes::scene::Camera,
    settings: &penumbra_passes::RenderSettings,
) -> (FrameCapture, (u32, u32)) {
    renderer.reset_shadow_history();
    let submission = renderer.render(camera, settings, &SHADOW_TARGETS).unwrap();
    let counts = renderer.shadow_kernel_counts(submission).unwrap();
    (renderer.read_capture(submission).unwrap(), counts)
}

/// The hybrid (PCSS 16×16, 16 rays where it cannot decide) against the soft
/// truth, beside plain PCSS at the same points, on the scenes issue 21
/// names: its error is at most a quarter of PCSS's, and it traces only a
/// small fraction of its lookups (the rest it leaves to the map), in a pass
/// of their own (`shadow.trace`: the mask resolve lists them). So also with
/// a map of a quarter the resolution, whose texels cover more than 4
/// pixels: there the hybrid traces wherever the blocker search found a
/// caster (its footprint criterion; without it the hybrid measured 0.50×
/// PCSS's error on bench, with it 0.11×).
#[test]
fn the_hybrid_traces_where_the_map_is_unsure() {
    let Some(gpu) = tracing_gpu() else {
        return;
    };
    for name in ["bench", "crevices"] {
        let mut scene = Scene::builtin(name).unwrap();
        for light in &mut scene.lights {
            light.source_radius *= SOFT_RADIUS_SCALE;
        }
        let mut renderer = Renderer::new(&gpu, &scene).unwrap();
        let reference = Reference::new(&scene).unwrap();
        let camera = &scene.cameras[0];
        let render = |renderer: &mut Renderer, filter, scale: f32| {
            let mut settings = view_settings(SHADOW_SIZE, filter, AoSettings::default());
            settings.shadows.resolution_scale = scale;
            render_counted(renderer, camera, &settings)
        };
        let (hybrid, (traced, lookups)) =
            render(&mut renderer, ShadowFilter::Hybrid { rays: 16 }, 1.0);
        // The mask resolve listed its traced lookups for a pass of their own.
        renderer.finish().unwrap();
        let summary = renderer.executor().profile().summary();
        assert!(
            summary.iter().any(|p| p.name == "shadow.trace"),
            "{name}: no deferred trace pass in {:?}",
            summary.iter().map(|p| &p.name).collect::<Vec<_>>()
        );
        let (pcss, _) = render(&mut renderer, penumbra_tests::accuracy::PCSS, 1.0);
        let request = Request::hard().with_soft(SoftShadowParams {
            samples_per_axis: 12,
        });
        let maps = reference.evaluate(&hybrid, &request).unwrap();
        let soft = &maps.soft.as_ref().unwrap()[0];
        let scored: Vec<usize> = (0..maps.receives[0].len())
            .filter(|&i| maps.foreground[i] && maps.receives[0][i])
            .collect();
        let mae = |capture: &FrameCapture| {
            let vis = &capture.shadow_visibility.as_ref().unwrap()[0];
            scored
                .iter()
                .map(|&i| f64::from((vis[i] - soft[i]).abs()))
                .sum::<f64>()
                / scored.len() as f64
        };
        let (hybrid_mae, pcss_mae) = (mae(&hybrid), mae(&pcss));
        let fraction = f64::from(traced) / f64::from(lookups.max(1));
        eprintln!(
            "{name}: hybrid MAE {hybrid_mae:.5} against PCSS {pcss_mae:.5} ({:.2}x), {:.1} % of \
             {lookups} lookups traced",
            hybrid_mae / pcss_mae,
            100.0 * fraction
        );
        assert!(
            hybrid_mae <= 0.25 * pcss_mae,
            "{name}: hybrid MAE {hybrid_mae:.5} is more than a quarter of PCSS's {pcss_mae:.5}"
        );
        assert!(
            lookups > 0 && fraction > 0.0 && fraction < 0.25,
            "{name}: {traced} of {lookups} lookups traced"
        );
        let (coarse, (coarse_traced, _)) =
            render(&mut renderer, ShadowFilter::Hybrid { rays: 16 }, 0.25);
        let (coarse_pcss, _) = render(&mut renderer, penumbra_tests::accuracy::PCSS, 0.25);
        let (coarse_mae, coarse_pcss_mae) = (mae(&coarse), mae(&coarse_pcss));
        eprintln!(
            "{name}, map at 0.25: hybrid MAE {coarse_mae:.5} against PCSS {coarse_pcss_mae:.5} \
             ({:.2}x), {coarse_traced} lookups traced (against {traced})",
            coarse_mae / coarse_pcss_mae
        );
        assert!(
            coarse_mae <= 0.25 * coarse_pcss_mae && coarse_traced > traced,
            "{name}, map at 0.25: hybrid MAE {coarse_mae:.5}, PCSS {coarse_pcss_mae:.5}, \
             {coarse_traced} traced against {traced}"
        );
    }
    assert_no_validation_messages(&gpu);
}

/// The hybrid's contacts: with contact shadows on, a march that finds an
/// occluder where the map sees light (an occluder the bias detached, or a
/// thin one the depth buffer thickens) hands the lookup to rays instead of
/// shadowing it. On the scenes issue 21 names, against the hard truth, the
/// hybrid with the march traces more lookups, misclassifies no more pixels
/// than the plain hybrid, and under half as many as PCSS with the march,
/// whose false hits it corrects (measured: bench 32 against 33 and 194,
/// crevices 2 against 2 and 66).
#[test]
fn the_hybrid_traces_contacts_the_march_finds() {
    let Some(gpu) = tracing_gpu() else {
        return;
    };
    for name in ["bench", "crevices"] {
        let scene = Scene::builtin(name).unwrap();
        let mut renderer = Renderer::new(&gpu, &scene).unwrap();
        let reference = Reference::new(&scene).unwrap();
        let camera = &scene.cameras[0];
        let mut render = |filter, contact: bool| {
            let mut settings = view_settings(SHADOW_SIZE, filter, AoSettings::default());
            settings.shadows.contact.enabled = contact;
            let (frame, (traced, _)) = render_counted(&mut renderer, camera, &settings);
            (frame, traced)
        };
        let hybrid = ShadowFilter::Hybrid { rays: 16 };
        let (plain, plain_traced) = render(hybrid, false);
        let (contact, contact_traced) = render(hybrid, true);
        let (marched, _) = render(penumbra_tests::accuracy::PCSS, true);
        let maps = reference.evaluate(&plain, &Request::hard()).unwrap();
        let wrong = |frame: &FrameCapture| hard_misses(frame, &maps)[0].0;
        let (plain_wrong, contact_wrong, marched_wrong) =
            (wrong(&plain), wrong(&contact), wrong(&marched));
        eprintln!(
            "{name}: misclassified: hybrid {plain_wrong} ({plain_traced} traced), with the \
             march {contact_wrong} ({contact_traced} traced), PCSS with the march \
             {marched_wrong}"
        );
        assert!(
            contact_traced > plain_traced,
            "{name}: the march added no traced lookups"
        );
        assert!(
            contact_wrong <= plain_wrong && 2 * contact_wrong < marched_wrong,
            "{name}: misclassified {contact_wrong} with the march, {plain_wrong} without, \
             {marched_wrong} for PCSS with the march"
        );
    }
    assert_no_validation_messages(&gpu);
}

/// The `traced` debug view shows the hybrid's classification: exactly the
/// lookups its counters report as traced are red, the rest is the light's
/// visibility in grey; without the hybrid the view is refused by name.
#[test]
fn the_traced_view_shows_what_the_hybrid_traced() {
    let Some(gpu) = tracing_gpu() else {
        return;
    };
    let scene = Scene::builtin("bench").unwrap();
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let mut settings = view_settings(
        SHADOW_SIZE,
        ShadowFilter::Hybrid { rays: 8 },
        AoSettings::default(),
    );
    settings.debug_view = Some(DebugView::Traced { light: 0 });
    let submission = renderer
        .render(&scene.cameras[0], &settings, &[CaptureTarget::Display])
        .unwrap();
    let (traced, lookups) = renderer.shadow_kernel_counts(submission).unwrap();
    let frame = renderer.read_capture(submission).unwrap();
    let display = frame.display.as_ref().unwrap();
    let red = display
        .chunks_exact(4)
        .filter(|p| i32::from(p[0]) - i32::from(p[1]) > 100)
        .count();
    let grey = display.chunks_exact(4).filter(|p| p[0] == p[1]).count();
    eprintln!("{red} red pixels, {traced} of {lookups} lookups traced, {grey} grey");
    assert!(traced > 0, "the hybrid traced nothing");
    assert_eq!(
        red, traced as usize,
        "red pixels are not the traced lookups"
    );
    assert_eq!(red + grey, display.len() / 4, "pixels neither red nor grey");
    settings.shadows.filter = penumbra_tests::accuracy::PCSS;
    let Err(error) = renderer.capture(&scene.cameras[0], &settings) else {
        panic!("the traced view needs the hybrid");
    };
    assert!(error.to_string().contains("--shadows hybrid"), "{error}");
    assert_no_validation_messages(&gpu);
}

/// Alpha-tested leaves: their cut-outs are tested hit by hit, so the
/// traced shadows are leaf-shaped like the reference's.
#[test]
fn hard_foliage() {
    hard_shadows_match_the_reference("foliage");
}

/// The million-triangle forest of instanced, alpha-tested trees.
#[test]
fn hard_forest() {
    hard_shadows_match_the_reference("forest");
}

/// Dense meshes under a spot light (issue 17's measuring scene).
#[test]
fn hard_gallery() {
    hard_shadows_match_the_reference("gallery");
}
