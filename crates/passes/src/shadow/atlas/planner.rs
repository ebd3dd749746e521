//! The planner: a frame's requests to sized, placed tiles, with hysteresis.

use super::*;

/// One shadow view's request for a tile this frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShadowRequest {
    /// Stable id of the shadow view across frames (e.g. `light * 8 + face`
    /// or `light * 8 + cascade`); history and tile reuse follow it.
    pub key: u64,
    /// Desired resolution in texels (e.g. the projected screen size of the
    /// light's influence). Mapped to the next power of two; NaN or negative
    /// counts as zero.
    pub importance: f32,
    /// Smallest acceptable side (rounded up to a power of two, at least the
    /// atlas's `min_tile`). Below this the view is dropped instead.
    pub min_size: u32,
    /// Largest useful side (rounded down to a power of two, at most the
    /// atlas side; raised to `min_size` if smaller).
    pub max_size: u32,
}

impl ShadowRequest {
    /// A request bounded only by the atlas (`min_size` 0, `max_size` max).
    pub fn new(key: u64, importance: f32) -> Self {
        Self {
            key,
            importance,
            min_size: 0,
            max_size: u32::MAX,
        }
    }
}

/// Result of [`AtlasPlanner::plan`] for one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct AtlasPlan {
    /// A tile for every planned view, in request order.
    pub tiles: Vec<(u64, Tile)>,
    /// Views that got no tile because even the views' minimum sizes did not
    /// fit together (the least important are dropped first), in request
    /// order.
    pub dropped: Vec<u64>,
    /// Fraction of atlas texels in tiles, in `0..=1`.
    pub occupancy: f32,
    /// Granted tile area over wanted tile area (after hysteresis, before
    /// budget) of the planned views: 1.0 when nothing was scaled down.
    pub scale: f32,
    /// Number of planned views whose tile is smaller than they wanted.
    pub scaled_down: usize,
    /// Requests ignored because an earlier request had the same key.
    pub duplicate_keys: usize,
    /// Whether keeping last frame's positions left too fragmented a space
    /// and every tile was placed afresh (all tiles may have moved).
    pub repacked: bool,
}

impl AtlasPlan {
    /// The tile planned for `key`, if any.
    pub fn tile(&self, key: u64) -> Option<Tile> {
        self.tiles.iter().find(|(k, _)| *k == key).map(|&(_, t)| t)
    }
}

/// What the planner remembers of a view from the previous frame.
#[derive(Debug, Clone, Copy)]
struct History {
    /// Side wanted after hysteresis, before the budget.
    wanted: u32,
    /// Tile granted.
    tile: Tile,
}

/// Per-frame planner: sizes and places every shadow view's tile, with a
/// budget (the atlas) and hysteresis against last frame.
///
/// Planning rule, per frame:
/// 1. Wanted side: `importance` rounded up to a power of two, with
///    hysteresis against last frame's wanted side `P`: `P` is kept while
///    `P / (2h) < importance <= P * h` (`h` the hysteresis factor,
///    default 1.25); outside that band the view takes the rounded-up side.
///    Then clamped to the view's `[min_size, max_size]`.
/// 2. If even every view at its minimum side exceeds the atlas area, the
///    least important views are dropped until the rest fit.
/// 3. Budget: while the total area exceeds `S²`, the largest tile still
///    above its minimum is halved (ties: the one that was smaller last
///    frame, then the less important, then the larger key). This takes
///    resolution from the views that have the most and wastes at most one
///    halving step, where a global power-of-two scale could leave up to
///    three quarters of the atlas empty.
/// 4. Placement: a tile whose side equals last frame's keeps its position;
///    the rest are allocated largest first. If fragmentation stops one from
///    fitting, everything is placed afresh largest first, which always fits
///    (see the module doc).
#[derive(Debug, Clone)]
pub struct AtlasPlanner {
    allocator: AtlasAllocator,
    pub(super) hysteresis: f32,
    history: HashMap<u64, History>,
}

/// A view being planned this frame.
#[derive(Debug, Clone, Copy)]
struct Planned {
    key: u64,
    importance: f32,
    min: u32,
    wanted: u32,
    granted: u32,
    /// Last frame's granted side (0 for a new view).
    previous: u32,
}

/// Budget-halving order: greater pops first from the max-heap.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    size: u32,
    previous: u32,
    importance: f32,
    key: u64,
    index: usize,
}

impl Ord for Candidate {
    fn cmp(&self, other: &Self) -> Ordering {
        self.size
            .cmp(&other.size)
            // Keep last frame's choice: halve the one that was smaller.
            .then(other.previous.cmp(&self.previous))
            .then(other.importance.total_cmp(&self.importance))
            .then(self.key.cmp(&other.key))
    }
}

impl PartialOrd for Candidate {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl PartialEq for Candidate {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}

impl Eq for Candidate {}

impl AtlasPlanner {
    /// A planner for an atlas of side `size` with tiles from `min_tile`
    /// (same rules as [`AtlasAllocator::new`]), no history, and the default
    /// hysteresis factor.
    pub fn new(size: u32, min_tile: u32) -> Result<Self, AtlasError> {
        Ok(Self {
            allocator: AtlasAllocator::new(size, min_tile)?,
            hysteresis: DEFAULT_HYSTERESIS,
            history: HashMap::new(),
        })
    }

    /// Sets the hysteresis factor `h` (see the planning rule): 1.0 means
    /// none; values below 1.0 or not finite fall back to 1.0.
    pub fn with_hysteresis(mut self, factor: f32) -> Self {
        self.hysteresis = if factor.is_finite() && factor >= 1.0 {
            factor
        } else {
            1.0
        };
        self
    }

    /// Atlas side in texels.
    pub fn atlas_size(&self) -> u32 {
        self.allocator.size()
    }

    /// Forgets last frame (e.g. after the atlas texture was recreated).
    pub fn reset(&mut self) {
        self.history.clear();
        self.allocator.reset();
    }

    /// Sizes and places a tile for every request (see the planning rule on
    /// [`AtlasPlanner`]) and remembers the result for the next frame.
    pub fn plan(&mut self, requests: &[ShadowRequest]) -> AtlasPlan {
        let atlas = self.allocator.size();
        let budget = u64::from(atlas) * u64::from(atlas);

        // 1. Wanted sizes with hysteresis.
        let mut seen = HashSet::with_capacity(requests.len());
        let mut duplicate_keys = 0;
        let mut views: Vec<Planned> = Vec::with_capacity(requests.len());
        for r in requests {
            if !seen.insert(r.key) {
                duplicate_keys += 1;
                continue;
            }
            let importance = if r.importance > 0.0 {
                r.importance
            } else {
                0.0
            };
            let min = self.allocator.tile_size_for(r.min_size).unwrap_or(atlas);
            let max = pow2_floor(r.max_size).clamp(min, atlas);
            let history = self.history.get(&r.key).copied();
            let rounded = pow2_ceil(importance, atlas);
            let wanted = match history {
                Some(h) if keeps(h.wanted, importance, self.hysteresis) => h.wanted,
                _ => rounded,
            }
            .clamp(min, max);
            views.push(Planned {
                key: r.key,
                importance,
                min,
                wanted,
                granted: wanted,
                previous: history.map_or(0, |h| h.tile.size),
            });
        }

        // 2. Drop the least important views while their minimums overflow.
        let mut dropped_keys = HashSet::new();
        let mut min_total: u64 = views.iter().map(|v| area(v.min)).sum();
        if min_total > budget {
            let mut order: Vec<usize> = (0..views.len()).collect();
            order.sort_by(|&a, &b| {
                views[a]
                    .importance
                    .total_cmp(&views[b].importance)
                    .then(views[b].key.cmp(&views[a].key))
            });
            for i in order {
                if min_total <= budget {
                    break;
                }
                min_total -= area(views[i].min);
                dropped_keys.insert(views[i].key);
            }
        }
        let dropped: Vec<u64> = views
            .iter()
            .filter(|v| dropped_keys.contains(&v.key))
            .map(|v| v.key)
            .collect();
        views.retain(|v| !dropped_keys.contains(&v.key));

        // 3. Budget: halve the largest first until the total fits.
        let mut total: u64 = views.iter().map(|v| area(v.granted)).sum();
        let wanted_total = total;
        let mut heap: BinaryHeap<Candidate> = views
            .iter()
            .enumerate()
            .filter(|(_, v)| v.granted > v.min)
            .map(|(index, v)| candidate(v, index))
            .collect();
        while total > budget {
            let Some(c) = heap.pop() else { break };
            let v = &mut views[c.index];
            total -= area(v.granted) - area(v.granted / 2);
            v.granted /= 2;
            if v.granted > v.min {
                heap.push(candidate(v, c.index));
            }
        }

        // 4. Placement.
        let (tiles, repacked) = self.place(&views);

        // History follows the placed views only; others start afresh.
        self.history.clear();
        for (v, tile) in views.iter().zip(&tiles) {
            if let Some(tile) = tile {
                self.history.insert(
                    v.key,
                    History {
                        wanted: v.wanted,
                        tile: *tile,
                    },
                );
            }
        }

        let mut placed = Vec::with_capacity(views.len());
        let mut dropped = dropped;
        let mut granted_total: u64 = 0;
        let mut scaled_down = 0;
        for (v, tile) in views.iter().zip(&tiles) {
            match tile {
                Some(t) => {
                    granted_total += t.area();
                    if t.size < v.wanted {
                        scaled_down += 1;
                    }
                    placed.push((v.key, *t));
                }
                None => dropped.push(v.key),
            }
        }
        let scale = if wanted_total == 0 {
            1.0
        } else {
            (granted_total as f64 / wanted_total as f64) as f32
        };
        AtlasPlan {
            tiles: placed,
            dropped,
            occupancy: self.allocator.occupancy(),
            scale,
            scaled_down,
            duplicate_keys,
            repacked,
        }
    }

    /// Places `views` (whose granted areas sum to at most the atlas area):
    /// the tile for each view in order and whether a fresh repack was
    /// needed. By the packing guarantee every view gets a tile; a `None` is
    /// still reported (as dropped) rather than assumed away.
    fn place(&mut self, views: &[Planned]) -> (Vec<Option<Tile>>, bool) {
        let mut tiles: Vec<Option<Tile>> = vec![None; views.len()];
        self.allocator.reset();
        // Keep last frame's tile where the size is unchanged. Last frame's
        // tiles were disjoint, so these claims cannot collide.
        for (i, v) in views.iter().enumerate() {
            if let Some(h) = self.history.get(&v.key) {
                if h.tile.size == v.granted && self.allocator.claim(h.tile) {
                    tiles[i] = Some(h.tile);
                }
            }
        }
        let mut order: Vec<usize> = (0..views.len()).filter(|&i| tiles[i].is_none()).collect();
        sort_largest_first(&mut order, views);
        let mut fits = true;
        for &i in &order {
            match self.allocator.allocate(views[i].granted) {
                Some(t) => tiles[i] = Some(t),
                None => {
                    fits = false;
                    break;
                }
            }
        }
        if fits {
            return (tiles, false);
        }

        // Fragmented by kept positions: place everything afresh.
        self.allocator.reset();
        tiles.fill(None);
        let mut order: Vec<usize> = (0..views.len()).collect();
        sort_largest_first(&mut order, views);
        for i in order {
            tiles[i] = self.allocator.allocate(views[i].granted);
        }
        (tiles, true)
    }
}

/// Whether a view that wanted side `previous` keeps it at `importance`:
/// inside `(previous / (2h), previous * h]`.
pub(super) fn keeps(previous: u32, importance: f32, h: f32) -> bool {
    let p = previous as f32;
    importance > p / (2.0 * h) && importance <= p * h
}

fn candidate(v: &Planned, index: usize) -> Candidate {
    Candidate {
        size: v.granted,
        previous: v.previous,
        importance: v.importance,
        key: v.key,
        index,
    }
}

/// Largest side first; key order among equals so placement is repeatable.
fn sort_largest_first(order: &mut [usize], views: &[Planned]) {
    order.sort_by(|&a, &b| {
        views[b]
            .granted
            .cmp(&views[a].granted)
            .then(views[a].key.cmp(&views[b].key))
    });
}

pub(super) fn area(side: u32) -> u64 {
    u64::from(side) * u64::from(side)
}

/// `value` rounded up to a power of two, at most `cap` (a power of two).
/// Values of 1 or less (and NaN) give 1.
pub(super) fn pow2_ceil(value: f32, cap: u32) -> u32 {
    if value.is_nan() || value <= 1.0 {
        return 1;
    }
    if value >= cap as f32 {
        return cap;
    }
    // value < cap <= 2^31, so the cast and the rounding cannot overflow.
    (value.ceil() as u32).next_power_of_two().min(cap)
}

/// Largest power of two `<= value` (1 for 0).
pub(super) fn pow2_floor(value: u32) -> u32 {
    if value == 0 {
        1
    } else {
        1 << (31 - value.leading_zeros())
    }
}
