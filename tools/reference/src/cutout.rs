//! Alpha-tested (masked) triangles: where a ray passes through them.
//!
//! A material with [`AlphaMode::Mask`] is solid where its alpha is at least
//! the cutoff and absent elsewhere. The alpha at a point is the base colour
//! factor's alpha × the interpolated `COLOR_0` alpha × the base colour
//! texture's alpha at the interpolated texture coordinate, the product the
//! G-buffer forms.
//!
//! The texture is sampled the way the renderer's material sampler does
//! (`sampler.linear-repeat` in `renderer.rs`): bilinear, REPEAT wrap in both
//! directions, texel centres at `(i + 0.5) / width`, one level (no mipmaps).
//! The alpha channel of an `_SRGB` format is linear, so the texture's alpha
//! bytes are used as they are, divided by 255. Vertex colour alphas are
//! clamped to 0..=1, as the renderer stores them in 8-bit unsigned normalized form.
//!
//! Only triangles that *can* be cut out are tested per hit: a masked
//! triangle whose smallest possible alpha (the least corner alpha × the
//! texture's least texel alpha) reaches the cutoff is solid everywhere and
//! takes the opaque path, as do all triangles of opaque materials.

use std::sync::Arc;

use glam::{Vec2, Vec3};
use penumbra_passes::scene::{AlphaMode, Material, Mesh, Texture};
use sha2::{Digest, Sha256};

/// The alpha channel of a base colour texture.
#[derive(Debug)]
pub(crate) struct AlphaTexture {
    width: u32,
    height: u32,
    /// Row-major alpha bytes, top row first (the texture's `rgba8[4i + 3]`).
    alpha: Vec<u8>,
    /// The smallest alpha byte, as 0..=1.
    min: f32,
}

impl AlphaTexture {
    /// The alpha channel of `texture`; `None` when it is empty or its pixel
    /// data is shorter than its size says (the renderer cannot upload such
    /// a texture either, so it is treated as absent).
    pub(crate) fn new(texture: &Texture) -> Option<AlphaTexture> {
        let texels = (texture.width as usize).checked_mul(texture.height as usize)?;
        if texels == 0 || texture.rgba8.len() < texels.checked_mul(4)? {
            return None;
        }
        let alpha: Vec<u8> = texture.rgba8[..texels * 4]
            .chunks_exact(4)
            .map(|p| p[3])
            .collect();
        let min = f32::from(alpha.iter().copied().min().unwrap_or(255)) / 255.0;
        Some(AlphaTexture {
            width: texture.width,
            height: texture.height,
            alpha,
            min,
        })
    }

    fn texel(&self, x: i64, y: i64) -> f32 {
        let x = x.rem_euclid(i64::from(self.width)) as usize;
        let y = y.rem_euclid(i64::from(self.height)) as usize;
        let byte = self
            .alpha
            .get(y * self.width as usize + x)
            .copied()
            .unwrap_or(255);
        f32::from(byte) / 255.0
    }

    /// Bilinear, REPEAT-wrapped alpha at texture coordinate `uv` (glTF
    /// convention: (0, 0) is the top-left corner of the top-left texel).
    /// A coordinate whose texel position is not finite (undefined on a GPU)
    /// reads as opaque.
    pub(crate) fn sample(&self, uv: Vec2) -> f32 {
        let x = uv.x * self.width as f32 - 0.5;
        let y = uv.y * self.height as f32 - 0.5;
        if !(x.is_finite() && y.is_finite()) {
            return 1.0;
        }
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        // Saturating casts: a coordinate beyond i64 reads some texel, never panics.
        let (i, j) = (x0 as i64, y0 as i64);
        let top = self.texel(i, j) * (1.0 - fx) + self.texel(i.wrapping_add(1), j) * fx;
        let bottom = self.texel(i, j.wrapping_add(1)) * (1.0 - fx)
            + self.texel(i.wrapping_add(1), j.wrapping_add(1)) * fx;
        top * (1.0 - fy) + bottom * fy
    }
}

/// What decides whether a point of one masked triangle is solid.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Cutout {
    /// Factor alpha × vertex colour alpha at each corner.
    alpha: [f32; 3],
    /// Texture coordinates at each corner (zero without a texture).
    uv: [Vec2; 3],
    /// Index into [`Cutouts::textures`], `u32::MAX` for none.
    texture: u32,
    /// Alpha below which the point is cut out.
    cutoff: f32,
}

/// The masked triangles of a scene, indexed by the tracer's triangle order.
#[derive(Debug, Default)]
pub(crate) struct Cutouts {
    /// Per triangle: index into `cutouts`, `u32::MAX` for a solid triangle.
    per_triangle: Vec<u32>,
    cutouts: Vec<Cutout>,
    textures: Vec<AlphaTexture>,
}

impl Cutouts {
    /// Number of triangles tested per hit.
    pub(crate) fn len(&self) -> usize {
        self.cutouts.len()
    }

    /// Whether the point with barycentric weights `(u, v, w)` (unnormalised,
    /// of corners 0, 1 and 2, all of one sign) of triangle `id` is cut out.
    #[inline]
    pub(crate) fn cuts(&self, id: usize, u: f32, v: f32, w: f32) -> bool {
        let Some(cutout) = self
            .per_triangle
            .get(id)
            .and_then(|&k| self.cutouts.get(k as usize))
        else {
            return false;
        };
        let det = u + v + w;
        let b = Vec3::new(u, v, w) / det;
        let alpha = b.dot(Vec3::from_array(cutout.alpha));
        if alpha < cutout.cutoff {
            // The texture's alpha is at most 1: no need to sample it.
            return true;
        }
        match self.textures.get(cutout.texture as usize) {
            None => false,
            Some(texture) => {
                let uv = cutout.uv[0] * b.x + cutout.uv[1] * b.y + cutout.uv[2] * b.z;
                alpha * texture.sample(uv) < cutout.cutoff
            }
        }
    }
}

/// Collects the masked triangles of a scene while the tracer gathers its triangles.
#[derive(Debug, Default)]
pub(crate) struct CutoutBuilder {
    /// The scene's textures seen so far, with their index in `textures`
    /// (`None`: unusable), matched by identity.
    seen: Vec<(Arc<Texture>, Option<u32>)>,
    textures: Vec<AlphaTexture>,
}

/// One mesh's masking: its material's cutoff, factor alpha and texture.
#[derive(Debug, Clone, Copy)]
pub(crate) struct MeshMask<'a> {
    mesh: &'a Mesh,
    cutoff: f32,
    factor: f32,
    /// Index into the builder's textures, when the material has a usable
    /// texture and the mesh texture coordinates.
    texture: Option<u32>,
    /// The texture's least alpha (1 without a texture).
    texture_min: f32,
}

impl CutoutBuilder {
    /// The masking of `mesh` drawn with `material`; `None` when it is opaque.
    pub(crate) fn mesh<'a>(
        &mut self,
        mesh: &'a Mesh,
        material: Option<&Material>,
    ) -> Option<MeshMask<'a>> {
        let material = material?;
        let AlphaMode::Mask { cutoff } = material.alpha else {
            return None;
        };
        // Without texture coordinates the loader draws the mesh untextured.
        let texture = match (&material.base_color_texture, &mesh.uvs) {
            (Some(texture), Some(_)) => self.texture(texture),
            _ => None,
        };
        let texture_min = texture
            .and_then(|t| self.textures.get(t as usize))
            .map_or(1.0, |t| t.min);
        Some(MeshMask {
            mesh,
            cutoff,
            factor: material.base_color.w,
            texture,
            texture_min,
        })
    }

    fn texture(&mut self, texture: &Arc<Texture>) -> Option<u32> {
        if let Some((_, index)) = self.seen.iter().find(|(t, _)| Arc::ptr_eq(t, texture)) {
            return *index;
        }
        let index = AlphaTexture::new(texture).map(|t| {
            self.textures.push(t);
            (self.textures.len() - 1) as u32
        });
        self.seen.push((texture.clone(), index));
        index
    }

    /// The finished table for triangles in the tracer's order, given each
    /// kept triangle's cutout in that order, and a digest of everything
    /// that decides the cut-outs (`None` when no triangle can be cut out).
    pub(crate) fn finish(self, ordered: Vec<Option<Cutout>>) -> (Cutouts, Option<[u8; 32]>) {
        let mut cutouts = Cutouts {
            per_triangle: Vec::new(),
            cutouts: Vec::new(),
            textures: self.textures,
        };
        if ordered.iter().all(Option::is_none) {
            return (Cutouts::default(), None);
        }
        let mut h = Sha256::new();
        h.update(b"cutouts");
        cutouts.per_triangle = ordered
            .iter()
            .enumerate()
            .map(|(id, cutout)| match cutout {
                None => u32::MAX,
                Some(c) => {
                    h.update((id as u64).to_le_bytes());
                    for x in c.alpha.iter().chain(&[c.cutoff]) {
                        h.update(x.to_bits().to_le_bytes());
                    }
                    for uv in &c.uv {
                        h.update(uv.x.to_bits().to_le_bytes());
                        h.update(uv.y.to_bits().to_le_bytes());
                    }
                    h.update(c.texture.to_le_bytes());
                    cutouts.cutouts.push(*c);
                    (cutouts.cutouts.len() - 1) as u32
                }
            })
            .collect();
        for t in &cutouts.textures {
            h.update(t.width.to_le_bytes());
            h.update(t.height.to_le_bytes());
            h.update(&t.alpha);
        }
        (cutouts, Some(h.finalize().into()))
    }
}

impl MeshMask<'_> {
    /// The cutout of the triangle with corner indices `corners`, `None`
    /// when no point of it can fall below the cutoff.
    pub(crate) fn triangle(&self, corners: [u32; 3]) -> Option<Cutout> {
        let alpha = corners.map(|i| {
            let colour = self
                .mesh
                .colors
                .as_ref()
                .and_then(|c| c.get(i as usize))
                .map_or(1.0, |c| c.w.clamp(0.0, 1.0));
            self.factor * colour
        });
        let least = alpha.iter().copied().fold(f32::INFINITY, f32::min);
        if least * self.texture_min >= self.cutoff {
            return None;
        }
        let uv = match (self.texture, &self.mesh.uvs) {
            (Some(_), Some(uvs)) => {
                corners.map(|i| uvs.get(i as usize).copied().unwrap_or_default())
            }
            _ => [Vec2::ZERO; 3],
        };
        Some(Cutout {
            alpha,
            uv,
            texture: self.texture.unwrap_or(u32::MAX),
            cutoff: self.cutoff,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn texture(width: u32, height: u32, alpha: &[u8]) -> AlphaTexture {
        let rgba8 = alpha.iter().flat_map(|&a| [10, 20, 30, a]).collect();
        AlphaTexture::new(&Texture {
            name: "t".into(),
            width,
            height,
            rgba8,
        })
        .unwrap()
    }

    #[test]
    fn bilinear_repeat_with_texel_centres() {
        // 2x1: alpha 0 on the left texel, 1 on the right.
        let t = texture(2, 1, &[0, 255]);
        assert_eq!(t.min, 0.0);
        let at = |u: f32| t.sample(Vec2::new(u, 0.5));
        // Texel centres give the texel's own value.
        assert_eq!(at(0.25), 0.0);
        assert_eq!(at(0.75), 1.0);
        // Halfway between the centres: the mean.
        assert!((at(0.5) - 0.5).abs() < 1e-6);
        // REPEAT: u = 0 lies between the last texel (1) and the first (0).
        assert!((at(0.0) - 0.5).abs() < 1e-6);
        assert!((at(1.0) - 0.5).abs() < 1e-6);
        assert!((at(1.25) - at(0.25)).abs() < 1e-6);
        assert!((at(-0.75) - at(0.25)).abs() < 1e-6);
        // A quarter of the way from the first centre to the second.
        assert!((at(0.375) - 0.25).abs() < 1e-6);
        // Vertically: one row, so v does not matter.
        assert_eq!(t.sample(Vec2::new(0.75, 7.3)), 1.0);
        // Non-finite coordinates read as opaque; huge ones do not panic.
        assert_eq!(t.sample(Vec2::new(f32::NAN, f32::INFINITY)), 1.0);
        assert_eq!(t.sample(Vec2::new(3e38, 0.5)), 1.0);
        assert!(t.sample(Vec2::new(1e30, -1e30)).is_finite());
    }

    #[test]
    fn malformed_textures_are_absent() {
        let short = Texture {
            name: "short".into(),
            width: 4,
            height: 4,
            rgba8: vec![0; 12],
        };
        assert!(AlphaTexture::new(&short).is_none());
        let empty = Texture {
            name: "empty".into(),
            width: 0,
            height: 3,
            rgba8: Vec::new(),
        };
        assert!(AlphaTexture::new(&empty).is_none());
    }
}
