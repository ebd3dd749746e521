//! Procedural unit shapes. Nodes scale and place them, so one copy of each
//! serves a whole scene. Faces wind counter-clockwise seen from outside, with
//! outward normals; flat faces get their own vertices so edges stay sharp.

use glam::{Vec2, Vec3};
use std::f32::consts::{PI, TAU};

/// An indexed triangle mesh with per-vertex normals and, for textured
/// shapes, texture coordinates.
#[derive(Debug, Clone, Default)]
pub struct Shape {
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    /// One per position (glTF convention: v grows downwards), or empty for
    /// an untextured shape.
    pub uvs: Vec<Vec2>,
    pub indices: Vec<u32>,
}

/// A tiny deterministic generator (a 32-bit LCG) so generated content
/// varies without a dependency.
pub struct Lcg(pub u32);

impl Lcg {
    /// The next number in 0..1.
    pub fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        (self.0 >> 8) as f32 / (1u32 << 24) as f32
    }

    /// The next number in `lo..hi`.
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.next()
    }
}

impl Shape {
    /// Adds a flat quad `a b c d` (in order around its edge) facing `normal`;
    /// the winding is chosen to agree with `normal`.
    fn quad(&mut self, corners: [Vec3; 4], normal: Vec3) {
        let base = self.positions.len() as u32;
        self.positions.extend(corners);
        self.normals.extend([normal; 4]);
        let [a, b, c, _] = corners;
        let (i1, i3) = if (b - a).cross(c - a).dot(normal) >= 0.0 {
            (1, 3)
        } else {
            (3, 1)
        };
        self.indices
            .extend([base, base + i1, base + 2, base, base + 2, base + i3]);
    }
}

/// Unit square in the XZ plane, centred on the origin, facing +Y.
pub fn plane() -> Shape {
    let mut s = Shape::default();
    s.quad(
        [
            Vec3::new(-0.5, 0.0, -0.5),
            Vec3::new(-0.5, 0.0, 0.5),
            Vec3::new(0.5, 0.0, 0.5),
            Vec3::new(0.5, 0.0, -0.5),
        ],
        Vec3::Y,
    );
    s
}

/// Unit cube standing on the origin: x and z in -0.5..0.5, y in 0..1, so a
/// node's translation is the centre of its footprint and its scale the size.
pub fn cuboid() -> Shape {
    let mut s = Shape::default();
    let c = |x: f32, y: f32, z: f32| Vec3::new(x - 0.5, y, z - 0.5);
    let faces = [
        (
            Vec3::X,
            [c(1., 0., 0.), c(1., 1., 0.), c(1., 1., 1.), c(1., 0., 1.)],
        ),
        (
            Vec3::NEG_X,
            [c(0., 0., 0.), c(0., 0., 1.), c(0., 1., 1.), c(0., 1., 0.)],
        ),
        (
            Vec3::Y,
            [c(0., 1., 0.), c(0., 1., 1.), c(1., 1., 1.), c(1., 1., 0.)],
        ),
        (
            Vec3::NEG_Y,
            [c(0., 0., 0.), c(1., 0., 0.), c(1., 0., 1.), c(0., 0., 1.)],
        ),
        (
            Vec3::Z,
            [c(0., 0., 1.), c(1., 0., 1.), c(1., 1., 1.), c(0., 1., 1.)],
        ),
        (
            Vec3::NEG_Z,
            [c(0., 0., 0.), c(0., 1., 0.), c(1., 1., 0.), c(1., 0., 0.)],
        ),
    ];
    for (normal, corners) in faces {
        s.quad(corners, normal);
    }
    s
}

/// Sphere of radius 1 centred on the origin, `segments` around and `rings` from pole to pole.
pub fn uv_sphere(segments: u32, rings: u32) -> Shape {
    let mut s = Shape::default();
    for r in 0..=rings {
        let theta = PI * r as f32 / rings as f32;
        for k in 0..=segments {
            let phi = TAU * k as f32 / segments as f32;
            let n = Vec3::new(
                theta.sin() * phi.cos(),
                theta.cos(),
                theta.sin() * phi.sin(),
            );
            s.positions.push(n);
            s.normals.push(n);
        }
    }
    let row = segments + 1;
    for r in 0..rings {
        for k in 0..segments {
            let a = r * row + k;
            let b = a + row;
            // Pole rows would give zero-area triangles; leave them out.
            if r != 0 {
                s.indices.extend([a, a + 1, b]);
            }
            if r != rings - 1 {
                s.indices.extend([a + 1, b + 1, b]);
            }
        }
    }
    s
}

/// Cylinder of radius 1 standing on the origin, y in 0..1, with flat caps.
pub fn cylinder(segments: u32) -> Shape {
    let mut s = Shape::default();
    let ring = |k: u32| {
        let phi = TAU * k as f32 / segments as f32;
        Vec3::new(phi.cos(), 0.0, phi.sin())
    };
    for k in 0..=segments {
        let d = ring(k);
        s.positions.extend([d, d + Vec3::Y]);
        s.normals.extend([d, d]);
    }
    for k in 0..segments {
        let a = 2 * k;
        s.indices.extend([a, a + 1, a + 2, a + 2, a + 1, a + 3]);
    }
    for (y, normal) in [(0.0, Vec3::NEG_Y), (1.0, Vec3::Y)] {
        let centre = s.positions.len() as u32;
        s.positions.push(Vec3::new(0.0, y, 0.0));
        s.normals.push(normal);
        for k in 0..segments {
            s.positions.push(ring(k) + Vec3::new(0.0, y, 0.0));
            s.normals.push(normal);
        }
        for k in 0..segments {
            let a = centre + 1 + k;
            let b = centre + 1 + (k + 1) % segments;
            if normal.y > 0.0 {
                s.indices.extend([centre, b, a]);
            } else {
                s.indices.extend([centre, a, b]);
            }
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every triangle's geometric normal must agree with its vertices' normals.
    fn check_outward(shape: &Shape) {
        assert_eq!(shape.indices.len() % 3, 0);
        for t in shape.indices.chunks_exact(3) {
            let [a, b, c] = [t[0], t[1], t[2]].map(|i| shape.positions[i as usize]);
            let face = (b - a).cross(c - a);
            assert!(face.length() > 1e-6, "degenerate triangle {t:?}");
            for &i in t {
                assert!(
                    face.dot(shape.normals[i as usize]) > 0.0,
                    "triangle {t:?} winds inward"
                );
            }
        }
    }

    #[test]
    fn shapes_wind_outward() {
        check_outward(&plane());
        check_outward(&cuboid());
        check_outward(&uv_sphere(16, 8));
        check_outward(&cylinder(12));
    }
}
