//! Cluster culling on the device (issue 17): the indirect path draws what
//! the CPU path draws, culls one-sided clusters that face away, issues one
//! draw call per pipeline, and alpha-masked materials cut out of both the
//! image and the shadows on either path.

use std::sync::Arc;

use glam::{Vec2, Vec3, Vec4};
use penumbra_passes::gbuffer::GeometryStats;
use penumbra_passes::scene::{AlphaMode, Camera, Material, Mesh, Scene, Texture};
use penumbra_passes::shadow::{ShadowFilter, ShadowSettings};
use penumbra_passes::{CaptureTarget, FrameCapture, RenderSettings, Renderer};
use penumbra_tests::golden::{compare, Tolerance};
use penumbra_tests::scenes::{cuboid, ground, scene, sun_at, to_pixel};
use penumbra_tests::{assert_no_validation_messages, validated_gpu};

const SIZE: (u32, u32) = (128, 96);

/// A horizontal card at `height` over x, z in [-1, 1], facing up, with uvs
/// u = (x + 1) / 2, v = (z + 1) / 2.
fn card(height: f32, material: usize) -> Mesh {
    let corners = [(-1.0, -1.0), (-1.0, 1.0), (1.0, 1.0), (1.0, -1.0)];
    let positions: Vec<Vec3> = corners
        .iter()
        .map(|&(x, z)| Vec3::new(x, height, z))
        .collect();
    let uvs = corners
        .iter()
        .map(|&(x, z)| Vec2::new((x + 1.0) / 2.0, (z + 1.0) / 2.0))
        .collect();
    Mesh {
        name: "card".into(),
        bounds: penumbra_passes::scene::Aabb::from_points(positions.iter()),
        normals: vec![Vec3::Y; 4],
        positions,
        uvs: Some(uvs),
        colors: None,
        indices: vec![0, 1, 2, 0, 2, 3],
        material,
    }
}

/// A two-sided material whose texture is transparent on its left half
/// (u < 0.5) and opaque green on its right; masked at 0.5 when `masked`.
fn half_cut_material(masked: bool) -> Material {
    let width = 16;
    let rgba8 = (0..width)
        .flat_map(|i| {
            let alpha = if i < width / 2 { 0 } else { 255 };
            [40, 200, 60, alpha]
        })
        .collect();
    Material {
        name: "leaf".into(),
        base_color: Vec4::ONE,
        base_color_texture: Some(Arc::new(Texture {
            name: "half".into(),
            width,
            height: 1,
            rgba8,
        })),
        alpha: if masked {
            AlphaMode::Mask { cutoff: 0.5 }
        } else {
            AlphaMode::Opaque
        },
        double_sided: true,
    }
}

fn settings(device_culling: bool) -> RenderSettings {
    RenderSettings {
        width: SIZE.0,
        height: SIZE.1,
        shadows: ShadowSettings::with_filter(ShadowFilter::Hard),
        device_culling,
        ..RenderSettings::default()
    }
}

fn render(
    gpu: &penumbra_device::Gpu,
    s: &Scene,
    device_culling: bool,
) -> (FrameCapture, GeometryStats) {
    let mut renderer = Renderer::new(gpu, s).unwrap();
    let frame = renderer
        .capture_frame(
            &s.cameras[0],
            &settings(device_culling),
            &[CaptureTarget::Display, CaptureTarget::Depth],
        )
        .unwrap();
    (frame, renderer.geometry_stats())
}

fn luminance(frame: &FrameCapture, p: Vec3) -> f32 {
    let (x, y) = to_pixel(frame.view_proj, p, frame.width, frame.height).expect("on screen");
    let display = frame.display.as_ref().unwrap();
    let i = ((y * frame.width + x) * 4) as usize;
    display[i..i + 3].iter().map(|&c| f32::from(c)).sum::<f32>() / 3.0
}

#[test]
fn device_and_cpu_paths_draw_the_same_frame() {
    let gpu = validated_gpu();
    let camera = Camera::looking_at("view", Vec3::new(1.0, 2.5, 5.0), Vec3::ZERO, 0.9);
    let mut s = scene(
        vec![
            ground(8.0, 0),
            cuboid("box", Vec3::new(-1.5, 0.5, 0.0), Vec3::splat(0.5), 1),
            card(1.2, 2),
        ],
        vec![sun_at(60.0, 30.0)],
        camera,
    );
    s.materials.push(half_cut_material(true));
    let (device, device_stats) = render(&gpu, &s, true);
    let (cpu, cpu_stats) = render(&gpu, &s, false);
    assert_no_validation_messages(&gpu);
    assert!(device_stats.device_culled && !cpu_stats.device_culled);
    assert_eq!(
        device_stats.draws, cpu_stats.draws,
        "{device_stats:?} {cpu_stats:?}"
    );
    assert_eq!(device_stats.triangles, cpu_stats.triangles);
    // One call per pipeline in use, one-sided opaque (ground, box) and
    // two-sided masked (the card), in each of occlusion culling's two
    // G-buffer passes; the CPU path calls once per cluster.
    assert_eq!(device_stats.draw_calls, 2 * 2, "{device_stats:?}");
    assert_eq!(cpu_stats.draw_calls, cpu_stats.draws);
    let tolerance = Tolerance::default();
    let result = compare(
        cpu.display.as_ref().unwrap(),
        device.display.as_ref().unwrap(),
        SIZE.0,
        SIZE.1,
        &tolerance,
    );
    assert!(
        result.passes(&tolerance),
        "the paths' images differ: {}",
        result.summary()
    );
    assert_eq!(device.depth, cpu.depth, "the paths' depths differ");
}

#[test]
fn one_sided_clusters_facing_away_are_culled() {
    let gpu = validated_gpu();
    let camera = Camera::looking_at("view", Vec3::new(0.0, 1.5, 6.0), Vec3::ZERO, 0.9);
    // A wall of 400 quads, all facing away from the camera (-Z): the
    // camera sees only their back faces.
    let wall = |material: usize| {
        let mut positions = Vec::new();
        let mut indices = Vec::new();
        for i in 0..400u32 {
            let (x, y) = ((i % 20) as f32 * 0.1 - 1.0, (i / 20) as f32 * 0.1);
            let base = positions.len() as u32;
            positions.extend([
                Vec3::new(x, y, -1.0),
                Vec3::new(x, y + 0.1, -1.0),
                Vec3::new(x + 0.1, y + 0.1, -1.0),
                Vec3::new(x + 0.1, y, -1.0),
            ]);
            indices.extend([base, base + 1, base + 2, base, base + 2, base + 3]);
        }
        Mesh {
            name: "wall".into(),
            bounds: penumbra_passes::scene::Aabb::from_points(positions.iter()),
            normals: vec![Vec3::NEG_Z; positions.len()],
            positions,
            uvs: None,
            colors: None,
            indices,
            material,
        }
    };
    let one_sided = scene(
        vec![ground(8.0, 0), wall(1)],
        vec![sun_at(50.0, 30.0)],
        camera.clone(),
    );
    let mut two_sided = one_sided.clone();
    two_sided.materials[1].double_sided = true;
    let (frame, stats) = render(&gpu, &one_sided, true);
    let (seen, seen_stats) = render(&gpu, &two_sided, true);
    let (without, _) = render(
        &gpu,
        &scene(vec![ground(8.0, 0)], vec![sun_at(50.0, 30.0)], camera),
        true,
    );
    assert_no_validation_messages(&gpu);
    // 800 triangles: 7 clusters of up to 128, all facing away.
    assert_eq!((stats.facing_away, stats.outside), (7, 0), "{stats:?}");
    assert_eq!(seen_stats.facing_away, 0, "{seen_stats:?}");
    assert_eq!(stats.draws + 7, seen_stats.draws);
    // The back faces are not drawn either way; two-sided, the wall is.
    assert_eq!(frame.depth, without.depth);
    assert_ne!(seen.depth, without.depth);
}

#[test]
fn masked_materials_cut_out_of_the_image_and_the_shadow() {
    let gpu = validated_gpu();
    // Low camera under the card's height: it sees the ground below it.
    let camera = Camera::looking_at("view", Vec3::new(0.0, 0.6, 4.0), Vec3::ZERO, 0.9);
    let lit = Vec3::new(-0.5, 0.0, 0.0);
    let shaded = Vec3::new(0.5, 0.0, 0.0);
    for device_culling in [true, false] {
        let mut masked = scene(
            vec![ground(8.0, 0), card(1.0, 2)],
            vec![sun_at(90.0, 0.0)],
            camera.clone(),
        );
        masked.materials.push(half_cut_material(true));
        let mut opaque = masked.clone();
        opaque.materials[2] = half_cut_material(false);
        let (cut, _) = render(&gpu, &masked, device_culling);
        let (whole, _) = render(&gpu, &opaque, device_culling);
        let what = if device_culling { "device" } else { "CPU" };
        // Under the cut-out half the sun reaches the ground; under the
        // solid half it does not; the opaque card shades both.
        let margin = 30.0;
        assert!(
            luminance(&cut, lit) > luminance(&cut, shaded) + margin,
            "{what}: the cut-out half still casts a shadow: {} vs {}",
            luminance(&cut, lit),
            luminance(&cut, shaded)
        );
        assert!(
            luminance(&cut, lit) > luminance(&whole, lit) + margin,
            "{what}: masking changed nothing"
        );
        assert!((luminance(&cut, shaded) - luminance(&whole, shaded)).abs() < 3.0);

        // Seen from above, the cut-out half shows the ground, the solid
        // half the card.
        let mut top = masked.clone();
        top.cameras[0] = Camera::looking_at("top", Vec3::new(0.0, 4.0, 0.01), Vec3::ZERO, 0.9);
        let (above, _) = render(&gpu, &top, device_culling);
        let depth_at = |p: Vec3| {
            let (x, y) = to_pixel(above.view_proj, p, SIZE.0, SIZE.1).unwrap();
            above.depth.as_ref().unwrap()[(y * SIZE.0 + x) as usize]
        };
        assert!(
            depth_at(Vec3::new(-0.5, 1.0, 0.0)) > depth_at(Vec3::new(0.5, 1.0, 0.0)) + 1e-3,
            "{what}: the G-buffer did not cut the card out"
        );
    }
    assert_no_validation_messages(&gpu);
}

/// A textured material on a mesh without uvs reads as untextured (as the
/// loader and the reference take it): the masked card is solid all over.
#[test]
fn a_texture_without_uvs_is_not_read() {
    let gpu = validated_gpu();
    let camera = Camera::looking_at("view", Vec3::new(0.0, 0.6, 4.0), Vec3::ZERO, 0.9);
    let mut bare = card(1.0, 2);
    bare.uvs = None;
    let mut s = scene(vec![ground(8.0, 0), bare], vec![sun_at(90.0, 0.0)], camera);
    // A texture transparent everywhere: read, it would cut the whole card.
    let mut clear = half_cut_material(true);
    if let Some(texture) = clear.base_color_texture.as_mut() {
        let texture = Arc::make_mut(texture);
        texture
            .rgba8
            .iter_mut()
            .skip(3)
            .step_by(4)
            .for_each(|a| *a = 0);
    }
    s.materials.push(clear);
    for device_culling in [true, false] {
        let (frame, _) = render(&gpu, &s, device_culling);
        let (lit, shaded) = (
            luminance(&frame, Vec3::new(-0.5, 0.0, 0.0)),
            luminance(&frame, Vec3::new(0.5, 0.0, 0.0)),
        );
        assert!(
            (lit - shaded).abs() < 3.0,
            "{device_culling}: {lit} vs {shaded}"
        );
        let (under, outside) = (
            luminance(&frame, Vec3::new(0.0, 0.0, 0.0)),
            luminance(&frame, Vec3::new(2.0, 0.0, 0.0)),
        );
        assert!(
            outside > under + 30.0,
            "{device_culling}: the card cast no shadow"
        );
    }
    assert_no_validation_messages(&gpu);
}

/// Occlusion culling: boxes behind a wall are not drawn once the frame
/// before has seen the wall, and as the camera strafes past the wall's end
/// the boxes it uncovers are drawn in the very frame they appear: every
/// frame's image and depth equal the unculled ones.
#[test]
fn occluded_clusters_are_culled_and_disocclusion_draws_them_at_once() {
    let gpu = validated_gpu();
    let mut meshes = vec![
        ground(40.0, 0),
        cuboid(
            "wall",
            Vec3::new(0.0, 1.5, 0.0),
            Vec3::new(4.0, 1.5, 0.1),
            0,
        ),
    ];
    for i in 0..40 {
        let (x, z) = ((i % 8) as f32 * 0.9 - 3.2, -1.0 - (i / 8) as f32 * 0.9);
        let center = Vec3::new(x, 0.4, z);
        meshes.push(cuboid(&format!("box {i}"), center, Vec3::splat(0.3), 1));
    }
    let eye =
        |x: f32| Camera::looking_at("view", Vec3::new(x, 1.2, 6.0), Vec3::new(x, 1.0, 0.0), 0.7);
    let s = scene(meshes, vec![sun_at(50.0, 30.0)], eye(0.0));
    let mut culled = Renderer::new(&gpu, &s).unwrap();
    let mut plain = Renderer::new(&gpu, &s).unwrap();
    let no_occlusion = RenderSettings {
        occlusion_culling: false,
        ..settings(true)
    };
    let targets = [CaptureTarget::Display, CaptureTarget::Depth];
    let mut hidden = Vec::new();
    // Still for three frames, then strafing right past the wall's end.
    for (frame, x) in [0.0, 0.0, 0.0, 2.0, 4.0, 6.0, 8.0].into_iter().enumerate() {
        let camera = eye(x);
        let a = culled
            .capture_frame(&camera, &settings(true), &targets)
            .unwrap();
        let stats = culled.geometry_stats();
        let b = plain
            .capture_frame(&camera, &no_occlusion, &targets)
            .unwrap();
        assert_eq!(a.depth, b.depth, "frame {frame}: the depth differs");
        assert_eq!(a.display, b.display, "frame {frame}: the image differs");
        assert_eq!(stats.draws + stats.occluded, plain.geometry_stats().draws);
        hidden.push(stats.occluded);
    }
    eprintln!("clusters found hidden per frame: {hidden:?}");
    assert_no_validation_messages(&gpu);
    // The first frame has no history (nothing is found hidden); once the
    // wall was seen, the boxes wholly behind it are not drawn.
    assert_eq!(hidden[0], 0, "{hidden:?}");
    assert!(hidden[2] >= 30, "{hidden:?}");
    // Past the wall's end nothing is behind it any more.
    assert!(hidden[6] < hidden[2], "{hidden:?}");
}

/// A mesh moved from behind the camera into view (the embedding API's
/// `set_mesh_transform`) is culled with its new bounds: the next frame
/// shows it, as a renderer that had it there from the start does.
#[test]
fn a_moved_mesh_is_culled_where_it_is_now() {
    let gpu = validated_gpu();
    let camera = Camera::looking_at("view", Vec3::new(0.0, 2.0, 6.0), Vec3::ZERO, 0.9);
    let s = scene(
        vec![
            ground(30.0, 0),
            cuboid("box", Vec3::new(0.0, 0.5, 12.0), Vec3::splat(0.5), 1),
        ],
        vec![sun_at(50.0, 30.0)],
        camera.clone(),
    );
    let into_view = glam::Mat4::from_translation(Vec3::new(0.0, 0.0, -12.0));
    let targets = [CaptureTarget::Display, CaptureTarget::Depth];
    let mut moved = Renderer::new(&gpu, &s).unwrap();
    let before = moved
        .capture_frame(&camera, &settings(true), &targets)
        .unwrap();
    moved.set_mesh_transform(1, into_view).unwrap();
    let after = moved
        .capture_frame(&camera, &settings(true), &targets)
        .unwrap();
    let mut fresh = Renderer::new(&gpu, &s).unwrap();
    fresh.set_mesh_transform(1, into_view).unwrap();
    let expected = fresh
        .capture_frame(&camera, &settings(true), &targets)
        .unwrap();
    assert_no_validation_messages(&gpu);
    assert_ne!(before.depth, after.depth, "the moved box does not show");
    assert_eq!(after.depth, expected.depth);
}
