//! Tests of the shadow-view math: every view against its definition, on
//! random and degenerate inputs.

use super::*;
use glam::DVec4;

/// Deterministic xorshift32 so the tests need no rand crate.
struct XorShift(u32);

impl XorShift {
    fn next_u32(&mut self) -> u32 {
        let mut x = self.0;
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        self.0 = x;
        x
    }

    /// Uniform in [-1, 1].
    fn signed(&mut self) -> f32 {
        self.next_u32() as f32 / u32::MAX as f32 * 2.0 - 1.0
    }

    /// A random unit vector (rejecting tiny samples).
    fn unit(&mut self) -> Vec3 {
        loop {
            let v = Vec3::new(self.signed(), self.signed(), self.signed());
            if v.length_squared() > 0.01 && v.length_squared() <= 1.0 {
                return v.normalize();
            }
        }
    }
}

/// Perspective-divided clip position.
fn ndc(m: &Mat4, p: Vec3) -> Vec3 {
    let c = *m * p.extend(1.0);
    c.truncate() / c.w
}

/// Texel coordinates (x, y) of a world point, computed in f64 from the
/// f32 matrix so the test measures the matrix, not the test's rounding.
fn texel_coord(v: &ShadowView, p: Vec3) -> (f64, f64) {
    let c = v.view_proj.as_dmat4() * DVec4::new(p.x as f64, p.y as f64, p.z as f64, 1.0);
    let r = v.resolution as f64;
    ((c.x / c.w + 1.0) * 0.5 * r, (c.y / c.w + 1.0) * 0.5 * r)
}

fn inside(n: Vec3, eps: f32) -> bool {
    n.x.abs() <= 1.0 + eps && n.y.abs() <= 1.0 + eps && n.z >= -eps && n.z <= 1.0 + eps
}

fn assert_finite_view(v: &ShadowView) {
    assert!(
        v.view.is_finite() && v.proj.is_finite() && v.view_proj.is_finite(),
        "{v:?}"
    );
    assert!(
        v.near.is_finite() && v.far.is_finite() && v.near < v.far,
        "{v:?}"
    );
    assert!(v.texel_scale.is_finite() && v.texel_scale > 0.0, "{v:?}");
}

fn scene() -> (Vec3, Vec3) {
    (Vec3::new(-40.0, -1.0, -60.0), Vec3::new(40.0, 15.0, 20.0))
}

fn camera(position: Vec3, forward: Vec3) -> CascadeCamera {
    CascadeCamera {
        view: look_to_mat4(position, forward.normalize(), Vec3::Y),
        yfov: 1.0,
        aspect: 16.0 / 9.0,
        near: 0.1,
        far: 60.0,
        cover_near: 0.1,
    }
}

fn params(fit: FitMode) -> CascadeParams {
    CascadeParams {
        fit,
        resolution: 1024,
        ..CascadeParams::default()
    }
}

#[test]
fn spot_axis_maps_to_center_and_cone_edge_to_border() {
    let position = Vec3::new(1.0, 4.0, -2.0);
    let direction = Vec3::new(0.3, -1.0, 0.2).normalize();
    let cone = 0.6;
    let v = spot_view(position, direction, cone, 20.0, 512);
    assert_finite_view(&v);
    let on_axis = ndc(&v.view_proj, position + direction * 7.0);
    assert!(
        on_axis.x.abs() < 1e-5 && on_axis.y.abs() < 1e-5,
        "{on_axis}"
    );
    assert!(on_axis.z > 0.0 && on_axis.z < 1.0);
    // Tilt the axis by the cone angle about each view axis: the point lands
    // on the tile border.
    let inv = v.view.inverse();
    let side = inv.transform_vector3(Vec3::X);
    let up = inv.transform_vector3(Vec3::Y);
    for (axis, ndc_axis) in [(up, 0), (side, 1)] {
        for sign in [-1.0, 1.0] {
            let edge = Mat4::from_axis_angle(axis, sign * cone).transform_vector3(direction);
            let n = ndc(&v.view_proj, position + edge * 5.0);
            let (along, across) = if ndc_axis == 0 {
                (n.x, n.y)
            } else {
                (n.y, n.x)
            };
            assert!((along.abs() - 1.0).abs() < 1e-4, "{n}");
            assert!(across.abs() < 1e-4, "{n}");
        }
    }
    // Near/far: depth 0 at near, 1 at range.
    let d0 = ndc(&v.view_proj, position + direction * v.near).z;
    let d1 = ndc(&v.view_proj, position + direction * 20.0).z;
    assert!(d0.abs() < 1e-4 && (d1 - 1.0).abs() < 1e-4);
    assert_eq!(v.near, MIN_NEAR);
    // Texel footprint: 2·tan(cone)·d / R.
    assert!((v.texel_world_size(3.0) - 2.0 * cone.tan() * 3.0 / 512.0).abs() < 1e-6);
}

#[test]
fn linear_depth_inverts_the_projection() {
    let spot = spot_view(Vec3::ZERO, Vec3::NEG_Z, 0.5, 30.0, 256);
    for d in [spot.near, 1.0, 7.5, 29.0] {
        let z = ndc(&spot.view_proj, Vec3::new(0.0, 0.0, -d)).z;
        assert!((spot.linear_depth(z) - d).abs() < 1e-3 * d, "{d}");
    }
    let cam = camera(Vec3::new(0.0, 2.0, 0.0), Vec3::NEG_Z);
    let (min, max) = scene();
    let c = cascade_views(
        &cam,
        Vec3::new(0.2, -1.0, 0.1),
        min,
        max,
        &params(FitMode::Stable),
    )[1]
    .view;
    let p = Vec3::new(3.0, 1.0, -5.0);
    let z = ndc(&c.view_proj, p).z;
    assert!((c.linear_depth(z) - light_depth(&c.view, p)).abs() < 1e-3);
    let params = c.texel_params();
    assert_eq!(params, Vec4::new(c.texel_scale, 0.0, c.near, c.far));
}

#[test]
fn spot_degenerate_inputs_stay_finite() {
    for dir in [
        Vec3::ZERO,
        Vec3::Y,
        Vec3::NEG_Y,
        Vec3::NAN,
        Vec3::new(1e-30, 1.0, 0.0),
    ] {
        for cone in [0.0, -1.0, PI, 10.0, f32::NAN] {
            for range in [0.0, -5.0, 1e-6, 0.05, f32::INFINITY, f32::NAN, 1e6] {
                for res in [0, 1, 4096] {
                    assert_finite_view(&spot_view(Vec3::ONE, dir, cone, range, res));
                }
            }
        }
    }
    let bounded = shadow_range(
        Vec3::ZERO,
        f32::INFINITY,
        Vec3::splat(-1.0),
        Vec3::new(2.0, 1.0, 1.0),
    );
    assert!((bounded - Vec3::new(2.0, 1.0, 1.0).length()).abs() < 1e-6);
    assert_eq!(
        shadow_range(Vec3::ZERO, 5.0, Vec3::splat(-100.0), Vec3::splat(100.0)),
        5.0
    );
    assert_eq!(
        shadow_range(
            Vec3::ZERO,
            f32::INFINITY,
            Vec3::INFINITY,
            Vec3::NEG_INFINITY
        ),
        FALLBACK_RANGE
    );
    assert_eq!(
        shadow_range(Vec3::ONE, 0.0, Vec3::ONE, Vec3::ONE),
        MIN_RANGE
    );
}

#[test]
fn cube_face_selection_matches_containing_frustum() {
    let position = Vec3::new(2.0, 1.0, -3.0);
    let faces = cube_face_views(position, 10.0, 256, 0.0);
    let widened = cube_face_views(position, 10.0, 256, 3.0);
    for face in faces.iter().chain(&widened) {
        assert_finite_view(face);
    }
    let mut rng = XorShift(0x1234_5678);
    for _ in 0..2000 {
        let dir = rng.unit();
        let p = position + dir * 4.0;
        let f = cube_face_for_direction(dir);
        let own = ndc(&faces[f].view_proj, p);
        assert!(inside(own, 1e-5), "{dir} -> face {f}: {own}");
        assert!(inside(ndc(&widened[f].view_proj, p), 0.0));
        // No other face sees it more centrally.
        let own_edge = own.x.abs().max(own.y.abs());
        for (g, face) in faces.iter().enumerate() {
            let c = face.view_proj * p.extend(1.0);
            if g != f && c.w > 0.0 {
                let n = c.truncate() / c.w;
                assert!(
                    n.x.abs().max(n.y.abs()) >= own_edge - 1e-5,
                    "{dir}: face {g} beats {f}"
                );
            }
        }
    }
    // The face axes themselves and the tie/degenerate cases.
    for (i, (axis, _)) in CUBE_FACES.iter().enumerate() {
        assert_eq!(cube_face_for_direction(*axis), i);
    }
    assert_eq!(cube_face_for_direction(Vec3::ZERO), 0);
    assert_eq!(cube_face_for_direction(Vec3::NAN), 0);
    assert_eq!(cube_face_for_direction(Vec3::new(1.0, 1.0, 1.0)), 0);
    assert_eq!(cube_face_for_direction(Vec3::new(0.0, -1.0, 1.0)), 3);
}

#[test]
fn widened_faces_overlap_neighbours_by_the_margin() {
    let res = 128;
    for k in [0.0_f32, 1.5, 4.0] {
        let faces = cube_face_views(Vec3::ZERO, 10.0, res, k);
        for (f, (axis, _)) in CUBE_FACES.iter().enumerate() {
            for (g, (other, _)) in CUBE_FACES.iter().enumerate() {
                if axis.dot(*other).abs() > 0.5 {
                    continue; // itself or its opposite: no shared edge
                }
                let third = axis.cross(*other);
                for s in [-0.9, 0.0, 0.6] {
                    // A direction on the shared edge of faces f and g.
                    let p = (*axis + *other + third * s) * 2.0;
                    for face in [f, g] {
                        let n = ndc(&faces[face].view_proj, p);
                        let margin = (1.0 - n.x.abs().max(n.y.abs())) * 0.5 * res as f32;
                        assert!(
                            (margin - k).abs() < 1e-3,
                            "k {k} faces {f}/{g}: margin {margin}"
                        );
                        assert!(n.z > 0.0 && n.z < 1.0);
                    }
                }
            }
        }
    }
    assert!((cube_face_fov(128, 0.0) - std::f32::consts::FRAC_PI_2).abs() < 1e-6);
    assert!(cube_face_fov(0, 1e9).is_finite() && cube_face_fov(16, f32::NAN).is_finite());
}

#[test]
fn faces_that_miss_visible_receivers_are_skipped() {
    let faces = cube_face_views(Vec3::ZERO, 10.0, 256, 2.0);
    let (min, max) = (Vec3::new(5.0, -0.5, -0.5), Vec3::new(6.0, 0.5, 0.5));
    let reach: Vec<bool> = faces.iter().map(|f| face_reaches(f, min, max)).collect();
    assert_eq!(reach, [true, false, false, false, false, false]);
    // Beyond the range: no face reaches.
    let far = (Vec3::new(20.0, -0.5, -0.5), Vec3::new(21.0, 0.5, 0.5));
    assert!(faces.iter().all(|f| !face_reaches(f, far.0, far.1)));
    // A box around the light reaches every face; an empty one none.
    assert!(faces
        .iter()
        .all(|f| face_reaches(f, Vec3::splat(-1.0), Vec3::splat(1.0))));
    assert!(faces
        .iter()
        .all(|f| !face_reaches(f, Vec3::INFINITY, Vec3::NEG_INFINITY)));
}

#[test]
fn practical_splits_properties() {
    let (near, far) = (0.5, 200.0);
    for count in 1..=MAX_CASCADES {
        for lambda in [0.0, 0.3, 0.75, 1.0] {
            let s = practical_splits(near, far, count, lambda);
            assert_eq!(s.len(), count as usize + 1);
            assert_eq!((s[0], s[count as usize]), (near, far));
            assert!(s.windows(2).all(|w| w[0] < w[1]), "{s:?}");
        }
        let n = count as f32;
        let uniform = practical_splits(near, far, count, 0.0);
        let log = practical_splits(near, far, count, 1.0);
        for i in 0..=count as usize {
            let t = i as f32 / n;
            assert!((uniform[i] - (near + (far - near) * t)).abs() < 1e-3);
            assert!((log[i] - near * (far / near).powf(t)).abs() < 1e-3 * log[i]);
        }
    }
    assert_eq!(practical_splits(1.0, 10.0, 0, 0.5).len(), 2);
    assert_eq!(
        practical_splits(1.0, 10.0, 100, 0.5).len(),
        MAX_CASCADES as usize + 1
    );
    let equal = practical_splits(3.0, 3.0, 4, 0.75);
    assert!(equal.iter().all(|&d| d == 3.0));
    for s in [
        practical_splits(0.0, f32::INFINITY, 3, f32::NAN),
        practical_splits(5.0, 1.0, 3, 2.0),
    ] {
        assert!(
            s.iter().all(|d| d.is_finite() && *d > 0.0) && s.windows(2).all(|w| w[0] <= w[1]),
            "{s:?}"
        );
    }
}

#[test]
fn frustum_corners_match_the_camera_projection() {
    let cam = camera(Vec3::new(3.0, 2.0, 1.0), Vec3::new(0.4, -0.3, -1.0));
    let proj = vulkan::perspective(cam.yfov, cam.aspect, 2.0, 9.0);
    let corners = camera_frustum_corners(&cam.view, cam.yfov, cam.aspect, 2.0, 9.0);
    let expected = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)];
    for (i, c) in corners.iter().enumerate() {
        let n = ndc(&(proj * cam.view), *c);
        // Vulkan NDC y is down, so view-space +y maps to ndc -y.
        let (ex, ey) = expected[i % 4];
        assert!(
            (n.x - ex).abs() < 1e-4 && (n.y + ey).abs() < 1e-4,
            "{i}: {n}"
        );
        assert!(
            (n.z - if i < 4 { 0.0 } else { 1.0 }).abs() < 1e-4,
            "{i}: {n}"
        );
    }
}

#[test]
fn stable_fit_moves_by_whole_texels_under_sub_texel_translation() {
    let (min, max) = scene();
    let light = Vec3::new(0.4, -1.0, 0.3);
    let forward = Vec3::new(0.2, -0.2, -1.0);
    let start = Vec3::new(1.0, 3.0, 2.0);
    let p = params(FitMode::Stable);
    let base = cascade_views(&camera(start, forward), light, min, max, &p);
    let step_len = 0.1 * base[0].view.texel_scale;
    let mut rng = XorShift(0xdead_beef);
    let step = rng.unit() * step_len;
    let point = Vec3::new(2.5, 0.7, -4.0);
    let mut moved_texels = 0.0;
    for i in 1..=20 {
        let moved = cascade_views(
            &camera(start + step * i as f32, forward),
            light,
            min,
            max,
            &p,
        );
        for (a, b) in base.iter().zip(&moved) {
            assert_eq!(a.view.texel_scale, b.view.texel_scale);
            assert_eq!(a.view.view, b.view.view);
            let (ax, ay) = texel_coord(&a.view, point);
            let (bx, by) = texel_coord(&b.view, point);
            for delta in [bx - ax, by - ay] {
                let frac = delta - delta.round();
                assert!(
                    frac.abs() < 1e-3,
                    "step {i}: shift {delta} texels is not whole"
                );
            }
            moved_texels += (bx - ax).abs() + (by - ay).abs();
        }
    }
    // Two texels of total camera motion must actually move the projection.
    assert!(moved_texels >= 1.0);
}

#[test]
fn stable_radius_ignores_camera_rotation() {
    let (min, max) = scene();
    let light = Vec3::new(-0.3, -1.0, 0.5);
    let p = params(FitMode::Stable);
    let reference = cascade_views(
        &camera(Vec3::new(0.0, 2.0, 0.0), Vec3::NEG_Z),
        light,
        min,
        max,
        &p,
    );
    let mut rng = XorShift(42);
    for _ in 0..50 {
        let forward = rng.unit();
        if forward.y.abs() > 0.95 {
            continue; // look_to with up = +Y would be degenerate
        }
        let turned = cascade_views(
            &camera(Vec3::new(0.0, 2.0, 0.0), forward),
            light,
            min,
            max,
            &p,
        );
        for (a, b) in reference.iter().zip(&turned) {
            assert_eq!(a.view.texel_scale, b.view.texel_scale);
        }
    }
}

/// Corners of each cascade's selection slice and of the band before it
/// (which the cascade must also cover).
fn fitted_corners(cam: &CascadeCamera, cascades: &[Cascade], i: usize) -> [Vec3; 8] {
    let start = if i == 0 {
        cascades[0].split_near
    } else {
        cascades[i - 1].blend_start
    };
    camera_frustum_corners(
        &cam.view,
        cam.yfov,
        cam.aspect,
        start,
        cascades[i].split_far,
    )
}

#[test]
fn stable_fit_contains_its_slice_with_margin() {
    let (min, max) = scene();
    let cam = camera(Vec3::new(-3.0, 4.0, 1.0), Vec3::new(0.5, -0.4, -1.0));
    let p = params(FitMode::Stable);
    let cascades = cascade_views(&cam, Vec3::new(0.1, -1.0, -0.6), min, max, &p);
    assert_eq!(cascades.len(), 4);
    let limit = 1.0 - 2.0 * p.margin_texels / p.resolution as f32;
    for i in 0..cascades.len() {
        for c in fitted_corners(&cam, &cascades, i) {
            let n = ndc(&cascades[i].view.view_proj, c);
            assert!(
                n.x.abs() <= limit + 1e-5 && n.y.abs() <= limit + 1e-5,
                "cascade {i}: {n}"
            );
            assert!(n.z >= 0.0 && n.z <= 1.0, "cascade {i}: {n}");
        }
    }
}

#[test]
fn stable_fit_margin_holds_in_the_worst_case() {
    // A thin slice seen along the light direction, with the camera rolled
    // 45° so its corners (all at the sphere radius) land on the light
    // basis axes: the tightest case for the square around the sphere.
    let roll = std::f32::consts::FRAC_PI_4;
    let cam = CascadeCamera {
        view: look_to_mat4(
            Vec3::new(0.3, 0.2, 0.0),
            Vec3::NEG_Z,
            Vec3::new(-roll.sin(), roll.cos(), 0.0),
        ),
        yfov: std::f32::consts::FRAC_PI_2,
        aspect: 1.0,
        near: 9.99,
        far: 10.0,
        cover_near: 9.99,
    };
    let (min, max) = scene();
    let p = CascadeParams {
        count: 1,
        margin_texels: 100.0,
        ..params(FitMode::Stable)
    };
    let c = &cascade_views(&cam, Vec3::NEG_Z, min, max, &p)[0];
    let limit = 1.0 - 2.0 * p.margin_texels / p.resolution as f32;
    let corners = camera_frustum_corners(&cam.view, cam.yfov, cam.aspect, cam.near, cam.far);
    let reach = corners
        .iter()
        .map(|&k| ndc(&c.view.view_proj, k))
        .fold(0.0_f32, |m, n| m.max(n.x.abs()).max(n.y.abs()));
    assert!(reach <= limit + 1e-5, "{reach} > {limit}");
    assert!(reach > limit - 0.05, "worst case not reached: {reach}");
}

#[test]
fn tight_fit_is_clipped_to_the_scene() {
    // A small scene under a long camera frustum: the far cascade should
    // be fitted to the scene, not to its huge slice.
    let (min, max) = (Vec3::new(-2.0, 0.0, -52.0), Vec3::new(2.0, 1.0, -48.0));
    let cam = camera(Vec3::new(0.0, 2.0, 0.0), Vec3::NEG_Z);
    let cascades = cascade_views(
        &cam,
        Vec3::new(0.3, -1.0, 0.1),
        min,
        max,
        &params(FitMode::Tight),
    );
    let last = &cascades[cascades.len() - 1].view;
    let (lo, hi) = xy_bounds(&last.view, &box_corners(min, max));
    let scene_extent = (hi - lo).max_element();
    let tile_extent = last.texel_scale * last.resolution as f32;
    assert!(
        tile_extent <= scene_extent * 1.01,
        "tile {tile_extent} m, scene {scene_extent} m"
    );
    let slice = camera_frustum_corners(
        &cam.view,
        cam.yfov,
        cam.aspect,
        cascades[cascades.len() - 2].blend_start,
        cam.far,
    );
    let (slo, shi) = xy_bounds(&last.view, &slice);
    assert!(
        (shi - slo).max_element() > 3.0 * scene_extent,
        "setup: the slice should dwarf the scene"
    );
}

#[test]
fn tight_fit_contains_slice_corners_inside_the_scene() {
    let (min, max) = scene();
    let cam = camera(Vec3::new(5.0, 3.0, 0.0), Vec3::new(-0.3, -0.25, -1.0));
    let cascades = cascade_views(
        &cam,
        Vec3::new(0.5, -1.0, 0.2),
        min,
        max,
        &params(FitMode::Tight),
    );
    let stable = cascade_views(
        &cam,
        Vec3::new(0.5, -1.0, 0.2),
        min,
        max,
        &params(FitMode::Stable),
    );
    let mut checked = 0;
    for i in 0..cascades.len() {
        // Tight must not waste more texels than the sphere.
        assert!(cascades[i].view.texel_scale <= stable[i].view.texel_scale * 1.001);
        for c in fitted_corners(&cam, &cascades, i) {
            if c.cmpge(min).all() && c.cmple(max).all() {
                let n = ndc(&cascades[i].view.view_proj, c);
                assert!(inside(n, 1e-5), "cascade {i}: {n}");
                checked += 1;
            }
        }
    }
    assert!(
        checked >= 8,
        "test setup should put slice corners inside the scene"
    );
}

#[test]
fn scene_corners_lie_within_depth_range_for_both_fits() {
    let (min, max) = scene();
    let cam = camera(Vec3::new(0.0, 2.0, 5.0), Vec3::new(0.1, -0.1, -1.0));
    for fit in [FitMode::Stable, FitMode::Tight] {
        for light in [
            Vec3::new(0.3, -1.0, 0.2),
            Vec3::new(1.0, -0.1, 0.0),
            Vec3::NEG_Y,
        ] {
            for c in cascade_views(&cam, light, min, max, &params(fit)) {
                for corner in box_corners(min, max) {
                    let z = ndc(&c.view.view_proj, corner).z;
                    assert!((0.0..=1.0).contains(&z), "{fit:?} {light}: {z}");
                }
            }
        }
    }
}

#[test]
fn blend_band_is_covered_by_both_cascades() {
    let (min, max) = scene();
    let cam = camera(Vec3::new(0.0, 3.0, 0.0), Vec3::new(0.0, -0.2, -1.0));
    for fit in [FitMode::Stable, FitMode::Tight] {
        let cascades = cascade_views(&cam, Vec3::new(0.2, -1.0, 0.4), min, max, &params(fit));
        for pair in cascades.windows(2) {
            let (a, b) = (&pair[0], &pair[1]);
            assert_eq!(a.split_far, b.split_near);
            assert!(
                (a.blend_start - (a.split_far - 0.1 * (a.split_far - a.split_near))).abs() < 1e-4
            );
            assert_eq!(a.blend_weight(a.split_near), 0.0);
            assert_eq!(a.blend_weight(a.split_far), 1.0);
            assert!((a.blend_weight(0.5 * (a.blend_start + a.split_far)) - 0.5).abs() < 1e-4);
            let band =
                camera_frustum_corners(&cam.view, cam.yfov, cam.aspect, a.blend_start, a.split_far);
            for c in band
                .iter()
                .filter(|c| c.cmpge(min).all() && c.cmple(max).all())
            {
                assert!(
                    inside(ndc(&a.view.view_proj, *c), 1e-5)
                        && inside(ndc(&b.view.view_proj, *c), 1e-5)
                );
            }
        }
    }
    let hard = Cascade {
        blend_start: 5.0,
        split_far: 5.0,
        split_near: 1.0,
        view: spot_view(Vec3::ZERO, Vec3::NEG_Z, 0.5, 1.0, 1),
    };
    assert_eq!((hard.blend_weight(4.9), hard.blend_weight(5.0)), (0.0, 1.0));
}

#[test]
fn frustum_culling_keeps_inside_and_rejects_outside() {
    let spot = spot_view(Vec3::ZERO, Vec3::NEG_Z, 0.5, 20.0, 256);
    let vp = &spot.view_proj;
    let b = |c: Vec3, h: f32| (c - Vec3::splat(h), c + Vec3::splat(h));
    let cases = [
        (b(Vec3::new(0.0, 0.0, -5.0), 0.5), true),   // inside
        (b(Vec3::new(3.0, 0.0, -5.0), 0.6), true), // straddles the side plane (tan 0.5 · 5 ≈ 2.73)
        (b(Vec3::new(0.0, 0.0, -20.0), 1.0), true), // straddles the far plane
        (b(Vec3::new(0.0, 0.0, 0.0), 0.2), true),  // contains the light and near plane
        (b(Vec3::new(0.0, 0.0, 5.0), 1.0), false), // behind the light
        (b(Vec3::new(0.0, 0.0, -30.0), 1.0), false), // beyond far
        (b(Vec3::new(10.0, 0.0, -5.0), 1.0), false), // off to the side
        (b(Vec3::new(0.0, -9.0, -5.0), 1.0), false), // below
    ];
    for ((min, max), expect) in cases {
        assert_eq!(aabb_in_view(vp, min, max), expect, "{min}..{max}");
    }
    assert!(!aabb_in_view(vp, Vec3::INFINITY, Vec3::NEG_INFINITY));
    assert!(aabb_in_view(vp, Vec3::NAN, Vec3::NAN));

    // Directional: a caster above the slice (towards the light), inside
    // the scene, is kept; one outside the cascade's footprint is not.
    let (min, max) = scene();
    let cam = camera(Vec3::new(0.0, 2.0, 0.0), Vec3::new(0.0, -0.3, -1.0));
    for fit in [FitMode::Stable, FitMode::Tight] {
        let c = &cascade_views(&cam, Vec3::NEG_Y, min, max, &params(fit))[0];
        let above = (Vec3::new(-0.2, 14.0, -1.2), Vec3::new(0.2, 14.9, -0.8));
        assert!(aabb_in_view(&c.view.view_proj, above.0, above.1), "{fit:?}");
        let away = (Vec3::new(30.0, 0.0, 10.0), Vec3::new(31.0, 1.0, 11.0));
        assert!(!aabb_in_view(&c.view.view_proj, away.0, away.1), "{fit:?}");
    }
}

#[test]
fn degenerate_cascade_inputs_stay_finite() {
    let (min, max) = scene();
    let boxes = [
        (min, max),
        (Vec3::INFINITY, Vec3::NEG_INFINITY), // empty
        (Vec3::splat(2.0), Vec3::splat(2.0)), // zero size
        (Vec3::new(0.0, 0.0, -1e4), Vec3::new(0.0, 0.0, 1e4)), // flat
        (Vec3::NAN, Vec3::NAN),
    ];
    let lights = [
        Vec3::NEG_Y,
        Vec3::Y,
        Vec3::ZERO,
        Vec3::NAN,
        Vec3::new(1e-6, -1.0, 0.0),
        Vec3::X,
    ];
    let ranges = [
        (0.1, 60.0),
        (5.0, 5.0),
        (0.0, 0.0),
        (10.0, 1.0),
        (0.1, f32::INFINITY),
        (f32::NAN, f32::NAN),
    ];
    for fit in [FitMode::Stable, FitMode::Tight] {
        for &(bmin, bmax) in &boxes {
            for &light in &lights {
                for &(near, far) in &ranges {
                    for (count, resolution) in [(0, 0), (3, 1), (100, 4096)] {
                        let mut cam = camera(Vec3::new(0.0, 1.0, 0.0), Vec3::NEG_Z);
                        cam.near = near;
                        cam.far = far;
                        let p = CascadeParams {
                            count,
                            resolution,
                            fit,
                            margin_texels: 2.0,
                            blend: 0.1,
                            lambda: 0.5,
                        };
                        let cascades = cascade_views(&cam, light, bmin, bmax, &p);
                        assert_eq!(cascades.len(), count.clamp(1, MAX_CASCADES) as usize);
                        for c in &cascades {
                            assert_finite_view(&c.view);
                            assert!(
                                c.split_near.is_finite()
                                    && c.split_far.is_finite()
                                    && c.blend_start.is_finite()
                            );
                        }
                    }
                }
            }
        }
    }
    // Singular camera matrix and nonsense projection shape.
    let cam = CascadeCamera {
        view: Mat4::ZERO,
        yfov: 0.0,
        aspect: -1.0,
        near: 1.0,
        far: 10.0,
        cover_near: 1.0,
    };
    for c in cascade_views(&cam, Vec3::NEG_Y, min, max, &CascadeParams::default()) {
        assert_finite_view(&c.view);
    }
    let corners = camera_frustum_corners(&Mat4::ZERO, f32::NAN, 0.0, f32::NAN, -1.0);
    assert!(corners.iter().all(|c| c.is_finite()));
}
