//! The ray tracer: a BVH over every scene triangle and the two queries the
//! reference needs, any-hit occlusion of a segment and the closest hit.
//!
//! - The hierarchy is `obvhs`'s binary BVH (PLOC build, reinsertion
//!   optimisation, leaf collapsing), built single-threaded. Its traversal is
//!   used as is; the ray/triangle test is this module's own, the watertight
//!   algorithm of Woop, Benthin and Wald (JCGT 2013), so a ray through a
//!   shared edge or vertex of two triangles always hits one of them: a ground
//!   truth must not leak light through the seams of a tessellated surface.
//! - The boxes given to the builder are the triangles' bounds grown by
//!   [`Tracer::box_padding`], so that axis-aligned (zero-thickness) triangles
//!   and rounding in the slab test can never make the traversal skip a
//!   triangle the exact test would hit.
//! - Alpha-tested triangles (see `cutout`) are the only ones tested beyond
//!   the ray/triangle test: a hit on a cut-out point returns "no hit", so
//!   the traversal goes on past it. Scenes without them take the plain path.
//! - Results do not depend on the order the traversal visits nodes: any-hit
//!   only asks whether some triangle lies in (0, t_max), and the closest hit
//!   is the minimum of per-triangle distances that do not depend on the visit order.

use glam::{Vec3, Vec3A};
use obvhs::aabb::Aabb as ObvhsAabb;
use obvhs::bvh2::builder::build_bvh2;
use obvhs::bvh2::Bvh2;
use obvhs::ray::{Ray, RayHit};
use obvhs::{Boundable, BvhBuildParams};
use penumbra_passes::scene::Scene;

use crate::cutout::{Cutout, CutoutBuilder, Cutouts};
use sha2::{Digest, Sha256};
use std::time::Duration;

/// Relative size of [`Tracer::epsilon`]: the surface offset is this fraction
/// of the scene's bounding-box diagonal.
pub const EPSILON_SCALE: f32 = 1e-4;

/// Smallest [`Tracer::epsilon`], for degenerate (tiny or empty) scenes.
const MIN_EPSILON: f32 = 1e-6;

/// A triangle's bounds, padded, as the BVH builder sees them.
struct PaddedBounds(ObvhsAabb);

impl Boundable for PaddedBounds {
    fn aabb(&self) -> ObvhsAabb {
        self.0
    }
}

/// A ray set up for the watertight test: the axis the ray is most aligned
/// with becomes z, and the shear that maps the direction onto +z.
struct WatertightRay {
    origin: Vec3A,
    kx: usize,
    ky: usize,
    kz: usize,
    shear: Vec3A,
}

impl WatertightRay {
    fn new(origin: Vec3A, direction: Vec3A) -> Self {
        let abs = direction.abs();
        let kz = if abs.x >= abs.y && abs.x >= abs.z {
            0
        } else if abs.y >= abs.z {
            1
        } else {
            2
        };
        let mut kx = (kz + 1) % 3;
        let mut ky = (kx + 1) % 3;
        // Keep the winding: swapping x and y when the direction points down z.
        if direction[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        let dz = direction[kz];
        Self {
            origin,
            kx,
            ky,
            kz,
            shear: Vec3A::new(direction[kx] / dz, direction[ky] / dz, 1.0 / dz),
        }
    }

    /// Distance along the ray (in units of the direction's length) to the
    /// triangle, `f32::INFINITY` when the ray misses it or it lies at t ≤ 0.
    fn intersect(&self, tri: &[Vec3A; 3]) -> f32 {
        self.solve(tri).0
    }

    /// [`WatertightRay::intersect`]'s distance with the hit point's
    /// unnormalised barycentric weights of corners 0, 1 and 2 (all of one
    /// sign; divide by their sum).
    #[inline(always)]
    fn solve(&self, tri: &[Vec3A; 3]) -> (f32, f32, f32, f32) {
        let (kx, ky, kz) = (self.kx, self.ky, self.kz);
        let s = self.shear;
        let a = tri[0] - self.origin;
        let b = tri[1] - self.origin;
        let c = tri[2] - self.origin;
        let ax = a[kx] - s.x * a[kz];
        let ay = a[ky] - s.y * a[kz];
        let bx = b[kx] - s.x * b[kz];
        let by = b[ky] - s.y * b[kz];
        let cx = c[kx] - s.x * c[kz];
        let cy = c[ky] - s.y * c[kz];
        let mut u = cx * by - cy * bx;
        let mut v = ax * cy - ay * cx;
        let mut w = bx * ay - by * ax;
        // On an edge in single precision: decide it exactly enough in double,
        // as the paper does, so neighbouring triangles agree.
        if u == 0.0 || v == 0.0 || w == 0.0 {
            let (ax, ay, bx, by, cx, cy) = (
                f64::from(ax),
                f64::from(ay),
                f64::from(bx),
                f64::from(by),
                f64::from(cx),
                f64::from(cy),
            );
            u = (cx * by - cy * bx) as f32;
            v = (ax * cy - ay * cx) as f32;
            w = (bx * ay - by * ax) as f32;
        }
        if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
            return (f32::INFINITY, u, v, w);
        }
        let det = u + v + w;
        if det == 0.0 {
            return (f32::INFINITY, u, v, w);
        }
        let t_scaled = u * (s.z * a[kz]) + v * (s.z * b[kz]) + w * (s.z * c[kz]);
        let t = t_scaled / det;
        if t > 0.0 && t.is_finite() {
            (t, u, v, w)
        } else {
            (f32::INFINITY, u, v, w)
        }
    }
}

/// Every scene triangle in a BVH, with the ray queries of the reference.
pub struct Tracer {
    /// `None` when the scene has no triangle.
    bvh: Option<Bvh2>,
    /// Triangles in the BVH's primitive order (no index indirection).
    triangles: Vec<[Vec3A; 3]>,
    bounds_min: Vec3,
    bounds_max: Vec3,
    diagonal: f32,
    epsilon: f32,
    padding: f32,
    key: [u8; 32],
    skipped: usize,
    /// The triangles that alpha testing can cut out; `None` when there are
    /// none, so opaque scenes take the plain path.
    cutouts: Option<Cutouts>,
}

impl std::fmt::Debug for Tracer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tracer")
            .field("triangles", &self.triangles.len())
            .field("skipped", &self.skipped)
            .field("masked", &self.masked_triangle_count())
            .field("diagonal", &self.diagonal)
            .field("epsilon", &self.epsilon)
            .finish()
    }
}

impl Tracer {
    /// A BVH over all triangles of all meshes of `scene` (world space).
    /// Triangles with an index out of range or a non-finite vertex are left
    /// out with a warning ([`Tracer::skipped_triangles`] counts them).
    ///
    /// Triangles of alpha-tested materials ([`AlphaMode::Mask`]) are cut out
    /// where their alpha is below the cutoff: rays pass through there (see
    /// the `cutout` module for how the alpha is computed and sampled).
    ///
    /// [`AlphaMode::Mask`]: penumbra_passes::scene::AlphaMode::Mask
    pub fn new(scene: &Scene) -> Tracer {
        let mut triangles = Vec::with_capacity(scene.triangle_count());
        let mut masks = CutoutBuilder::default();
        let mut bad_indices = 0usize;
        for mesh in &scene.meshes {
            let mask = masks.mesh(mesh, scene.materials.get(mesh.material));
            for tri in mesh.indices.chunks_exact(3) {
                let corners = [tri[0], tri[1], tri[2]];
                let vertex = |i: u32| mesh.positions.get(i as usize).copied();
                match corners.map(vertex) {
                    [Some(a), Some(b), Some(c)] => {
                        let cutout = mask.as_ref().and_then(|m| m.triangle(corners));
                        triangles.push(([a, b, c], cutout));
                    }
                    _ => bad_indices += 1,
                }
            }
        }
        let tracer = Tracer::build(triangles, masks);
        if bad_indices > 0 {
            tracing::warn!(
                "scene `{}`: {bad_indices} triangle(s) with an index out of range left out of the reference",
                scene.name
            );
        }
        Tracer {
            skipped: tracer.skipped + bad_indices,
            ..tracer
        }
    }

    /// A BVH over the given world-space triangles. Triangles with a
    /// non-finite vertex are left out with a warning; degenerate (zero-area)
    /// ones are kept and can never be hit.
    pub fn from_triangles(triangles: impl IntoIterator<Item = [Vec3; 3]>) -> Tracer {
        Tracer::build(
            triangles.into_iter().map(|t| (t, None)),
            CutoutBuilder::default(),
        )
    }

    /// The BVH over `triangles`, each with its cutout if alpha testing can cut it.
    fn build(
        triangles: impl IntoIterator<Item = ([Vec3; 3], Option<Cutout>)>,
        masks: CutoutBuilder,
    ) -> Tracer {
        let mut kept: Vec<[Vec3A; 3]> = Vec::new();
        let mut kept_cutouts: Vec<Option<Cutout>> = Vec::new();
        let mut skipped = 0usize;
        let mut hasher = Sha256::new();
        let (mut lo, mut hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
        for (tri, cutout) in triangles {
            if !tri.iter().all(|v| v.is_finite()) {
                skipped += 1;
                continue;
            }
            for v in &tri {
                lo = lo.min(*v);
                hi = hi.max(*v);
                for c in v.to_array() {
                    hasher.update(c.to_bits().to_le_bytes());
                }
            }
            kept.push(tri.map(Vec3A::from));
            kept_cutouts.push(cutout);
        }
        if skipped > 0 {
            tracing::warn!(
                "{skipped} triangle(s) with a non-finite vertex left out of the reference"
            );
        }
        hasher.update((kept.len() as u64).to_le_bytes());
        let geometry_key: [u8; 32] = hasher.finalize().into();
        let diagonal = if kept.is_empty() {
            0.0
        } else {
            (hi - lo).length()
        };
        let largest = if kept.is_empty() {
            0.0
        } else {
            lo.abs().max(hi.abs()).max_element()
        };
        // Covers the slab test's rounding (relative to the coordinates'
        // magnitude) and makes flat boxes thick; far below any feature size.
        let padding = (diagonal * 1e-6)
            .max(largest * 4.0 * f32::EPSILON)
            .max(1e-12);
        let epsilon = (diagonal * EPSILON_SCALE).max(MIN_EPSILON);

        let (bvh, triangles, ordered_cutouts) = if kept.is_empty() {
            (None, kept, kept_cutouts)
        } else {
            let boxes: Vec<PaddedBounds> = kept
                .iter()
                .map(|t| {
                    let min = t[0].min(t[1]).min(t[2]) - Vec3A::splat(padding);
                    let max = t[0].max(t[1]).max(t[2]) + Vec3A::splat(padding);
                    PaddedBounds(ObvhsAabb::new(min, max))
                })
                .collect();
            let bvh = build_bvh2(
                &boxes,
                BvhBuildParams::medium_build(),
                &mut Duration::default(),
            );
            // Store the triangles in the BVH's order so leaves index them directly.
            let ordered: Vec<[Vec3A; 3]> = bvh
                .primitive_indices
                .iter()
                .map(|&i| kept.get(i as usize).copied().unwrap_or_default())
                .collect();
            let ordered_cutouts: Vec<Option<Cutout>> = bvh
                .primitive_indices
                .iter()
                .map(|&i| kept_cutouts.get(i as usize).copied().flatten())
                .collect();
            (Some(bvh), ordered, ordered_cutouts)
        };
        let (cutouts, cutout_key) = masks.finish(ordered_cutouts);
        // Opaque scenes keep the key of the geometry alone.
        let key = match cutout_key {
            None => geometry_key,
            Some(alpha) => {
                let mut h = Sha256::new();
                h.update(geometry_key);
                h.update(alpha);
                h.finalize().into()
            }
        };
        Tracer {
            bvh,
            triangles,
            bounds_min: lo,
            bounds_max: hi,
            diagonal,
            epsilon,
            padding,
            key,
            skipped,
            cutouts: cutout_key.map(|_| cutouts),
        }
    }

    /// Number of triangles in the BVH (a triangle split by the builder counts once per piece).
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// Triangles of alpha-tested materials that can be cut out somewhere,
    /// tested at every hit; the rest (opaque materials, and masked triangles
    /// whose least possible alpha reaches the cutoff) are solid everywhere.
    pub fn masked_triangle_count(&self) -> usize {
        self.cutouts.as_ref().map_or(0, Cutouts::len)
    }

    /// Triangles left out because of a bad index or a non-finite vertex.
    pub fn skipped_triangles(&self) -> usize {
        self.skipped
    }

    /// Length of the diagonal of the triangles' bounding box (0 for no triangles).
    pub fn diagonal(&self) -> f32 {
        self.diagonal
    }

    /// The triangles' bounding box `(min, max)` (`(+inf, -inf)` for no triangles).
    pub fn bounds(&self) -> (Vec3, Vec3) {
        (self.bounds_min, self.bounds_max)
    }

    /// The surface offset: rays from a surface point start this far along its
    /// normal, [`EPSILON_SCALE`] (10⁻⁴) × the scene diagonal (at least 10⁻⁶).
    ///
    /// It must exceed the error of the point itself (positions reconstructed
    /// from a 32-bit depth buffer are off by well under a millimetre in the
    /// built-in scenes) and the gap between a curved surface and its
    /// flat-faceted tessellation near the ray's start, while staying far below
    /// the size of any contact feature: for the 57 m diagonal of the `bench`
    /// scene it is 5.7 mm. The cost is that geometry closer than this to a
    /// point along its normal (a contact seam) is not seen from it.
    pub fn epsilon(&self) -> f32 {
        self.epsilon
    }

    /// How much each triangle's box is grown for the BVH (10⁻⁶ × diagonal, or
    /// a few ulps of the largest coordinate if that is more).
    pub fn box_padding(&self) -> f32 {
        self.padding
    }

    /// SHA-256 of the triangles (vertex bits in order) for cache keys; with
    /// triangles that can be cut out, of those and of everything that decides
    /// their alpha (cutoffs, corner alphas, texture coordinates, textures).
    pub fn key(&self) -> [u8; 32] {
        self.key
    }

    /// Where rays leaving the surface point `position` with unit `normal` start:
    /// `position + epsilon × normal`.
    pub fn surface_origin(&self, position: Vec3, normal: Vec3) -> Vec3 {
        position + normal * self.epsilon
    }

    /// Distance to the closest triangle hit by the ray `origin + t·direction`,
    /// 0 < t < `t_max` (t in units of `direction`'s length; pass a unit vector
    /// for meters). `None` for a miss, and for a non-finite origin or a zero
    /// or non-finite direction. `t_max` may be `f32::INFINITY`.
    pub fn closest_hit(&self, origin: Vec3, direction: Vec3, t_max: f32) -> Option<f32> {
        if let Some(cutouts) = &self.cutouts {
            return self.masked_closest_hit(cutouts, origin, direction, t_max);
        }
        let (bvh, ray, wt) = self.setup(origin, direction, t_max)?;
        let mut hit = RayHit::none();
        let triangles = &self.triangles;
        bvh.ray_traverse(ray, &mut hit, |_, id| {
            triangles
                .get(id)
                .map_or(f32::INFINITY, |tri| wt.intersect(tri))
        });
        (hit.t < t_max).then_some(hit.t)
    }

    /// Whether any triangle lies on the ray `origin + t·direction` with
    /// 0 < t < `t_max` (the any-hit test: it stops at the first one found).
    /// `false` for a non-finite origin or a zero or non-finite direction.
    pub fn occluded(&self, origin: Vec3, direction: Vec3, t_max: f32) -> bool {
        if let Some(cutouts) = &self.cutouts {
            return self.masked_occluded(cutouts, origin, direction, t_max);
        }
        let Some((bvh, ray, wt)) = self.setup(origin, direction, t_max) else {
            return false;
        };
        let triangles = &self.triangles;
        !bvh.ray_traverse_miss(ray, |_, id| {
            triangles
                .get(id)
                .map_or(f32::INFINITY, |tri| wt.intersect(tri))
        })
    }

    /// [`Tracer::closest_hit`] in a scene with triangles that can be cut
    /// out; out of line, so the opaque path compiles as it did without them.
    #[inline(never)]
    fn masked_closest_hit(
        &self,
        cutouts: &Cutouts,
        origin: Vec3,
        direction: Vec3,
        t_max: f32,
    ) -> Option<f32> {
        let (bvh, ray, wt) = self.setup(origin, direction, t_max)?;
        let mut hit = RayHit::none();
        let triangles = &self.triangles;
        bvh.ray_traverse(ray, &mut hit, |ray, id| {
            masked_distance(triangles, cutouts, &wt, ray.tmax, id)
        });
        (hit.t < t_max).then_some(hit.t)
    }

    /// [`Tracer::occluded`] in a scene with triangles that can be cut out.
    #[inline(never)]
    fn masked_occluded(
        &self,
        cutouts: &Cutouts,
        origin: Vec3,
        direction: Vec3,
        t_max: f32,
    ) -> bool {
        let Some((bvh, ray, wt)) = self.setup(origin, direction, t_max) else {
            return false;
        };
        let triangles = &self.triangles;
        !bvh.ray_traverse_miss(ray, |ray, id| {
            masked_distance(triangles, cutouts, &wt, ray.tmax, id)
        })
    }

    /// Whether the segment from the surface point (`position`, unit `normal`)
    /// to `target` is blocked: the ray starts at [`Tracer::surface_origin`]
    /// and ends [`Tracer::epsilon`] short of `target`, so a surface the target
    /// itself lies on does not count.
    pub fn segment_occluded_from_surface(
        &self,
        position: Vec3,
        normal: Vec3,
        target: Vec3,
    ) -> bool {
        let origin = self.surface_origin(position, normal);
        let to_target = target - origin;
        let length = to_target.length();
        if length.is_nan() || length <= self.epsilon {
            return false;
        }
        self.occluded(origin, to_target / length, length - self.epsilon)
    }

    fn setup(
        &self,
        origin: Vec3,
        direction: Vec3,
        t_max: f32,
    ) -> Option<(&Bvh2, Ray, WatertightRay)> {
        let bvh = self.bvh.as_ref()?;
        if !origin.is_finite()
            || !direction.is_finite()
            || direction == Vec3::ZERO
            || t_max.is_nan()
            || t_max <= 0.0
        {
            return None;
        }
        let (o, d) = (Vec3A::from(origin), Vec3A::from(direction));
        Some((bvh, Ray::new(o, d, 0.0, t_max), WatertightRay::new(o, d)))
    }
}

/// The distance to triangle `id`, `f32::INFINITY` where it is missed or
/// the hit point is cut out; hits at or beyond `t_max` are not alpha-tested
/// (the traversal ignores them anyway), so a cut-out hit lets the traversal
/// go on to whatever lies behind it.
#[inline(always)]
fn masked_distance(
    triangles: &[[Vec3A; 3]],
    cutouts: &Cutouts,
    wt: &WatertightRay,
    t_max: f32,
    id: usize,
) -> f32 {
    let Some(tri) = triangles.get(id) else {
        return f32::INFINITY;
    };
    let (t, u, v, w) = wt.solve(tri);
    if t < t_max && cutouts.cuts(id, u, v, w) {
        f32::INFINITY
    } else {
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad(y: f32, half: f32) -> [[Vec3; 3]; 2] {
        let a = Vec3::new(-half, y, -half);
        let b = Vec3::new(half, y, -half);
        let c = Vec3::new(half, y, half);
        let d = Vec3::new(-half, y, half);
        [[a, c, b], [a, d, c]]
    }

    #[test]
    fn closest_hit_and_any_hit_on_planes() {
        let mut tris = quad(1.0, 5.0).to_vec();
        tris.extend(quad(3.0, 5.0));
        let tracer = Tracer::from_triangles(tris);
        let up = Vec3::Y;
        let t = tracer.closest_hit(Vec3::ZERO, up, f32::INFINITY).unwrap();
        assert!((t - 1.0).abs() < 1e-6, "{t}");
        assert!(tracer.closest_hit(Vec3::ZERO, up, 0.99).is_none());
        assert!(tracer.occluded(Vec3::ZERO, up, 1.01));
        assert!(!tracer.occluded(Vec3::ZERO, up, 0.99));
        // From between the planes, down.
        let t = tracer
            .closest_hit(Vec3::new(0.3, 2.0, 0.1), -up, 10.0)
            .unwrap();
        assert!((t - 1.0).abs() < 1e-6);
        // Backwards (t < 0) does not count.
        assert!(tracer
            .closest_hit(Vec3::new(0.0, 4.0, 0.0), up, 10.0)
            .is_none());
        // Bad rays are misses, not panics.
        assert!(!tracer.occluded(Vec3::NAN, up, 1.0));
        assert!(tracer.closest_hit(Vec3::ZERO, Vec3::ZERO, 1.0).is_none());
        assert!(!tracer.occluded(Vec3::ZERO, up, f32::NAN));
    }

    #[test]
    fn empty_and_single_triangle_scenes() {
        let empty = Tracer::from_triangles(Vec::new());
        assert!(!empty.occluded(Vec3::ZERO, Vec3::Y, f32::INFINITY));
        assert_eq!(empty.triangle_count(), 0);
        let one = Tracer::from_triangles([[
            Vec3::new(-1.0, 1.0, -1.0),
            Vec3::new(1.0, 1.0, -1.0),
            Vec3::new(0.0, 1.0, 1.0),
        ]]);
        assert!(one.occluded(Vec3::ZERO, Vec3::Y, 2.0));
        let skipped = Tracer::from_triangles([[Vec3::NAN, Vec3::ZERO, Vec3::X]]);
        assert_eq!(skipped.skipped_triangles(), 1);
    }

    /// Rays aimed exactly at shared edges and vertices of a finely
    /// tessellated plane never slip through it.
    #[test]
    fn watertight_on_shared_edges_and_vertices() {
        let n = 8;
        let mut tris = Vec::new();
        for i in 0..n {
            for j in 0..n {
                let p =
                    |a: i32, b: i32| Vec3::new(a as f32 * 0.25 - 1.0, 0.0, b as f32 * 0.25 - 1.0);
                let (a, b, c, d) = (p(i, j), p(i + 1, j), p(i + 1, j + 1), p(i, j + 1));
                tris.push([a, c, b]);
                tris.push([a, d, c]);
            }
        }
        let tracer = Tracer::from_triangles(tris);
        let origin = Vec3::new(0.123, 2.0, -0.377);
        let mut leaks = 0;
        for i in 1..n {
            for j in 1..n {
                let vertex = Vec3::new(i as f32 * 0.25 - 1.0, 0.0, j as f32 * 0.25 - 1.0);
                let edge_mid = vertex + Vec3::new(0.125, 0.0, 0.0);
                let diagonal_mid = vertex + Vec3::new(0.125, 0.0, 0.125);
                for target in [vertex, edge_mid, diagonal_mid] {
                    if !tracer.occluded(origin, (target - origin).normalize(), 10.0) {
                        leaks += 1;
                    }
                }
            }
        }
        assert_eq!(leaks, 0);
    }

    #[test]
    fn surface_segments() {
        let tracer = Tracer::from_triangles(quad(0.0, 5.0).to_vec());
        assert!(tracer.epsilon() > 0.0);
        // A segment that starts on the plane does not hit it.
        let p = Vec3::new(0.5, 0.0, 0.5);
        assert!(!tracer.segment_occluded_from_surface(p, Vec3::Y, Vec3::new(0.0, 3.0, 0.0)));
        // One that goes through it does.
        assert!(tracer.segment_occluded_from_surface(p, Vec3::Y, Vec3::new(0.0, -3.0, 0.0)));
        // A target on the plane itself is reached.
        assert!(!tracer.segment_occluded_from_surface(
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::NEG_Y,
            Vec3::new(0.0, 0.0, 0.0)
        ));
    }
}
