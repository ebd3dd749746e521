//! The G-buffer's motion vectors (issue 19), with validation on: where a
//! mesh moved through `Renderer::set_mesh_transform`, each of its pixels
//! points to where its surface point was in the previous frame; where only
//! the camera moved, to where the camera saw it; a frame after the move
//! shows the mesh still; and frames that accumulate nothing write none.

use glam::{Mat4, Vec2, Vec3, Vec4};
use penumbra_passes::ao::{AoMethod, AoSettings};
use penumbra_passes::scene::{Camera, Scene};
use penumbra_passes::{CaptureTarget, FrameCapture, RenderSettings, Renderer};
use penumbra_tests::scenes::{cuboid, ground, scene};
use penumbra_tests::{assert_no_validation_messages, validated_gpu};

const SIZE: u32 = 128;

/// A 0.8 m box (mesh 1) on a floor, seen from 3 m up and 3 m back.
fn box_on_floor() -> Scene {
    let camera = Camera::looking_at("above", Vec3::new(0.0, 3.0, 3.0), Vec3::ZERO, 0.9);
    scene(
        vec![
            ground(40.0, 0),
            cuboid("box", Vec3::new(-0.5, 0.4, 0.0), Vec3::splat(0.4), 0),
        ],
        vec![],
        camera,
    )
}

/// Settings that accumulate AO over frames, so that the G-buffer writes
/// motion vectors (`temporal` off: it writes none).
fn settings(temporal: bool) -> RenderSettings {
    RenderSettings {
        width: SIZE,
        height: SIZE,
        ao: AoSettings {
            temporal,
            samples: 4,
            ..AoSettings::with_method(AoMethod::Hemisphere)
        },
        ..RenderSettings::default()
    }
}

fn capture(renderer: &mut Renderer, camera: &Camera, settings: &RenderSettings) -> FrameCapture {
    renderer
        .capture_frame(
            camera,
            settings,
            &[CaptureTarget::Depth, CaptureTarget::Motion],
        )
        .unwrap_or_else(|e| panic!("capturing the motion vectors: {e}"))
}

/// uv (top-left origin) and view-space z of world point `p` under
/// `view` and `view_proj`.
fn project(view_proj: Mat4, view: Mat4, p: Vec3) -> (Vec2, f32) {
    let clip = view_proj * p.extend(1.0);
    let uv = Vec2::new(clip.x, clip.y) / clip.w * 0.5 + 0.5;
    (uv, (view * p.extend(1.0)).z)
}

/// Largest differences (uv, relative view z) between each surface pixel's
/// motion vector and `expected` (its surface point then, from its world
/// position now), over the pixels whose motion kind (w) is `kind`; and how
/// many there were.
fn largest_error(
    frame: &FrameCapture,
    kind: f32,
    expected: impl Fn(Vec3) -> (Vec2, f32),
) -> (f32, f32, usize) {
    let motion = frame.motion.as_ref().expect("no motion vectors");
    let (mut uv_error, mut z_error, mut count) = (0.0f32, 0.0f32, 0);
    for y in 0..frame.height {
        for x in 0..frame.width {
            let m: Vec4 = motion[(y * frame.width + x) as usize];
            let Some(p) = frame.world_position(x, y) else {
                assert_eq!(m.w, 0.0, "background pixel ({x}, {y}) has motion {m}");
                continue;
            };
            if m.w != kind {
                continue;
            }
            let uv_now = (Vec2::new(x as f32, y as f32) + 0.5) / SIZE as f32;
            let (uv_then, z_then) = expected(p);
            uv_error = uv_error.max((uv_now + Vec2::new(m.x, m.y) - uv_then).abs().max_element());
            z_error = z_error.max(((m.z - z_then) / z_then).abs());
            count += 1;
        }
    }
    (uv_error, z_error, count)
}

/// A moved box's pixels carry its motion (kind 2), the floor's the
/// camera's alone (kind 1, zero for a camera that stayed), to within half
/// floats' precision; the frame after, the box is still.
#[test]
fn a_moved_mesh_points_back_to_where_it_was() {
    let gpu = validated_gpu();
    let scene = box_on_floor();
    let camera = scene.cameras[0].clone();
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let view = camera.view_matrix();
    capture(&mut renderer, &camera, &settings(true));
    // Two moves before the frame: the motion is from where the box was at
    // the previous frame (the identity) to where it is now.
    renderer
        .set_mesh_transform(1, Mat4::from_translation(Vec3::new(0.1, 0.0, 0.0)))
        .unwrap();
    let shift = Vec3::new(0.3, 0.05, 0.1);
    let turn = Mat4::from_translation(shift) * Mat4::from_rotation_y(0.1);
    renderer.set_mesh_transform(1, turn).unwrap();
    let moved = capture(&mut renderer, &camera, &settings(true));
    let view_proj = moved.view_proj;
    let back = turn.inverse();
    let (box_uv, box_z, box_pixels) = largest_error(&moved, 2.0, |p| {
        project(view_proj, view, back.transform_point3(p))
    });
    let (floor_uv, floor_z, floor_pixels) =
        largest_error(&moved, 1.0, |p| project(view_proj, view, p));
    eprintln!(
        "box: {box_pixels} pixels, uv within {box_uv:.2e}, z within {box_z:.2e}; \
         floor: {floor_pixels} pixels, uv within {floor_uv:.2e}, z within {floor_z:.2e}"
    );
    assert!(box_pixels > 500 && floor_pixels > 5000);
    // Half floats: 2^-11 relative, on differences of up to 0.1 in uv (a
    // pixel is 0.0078); the floor's zero motion is exact up to the depth's
    // float rounding in the test's own reconstruction (measured 8e-6).
    assert!(box_uv < 2e-4 && box_z < 2e-3, "box: {box_uv}, {box_z}");
    assert!(
        floor_uv < 5e-5 && floor_z < 2e-3,
        "floor: {floor_uv}, {floor_z}"
    );
    // The next frame: nothing moved.
    let still = capture(&mut renderer, &camera, &settings(true));
    let motion = still.motion.as_ref().unwrap();
    assert!(motion.iter().all(|m| m.w != 2.0), "the box still moves");
    assert_no_validation_messages(&gpu);
}

/// Where only the camera moved (a 3° orbit), every surface pixel points to
/// where the previous camera saw its point.
#[test]
fn camera_motion_points_to_the_previous_view() {
    let gpu = validated_gpu();
    let scene = box_on_floor();
    let before = scene.cameras[0].clone();
    let after = before.orbited(3.0, 4.0);
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let first = capture(&mut renderer, &before, &settings(true));
    let second = capture(&mut renderer, &after, &settings(true));
    let (view_proj, view) = (first.view_proj, before.view_matrix());
    let (uv, z, pixels) = largest_error(&second, 1.0, |p| project(view_proj, view, p));
    eprintln!("{pixels} pixels, uv within {uv:.2e}, z within {z:.2e}");
    assert!(pixels > 10_000);
    assert!(uv < 2e-4 && z < 2e-3, "uv {uv}, z {z}");
    assert!(
        second.motion.as_ref().unwrap().iter().all(|m| m.w != 2.0),
        "no mesh moved"
    );
    assert_no_validation_messages(&gpu);
}

/// A frame that accumulates nothing writes no motion vectors (the
/// G-buffer keeps its three targets).
#[test]
fn frames_that_accumulate_nothing_write_no_motion() {
    let gpu = validated_gpu();
    let scene = box_on_floor();
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let frame = capture(&mut renderer, &scene.cameras[0], &settings(false));
    assert!(frame.motion.is_none());
    assert_no_validation_messages(&gpu);
}
