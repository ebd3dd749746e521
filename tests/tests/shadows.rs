//! Shadow maps on lavapipe with validation on: goldens per light type, an
//! atlas of 32 spot lights, tiles sized by each light's size on screen,
//! cascade stability under sub-texel fit motion, and the depth bias
//! against exact visibility from 2° to 88° of elevation, including where
//! it puts a shadow.

use glam::Vec3;
use penumbra_passes::scene::{Camera, Light, LightKind, Scene};
use penumbra_passes::shadow::{BiasMode, BiasSettings, CascadeFit, ShadowFilter, ShadowSettings};
use penumbra_passes::{CaptureTarget, FrameCapture, RenderSettings, Renderer};
use penumbra_tests::scenes::{cuboid, ground, scene, sun_at, to_pixel};
use penumbra_tests::sweeps::{self, Sweep};
use penumbra_tests::{assert_no_validation_messages, golden, validated_gpu};

fn settings(size: u32, filter: ShadowFilter) -> RenderSettings {
    RenderSettings {
        width: size,
        height: size,
        shadows: ShadowSettings::with_filter(filter),
        ..RenderSettings::default()
    }
}

/// A frame of `renderer` with the depth and the shadow mask captured.
fn depth_and_mask(renderer: &mut Renderer, camera: &Camera, s: &RenderSettings) -> FrameCapture {
    renderer
        .capture_frame(
            camera,
            s,
            &[CaptureTarget::Depth, CaptureTarget::ShadowMask],
        )
        .unwrap()
}

/// One golden per light type: the sun's cascades (bench), a point light's
/// cube faces (room) and many spot lights (street).
#[test]
fn goldens_per_light_type() {
    let gpu = validated_gpu();
    let mut goldens = golden::Checks::new();
    for (name, filter) in [
        ("bench", ShadowFilter::Hw2x2),
        ("room", ShadowFilter::Hw2x2),
        ("street", ShadowFilter::Hw2x2),
        ("bench", ShadowFilter::Hard),
    ] {
        let scene = Scene::builtin(name).unwrap();
        let mut renderer = Renderer::new(&gpu, &scene).unwrap();
        let capture = renderer
            .capture(&scene.cameras[0], &settings(256, filter))
            .unwrap();
        let stats = renderer.shadow_stats();
        assert!(!stats.tiles.is_empty(), "{name}: no shadow tiles");
        goldens.check(
            &format!("shadow-{name}-{filter:?}").to_lowercase(),
            &capture.rgba,
            256,
            256,
        );
    }
    goldens.finish();
    assert_no_validation_messages(&gpu);
}

/// 32 spot lights in one atlas: each light's own caster shadows the ground
/// point behind it, and leaves the point on the other side lit.
#[test]
fn atlas_holds_32_spot_lights() {
    let gpu = validated_gpu();
    let mut meshes = vec![ground(60.0, 0)];
    let mut lights = Vec::new();
    let mut probes = Vec::new();
    for row in 0..4 {
        for col in 0..8 {
            let l = Vec3::new(col as f32 * 5.0 - 17.5, 4.0, row as f32 * 5.0 - 7.5);
            lights.push(Light {
                name: format!("spot {row} {col}"),
                kind: LightKind::Spot {
                    position: l,
                    direction: Vec3::NEG_Y,
                    range: Some(8.0),
                    inner_cone: 0.6,
                    outer_cone: 0.75,
                },
                color: Vec3::ONE,
                intensity: 20.0,
                source_radius: 0.0,
            });
            // A slab 0.5 m beside the light's axis, up to 2.5 m: it hides the
            // ground point 1 m beyond it from this light only. Slabs sit on the
            // side facing the camera's axis so that, seen in perspective from
            // above, they never cover their own probe.
            let side = if l.x > 0.0 { -1.0 } else { 1.0 };
            meshes.push(cuboid(
                "slab",
                l * Vec3::new(1.0, 0.0, 1.0) + Vec3::new(0.5 * side, 1.25, 0.0),
                Vec3::new(0.1, 1.25, 0.4),
                1,
            ));
            probes.push((
                l + Vec3::new(side, -4.0, 0.0),
                l + Vec3::new(-side, -4.0, 0.0),
            ));
        }
    }
    let camera = Camera::looking_at("top", Vec3::new(0.0, 45.0, 0.01), Vec3::ZERO, 0.9);
    let scene = scene(meshes, lights, camera.clone());
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let s = settings(512, ShadowFilter::Hard);
    let frame = renderer
        .capture_frame(&camera, &s, &[CaptureTarget::ShadowMask])
        .unwrap();
    let stats = renderer.shadow_stats();
    assert_eq!(stats.tiles.len(), 32, "{stats:?}");
    assert_eq!(stats.dropped, 0);
    let mask = frame.shadow_visibility.as_ref().unwrap();
    let pixel = |p: Vec3| {
        let (x, y) = to_pixel(frame.view_proj, p, 512, 512).expect("probe on screen");
        (y * 512 + x) as usize
    };
    for (i, (shadowed, lit)) in probes.iter().enumerate() {
        assert_eq!(
            mask[i][pixel(*shadowed)],
            0.0,
            "light {i}: the point behind its slab is lit"
        );
        assert_eq!(
            mask[i][pixel(*lit)],
            1.0,
            "light {i}: the open point is shadowed"
        );
    }
    assert_no_validation_messages(&gpu);
}

/// A spot light's tile follows the light's size on screen: walking the
/// camera towards the light the tile grows, step by step, up to the atlas
/// budget and no further; walking back it shrinks to the smallest tile.
/// Every frame's side is what the planner's rule gives for the light's
/// projected size `s` (the diameter of its sphere of influence in pixels):
/// with hysteresis `h` a side `T` is kept while `T/(2h) < s <= T*h`, so a
/// side strictly between the floor and the budget satisfies exactly that.
#[test]
fn atlas_tile_follows_the_lights_size_on_screen() {
    use penumbra_passes::shadow::atlas::DEFAULT_HYSTERESIS as H;
    let gpu = validated_gpu();
    let light = Vec3::new(0.0, 1.5, 0.0);
    let range = 2.0;
    let spot = Light {
        name: "spot".into(),
        kind: LightKind::Spot {
            position: light,
            direction: Vec3::NEG_Y,
            range: Some(range),
            inner_cone: 0.5,
            outer_cone: 0.7,
        },
        color: Vec3::ONE,
        intensity: 20.0,
        source_radius: 0.0,
    };
    let yfov = 1.0f32;
    // The camera walks along one line towards the light, always facing it.
    let away = Vec3::new(0.3, 0.5, 1.0).normalize();
    let camera_at = |d: f32| Camera::looking_at("walk", light + away * d, light, yfov);
    let scene = scene(
        vec![
            ground(8.0, 0),
            cuboid("box", Vec3::new(0.0, 0.25, 0.0), Vec3::splat(0.25), 1),
        ],
        vec![spot],
        camera_at(60.0),
    );
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    // A small image with a large resolution scale, so the light's size on
    // screen spans tiles from the floor (32) past the smallest budget (256).
    let size = 64u32;
    let mut s = settings(size, ShadowFilter::Hard);
    s.shadows.atlas_size = 256;
    s.shadows.resolution_scale = 8.0;
    let (budget, floor) = (s.shadows.atlas_size, s.shadows.min_tile);
    let screen = size as f32 * s.shadows.resolution_scale;
    let pixels_per_tangent = screen / (2.0 * (0.5 * yfov).tan());
    let on_screen = |d: f32| (2.0 * (range / d).asin().tan() * pixels_per_tangent).min(screen);
    let approach = [
        128.0f32, 96.0, 64.0, 48.0, 32.0, 24.0, 16.0, 12.0, 8.0, 6.0, 4.0, 3.0,
    ];
    let walk: Vec<f32> = approach
        .iter()
        .chain(approach.iter().rev().skip(1))
        .copied()
        .collect();
    let mut sides = Vec::new();
    for (step, &d) in walk.iter().enumerate() {
        renderer.capture(&camera_at(d), &s).unwrap();
        let stats = renderer.shadow_stats();
        assert_eq!(stats.tiles.len(), 1, "distance {d}: {stats:?}");
        assert_eq!(stats.atlas_budget, budget);
        let t = stats.tiles[0].size;
        let px = on_screen(d);
        eprintln!("step {step}: camera {d:>4} m from the light, {px:>6.1} px on screen: tile {t}");
        assert!(
            t.is_power_of_two() && (floor..=budget).contains(&t),
            "distance {d}: tile {t} outside {floor}..={budget}"
        );
        let side = t as f32;
        if t == budget {
            assert!(
                px > side / (2.0 * H),
                "distance {d}: {px:.1} px on screen got the whole budget {t}"
            );
        } else if t == floor {
            assert!(
                px <= side * H,
                "distance {d}: {px:.1} px on screen got only the floor {t}"
            );
        } else {
            assert!(
                side / (2.0 * H) < px && px <= side * H,
                "distance {d}: tile {t} does not follow {px:.1} px on screen"
            );
        }
        sides.push(t);
    }
    let (closer, farther) = sides.split_at(approach.len());
    assert!(
        closer.windows(2).all(|w| w[0] <= w[1]),
        "walking closer, the tile shrank: {closer:?}"
    );
    let back: Vec<u32> = std::iter::once(closer[closer.len() - 1])
        .chain(farther.iter().copied())
        .collect();
    assert!(
        back.windows(2).all(|w| w[0] >= w[1]),
        "walking away, the tile grew: {back:?}"
    );
    assert_eq!(closer[0], floor, "far away the light should get the floor");
    assert_eq!(
        closer[closer.len() - 1],
        budget,
        "close up the light should get the whole budget"
    );
    assert_eq!(
        back[back.len() - 1],
        floor,
        "walking away, the tile stayed large"
    );
    let mut distinct = sides.clone();
    distinct.sort_unstable();
    distinct.dedup();
    assert!(
        distinct.len() >= 4,
        "the tile should pass through the sizes in between: {sides:?}"
    );
    assert_no_validation_messages(&gpu);
}

/// Stable cascades: moving the camera the cascades are fitted to in
/// sub-texel steps changes no shadow pixel. The tight fit, whose texel grid
/// slides with the camera, changes pixels along the shadow edges at most
/// steps: the shimmer stable fitting removes. Both sides are asserted, so
/// a stable fit that loses its snapping fails, and so does a tight fit
/// that became snapped.
/// 1.3 mm per step along an oblique direction: a fraction of a cascade
/// texel (the finest cascades' texels are several mm).
const STEP: f32 = 0.0013;

/// What sub-texel motion of the cascade fit did to a scene's sun mask.
#[derive(Debug)]
struct Shimmer {
    /// Pixels that differ from the previous step, summed over the steps.
    changed: usize,
    /// Steps whose mask differs from the previous step's.
    steps_changed: usize,
    /// Steps taken.
    steps: usize,
}

#[test]
fn stable_cascades_do_not_shimmer_and_tight_ones_do() {
    let gpu = validated_gpu();
    let shimmer = |name: &str, fit: CascadeFit| {
        let scene = Scene::builtin(name).unwrap();
        let camera = scene.cameras[0].clone();
        let mut renderer = Renderer::new(&gpu, &scene).unwrap();
        let mut s = settings(256, ShadowFilter::Hard);
        s.shadows.cascades.fit = fit;
        let sun = scene
            .lights
            .iter()
            .position(|l| matches!(l.kind, LightKind::Directional { .. }))
            .unwrap();
        let mut previous: Option<Vec<f32>> = None;
        let mut result = Shimmer {
            changed: 0,
            steps_changed: 0,
            steps: 0,
        };
        for step in 0..12 {
            let offset = Vec3::new(0.8, 0.3, 0.5).normalize() * (step as f32 * STEP);
            s.shadows.cascades.fit_offset = offset.to_array();
            let frame = renderer
                .capture_frame(&camera, &s, &[CaptureTarget::ShadowMask])
                .unwrap();
            let mask = frame.shadow_visibility.unwrap().swap_remove(sun);
            if let Some(p) = &previous {
                let changed = p.iter().zip(&mask).filter(|(a, b)| a != b).count();
                result.changed += changed;
                result.steps_changed += usize::from(changed > 0);
                result.steps += 1;
            }
            previous = Some(mask);
        }
        eprintln!("{name}, {fit:?} fit: {result:?}");
        result
    };
    let stable_bench = shimmer("bench", CascadeFit::Stable);
    let stable_street = shimmer("street", CascadeFit::Stable);
    let tight_street = shimmer("street", CascadeFit::Tight);
    let tight_bench = shimmer("bench", CascadeFit::Tight);
    assert_eq!(
        stable_bench.changed, 0,
        "stable cascades shimmered on bench"
    );
    assert_eq!(
        stable_street.changed, 0,
        "stable cascades shimmered on street"
    );
    // The tight fit's bounds follow the camera by a fraction of a texel each
    // step, so its texel grid slides and edge pixels flip at (nearly) every
    // step: at least three steps in four, two pixels a step on average.
    for (name, tight) in [("bench", &tight_bench), ("street", &tight_street)] {
        assert!(
            4 * tight.steps_changed >= 3 * tight.steps && tight.changed >= 2 * tight.steps,
            "{name}: the tight fit should shimmer under sub-texel motion: {tight:?}"
        );
    }
    assert_no_validation_messages(&gpu);
}

/// Exact visibility of a ground point under a sun travelling along `l`
/// with one box caster: the ray towards the sun against the box's slabs.
fn ray_hits_box(p: Vec3, to_light: Vec3, min: Vec3, max: Vec3) -> bool {
    let inv = to_light.recip();
    let t0 = (min - p) * inv;
    let t1 = (max - p) * inv;
    let near = t0.min(t1).max_element();
    let far = t0.max(t1).min_element();
    far >= near.max(1e-4)
}

/// What the bias sweep measures for one mode and elevation.
struct BiasErrors {
    /// Lit ground reported shadowed, as a fraction of the ground pixels
    /// away from the exact shadow's edge.
    acne: f32,
    /// Shadowed ground reported lit, the same way.
    peter_pan: f32,
    /// Mean gap between the box's base and the start of its rendered
    /// shadow, in pixels, over visible points of the base on the shadow side.
    gap_pixels: f32,
}

/// The mean gap, in pixels, between the base of the box `min..max` resting
/// on the ground and the start of its rendered shadow (`mask`), marching
/// from visible points of the base along the shadow's direction over the
/// exact shadow's length.
fn base_gap_pixels(
    frame: &penumbra_passes::FrameCapture,
    mask: &[f32],
    direction: Vec3,
    (min, max): (Vec3, Vec3),
) -> f32 {
    let (w, h) = (frame.width, frame.height);
    let along = Vec3::new(direction.x, 0.0, direction.z).normalize();
    let pixel = |p: Vec3| -> Option<(u32, u32)> {
        let (x, y) = to_pixel(frame.view_proj, p, w, h)?;
        // Visible: the pixel's surface is this ground point.
        let q = frame.world_position(x, y)?;
        ((q - p).length() < 0.02).then_some((x, y))
    };
    let mut gaps = Vec::new();
    let corners = [
        Vec3::new(min.x, 0.0, min.z),
        Vec3::new(max.x, 0.0, min.z),
        Vec3::new(max.x, 0.0, max.z),
        Vec3::new(min.x, 0.0, max.z),
    ];
    for k in 0..4 {
        let (a, b) = (corners[k], corners[(k + 1) % 4]);
        let outward = (a + b) * 0.5 - (min + max) * Vec3::new(0.5, 0.0, 0.5);
        if outward.normalize().dot(along) < 0.3 {
            continue; // the lit side
        }
        for s in 1..10 {
            let base = a.lerp(b, s as f32 / 10.0) + along * 0.002;
            let Some(start) = pixel(base) else { continue };
            let mut gap = 0.0f32;
            let mut t = 0.0;
            while t < 1.0 {
                let p = base + along * t;
                if !ray_hits_box(p, -direction, min, max) {
                    break; // past the exact shadow's end
                }
                if let Some((x, y)) = pixel(p) {
                    gap = (x as f32 - start.0 as f32).hypot(y as f32 - start.1 as f32);
                    if mask[(y * w + x) as usize] < 0.5 {
                        break;
                    }
                }
                t += 0.002;
            }
            gaps.push(gap);
        }
    }
    assert!(gaps.len() >= 5, "too few visible base points");
    gaps.iter().sum::<f32>() / gaps.len() as f32
}

/// Acne, peter-panning and the base gap ([`BiasErrors`]) for a box
/// resting on a plane under a sun at `elevation`°.
fn bias_errors(gpu: &penumbra_device::Gpu, mode: BiasMode, elevation: f32) -> BiasErrors {
    let bias = BiasSettings {
        mode,
        ..BiasSettings::default()
    };
    bias_errors_with(gpu, bias, false, elevation)
}

/// The unit box of the bias tests, resting on the ground.
const BOX: (Vec3, Vec3) = (Vec3::new(-0.5, 0.0, -0.5), Vec3::new(0.5, 1.0, 0.5));

/// [`BOX`] on a 40 m ground under a sun at `elevation`°, and the direction
/// its light travels.
fn box_on_ground(elevation: f32, camera: &Camera) -> (Scene, Vec3) {
    let (box_min, box_max) = BOX;
    let sun = sun_at(elevation, 200.0);
    let LightKind::Directional { direction } = sun.kind else {
        unreachable!()
    };
    let scene = scene(
        vec![
            ground(40.0, 0),
            cuboid(
                "box",
                (box_min + box_max) * 0.5,
                (box_max - box_min) * 0.5,
                1,
            ),
        ],
        vec![sun],
        camera.clone(),
    );
    (scene, direction)
}

/// [`bias_errors`] with every bias parameter given, and with contact
/// shadows (the default march) when `contact` is set.
fn bias_errors_with(
    gpu: &penumbra_device::Gpu,
    bias: BiasSettings,
    contact: bool,
    elevation: f32,
) -> BiasErrors {
    let camera = Camera::looking_at(
        "view",
        Vec3::new(4.0, 3.0, 6.0),
        Vec3::new(-1.0, 0.0, -1.0),
        1.0,
    );
    let size = 256u32;
    let (scene, direction) = box_on_ground(elevation, &camera);
    let (box_min, box_max) = BOX;
    let mut renderer = Renderer::new(gpu, &scene).unwrap();
    let mut s = settings(size, ShadowFilter::Hard);
    s.shadows.bias = bias;
    s.shadows.contact.enabled = contact;
    // The bias curves were derived for the texel size of cascades over the
    // whole view depth; fitted ones are several times finer.
    s.shadows.cascades.depth_range_fit = false;
    let frame = depth_and_mask(&mut renderer, &camera, &s);
    let mask = &frame.shadow_visibility.as_ref().unwrap()[0];
    // Exact visibility of every ground pixel (the box's own faces are left out).
    let exact: Vec<Option<bool>> = (0..size * size)
        .map(|i| {
            let p = frame.world_position(i % size, i / size)?;
            (p.y.abs() < 1e-3).then(|| !ray_hits_box(p, -direction, box_min, box_max))
        })
        .collect();
    let (mut acne, mut peter_pan, mut counted) = (0, 0, 0);
    for y in 1..size - 1 {
        for x in 1..size - 1 {
            let i = (y * size + x) as usize;
            let Some(lit) = exact[i] else { continue };
            // Skip pixels next to the exact edge: there the answer depends on sub-pixel position.
            let near_edge = [(-1i32, 0i32), (1, 0), (0, -1), (0, 1)]
                .iter()
                .any(|(dx, dy)| {
                    exact[((y as i32 + dy) as u32 * size + (x as i32 + dx) as u32) as usize]
                        != Some(lit)
                });
            if near_edge {
                continue;
            }
            counted += 1;
            let rendered_lit = mask[i] >= 0.5;
            acne += usize::from(lit && !rendered_lit);
            peter_pan += usize::from(!lit && rendered_lit);
        }
    }
    BiasErrors {
        acne: acne as f32 / counted as f32,
        peter_pan: peter_pan as f32 / counted as f32,
        gap_pixels: base_gap_pixels(&frame, mask, direction, (box_min, box_max)),
    }
}

const ELEVATIONS: [f32; 8] = [2.0, 5.0, 10.0, 20.0, 35.0, 50.0, 70.0, 88.0];

/// The automatic bias: acne and peter-panning stay below 0.5% of the ground
/// pixels away from the exact shadow's edge, for sun elevations from 2° to 88°.
#[test]
fn automatic_bias_holds_at_every_elevation() {
    let gpu = validated_gpu();
    for elevation in ELEVATIONS {
        let BiasErrors {
            acne,
            peter_pan,
            gap_pixels,
        } = bias_errors(&gpu, BiasMode::Auto, elevation);
        eprintln!(
            "auto, elevation {elevation:>4}°: acne {:.3}%, peter-panning {:.3}%, base gap {gap_pixels:.2} px",
            acne * 100.0,
            peter_pan * 100.0
        );
        assert!(
            gap_pixels <= 1.0,
            "elevation {elevation}°: the shadow starts {gap_pixels} px from the caster's base"
        );
        assert!(
            acne <= 0.005,
            "elevation {elevation}°: acne on {:.2}% of the ground",
            acne * 100.0
        );
        assert!(
            peter_pan <= 0.005,
            "elevation {elevation}°: peter-panning on {:.2}% of the ground",
            peter_pan * 100.0
        );
    }
    assert_no_validation_messages(&gpu);
}

/// Mean position along the shadow's direction of the shadowed ground,
/// rendered minus exact, in meters, and the world size of a texel of the
/// cascade that holds the box.
fn shadow_shift(elevation: f32) -> (f32, f32) {
    let gpu = validated_gpu();
    let camera = Camera::looking_at("top", Vec3::new(0.0, 9.0, 0.01), Vec3::ZERO, 0.9);
    let size = 256u32;
    let (scene, direction) = box_on_ground(elevation, &camera);
    let (box_min, box_max) = BOX;
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let settings = settings(size, ShadowFilter::Hard);
    let frame = depth_and_mask(&mut renderer, &camera, &settings);
    assert_no_validation_messages(&gpu);
    let mask = &frame.shadow_visibility.as_ref().unwrap()[0];
    let along = Vec3::new(direction.x, 0.0, direction.z).normalize();
    let (mut rendered, mut exact) = ((0.0f64, 0.0f64), (0.0f64, 0.0f64));
    for i in 0..size * size {
        let Some(p) = frame.world_position(i % size, i / size) else {
            continue;
        };
        if p.y.abs() > 1e-3 {
            continue; // the box itself
        }
        let s = f64::from(p.dot(along));
        let shadowed = 1.0 - f64::from(mask[i as usize]);
        rendered.0 += shadowed * s;
        rendered.1 += shadowed;
        if ray_hits_box(p, -direction, box_min, box_max) {
            exact.0 += s;
            exact.1 += 1.0;
        }
    }
    let texel = renderer
        .shadow_stats()
        .tiles
        .iter()
        .find(|t| {
            // The first cascade that holds the box's corners.
            let m = glam::Mat4::from_cols_array(&t.view_proj);
            [
                box_min,
                box_max,
                Vec3::new(2.0, 0.0, 2.0),
                Vec3::new(-2.0, 0.0, -2.0),
            ]
            .iter()
            .all(|c| {
                let n = m * c.extend(1.0);
                let n = n.truncate() / n.w;
                n.x.abs() <= 1.0 && n.y.abs() <= 1.0 && (0.0..=1.0).contains(&n.z)
            })
        })
        .map(|t| {
            // The cascade's view_proj maps x world units to 2·x/extent ndc.
            let m = glam::Mat4::from_cols_array(&t.view_proj);
            let a = m * Vec3::ZERO.extend(1.0);
            let b = m * Vec3::new(0.0, 0.0, 1.0).extend(1.0);
            let c = m * Vec3::new(1.0, 0.0, 0.0).extend(1.0);
            let per_meter = ((b - a).truncate().truncate().length())
                .max((c - a).truncate().truncate().length());
            2.0 / (per_meter * (t.size as f32 - 2.0))
        })
        .unwrap_or(f32::NAN);
    ((rendered.0 / rendered.1 - exact.0 / exact.1) as f32, texel)
}

/// The automatic bias keeps the box's shadow where it is: its mean
/// position along the shadow's direction within half a texel of the exact
/// one, from low to steep sun (the former one-texel normal offset moved it
/// up to 2.4 texels toward the light at 20°).
#[test]
fn automatic_bias_does_not_move_the_shadow() {
    let mut failures = Vec::new();
    for elevation in [20.0f32, 35.0, 50.0, 70.0] {
        let (shift, texel) = shadow_shift(elevation);
        eprintln!(
            "elevation {elevation}°: shadow shifted {shift:+.4} m ({:+.2} texels of {texel:.4} m) along its direction",
            shift / texel
        );
        if shift.is_nan() || shift.abs() > 0.5 * texel {
            failures.push(format!("{elevation}°: {:+.2} texels", shift / texel));
        }
    }
    assert!(
        failures.is_empty(),
        "the shadow moved: {}",
        failures.join(", ")
    );
}

/// One elevation of a bias curve: acne %, peter-panning %, base gap in px.
type CurvePoint = (f32, f32, f32);

/// Each classic fixed bias, on its recorded curve against the sun's
/// elevation, fails where theory says it does and holds where it should
/// (a box resting on a plane; acne and peter-panning in % of the ground
/// away from the exact shadow's edge, the base gap in pixels):
/// - constant: one depth offset cannot follow the receiver's depth slope
///   across a texel, which grows as cot(elevation): acne covers the ground
///   at grazing light and fades to nothing as the light gets steep;
/// - slope-scaled: the hardware bias grows with that slope, so it holds
///   where the constant one fails (no acne at any elevation), at the price
///   of pushing the caster's own faces back: the shadow detaches from the
///   box's base by a fraction of a pixel that a constant bias does not show;
/// - normal offset: a one-texel offset along the normal exceeds the
///   half-texel depth slope at every angle (no acne anywhere), but lifts
///   the lookup point, which shortens the shadow by offset/tan(elevation):
///   peter-panning that appears as the light comes down (the far end of a
///   2°-10° shadow lies outside the view) and vanishes under steep light;
/// - receiver plane: the plane's own depth gradient is exact on a planar
///   receiver, so on this ground it holds at every elevation, grazing
///   included, with neither acne nor a detached shadow; where it fails, off
///   the plane, is [`receiver_plane_bias_fails_along_a_concave_crease`].
///
/// The numbers are recorded as the depth-bias sweeps of the benchmark
/// report, with the automatic mode (checked by
/// [`automatic_bias_holds_at_every_elevation`]) beside them.
#[test]
fn fixed_bias_curves_fail_and_hold_where_theory_says() {
    let gpu = validated_gpu();
    let mut acne_sweep = Sweep::new(
        "bias-acne",
        "Shadow acne against light elevation, per bias mode",
        "sun elevation (degrees)",
        "ground pixels with acne (%)",
    )
    .with_threshold(0.5);
    let mut gap_sweep = Sweep::new(
        "bias-peter-panning",
        "Peter-panning against light elevation, per bias mode",
        "sun elevation (degrees)",
        "ground pixels wrongly lit (%)",
    )
    .with_threshold(0.5);
    let mut base_gap_sweep = Sweep::new(
        "bias-base-gap",
        "Peter-panning: gap between the caster's base and its shadow, per bias mode",
        "sun elevation (degrees)",
        "mean gap (pixels)",
    )
    .with_threshold(1.0);
    // Per mode, the curve in ELEVATIONS order.
    let mut curves: Vec<(BiasMode, Vec<CurvePoint>)> = Vec::new();
    for mode in BiasMode::ALL {
        let mut curve = Vec::new();
        for elevation in ELEVATIONS {
            let e = bias_errors(&gpu, mode, elevation);
            let (acne, peter_pan) = (e.acne * 100.0, e.peter_pan * 100.0);
            let series = format!("{mode:?}").to_lowercase();
            acne_sweep.push(&series, elevation.into(), acne.into());
            gap_sweep.push(&series, elevation.into(), peter_pan.into());
            base_gap_sweep.push(&series, elevation.into(), e.gap_pixels.into());
            eprintln!(
                "{mode:?}, elevation {elevation:>4}°: acne {acne:.3}%, peter-panning {peter_pan:.3}%, base gap {:.2} px",
                e.gap_pixels
            );
            curve.push((acne, peter_pan, e.gap_pixels));
        }
        curves.push((mode, curve));
    }
    sweeps::record(&acne_sweep);
    sweeps::record(&gap_sweep);
    sweeps::record(&base_gap_sweep);
    let curve = |mode: BiasMode| {
        let (_, c) = curves.iter().find(|(m, _)| *m == mode).unwrap();
        ELEVATIONS.iter().copied().zip(c.iter().copied())
    };
    let grazing = |e: f32| e <= 10.0;
    let steep = |e: f32| e >= 70.0;

    // Constant: acne at grazing light, none under steep light, and never
    // more acne as the light rises (half a percent of slack for noise).
    for (e, (acne, peter_pan, _)) in curve(BiasMode::Constant) {
        if grazing(e) {
            assert!(acne > 10.0, "constant bias at {e}°: only {acne:.2}% acne");
        }
        if e >= 88.0 {
            assert!(acne <= 0.5, "constant bias at {e}°: {acne:.2}% acne");
        }
        assert!(
            peter_pan <= 0.5,
            "constant bias at {e}°: {peter_pan:.2}% peter-panning"
        );
    }
    let acne: Vec<f32> = curve(BiasMode::Constant).map(|(_, (a, _, _))| a).collect();
    assert!(
        acne.windows(2).all(|w| w[1] <= w[0] + 0.5),
        "constant bias: acne should fall as the light rises: {acne:?}"
    );

    // Slope-scaled: no acne anywhere, where the constant bias fails too;
    // the caster pushed back detaches the shadow, by less than a pixel.
    for (e, (acne, peter_pan, gap)) in curve(BiasMode::SlopeScaled) {
        assert!(acne <= 0.5, "slope-scaled bias at {e}°: {acne:.2}% acne");
        assert!(
            peter_pan <= 0.5,
            "slope-scaled bias at {e}°: {peter_pan:.2}% peter-panning"
        );
        assert!(
            gap <= 1.0,
            "slope-scaled bias at {e}°: base gap {gap:.2} px"
        );
        if grazing(e) {
            assert!(
                gap > 0.05,
                "slope-scaled bias at {e}°: the pushed-back caster should detach its shadow (gap {gap:.3} px)"
            );
        }
    }
    for (e, (_, _, gap)) in curve(BiasMode::Constant).filter(|(e, _)| grazing(*e)) {
        assert!(
            gap <= 0.01,
            "constant bias at {e}°: base gap {gap:.3} px (the detachment should be the slope bias's)"
        );
    }

    // Normal offset: no acne anywhere; peter-panning where the light is
    // low enough to shorten the shadow visibly, none under steep light.
    let mut worst = (0.0f32, 0.0f32);
    for (e, (acne, peter_pan, gap)) in curve(BiasMode::NormalOffset) {
        assert!(acne <= 0.5, "normal offset at {e}°: {acne:.2}% acne");
        assert!(gap <= 1.0, "normal offset at {e}°: base gap {gap:.2} px");
        if steep(e) {
            assert!(
                peter_pan <= 0.02,
                "normal offset at {e}°: {peter_pan:.3}% peter-panning under steep light"
            );
        }
        if peter_pan > worst.1 {
            worst = (e, peter_pan);
        }
    }
    assert!(
        worst.1 >= 0.2 && worst.0 <= 35.0,
        "normal offset: the shortened shadow should show as peter-panning at low light (worst {:.3}% at {}°)",
        worst.1,
        worst.0
    );

    // Receiver plane: exact on the planar ground at every elevation.
    for (e, (acne, peter_pan, gap)) in curve(BiasMode::ReceiverPlane) {
        assert!(acne <= 0.5, "receiver plane at {e}°: {acne:.2}% acne");
        assert!(
            peter_pan <= 0.5,
            "receiver plane at {e}°: {peter_pan:.2}% peter-panning"
        );
        assert!(gap <= 1.0, "receiver plane at {e}°: base gap {gap:.2} px");
    }

    // The gap measure sees peter-panning where there is some: a constant
    // bias a hundred times the default detaches the shadow from the box.
    let detached = BiasSettings {
        mode: BiasMode::Constant,
        constant: 0.05,
        ..BiasSettings::default()
    };
    let gap = bias_errors_with(&gpu, detached, false, 20.0).gap_pixels;
    eprintln!("constant bias 0.05 at 20°: base gap {gap:.2} px");
    assert!(gap > 2.0, "an oversized bias shows a gap of only {gap} px");
    assert_no_validation_messages(&gpu);
}

/// The contact-gap sweep (issue 20): the gap between the box's base and its
/// shadow under biases that detach it, without and with contact shadows
/// (the default march, 25 cm toward the sun).
#[test]
fn contact_shadows_close_the_base_gap() {
    let gpu = validated_gpu();
    let mut sweep = Sweep::new(
        "contact-gap",
        "Gap between a caster's base and its shadow, without and with contact shadows",
        "sun elevation (degrees)",
        "mean gap (pixels)",
    )
    .with_threshold(1.0);
    let constant = |constant: f32| BiasSettings {
        mode: BiasMode::Constant,
        constant,
        ..BiasSettings::default()
    };
    let biases = [
        ("constant-0.02", constant(0.02)),
        ("constant-0.05", constant(0.05)),
        (
            "slope-scaled",
            BiasSettings {
                mode: BiasMode::SlopeScaled,
                ..BiasSettings::default()
            },
        ),
    ];
    for (name, bias) in biases {
        for elevation in [10.0, 20.0, 35.0, 50.0, 70.0] {
            let without = bias_errors_with(&gpu, bias, false, elevation);
            let with = bias_errors_with(&gpu, bias, true, elevation);
            eprintln!(
                "{name} at {elevation}°: base gap {:.2} px, with contact shadows {:.2} px \
                 (acne {:.3}% / {:.3}%)",
                without.gap_pixels,
                with.gap_pixels,
                without.acne * 100.0,
                with.acne * 100.0
            );
            sweep.push(name, elevation.into(), without.gap_pixels.into());
            sweep.push(
                &format!("{name} + contact"),
                elevation.into(),
                with.gap_pixels.into(),
            );
            // Measured: every gap (up to 13.5 px) closes to 0.
            if without.gap_pixels > 1.0 {
                assert!(
                    with.gap_pixels <= 0.5,
                    "{name} at {elevation}°: contact shadows leave a {:.2} px gap of {:.2}",
                    with.gap_pixels,
                    without.gap_pixels
                );
            }
            // And they shadow no lit ground (a march that hits its own receiver would).
            assert!(
                with.acne <= without.acne + 0.005,
                "{name} at {elevation}°: acne {:.3}% with contact shadows, {:.3}% without",
                with.acne * 100.0,
                without.acne * 100.0
            );
        }
    }
    sweeps::record(&sweep);
    assert_no_validation_messages(&gpu);
}

/// A V-shaped valley of two planes sloping at `slope` (rise over run) up
/// from a crease through the origin, `half` metres to each side, turned by
/// `turn` radians about +Y from running along z.
fn valley(slope: f32, half: f32, turn: f32) -> penumbra_passes::scene::Mesh {
    let rise = slope * half;
    let rotation = glam::Quat::from_rotation_y(turn);
    let positions: Vec<Vec3> = [
        Vec3::new(-half, rise, -half),
        Vec3::new(-half, rise, half),
        Vec3::new(0.0, 0.0, half),
        Vec3::new(0.0, 0.0, -half),
        Vec3::new(0.0, 0.0, -half),
        Vec3::new(0.0, 0.0, half),
        Vec3::new(half, rise, half),
        Vec3::new(half, rise, -half),
    ]
    .iter()
    .map(|p| rotation * *p)
    .collect();
    let left = rotation * Vec3::new(slope, 1.0, 0.0).normalize();
    let right = rotation * Vec3::new(-slope, 1.0, 0.0).normalize();
    penumbra_passes::scene::Mesh {
        name: "valley".into(),
        normals: vec![left, left, left, left, right, right, right, right],
        bounds: penumbra_passes::scene::Aabb::from_points(positions.iter()),
        positions,
        uvs: None,
        colors: None,
        indices: vec![0, 1, 2, 0, 2, 3, 4, 5, 6, 4, 6, 7],
        material: 0,
    }
}

/// The receiver-plane bias's known failure: it extrapolates the receiver's
/// own plane to the shadow texel's centre, which is exact on a plane (see
/// [`fixed_bias_curves_fail_and_hold_where_theory_says`]) but not across a
/// concave crease: there the texel's stored depth comes from the other
/// face, nearer the light than the receiver's plane extended, so the
/// receiver shadows itself in a band along the crease about a texel wide,
/// and nowhere else. A valley with nothing to cast a shadow, lit from
/// above at 70°: every pixel is exactly lit. The normal offset, with the
/// same light, holds on both faces and along the crease.
#[test]
fn receiver_plane_bias_fails_along_a_concave_crease() {
    let gpu = validated_gpu();
    let slope = 0.5f32;
    // Turned against the shadow texel grid, so the crease crosses texels at
    // every phase (a crease along a texel edge would never fail).
    let turn = 0.5f32;
    let across = glam::Quat::from_rotation_y(turn) * Vec3::X;
    let along = glam::Quat::from_rotation_y(turn) * Vec3::Z;
    let camera = Camera::looking_at(
        "valley",
        Vec3::new(0.0, 4.0, 6.0),
        Vec3::new(0.0, 0.0, 0.0),
        1.0,
    );
    let scene = scene(
        vec![valley(slope, 6.0, turn)],
        vec![sun_at(70.0, 90.0)],
        camera.clone(),
    );
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let size = 256u32;
    // Wrongly shadowed valley pixels near the crease (|x| < band) and away
    // from it, and the valley pixels counted in each.
    let mut acne = |mode: BiasMode, band: f32| {
        let mut s = settings(size, ShadowFilter::Hard);
        s.shadows.bias.mode = mode;
        // The texel size the crease's self-shadowing was measured at
        // (cascades over the whole view depth).
        s.shadows.cascades.depth_range_fit = false;
        let frame = depth_and_mask(&mut renderer, &camera, &s);
        let mask = &frame.shadow_visibility.as_ref().unwrap()[0];
        let (mut near, mut far, mut near_counted, mut far_counted) = (0, 0, 0, 0);
        for (i, visibility) in mask.iter().enumerate() {
            let Some(p) = frame.world_position(i as u32 % size, i as u32 / size) else {
                continue;
            };
            let x = p.dot(across);
            if (p.y - slope * x.abs()).abs() > 2e-3 || p.dot(along).abs() > 5.5 {
                continue; // not on the valley, or at its rim
            }
            let wrong = usize::from(*visibility < 0.5);
            if x.abs() < band {
                near += wrong;
                near_counted += 1;
            } else {
                far += wrong;
                far_counted += 1;
            }
        }
        // The coarsest cascade's texel, for the band's width.
        let texel = renderer
            .shadow_stats()
            .tiles
            .iter()
            .map(|t| {
                let m = glam::Mat4::from_cols_array(&t.view_proj);
                2.0 / m.row(0).truncate().length() / (t.size - 2) as f32
            })
            .fold(0.0f32, f32::max);
        eprintln!(
            "{mode:?}: {near} of {near_counted} pixels within {band} m of the crease shadowed, {far} of {far_counted} beyond; coarsest texel {texel:.3} m"
        );
        (near, far, near_counted, far_counted, texel)
    };
    let (_, _, _, _, texel) = acne(BiasMode::ReceiverPlane, 0.0);
    let band = 3.0 * texel;
    let (near, far, near_counted, far_counted, _) = acne(BiasMode::ReceiverPlane, band);
    assert!(
        near_counted >= 50 && far_counted >= 10_000,
        "too few valley pixels to judge: {near_counted} near the crease, {far_counted} beyond"
    );
    assert!(
        near >= 20,
        "receiver plane: only {near} of {near_counted} pixels along the crease shadowed themselves"
    );
    assert!(
        far * 1000 <= far_counted,
        "receiver plane: {far} of {far_counted} pixels away from the crease shadowed"
    );
    let (offset_near, offset_far, _, _, _) = acne(BiasMode::NormalOffset, band);
    assert!(
        offset_near * 10 <= near && offset_far * 1000 <= far_counted,
        "normal offset: {offset_near} crease pixels and {offset_far} others shadowed"
    );
    // The automatic bias uses the receiver plane for hard compares too; its
    // normal offset must keep the crease clean.
    let (auto_near, auto_far, _, _, _) = acne(BiasMode::Auto, band);
    assert!(
        auto_near * 4 <= near && auto_far * 1000 <= far_counted,
        "automatic: {auto_near} crease pixels and {auto_far} others shadowed"
    );
    assert_no_validation_messages(&gpu);
}

/// Depth precision: a spot light's map with near/far ratios from 1e2 to
/// 1e6. Standard (not reversed) 32-bit float depth crowds the far range as
/// the near plane shrinks; the automatic bias holds up to 1e4 (the default
/// is 1e3) and the sweep prints where it breaks.
#[test]
fn near_far_ratio_sweep() {
    let gpu = validated_gpu();
    let (box_min, box_max) = (Vec3::new(-0.5, 0.0, -0.5), Vec3::new(0.5, 1.0, 0.5));
    let light_position = Vec3::new(-3.0, 5.0, -2.0);
    let spot = Light {
        name: "spot".into(),
        kind: LightKind::Spot {
            position: light_position,
            direction: (Vec3::new(0.5, 0.0, 0.5) - light_position).normalize(),
            range: Some(20.0),
            inner_cone: 0.6,
            outer_cone: 0.8,
        },
        color: Vec3::ONE,
        intensity: 30.0,
        source_radius: 0.0,
    };
    let camera = Camera::looking_at(
        "view",
        Vec3::new(4.0, 3.0, 6.0),
        Vec3::new(0.0, 0.0, 0.0),
        1.0,
    );
    let scene = scene(
        vec![
            ground(40.0, 0),
            cuboid(
                "box",
                (box_min + box_max) * 0.5,
                (box_max - box_min) * 0.5,
                1,
            ),
        ],
        vec![spot],
        camera.clone(),
    );
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let size = 192u32;
    let mut sweep = Sweep::new(
        "near-far",
        "Depth precision: hard-shadow error against the near/far ratio (spot light)",
        "far / near",
        "ground pixels wrong (%)",
    )
    .with_log_x()
    .with_threshold(0.5);
    for ratio in [1e2f32, 1e3, 1e4, 1e5, 1e6] {
        let mut s = settings(size, ShadowFilter::Hard);
        s.shadows.near_far_ratio = Some(ratio);
        let frame = depth_and_mask(&mut renderer, &camera, &s);
        let mask = &frame.shadow_visibility.as_ref().unwrap()[0];
        let (mut wrong, mut counted) = (0, 0);
        for (i, visibility) in mask.iter().enumerate() {
            let Some(p) = frame.world_position(i as u32 % size, i as u32 / size) else {
                continue;
            };
            if p.y.abs() > 1e-3 {
                continue;
            }
            // Lit from the light, judged away from the exact edge (5 cm of slack).
            let lit_at =
                |q: Vec3| !ray_hits_box(q, (light_position - q).normalize(), box_min, box_max);
            let lit = lit_at(p);
            let settled = [Vec3::X, Vec3::Z, Vec3::NEG_X, Vec3::NEG_Z]
                .iter()
                .all(|d| lit_at(p + *d * 0.05) == lit);
            if !settled {
                continue;
            }
            counted += 1;
            wrong += usize::from((*visibility >= 0.5) != lit);
        }
        let error = wrong as f32 / counted.max(1) as f32;
        sweep.push("auto bias", ratio.into(), f64::from(error) * 100.0);
        eprintln!(
            "near/far ratio {ratio:.0e}: {:.3}% of {counted} ground pixels wrong",
            error * 100.0
        );
        if ratio <= 1e4 {
            assert!(
                error <= 0.005,
                "ratio {ratio:e}: {:.2}% wrong",
                error * 100.0
            );
        }
    }
    sweeps::record(&sweep);
    assert_no_validation_messages(&gpu);
}

/// Depth-range fitting (the default): the cascades are split over the
/// depth where surfaces are visible, which is narrower than the view's
/// depth range, and the shadows stay right. The first frame is fitted
/// too (an untimed depth probe measures the range), after a reset it is
/// measured again for the new view, and later frames keep the range.
#[test]
fn depth_range_fit_tightens_the_cascades() {
    let gpu = validated_gpu();
    let scene = Scene::builtin("bench").unwrap();
    let camera = scene.cameras[0].clone();
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let mut s = settings(192, ShadowFilter::Hard);
    assert!(s.shadows.cascades.depth_range_fit, "on by default");
    let range = |renderer: &mut Renderer, camera: &Camera, s: &RenderSettings| {
        renderer
            .capture_frame(camera, s, &[CaptureTarget::ShadowMask])
            .unwrap();
        renderer.shadow_stats().cascade_range.unwrap()
    };
    s.shadows.cascades.depth_range_fit = false;
    let [full_near, full_far] = range(&mut renderer, &camera, &s);
    s.shadows.cascades.depth_range_fit = true;
    let [near, far] = range(&mut renderer, &camera, &s);
    eprintln!(
        "cascades split over {full_near:.2}..{full_far:.2} m, fitted to {near:.2}..{far:.2} m"
    );
    // Splits are logarithmic in part: the ratio is what spreads them.
    assert!(
        far / near < 0.1 * full_far / full_near,
        "the first fitted frame is not tighter"
    );
    let snapped_far = full_far * 1.05 * 1.19;
    assert!(near >= full_near && far <= snapped_far, "{near}..{far}");
    for _ in 0..3 {
        assert_eq!(
            range(&mut renderer, &camera, &s),
            [near, far],
            "a still view's range moved"
        );
    }
    // Walking on a few steps keeps the range, and the cached tiles.
    let mut walked = camera.clone();
    for step in 0..4 {
        walked.position += walked.rotation * Vec3::new(0.0, 0.0, -0.1);
        assert_eq!(
            range(&mut renderer, &walked, &s),
            [near, far],
            "step {step}"
        );
        assert_eq!(renderer.shadow_stats().tiles_rendered, 0, "step {step}");
    }
    renderer.finish().unwrap();
    let frames = renderer.executor().profile().frames.len();
    assert_eq!(frames, 9, "the probe's frame is not in the profile");
    // A cut to the other camera measures its own range at once.
    let other = scene.cameras[1].clone();
    renderer.reset_temporal_history();
    let cut = range(&mut renderer, &other, &s);
    let mut fresh = Renderer::new(&gpu, &scene).unwrap();
    assert_eq!(
        cut,
        range(&mut fresh, &other, &s),
        "the cut kept the old view's range"
    );
    assert_ne!(cut, [near, far]);
    // The fitted cascades still agree with the reference.
    let (c, _) = penumbra_tests::reference::compare_hard_shadows(&scene, 0, 192, &s, 3);
    assert!(c.error() < 0.01, "error {}", c.error());
    assert_no_validation_messages(&gpu);
}
