//! Tests of the allocator and the planner: packing, merging, hysteresis
//! and placement on random request sequences.

use super::planner::{area, keeps, pow2_ceil, pow2_floor};
use super::*;

/// xorshift64*: a tiny deterministic PRNG so tests need no crate.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

fn overlaps(a: &Tile, b: &Tile) -> bool {
    a.x < b.x + b.size && b.x < a.x + a.size && a.y < b.y + b.size && b.y < a.y + a.size
}

/// Live tiles and free blocks together tile the atlas exactly, and every
/// block is aligned and inside.
fn check_invariants(a: &AtlasAllocator) {
    let mut blocks: Vec<Tile> = a.allocated.iter().copied().collect();
    for (level, set) in a.free.iter().enumerate() {
        let size = a.size >> level;
        blocks.extend(set.iter().map(|&(y, x)| Tile { x, y, size }));
    }
    let mut area_sum = 0;
    for (i, t) in blocks.iter().enumerate() {
        assert!(a.is_valid_block(*t), "bad block {t:?}");
        area_sum += t.area();
        for u in &blocks[i + 1..] {
            assert!(!overlaps(t, u), "{t:?} overlaps {u:?}");
        }
    }
    assert_eq!(area_sum, a.total_texels());
    let live: u64 = a.allocated.iter().map(Tile::area).sum();
    assert_eq!(live, a.allocated_texels);
    assert_eq!(a.free_texels(), a.total_texels() - live);
}

/// Whether some aligned `s×s` block touches no live tile.
fn free_aligned_block_exists(a: &AtlasAllocator, s: u32) -> bool {
    let n = a.size / s;
    (0..n).any(|by| {
        (0..n).any(|bx| {
            let block = Tile {
                x: bx * s,
                y: by * s,
                size: s,
            };
            !a.allocated.iter().any(|t| overlaps(t, &block))
        })
    })
}

fn assert_plan_valid(plan: &AtlasPlan, atlas: u32) {
    let mut sum = 0;
    for (i, (_, t)) in plan.tiles.iter().enumerate() {
        assert!(t.size.is_power_of_two());
        assert_eq!(t.x % t.size, 0);
        assert_eq!(t.y % t.size, 0);
        assert!(t.x + t.size <= atlas && t.y + t.size <= atlas);
        sum += t.area();
        for (_, u) in &plan.tiles[i + 1..] {
            assert!(!overlaps(t, u), "{t:?} overlaps {u:?}");
        }
    }
    assert!(sum <= u64::from(atlas) * u64::from(atlas));
}

#[test]
fn new_validates_sizes() {
    assert_eq!(
        AtlasAllocator::new(1000, 16).unwrap_err(),
        AtlasError::SizeNotPowerOfTwo(1000)
    );
    assert_eq!(
        AtlasAllocator::new(0, 16).unwrap_err(),
        AtlasError::SizeNotPowerOfTwo(0)
    );
    assert_eq!(
        AtlasAllocator::new(1024, 24).unwrap_err(),
        AtlasError::MinTileNotPowerOfTwo(24)
    );
    assert_eq!(
        AtlasAllocator::new(1024, 2).unwrap_err(),
        AtlasError::MinTileTooSmall(2)
    );
    assert_eq!(
        AtlasAllocator::new(1024, 2048).unwrap_err(),
        AtlasError::MinTileTooLarge {
            min_tile: 2048,
            size: 1024
        }
    );
    let a = AtlasAllocator::new(1 << 31, 4).unwrap();
    assert_eq!(a.largest_free(), 1 << 31);
    assert!(AtlasPlanner::new(1000, 16).is_err());
}

#[test]
fn allocate_rounds_and_rejects() {
    let mut a = AtlasAllocator::new(1024, 32).unwrap();
    assert_eq!(a.allocate(0).unwrap().size, 32);
    assert_eq!(a.allocate(5).unwrap().size, 32);
    assert_eq!(a.allocate(33).unwrap().size, 64);
    assert_eq!(a.allocate(512).unwrap().size, 512);
    assert!(a.allocate(1025).is_none());
    assert!(a.allocate(u32::MAX).is_none());
    assert!(a.allocate(1024).is_none(), "atlas is partly used");
    check_invariants(&a);
}

#[test]
fn free_rejects_unknown_and_double_free() {
    let mut a = AtlasAllocator::new(256, 16).unwrap();
    let t = a.allocate(64).unwrap();
    let bogus = Tile {
        x: 64,
        y: 0,
        size: 64,
    };
    assert_eq!(a.free(bogus), Err(AtlasError::NotAllocated(bogus)));
    assert_eq!(a.free(t), Ok(()));
    assert_eq!(a.free(t), Err(AtlasError::NotAllocated(t)));
    check_invariants(&a);
    assert_eq!(a.largest_free(), 256);
}

#[test]
fn claim_takes_exact_free_blocks_only() {
    let mut a = AtlasAllocator::new(256, 16).unwrap();
    let t = Tile {
        x: 96,
        y: 160,
        size: 32,
    };
    assert!(a.claim(t));
    assert!(!a.claim(t), "already live");
    assert!(
        !a.claim(Tile {
            x: 64,
            y: 128,
            size: 64
        }),
        "overlaps a live tile"
    );
    assert!(
        !a.claim(Tile {
            x: 8,
            y: 0,
            size: 16
        }),
        "misaligned"
    );
    assert!(
        !a.claim(Tile {
            x: 0,
            y: 0,
            size: 8
        }),
        "below min_tile"
    );
    assert!(
        !a.claim(Tile {
            x: 256,
            y: 0,
            size: 16
        }),
        "outside"
    );
    assert!(
        !a.claim(Tile {
            x: 0,
            y: 0,
            size: 24
        }),
        "not a power of two"
    );
    check_invariants(&a);
    assert!(a.claim(Tile {
        x: 128,
        y: 0,
        size: 128
    }));
    check_invariants(&a);
    a.free(t).unwrap();
    a.free(Tile {
        x: 128,
        y: 0,
        size: 128,
    })
    .unwrap();
    assert_eq!(a.largest_free(), 256);
}

#[test]
fn random_churn_never_overlaps() {
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let mut a = AtlasAllocator::new(512, 16).unwrap();
    let mut live: Vec<Tile> = Vec::new();
    for step in 0..4000 {
        if live.is_empty() || rng.below(100) < 55 {
            let s = 16u32 << rng.below(5);
            match a.allocate(s) {
                Some(t) => {
                    assert_eq!(t.size, s);
                    assert!(live.iter().all(|u| !overlaps(&t, u)), "step {step}: {t:?}");
                    live.push(t);
                }
                // Buddy property: failure means no aligned free block.
                None => assert!(!free_aligned_block_exists(&a, s), "step {step}: {s}"),
            }
        } else {
            let i = rng.below(live.len() as u64) as usize;
            a.free(live.swap_remove(i)).unwrap();
        }
        if step % 97 == 0 {
            check_invariants(&a);
        }
    }
    check_invariants(&a);
}

#[test]
fn freeing_everything_merges_back() {
    let mut rng = Rng(12345);
    let mut a = AtlasAllocator::new(1024, 16).unwrap();
    let mut live: Vec<Tile> = Vec::new();
    for _ in 0..20 {
        for _ in 0..200 {
            if rng.below(3) != 0 {
                if let Some(t) = a.allocate(16 << rng.below(6)) {
                    live.push(t);
                }
            } else if !live.is_empty() {
                let i = rng.below(live.len() as u64) as usize;
                a.free(live.swap_remove(i)).unwrap();
            }
        }
        // Free in random order; the tree must fold back to one block.
        while !live.is_empty() {
            let i = rng.below(live.len() as u64) as usize;
            a.free(live.swap_remove(i)).unwrap();
        }
        assert_eq!(a.largest_free(), 1024);
        assert_eq!(a.free_texels(), 1024 * 1024);
        assert_eq!(a.free.iter().map(BTreeSet::len).sum::<usize>(), 1);
        let full = a.allocate(1024).unwrap();
        assert_eq!(
            full,
            Tile {
                x: 0,
                y: 0,
                size: 1024
            }
        );
        assert_eq!(a.occupancy(), 1.0);
        a.free(full).unwrap();
    }
}

#[test]
fn largest_first_packs_any_multiset_within_area() {
    let mut rng = Rng(0xDEAD_BEEF);
    let size = 1024u32;
    let budget = u64::from(size) * u64::from(size);
    for round in 0..300 {
        let mut sizes = Vec::new();
        let mut total = 0u64;
        loop {
            let s = 16u32 << rng.below(7);
            if total + area(s) > budget {
                break;
            }
            total += area(s);
            sizes.push(s);
        }
        // Every other round, top up with minimum tiles to exactly S².
        if round % 2 == 0 {
            while total < budget {
                sizes.push(16);
                total += area(16);
            }
        }
        sizes.sort_unstable_by(|a, b| b.cmp(a));
        let mut a = AtlasAllocator::new(size, 16).unwrap();
        for &s in &sizes {
            assert!(a.allocate(s).is_some(), "round {round}: {s} of {sizes:?}");
        }
        if round % 2 == 0 {
            assert_eq!(a.free_texels(), 0);
        }
        if round % 50 == 0 {
            check_invariants(&a);
        }
    }
}

#[test]
fn inner_rect_and_uv() {
    let t = Tile {
        x: 256,
        y: 512,
        size: 128,
    };
    assert_eq!(
        t.inner(),
        TileRect {
            x: 257,
            y: 513,
            width: 126,
            height: 126
        }
    );
    let uv = t.uv_rect(1024);
    let expect = [
        257.0 / 1024.0,
        513.0 / 1024.0,
        126.0 / 1024.0,
        126.0 / 1024.0,
    ];
    for (u, e) in uv.iter().zip(expect) {
        assert!((u - e).abs() < 1e-7, "{uv:?}");
    }
    // light uv 0 and 1 land on the inner rect's edges, in texels.
    assert!((uv[0] * 1024.0 - 257.0).abs() < 1e-4);
    assert!(((uv[0] + uv[2]) * 1024.0 - 383.0).abs() < 1e-4);
    let c = t.clamp_uv_rect(1024, 2.5);
    let expect = [
        259.5 / 1024.0,
        515.5 / 1024.0,
        380.5 / 1024.0,
        636.5 / 1024.0,
    ];
    for (u, e) in c.iter().zip(expect) {
        assert!((u - e).abs() < 1e-7, "{c:?}");
    }
    // Huge radius collapses to the centre; negative or NaN means none.
    let c = t.clamp_uv_rect(1024, 1e9);
    assert!((c[0] - c[2]).abs() < 1e-7 && (c[1] - c[3]).abs() < 1e-7);
    assert_eq!(t.clamp_uv_rect(1024, f32::NAN), t.clamp_uv_rect(1024, 0.0));
    assert_eq!(t.uv_rect(0), [0.0; 4]);
    // Inner rects of neighbouring tiles never touch.
    let n = Tile {
        x: 384,
        y: 512,
        size: 128,
    };
    assert!(t.inner().x + t.inner().width < n.inner().x);
}

#[test]
fn pow2_helpers() {
    assert_eq!(pow2_ceil(f32::NAN, 1024), 1);
    assert_eq!(pow2_ceil(-3.0, 1024), 1);
    assert_eq!(pow2_ceil(500.0, 1024), 512);
    assert_eq!(pow2_ceil(512.0, 1024), 512);
    assert_eq!(pow2_ceil(512.5, 1024), 1024);
    assert_eq!(pow2_ceil(f32::INFINITY, 1024), 1024);
    assert_eq!(pow2_ceil(1e30, 1 << 31), 1 << 31);
    assert_eq!(pow2_floor(0), 1);
    assert_eq!(pow2_floor(1000), 512);
    assert_eq!(pow2_floor(u32::MAX), 1 << 31);
}

#[test]
fn plan_without_pressure_grants_wanted_sizes() {
    let mut p = AtlasPlanner::new(2048, 16).unwrap();
    let plan = p.plan(&[
        ShadowRequest::new(1, 500.0),
        ShadowRequest::new(2, 1024.0),
        ShadowRequest::new(3, 3.0),
        ShadowRequest::new(4, 1e12),
    ]);
    assert_eq!(plan.tile(1).unwrap().size, 512);
    assert_eq!(plan.tile(2).unwrap().size, 1024);
    assert_eq!(plan.tile(3).unwrap().size, 16, "clamped up to min_tile");
    // 2048² alone fills the atlas, so the budget halves it once.
    assert_eq!(plan.tile(4).unwrap().size, 1024);
    assert_eq!(plan.scaled_down, 1);
    assert!(plan.dropped.is_empty());
    assert_plan_valid(&plan, 2048);
}

#[test]
fn budget_scales_down_and_keeps_every_request() {
    let mut p = AtlasPlanner::new(1024, 16).unwrap();
    // Wanted area is 20 × 1024², twenty times the atlas.
    let reqs: Vec<ShadowRequest> = (0..20)
        .map(|k| ShadowRequest::new(k, 1024.0 + k as f32))
        .collect();
    let plan = p.plan(&reqs);
    assert_eq!(plan.tiles.len(), 20);
    assert!(plan.dropped.is_empty());
    assert_eq!(plan.scaled_down, 20);
    assert_plan_valid(&plan, 1024);
    // Halving largest first never leaves two tiles more than 2× apart
    // when they wanted the same size.
    let sizes: Vec<u32> = plan.tiles.iter().map(|(_, t)| t.size).collect();
    let (lo, hi) = (sizes.iter().min().unwrap(), sizes.iter().max().unwrap());
    assert!(hi / lo <= 2, "{sizes:?}");
    // The more important views keep the larger tiles.
    assert!(plan.tile(19).unwrap().size >= plan.tile(0).unwrap().size);
    // Halving by one step at a time wastes less than 3/4 of the atlas.
    assert!(plan.occupancy > 0.25, "{}", plan.occupancy);
    assert!(plan.scale < 0.1 && plan.scale > 0.0);
}

#[test]
fn min_and_max_sizes_are_honoured() {
    let mut p = AtlasPlanner::new(1024, 16).unwrap();
    let plan = p.plan(&[
        ShadowRequest {
            key: 1,
            importance: 10.0,
            min_size: 100,
            max_size: 4096,
        },
        ShadowRequest {
            key: 2,
            importance: 900.0,
            min_size: 0,
            max_size: 300,
        },
        ShadowRequest {
            key: 3,
            importance: 900.0,
            min_size: 512,
            max_size: 64,
        },
    ]);
    assert_eq!(plan.tile(1).unwrap().size, 128, "importance below min_size");
    assert_eq!(plan.tile(2).unwrap().size, 256, "max_size rounds down");
    assert_eq!(plan.tile(3).unwrap().size, 512, "max below min is raised");
    assert_plan_valid(&plan, 1024);
}

#[test]
fn drops_least_important_only_when_minimums_overflow() {
    let mut p = AtlasPlanner::new(1024, 16).unwrap();
    // Five views that each need at least 512²: only four fit.
    let reqs: Vec<ShadowRequest> = (0..5)
        .map(|k| ShadowRequest {
            key: k,
            importance: [900.0, 100.0, 800.0, 700.0, 600.0][k as usize],
            min_size: 512,
            max_size: 1024,
        })
        .collect();
    let plan = p.plan(&reqs);
    assert_eq!(plan.dropped, vec![1]);
    assert_eq!(plan.tiles.len(), 4);
    assert!(plan.tiles.iter().all(|(_, t)| t.size == 512));
    assert_eq!(plan.occupancy, 1.0);
    assert_plan_valid(&plan, 1024);
}

#[test]
fn duplicate_keys_are_ignored() {
    let mut p = AtlasPlanner::new(1024, 16).unwrap();
    let plan = p.plan(&[ShadowRequest::new(7, 256.0), ShadowRequest::new(7, 512.0)]);
    assert_eq!(plan.tiles.len(), 1);
    assert_eq!(plan.tile(7).unwrap().size, 256);
    assert_eq!(plan.duplicate_keys, 1);
}

#[test]
fn hysteresis_holds_size_across_boundary_wobble() {
    let mut p = AtlasPlanner::new(4096, 16).unwrap();
    let others = [
        ShadowRequest::new(10, 300.0),
        ShadowRequest::new(11, 1000.0),
    ];
    let mut first = None;
    for frame in 0..100 {
        let importance = if frame % 2 == 0 { 500.0 } else { 530.0 };
        let mut reqs = vec![ShadowRequest::new(1, importance)];
        reqs.extend_from_slice(&others);
        let plan = p.plan(&reqs);
        let t = plan.tile(1).unwrap();
        assert_eq!(t.size, 512, "frame {frame}");
        // Same size, so the same place too.
        assert_eq!(*first.get_or_insert(t), t, "frame {frame}");
        assert!(!plan.repacked);
    }
    // A real change does resize, both ways.
    let plan = p.plan(&[ShadowRequest::new(1, 2000.0)]);
    assert_eq!(plan.tile(1).unwrap().size, 2048);
    let plan = p.plan(&[ShadowRequest::new(1, 1700.0)]);
    assert_eq!(plan.tile(1).unwrap().size, 2048, "inside the keep band");
    let plan = p.plan(&[ShadowRequest::new(1, 100.0)]);
    assert_eq!(plan.tile(1).unwrap().size, 128);
}

#[test]
fn hysteresis_band_edges() {
    let h = DEFAULT_HYSTERESIS;
    assert!(keeps(512, 640.0, h));
    assert!(!keeps(512, 641.0, h));
    assert!(keeps(512, 205.0, h));
    assert!(!keeps(512, 204.8, h));
    // Right after a change the new size is inside its own band.
    for i in [3.0f32, 100.0, 257.0, 700.0, 5000.0] {
        assert!(keeps(pow2_ceil(i, 1 << 20), i, h));
    }
    let mut p = AtlasPlanner::new(4096, 16).unwrap().with_hysteresis(1.0);
    p.plan(&[ShadowRequest::new(1, 500.0)]);
    assert_eq!(
        p.plan(&[ShadowRequest::new(1, 530.0)])
            .tile(1)
            .unwrap()
            .size,
        1024
    );
    let p = AtlasPlanner::new(4096, 16)
        .unwrap()
        .with_hysteresis(f32::NAN);
    assert_eq!(p.hysteresis, 1.0);
}

#[test]
fn budget_choice_is_stable_when_importances_cross() {
    // Two pinned 512 views and a pinned 256 view leave room for only one
    // of views 1 and 2 at 512: the other halves. Their importances cross
    // every frame; which one halves must not flip.
    let pinned = |key, size| ShadowRequest {
        key,
        importance: 1.0,
        min_size: size,
        max_size: size,
    };
    let mut p = AtlasPlanner::new(1024, 16).unwrap();
    let mut first = None;
    for frame in 0..50 {
        let (a, b) = if frame % 2 == 0 {
            (500.0, 505.0)
        } else {
            (505.0, 500.0)
        };
        let plan = p.plan(&[
            ShadowRequest::new(1, a),
            ShadowRequest::new(2, b),
            pinned(3, 512),
            pinned(4, 512),
            pinned(5, 256),
        ]);
        assert_plan_valid(&plan, 1024);
        assert_eq!(plan.scaled_down, 1);
        let now: Vec<Tile> = plan.tiles.iter().map(|&(_, t)| t).collect();
        assert_eq!(*first.get_or_insert(now.clone()), now, "frame {frame}");
    }
}

#[test]
fn best_fit_keeps_large_blocks_whole() {
    let mut a = AtlasAllocator::new(256, 16).unwrap();
    for _ in 0..4 {
        let t = a.allocate(16).unwrap();
        assert!(t.x < 32 && t.y < 32, "{t:?} left the first 32 block");
    }
    for _ in 0..3 {
        assert_eq!(a.allocate(128).unwrap().size, 128);
    }
    check_invariants(&a);
}

#[test]
fn unchanged_views_keep_positions() {
    let mut p = AtlasPlanner::new(1024, 16).unwrap();
    let reqs: Vec<ShadowRequest> = (0..8).map(|k| ShadowRequest::new(k, 256.0)).collect();
    let before = p.plan(&reqs);
    // Remove one view, add another of the same size.
    let mut next: Vec<ShadowRequest> = reqs.iter().copied().filter(|r| r.key != 3).collect();
    next.push(ShadowRequest::new(100, 200.0));
    let after = p.plan(&next);
    assert!(!after.repacked);
    for k in (0..8).filter(|&k| k != 3) {
        assert_eq!(before.tile(k), after.tile(k), "view {k} moved");
    }
    assert_plan_valid(&after, 1024);
}

#[test]
fn fragmented_positions_trigger_a_repack() {
    let mut p = AtlasPlanner::new(1024, 16).unwrap();
    let reqs: Vec<ShadowRequest> = (0..16).map(|k| ShadowRequest::new(k, 256.0)).collect();
    let first = p.plan(&reqs);
    // Keep one 256 tile in each 512 quadrant: no 512 block stays free.
    let keep: Vec<u64> = (0..4)
        .map(|q| {
            let (qx, qy) = ((q % 2) * 512, (q / 2) * 512);
            first
                .tiles
                .iter()
                .find(|(_, t)| t.x / 512 * 512 == qx && t.y / 512 * 512 == qy)
                .map(|&(k, _)| k)
                .unwrap()
        })
        .collect();
    let mut next: Vec<ShadowRequest> = keep.iter().map(|&k| ShadowRequest::new(k, 256.0)).collect();
    next.push(ShadowRequest::new(99, 512.0));
    let plan = p.plan(&next);
    assert!(plan.repacked);
    assert_eq!(plan.tiles.len(), 5);
    assert!(plan.dropped.is_empty());
    assert_eq!(plan.tile(99).unwrap().size, 512);
    assert_plan_valid(&plan, 1024);
    // The frame after is settled again: nothing moves.
    let again = p.plan(&next);
    assert!(!again.repacked);
    assert_eq!(again.tiles, plan.tiles);
}

#[test]
fn random_plans_are_valid() {
    let mut rng = Rng(77);
    let mut p = AtlasPlanner::new(2048, 32).unwrap();
    for frame in 0..200 {
        let n = rng.below(60) as usize;
        let reqs: Vec<ShadowRequest> = (0..n)
            .map(|i| ShadowRequest {
                key: rng.below(80),
                importance: rng.below(4000) as f32,
                min_size: if i % 5 == 0 { 128 } else { 0 },
                max_size: if i % 7 == 0 { 512 } else { u32::MAX },
            })
            .collect();
        let plan = p.plan(&reqs);
        assert_plan_valid(&plan, 2048);
        let unique: HashSet<u64> = reqs.iter().map(|r| r.key).collect();
        assert_eq!(
            plan.tiles.len() + plan.dropped.len(),
            unique.len(),
            "frame {frame}"
        );
        assert_eq!(plan.duplicate_keys, n - unique.len());
        assert!(plan.dropped.is_empty(), "minimums always fit here");
        assert!((0.0..=1.0).contains(&plan.occupancy));
        assert!(plan.scale > 0.0 && plan.scale <= 1.0);
    }
}

#[test]
fn typical_frame_fits_8192_atlas() {
    let mut p = AtlasPlanner::new(8192, 32).unwrap();
    let mut reqs = Vec::new();
    // 4 directional cascades (light 0).
    for c in 0..4 {
        reqs.push(ShadowRequest {
            key: c,
            importance: 2048.0,
            min_size: 512,
            max_size: 4096,
        });
    }
    // 32 spot lights of varied importance (lights 1..=32).
    for l in 1..=32u64 {
        let importance = [1024.0, 700.0, 400.0, 200.0][(l % 4) as usize];
        reqs.push(ShadowRequest {
            key: l * 8,
            importance,
            min_size: 64,
            max_size: 2048,
        });
    }
    // 2 point lights, six faces each (lights 33, 34).
    for l in 33..=34u64 {
        for f in 0..6 {
            reqs.push(ShadowRequest {
                key: l * 8 + f,
                importance: 500.0,
                min_size: 64,
                max_size: 1024,
            });
        }
    }
    assert_eq!(reqs.len(), 48);
    let plan = p.plan(&reqs);
    assert_plan_valid(&plan, 8192);
    assert_eq!(plan.tiles.len(), 48);
    assert!(plan.dropped.is_empty());
    assert_eq!(plan.scaled_down, 0);
    for c in 0..4 {
        assert_eq!(plan.tile(c).unwrap().size, 2048);
    }
    assert_eq!(plan.tile(8).unwrap().size, 1024);
    assert_eq!(plan.tile(33 * 8).unwrap().size, 512);
    assert!(
        plan.occupancy > 0.3 && plan.occupancy <= 1.0,
        "{}",
        plan.occupancy
    );

    // Twice the resolution everywhere overflows: scaled down, none lost.
    let doubled: Vec<ShadowRequest> = reqs
        .iter()
        .map(|r| ShadowRequest {
            importance: r.importance * 2.0,
            ..*r
        })
        .collect();
    let plan = p.plan(&doubled);
    assert_plan_valid(&plan, 8192);
    assert_eq!(plan.tiles.len(), 48);
    assert!(plan.scaled_down > 0);
    assert!(plan.occupancy > 0.75, "{}", plan.occupancy);
    assert!(plan.tiles.iter().all(|(_, t)| t.size >= 64));
}
