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
fn box_corners(min: Vec3, max: Vec3) -> [Vec3; 8] {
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

// ---------------------------------------------------------------------------
// Point lights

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

// ---------------------------------------------------------------------------
// Directional cascades

/// How a cascade's orthographic frustum is fitted to its slice.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum FitMode {
    /// Bounding sphere of the slice with a rotation-invariant, quantised
    /// radius, centred in a light basis fixed by the light direction and
    /// snapped to whole texels: no shimmer as the camera moves or turns.
    #[default]
    Stable,
    /// Asymmetric frustum around the light-space box of the slice clipped to
    /// the scene: more resolution, but it shimmers under camera motion.
    Tight,
}

/// The camera whose frustum is split into cascades. Plain data so this module
/// does not depend on the renderer's camera type.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CascadeCamera {
    /// World → camera view matrix (rigid: rotation and translation only).
    pub view: Mat4,
    /// Vertical field of view in radians.
    pub yfov: f32,
    /// Width / height.
    pub aspect: f32,
    /// Nearest distance to shadow: the camera near plane, or the nearest
    /// visible depth from a depth reduction for a tighter fit.
    pub near: f32,
    /// Farthest distance to shadow: the shadow distance, or the farthest
    /// visible depth from a depth reduction.
    pub far: f32,
}

/// How cascades are split and fitted.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CascadeParams {
    /// Number of cascades, clamped to `1..=MAX_CASCADES`.
    pub count: u32,
    /// Split scheme blend: 0 uniform … 1 logarithmic (clamped to 0..1).
    pub lambda: f32,
    /// Fit mode.
    pub fit: FitMode,
    /// Side of each cascade's tile in texels.
    pub resolution: u32,
    /// Texels of margin kept between the slice and the tile border so filter
    /// kernels at the slice edge stay inside the tile.
    pub margin_texels: f32,
    /// Fraction of each slice (at its far end) blended into the next
    /// cascade, clamped to 0..=0.5.
    pub blend: f32,
}

impl Default for CascadeParams {
    fn default() -> Self {
        Self {
            count: 4,
            lambda: 0.75,
            fit: FitMode::Stable,
            resolution: 2048,
            margin_texels: 2.0,
            blend: DEFAULT_BLEND_FRACTION,
        }
    }
}

/// One cascade of a directional light.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Cascade {
    /// The orthographic shadow view.
    pub view: ShadowView,
    /// Camera view depth where this cascade starts being selected.
    pub split_near: f32,
    /// Camera view depth where the next cascade takes over.
    pub split_far: f32,
    /// Camera view depth where blending into the next cascade begins (see
    /// [`Cascade::blend_weight`]). The next cascade is fitted to cover
    /// `blend_start..split_far` too, so both maps are valid in the band.
    pub blend_start: f32,
}

impl Cascade {
    /// Weight of the next cascade at camera view depth `depth`: 0 before
    /// [`Cascade::blend_start`], rising linearly to 1 at `split_far`. The
    /// shader mixes `mix(this, next, w)`; for the last cascade it may fade to
    /// unshadowed instead. Zero-width bands give a hard switch.
    pub fn blend_weight(&self, depth: f32) -> f32 {
        let band = self.split_far - self.blend_start;
        if band > 0.0 {
            ((depth - self.blend_start) / band).clamp(0.0, 1.0)
        } else if depth >= self.split_far {
            1.0
        } else {
            0.0
        }
    }
}

/// Start of the blend band of the slice `split_near..split_far`: its last
/// `fraction` (clamped to 0..=0.5).
pub fn blend_start(split_near: f32, split_far: f32, fraction: f32) -> f32 {
    let fraction = finite_or(fraction, DEFAULT_BLEND_FRACTION).clamp(0.0, 0.5);
    split_far - fraction * (split_far - split_near)
}

/// Sanitised camera depth range for splitting: near positive (at least
/// 1 mm), far finite and not below near (a non-finite far becomes
/// `near + FALLBACK_RANGE`; far < near becomes near, a zero-depth range).
fn split_range(near: f32, far: f32) -> (f32, f32) {
    let near = finite_or(near, MIN_SPLIT_NEAR).max(MIN_SPLIT_NEAR);
    let far = if far.is_finite() {
        far.max(near)
    } else {
        near + FALLBACK_RANGE
    };
    (near, far)
}

/// The `count + 1` split distances of the practical split scheme over
/// `near..far` (count clamped to `1..=MAX_CASCADES`, `lambda` to 0..1):
/// `d_i = λ·near·(far/near)^(i/n) + (1 − λ)·(near + (far − near)·i/n)`.
/// The first is exactly `near` and the last exactly `far`; the sequence is
/// non-decreasing. `near` is raised to at least 1 mm (the logarithmic term
/// needs it positive).
pub fn practical_splits(near: f32, far: f32, count: u32, lambda: f32) -> Vec<f32> {
    let n = count.clamp(1, MAX_CASCADES);
    let (near, far) = split_range(near, far);
    let lambda = finite_or(lambda, 0.5).clamp(0.0, 1.0);
    (0..=n)
        .map(|i| {
            if i == 0 {
                near
            } else if i == n {
                far
            } else {
                let t = i as f32 / n as f32;
                let log = near * (far / near).powf(t);
                let uniform = near + (far - near) * t;
                lambda * log + (1.0 - lambda) * uniform
            }
        })
        .collect()
}

/// The camera's frame and projection shape, sanitised once per call.
struct CameraFrame {
    to_world: Mat4,
    position: Vec3,
    forward: Vec3,
    tan_half_fov: f32,
    aspect: f32,
}

impl CameraFrame {
    /// A singular or non-finite view matrix falls back to the identity; the
    /// fov is clamped to (0, π) and a non-positive aspect becomes 1.
    fn new(view: &Mat4, yfov: f32, aspect: f32) -> Self {
        let to_world = view.try_inverse().unwrap_or(Mat4::IDENTITY);
        let forward = to_world
            .transform_vector3(Vec3::NEG_Z)
            .try_normalize()
            .unwrap_or(Vec3::NEG_Z);
        let yfov = finite_or(yfov, FRAC_PI_4).clamp(MIN_FOV, PI - MIN_FOV);
        let aspect = if aspect.is_finite() && aspect > 0.0 {
            aspect
        } else {
            1.0
        };
        Self {
            to_world,
            position: to_world.transform_point3(Vec3::ZERO),
            forward,
            tan_half_fov: (0.5 * yfov).tan(),
            aspect,
        }
    }

    /// World-space corners of the slice `near..far` (view depths, negative
    /// values clamped to 0): near face then far face, each
    /// (-x,-y), (+x,-y), (+x,+y), (-x,+y) in camera view space.
    fn corners(&self, near: f32, far: f32) -> [Vec3; 8] {
        let near = finite_or(near, 0.0).max(0.0);
        let far = finite_or(far, near).max(0.0);
        std::array::from_fn(|i| {
            let d = if i < 4 { near } else { far };
            let hy = self.tan_half_fov * d;
            let hx = hy * self.aspect;
            let (sx, sy) = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)][i % 4];
            self.to_world
                .transform_point3(Vec3::new(sx * hx, sy * hy, -d))
        })
    }
}

/// World-space corners of the slice `split_near..split_far` (camera view
/// depths) of the camera frustum given by `camera_view` (world → view),
/// vertical fov `yfov` and `aspect`. Order: near face then far face, each
/// bottom-left, bottom-right, top-right, top-left as seen by the camera.
pub fn camera_frustum_corners(
    camera_view: &Mat4,
    yfov: f32,
    aspect: f32,
    split_near: f32,
    split_far: f32,
) -> [Vec3; 8] {
    CameraFrame::new(camera_view, yfov, aspect).corners(split_near, split_far)
}

/// Light-space depth (distance along the light direction) of `p`.
fn light_depth(light_view: &Mat4, p: Vec3) -> f32 {
    -light_view.transform_point3(p).z
}

/// Min/max light-space depth of a set of points.
fn depth_bounds(light_view: &Mat4, points: &[Vec3]) -> (f32, f32) {
    points
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &p| {
            let d = light_depth(light_view, p);
            (lo.min(d), hi.max(d))
        })
}

/// Light-space x/y bounds of a set of points.
fn xy_bounds(light_view: &Mat4, points: &[Vec3]) -> (Vec2, Vec2) {
    points
        .iter()
        .fold((Vec2::INFINITY, Vec2::NEG_INFINITY), |(lo, hi), &p| {
            let q = light_view.transform_point3(p).truncate();
            (lo.min(q), hi.max(q))
        })
}

/// Orthographic near/far covering light depths `lo..hi` (widened with the
/// scene's depth range when there is a scene) plus a small padding, so
/// casters on the bounds survive rounding and near < far always.
fn ortho_depth_range(lo: f32, hi: f32, scene_depth: Option<(f32, f32)>) -> (f32, f32) {
    let (lo, hi) = match scene_depth {
        Some((slo, shi)) => (lo.min(slo), hi.max(shi)),
        None => (lo, hi),
    };
    let pad = (hi - lo).max(0.0) * DEPTH_PAD_FRACTION + MIN_DEPTH_PAD;
    (lo - pad, hi + pad)
}

/// Radius rounded up to a multiple of a power-of-two step of about r/64
/// (waste ≤ ~3%). The radius is already rotation-invariant because it is
/// computed from scalars; the quantisation also keeps it fixed while a
/// depth reduction nudges near/far from frame to frame.
fn quantize_radius(r: f32) -> f32 {
    let r = r.max(MIN_STABLE_RADIUS);
    let step = (r.log2().ceil() - 6.0).exp2();
    (r / step).ceil() * step
}

/// Stable fit of the slice `near..far` (see [`FitMode::Stable`]).
///
/// The minimal bounding sphere of a symmetric frustum slice is centred on the
/// view axis. With k² = tan²(fov/2)·(1 + aspect²) (so a corner at depth d is
/// k·d off-axis), equidistance from the near and far corners gives
/// z = (n + f)(1 + k²)/2; when z > f the far corners alone decide: z = f,
/// r = k·f. Computing r from (fov, aspect, n, f) instead of from corner
/// positions makes it exactly independent of the camera's orientation.
///
/// The square half-size h pads the sphere by `margin` texels plus half a
/// texel for snapping: h = r·R / (R − 2m − 1). The centre is snapped to the
/// nearest multiple of the texel size t = 2h/R in the light basis, and the
/// bounds are written as integer multiples of t, so a camera translation
/// moves the projection by whole texels only.
fn fit_stable(
    light_view: &Mat4,
    cam: &CameraFrame,
    (near, far): (f32, f32),
    scene_depth: Option<(f32, f32)>,
    resolution: u32,
    margin: f32,
) -> ShadowView {
    let k2 = cam.tan_half_fov * cam.tan_half_fov * (1.0 + cam.aspect * cam.aspect);
    let z = (0.5 * (near + far) * (1.0 + k2)).min(far);
    let radius = quantize_radius(((far - z) * (far - z) + k2 * far * far).sqrt());
    let res = res_f(resolution);
    let pad = (2.0 * margin + 1.0).min(0.5 * res);
    let half = radius * res / (res - pad);
    let texel = 2.0 * half / res;

    let center = light_view.transform_point3(cam.position + cam.forward * z);
    let kx = (center.x / texel).round();
    let ky = (center.y / texel).round();
    let h = 0.5 * res;
    let lo = Vec2::new((kx - h) * texel, (ky - h) * texel);
    let hi = Vec2::new((kx + h) * texel, (ky + h) * texel);

    let depth = ortho_depth_range(-center.z - radius, -center.z + radius, scene_depth);
    let proj = vulkan::orthographic(lo.x, hi.x, lo.y, hi.y, depth.0, depth.1);
    ShadowView::new(
        *light_view,
        proj,
        depth,
        texel,
        resolution.max(1),
        ProjectionKind::Orthographic,
    )
}

/// Tight fit of the slice `near..far` (see [`FitMode::Tight`]): x/y are the
/// light-space box of the slice corners intersected with the light-space box
/// of the scene corners (when they overlap; otherwise the slice's own box, as
/// nothing can cast there anyway), padded by `margin` texels:
/// half' = half·R / (R − 2m). Depth covers the slice and the whole scene.
fn fit_tight(
    light_view: &Mat4,
    cam: &CameraFrame,
    (near, far): (f32, f32),
    scene: Option<&[Vec3; 8]>,
    resolution: u32,
    margin: f32,
) -> ShadowView {
    let corners = cam.corners(near, far);
    let (mut lo, mut hi) = xy_bounds(light_view, &corners);
    let (dlo, dhi) = depth_bounds(light_view, &corners);
    let mut scene_depth = None;
    if let Some(scene) = scene {
        let (slo, shi) = xy_bounds(light_view, scene);
        let (ilo, ihi) = (lo.max(slo), hi.min(shi));
        if ilo.cmple(ihi).all() {
            lo = ilo;
            hi = ihi;
        }
        scene_depth = Some(depth_bounds(light_view, scene));
    }
    let res = res_f(resolution);
    let pad = (2.0 * margin).min(0.5 * res);
    let center = 0.5 * (lo + hi);
    let half = (0.5 * (hi - lo)).max(Vec2::splat(0.5 * MIN_ORTHO_EXTENT)) * (res / (res - pad));
    let (lo, hi) = (center - half, center + half);

    let depth = ortho_depth_range(dlo, dhi, scene_depth);
    let proj = vulkan::orthographic(lo.x, hi.x, lo.y, hi.y, depth.0, depth.1);
    let texel = 2.0 * half.max_element() / res;
    ShadowView::new(
        *light_view,
        proj,
        depth,
        texel,
        resolution.max(1),
        ProjectionKind::Orthographic,
    )
}

/// Cascaded shadow views of a directional light whose light travels along
/// `light_dir` (from the light towards the scene; zero or non-finite falls
/// back to straight down), for `camera`, with the scene's bounds
/// `scene_min..scene_max` (every caster and receiver; an empty box is
/// ignored).
///
/// The camera depth range `camera.near..camera.far` is split with
/// [`practical_splits`]. Cascade i is selected for view depths
/// `split_near..split_far` and fitted to `fit_start..split_far`, where
/// `fit_start` is the previous cascade's [`Cascade::blend_start`], so the
/// blend band is covered by both cascades.
///
/// Every view is orthographic in one light basis: a rotation-only view
/// matrix fixed by the light direction alone (up +Y, or +Z when the light is
/// within ~8° of vertical); the projection carries the offsets. Near/far
/// always cover the scene bounds along the light direction, so casters
/// outside the slice (between it and the light) still cast into it and plain
/// frustum culling with [`aabb_in_view`] keeps them.
pub fn cascade_views(
    camera: &CascadeCamera,
    light_dir: Vec3,
    scene_min: Vec3,
    scene_max: Vec3,
    params: &CascadeParams,
) -> Vec<Cascade> {
    let dir = light_dir.try_normalize().unwrap_or(Vec3::NEG_Y);
    let light_view = look_to_mat4(Vec3::ZERO, dir, up_for(dir));
    let cam = CameraFrame::new(&camera.view, camera.yfov, camera.aspect);
    let scene = valid_box(scene_min, scene_max).then(|| box_corners(scene_min, scene_max));
    let scene_depth = scene.as_ref().map(|c| depth_bounds(&light_view, c));
    let margin = finite_or(params.margin_texels, 0.0).max(0.0);

    let splits = practical_splits(camera.near, camera.far, params.count, params.lambda);
    let mut fit_start = splits[0];
    splits
        .windows(2)
        .map(|w| {
            let (split_near, split_far) = (w[0], w[1]);
            let range = (fit_start.min(split_near), split_far);
            let view = match params.fit {
                FitMode::Stable => fit_stable(
                    &light_view,
                    &cam,
                    range,
                    scene_depth,
                    params.resolution,
                    margin,
                ),
                FitMode::Tight => fit_tight(
                    &light_view,
                    &cam,
                    range,
                    scene.as_ref(),
                    params.resolution,
                    margin,
                ),
            };
            let blend_start = blend_start(split_near, split_far, params.blend);
            fit_start = blend_start;
            Cascade {
                view,
                split_near,
                split_far,
                blend_start,
            }
        })
        .collect()
}

// ---------------------------------------------------------------------------

#[cfg(test)]
mod tests {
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
                    (a.blend_start - (a.split_far - 0.1 * (a.split_far - a.split_near))).abs()
                        < 1e-4
                );
                assert_eq!(a.blend_weight(a.split_near), 0.0);
                assert_eq!(a.blend_weight(a.split_far), 1.0);
                assert!((a.blend_weight(0.5 * (a.blend_start + a.split_far)) - 0.5).abs() < 1e-4);
                let band = camera_frustum_corners(
                    &cam.view,
                    cam.yfov,
                    cam.aspect,
                    a.blend_start,
                    a.split_far,
                );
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
        };
        for c in cascade_views(&cam, Vec3::NEG_Y, min, max, &CascadeParams::default()) {
            assert_finite_view(&c.view);
        }
        let corners = camera_frustum_corners(&Mat4::ZERO, f32::NAN, 0.0, f32::NAN, -1.0);
        assert!(corners.iter().all(|c| c.is_finite()));
    }
}
