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
//! and rectangle match what the atlas holds. A camera-only move therefore
//! re-renders only the cascades (they follow the camera); spot and point
//! light tiles stay until their light changes or the planner resizes or
//! moves them. A new atlas size, a reset or a failed frame forgets everything.

use super::render::{AtlasTarget, TileRender, ATLAS_FORMAT};
use crate::gpu_scene::Draw;
use crate::PassesError;
use penumbra_device::ash::vk;
use penumbra_device::{Gpu, Image, ImageInfo};
use penumbra_frame::{Access, Graph, ImageDesc, ImportedImage, ResourceState};
use std::collections::hash_map::DefaultHasher;
use std::hash::{Hash, Hasher};

/// What the atlas holds in one rectangle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Held {
    rect: [u32; 4],
    key: u64,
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
    /// Decides which of this frame's `tiles` (in an atlas of `atlas_size`,
    /// drawing the scene's `draws`) must be rendered: `true` per tile to
    /// render, `false` where the atlas already holds exactly that content.
    /// Records the rendered tiles as held, forgetting whatever they overwrite.
    pub fn plan(&mut self, atlas_size: u32, tiles: &[TileRender], draws: &[Draw]) -> Vec<bool> {
        if atlas_size != self.atlas_size {
            self.held.clear();
            self.atlas_size = atlas_size;
        }
        let wanted: Vec<Held> = tiles
            .iter()
            .map(|t| Held {
                rect: t.rect,
                key: content_key(t, draws),
            })
            .collect();
        let render: Vec<bool> = wanted.iter().map(|w| !self.held.contains(w)).collect();
        for (w, _) in wanted.iter().zip(&render).filter(|(_, &r)| r) {
            self.held.retain(|h| !overlaps(h.rect, w.rect));
            self.held.push(*w);
        }
        render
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
        // Transfer destination: a fresh atlas is cleared whole by a transfer.
        let usage = vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT
            | vk::ImageUsageFlags::SAMPLED
            | vk::ImageUsageFlags::TRANSFER_DST;
        let image = Image::new(
            gpu,
            "shadow.atlas",
            ImageInfo::d2(ATLAS_FORMAT, size, size, usage),
        )?;
        retired.extend(self.image.replace(image));
        self.undefined = true;
        self.tiles.clear();
        Ok(())
    }

    /// Imports the atlas into a frame graph, as the tile passes' target:
    /// its tiles are read and the changed ones drawn, and the frame leaves
    /// it ready for the next frame's reads. `None` before [`Self::ensure`].
    pub fn import(&mut self, g: &mut Graph<'_>) -> Option<AtlasTarget> {
        let image = self.image.as_ref()?;
        let size = image.info().extent.width;
        let fresh = std::mem::take(&mut self.undefined);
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
        Some(AtlasTarget::Persistent { atlas, fresh })
    }

    /// Forgets the contents: after a reset, or when a frame that used the
    /// atlas failed (its layout is then unknown too).
    pub fn invalidate(&mut self) {
        self.tiles.clear();
        self.undefined = true;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{Mat4, Vec3};

    fn tile(rect: [u32; 4], x: f32) -> TileRender {
        TileRender {
            name: "t".into(),
            view_proj: Mat4::from_translation(Vec3::new(x, 0.0, 0.0)),
            rect,
            draws: vec![0, 1],
            depth_bias: (0.0, 0.0),
        }
    }

    #[test]
    fn unchanged_tiles_are_reused_and_changed_ones_rendered() {
        let mut cache = TileCache::default();
        let a = tile([0, 0, 64, 64], 0.0);
        let b = tile([64, 0, 64, 64], 1.0);
        assert_eq!(cache.plan(128, &[a.clone(), b.clone()], &[]), [true, true]);
        assert_eq!(
            cache.plan(128, &[a.clone(), b.clone()], &[]),
            [false, false]
        );
        // b's light moved: only b renders.
        let moved = tile([64, 0, 64, 64], 2.0);
        assert_eq!(
            cache.plan(128, &[a.clone(), moved.clone()], &[]),
            [false, true]
        );
        // Other casters, other bias: new content.
        let mut fewer = a.clone();
        fewer.draws.pop();
        assert_eq!(cache.plan(128, &[fewer, moved.clone()], &[]), [true, false]);
        let mut biased = a.clone();
        biased.depth_bias = (2.0, 1.5);
        assert_eq!(
            cache.plan(128, &[biased, moved.clone()], &[]),
            [true, false]
        );
    }

    #[test]
    fn a_moved_caster_redraws_only_the_tiles_drawing_it() {
        let mut cache = TileCache::default();
        let a = tile([0, 0, 64, 64], 0.0);
        let mut b = tile([64, 0, 64, 64], 1.0);
        b.draws = vec![2];
        let mut draws = vec![
            Draw {
                first_index: 0,
                index_count: 3,
                vertex_offset: 0,
                material: 0,
                bounds: crate::scene::Aabb::EMPTY,
                version: 0,
                cone: None,
                mirrored: false,
            };
            3
        ];
        cache.plan(128, &[a.clone(), b.clone()], &draws);
        draws[1].version += 1;
        assert_eq!(
            cache.plan(128, &[a.clone(), b.clone()], &draws),
            [true, false]
        );
        draws[2].version += 1;
        assert_eq!(cache.plan(128, &[a, b], &draws), [false, true]);
    }

    #[test]
    fn overwritten_and_resized_tiles_are_forgotten() {
        let mut cache = TileCache::default();
        let a = tile([0, 0, 64, 64], 0.0);
        let b = tile([64, 0, 64, 64], 1.0);
        cache.plan(128, &[a.clone(), b.clone()], &[]);
        // Another view takes part of a's rectangle: a is gone from the atlas.
        let c = tile([32, 32, 64, 64], 3.0);
        assert_eq!(cache.plan(128, &[c], &[]), [true]);
        assert_eq!(cache.plan(128, &[a.clone(), b.clone()], &[]), [true, true]);
        // The same tile in a new place, or in an atlas of another size, renders.
        let a_moved = tile([0, 64, 64, 64], 0.0);
        assert_eq!(cache.plan(128, &[a_moved, b.clone()], &[]), [true, false]);
        assert_eq!(cache.plan(256, std::slice::from_ref(&b), &[]), [true]);
        cache.clear();
        assert_eq!(cache.plan(256, &[b], &[]), [true]);
    }
}
