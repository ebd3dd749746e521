//! Dense, smooth meshes with the triangle counts and irregular surfaces of
//! scanned or modelled objects (for `gallery`, the mesh-heavy scene of
//! issue 17): lumpy spheres, a torus knot and a fluted column. Unlike the
//! unit shapes they are not placed many times: each is one real mesh.

use crate::shapes::{uv_sphere, Lcg, Shape};
use glam::Vec3;
use std::f32::consts::TAU;

/// A smooth lumpy displacement: a few sine waves along random directions,
/// `amplitude` at most. It depends on the position only, so vertices that a
/// UV seam duplicates move alike.
struct Lumps {
    waves: Vec<(Vec3, f32)>,
    amplitude: f32,
}

impl Lumps {
    fn new(seed: u32, waves: usize, frequency: f32, amplitude: f32) -> Lumps {
        let mut rng = Lcg(seed);
        let waves = (0..waves)
            .map(|k| {
                let dir = Vec3::new(
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                )
                .normalize_or(Vec3::Y);
                // Higher waves are finer and weaker, as surfaces in nature.
                let scale = frequency * (1.0 + k as f32 * 0.7);
                (dir * scale, rng.range(0.0, TAU))
            })
            .collect();
        Lumps { waves, amplitude }
    }

    fn at(&self, p: Vec3) -> f32 {
        let sum: f32 = self
            .waves
            .iter()
            .enumerate()
            .map(|(k, &(dir, phase))| (p.dot(dir) + phase).sin() / (1.0 + k as f32))
            .sum();
        let norm: f32 = (0..self.waves.len()).map(|k| 1.0 / (1.0 + k as f32)).sum();
        self.amplitude * sum / norm
    }
}

/// Smooth per-vertex normals from the triangles (area-weighted), shared by
/// vertices at the same position so UV seams do not show.
fn smooth_normals(s: &mut Shape) {
    let key = |p: Vec3| (p * 1e5).round().as_ivec3().to_array();
    let mut sums = std::collections::BTreeMap::<[i32; 3], Vec3>::new();
    for t in s.indices.chunks_exact(3) {
        let [a, b, c] = [t[0], t[1], t[2]].map(|i| s.positions[i as usize]);
        let face = (b - a).cross(c - a);
        for p in [a, b, c] {
            *sums.entry(key(p)).or_default() += face;
        }
    }
    s.normals = s
        .positions
        .iter()
        .map(|&p| sums[&key(p)].normalize_or(Vec3::Y))
        .collect();
}

/// A unit sphere (`segments` around, `rings` pole to pole) pushed in and
/// out along its normals by lumps of up to `amplitude`: a boulder or a
/// scanned bust, depending on the frequency.
pub fn lumpy_sphere(segments: u32, rings: u32, seed: u32, frequency: f32, amplitude: f32) -> Shape {
    let mut s = uv_sphere(segments, rings);
    let lumps = Lumps::new(seed, 6, frequency, amplitude);
    for p in &mut s.positions {
        *p *= 1.0 + lumps.at(*p);
    }
    smooth_normals(&mut s);
    s
}

/// A (p, q) torus knot of unit radius, a tube of radius `tube` with
/// `segments` rings along the curve and `sides` vertices around each.
pub fn torus_knot(p: u32, q: u32, segments: u32, sides: u32, tube: f32) -> Shape {
    let curve = |t: f32| {
        let r = 0.6 + 0.3 * (q as f32 * t).cos();
        Vec3::new(
            r * (p as f32 * t).cos(),
            0.3 * (q as f32 * t).sin(),
            r * (p as f32 * t).sin(),
        )
    };
    let mut s = Shape::default();
    for i in 0..segments {
        let t = TAU * i as f32 / segments as f32;
        let centre = curve(t);
        let tangent = (curve(t + 1e-3) - curve(t - 1e-3)).normalize();
        // A frame around the tangent from the direction toward the curve's
        // second derivative (never parallel to it on a torus knot).
        let bend = curve(t + 1e-2) + curve(t - 1e-2) - 2.0 * centre;
        let side = tangent.cross(bend).normalize();
        let up = side.cross(tangent);
        for k in 0..sides {
            let a = TAU * k as f32 / sides as f32;
            let n = side * a.cos() + up * a.sin();
            s.positions.push(centre + n * tube);
            s.normals.push(n);
        }
    }
    for i in 0..segments {
        let next = (i + 1) % segments;
        for k in 0..sides {
            let k1 = (k + 1) % sides;
            let (a, b) = (i * sides + k, i * sides + k1);
            let (c, d) = (next * sides + k, next * sides + k1);
            s.indices.extend([a, c, b, b, c, d]);
        }
    }
    orient_outward(&mut s);
    s
}

/// A column of radius 1 and height 1 standing on the origin, its shaft cut
/// into `flutes` rounded grooves (`segments` around, `rows` up), with flat caps.
pub fn fluted_column(flutes: u32, segments: u32, rows: u32) -> Shape {
    let radius = |phi: f32| 1.0 - 0.06 * (0.5 + 0.5 * (flutes as f32 * phi).cos()).powi(2);
    let mut s = Shape::default();
    let row = segments + 1;
    for r in 0..=rows {
        let y = r as f32 / rows as f32;
        // The shaft narrows toward the top (entasis).
        let taper = 1.0 - 0.12 * y * y;
        for k in 0..=segments {
            let phi = TAU * k as f32 / segments as f32;
            let d = Vec3::new(phi.cos(), 0.0, phi.sin());
            s.positions.push(d * radius(phi) * taper + Vec3::Y * y);
            s.normals.push(d);
        }
    }
    for r in 0..rows {
        for k in 0..segments {
            let a = r * row + k;
            s.indices
                .extend([a, a + row, a + 1, a + 1, a + row, a + row + 1]);
        }
    }
    for y in [0.0f32, 1.0] {
        let taper = 1.0 - 0.12 * y * y;
        let centre = s.positions.len() as u32;
        s.positions.push(Vec3::new(0.0, y, 0.0));
        for k in 0..segments {
            let phi = TAU * k as f32 / segments as f32;
            s.positions
                .push(Vec3::new(phi.cos(), 0.0, phi.sin()) * radius(phi) * taper + Vec3::Y * y);
        }
        for k in 0..segments {
            let (a, b) = (centre + 1 + k, centre + 1 + (k + 1) % segments);
            s.indices.extend([centre, a, b]);
        }
    }
    smooth_normals_of_shaft(&mut s, (rows + 1) * row);
    orient_outward(&mut s);
    s
}

/// The shaft's vertices (the first `shaft` ones) get smooth normals; the caps keep flat ones.
fn smooth_normals_of_shaft(s: &mut Shape, shaft: u32) {
    let mut shaft_only = Shape {
        positions: s.positions[..shaft as usize].to_vec(),
        indices: s
            .indices
            .chunks_exact(3)
            .filter(|t| t.iter().all(|&i| i < shaft))
            .flatten()
            .copied()
            .collect(),
        ..Shape::default()
    };
    // Shaft normals point away from the axis, whatever the winding.
    orient_outward(&mut shaft_only);
    smooth_normals(&mut shaft_only);
    s.normals = shaft_only.normals;
    let caps = s.positions.len() - shaft as usize;
    let bottom = caps / 2;
    s.normals
        .extend((0..caps).map(|i| if i < bottom { Vec3::NEG_Y } else { Vec3::Y }));
}

/// Turns every triangle to wind counter-clockwise about the direction away
/// from the shape's nearest axis point (closed, star-shaped about the y axis
/// or the centre line: true of these sculpts), so faces point outward.
fn orient_outward(s: &mut Shape) {
    let centre = s.positions.iter().copied().sum::<Vec3>() / s.positions.len().max(1) as f32;
    for t in s.indices.chunks_exact_mut(3) {
        let [a, b, c] = [t[0], t[1], t[2]].map(|i| s.positions[i as usize]);
        let face = (b - a).cross(c - a);
        let mid = (a + b + c) / 3.0;
        let outward = if s.normals.is_empty() {
            // Shaft: away from the y axis.
            Vec3::new(mid.x - centre.x, 0.0, mid.z - centre.z)
        } else {
            s.normals[t[0] as usize]
        };
        if face.dot(outward) < 0.0 {
            t.swap(1, 2);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn triangles(s: &Shape) -> usize {
        s.indices.len() / 3
    }

    fn winds_with_normals(s: &Shape) -> f32 {
        let bad = s
            .indices
            .chunks_exact(3)
            .filter(|t| {
                let [a, b, c] = [t[0], t[1], t[2]].map(|i| s.positions[i as usize]);
                let face = (b - a).cross(c - a);
                t.iter().any(|&i| face.dot(s.normals[i as usize]) <= 0.0)
            })
            .count();
        bad as f32 / triangles(s) as f32
    }

    #[test]
    fn sculpts_face_outward_with_their_normals() {
        for (name, s) in [
            ("lumpy sphere", lumpy_sphere(64, 32, 7, 2.0, 0.15)),
            ("torus knot", torus_knot(2, 3, 128, 12, 0.1)),
            ("column", fluted_column(16, 64, 8)),
        ] {
            assert!(
                s.normals.iter().all(|n| (n.length() - 1.0).abs() < 1e-3),
                "{name}"
            );
            // Smoothed normals may lean past a sliver's face at a sharp
            // ridge; almost every triangle must agree.
            let bad = winds_with_normals(&s);
            assert!(
                bad < 0.002,
                "{name}: {bad} of triangles wind against their normals"
            );
        }
    }

    #[test]
    fn a_lumpy_sphere_stays_near_the_unit_sphere() {
        let s = lumpy_sphere(32, 16, 3, 3.0, 0.2);
        for p in &s.positions {
            assert!((0.79..=1.21).contains(&p.length()), "{p}");
        }
    }
}
