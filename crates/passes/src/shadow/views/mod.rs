//! Shadow-view math: the light-space view and projection matrices that shadow
//! maps are rendered with and sampled through.
//!
//! * Spot lights get one perspective view along the cone axis ([`spot_view`]).
//! * Point lights get six perspective cube-face views, slightly wider than 90°
//!   so filter kernels near a face edge stay inside the face
//!   ([`cube_face_views`], [`cube_face_for_direction`], [`face_reaches`]).
//! * Directional lights get cascaded orthographic views over slices of the
//!   camera frustum ([`practical_splits`], [`cascade_views`]), fitted either
//!   [`FitMode::Stable`] (no shimmer under camera motion) or
//!   [`FitMode::Tight`] (most resolution).
//! * Casters are culled per view with [`aabb_in_view`].
//!
//! Conventions match the renderer: right-handed world, +Y up, meters; views
//! look along -Z; projections are Vulkan clip space (depth 0..1, NDC Y down),
//! built with glam's `camera::rh` helpers. Shadow maps use standard depth
//! (near → 0, far → 1, compared `LESS_OR_EQUAL`).
//!
//! Degenerate inputs (zero or non-finite directions, a light direction
//! parallel to +Y, empty or zero-size bounds, near == far, resolution 0,
//! out-of-range counts or angles) are replaced by the documented fallbacks so
//! every matrix stays finite. Positions and camera view matrices are taken as
//! given: a non-finite position is a caller bug, not a degenerate case.

use glam::camera::rh::proj::vulkan;
use glam::camera::rh::view::look_to_mat4;
use glam::{Mat4, Vec2, Vec3, Vec4};
use serde::{Deserialize, Serialize};
use std::f32::consts::{FRAC_PI_4, PI};

/// Smallest near plane of a perspective shadow view, in meters. Closer
/// planes waste depth precision for casters that practically never sit
/// within 5 cm of a light.
pub const MIN_NEAR: f32 = 0.05;

/// Near plane of a perspective shadow view as a fraction of its far plane
/// (when that exceeds [`MIN_NEAR`]): keeps the far/near ratio, and so the
/// depth precision, bounded for long-range lights.
pub const NEAR_FAR_RATIO: f32 = 0.001;

/// Widest spot-light frustum, in radians (π − 0.1 ≈ 174°). A perspective
/// projection degenerates as the field of view approaches π.
pub const MAX_SPOT_FOV: f32 = PI - 0.1;

/// Far plane used when a light's range is infinite (or invalid) and no
/// scene bounds were available to bound it, in meters.
pub const FALLBACK_RANGE: f32 = 100.0;

/// Most cascades [`practical_splits`] and [`cascade_views`] produce.
pub const MAX_CASCADES: u32 = 8;

/// Default fraction of each cascade slice blended into the next one.
pub const DEFAULT_BLEND_FRACTION: f32 = 0.1;

/// Narrowest field of view accepted; `tan(fov/2)` must stay non-zero.
const MIN_FOV: f32 = 1e-3;
/// Shortest shadow range, in meters; below it the projection loses precision.
const MIN_RANGE: f32 = 0.01;
/// Smallest camera near distance for cascade splits; the logarithmic split
/// scheme needs a positive near plane.
const MIN_SPLIT_NEAR: f32 = 1e-3;
/// Smallest width or height of an orthographic shadow frustum, in meters.
const MIN_ORTHO_EXTENT: f32 = 1e-3;
/// Smallest depth padding of an orthographic frustum, in meters.
const MIN_DEPTH_PAD: f32 = 1e-3;
/// Depth padding of an orthographic frustum as a fraction of its depth span,
/// so casters lying exactly on the scene bounds survive rounding.
const DEPTH_PAD_FRACTION: f32 = 0.005;
/// Smallest stable-fit sphere radius, in meters (keeps `log2` finite).
const MIN_STABLE_RADIUS: f32 = 1e-3;
/// Above this |dir.y| the light basis uses +Z as its up vector instead of
/// +Y, which would be (nearly) parallel to the direction.
const UP_SWITCH: f32 = 0.99;

/// Which projection a [`ShadowView`] uses; decides how its texel footprint
/// grows with depth.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ProjectionKind {
    /// Perspective (spot lights, point-light cube faces).
    Perspective,
    /// Orthographic (directional-light cascades).
    Orthographic,
}

/// One shadow view: how a shadow-map tile is rendered and sampled.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ShadowView {
    /// World → light view space (right-handed, looking along -Z).
    pub view: Mat4,
    /// Light view → Vulkan clip space (depth 0..1, NDC Y down).
    pub proj: Mat4,
    /// `proj * view`: world → clip space, the matrix the depth pass and the
    /// shadow lookup use.
    pub view_proj: Mat4,
    /// Near plane: view-space distance along -Z that maps to depth 0.
    pub near: f32,
    /// Far plane: view-space distance along -Z that maps to depth 1.
    pub far: f32,
    /// Texel footprint. Orthographic: world size of one texel (the larger of
    /// the two axes when texels are not square). Perspective: world size of
    /// one texel per meter of view depth, i.e. `2·tan(fov/2) / resolution`.
    pub texel_scale: f32,
    /// Side of the (square) tile this view renders into, in texels.
    pub resolution: u32,
    /// Projection kind.
    pub kind: ProjectionKind,
    /// Texels the tile holds beyond the region this view owns on each side
    /// (cube faces, see [`cube_face_fov`]); filter taps may read them.
    /// Zero for views that own their whole tile (spots, cascades).
    #[serde(default)]
    pub guard_texels: f32,
}

impl ShadowView {
    /// Assembles a view; `view_proj` is derived so the three matrices agree.
    fn new(
        view: Mat4,
        proj: Mat4,
        (near, far): (f32, f32),
        texel_scale: f32,
        resolution: u32,
        kind: ProjectionKind,
    ) -> Self {
        Self {
            view,
            proj,
            view_proj: proj * view,
            near,
            far,
            texel_scale,
            resolution,
            kind,
            guard_texels: 0.0,
        }
    }

    /// World size of one shadow texel at view depth `depth` (the distance
    /// along the light's view axis, not the radial distance). Bias in world
    /// units is a multiple of this.
    pub fn texel_world_size(&self, depth: f32) -> f32 {
        match self.kind {
            ProjectionKind::Orthographic => self.texel_scale,
            ProjectionKind::Perspective => self.texel_scale * depth.max(0.0),
        }
    }

    /// View depth (meters along the view axis) of a stored depth value in
    /// 0..1. The shader needs it to turn a perspective map's non-linear depth
    /// back into a distance for world-size bias. Values outside 0..1 are
    /// clamped so the perspective inverse cannot divide by zero.
    pub fn linear_depth(&self, depth01: f32) -> f32 {
        let z = depth01.clamp(0.0, 1.0);
        match self.kind {
            ProjectionKind::Orthographic => self.near + z * (self.far - self.near),
            // Inverse of z = far·(d − near) / (d·(far − near)); the
            // denominator is at least `near` > 0 for z in 0..1.
            ProjectionKind::Perspective => {
                self.near * self.far / (self.far - z * (self.far - self.near))
            }
        }
    }

    /// The same perspective view with its near plane moved to `near` (far,
    /// field of view and resolution kept): for depth-precision sweeps over
    /// near/far ratios. Orthographic views are returned unchanged.
    pub fn with_near(&self, near: f32) -> ShadowView {
        if self.kind != ProjectionKind::Perspective
            || !(near.is_finite() && near > 0.0 && near < self.far)
        {
            return *self;
        }
        let fov = 2.0 * (0.5 * self.texel_scale * res_f(self.resolution)).atan();
        let proj = vulkan::perspective(fov, 1.0, near, self.far);
        ShadowView {
            guard_texels: self.guard_texels,
            ..ShadowView::new(
                self.view,
                proj,
                (near, self.far),
                self.texel_scale,
                self.resolution,
                self.kind,
            )
        }
    }

    /// What the shader needs for bias, packed for a uniform:
    /// `(texel_scale, 1.0 if perspective else 0.0, near, far)`. World texel
    /// size at view depth `d` is then `x · mix(1, d, y)`.
    pub fn texel_params(&self) -> Vec4 {
        let perspective = match self.kind {
            ProjectionKind::Perspective => 1.0,
            ProjectionKind::Orthographic => 0.0,
        };
        Vec4::new(self.texel_scale, perspective, self.near, self.far)
    }
}

// ---------------------------------------------------------------------------
// Small helpers

/// `v` if finite, else `fallback`.
fn finite_or(v: f32, fallback: f32) -> f32 {
    if v.is_finite() {
        v
    } else {
        fallback
    }
}

/// An up vector that is never (nearly) parallel to `dir`, chosen from `dir`
/// alone so the resulting basis is a pure function of the direction.
fn up_for(dir: Vec3) -> Vec3 {
    if dir.y.abs() > UP_SWITCH {
        Vec3::Z
    } else {
        Vec3::Y
    }
}

/// Whether `min..max` is a usable, finite, non-empty box (the renderer's
/// empty box has `min = +inf`, `max = -inf`).
fn valid_box(min: Vec3, max: Vec3) -> bool {
    min.is_finite() && max.is_finite() && min.cmple(max).all()
}

/// The eight corners of a box; bit 0/1/2 of the index picks max for x/y/z.
pub(crate) fn box_corners(min: Vec3, max: Vec3) -> [Vec3; 8] {
    std::array::from_fn(|i| {
        Vec3::new(
            if i & 1 != 0 { max.x } else { min.x },
            if i & 2 != 0 { max.y } else { min.y },
            if i & 4 != 0 { max.z } else { min.z },
        )
    })
}

/// Resolution as a float, never below one texel.
fn res_f(resolution: u32) -> f32 {
    resolution.max(1) as f32
}

/// Near and far planes of a perspective shadow view of reach `range`.
/// Non-finite or non-positive ranges use [`FALLBACK_RANGE`]; ranges below
/// 1 cm are raised to 1 cm; near is `max(MIN_NEAR, far·NEAR_FAR_RATIO)` but
/// at most half of far, so near < far always.
fn perspective_depth_range(range: f32) -> (f32, f32) {
    let far = if range.is_finite() && range > 0.0 {
        range.max(MIN_RANGE)
    } else {
        FALLBACK_RANGE
    };
    let near = (far * NEAR_FAR_RATIO).max(MIN_NEAR).min(far * 0.5);
    (near, far)
}

/// The reach to give a light's shadow view: its `range`, shortened to the
/// farthest corner of the scene bounds (nothing beyond can cast or receive,
/// and a shorter far plane means more depth precision). A non-positive or NaN
/// range counts as infinite; an infinite range with empty bounds gives
/// [`FALLBACK_RANGE`]; the result is at least 1 cm.
pub fn shadow_range(position: Vec3, range: f32, scene_min: Vec3, scene_max: Vec3) -> f32 {
    let range = if range > 0.0 { range } else { f32::INFINITY };
    let reach = if valid_box(scene_min, scene_max) {
        // Farthest corner: per axis, the larger distance to either face.
        let far_corner = (position - scene_min)
            .abs()
            .max((scene_max - position).abs());
        range.min(far_corner.length())
    } else {
        range
    };
    if reach.is_finite() {
        reach.max(MIN_RANGE)
    } else {
        FALLBACK_RANGE
    }
}

// ---------------------------------------------------------------------------
// Frustum culling

/// The six clip planes of `view_proj` as `(a, b, c, d)` with
/// `a·x + b·y + c·z + d ≥ 0` inside, in the order left, right, top/bottom
/// (NDC y = -1, +1), near, far. Vulkan depth is 0..1, so near is row 2 alone
/// and far is row 3 − row 2. Planes are not normalised: only signs are used.
pub fn frustum_planes(view_proj: &Mat4) -> [Vec4; 6] {
    let r0 = view_proj.row(0);
    let r1 = view_proj.row(1);
    let r2 = view_proj.row(2);
    let r3 = view_proj.row(3);
    [r3 + r0, r3 - r0, r3 + r1, r3 - r1, r2, r3 - r2]
}

/// Conservative box-vs-frustum test: false only when the box lies entirely
/// outside one of the frustum's planes (boxes near frustum corners may pass
/// although they miss it). An empty box (min > max on some axis) is never
/// in view; bounds with NaN are kept, since nothing can be proven about them.
///
/// For directional cascades plain frustum culling is correct for casters:
/// [`cascade_views`] pulls every cascade's near plane back to the scene
/// bounds along the light direction, so any caster between the light and
/// the slice lies inside the frustum rather than behind its near plane.
pub fn aabb_in_view(view_proj: &Mat4, min: Vec3, max: Vec3) -> bool {
    if min.x > max.x || min.y > max.y || min.z > max.z {
        return false;
    }
    frustum_planes(view_proj).iter().all(|plane| {
        let normal = plane.truncate();
        // The corner farthest along the plane normal: if even it is outside,
        // the whole box is.
        let positive = Vec3::select(normal.cmpge(Vec3::ZERO), max, min);
        let distance = normal.dot(positive) + plane.w;
        distance >= 0.0 || distance.is_nan()
    })
}

// ---------------------------------------------------------------------------
// Spot lights

/// The shadow view of a spot light at `position` shining along `direction`
/// with cone half-angle `outer_cone` (radians) out to `range` meters, for a
/// square tile of `resolution` texels.
///
/// The projection is a square perspective with fov = 2·`outer_cone`, clamped
/// to `[1e-3, MAX_SPOT_FOV]`, so the cone edge touches the tile border. Near
/// is `max(MIN_NEAR, range·NEAR_FAR_RATIO)`, far is `range` (use
/// [`shadow_range`] to bound an infinite range by the scene). A zero or
/// non-finite direction falls back to straight down (-Y); a non-finite cone
/// angle to π/4.
pub fn spot_view(
    position: Vec3,
    direction: Vec3,
    outer_cone: f32,
    range: f32,
    resolution: u32,
) -> ShadowView {
    let dir = direction.try_normalize().unwrap_or(Vec3::NEG_Y);
    let fov = (2.0 * finite_or(outer_cone, FRAC_PI_4)).clamp(MIN_FOV, MAX_SPOT_FOV);
    let depth = perspective_depth_range(range);
    let view = look_to_mat4(position, dir, up_for(dir));
    let proj = vulkan::perspective(fov, 1.0, depth.0, depth.1);
    let texel_scale = 2.0 * (0.5 * fov).tan() / res_f(resolution);
    ShadowView::new(
        view,
        proj,
        depth,
        texel_scale,
        resolution.max(1),
        ProjectionKind::Perspective,
    )
}

mod cascades;
mod cube;
#[cfg(test)]
mod tests;

pub use cascades::*;
pub use cube::*;
