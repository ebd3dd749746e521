//! Cached shadow tiles (issue 18): the atlas persists across frames and a
//! tile is drawn only when its content changes. Every frame must look
//! exactly like one rendered without the cache, while static frames draw
//! nothing and a camera move only scrolls the cascades that follow it.

use glam::Vec3;
use penumbra_passes::debug_view::DebugView;
use penumbra_passes::scene::{Camera, Scene};
use penumbra_passes::shadow::{BiasMode, ShadowFilter, ShadowStats};
use penumbra_passes::{CaptureTarget, FrameCapture, RenderSettings, Renderer};
use penumbra_tests::{assert_no_validation_messages, validated_gpu};

fn settings(width: u32, height: u32, cache_tiles: bool) -> RenderSettings {
    let mut s = RenderSettings {
        width,
        height,
        ..RenderSettings::default()
    };
    s.shadows.filter = ShadowFilter::Pcss {
        blocker_taps: 16,
        filter_taps: 16,
        adaptive: false,
    };
    s.shadows.cache_tiles = cache_tiles;
    s
}

/// Renders one frame and returns its display and shadow stats.
fn frame(
    renderer: &mut Renderer,
    camera: &Camera,
    settings: &RenderSettings,
) -> (FrameCapture, ShadowStats) {
    let capture = renderer
        .capture_frame(camera, settings, &[CaptureTarget::Display])
        .unwrap();
    (capture, renderer.shadow_stats().clone())
}

/// The display of `camera` from a renderer without a cache.
fn uncached(scene: &Scene, camera: &Camera, settings: &RenderSettings) -> FrameCapture {
    let gpu = validated_gpu();
    let mut renderer = Renderer::new(&gpu, scene).unwrap();
    let mut s = settings.clone();
    s.shadows.cache_tiles = false;
    let capture = frame(&mut renderer, camera, &s).0;
    assert_no_validation_messages(&gpu);
    capture
}

fn assert_same_display(a: &FrameCapture, b: &FrameCapture, what: &str) {
    let (a, b) = (a.display.as_ref().unwrap(), b.display.as_ref().unwrap());
    let largest = a.iter().zip(b).map(|(x, y)| x.abs_diff(*y)).max().unwrap();
    assert!(
        largest <= 1,
        "{what}: the cached frame differs from an uncached one by {largest}"
    );
}

fn rendered_names(stats: &ShadowStats) -> Vec<&str> {
    stats
        .tiles
        .iter()
        .filter(|t| t.rendered)
        .map(|t| t.name.as_str())
        .collect()
}

/// A horizontal unit vector across the scene's sun: moving along it moves
/// the camera's slices across the cascades (moving along the light does
/// not move them in the light's view).
fn sun_across(scene: &Scene) -> Vec3 {
    use penumbra_passes::scene::LightKind;
    let sun = scene
        .lights
        .iter()
        .find_map(|l| match l.kind {
            LightKind::Directional { direction } => Some(direction),
            _ => None,
        })
        .expect("a sun");
    sun.cross(Vec3::Y).normalize()
}

/// `street` has 20 spot lamps and a sun with 4 cascades: frame 1 draws all
/// 24 tiles, a second frame from the same camera draws none, camera steps
/// down the street and a turn draw nothing either (the cascades keep their
/// views while their slices stay inside), and steps across the sun draw no
/// whole tile: the cascades fitted again scroll (their held texels are
/// copied to where they now belong and only the exposed strips are drawn).
/// Every frame looks as one drawn without the cache. A jump across the
/// scene draws the nearest cascade whole again.
#[test]
fn static_frames_draw_nothing_and_camera_moves_only_scroll_cascades() {
    camera_moves_only_scroll_cascades(true);
}

/// The same with casters culled on the CPU: a strip draws the tile's
/// casters that reach it.
#[test]
fn cascades_scroll_on_the_cpu_culling_path_too() {
    camera_moves_only_scroll_cascades(false);
}

fn camera_moves_only_scroll_cascades(device_culling: bool) {
    let gpu = validated_gpu();
    let scene = Scene::builtin("street").unwrap();
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let mut s = settings(256, 144, true);
    s.device_culling = device_culling;
    // Street's cascades are light (under 3,000 triangles): by default they
    // are drawn whole, which is cheaper on lavapipe than a scroll's copy.
    s.shadows.scroll_min_triangles = 0;
    // The cascades split the whole view depth here, so that only the
    // views' movement decides what is drawn: strafing 12 m across the
    // street changes the visible depth range enough to refit the fitted
    // splits (drawn whole, as they should; `shadows::
    // depth_range_fit_tightens_the_cascades` covers walking with them).
    s.shadows.cascades.depth_range_fit = false;
    // A renderer without the cache follows the same cameras, so the atlas
    // planner's hysteresis (tile sizes) has the same history in both.
    let mut plain = Renderer::new(&gpu, &scene).unwrap();
    let mut plain_settings = s.clone();
    plain_settings.shadows.cache_tiles = false;
    let mut uncached = |camera: &Camera| frame(&mut plain, camera, &plain_settings).0;
    let camera = scene.cameras[0].clone();
    let (_, first) = frame(&mut renderer, &camera, &s);
    uncached(&camera);
    let views = first.tiles.len();
    assert_eq!((first.tiles_rendered, first.tiles_reused), (views, 0));
    assert!(views >= 20, "street has {views} shadow views");
    let cascade_texels: u64 = first
        .tiles
        .iter()
        .filter(|t| t.name.contains("cascade"))
        .map(|t| t.texels_drawn)
        .sum();

    let (still, second) = frame(&mut renderer, &camera, &s);
    assert_eq!(
        (second.tiles_rendered, second.tiles_reused),
        (0, views),
        "{:?}",
        rendered_names(&second)
    );
    assert_same_display(&still, &uncached(&camera), "static camera");

    // Steps down the street and a turn: the cascades keep their views (the
    // slices stay inside them), so nothing is drawn at all.
    let mut moved = camera.clone();
    for step in 0..4 {
        moved.position += Vec3::new(0.1, 0.0, 0.5);
        if step == 3 {
            moved.rotation = glam::Quat::from_rotation_y(0.05) * moved.rotation;
        }
        let (stepped, stats) = frame(&mut renderer, &moved, &s);
        assert_eq!(
            stats.tiles_reused,
            views,
            "step {step} drew {:?}",
            rendered_names(&stats)
        );
        assert_same_display(&stepped, &uncached(&moved), &format!("camera step {step}"));
    }
    // Steps across the sun's direction: the slices leave their views, which
    // are fitted again, a whole number of texels away, and scroll.
    let across = sun_across(&scene);
    let mut scrolled = 0;
    for step in 0..6 {
        moved.position += across * 2.0;
        let (stepped, stats) = frame(&mut renderer, &moved, &s);
        assert_eq!(
            stats.tiles_rendered,
            0,
            "step {step} drew {:?}",
            rendered_names(&stats)
        );
        let scrolling: Vec<_> = stats.tiles.iter().filter(|t| t.scrolled).collect();
        assert!(scrolling.iter().all(|t| t.name.contains("cascade")));
        let drawn: u64 = scrolling.iter().map(|t| t.texels_drawn).sum();
        assert!(
            drawn * 2 < cascade_texels,
            "step {step}: {drawn} of {cascade_texels} cascade texels drawn"
        );
        assert_eq!(stats.tiles_reused, views - scrolling.len());
        scrolled += scrolling.len();
        assert_same_display(&stepped, &uncached(&moved), &format!("step across {step}"));
    }
    assert!(scrolled > 0, "no cascade scrolled");

    let mut far = moved.clone();
    far.position += Vec3::new(0.0, 0.0, 60.0);
    let (jumped, stats) = frame(&mut renderer, &far, &s);
    // The lamps' tiles are resized to their new footprints too.
    let redrawn = rendered_names(&stats);
    assert!(
        redrawn.iter().any(|n| n.contains("cascade0")),
        "a jump redrew {redrawn:?}"
    );
    assert_same_display(&jumped, &uncached(&far), "camera jump");
    assert_no_validation_messages(&gpu);
}

/// Pixels of `a` and `b` that differ by more than one code value.
fn differing_pixels(a: &FrameCapture, b: &FrameCapture) -> usize {
    let (a, b) = (a.display.as_ref().unwrap(), b.display.as_ref().unwrap());
    a.chunks(4)
        .zip(b.chunks(4))
        .filter(|(p, q)| p.iter().zip(*q).any(|(x, y)| x.abs_diff(*y) > 1))
        .count()
}

/// `forest` (a sun over hundreds of trees, each its own clusters): while
/// the camera steps across the sun (4 m a step, so that the slices leave
/// their kept views), each scrolling cascade draws its strips with only
/// the clusters that reach them (culled against the strip's own frustum).
/// The strips lie at the cascades' far rims, out of view for a while, so
/// the atlas itself is compared too (its debug view). Every frame matches
/// one drawn without the cache, on both culling paths, up to single
/// shadow-map texels: a scrolled texel was rasterized under a translation
/// that differs from this frame's by float rounding, so a texel whose
/// centre lies on an edge may flip (one covers a few pixels near the
/// camera). Culling a strip against the wrong frustum loses casters: 62
/// atlas pixels at the second step.
#[test]
fn scrolled_strips_keep_every_caster_that_reaches_them() {
    // At most a few flipped texels' worth of pixels per frame: in the
    // image (a texel covers several pixels there) and in the atlas view.
    const FLIPPED_IMAGE_PIXELS: usize = 24;
    const FLIPPED_ATLAS_PIXELS: usize = 8;
    let scene = Scene::builtin("forest").unwrap();
    for device_culling in [true, false] {
        let gpu = validated_gpu();
        let mut cached = Renderer::new(&gpu, &scene).unwrap();
        let mut plain = Renderer::new(&gpu, &scene).unwrap();
        let mut s = settings(192, 128, true);
        s.shadows.filter = ShadowFilter::Hard;
        s.shadows.scroll_min_triangles = 0;
        // Scrolling, not refitting: the splits stay those of the whole
        // view depth while the camera crosses the forest.
        s.shadows.cascades.depth_range_fit = false;
        s.device_culling = device_culling;
        let mut plain_settings = s.clone();
        plain_settings.shadows.cache_tiles = false;
        let mut camera = scene.cameras[0].clone();
        let mut scrolled = 0;
        let across = sun_across(&scene);
        for step in 0..4 {
            camera.position += across * 4.0;
            let (image, stats) = frame(&mut cached, &camera, &s);
            let (expected, _) = frame(&mut plain, &camera, &plain_settings);
            // (A cascade whose depth span crosses a whole radius is drawn
            // whole: its depth mapping changed.)
            scrolled += stats.tiles_scrolled;
            // The strips lie at the cascades' far rims, out of this view
            // for a while: the atlas itself (its debug view) shows them now.
            let mut atlas_view = s.clone();
            atlas_view.debug_view = Some(DebugView::Atlas);
            let mut plain_atlas_view = plain_settings.clone();
            plain_atlas_view.debug_view = Some(DebugView::Atlas);
            let (atlas, _) = frame(&mut cached, &camera, &atlas_view);
            let (expected_atlas, _) = frame(&mut plain, &camera, &plain_atlas_view);
            for (what, a, b, limit) in [
                ("image", &image, &expected, FLIPPED_IMAGE_PIXELS),
                ("atlas", &atlas, &expected_atlas, FLIPPED_ATLAS_PIXELS),
            ] {
                let differing = differing_pixels(a, b);
                eprintln!("device culling {device_culling}, step {step}, {what}: {differing} pixels differ");
                assert!(
                    differing <= limit,
                    "device culling {device_culling}, step {step}, {what}: {differing} pixels differ"
                );
            }
        }
        assert!(scrolled > 0, "no cascade scrolled");
        assert_no_validation_messages(&gpu);
    }
}

/// Whatever changes a tile's depth redraws it: the hardware slope bias
/// (part of every tile's pass) and, on a point light, the filter (PCSS
/// widens the cube faces by its kernel reach). The images still match
/// uncached ones.
#[test]
fn settings_that_change_tile_content_redraw_it() {
    let gpu = validated_gpu();
    let scene = Scene::builtin("room").unwrap();
    let camera = scene.cameras[0].clone();
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let mut s = settings(192, 128, true);
    s.shadows.filter = ShadowFilter::Hw2x2;
    let pcss = settings(192, 128, true).shadows.filter;
    frame(&mut renderer, &camera, &s);
    let (_, again) = frame(&mut renderer, &camera, &s);
    assert_eq!(again.tiles_rendered, 0);

    s.shadows.filter = pcss;
    let (wider, widened) = frame(&mut renderer, &camera, &s);
    assert!(widened.tiles.iter().all(|t| t.rendered), "{widened:?}");
    assert_same_display(&wider, &uncached(&scene, &camera, &s), "pcss faces");

    s.shadows.bias.mode = BiasMode::SlopeScaled;
    let (sloped, biased) = frame(&mut renderer, &camera, &s);
    assert!(biased.tiles.iter().all(|t| t.rendered), "{biased:?}");
    assert_same_display(&sloped, &uncached(&scene, &camera, &s), "slope bias");
    assert_no_validation_messages(&gpu);
}

/// A new frame size changes the tiles' sizes and the atlas side: the
/// atlas is replaced (the old one kept until the frames reading it are
/// done) and every frame still matches an uncached one.
#[test]
fn resizing_replaces_the_atlas_safely() {
    let gpu = validated_gpu();
    let scene = Scene::builtin("street").unwrap();
    let camera = scene.cameras[1].clone();
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let mut sizes = Vec::new();
    for (w, h) in [(128, 72), (512, 288), (128, 72), (128, 72)] {
        let s = settings(w, h, true);
        let (capture, stats) = frame(&mut renderer, &camera, &s);
        sizes.push(stats.atlas_size);
        assert_same_display(
            &capture,
            &uncached(&scene, &camera, &s),
            &format!("{w}x{h}"),
        );
    }
    assert_ne!(
        sizes[0], sizes[1],
        "the atlas should change size: {sizes:?}"
    );
    renderer.finish().unwrap();
    assert_no_validation_messages(&gpu);
}

/// `plaza` (256 lamps, no sun): once every tile is drawn, a camera
/// strafing across the square draws none, and since its frames keep the
/// same passes the executor reuses their plan.
#[test]
fn camera_motion_over_plaza_draws_no_tile() {
    let gpu = validated_gpu();
    let scene = Scene::builtin("plaza").unwrap();
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let s = settings(192, 108, true);
    let mut camera = scene.cameras[0].clone();
    let (_, first) = frame(&mut renderer, &camera, &s);
    assert!(first.tiles_rendered > 256, "{} tiles", first.tiles_rendered);
    camera.position.x += 0.05;
    frame(&mut renderer, &camera, &s);
    let compiled = renderer.executor().plan_stats().compiled;
    for step in 0..4 {
        camera.position.x += 0.05;
        let (_, stats) = frame(&mut renderer, &camera, &s);
        assert_eq!(
            stats.tiles_rendered,
            0,
            "step {step}: {:?}",
            rendered_names(&stats)
        );
    }
    assert_eq!(renderer.executor().plan_stats().compiled, compiled);
    assert_no_validation_messages(&gpu);
}

/// Moving one block of `plaza` (the embedding API's
/// `Renderer::set_mesh_transform`) redraws only shadow tiles whose frusta
/// hold it before or after the move, and the frame matches a renderer
/// that drew every tile with the block already moved.
#[test]
fn moving_one_object_redraws_only_the_tiles_it_touches() {
    use glam::Mat4;
    use penumbra_passes::scene::Aabb;
    use penumbra_passes::shadow::views::aabb_in_view;
    let gpu = validated_gpu();
    let scene = Scene::builtin("plaza").unwrap();
    let camera = scene.cameras[0].clone();
    let s = settings(192, 108, true);
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    frame(&mut renderer, &camera, &s);
    let (unmoved, still) = frame(&mut renderer, &camera, &s);
    assert_eq!(still.tiles_rendered, 0);

    let mesh = scene
        .meshes
        .iter()
        .position(|m| m.name.starts_with("cell 7 7 block"))
        .unwrap();
    let before = scene.meshes[mesh].bounds;
    let shift = Vec3::new(0.4, 0.0, 0.3);
    let after = Aabb {
        min: before.min + shift,
        max: before.max + shift,
    };
    let transform = Mat4::from_translation(shift);
    renderer.set_mesh_transform(mesh, transform).unwrap();
    let (moved, stats) = frame(&mut renderer, &camera, &s);
    let redrawn: Vec<_> = stats.tiles.iter().filter(|t| t.rendered).collect();
    assert!(
        !redrawn.is_empty() && redrawn.len() <= 16,
        "{} of {} tiles redrawn",
        redrawn.len(),
        stats.tiles.len()
    );
    for tile in &redrawn {
        let view_proj = Mat4::from_cols_array(&tile.view_proj);
        assert!(
            aabb_in_view(&view_proj, before.min, before.max)
                || aabb_in_view(&view_proj, after.min, after.max),
            "{} was redrawn but never held the block",
            tile.name
        );
    }
    let fresh_gpu = validated_gpu();
    let mut fresh = Renderer::new(&fresh_gpu, &scene).unwrap();
    fresh.set_mesh_transform(mesh, transform).unwrap();
    let mut uncached_settings = s.clone();
    uncached_settings.shadows.cache_tiles = false;
    let (expected, _) = frame(&mut fresh, &camera, &uncached_settings);
    assert_same_display(&moved, &expected, "moved block");
    assert_ne!(moved.display, unmoved.display, "the move does not show");
    let (_, settled) = frame(&mut renderer, &camera, &s);
    assert_eq!(settled.tiles_rendered, 0);
    assert_no_validation_messages(&fresh_gpu);
    assert_no_validation_messages(&gpu);
}

/// Frames whose passes cleared the whole atlas so far.
fn whole_clears(renderer: &mut Renderer) -> usize {
    renderer.finish().unwrap();
    let summary = renderer.executor().profile().summary();
    summary
        .iter()
        .find(|p| p.name == "shadow.atlas.clear")
        .map_or(0, |p| p.frames)
}

/// A new atlas is not cleared whole: each tile clears its own rectangle
/// and the lookups read inside tiles only (street's 8192² atlas took 335 ms
/// to clear on lavapipe). Only a view of the whole atlas reads between the
/// tiles: it clears the atlas once, redrawing the tiles, and later views of
/// it show the same texels as a fresh renderer's.
#[test]
fn only_a_view_of_the_whole_atlas_clears_it_whole() {
    let gpu = validated_gpu();
    let scene = Scene::builtin("room").unwrap();
    let camera = scene.cameras[0].clone();
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let s = settings(192, 128, true);
    let (first, drawn) = frame(&mut renderer, &camera, &s);
    assert!(drawn.tiles_rendered > 0);
    frame(&mut renderer, &camera, &s);
    assert_eq!(
        whole_clears(&mut renderer),
        0,
        "a lit frame cleared the atlas"
    );
    assert_same_display(&first, &uncached(&scene, &camera, &s), "first frame");

    let mut atlas_view = s.clone();
    atlas_view.debug_view = Some(DebugView::Atlas);
    let (atlas, redrawn) = frame(&mut renderer, &camera, &atlas_view);
    assert_eq!(whole_clears(&mut renderer), 1);
    assert_eq!(
        redrawn.tiles_rendered, drawn.tiles_rendered,
        "tiles redrawn"
    );
    let (again, kept) = frame(&mut renderer, &camera, &atlas_view);
    assert_eq!(whole_clears(&mut renderer), 1, "cleared twice");
    assert_eq!(kept.tiles_rendered, 0);
    assert_eq!(atlas.display, again.display);

    let fresh_gpu = validated_gpu();
    let mut fresh = Renderer::new(&fresh_gpu, &scene).unwrap();
    let (expected, _) = frame(&mut fresh, &camera, &atlas_view);
    assert_eq!(again.display, expected.display, "the atlas view differs");
    assert_no_validation_messages(&fresh_gpu);
    assert_no_validation_messages(&gpu);
}
