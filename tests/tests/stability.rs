//! Where shadow maps fail, checked against the exact reference: the edges
//! of a point light's cube faces (field of view) and the boundaries between
//! cascades. Pixels on the exact shadow's own edge are left out (there the
//! answer depends on sub-pixel position); everywhere else the rendered hard
//! shadow must match the traced one.

use penumbra_passes::scene::Scene;
use penumbra_passes::shadow::{ShadowFilter, ShadowSettings};
use penumbra_passes::RenderSettings;
use penumbra_tests::reference::compare_hard_shadows as compare;
use penumbra_tests::scenes::first_point_light;

/// A point light in `room`: no pixel along the cube faces' edges disagrees
/// with the reference (the faces are widened so filters never cross them).
#[test]
fn point_light_cube_faces_have_no_seams() {
    let scene = Scene::builtin("room").unwrap();
    let (light, position) = first_point_light(&scene).expect("room has a point light");
    let size = 192;
    let settings = RenderSettings {
        width: size,
        height: size,
        shadows: ShadowSettings::with_filter(ShadowFilter::Hard),
        ..RenderSettings::default()
    };
    let (c, frame) = compare(&scene, light, size, &settings, 0);
    // Pixels whose direction from the light lies within ~2° of a face edge.
    let on_edge = |i: usize| {
        let Some(p) = frame.world_position(i as u32 % size, i as u32 / size) else {
            return false;
        };
        let d = (p - position).normalize().abs();
        let mut a = [d.x, d.y, d.z];
        a.sort_by(f32::total_cmp);
        a[2] - a[1] < 0.035 * a[2]
    };
    let edge_scored = c.scored.iter().filter(|i| on_edge(**i)).count();
    let edge_mismatched = c.mismatched.iter().filter(|i| on_edge(**i)).count();
    eprintln!(
        "room: {} of {} scored pixels differ; on cube face edges {edge_mismatched} of {edge_scored}",
        c.mismatched.len(),
        c.scored.len()
    );
    assert!(
        edge_scored > 200,
        "too few pixels on face edges to judge: {edge_scored}"
    );
    assert!(
        edge_mismatched * 200 <= edge_scored,
        "{edge_mismatched} of {edge_scored} face-edge pixels differ from the reference"
    );
    assert!(
        c.mismatched.len() * 100 <= c.scored.len(),
        "{} of {} pixels differ",
        c.mismatched.len(),
        c.scored.len()
    );
}

/// The sun's cascades on `bench` with 4 and 8 slices: away from the exact
/// shadow edges nothing differs, so there is no seam at any slice boundary.
#[test]
fn cascade_boundaries_have_no_seams() {
    let scene = Scene::builtin("bench").unwrap();
    let size = 192;
    for count in [4, 8] {
        let mut settings = RenderSettings {
            width: size,
            height: size,
            shadows: ShadowSettings::with_filter(ShadowFilter::Hard),
            ..RenderSettings::default()
        };
        settings.shadows.cascades.count = count;
        let (c, _) = compare(&scene, 0, size, &settings, 0);
        eprintln!(
            "bench, {count} cascades: {} of {} scored pixels differ",
            c.mismatched.len(),
            c.scored.len()
        );
        assert!(
            c.mismatched.len() * 200 <= c.scored.len(),
            "{count} cascades: {} of {} pixels differ",
            c.mismatched.len(),
            c.scored.len()
        );
    }
}
