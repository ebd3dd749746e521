//! The quadtree (buddy) allocator of square power-of-two tiles.

use super::*;

/// Quadtree (buddy) allocator of power-of-two square tiles in an `S×S`
/// atlas.
///
/// Free blocks are kept per level (level 0 is the whole atlas, level `k`
/// has side `S >> k`) in ordered sets, so choices are deterministic: an
/// allocation takes the lowest-addressed free block of the smallest level
/// that fits (best fit keeps large blocks whole).
#[derive(Debug, Clone)]
// The fields are visible to the atlas module's tests, which check the
// tree's invariants.
pub struct AtlasAllocator {
    pub(super) size: u32,
    min_tile: u32,
    /// `free[level]` holds the `(y, x)` origins of free blocks of side
    /// `size >> level`.
    pub(super) free: Vec<BTreeSet<(u32, u32)>>,
    /// Live tiles, so `free` can reject tiles it did not hand out instead of
    /// corrupting the tree.
    pub(super) allocated: HashSet<Tile>,
    pub(super) allocated_texels: u64,
}

impl AtlasAllocator {
    /// An empty atlas of side `size` handing out tiles from `min_tile` to
    /// `size`. Both must be powers of two, `min_tile >= MIN_TILE_FLOOR` and
    /// `min_tile <= size`.
    pub fn new(size: u32, min_tile: u32) -> Result<Self, AtlasError> {
        if !size.is_power_of_two() {
            return Err(AtlasError::SizeNotPowerOfTwo(size));
        }
        if !min_tile.is_power_of_two() {
            return Err(AtlasError::MinTileNotPowerOfTwo(min_tile));
        }
        if min_tile < MIN_TILE_FLOOR {
            return Err(AtlasError::MinTileTooSmall(min_tile));
        }
        if min_tile > size {
            return Err(AtlasError::MinTileTooLarge { min_tile, size });
        }
        let levels = (size.trailing_zeros() - min_tile.trailing_zeros() + 1) as usize;
        let mut atlas = Self {
            size,
            min_tile,
            free: vec![BTreeSet::new(); levels],
            allocated: HashSet::new(),
            allocated_texels: 0,
        };
        atlas.reset();
        Ok(atlas)
    }

    /// Atlas side in texels.
    pub fn size(&self) -> u32 {
        self.size
    }

    /// Smallest tile side handed out.
    pub fn min_tile(&self) -> u32 {
        self.min_tile
    }

    /// Frees every tile at once: the atlas becomes one free `S×S` block.
    pub fn reset(&mut self) {
        for level in &mut self.free {
            level.clear();
        }
        self.free[0].insert((0, 0));
        self.allocated.clear();
        self.allocated_texels = 0;
    }

    /// Side rounded up to the power of two this atlas would hand out for a
    /// request of `size` texels (`0` rounds to `min_tile`), or `None` when it
    /// exceeds the atlas.
    pub fn tile_size_for(&self, size: u32) -> Option<u32> {
        let side = size.checked_next_power_of_two()?.max(self.min_tile);
        (side <= self.size).then_some(side)
    }

    /// Allocates a tile of at least `size` texels a side (rounded up to a
    /// power of two `>= min_tile`). `None` when no aligned block of that side
    /// is free or the side exceeds the atlas.
    pub fn allocate(&mut self, size: u32) -> Option<Tile> {
        let side = self.tile_size_for(size)?;
        let target = self.level_of(side);
        // Best fit: the deepest level at or above the target that has a
        // free block, so larger blocks stay whole for larger requests.
        let from = (0..=target).rev().find(|&l| !self.free[l].is_empty())?;
        let (y, x) = self.free[from].pop_first()?;
        for level in from..target {
            // Keep the top-left quadrant (it shares its parent's origin, so
            // (x, y) stays) and free the other three.
            let half = self.size >> (level + 1);
            let set = &mut self.free[level + 1];
            set.insert((y, x + half));
            set.insert((y + half, x));
            set.insert((y + half, x + half));
        }
        let tile = Tile { x, y, size: side };
        self.mark_allocated(tile);
        Some(tile)
    }

    /// Allocates exactly `tile` if that block is wholly free (used to keep a
    /// tile where it was last frame). Returns `false`, changing nothing, when
    /// the tile is misaligned, out of range or overlaps a live tile.
    #[must_use]
    pub fn claim(&mut self, tile: Tile) -> bool {
        if !self.is_valid_block(tile) {
            return false;
        }
        let target = self.level_of(tile.size);
        // The free block containing the tile, if any, is one of its
        // ancestors (free blocks are aligned and disjoint).
        let Some(from) = (0..=target).rev().find(|&l| {
            let side = self.size >> l;
            let mask = !(side - 1);
            self.free[l].contains(&(tile.y & mask, tile.x & mask))
        }) else {
            return false;
        };
        let side = self.size >> from;
        let mask = !(side - 1);
        let (mut y, mut x) = (tile.y & mask, tile.x & mask);
        self.free[from].remove(&(y, x));
        // Split down towards the tile, freeing the three quadrants that do
        // not contain it at each level.
        for level in from..target {
            let half = self.size >> (level + 1);
            let cx = if tile.x >= x + half { x + half } else { x };
            let cy = if tile.y >= y + half { y + half } else { y };
            for (qy, qx) in [(y, x), (y, x + half), (y + half, x), (y + half, x + half)] {
                if (qy, qx) != (cy, cx) {
                    self.free[level + 1].insert((qy, qx));
                }
            }
            x = cx;
            y = cy;
        }
        self.mark_allocated(tile);
        true
    }

    /// Returns `tile` to the atlas, merging it with its free buddies.
    pub fn free(&mut self, tile: Tile) -> Result<(), AtlasError> {
        if !self.allocated.remove(&tile) {
            return Err(AtlasError::NotAllocated(tile));
        }
        self.allocated_texels -= tile.area();
        let mut level = self.level_of(tile.size);
        let (mut x, mut y) = (tile.x, tile.y);
        // Merge upwards while all four quadrants of the parent are free.
        while level > 0 {
            let side = self.size >> level;
            let px = x & !(2 * side - 1);
            let py = y & !(2 * side - 1);
            let siblings = [
                (py, px),
                (py, px + side),
                (py + side, px),
                (py + side, px + side),
            ];
            let set = &self.free[level];
            let all_free = siblings.iter().all(|&b| b == (y, x) || set.contains(&b));
            if !all_free {
                break;
            }
            let set = &mut self.free[level];
            for b in siblings {
                set.remove(&b);
            }
            x = px;
            y = py;
            level -= 1;
        }
        self.free[level].insert((y, x));
        Ok(())
    }

    /// Fraction of the atlas's texels in live tiles (guard borders
    /// included), in `0..=1`.
    pub fn occupancy(&self) -> f32 {
        (self.allocated_texels as f64 / self.total_texels() as f64) as f32
    }

    /// Texels not in any live tile.
    pub fn free_texels(&self) -> u64 {
        self.total_texels() - self.allocated_texels
    }

    /// Side of the largest tile that would allocate now (0 when full).
    pub fn largest_free(&self) -> u32 {
        self.free
            .iter()
            .position(|set| !set.is_empty())
            .map_or(0, |level| self.size >> level)
    }

    /// Number of live tiles.
    pub fn tile_count(&self) -> usize {
        self.allocated.len()
    }

    pub(super) fn total_texels(&self) -> u64 {
        u64::from(self.size) * u64::from(self.size)
    }

    /// Level of a block of side `side` (a power of two in range).
    fn level_of(&self, side: u32) -> usize {
        (self.size.trailing_zeros() - side.trailing_zeros()) as usize
    }

    pub(super) fn is_valid_block(&self, tile: Tile) -> bool {
        tile.size.is_power_of_two()
            && tile.size >= self.min_tile
            && tile.size <= self.size
            // Power of two checked first, so the mask is exact alignment.
            && tile.x & (tile.size - 1) == 0
            && tile.y & (tile.size - 1) == 0
            && tile.x.checked_add(tile.size).is_some_and(|e| e <= self.size)
            && tile.y.checked_add(tile.size).is_some_and(|e| e <= self.size)
    }

    fn mark_allocated(&mut self, tile: Tile) {
        self.allocated.insert(tile);
        self.allocated_texels += tile.area();
    }
}
