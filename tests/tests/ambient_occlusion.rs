//! Ambient occlusion, SSDO and the environment light on lavapipe with
//! validation on: no self-occlusion on planes (facing and grazing), no halos
//! behind a floating box, no popping at the screen borders when the camera
//! moves a pixel or two, darker crevices than open floor for every method,
//! goldens per method, and the GPU's SH prefilter against the CPU.

use glam::{Vec3, Vec4};
use penumbra_frame::execute::{Executor, ExecutorOptions};
use penumbra_passes::ao::environment::{eval_sh, EnvironmentImage};
use penumbra_passes::ao::{AoMethod, AoSettings, Environment};
use penumbra_passes::pipelines::PipelineSet;
use penumbra_passes::scene::{Aabb, AlphaMode, Camera, Material, Mesh, Projection, Scene};
use penumbra_passes::{CaptureTarget, FrameCapture, RenderSettings, Renderer};
use penumbra_tests::sweeps::{self, Sweep};
use penumbra_tests::{assert_no_validation_messages, golden, validated_gpu};

/// Every method that produces a visibility, at full and half resolution.
fn variants() -> Vec<AoSettings> {
    let mut out = Vec::new();
    for method in AoMethod::ENABLED {
        for half_resolution in [false, true] {
            out.push(AoSettings {
                method,
                half_resolution,
                ..AoSettings::default()
            });
        }
    }
    out
}

fn label(s: &AoSettings) -> String {
    format!(
        "{}{}",
        s.method.name(),
        if s.half_resolution { " (half res)" } else { "" }
    )
}

fn settings(size: u32, ao: AoSettings) -> RenderSettings {
    RenderSettings {
        width: size,
        height: size,
        ao,
        ..RenderSettings::default()
    }
}

/// A two-sided quad: `center`, spanned by `u` and `v` (half extents).
fn quad(name: &str, center: Vec3, u: Vec3, v: Vec3) -> Mesh {
    let n = u.cross(v).normalize();
    let positions = vec![
        center - u - v,
        center + u - v,
        center + u + v,
        center - u + v,
    ];
    Mesh {
        name: name.into(),
        bounds: Aabb::from_points(&positions),
        normals: vec![n; 4],
        positions,
        uvs: None,
        colors: None,
        indices: vec![0, 1, 2, 0, 2, 3],
        material: 0,
    }
}

/// An axis-aligned box with flat faces.
fn cuboid(name: &str, center: Vec3, half: Vec3) -> Vec<Mesh> {
    let axes = [Vec3::X, Vec3::Y, Vec3::Z];
    let mut faces = Vec::new();
    for (i, &a) in axes.iter().enumerate() {
        let (b, c) = (axes[(i + 1) % 3], axes[(i + 2) % 3]);
        for sign in [1.0f32, -1.0] {
            let normal = a * sign;
            let (u, v) = (b * half.dot(b), c * half.dot(c));
            let (u, v) = if sign > 0.0 { (u, v) } else { (v, u) };
            faces.push(quad(
                &format!("{name} face {i}{sign}"),
                center + normal * half.dot(a),
                u,
                v,
            ));
        }
    }
    faces
}

fn scene(meshes: Vec<Mesh>, camera: Camera) -> Scene {
    Scene {
        name: "ao test".into(),
        meshes,
        materials: vec![Material {
            name: "grey".into(),
            base_color: Vec4::new(0.7, 0.7, 0.7, 1.0),
            base_color_texture: None,
            alpha: AlphaMode::Opaque,
            double_sided: false,
        }],
        lights: Vec::new(),
        cameras: vec![camera],
        warnings: Vec::new(),
    }
}

fn capture(renderer: &mut Renderer, camera: &Camera, s: &RenderSettings) -> FrameCapture {
    renderer
        .capture_frame(
            camera,
            s,
            &[CaptureTarget::AmbientVisibility, CaptureTarget::Depth],
        )
        .expect("capture")
}

/// Writes the visibility as a grey PNG next to the golden failures, so a
/// failing check can be looked at.
fn save_visibility(name: &str, frame: &FrameCapture) -> String {
    let dir = golden::failure_dir();
    std::fs::create_dir_all(&dir).expect("creating the failure folder");
    let path = dir.join(format!("{}.png", name.replace([' ', '(', ')'], "-")));
    let grey: Vec<u8> = frame
        .ambient_visibility
        .as_ref()
        .unwrap()
        .iter()
        .map(|v| (v * 255.0).round() as u8)
        .collect();
    image::save_buffer(
        &path,
        &grey,
        frame.width,
        frame.height,
        image::ExtendedColorType::L8,
    )
    .expect("writing the visibility");
    path.display().to_string()
}

/// (pixel, visibility) of every pixel that shows a surface.
fn surface_pixels(frame: &FrameCapture) -> Vec<((u32, u32), f32)> {
    let vis = frame.ambient_visibility.as_ref().expect("visibility");
    let depth = frame.depth.as_ref().expect("depth");
    (0..frame.height)
        .flat_map(|y| (0..frame.width).map(move |x| (x, y)))
        .filter(|&(x, y)| depth[(y * frame.width + x) as usize] < 1.0)
        .map(|(x, y)| ((x, y), vis[(y * frame.width + x) as usize]))
        .collect()
}

#[test]
fn planes_do_not_occlude_themselves() {
    let gpu = validated_gpu();
    let mut sweep = Sweep::new(
        "ao-self-occlusion",
        "Self-occlusion: lowest visibility on a plane against the view angle",
        "view direction above the plane (degrees)",
        "lowest visibility",
    )
    .with_threshold(0.98);
    let cases = [
        (
            "facing",
            quad("wall", Vec3::ZERO, Vec3::X * 20.0, Vec3::Y * 20.0),
            Camera::looking_at(
                "front",
                Vec3::new(0.3, 0.2, 5.0),
                Vec3::new(0.3, 0.2, 0.0),
                0.9,
            ),
        ),
        (
            // 12 degrees above a floor that reaches past the top of the image.
            "grazing",
            quad("floor", Vec3::ZERO, Vec3::Z * 60.0, Vec3::X * 60.0),
            Camera::looking_at(
                "low",
                Vec3::new(0.0, 1.0, 8.0),
                Vec3::new(0.0, 0.0, 3.3),
                0.9,
            ),
        ),
    ];
    for (name, mesh, camera) in cases {
        let scene = scene(vec![mesh], camera.clone());
        let mut renderer = Renderer::new(&gpu, &scene).unwrap();
        for ao in variants() {
            let frame = capture(&mut renderer, &camera, &settings(128, ao.clone()));
            let pixels = surface_pixels(&frame);
            assert!(pixels.len() > 128 * 64, "{name}: the plane covers little");
            let (at, worst) = pixels
                .iter()
                .copied()
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap();
            eprintln!("{name} plane, {}: lowest visibility {worst}", label(&ao));
            let forward = camera.forward();
            let angle = if name == "facing" {
                forward.z.abs().asin()
            } else {
                forward.y.abs().asin()
            };
            sweep.push(&label(&ao), angle.to_degrees().into(), worst.into());
            if worst < 0.98 {
                let path = save_visibility(&format!("ao-plane-{name}-{}", label(&ao)), &frame);
                panic!(
                    "{name} plane, {}: visibility {worst} at {at:?} ({path})",
                    label(&ao)
                );
            }
        }
    }
    sweeps::record(&sweep);
    assert_no_validation_messages(&gpu);
}

/// Chebyshev distance in pixels from (x, y) to the nearest `on` pixel, up
/// to `max` (`max + 1` when none is that close).
fn pixel_distance(on: &[bool], w: i32, h: i32, x: i32, y: i32, max: i32) -> i32 {
    (0..=max)
        .find(|&d| {
            (-d..=d).any(|dy| {
                (-d..=d).any(|dx| {
                    let (px, py) = (x + dx, y + dy);
                    (dx.abs() == d || dy.abs() == d)
                        && px >= 0
                        && py >= 0
                        && px < w
                        && py < h
                        && on[(py * w + px) as usize]
                })
            })
        })
        .unwrap_or(max + 1)
}

#[test]
fn no_halo_behind_a_floating_box() {
    let gpu = validated_gpu();
    // A wall at z = 0 and a 0.6 m box 2.5 m in front of it (5 R).
    let mut meshes = vec![quad("wall", Vec3::ZERO, Vec3::X * 20.0, Vec3::Y * 20.0)];
    meshes.extend(cuboid("box", Vec3::new(0.0, 0.0, 2.5), Vec3::splat(0.3)));
    let camera = Camera::looking_at(
        "front",
        Vec3::new(0.4, 0.3, 6.0),
        Vec3::new(0.4, 0.3, 0.0),
        0.9,
    );
    let scene = scene(meshes, camera.clone());
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let mut sweep = Sweep::new(
        "ao-halo",
        "Halo: lowest wall visibility against the distance from a box 5R in front",
        "distance from the box's silhouette (pixels)",
        "lowest wall visibility",
    )
    .with_threshold(0.98);
    const PROFILE: i32 = 8;
    for ao in variants() {
        let frame = capture(&mut renderer, &camera, &settings(128, ao.clone()));
        let (w, h) = (frame.width as i32, frame.height as i32);
        let on_box: Vec<bool> = (0..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .map(|(x, y)| {
                frame
                    .world_position(x as u32, y as u32)
                    .is_some_and(|p| p.z > 1.0)
            })
            .collect();
        let box_pixels = on_box.iter().filter(|b| **b).count();
        assert!(box_pixels > 100, "the box covers {box_pixels} pixels");
        let near_box = |x: i32, y: i32| {
            (-2..=2).any(|dy| {
                (-2..=2).any(|dx| {
                    let (px, py) = (x + dx, y + dy);
                    px >= 0 && py >= 0 && px < w && py < h && on_box[(py * w + px) as usize]
                })
            })
        };
        let vis = frame.ambient_visibility.as_ref().unwrap();
        let mut worst = (1.0f32, (0, 0));
        let mut profile = [1.0f32; PROFILE as usize];
        for y in 0..h {
            for x in 0..w {
                let v = vis[(y * w + x) as usize];
                if !near_box(x, y) && v < worst.0 {
                    worst = (v, (x, y));
                }
                let d = pixel_distance(&on_box, w, h, x, y, PROFILE);
                if (1..=PROFILE).contains(&d) {
                    profile[d as usize - 1] = profile[d as usize - 1].min(v);
                }
            }
        }
        for (d, v) in profile.iter().enumerate() {
            sweep.push(&label(&ao), (d + 1) as f64, (*v).into());
        }
        if worst.0 < 0.98 {
            let path = save_visibility(&format!("ao-halo-{}", label(&ao)), &frame);
            panic!(
                "{}: wall visibility {} at {:?}, more than 2 px from the box ({path})",
                label(&ao),
                worst.0,
                worst.1
            );
        }
    }
    sweeps::record(&sweep);
    assert_no_validation_messages(&gpu);
}

/// The camera moved `pixels` to its right (at the distance it looks at).
fn shifted(camera: &Camera, pixels: f32, distance: f32, size: u32) -> Camera {
    let Projection::Perspective { yfov, .. } = camera.projection else {
        panic!("perspective camera expected");
    };
    let footprint = distance * 2.0 * (yfov * 0.5).tan() / size as f32;
    let mut moved = camera.clone();
    moved.position += camera.rotation * Vec3::X * (pixels * footprint);
    moved
}

/// For pixels of `a` within `band` pixels of a border (and, separately,
/// the rest): mean |visibility difference| to the pixel of `b` that sees the
/// same surface point (reprojected through `b`'s camera).
fn reprojected_difference(a: &FrameCapture, b: &FrameCapture, band: u32) -> (f32, f32, f32) {
    let (w, h) = (a.width, a.height);
    let (va, vb) = (
        a.ambient_visibility.as_ref().unwrap(),
        b.ambient_visibility.as_ref().unwrap(),
    );
    let (mut border, mut interior) = (Vec::new(), Vec::new());
    for y in 0..h {
        for x in 0..w {
            let Some(p) = a.world_position(x, y) else {
                continue;
            };
            let clip = b.view_proj * p.extend(1.0);
            let ndc = clip.truncate() / clip.w;
            let (bx, by) = (
                ((ndc.x * 0.5 + 0.5) * w as f32).floor(),
                ((ndc.y * 0.5 + 0.5) * h as f32).floor(),
            );
            if bx < 0.0 || by < 0.0 || bx >= w as f32 || by >= h as f32 {
                continue;
            }
            let (bx, by) = (bx as u32, by as u32);
            // The same surface: within a few centimetres (one pixel's footprint).
            let Some(q) = b.world_position(bx, by) else {
                continue;
            };
            if (q - p).length() > 0.1 {
                continue;
            }
            let d = (va[(y * w + x) as usize] - vb[(by * w + bx) as usize]).abs();
            let edge = x.min(y).min(w - 1 - x).min(h - 1 - y);
            if edge < band {
                border.push(d);
            } else {
                interior.push(d);
            }
        }
    }
    let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len().max(1) as f32;
    border.sort_by(f32::total_cmp);
    let p99 = border.get(border.len() * 99 / 100).copied().unwrap_or(0.0);
    (mean(&border), p99, mean(&interior))
}

#[test]
fn screen_borders_do_not_pop() {
    let gpu = validated_gpu();
    let scene = Scene::builtin("crevices").unwrap();
    let camera = scene.cameras[0].clone();
    let distance = (camera.position - Vec3::new(-1.0, 0.5, -2.0)).length();
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    for ao in variants() {
        let s = settings(128, ao.clone());
        let a = capture(&mut renderer, &camera, &s);
        for pixels in [1.0, 2.0] {
            let b = capture(&mut renderer, &shifted(&camera, pixels, distance, 128), &s);
            let (border, p99, interior) = reprojected_difference(&a, &b, 6);
            eprintln!(
                "{} shifted {pixels} px: border mean {border:.4} p99 {p99:.3}, interior mean {interior:.4}",
                label(&ao)
            );
            assert!(
                border <= 0.02 && border <= interior + 0.01,
                "{} shifted {pixels} px: border mean difference {border} (interior {interior})",
                label(&ao)
            );
            assert!(p99 <= 0.2, "{}: border p99 difference {p99}", label(&ao));
        }
    }
    assert_no_validation_messages(&gpu);
}

/// Mean of `values` at the pixels whose surface point passes `keep`.
fn mean_where(
    frame: &FrameCapture,
    values: &[f32],
    keep: impl Fn(Vec3, Vec3) -> bool,
) -> Option<f32> {
    let normals = frame.normal.as_ref().expect("normals");
    let mut sum = 0.0;
    let mut count = 0;
    for y in 0..frame.height {
        for x in 0..frame.width {
            let i = (y * frame.width + x) as usize;
            if let Some(p) = frame.world_position(x, y) {
                if keep(p, normals[i]) {
                    sum += values[i];
                    count += 1;
                }
            }
        }
    }
    (count >= 20).then(|| sum / count as f32)
}

#[test]
fn every_method_darkens_the_crevices() {
    let gpu = validated_gpu();
    let mut scene = Scene::builtin("crevices").unwrap();
    // Lit by the sky alone, so that the display shows the ambient term.
    for light in &mut scene.lights {
        light.intensity = 0.0;
    }
    // The `corner` camera looks at the inside corner of the two walls.
    let camera = scene.cameras[1].clone();
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    // Floor within 0.15 m of a wall (the side wall's face is x = -1, the back
    // wall's z = -5.8), away from the ball in the corner and the red box.
    let corner = |p: Vec3, n: Vec3| {
        let side = (p.x + 1.0) < 0.15 && (-4.5..-3.0).contains(&p.z);
        let back = (p.z + 5.8) < 0.15 && (-0.2..0.7).contains(&p.x);
        n.y > 0.9 && p.y < 0.01 && (side || back)
    };
    // Open floor, metres from anything.
    let open = |p: Vec3, n: Vec3| {
        n.y > 0.9 && p.y < 0.01 && (-0.3..0.3).contains(&p.x) && (-4.7..-4.1).contains(&p.z)
    };
    let luminance = |frame: &FrameCapture| -> Vec<f32> {
        frame
            .display
            .as_ref()
            .unwrap()
            .chunks_exact(4)
            .map(|c| 0.2126 * c[0] as f32 + 0.7152 * c[1] as f32 + 0.0722 * c[2] as f32)
            .collect()
    };
    let targets = [
        CaptureTarget::Display,
        CaptureTarget::AmbientVisibility,
        CaptureTarget::Depth,
        CaptureTarget::Normal,
    ];
    let off = renderer
        .capture_frame(&camera, &settings(256, AoSettings::default()), &targets)
        .unwrap();
    let off_lum = luminance(&off);
    let off_gap =
        mean_where(&off, &off_lum, open).unwrap() - mean_where(&off, &off_lum, corner).unwrap();
    for ao in variants() {
        let frame = renderer
            .capture_frame(&camera, &settings(256, ao.clone()), &targets)
            .unwrap();
        let vis = frame.ambient_visibility.as_ref().unwrap();
        let (v_corner, v_open) = (
            mean_where(&frame, vis, corner).expect("corner visible"),
            mean_where(&frame, vis, open).expect("open floor visible"),
        );
        eprintln!(
            "{}: corner {v_corner:.3}, open floor {v_open:.3}",
            label(&ao)
        );
        assert!(
            v_open >= 0.97,
            "{}: open floor visibility {v_open}",
            label(&ao)
        );
        assert!(
            v_corner < v_open - 0.15,
            "{}: corner visibility {v_corner} vs open floor {v_open}",
            label(&ao)
        );
        // The corner is darker on screen too, beyond what it was without AO.
        let lum = luminance(&frame);
        let gap =
            mean_where(&frame, &lum, open).unwrap() - mean_where(&frame, &lum, corner).unwrap();
        eprintln!(
            "{}: display luminance gap {gap:.1} (without AO {off_gap:.1})",
            label(&ao)
        );
        assert!(
            gap > off_gap + 5.0,
            "{}: display gap {gap} (without AO {off_gap})",
            label(&ao)
        );
    }
    assert_no_validation_messages(&gpu);
}

/// One golden per method on `crevices` (the sky lights the ambient term).
#[test]
fn goldens_per_method() {
    let gpu = validated_gpu();
    let scene = Scene::builtin("crevices").unwrap();
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    // Ray-traced AO is measured against the reference instead
    // (ray_traced_ao.rs): not every device traces rays.
    let mut cases: Vec<(String, AoSettings)> = AoMethod::ALL
        .iter()
        .filter(|m| !m.traces_rays())
        .map(|&m| {
            (
                format!("ao-crevices-{}", m.name()),
                AoSettings::with_method(m),
            )
        })
        .collect();
    cases.push((
        "ao-crevices-horizon-half".into(),
        AoSettings {
            half_resolution: true,
            ..AoSettings::with_method(AoMethod::Horizon)
        },
    ));
    let mut goldens = golden::Checks::new();
    for (name, ao) in cases {
        let capture = renderer
            .capture(&scene.cameras[0], &settings(256, ao))
            .expect("capture");
        goldens.check(&name, &capture.rgba, capture.width, capture.height);
    }
    goldens.finish();
    assert_no_validation_messages(&gpu);
}

/// Without bent normals the passes hand each other the visibility alone
/// (R16F, fewer bytes and no bent-normal filtering): the visibility must be
/// the one the bent-normal layout gives, for every method and resolution.
#[test]
fn visibility_alone_matches_the_bent_normal_layout() {
    let gpu = validated_gpu();
    if !gpu.info().features.storage_image_extended_formats {
        // Lavapipe has them, so under CI this is a wrong driver.
        penumbra_testenv::skip_or_fail(
            "the device has no R16F storage images, so one layout serves both",
        );
        return;
    }
    let scene = Scene::builtin("crevices").unwrap();
    let camera = scene.cameras[0].clone();
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    for ao in variants() {
        let with = capture(&mut renderer, &camera, &settings(128, ao.clone()));
        let alone = AoSettings {
            bent_normals: false,
            ..ao.clone()
        };
        let without = capture(&mut renderer, &camera, &settings(128, alone));
        let pixels = surface_pixels(&with);
        assert!(!pixels.is_empty());
        let vis = without.ambient_visibility.as_ref().unwrap();
        let worst = pixels
            .iter()
            .map(|&((x, y), v)| (v - vis[(y * with.width + x) as usize]).abs())
            .fold(0.0f32, f32::max);
        assert!(
            worst <= 1e-3,
            "{}: visibility differs by up to {worst} between the layouts",
            label(&ao)
        );
    }
    assert_no_validation_messages(&gpu);
}

/// The SH prefilter on the GPU matches the same projection on the CPU.
#[test]
fn environment_prefilter_matches_the_cpu() {
    let gpu = validated_gpu();
    let mut pipelines = PipelineSet::new(&gpu).unwrap();
    penumbra_passes::ao::build_pipelines(&mut pipelines, &gpu).unwrap();
    let mut executor = Executor::new(&gpu, ExecutorOptions::default()).unwrap();
    let environment = Environment::builtin_sky(&gpu, &mut executor, &pipelines).unwrap();
    let gpu_sh = environment.read_sh(&gpu).unwrap();
    let cpu_sh = EnvironmentImage::builtin_sky().unwrap().irradiance_sh();
    for (i, (g, c)) in gpu_sh.iter().zip(&cpu_sh).enumerate() {
        // Half-float texels on the GPU: ~1e-3 relative.
        assert!(
            (*g - *c).length() <= 2e-3 * c.length().max(0.05),
            "coefficient {i}: GPU {g} vs CPU {c}"
        );
    }
    for n in [Vec3::Y, Vec3::NEG_Y, Vec3::X, Vec3::Z] {
        let (g, c) = (eval_sh(&gpu_sh, n), eval_sh(&cpu_sh, n));
        assert!((g - c).length() <= 2e-3 * c.length(), "E({n}): {g} vs {c}");
    }
    assert_eq!(environment.size(), (256, 128, 9));
    assert_no_validation_messages(&gpu);
}

/// SSDO's bounce carries a lit red wall's light onto the white floor beside
/// it (colour bleeding).
#[test]
fn ssdo_bounce_bleeds_a_lit_wall_onto_the_floor() {
    let gpu = validated_gpu();
    // A floor and a red wall facing +X at x = 0, lit by a sun from +X above.
    let mut wall = quad(
        "wall",
        Vec3::new(0.0, 2.0, 0.0),
        Vec3::Y * 2.0,
        Vec3::Z * 20.0,
    );
    wall.material = 1;
    let meshes = vec![
        quad("floor", Vec3::ZERO, Vec3::Z * 20.0, Vec3::X * 20.0),
        wall,
    ];
    let camera = Camera::looking_at(
        "view",
        Vec3::new(3.0, 2.5, 3.0),
        Vec3::new(0.3, 0.0, 0.0),
        0.9,
    );
    let mut scene = scene(meshes, camera.clone());
    scene.materials.push(Material {
        name: "red".into(),
        base_color: Vec4::new(0.8, 0.05, 0.05, 1.0),
        base_color_texture: None,
        alpha: AlphaMode::Opaque,
        double_sided: false,
    });
    scene.lights = vec![penumbra_passes::scene::Light {
        name: "sun".into(),
        kind: penumbra_passes::scene::LightKind::Directional {
            direction: Vec3::new(-1.0, -1.0, -0.3).normalize(),
        },
        color: Vec3::ONE,
        intensity: 3.0,
        source_radius: 0.0,
    }];
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let targets = [
        CaptureTarget::Display,
        CaptureTarget::Depth,
        CaptureTarget::Normal,
    ];
    let near_wall = |p: Vec3, n: Vec3| {
        n.y > 0.9 && p.y < 0.01 && (0.02..0.25).contains(&p.x) && p.z.abs() < 1.0
    };
    // Red minus green on the floor beside the wall (the floor itself is grey).
    let redness = |bounce: f32, renderer: &mut Renderer| {
        let s = RenderSettings {
            // Dark enough that the tone curve does not flatten the difference.
            exposure: 0.2,
            ..settings(
                128,
                AoSettings {
                    bounce,
                    ..AoSettings::with_method(AoMethod::Ssdo)
                },
            )
        };
        let frame = renderer.capture_frame(&camera, &s, &targets).unwrap();
        let red: Vec<f32> = frame
            .display
            .as_ref()
            .unwrap()
            .chunks_exact(4)
            .map(|c| c[0] as f32 - c[1] as f32)
            .collect();
        mean_where(&frame, &red, near_wall).expect("floor beside the wall visible")
    };
    let without = redness(0.0, &mut renderer);
    let with = redness(1.0, &mut renderer);
    eprintln!("floor beside the wall, red - green: {without:.1} without bounce, {with:.1} with");
    assert!(
        without.abs() < 3.0,
        "the floor is grey without the bounce: {without}"
    );
    assert!(with > without + 4.0, "bounce {with} vs none {without}");
    assert_no_validation_messages(&gpu);
}
