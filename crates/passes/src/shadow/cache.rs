//! Cached shadow tiles (issue 18): the atlas lives across frames, and a
//! tile is re-rendered only when what it would draw differs from what its
//! rectangle already holds.
//!
//! A tile's content is decided by its view (the light's position,
//! direction, range and the fit to the camera for cascades, all in the
//! view-projection matrix), its rectangle, its hardware depth bias and the
//! casters drawn into it, with how often each has moved
//! ([`crate::gpu_scene::GpuScene::move_mesh`]): moving an object redraws
//! the tiles it is culled into after the move, and those it has left
//! (their caster lists changed).
//! [`TileCache::plan`] keys each tile by those and keeps the tiles whose key
//! and rectangle match what the atlas holds. Spot and point light tiles stay
//! until their light changes or the planner resizes or moves them.
//!
//! Cascades follow the camera. A stable cascade keeps its view while its
//! slice stays inside it (the planner's `keep_cascade`), so most camera
//! moves change nothing. When it is fitted again it has moved by whole
//! texels over a depth mapping that rarely changes: when nothing in the
//! scene has moved, what the atlas holds is this frame's cascade shifted.
//! Such a tile *scrolls* ([`Scroll`], clipmap-style): the part both share
//! is copied to its new place and only the exposed strips are drawn, where
//! the tile is heavy enough for that to pay. A new atlas size, a reset or a
//! failed frame forgets everything.

use super::render::{AtlasTarget, TileRender, ATLAS_FORMAT};
use crate::gpu_scene::Draw;
use crate::PassesError;
use glam::{Mat4, Vec4};
use penumbra_device::ash::vk;
use penumbra_device::{Gpu, Image, ImageInfo};
use penumbra_frame::{Access, Graph, ImageDesc, ImportedImage, ResourceState};
use std::collections::hash_map::DefaultHasher;
use std::hash::{Hash, Hasher};

/// What the atlas holds in one rectangle.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Held {
    rect: [u32; 4],
    key: u64,
    /// The view it was drawn with, for scrolling.
    view_proj: Mat4,
    depth_bias: (f32, f32),
    /// The scene's [`scene_epoch`] when it was drawn.
    epoch: u64,
}

/// What a tile needs this frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TileUpdate {
    /// The atlas holds exactly this content: nothing to draw.
    Reuse,
    /// Draw the whole tile.
    Render,
    /// The atlas holds this view shifted by whole texels: copy the shared
    /// part, draw the rest.
    Scroll(Scroll),
}

/// A tile drawn by moving what the atlas holds and drawing only the texels
/// it did not hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Scroll {
    /// The held content's rectangle in the atlas (the tile's size).
    pub from: [u32; 4],
    /// Texels the content moves by: the held texel (u, v) of `from` is the
    /// texel (u + dx, v + dy) of the new rectangle.
    pub shift: [i32; 2],
}

/// A rectangle copy inside the atlas: source offset, destination offset and
/// extent, in texels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TexelCopy {
    /// Top-left of the source.
    pub src: [u32; 2],
    /// Top-left of the destination.
    pub dst: [u32; 2],
    /// Width and height.
    pub extent: [u32; 2],
}

/// Along one axis of length `n`, shifted by `s` (|s| < n): the kept span's
/// start in the source, its start in the destination and its length.
fn kept_span(n: u32, s: i32) -> (u32, u32, u32) {
    let m = s.unsigned_abs();
    if s >= 0 {
        (0, m, n - m)
    } else {
        (m, 0, n - m)
    }
}

impl Scroll {
    /// The copy of the shared part into the tile's rectangle `to`.
    pub fn copy(&self, to: [u32; 4]) -> TexelCopy {
        let (sx, dx, w) = kept_span(to[2], self.shift[0]);
        let (sy, dy, h) = kept_span(to[3], self.shift[1]);
        TexelCopy {
            src: [self.from[0] + sx, self.from[1] + sy],
            dst: [to[0] + dx, to[1] + dy],
            extent: [w, h],
        }
    }

    /// The rectangles of `to` the copy leaves undrawn (at most two: a
    /// column strip and a row strip beside it), to be drawn.
    pub fn strips(&self, to: [u32; 4]) -> Vec<[u32; 4]> {
        let [x, y, w, h] = to;
        let (_, kx, kw) = kept_span(w, self.shift[0]);
        let (_, ky, kh) = kept_span(h, self.shift[1]);
        let mut strips = Vec::new();
        if kw < w {
            let sx = if kx > 0 { x } else { x + kw };
            strips.push([sx, y, w - kw, h]);
        }
        if kh < h {
            let sy = if ky > 0 { y } else { y + kh };
            strips.push([x + kx, sy, kw, h - kh]);
        }
        strips
    }
}

/// Caster triangles a tile draws.
fn triangles(tile: &TileRender, draws: &[Draw]) -> u64 {
    tile.draws
        .iter()
        .filter_map(|&d| draws.get(d))
        .map(|d| u64::from(d.index_count / 3))
        .sum()
}

/// How often the scene's draws have moved, all together: equal epochs
/// mean no caster moved in between.
pub fn scene_epoch(draws: &[Draw]) -> u64 {
    draws.iter().map(|d| u64::from(d.version)).sum()
}

/// Whether `a` and `b` agree to within `tolerance` of `a`'s magnitude.
fn close(a: Vec4, b: Vec4, tolerance: f32) -> bool {
    (a - b).abs().max_element() <= tolerance * a.abs().max_element().max(1e-30)
}

/// The whole-texel shift that takes what `held` drew into a `size` tile to
/// what `view_proj` draws there: both orthographic, with the same axes and
/// depth mapping, differing by a translation of whole texels in x and y.
/// `None` when they differ otherwise, or the shift leaves less than half of
/// the tile to copy (drawing it whole is then as cheap).
pub fn texel_shift(held: &Mat4, view_proj: &Mat4, size: [u32; 2]) -> Option<[i32; 2]> {
    // Matrices computed from differently rounded bounds agree to a few
    // ulps; 1e-6 of the scale is a thousandth of a texel at 2048.
    const TOLERANCE: f32 = 1e-6;
    let orthographic = |m: &Mat4| m.row(3) == Vec4::W;
    if !orthographic(held) || !orthographic(view_proj) {
        return None;
    }
    let axes = [0, 1, 2]
        .iter()
        .all(|&c| close(held.col(c), view_proj.col(c), TOLERANCE));
    let depth =
        (held.w_axis.z - view_proj.w_axis.z).abs() <= TOLERANCE * (1.0 + held.w_axis.z.abs());
    if !axes || !depth {
        return None;
    }
    let mut shift = [0i32; 2];
    for axis in 0..2 {
        let texels = (view_proj.w_axis[axis] - held.w_axis[axis]) * 0.5 * size[axis] as f32;
        let whole = texels.round();
        if (texels - whole).abs() > 1e-2 || whole.abs() >= size[axis] as f32 {
            return None;
        }
        shift[axis] = whole as i32;
    }
    let kept = |axis: usize| u64::from(size[axis] - shift[axis].unsigned_abs());
    (2 * kept(0) * kept(1) >= u64::from(size[0]) * u64::from(size[1])).then_some(shift)
}

/// The bookkeeping of a persistent atlas: which rectangle holds which
/// tile content.
#[derive(Debug, Default)]
pub struct TileCache {
    atlas_size: u32,
    held: Vec<Held>,
}

/// The content key of a tile: every input of its depth pass, the casters'
/// versions (how often each has moved, see [`Draw::version`]) included.
pub fn content_key(tile: &TileRender, draws: &[Draw]) -> u64 {
    let mut hasher = DefaultHasher::new();
    for v in tile.view_proj.to_cols_array() {
        v.to_bits().hash(&mut hasher);
    }
    tile.depth_bias.0.to_bits().hash(&mut hasher);
    tile.depth_bias.1.to_bits().hash(&mut hasher);
    for &d in &tile.draws {
        d.hash(&mut hasher);
        draws.get(d).map(|d| d.version).hash(&mut hasher);
    }
    hasher.finish()
}

fn overlaps(a: [u32; 4], b: [u32; 4]) -> bool {
    a[0] < b[0] + b[2] && b[0] < a[0] + a[2] && a[1] < b[1] + b[3] && b[1] < a[1] + a[3]
}

impl TileCache {
    /// Decides what each of this frame's `tiles` (in an atlas of
    /// `atlas_size`, drawing the scene's `draws`) needs: reuse where the
    /// atlas already holds exactly that content, a scroll where it holds
    /// the same view shifted by whole texels, no caster has moved since and
    /// the tile draws at least `scroll_min_triangles`, else a render.
    /// Records the drawn tiles as held, forgetting whatever they overwrite.
    pub fn plan(
        &mut self,
        atlas_size: u32,
        tiles: &[TileRender],
        draws: &[Draw],
        scroll_min_triangles: u64,
    ) -> Vec<TileUpdate> {
        if atlas_size != self.atlas_size {
            self.held.clear();
            self.atlas_size = atlas_size;
        }
        let epoch = scene_epoch(draws);
        let wanted: Vec<Held> = tiles
            .iter()
            .map(|t| Held {
                rect: t.rect,
                key: content_key(t, draws),
                view_proj: t.view_proj,
                depth_bias: t.depth_bias,
                epoch,
            })
            .collect();
        // Every source is what the atlas held when the frame began: the
        // copies run before any tile is drawn.
        let updates: Vec<TileUpdate> = wanted
            .iter()
            .zip(tiles)
            .map(|(w, t)| match self.update_of(w) {
                TileUpdate::Scroll(_) if triangles(t, draws) < scroll_min_triangles => {
                    TileUpdate::Render
                }
                update => update,
            })
            .collect();
        for (w, _) in wanted
            .iter()
            .zip(&updates)
            .filter(|(_, u)| **u != TileUpdate::Reuse)
        {
            self.held.retain(|h| !overlaps(h.rect, w.rect));
            self.held.push(*w);
        }
        updates
    }

    /// What `wanted` needs, given what the atlas holds.
    fn update_of(&self, wanted: &Held) -> TileUpdate {
        if self
            .held
            .iter()
            .any(|h| h.rect == wanted.rect && h.key == wanted.key)
        {
            return TileUpdate::Reuse;
        }
        let size = [wanted.rect[2], wanted.rect[3]];
        self.held
            .iter()
            .filter(|h| {
                h.rect[2..] == wanted.rect[2..]
                    && h.epoch == wanted.epoch
                    && h.depth_bias == wanted.depth_bias
            })
            .find_map(|h| {
                texel_shift(&h.view_proj, &wanted.view_proj, size).map(|shift| {
                    TileUpdate::Scroll(Scroll {
                        from: h.rect,
                        shift,
                    })
                })
            })
            .unwrap_or(TileUpdate::Render)
    }

    /// Forgets every held tile (the atlas contents are lost or unknown).
    pub fn clear(&mut self) {
        self.held.clear();
    }
}

/// The state a frame leaves the persistent atlas in: the resolve's read.
const ATLAS_STATE: Access = Access::ComputeSampled;

/// The shadow atlas kept across frames, and what its tiles hold.
#[derive(Default)]
pub struct PersistentAtlas {
    image: Option<Image>,
    /// Whether the image's contents and layout are undefined (just
    /// created, or a frame using it failed).
    undefined: bool,
    /// Whether every texel, between tiles too, holds a defined depth: the
    /// atlas was cleared whole since it was last undefined. Only a view of
    /// the whole atlas reads between tiles, so only it asks for the clear
    /// (a whole 8192² atlas took 335 ms on lavapipe).
    whole_defined: bool,
    /// Whether the next import clears the atlas whole.
    clear_next: bool,
    /// Which rectangle holds which tile.
    pub tiles: TileCache,
}

impl PersistentAtlas {
    /// Makes the atlas `size`² texels, replacing one of another size (which
    /// goes to `retired`, to be dropped once the frames that may still read
    /// it have finished).
    pub fn ensure(
        &mut self,
        gpu: &Gpu,
        size: u32,
        retired: &mut Vec<Image>,
    ) -> Result<(), PassesError> {
        if self
            .image
            .as_ref()
            .is_some_and(|i| i.info().extent.width == size)
        {
            return Ok(());
        }
        // Transfer destination: an atlas shown whole is cleared by a transfer.
        // Transfer source and destination: scrolling tiles copy their texels.
        let usage = vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT
            | vk::ImageUsageFlags::SAMPLED
            | vk::ImageUsageFlags::TRANSFER_SRC
            | vk::ImageUsageFlags::TRANSFER_DST;
        let image = Image::new(
            gpu,
            "shadow.atlas",
            ImageInfo::d2(ATLAS_FORMAT, size, size, usage),
        )?;
        retired.extend(self.image.replace(image));
        self.invalidate();
        Ok(())
    }

    /// Makes the coming frame read a defined depth between the tiles too
    /// (`whole_reads`: it shows the whole atlas). An atlas not yet cleared
    /// whole is then cleared and every tile drawn again; other frames draw
    /// into the tiles alone.
    pub fn prepare(&mut self, whole_reads: bool) {
        if whole_reads && !self.whole_defined {
            self.invalidate();
            self.clear_next = true;
        }
    }

    /// Imports the atlas into a frame graph, as the tile passes' target:
    /// its tiles are read and the changed ones drawn, and the frame leaves
    /// it ready for the next frame's reads. `None` before [`Self::ensure`].
    pub fn import(&mut self, g: &mut Graph<'_>) -> Option<AtlasTarget> {
        let image = self.image.as_ref()?;
        let size = image.info().extent.width;
        let fresh = std::mem::take(&mut self.undefined);
        let clear = fresh && std::mem::take(&mut self.clear_next);
        self.whole_defined |= clear;
        let initial = if fresh {
            ResourceState::Undefined
        } else {
            ResourceState::Access(ATLAS_STATE)
        };
        let atlas = g.import_image(
            "shadow.atlas",
            ImageDesc::d2(ATLAS_FORMAT, size, size),
            ImportedImage {
                raw: image.raw(),
                initial,
                final_state: Some(ResourceState::Access(ATLAS_STATE)),
            },
        );
        Some(AtlasTarget::Persistent { atlas, clear })
    }

    /// Forgets the contents: after a reset, or when a frame that used the
    /// atlas failed (its layout is then unknown too).
    pub fn invalidate(&mut self) {
        self.tiles.clear();
        self.undefined = true;
        self.whole_defined = false;
        self.clear_next = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;
    use TileUpdate::{Render, Reuse};

    /// A spot-like tile (perspective: never scrolls), its light at `x`.
    fn tile(rect: [u32; 4], x: f32) -> TileRender {
        let mut view_proj = Mat4::from_translation(Vec3::new(x, 0.0, 0.0));
        view_proj.z_axis.w = -1.0;
        TileRender {
            name: "t".into(),
            view_proj,
            rect,
            draws: vec![0, 1],
            depth_bias: (0.0, 0.0),
            scroll: None,
        }
    }

    /// A cascade-like tile (orthographic), translated by `dx` in clip space.
    fn cascade(rect: [u32; 4], dx: f32, dy: f32) -> TileRender {
        TileRender {
            view_proj: Mat4::from_scale(Vec3::new(0.5, 0.5, 0.01)) * Mat4::IDENTITY,
            ..tile(rect, 0.0)
        }
        .translated(dx, dy)
    }

    impl TileRender {
        fn translated(mut self, dx: f32, dy: f32) -> Self {
            self.view_proj = Mat4::from_translation(Vec3::new(dx, dy, 0.0)) * self.view_proj;
            self
        }
    }

    fn draw() -> Draw {
        Draw {
            first_index: 0,
            index_count: 3,
            vertex_offset: 0,
            material: 0,
            bounds: crate::scene::Aabb::EMPTY,
            version: 0,
            cone: None,
            mirrored: false,
        }
    }

    #[test]
    fn unchanged_tiles_are_reused_and_changed_ones_rendered() {
        let mut cache = TileCache::default();
        let a = tile([0, 0, 64, 64], 0.0);
        let b = tile([64, 0, 64, 64], 1.0);
        assert_eq!(
            cache.plan(128, &[a.clone(), b.clone()], &[], 0),
            [Render, Render]
        );
        assert_eq!(
            cache.plan(128, &[a.clone(), b.clone()], &[], 0),
            [Reuse, Reuse]
        );
        // b's light moved: only b renders.
        let moved = tile([64, 0, 64, 64], 2.0);
        assert_eq!(
            cache.plan(128, &[a.clone(), moved.clone()], &[], 0),
            [Reuse, Render]
        );
        // Other casters, other bias: new content.
        let mut fewer = a.clone();
        fewer.draws.pop();
        assert_eq!(
            cache.plan(128, &[fewer, moved.clone()], &[], 0),
            [Render, Reuse]
        );
        let mut biased = a.clone();
        biased.depth_bias = (2.0, 1.5);
        assert_eq!(
            cache.plan(128, &[biased, moved.clone()], &[], 0),
            [Render, Reuse]
        );
    }

    #[test]
    fn a_moved_caster_redraws_only_the_tiles_drawing_it() {
        let mut cache = TileCache::default();
        let a = tile([0, 0, 64, 64], 0.0);
        let mut b = tile([64, 0, 64, 64], 1.0);
        b.draws = vec![2];
        let mut draws = vec![draw(); 3];
        cache.plan(128, &[a.clone(), b.clone()], &draws, 0);
        draws[1].version += 1;
        assert_eq!(
            cache.plan(128, &[a.clone(), b.clone()], &draws, 0),
            [Render, Reuse]
        );
        draws[2].version += 1;
        assert_eq!(cache.plan(128, &[a, b], &draws, 0), [Reuse, Render]);
    }

    #[test]
    fn overwritten_and_resized_tiles_are_forgotten() {
        let mut cache = TileCache::default();
        let a = tile([0, 0, 64, 64], 0.0);
        let b = tile([64, 0, 64, 64], 1.0);
        cache.plan(128, &[a.clone(), b.clone()], &[], 0);
        // Another view takes part of a's rectangle: a is gone from the atlas.
        let c = tile([32, 32, 64, 64], 3.0);
        assert_eq!(cache.plan(128, &[c], &[], 0), [Render]);
        assert_eq!(
            cache.plan(128, &[a.clone(), b.clone()], &[], 0),
            [Render, Render]
        );
        // The same tile in a new place, or in an atlas of another size, renders.
        let a_moved = tile([0, 64, 64, 64], 0.0);
        assert_eq!(
            cache.plan(128, &[a_moved, b.clone()], &[], 0),
            [Render, Reuse]
        );
        assert_eq!(cache.plan(256, std::slice::from_ref(&b), &[], 0), [Render]);
        cache.clear();
        assert_eq!(cache.plan(256, &[b], &[], 0), [Render]);
    }

    #[test]
    fn a_cascade_shifted_by_whole_texels_scrolls() {
        let mut cache = TileCache::default();
        let rect = [64, 0, 64, 32];
        let texel = (2.0 / 64.0, 2.0 / 32.0);
        let held = cascade(rect, 0.0, 0.0);
        assert_eq!(
            cache.plan(128, std::slice::from_ref(&held), &[], 0),
            [Render]
        );
        // 3 texels right, 2 up: the held texel (u, v) is now (u + 3, v - 2).
        let moved = held.clone().translated(3.0 * texel.0, -2.0 * texel.1);
        let scroll = Scroll {
            from: rect,
            shift: [3, -2],
        };
        assert_eq!(
            cache.plan(128, std::slice::from_ref(&moved), &[], 0),
            [TileUpdate::Scroll(scroll)]
        );
        // Scrolled back: the scrolled content is what is held now.
        assert_eq!(
            cache.plan(128, std::slice::from_ref(&held), &[], 0),
            [TileUpdate::Scroll(Scroll {
                from: rect,
                shift: [-3, 2],
            })]
        );
        // A shift of part of a texel, a new scale or a moved caster renders.
        let draws = [draw()];
        let half = held.clone().translated(0.5 * texel.0, 0.0);
        assert_eq!(
            cache.plan(128, std::slice::from_ref(&half), &draws, 0),
            [Render]
        );
        let mut scaled = held.clone();
        scaled.view_proj.x_axis.x *= 1.01;
        assert_eq!(
            cache.plan(128, std::slice::from_ref(&scaled), &draws, 0),
            [Render]
        );
        let mut moved_caster = draws;
        moved_caster[0].version = 1;
        assert_eq!(
            cache.plan(
                128,
                std::slice::from_ref(&scaled.translated(texel.0, 0.0)),
                &moved_caster,
                0
            ),
            [Render]
        );
        // More than half the tile exposed: drawn whole.
        assert_eq!(
            texel_shift(
                &held.view_proj,
                &held.clone().translated(40.0 * texel.0, 0.0).view_proj,
                [64, 32]
            ),
            None
        );
    }

    #[test]
    fn light_tiles_are_drawn_whole_rather_than_scrolled() {
        let mut cache = TileCache::default();
        let held = cascade([0, 0, 64, 64], 0.0, 0.0);
        let draws = [draw(); 2];
        cache.plan(128, std::slice::from_ref(&held), &draws, 2);
        let moved = held.translated(2.0 / 64.0, 0.0);
        // One triangle per draw, two draws: under 3 it is drawn whole.
        assert_eq!(
            cache.plan(128, std::slice::from_ref(&moved), &draws, 3),
            [Render]
        );
        let back = moved.translated(-2.0 / 64.0, 0.0);
        assert!(matches!(
            cache.plan(128, std::slice::from_ref(&back), &draws, 2)[0],
            TileUpdate::Scroll(_)
        ));
    }

    #[test]
    fn a_scroll_copies_the_shared_part_and_draws_the_rest() {
        let to = [100, 200, 64, 32];
        let scroll = Scroll {
            from: [0, 0, 64, 32],
            shift: [3, -2],
        };
        // New texels x 3..64 come from held x 0..61; new y 0..30 from held y 2..32.
        assert_eq!(
            scroll.copy(to),
            TexelCopy {
                src: [0, 2],
                dst: [103, 200],
                extent: [61, 30],
            }
        );
        assert_eq!(
            scroll.strips(to),
            vec![[100, 200, 3, 32], [103, 230, 61, 2]]
        );
        // Every texel of the tile is copied or drawn, once.
        let mut covered = vec![0u8; 64 * 32];
        let copy = scroll.copy(to);
        let rects = std::iter::once([copy.dst[0], copy.dst[1], copy.extent[0], copy.extent[1]])
            .chain(scroll.strips(to));
        for [x, y, w, h] in rects {
            for v in y..y + h {
                for u in x..x + w {
                    covered[((v - to[1]) * 64 + (u - to[0])) as usize] += 1;
                }
            }
        }
        assert!(covered.iter().all(|&c| c == 1));
        // No shift: nothing to draw.
        let still = Scroll {
            shift: [0, 0],
            ..scroll
        };
        assert!(still.strips(to).is_empty());
    }
}
