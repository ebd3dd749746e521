//! The G-buffer draws only the clusters the camera can see (issue 17): a
//! scene with many objects behind the camera renders the same image as the
//! scene without them, with one draw per visible cluster.

use glam::Vec3;
use penumbra_passes::scene::Camera;
use penumbra_passes::shadow::{ShadowFilter, ShadowSettings};
use penumbra_passes::{CaptureTarget, RenderSettings, Renderer};
use penumbra_tests::scenes::{cuboid, ground, scene, sun_at};
use penumbra_tests::{assert_no_validation_messages, validated_gpu};

#[test]
fn clusters_outside_the_view_are_not_drawn() {
    let gpu = validated_gpu();
    let camera = Camera::looking_at("view", Vec3::new(0.0, 2.0, 6.0), Vec3::ZERO, 0.9);
    let visible = vec![
        ground(8.0, 0),
        cuboid("box", Vec3::new(0.0, 0.5, 0.0), Vec3::splat(0.5), 1),
    ];
    // Forty boxes behind the camera: none can show.
    let hidden = (0..40).map(|i| {
        let x = (i % 8) as f32 * 2.0 - 7.0;
        let z = 10.0 + (i / 8) as f32 * 2.0;
        cuboid(
            &format!("behind {i}"),
            Vec3::new(x, 0.5, z),
            Vec3::splat(0.5),
            1,
        )
    });
    let with_hidden = scene(
        visible.iter().cloned().chain(hidden).collect(),
        vec![sun_at(50.0, 30.0)],
        camera.clone(),
    );
    let alone = scene(visible, vec![sun_at(50.0, 30.0)], camera.clone());
    let settings = RenderSettings {
        width: 128,
        height: 96,
        // Shadows off: casters behind the camera may shadow the view, and
        // the comparison is about what the G-buffer draws.
        shadows: ShadowSettings::with_filter(ShadowFilter::Off),
        ..RenderSettings::default()
    };
    let render = |s: &penumbra_passes::scene::Scene| {
        let mut renderer = Renderer::new(&gpu, s).unwrap();
        let frame = renderer
            .capture_frame(
                &camera,
                &settings,
                &[CaptureTarget::Display, CaptureTarget::Depth],
            )
            .unwrap();
        (frame, renderer.geometry_stats())
    };
    let (full, full_stats) = render(&with_hidden);
    let (base, base_stats) = render(&alone);
    assert_no_validation_messages(&gpu);
    assert_eq!(
        full_stats.clusters,
        base_stats.clusters + 40,
        "{full_stats:?} {base_stats:?}"
    );
    assert_eq!(
        full_stats.draws, base_stats.draws,
        "boxes behind the camera were drawn: {full_stats:?}"
    );
    assert_eq!(full_stats.triangles, base_stats.triangles);
    assert!(
        base_stats.draws >= 2,
        "the ground and the box must be drawn: {base_stats:?}"
    );
    assert_eq!(
        full.depth, base.depth,
        "the depth differs with hidden boxes"
    );
    assert_eq!(
        full.display, base.display,
        "the image differs with hidden boxes"
    );
}
