//! Vegetation for `foliage` and `forest`: a leaf texture drawn procedurally,
//! trees and shrubs made of tapered tubes and alpha-tested leaf cards, and
//! a rolling terrain.
//!
//! A tree is two shapes in its own space (trunk on the origin, +Y up): the
//! bark (trunk and branches, untextured) and the crown (square cards, each
//! showing the whole leaf texture, so the texture's alpha cuts the leaves
//! out of the card). Everything is drawn from a fixed seed, so the shapes,
//! and the files, are the same on every run.

use glam::{Quat, Vec2, Vec3};
use std::f32::consts::{PI, TAU};

use crate::shapes::{Lcg, Shape};

/// Side of the leaf texture, texels.
pub const LEAF_TEXTURE_SIZE: u32 = 128;

/// Supersamples per texel side when the leaf texture's coverage is measured.
const SUPERSAMPLES: u32 = 4;

/// One leaf in texture space (0..1 both ways, v down): from `base` along
/// `angle` (radians from straight up, towards +u) for `length`, `width` wide
/// at its widest.
struct Leaf {
    base: Vec2,
    angle: f32,
    length: f32,
    width: f32,
}

impl Leaf {
    /// Whether texture point `p` lies inside the leaf: a pointed oval whose
    /// half-width along the axis is `width / 2 · sin(π s)^0.7` at fraction
    /// `s` of its length.
    fn contains(&self, p: Vec2) -> bool {
        // Up in texture space is -v.
        let axis = Vec2::new(self.angle.sin(), -self.angle.cos());
        let across = Vec2::new(-axis.y, axis.x);
        let d = p - self.base;
        let s = d.dot(axis) / self.length;
        if !(0.0..=1.0).contains(&s) {
            return false;
        }
        let half = 0.5 * self.width * (PI * s).sin().powf(0.7);
        d.dot(across).abs() <= half
    }
}

/// The leaves of the texture: a twig up the middle with three pairs of
/// leaves and one at the tip.
fn twig() -> Vec<Leaf> {
    let mut leaves = Vec::new();
    for (i, (v, length)) in [(0.78, 0.34), (0.58, 0.38), (0.38, 0.32)]
        .iter()
        .enumerate()
    {
        for side in [-1.0f32, 1.0] {
            leaves.push(Leaf {
                base: Vec2::new(0.5 + side * 0.02, *v),
                angle: side * (1.0 - 0.12 * i as f32),
                length: *length,
                width: 0.16,
            });
        }
    }
    leaves.push(Leaf {
        base: Vec2::new(0.5, 0.3),
        angle: 0.0,
        length: 0.28,
        width: 0.15,
    });
    leaves
}

/// Whether texture point `p` is on the twig's stem (a thin line up the middle).
fn on_stem(p: Vec2) -> bool {
    (p.x - 0.5).abs() <= 0.008 && (0.3..=0.97).contains(&p.y)
}

/// The leaf texture's pixels, `LEAF_TEXTURE_SIZE`² RGBA8 (sRGB colour,
/// linear alpha), top row first: green leaves, a brown stem, alpha = the
/// fraction of the texel the twig covers. Transparent texels carry the
/// leaf colour too, so bilinear filtering blends no dark fringe in.
pub fn leaf_pixels() -> Vec<u8> {
    let leaves = twig();
    let n = LEAF_TEXTURE_SIZE;
    let mut rgba = Vec::with_capacity((n * n * 4) as usize);
    for y in 0..n {
        for x in 0..n {
            let (mut leaf, mut stem) = (0u32, 0u32);
            for sy in 0..SUPERSAMPLES {
                for sx in 0..SUPERSAMPLES {
                    let p = Vec2::new(
                        (x as f32 + (sx as f32 + 0.5) / SUPERSAMPLES as f32) / n as f32,
                        (y as f32 + (sy as f32 + 0.5) / SUPERSAMPLES as f32) / n as f32,
                    );
                    if on_stem(p) {
                        stem += 1;
                    } else if leaves.iter().any(|l| l.contains(p)) {
                        leaf += 1;
                    }
                }
            }
            let total = SUPERSAMPLES * SUPERSAMPLES;
            let alpha = ((leaf + stem) * 255 + total / 2) / total;
            // A lighter middle vein along each leaf would need more
            // geometry than it is worth; vary the green by row instead.
            let shade = (y * 24 / n) as u8;
            let colour = if stem > leaf {
                [96, 70, 40]
            } else {
                [70 + shade, 130 + shade, 48]
            };
            rgba.extend(colour);
            rgba.push(alpha as u8);
        }
    }
    rgba
}

/// The leaf texture as PNG bytes.
pub fn leaf_png() -> anyhow::Result<Vec<u8>> {
    let pixels = image::RgbaImage::from_raw(LEAF_TEXTURE_SIZE, LEAF_TEXTURE_SIZE, leaf_pixels())
        .ok_or_else(|| anyhow::anyhow!("leaf texture has the wrong size"))?;
    let mut png = Vec::new();
    pixels.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)?;
    Ok(png)
}

/// The proportions of one kind of tree (all lengths in meters).
pub struct TreeKind {
    /// Seed of its random choices.
    pub seed: u32,
    /// Height of the trunk's top (it starts 0.3 m below ground).
    pub trunk_height: f32,
    /// Trunk radius at the ground (it tapers to 40 % at the top).
    pub trunk_radius: f32,
    /// Sides of the trunk and branches.
    pub sides: u32,
    /// Branches leaving the trunk into the crown.
    pub branches: u32,
    /// Centre of the crown's ellipsoid.
    pub crown_centre: Vec3,
    /// Semi-axes of the crown's ellipsoid.
    pub crown_radii: Vec3,
    /// Leaf cards in the crown.
    pub cards: u32,
    /// Side of a leaf card (±20 % per card).
    pub card_size: f32,
}

/// A broad tree, about 6 m tall.
pub const BROADLEAF: TreeKind = TreeKind {
    seed: 0x7EE5_0001,
    trunk_height: 3.6,
    trunk_radius: 0.16,
    sides: 12,
    branches: 6,
    crown_centre: Vec3::new(0.0, 4.2, 0.0),
    crown_radii: Vec3::new(2.0, 1.6, 2.0),
    cards: 1100,
    card_size: 0.55,
};

/// A tall, narrow tree, about 8 m tall.
pub const TALL: TreeKind = TreeKind {
    seed: 0x7EE5_0002,
    trunk_height: 5.5,
    trunk_radius: 0.13,
    sides: 10,
    branches: 8,
    crown_centre: Vec3::new(0.0, 5.4, 0.0),
    crown_radii: Vec3::new(1.3, 2.6, 1.3),
    cards: 1250,
    card_size: 0.5,
};

/// A bush: a short stem and a low, wide crown.
pub const SHRUB: TreeKind = TreeKind {
    seed: 0x7EE5_0003,
    trunk_height: 0.5,
    trunk_radius: 0.05,
    sides: 6,
    branches: 3,
    crown_centre: Vec3::new(0.0, 0.7, 0.0),
    crown_radii: Vec3::new(0.8, 0.55, 0.8),
    cards: 140,
    card_size: 0.32,
};

/// A small tree for `foliage`, sparse enough that its shadow is mostly leaf outlines.
pub const SAPLING: TreeKind = TreeKind {
    seed: 0x7EE5_0004,
    trunk_height: 2.2,
    trunk_radius: 0.09,
    sides: 10,
    branches: 4,
    crown_centre: Vec3::new(0.0, 2.7, 0.0),
    crown_radii: Vec3::new(1.2, 0.9, 1.2),
    cards: 90,
    card_size: 0.5,
};

/// Adds a tube from `from` (radius `r0`) to `to` (radius `r1`) with `sides`
/// sides, smooth normals and a flat cap at `to`.
fn tube(s: &mut Shape, from: Vec3, to: Vec3, r0: f32, r1: f32, sides: u32) {
    let axis = (to - from).normalize();
    let helper = if axis.y.abs() < 0.9 { Vec3::Y } else { Vec3::X };
    let u = axis.cross(helper).normalize();
    let w = axis.cross(u);
    // The side's normal leans along the axis as much as the tube narrows.
    let lean = (r0 - r1) / (to - from).length();
    let base = s.positions.len() as u32;
    for k in 0..=sides {
        let phi = TAU * k as f32 / sides as f32;
        let radial = u * phi.cos() + w * phi.sin();
        let normal = (radial + axis * lean).normalize();
        s.positions.extend([from + radial * r0, to + radial * r1]);
        s.normals.extend([normal, normal]);
    }
    for k in 0..sides {
        // from_k, to_k, from_k+1, to_k+1: (u, w, axis) is right-handed, so
        // from_k, from_k+1, to_k winds counter-clockwise seen from outside.
        let a = base + 2 * k;
        s.indices.extend([a, a + 2, a + 1, a + 2, a + 3, a + 1]);
    }
    let centre = s.positions.len() as u32;
    s.positions.push(to);
    s.normals.push(axis);
    for k in 0..sides {
        let phi = TAU * k as f32 / sides as f32;
        s.positions.push(to + (u * phi.cos() + w * phi.sin()) * r1);
        s.normals.push(axis);
    }
    // Around the axis counter-clockwise: the cap faces along it.
    for k in 0..sides {
        s.indices
            .extend([centre, centre + 1 + k, centre + 1 + (k + 1) % sides]);
    }
}

/// A uniformly distributed point in the unit ball.
fn in_ball(rng: &mut Lcg) -> Vec3 {
    loop {
        let p = Vec3::new(
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
        );
        if p.length_squared() <= 1.0 {
            return p;
        }
    }
}

/// The bark of a tree: the trunk and its branches.
pub fn bark(kind: &TreeKind) -> Shape {
    let mut s = Shape::default();
    let mut rng = Lcg(kind.seed);
    let top = Vec3::Y * kind.trunk_height;
    tube(
        &mut s,
        Vec3::new(0.0, -0.3, 0.0),
        top,
        kind.trunk_radius,
        kind.trunk_radius * 0.4,
        kind.sides,
    );
    for i in 0..kind.branches {
        let height = kind.trunk_height * rng.range(0.55, 0.95);
        let yaw = TAU * (i as f32 + rng.range(0.0, 0.6)) / kind.branches as f32;
        let out = Vec3::new(yaw.cos(), 0.0, yaw.sin());
        let from = Vec3::Y * height;
        let reach = kind.crown_radii.x * rng.range(0.5, 0.8);
        let to =
            kind.crown_centre + out * reach + Vec3::Y * rng.range(-0.2, 0.5) * kind.crown_radii.y;
        let radius = kind.trunk_radius * rng.range(0.3, 0.45);
        tube(
            &mut s,
            from,
            to,
            radius,
            radius * 0.3,
            (kind.sides / 2).max(4),
        );
    }
    s
}

/// The crown of a tree: leaf cards at random places in its ellipsoid, facing
/// mostly up and outwards, each with its stem pointing away from the centre.
pub fn crown(kind: &TreeKind) -> Shape {
    let mut s = Shape::default();
    // Its own stream, so changing the bark does not move the leaves.
    let mut rng = Lcg(kind.seed ^ 0xC0FF_EE00);
    for _ in 0..kind.cards {
        // Cards crowd towards the crown's surface, where the light is.
        let p = in_ball(&mut rng);
        let p = p.normalize_or(Vec3::Y) * p.length().sqrt();
        let centre = kind.crown_centre + p * kind.crown_radii;
        let outward = (centre - kind.crown_centre).normalize_or(Vec3::Y);
        let normal = (in_ball(&mut rng) + outward * 0.5 + Vec3::Y * 0.6).normalize_or(Vec3::Y);
        // The stem's direction: outwards, in the card's plane, turned a little.
        let along = outward - normal * outward.dot(normal);
        let along = along
            .try_normalize()
            .unwrap_or_else(|| normal.any_orthonormal_vector());
        let twist = Quat::from_axis_angle(normal, rng.range(-0.6, 0.6));
        let up = twist * along;
        let right = up.cross(normal);
        let half = 0.5 * kind.card_size * rng.range(0.8, 1.2);
        let base = s.positions.len() as u32;
        // Top-left, top-right, bottom-right, bottom-left, as the texture
        // (v down) shows them; the stem enters at the bottom.
        for (x, y) in [(-1.0, 1.0), (1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)] {
            s.positions.push(centre + (right * x + up * y) * half);
            s.normals.push(normal);
            s.uvs.push(Vec2::new((x + 1.0) * 0.5, (1.0 - y) * 0.5));
        }
        // right × up = normal, so top-left, bottom-left, bottom-right winds
        // counter-clockwise seen from the normal's side.
        s.indices
            .extend([base, base + 3, base + 2, base, base + 2, base + 1]);
    }
    s
}

/// The height of the forest's terrain at (x, z): gentle hills of a meter or two.
pub fn terrain_height(x: f32, z: f32) -> f32 {
    1.2 * (0.045 * x).sin() * (0.038 * z + 0.6).cos()
        + 0.5 * (0.11 * x + 0.7).sin() * (0.09 * z).sin()
}

/// A square terrain `size` meters across centred on the origin, `cells`
/// quads a side, following [`terrain_height`].
pub fn terrain(size: f32, cells: u32) -> Shape {
    let mut s = Shape::default();
    let step = size / cells as f32;
    let at = |i: u32, j: u32| {
        let (x, z) = (i as f32 * step - size * 0.5, j as f32 * step - size * 0.5);
        Vec3::new(x, terrain_height(x, z), z)
    };
    for j in 0..=cells {
        for i in 0..=cells {
            let p = at(i, j);
            let e = 0.05;
            let dx = terrain_height(p.x + e, p.z) - terrain_height(p.x - e, p.z);
            let dz = terrain_height(p.x, p.z + e) - terrain_height(p.x, p.z - e);
            s.positions.push(p);
            s.normals.push(Vec3::new(-dx, 2.0 * e, -dz).normalize());
        }
    }
    let row = cells + 1;
    for j in 0..cells {
        for i in 0..cells {
            let a = j * row + i;
            // (a, a + row, a + 1) winds counter-clockwise seen from above (+Y).
            s.indices
                .extend([a, a + row, a + 1, a + 1, a + row, a + row + 1]);
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_outward(shape: &Shape) {
        for t in shape.indices.chunks_exact(3) {
            let [a, b, c] = [t[0], t[1], t[2]].map(|i| shape.positions[i as usize]);
            let face = (b - a).cross(c - a);
            assert!(face.length() > 1e-9, "degenerate triangle {t:?}");
            let n = shape.normals[t[0] as usize];
            assert!(face.dot(n) > 0.0, "triangle {t:?} winds against its normal");
        }
    }

    #[test]
    fn trees_wind_with_their_normals() {
        for kind in [&BROADLEAF, &TALL, &SHRUB, &SAPLING] {
            check_outward(&bark(kind));
            let crown = crown(kind);
            check_outward(&crown);
            assert_eq!(crown.uvs.len(), crown.positions.len());
            assert_eq!(crown.indices.len() as u32, kind.cards * 6);
        }
        check_outward(&terrain(40.0, 8));
    }

    #[test]
    fn leaf_texture_has_leaves_and_holes() {
        let pixels = leaf_pixels();
        let n = (LEAF_TEXTURE_SIZE * LEAF_TEXTURE_SIZE) as usize;
        assert_eq!(pixels.len(), n * 4);
        let alpha: Vec<u8> = pixels.chunks_exact(4).map(|p| p[3]).collect();
        let opaque = alpha.iter().filter(|&&a| a == 255).count();
        let clear = alpha.iter().filter(|&&a| a == 0).count();
        // Between a quarter and three quarters of the card is leaf.
        assert!(
            opaque > n / 4 && opaque < n * 3 / 4,
            "{opaque} of {n} opaque"
        );
        assert!(clear > n / 4, "{clear} of {n} clear");
        // The corners are clear, the middle of the twig is not.
        assert_eq!(alpha[0], 0);
        let middle = (LEAF_TEXTURE_SIZE / 2 * LEAF_TEXTURE_SIZE + LEAF_TEXTURE_SIZE / 2) as usize;
        assert_eq!(alpha[middle], 255);
    }
}
