//! Directional lights: cascaded orthographic views over slices of the
//! camera frustum, fitted stable or tight.

use super::*;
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
    /// Where the first cascade's box starts (at most `near`): the camera's
    /// own near plane when `near` comes from an earlier frame's depth
    /// reduction, so that a surface come nearer since still finds a
    /// cascade; the splits follow `near` alone.
    pub cover_near: f32,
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
pub(crate) fn light_depth(light_view: &Mat4, p: Vec3) -> f32 {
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
pub(super) fn xy_bounds(light_view: &Mat4, points: &[Vec3]) -> (Vec2, Vec2) {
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

    // The sphere's depth span is widened to whole multiples of its radius,
    // so the depth mapping does not follow every camera move: most moves
    // then shift the cascade by whole texels and nothing else, which lets a
    // cached cascade scroll (see `cache`).
    let snap_down = ((-center.z - radius) / radius).floor() * radius;
    let snap_up = ((-center.z + radius) / radius).ceil() * radius;
    let depth = ortho_depth_range(snap_down, snap_up, scene_depth);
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
    let mut fit_start = splits[0].min(camera.cover_near);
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
