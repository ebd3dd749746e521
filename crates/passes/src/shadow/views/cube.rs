//! Point lights: six perspective cube-face views, slightly wider than 90°
//! so filter kernels near a face edge stay inside the face.

use super::*;
/// Cube faces in the standard order +X, -X, +Y, -Y, +Z, -Z: the face's view
/// direction and the up vector its view is built with.
///
/// Faces are sampled through their own `view_proj` (a 2D tile per face), not
/// with a hardware cube sampler: widened faces break the sampler's exact-90°
/// assumption anyway. The conventional up vectors are used, but within a face
/// the image is mirrored vertically relative to samplerCube's layout because
/// the Vulkan projection flips Y; only `view_proj` defines the mapping.
pub const CUBE_FACES: [(Vec3, Vec3); 6] = [
    (Vec3::X, Vec3::NEG_Y),
    (Vec3::NEG_X, Vec3::NEG_Y),
    (Vec3::Y, Vec3::Z),
    (Vec3::NEG_Y, Vec3::NEG_Z),
    (Vec3::Z, Vec3::NEG_Y),
    (Vec3::NEG_Z, Vec3::NEG_Y),
];

/// Field of view of a widened cube face, in radians:
/// `fov = 2·atan(R / (R − 2k))` for resolution `R` and margin `k` texels.
///
/// Why: the face owns the directions with tangent coordinates in [-1, 1]
/// (those whose major axis is its own). With half-angle α the tile spans
/// 2·tan α in tangent units over R texels, so k texels are 2k·tan α / R.
/// Requiring tan α = 1 + 2k·tan α / R gives tan α = R / (R − 2k): exactly k
/// texels lie beyond the owned region at every edge, so a kernel of radius k
/// centred on an owned texel stays in the tile. (`1 + 2k/R` is the
/// first-order approximation.) `k` is clamped to `0..=R/4` (fov ≤ ~127°),
/// see [`cube_face_margin`].
pub fn cube_face_fov(resolution: u32, margin_texels: f32) -> f32 {
    let r = res_f(resolution);
    let k = cube_face_margin(resolution, margin_texels);
    2.0 * (r / (r - 2.0 * k)).atan()
}

/// The margin a cube face of `resolution` texels really gets for a request
/// of `margin_texels`: clamped to `0..=R/4`, so that at least half the tile
/// stays the face's own.
pub fn cube_face_margin(resolution: u32, margin_texels: f32) -> f32 {
    finite_or(margin_texels, 0.0).clamp(0.0, 0.25 * res_f(resolution))
}

/// The six cube-face shadow views of a point light, in [`CUBE_FACES`] order,
/// each widened by `widen` texels (see [`cube_face_fov`]) at `resolution`.
/// The renderer passes `resolve::cube_face_guard_texels`: for PCSS the
/// filter's reach, so a kernel centred on an owned direction reads only
/// this face's depth.
/// Near/far follow [`spot_view`]'s rule for `range`.
pub fn cube_face_views(position: Vec3, range: f32, resolution: u32, widen: f32) -> [ShadowView; 6] {
    let fov = cube_face_fov(resolution, widen);
    let guard_texels = cube_face_margin(resolution, widen);
    let depth = perspective_depth_range(range);
    let proj = vulkan::perspective(fov, 1.0, depth.0, depth.1);
    let texel_scale = 2.0 * (0.5 * fov).tan() / res_f(resolution);
    CUBE_FACES.map(|(dir, up)| {
        let view = look_to_mat4(position, dir, up);
        ShadowView {
            guard_texels,
            ..ShadowView::new(
                view,
                proj,
                depth,
                texel_scale,
                resolution.max(1),
                ProjectionKind::Perspective,
            )
        }
    })
}

/// The cube face (index into [`CUBE_FACES`]) owning direction `dir`: its
/// major axis. Ties go to X over Y over Z, and to the positive face for a
/// zero component; the shader must break ties the same way (with widened
/// faces either choice is covered). Zero or NaN directions give face 0.
pub fn cube_face_for_direction(dir: Vec3) -> usize {
    if dir.is_nan() {
        return 0;
    }
    let a = dir.abs();
    if a.x >= a.y && a.x >= a.z {
        usize::from(dir.x < 0.0)
    } else if a.y >= a.z {
        2 + usize::from(dir.y < 0.0)
    } else {
        4 + usize::from(dir.z < 0.0)
    }
}

/// Whether a cube face's frustum can reach any visible receiver, i.e. its
/// frustum intersects the box `visible_min..visible_max` of receivers the
/// camera sees. Faces that cannot are skipped: nothing they store would be
/// sampled. Conservative like [`aabb_in_view`].
pub fn face_reaches(face_view: &ShadowView, visible_min: Vec3, visible_max: Vec3) -> bool {
    aabb_in_view(&face_view.view_proj, visible_min, visible_max)
}
