//! Shadow-atlas tile allocation: one square depth texture holds every shadow
//! map of a frame (spot maps, six cube faces per point light, one tile per
//! directional cascade) as power-of-two square tiles.
//!
//! Two layers:
//!
//! - [`AtlasAllocator`] is a quadtree (buddy) allocator. Every block is an
//!   aligned power-of-two square; allocating splits a free block into four
//!   quadrants until it has the requested size, freeing merges four free
//!   siblings back into their parent. Blocks are always aligned to their own
//!   size, so fragmentation is bounded: freeing everything always restores a
//!   single free `S×S` block, and an allocation of side `s` succeeds whenever
//!   any aligned `s×s` block is wholly free.
//! - [`AtlasPlanner`] turns a frame's [`ShadowRequest`]s into an
//!   [`AtlasPlan`]: it maps each view's importance to a power-of-two side
//!   with hysteresis (so sizes do not flicker), scales sizes down to fit the
//!   atlas by halving the largest tiles first, and places the tiles, keeping
//!   last frame's position for every tile whose size did not change.
//!
//! Packing guarantee, which the planner relies on: a multiset of
//! power-of-two squares (each between `min_tile` and `S`) whose total area is
//! at most `S²` always fits when allocated largest first. When a tile of
//! side `s` is requested, every earlier tile is at least `s` wide, so every
//! split so far produced blocks at least `s` wide: all free space is a union
//! of free blocks of side `≥ s`, and free area `≥ s²` means one exists.
//!
//! Guard border: each tile keeps a one-texel border ([`GUARD_TEXELS`]) that
//! is never rendered into. See [`Tile::inner`] for the exact contract.

use std::cmp::Ordering;
use std::collections::{BTreeSet, BinaryHeap, HashMap, HashSet};

/// Width in texels of the border kept unused on every side of a tile, so a
/// filter clamped to the tile's inner rect never reads a neighbouring tile.
pub const GUARD_TEXELS: u32 = 1;

/// Smallest `min_tile` accepted: a tile must keep texels inside its guard
/// border on both sides.
pub const MIN_TILE_FLOOR: u32 = 4;

/// Default hysteresis factor of [`AtlasPlanner`] (see
/// [`AtlasPlanner::with_hysteresis`]).
pub const DEFAULT_HYSTERESIS: f32 = 1.25;

/// Why an atlas could not be created or a tile could not be freed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum AtlasError {
    /// The atlas side is zero or not a power of two.
    #[error("atlas size {0} is not a power of two")]
    SizeNotPowerOfTwo(u32),
    /// The minimum tile side is not a power of two.
    #[error("minimum tile size {0} is not a power of two")]
    MinTileNotPowerOfTwo(u32),
    /// The minimum tile side leaves no texels inside the guard border.
    #[error("minimum tile size {0} is below {MIN_TILE_FLOOR}")]
    MinTileTooSmall(u32),
    /// The minimum tile side exceeds the atlas side.
    #[error("minimum tile size {min_tile} exceeds atlas size {size}")]
    MinTileTooLarge {
        /// Requested minimum tile side.
        min_tile: u32,
        /// Atlas side.
        size: u32,
    },
    /// [`AtlasAllocator::free`] was given a tile that is not currently
    /// allocated (never allocated, already freed, or from another atlas).
    #[error("tile {0:?} is not allocated in this atlas")]
    NotAllocated(Tile),
}

/// A rectangle in atlas texels: origin `(x, y)` (top-left) and extent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct TileRect {
    /// Left edge, in texels.
    pub x: u32,
    /// Top edge, in texels.
    pub y: u32,
    /// Width, in texels.
    pub width: u32,
    /// Height, in texels.
    pub height: u32,
}

/// One allocated square of the atlas: texel origin and side. The side is a
/// power of two and the origin a multiple of it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Tile {
    /// Left edge, in texels.
    pub x: u32,
    /// Top edge, in texels.
    pub y: u32,
    /// Side, in texels (a power of two).
    pub size: u32,
}

impl Tile {
    /// The part of the tile that rendering and filtering may use: the tile
    /// shrunk by [`GUARD_TEXELS`] on every side.
    ///
    /// Contract:
    /// - The shadow pass clears the whole tile (so the guard holds far depth)
    ///   and renders with viewport and scissor equal to this rect; the
    ///   light's projection maps its full `[0, 1]` range onto it.
    /// - The shader clamps each filter's centre to this rect shrunk by the
    ///   filter radius (kernel half-width plus half a texel for a bilinear
    ///   comparison tap), see [`Tile::clamp_uv_rect`]. Taps then stay inside
    ///   the inner rect, and even a sloppy clamp reads at most the guard
    ///   texel, never a neighbouring tile.
    pub fn inner(&self) -> TileRect {
        let inset = GUARD_TEXELS.min(self.size / 2);
        let side = self.size - 2 * inset;
        TileRect {
            x: self.x + inset,
            y: self.y + inset,
            width: side,
            height: side,
        }
    }

    /// UV transform of the inner rect in an atlas of side `atlas_size`:
    /// `[offset.x, offset.y, scale.x, scale.y]`, so that
    /// `atlas_uv = offset + light_uv * scale` for `light_uv` in `[0, 1]`.
    /// An `atlas_size` of zero yields all zeros.
    pub fn uv_rect(&self, atlas_size: u32) -> [f32; 4] {
        if atlas_size == 0 {
            return [0.0; 4];
        }
        let a = atlas_size as f32;
        let r = self.inner();
        [
            r.x as f32 / a,
            r.y as f32 / a,
            r.width as f32 / a,
            r.height as f32 / a,
        ]
    }

    /// Clamp bounds for a filter centre, `[min.u, min.v, max.u, max.v]` in
    /// atlas UV: the inner rect shrunk by `filter_radius` texels on every
    /// side. A radius too wide for the rect collapses the bounds to its
    /// centre; such a kernel reads past the inner rect anyway, so kernels
    /// should be sized to the tile.
    pub fn clamp_uv_rect(&self, atlas_size: u32, filter_radius: f32) -> [f32; 4] {
        if atlas_size == 0 {
            return [0.0; 4];
        }
        let a = atlas_size as f32;
        let r = self.inner();
        let half = r.width as f32 * 0.5;
        // A negative or NaN radius means "no filter"; never widen the rect.
        let radius = if filter_radius > 0.0 {
            filter_radius.min(half)
        } else {
            0.0
        };
        let x0 = r.x as f32 + radius;
        let y0 = r.y as f32 + radius;
        let x1 = (r.x + r.width) as f32 - radius;
        let y1 = (r.y + r.height) as f32 - radius;
        [x0 / a, y0 / a, x1 / a, y1 / a]
    }

    /// Area in texels, guard border included.
    pub fn area(&self) -> u64 {
        u64::from(self.size) * u64::from(self.size)
    }
}

mod allocator;
mod planner;
#[cfg(test)]
mod tests;

pub use allocator::AtlasAllocator;
pub use planner::{AtlasPlan, AtlasPlanner, ShadowRequest};
