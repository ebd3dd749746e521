//! The reference quantities, per surface point.
//!
//! # Definitions
//!
//! Every ray from a surface point `p` with unit normal `n` starts at
//! `p + ε·n` ([`Tracer::epsilon`]). Visibility is that of the light from the
//! surface's front side: a direction below the tangent plane (`n·ω ≤ 0`)
//! counts as blocked by the surface itself, as it is for any opaque surface
//! (and as a shadow map sees the back of a closed object). No `n·ω` weight
//! is applied to shadows: lighting applies it.
//!
//! - **Hard visibility** (0 or 1) of a light: one ray. Directional lights:
//!   along `−direction`, unbounded (equivalent to the scene diagonal for
//!   points inside the scene, and still right for points outside it). Point
//!   and spot lights: the segment to the light's position, ending ε short of it.
//! - **No light to shadow**: a point farther from a point or spot light than
//!   its `range`, or outside a spot light's outer cone, receives nothing from
//!   it, so there is nothing to shadow and its visibility is 1.0 (as in the
//!   renderer's shadow mask). Soft shadows use the same test at the light's centre.
//! - **Soft visibility** of a light of source radius `r`: the unblocked
//!   fraction of k×k stratified samples over the light. Point and spot
//!   lights: points uniform over the disk of radius `r` centred on the light
//!   and facing `p` (perpendicular to the line from `p` to the centre), each
//!   tested with a segment. Directional lights: directions uniform in solid
//!   angle in the cone of angular radius `r` around `−direction`. A light
//!   with `r = 0` gets the hard result.
//! - **Ambient visibility** `1 − occlusion`, where occlusion is the
//!   cosine-weighted fraction of the hemisphere around `n` whose ray hits
//!   geometry within distance `R` ([`AoParams::radius`], may be infinite):
//!   binary, no falloff. Estimated with k×k stratified cosine-weighted
//!   directions, so it is the fraction of unblocked rays.
//! - **Bent normal**: the normalized mean of the unblocked directions (the
//!   normal itself when every ray is blocked).
//! - **Environment irradiance** `∫ L(ω) V(ω) (n·ω) dω / π` over unblocked
//!   directions, from the same rays: the sum of `L` over unblocked sample
//!   directions divided by the number of rays (the mean of `L` over unblocked
//!   directions times the unblocked fraction). With `L = 1` it equals the
//!   ambient visibility exactly.
//!
//! Each point's samples come from [`crate::sample_hash`] of (point index,
//! sample index, stream), with one stream per quantity and per light, so a
//! result depends only on the inputs: it is the same on every run and with
//! any number of threads.

use crate::cache::Cache;
use crate::points::{SurfacePoint, SurfacePoints};
use crate::sampling::{
    concentric_disk, cosine_hemisphere, stratified, stream, to_world, uniform_cone,
};
use crate::tracer::Tracer;
use crate::{ReferenceError, Result, CODE_VERSION};
use glam::Vec3;
use indicatif::{ProgressBar, ProgressStyle};
use penumbra_passes::scene::{Light, LightKind, Scene};
use penumbra_passes::FrameCapture;
use rayon::prelude::*;
use sha2::{Digest, Sha256};
use std::io::IsTerminal;

/// Most samples per axis of a stratified set (64² = 4096 rays per point).
pub const MAX_SAMPLES_PER_AXIS: u32 = 64;

pub(crate) fn check_samples(name: &'static str, per_axis: u32) -> Result<()> {
    if (1..=MAX_SAMPLES_PER_AXIS).contains(&per_axis) {
        Ok(())
    } else {
        Err(ReferenceError::InvalidParameter {
            name,
            reason: format!("{per_axis} is not in 1..={MAX_SAMPLES_PER_AXIS}"),
        })
    }
}

/// Soft-shadow sampling.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SoftShadowParams {
    /// The light is sampled on a `samples_per_axis`² stratified grid.
    pub samples_per_axis: u32,
}

impl Default for SoftShadowParams {
    /// 16 × 16 = 256 samples.
    fn default() -> Self {
        Self {
            samples_per_axis: 16,
        }
    }
}

/// Ambient-occlusion parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AoParams {
    /// Occluders count only within this distance (meters); `f32::INFINITY`
    /// for unbounded occlusion. Use the radius of the pass being measured.
    pub radius: f32,
    /// `samples_per_axis`² cosine-weighted rays per point.
    pub samples_per_axis: u32,
}

impl AoParams {
    /// Radius `radius` with 16 × 16 = 256 rays.
    pub fn new(radius: f32) -> Self {
        Self {
            radius,
            samples_per_axis: 16,
        }
    }

    /// The same with `per_axis`² rays (16 gives 256, 32 gives 1024).
    pub fn with_samples_per_axis(self, per_axis: u32) -> Self {
        Self {
            samples_per_axis: per_axis,
            ..self
        }
    }

    fn validate(&self) -> Result<()> {
        if self.radius.is_nan() || self.radius <= 0.0 {
            return Err(ReferenceError::InvalidParameter {
                name: "ao_radius",
                reason: format!("{} must be positive (or infinite)", self.radius),
            });
        }
        check_samples("ao samples_per_axis", self.samples_per_axis)
    }
}

/// Which quantities [`Reference::evaluate`] computes.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Request {
    /// Hard visibility of every light.
    pub hard: bool,
    /// Soft visibility of every light, with this sampling.
    pub soft: Option<SoftShadowParams>,
    /// Ambient visibility and bent normals, with these parameters.
    pub ambient: Option<AoParams>,
}

impl Request {
    /// Hard visibility only.
    pub fn hard() -> Self {
        Self {
            hard: true,
            ..Self::default()
        }
    }

    /// Adds soft visibility.
    pub fn with_soft(self, params: SoftShadowParams) -> Self {
        Self {
            soft: Some(params),
            ..self
        }
    }

    /// Adds ambient visibility and bent normals.
    pub fn with_ambient(self, params: AoParams) -> Self {
        Self {
            ambient: Some(params),
            ..self
        }
    }
}

/// Ambient visibility and bent normals per point.
#[derive(Debug, Clone, PartialEq)]
pub struct Ambient {
    /// `1 − occlusion` per point (NaN for background).
    pub visibility: Vec<f32>,
    /// Unit bent normal per point (NaN for background).
    pub bent_normals: Vec<Vec3>,
}

/// Reference images of one frame; background pixels are NaN (and `false`
/// in [`ReferenceMaps::foreground`]), so metrics skip them.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceMaps {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Per pixel, whether a surface is there.
    pub foreground: Vec<bool>,
    /// Per light (in [`Reference::lights`] order), hard visibility per pixel.
    pub hard: Option<Vec<Vec<f32>>>,
    /// Per light, soft visibility per pixel.
    pub soft: Option<Vec<Vec<f32>>>,
    /// Per light, whether the pixel receives its unshadowed light at all
    /// ([`Reference::receives_light`]); where it does not, no shadow can
    /// show in the image, so shadow metrics usually leave those pixels out
    /// ([`crate::metrics::masked`]).
    pub receives: Vec<Vec<bool>>,
    /// Ambient visibility and bent normals.
    pub ambient: Option<Ambient>,
}

/// A light as the reference samples it (validated, directions unit).
#[derive(Debug, Clone, Copy)]
enum Emitter {
    Directional {
        /// Unit direction towards the light.
        to_light: Vec3,
        /// Angular radius (radians).
        angular_radius: f32,
    },
    Local {
        position: Vec3,
        radius: f32,
        range: Option<f32>,
        /// Unit axis and cosine of the outer cone angle, for spot lights.
        cone: Option<(Vec3, f32)>,
    },
}

impl Emitter {
    fn from_light(index: usize, light: &Light) -> Result<Emitter> {
        let bad = |reason: String| ReferenceError::InvalidLight {
            index,
            name: light.name.clone(),
            reason,
        };
        let radius = light.source_radius;
        if !(radius.is_finite() && radius >= 0.0) {
            return Err(bad(format!(
                "source radius {radius} is not a finite value ≥ 0"
            )));
        }
        let unit = |v: Vec3, what: &str| {
            v.try_normalize()
                .ok_or_else(|| bad(format!("{what} {v} is zero or not finite")))
        };
        let range = |r: Option<f32>| match r {
            Some(r) if r.is_nan() || r <= 0.0 => Err(bad(format!("range {r} is not positive"))),
            Some(r) if r.is_infinite() => Ok(None),
            r => Ok(r),
        };
        let finite = |p: Vec3| {
            if p.is_finite() {
                Ok(p)
            } else {
                Err(bad(format!("position {p} is not finite")))
            }
        };
        Ok(match light.kind {
            LightKind::Directional { direction } => {
                if radius >= std::f32::consts::FRAC_PI_2 {
                    return Err(bad(format!("angular radius {radius} rad is not below π/2")));
                }
                Emitter::Directional {
                    to_light: -unit(direction, "direction")?,
                    angular_radius: radius,
                }
            }
            LightKind::Point { position, range: r } => Emitter::Local {
                position: finite(position)?,
                radius,
                range: range(r)?,
                cone: None,
            },
            LightKind::Spot {
                position,
                direction,
                range: r,
                outer_cone,
                ..
            } => {
                if outer_cone.is_nan() {
                    return Err(bad("outer cone angle is NaN".into()));
                }
                let cone = (outer_cone < std::f32::consts::PI)
                    .then(|| unit(direction, "direction").map(|d| (d, outer_cone.max(0.0).cos())))
                    .transpose()?;
                Emitter::Local {
                    position: finite(position)?,
                    radius,
                    range: range(r)?,
                    cone,
                }
            }
        })
    }

    /// Whether the light reaches `p` at all (within range and cone).
    fn reaches(&self, p: Vec3) -> bool {
        match *self {
            Emitter::Directional { .. } => true,
            Emitter::Local {
                position,
                range,
                cone,
                ..
            } => {
                let d = p - position;
                if range.is_some_and(|r| d.length() > r) {
                    return false;
                }
                match (cone, d.try_normalize()) {
                    (Some((axis, cos_outer)), Some(dir)) => dir.dot(axis) >= cos_outer,
                    _ => true,
                }
            }
        }
    }

    fn hash_into(&self, h: &mut Sha256) {
        let mut put = |v: f32| h.update(v.to_bits().to_le_bytes());
        match *self {
            Emitter::Directional {
                to_light,
                angular_radius,
            } => {
                put(0.0);
                to_light.to_array().into_iter().for_each(&mut put);
                put(angular_radius);
            }
            Emitter::Local {
                position,
                radius,
                range,
                cone,
            } => {
                put(1.0);
                position.to_array().into_iter().for_each(&mut put);
                put(radius);
                put(range.unwrap_or(f32::INFINITY));
                let (axis, cos_outer) = cone.unwrap_or((Vec3::ZERO, -2.0));
                axis.to_array().into_iter().for_each(&mut put);
                put(cos_outer);
            }
        }
    }
}

/// The ground-truth evaluator of one scene: its triangles, its lights and a cache.
#[derive(Debug)]
pub struct Reference {
    tracer: Tracer,
    lights: Vec<Light>,
    emitters: Vec<Emitter>,
    lights_key: [u8; 32],
    cache: Cache,
    progress: bool,
}

impl Reference {
    /// The reference for `scene` with the lights the renderer uses
    /// ([`penumbra_passes::renderer::effective_lights`]: the scene's lights,
    /// or the default sun when it has none), so light `i` here is light `i`
    /// of the renderer's shadow mask. Results are cached in
    /// [`Cache::default_location`].
    pub fn new(scene: &Scene) -> Result<Reference> {
        Reference::with_lights(scene, penumbra_passes::renderer::effective_lights(scene))
    }

    /// The reference for `scene`'s triangles with the given lights.
    pub fn with_lights(scene: &Scene, lights: Vec<Light>) -> Result<Reference> {
        Reference::from_tracer(Tracer::new(scene), lights)
    }

    /// The reference for an existing tracer's triangles with the given lights.
    pub fn from_tracer(tracer: Tracer, lights: Vec<Light>) -> Result<Reference> {
        let emitters = lights
            .iter()
            .enumerate()
            .map(|(i, l)| Emitter::from_light(i, l))
            .collect::<Result<Vec<_>>>()?;
        let mut h = Sha256::new();
        h.update((emitters.len() as u64).to_le_bytes());
        for e in &emitters {
            e.hash_into(&mut h);
        }
        Ok(Reference {
            tracer,
            lights,
            emitters,
            lights_key: h.finalize().into(),
            cache: Cache::default_location(),
            progress: true,
        })
    }

    /// Uses `cache` for results (e.g. [`Cache::disabled`] in tests).
    pub fn with_cache(self, cache: Cache) -> Self {
        Self { cache, ..self }
    }

    /// Whether to draw a progress bar (only ever drawn when stderr is a
    /// terminal; on by default).
    pub fn with_progress(self, show: bool) -> Self {
        Self {
            progress: show,
            ..self
        }
    }

    /// The ray tracer.
    pub fn tracer(&self) -> &Tracer {
        &self.tracer
    }

    /// The lights, in shadow-mask order.
    pub fn lights(&self) -> &[Light] {
        &self.lights
    }

    /// The result cache.
    pub fn cache(&self) -> &Cache {
        &self.cache
    }

    /// Hard visibility (0 or 1) of every light at every point: `result[light][point]`,
    /// NaN for background entries.
    pub fn hard_visibility(&self, points: &SurfacePoints) -> Result<Vec<Vec<f32>>> {
        points.validate()?;
        let key = self.key(points, "hard", &[], true);
        let channels = self.emitters.len();
        let flat = self.cached(key, channels, points.len(), || {
            let per_point = self.per_point(points, "hard shadows", |_, p| {
                self.emitters
                    .iter()
                    .map(|e| self.hard_at(e, p))
                    .collect::<Vec<f32>>()
            });
            transpose(&per_point, channels, points.len())
        });
        Ok(split_channels(flat, channels, points.len()))
    }

    /// Soft visibility (0..1) of every light at every point: `result[light][point]`,
    /// NaN for background entries.
    pub fn soft_visibility(
        &self,
        points: &SurfacePoints,
        params: &SoftShadowParams,
    ) -> Result<Vec<Vec<f32>>> {
        points.validate()?;
        check_samples("soft samples_per_axis", params.samples_per_axis)?;
        let key = self.key(points, "soft", &[params.samples_per_axis], true);
        let channels = self.emitters.len();
        let flat = self.cached(key, channels, points.len(), || {
            let per_point = self.per_point(points, "soft shadows", |index, p| {
                self.emitters
                    .iter()
                    .enumerate()
                    .map(|(light, e)| {
                        self.soft_at(e, light as u32, index, p, params.samples_per_axis)
                    })
                    .collect::<Vec<f32>>()
            });
            transpose(&per_point, channels, points.len())
        });
        Ok(split_channels(flat, channels, points.len()))
    }

    /// Ambient visibility and bent normals at every point (NaN for background).
    pub fn ambient(&self, points: &SurfacePoints, params: &AoParams) -> Result<Ambient> {
        points.validate()?;
        params.validate()?;
        let key = self.key(
            points,
            "ambient",
            &[params.radius.to_bits(), params.samples_per_axis],
            false,
        );
        let flat = self.cached(key, 4, points.len(), || {
            let per_point = self.per_point(points, "ambient occlusion", |index, p| {
                let mut open = 0u32;
                let mut bent = Vec3::ZERO;
                self.ambient_rays(index, p, params, |dir, blocked| {
                    if !blocked {
                        open += 1;
                        bent += dir;
                    }
                });
                let rays = params.samples_per_axis * params.samples_per_axis;
                let bent = bent.try_normalize().unwrap_or(p.normal);
                vec![open as f32 / rays as f32, bent.x, bent.y, bent.z]
            });
            transpose(&per_point, 4, points.len())
        });
        let n = points.len();
        let channel = |c: usize| &flat[c * n..(c + 1) * n];
        let (x, y, z) = (channel(1), channel(2), channel(3));
        Ok(Ambient {
            visibility: channel(0).to_vec(),
            bent_normals: (0..n).map(|i| Vec3::new(x[i], y[i], z[i])).collect(),
        })
    }

    /// Irradiance from a sky of radiance `sky(ω)` (ω a unit world direction)
    /// through the unblocked directions, over π, at every point (NaN for
    /// background): the directional occlusion term SSDO approximates. Uses
    /// the same rays as [`Reference::ambient`] with the same parameters. Not
    /// cached, as `sky` is code.
    pub fn environment_irradiance<F>(
        &self,
        points: &SurfacePoints,
        params: &AoParams,
        sky: F,
    ) -> Result<Vec<Vec3>>
    where
        F: Fn(Vec3) -> Vec3 + Sync,
    {
        points.validate()?;
        params.validate()?;
        let values = self.per_point(points, "environment irradiance", |index, p| {
            // Summed in double precision: many rays, and a uniform sky then
            // gives exactly its radiance times the ambient visibility.
            let mut sum = glam::DVec3::ZERO;
            self.ambient_rays(index, p, params, |dir, blocked| {
                if !blocked {
                    sum += sky(dir).as_dvec3();
                }
            });
            let rays = f64::from(params.samples_per_axis * params.samples_per_axis);
            (sum / rays).as_vec3().to_array().to_vec()
        });
        Ok(values.into_iter().map(|v| Vec3::from_slice(&v)).collect())
    }

    /// Per light, per point: whether the point receives the light when
    /// nothing occludes it: within range and cone, with the light's centre
    /// above the point's tangent plane (`n·l > 0`). `false` for background.
    ///
    /// Shadow metrics are meaningful only there: elsewhere the lighting is
    /// zero whatever the visibility. Hard visibility is 0 at points that face
    /// away (their own surface blocks the light) and 1 outside range and
    /// cone, while a shadow map's mask may say either at a back face.
    pub fn receives_light(&self, points: &SurfacePoints) -> Result<Vec<Vec<bool>>> {
        points.validate()?;
        Ok(self
            .emitters
            .iter()
            .map(|e| {
                points
                    .points
                    .iter()
                    .map(|p| {
                        p.as_ref().is_some_and(|p| {
                            e.reaches(p.position)
                                && match *e {
                                    Emitter::Directional { to_light, .. } => {
                                        p.normal.dot(to_light) > 0.0
                                    }
                                    Emitter::Local { position, .. } => {
                                        p.normal.dot(position - p.position) > 0.0
                                    }
                                }
                        })
                    })
                    .collect()
            })
            .collect())
    }

    /// Everything `request` asks for, at the pixels of a capture that has
    /// [`penumbra_passes::CaptureTarget::Depth`] and
    /// [`penumbra_passes::CaptureTarget::Normal`].
    pub fn evaluate(&self, capture: &FrameCapture, request: &Request) -> Result<ReferenceMaps> {
        let points = self.surface_points(capture)?;
        self.evaluate_points(&points, request)
    }

    /// The surface points of a capture ([`SurfacePoints::from_capture`]),
    /// each moved onto the exact surface that the camera ray through its
    /// pixel centre hits first.
    ///
    /// A position rebuilt from 32-bit depth lies off its surface by an
    /// error that grows with the square of the distance: at 144 m in
    /// `street` it sits 6 cm inside a facade, more than the tracer's
    /// epsilon, and rays from there start inside the building (false
    /// shadow in bands of equal depth). The camera ray removes that error
    /// without changing which surface a pixel shows: a hit farther than the
    /// depth's own error from the rebuilt point (another surface grazed at a
    /// silhouette) leaves the point as it was.
    pub fn surface_points(&self, capture: &FrameCapture) -> Result<SurfacePoints> {
        let mut points = SurfacePoints::from_capture(capture)?;
        let inverse = capture.view_proj.inverse();
        let width = capture.width as usize;
        let (w, h) = (capture.width as f32, capture.height as f32);
        let epsilon = self.tracer.epsilon();
        points
            .points
            .par_iter_mut()
            .enumerate()
            .for_each(|(index, point)| {
                let Some(point) = point else { return };
                let (x, y) = ((index % width) as f32, (index / width) as f32);
                let ndc = |depth: f32| {
                    inverse.project_point3(Vec3::new(
                        (x + 0.5) / w * 2.0 - 1.0,
                        (y + 0.5) / h * 2.0 - 1.0,
                        depth,
                    ))
                };
                // The pixel centre's ray, from two points that 32-bit
                // arithmetic rebuilds precisely (the near plane and depth
                // 0.5, a few near distances away), not toward the rebuilt
                // point: its rounding moves it sideways too.
                let near = ndc(0.0);
                let Some(direction) = (ndc(0.5) - near).try_normalize() else {
                    return;
                };
                let distance = (point.position - near).length();
                if !(distance.is_finite() && distance > 0.0) {
                    return;
                }
                // 32-bit depth is good to far better than 0.5 % of the
                // distance in every built-in scene.
                let tolerance = 0.005 * distance + 4.0 * epsilon;
                if let Some(t) = self
                    .tracer
                    .closest_hit(near, direction, distance + tolerance)
                {
                    if (t - distance).abs() <= tolerance {
                        point.position = near + direction * t;
                    }
                }
            });
        Ok(points)
    }

    /// Everything `request` asks for, at `points`.
    pub fn evaluate_points(
        &self,
        points: &SurfacePoints,
        request: &Request,
    ) -> Result<ReferenceMaps> {
        Ok(ReferenceMaps {
            width: points.width,
            height: points.height,
            foreground: points.foreground(),
            receives: self.receives_light(points)?,
            hard: request
                .hard
                .then(|| self.hard_visibility(points))
                .transpose()?,
            soft: request
                .soft
                .map(|s| self.soft_visibility(points, &s))
                .transpose()?,
            ambient: request
                .ambient
                .map(|a| self.ambient(points, &a))
                .transpose()?,
        })
    }

    fn hard_at(&self, emitter: &Emitter, p: &SurfacePoint) -> f32 {
        let open = match *emitter {
            Emitter::Directional { to_light, .. } => {
                p.normal.dot(to_light) > 0.0
                    && !self.tracer.occluded(
                        self.tracer.surface_origin(p.position, p.normal),
                        to_light,
                        f32::INFINITY,
                    )
            }
            Emitter::Local { position, .. } => {
                if !emitter.reaches(p.position) {
                    return 1.0;
                }
                let d = position - p.position;
                if d.length() <= self.tracer.epsilon() {
                    return 1.0;
                }
                p.normal.dot(d) > 0.0
                    && !self
                        .tracer
                        .segment_occluded_from_surface(p.position, p.normal, position)
            }
        };
        if open {
            1.0
        } else {
            0.0
        }
    }

    fn soft_at(
        &self,
        emitter: &Emitter,
        light: u32,
        index: u32,
        p: &SurfacePoint,
        per_axis: u32,
    ) -> f32 {
        let stream = stream::SOFT.wrapping_add(light);
        let samples = per_axis * per_axis;
        let origin = self.tracer.surface_origin(p.position, p.normal);
        let mut open = 0u32;
        match *emitter {
            Emitter::Directional {
                to_light,
                angular_radius,
            } => {
                if angular_radius <= 0.0 {
                    return self.hard_at(emitter, p);
                }
                let cos_max = angular_radius.cos();
                for s in 0..samples {
                    let local = uniform_cone(stratified(index, s, per_axis, stream), cos_max);
                    let dir = to_world(to_light, local);
                    if p.normal.dot(dir) > 0.0 && !self.tracer.occluded(origin, dir, f32::INFINITY)
                    {
                        open += 1;
                    }
                }
            }
            Emitter::Local {
                position, radius, ..
            } => {
                if radius <= 0.0 {
                    return self.hard_at(emitter, p);
                }
                if !emitter.reaches(p.position) {
                    return 1.0;
                }
                let Some(axis) = (position - p.position).try_normalize() else {
                    return 1.0;
                };
                let (t, b) = axis.any_orthonormal_pair();
                for s in 0..samples {
                    let d = concentric_disk(stratified(index, s, per_axis, stream));
                    let target = position + (t * d.x + b * d.y) * radius;
                    if p.normal.dot(target - p.position) > 0.0
                        && !self
                            .tracer
                            .segment_occluded_from_surface(p.position, p.normal, target)
                    {
                        open += 1;
                    }
                }
            }
        }
        open as f32 / samples as f32
    }

    /// Calls `visit(direction, blocked)` for each of the point's cosine-weighted rays.
    fn ambient_rays(
        &self,
        index: u32,
        p: &SurfacePoint,
        params: &AoParams,
        mut visit: impl FnMut(Vec3, bool),
    ) {
        let per_axis = params.samples_per_axis;
        let origin = self.tracer.surface_origin(p.position, p.normal);
        for s in 0..per_axis * per_axis {
            let local = cosine_hemisphere(stratified(index, s, per_axis, stream::AMBIENT));
            let dir = to_world(p.normal, local);
            visit(dir, self.tracer.occluded(origin, dir, params.radius));
        }
    }

    /// `f(index, point)` for every point in parallel, in order; background
    /// entries get NaNs (as many as the first computed entry has values).
    pub(crate) fn per_point<F>(&self, points: &SurfacePoints, label: &str, f: F) -> Vec<Vec<f32>>
    where
        F: Fn(u32, &SurfacePoint) -> Vec<f32> + Sync,
    {
        let bar = self.progress_bar(points.len(), label);
        let values: Vec<Option<Vec<f32>>> = points
            .points
            .par_iter()
            .enumerate()
            .map(|(i, p)| {
                let v = p.as_ref().map(|p| f(i as u32, p));
                bar.inc(1);
                v
            })
            .collect();
        bar.finish_and_clear();
        let width = values.iter().flatten().map(Vec::len).next().unwrap_or(0);
        values
            .into_iter()
            .map(|v| v.unwrap_or_else(|| vec![f32::NAN; width]))
            .collect()
    }

    fn progress_bar(&self, len: usize, label: &str) -> ProgressBar {
        if !self.progress || !std::io::stderr().is_terminal() {
            return ProgressBar::hidden();
        }
        let bar = ProgressBar::new(len as u64);
        if let Ok(style) =
            ProgressStyle::with_template("{msg:>20} [{bar:40}] {pos}/{len} points, {eta} left")
        {
            bar.set_style(style.progress_chars("=> "));
        }
        bar.set_message(format!("reference: {label}"));
        bar
    }

    fn key(
        &self,
        points: &SurfacePoints,
        quantity: &str,
        params: &[u32],
        lights: bool,
    ) -> [u8; 32] {
        let mut h = Sha256::new();
        h.update(b"penumbra-reference");
        h.update(CODE_VERSION.to_le_bytes());
        h.update((quantity.len() as u32).to_le_bytes());
        h.update(quantity.as_bytes());
        h.update((params.len() as u32).to_le_bytes());
        for p in params {
            h.update(p.to_le_bytes());
        }
        h.update(self.tracer.key());
        if lights {
            h.update(self.lights_key);
        }
        h.update(points.key());
        h.finalize().into()
    }

    fn cached(
        &self,
        key: [u8; 32],
        channels: usize,
        count: usize,
        compute: impl FnOnce() -> Vec<f32>,
    ) -> Vec<f32> {
        if channels == 0 || count == 0 {
            return Vec::new();
        }
        if let Some(values) = self.cache.load(&key, channels, count) {
            return values;
        }
        let values = compute();
        self.cache.store(&key, channels, count, &values);
        values
    }
}

/// Per-point rows of `channels` values to one channel-major vector.
fn transpose(rows: &[Vec<f32>], channels: usize, count: usize) -> Vec<f32> {
    let mut out = vec![f32::NAN; channels * count];
    for (i, row) in rows.iter().enumerate() {
        for (c, v) in row.iter().enumerate().take(channels) {
            out[c * count + i] = *v;
        }
    }
    out
}

fn split_channels(flat: Vec<f32>, channels: usize, count: usize) -> Vec<Vec<f32>> {
    if count == 0 {
        return vec![Vec::new(); channels];
    }
    flat.chunks_exact(count).map(<[f32]>::to_vec).collect()
}
