//! Transient lifetimes and memory aliasing.
//!
//! A transient lives from the first to the last pass (in compiled order)
//! that uses it. Transients whose lifetimes do not overlap may share memory.
//! Placement is greedy first-fit, largest first:
//!
//! 1. sort transients by size (descending), then name, then id;
//! 2. put each into the first existing block of its kind whose memory types
//!    intersect its own, at the lowest aligned offset that overlaps no
//!    resident whose lifetime overlaps; otherwise open a new block the size
//!    of the transient.
//!
//! Images and buffers never share a block, so `bufferImageGranularity`
//! never matters between simultaneously live neighbours. A block's memory
//! type bits are the intersection of its residents'.
//!
//! When a transient takes over memory from earlier residents, its first
//! barriers must wait for their last accesses; [`Placement::takes_over`]
//! lists those residents and the barrier walk in `compile.rs` uses it.

use ash::vk;

use crate::error::GraphError;
use crate::resource::{BufferDesc, ImageDesc, ResourceId, ResourceKind};

/// Size, alignment and allowed memory types of one resource, as
/// `vkGet*MemoryRequirements` reports them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct MemoryRequirement {
    /// Bytes.
    pub size: u64,
    /// Required offset alignment (a power of two).
    pub alignment: u64,
    /// Bit `i` set: memory type `i` is allowed.
    pub type_bits: u32,
}

/// Answers memory requirements for transients. The executor implements it
/// with Vulkan queries (create a throwaway image/buffer, or
/// `vkGetDeviceImageMemoryRequirements`); tests use a fake.
pub trait MemorySizer {
    /// Requirements of an image created from `desc` with exactly `usage`.
    fn image_requirements(&self, desc: &ImageDesc, usage: vk::ImageUsageFlags)
        -> MemoryRequirement;
    /// Requirements of a buffer created from `desc` with exactly `usage`.
    fn buffer_requirements(
        &self,
        desc: &BufferDesc,
        usage: vk::BufferUsageFlags,
    ) -> MemoryRequirement;
}

/// First and last position (in compiled pass order) at which a resource is used.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Lifetime {
    /// Position of the first pass using it.
    pub first: usize,
    /// Position of the last pass using it.
    pub last: usize,
}

impl Lifetime {
    /// Whether both are alive during some pass.
    pub fn overlaps(&self, other: &Lifetime) -> bool {
        self.first <= other.last && other.first <= self.last
    }
}

/// One allocation the executor makes; transients are bound inside it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MemoryBlock {
    /// Images or buffers.
    pub kind: ResourceKind,
    /// Bytes.
    pub size: u64,
    /// Largest alignment of its residents.
    pub alignment: u64,
    /// Memory types every resident accepts.
    pub type_bits: u32,
}

/// Where one transient lives.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Placement {
    /// The transient.
    pub resource: ResourceId,
    /// Index into [`AliasPlan::blocks`].
    pub block: usize,
    /// Byte offset in the block (a multiple of the requirement's alignment).
    pub offset: u64,
    /// What the sizer reported.
    pub requirement: MemoryRequirement,
    /// When it is alive.
    pub lifetime: Lifetime,
    /// Earlier residents of overlapping memory whose last accesses its first
    /// barriers wait for (only the most recent resident of each byte range).
    pub takes_over: Vec<ResourceId>,
}

/// The memory plan for all transients that survive culling.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct AliasPlan {
    /// Allocations to make.
    pub blocks: Vec<MemoryBlock>,
    /// One per surviving transient, sorted by resource id.
    pub placements: Vec<Placement>,
    /// Sum of all transients' sizes.
    pub bytes_without_aliasing: u64,
    /// Sum of all blocks' sizes.
    pub bytes_with_aliasing: u64,
    /// The difference.
    pub bytes_saved: u64,
}

impl AliasPlan {
    /// The placement of a transient, if it survived culling.
    pub fn placement(&self, id: ResourceId) -> Option<&Placement> {
        self.placements
            .binary_search_by_key(&id, |p| p.resource)
            .ok()
            .map(|i| &self.placements[i])
    }
}

/// A transient to place.
pub(crate) struct Candidate<'n> {
    pub id: ResourceId,
    pub name: &'n str,
    pub kind: ResourceKind,
    pub lifetime: Lifetime,
    pub requirement: MemoryRequirement,
}

/// Larger requirements are rejected as nonsense.
const MAX_RESOURCE_BYTES: u64 = 1 << 48;

/// Rejects requirements the placement arithmetic cannot use.
pub(crate) fn check_requirement(name: &str, r: &MemoryRequirement) -> Result<(), GraphError> {
    let reason = if r.size == 0 {
        "size is 0"
    } else if r.size > MAX_RESOURCE_BYTES {
        // Keeps every offset + size sum far from overflow.
        "size is over 2^48 bytes"
    } else if !r.alignment.is_power_of_two() {
        "alignment is not a power of two"
    } else if r.type_bits == 0 {
        "no memory type allowed"
    } else {
        return Ok(());
    };
    Err(GraphError::InvalidMemoryRequirement {
        resource: name.to_owned(),
        reason: reason.to_owned(),
    })
}

fn align_up(x: u64, alignment: u64) -> u64 {
    x.div_ceil(alignment) * alignment
}

/// Places the candidates (see module docs). With `alias == false` every
/// transient gets its own block.
pub(crate) fn plan(mut candidates: Vec<Candidate<'_>>, alias: bool) -> AliasPlan {
    // Ids are unique, so the order is total and an unstable sort is deterministic.
    candidates.sort_unstable_by(|a, b| {
        b.requirement
            .size
            .cmp(&a.requirement.size)
            .then_with(|| a.name.cmp(b.name))
            .then_with(|| a.id.cmp(&b.id))
    });

    let mut blocks: Vec<MemoryBlock> = Vec::new();
    // Residents per block, with their lifetimes and byte spans.
    let mut residents: Vec<Vec<Span>> = Vec::new();
    let mut placed: Vec<(usize, u64)> = vec![(0, 0); candidates.len()];
    let mut spans: Vec<(u64, u64)> = Vec::new();

    for (ci, c) in candidates.iter().enumerate() {
        let req = c.requirement;
        let mut spot = None;
        if alias {
            for (bi, block) in blocks.iter().enumerate() {
                if block.kind != c.kind || block.type_bits & req.type_bits == 0 {
                    continue;
                }
                // Byte spans of residents alive at the same time, by offset.
                spans.clear();
                spans.extend(
                    residents[bi]
                        .iter()
                        .filter(|r| r.lifetime.overlaps(&c.lifetime))
                        .map(|r| (r.start, r.end)),
                );
                spans.sort_unstable();
                let mut offset = 0;
                for &(start, end) in &spans {
                    if offset + req.size <= start {
                        break;
                    }
                    offset = offset.max(align_up(end, req.alignment));
                }
                if offset + req.size <= block.size {
                    spot = Some((bi, offset));
                    break;
                }
            }
        }
        let (bi, offset) = spot.unwrap_or_else(|| {
            blocks.push(MemoryBlock {
                kind: c.kind,
                size: req.size,
                alignment: req.alignment,
                type_bits: req.type_bits,
            });
            residents.push(Vec::new());
            (blocks.len() - 1, 0)
        });
        let block = &mut blocks[bi];
        block.type_bits &= req.type_bits;
        block.alignment = block.alignment.max(req.alignment);
        residents[bi].push(Span {
            id: c.id,
            lifetime: c.lifetime,
            start: offset,
            end: offset + req.size,
        });
        placed[ci] = (bi, offset);
    }

    // Per block, its residents sorted by death, so the residents that died
    // before a transient was born are a prefix.
    for block in &mut residents {
        block.sort_unstable_by_key(|s| (s.lifetime.last, s.id));
    }
    let mut scratch = Vec::new();
    let mut placements: Vec<Placement> = candidates
        .iter()
        .enumerate()
        .map(|(ci, c)| {
            let (block, offset) = placed[ci];
            Placement {
                resource: c.id,
                block,
                offset,
                requirement: c.requirement,
                lifetime: c.lifetime,
                takes_over: takes_over(c, offset, &residents[block], &mut scratch),
            }
        })
        .collect();
    placements.sort_unstable_by_key(|p| p.resource);

    let bytes_without_aliasing = candidates.iter().map(|c| c.requirement.size).sum();
    let bytes_with_aliasing = blocks.iter().map(|b| b.size).sum();
    AliasPlan {
        blocks,
        placements,
        bytes_without_aliasing,
        bytes_with_aliasing,
        bytes_saved: bytes_without_aliasing - bytes_with_aliasing,
    }
}

/// A resident of a block: who, when, and which bytes.
#[derive(Clone, Copy)]
struct Span {
    id: ResourceId,
    lifetime: Lifetime,
    start: u64,
    end: u64,
}

/// Earlier residents of the same block sharing bytes with candidate `me`
/// (placed at `offset`), minus those whose shared bytes later residents
/// fully re-cover (their barriers already waited for them, so the chain of
/// dependencies holds). `residents` is the block's, sorted by death;
/// `covered` is scratch space, reused across calls.
///
/// Two residents that share bytes are never alive at once, so one that died
/// later was also born after the other died: walking the dead from the most
/// recent death back, the bytes seen so far are exactly those re-covered,
/// and the walk stops once all of `me`'s bytes are.
fn takes_over(
    me: &Candidate<'_>,
    offset: u64,
    residents: &[Span],
    covered: &mut Vec<(u64, u64)>,
) -> Vec<ResourceId> {
    let (my_start, my_end) = (offset, offset + me.requirement.size);
    let dead = residents.partition_point(|r| r.lifetime.last < me.lifetime.first);
    // Disjoint, sorted byte ranges of `me` that a later resident holds.
    covered.clear();
    let mut ids = Vec::new();
    for r in residents[..dead].iter().rev() {
        let (start, end) = (r.start.max(my_start), r.end.min(my_end));
        if start >= end || covers(covered, start, end) {
            continue;
        }
        ids.push(r.id);
        add_range(covered, start, end);
        if covered.first() == Some(&(my_start, my_end)) {
            break;
        }
    }
    ids.sort();
    ids
}

/// Whether the sorted, disjoint, merged `ranges` contain all of `start..end`.
fn covers(ranges: &[(u64, u64)], start: u64, end: u64) -> bool {
    let i = ranges.partition_point(|&(_, e)| e < end);
    ranges.get(i).is_some_and(|&(s, e)| s <= start && end <= e)
}

/// Adds `start..end` to the sorted, disjoint `ranges`, merging neighbours
/// that touch or overlap it.
fn add_range(ranges: &mut Vec<(u64, u64)>, start: u64, end: u64) {
    let first = ranges.partition_point(|&(_, e)| e < start);
    let last = ranges.partition_point(|&(s, _)| s <= end);
    let merged = ranges[first..last]
        .iter()
        .fold((start, end), |(s, e), &(rs, re)| (s.min(rs), e.max(re)));
    ranges.splice(first..last, [merged]);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cand(id: u32, size: u64, first: usize, last: usize, type_bits: u32) -> Candidate<'static> {
        Candidate {
            id: ResourceId(id),
            name: ["a", "b", "c", "d", "e"][id as usize],
            kind: ResourceKind::Image,
            lifetime: Lifetime { first, last },
            requirement: MemoryRequirement {
                size,
                alignment: 256,
                type_bits,
            },
        }
    }

    /// `takes_over` lists, for each byte of a transient, the resident that
    /// held it last before it (checked by brute force per 256-byte unit on
    /// random plans), and nothing else.
    #[test]
    fn takes_over_names_the_last_holder_of_every_byte() {
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = |n: u64| {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed % n
        };
        for _ in 0..300 {
            let count = 2 + next(10) as u32;
            let candidates: Vec<Candidate<'static>> = (0..count)
                .map(|id| {
                    let first = next(12) as usize;
                    Candidate {
                        id: ResourceId(id),
                        name: "t",
                        kind: ResourceKind::Image,
                        lifetime: Lifetime {
                            first,
                            last: first + next(4) as usize,
                        },
                        requirement: MemoryRequirement {
                            size: 256 * (1 + next(6)),
                            alignment: 256,
                            type_bits: 1,
                        },
                    }
                })
                .collect();
            let p = plan(candidates, true);
            for me in &p.placements {
                let mut expected: Vec<ResourceId> = (me.offset..me.offset + me.requirement.size)
                    .step_by(256)
                    .filter_map(|unit| {
                        p.placements
                            .iter()
                            .filter(|r| {
                                r.block == me.block
                                    && r.lifetime.last < me.lifetime.first
                                    && r.offset <= unit
                                    && unit < r.offset + r.requirement.size
                            })
                            .max_by_key(|r| r.lifetime.last)
                            .map(|r| r.resource)
                    })
                    .collect();
                expected.sort();
                expected.dedup();
                assert_eq!(me.takes_over, expected, "{p:#?}");
            }
        }
    }

    #[test]
    fn disjoint_lifetimes_share_overlapping_do_not() {
        let p = plan(
            vec![
                cand(0, 1000, 0, 1, 1),
                cand(1, 800, 2, 3, 1),
                cand(2, 500, 1, 2, 1),
            ],
            true,
        );
        // a (1000) opens block 0; b (800) is alive after a: offset 0;
        // c overlaps both in time: no room in block 0 -> new block.
        assert_eq!(p.placement(ResourceId(0)).unwrap().offset, 0);
        let b = p.placement(ResourceId(1)).unwrap();
        assert_eq!((b.block, b.offset), (0, 0));
        assert_eq!(b.takes_over, vec![ResourceId(0)]);
        assert_eq!(p.placement(ResourceId(2)).unwrap().block, 1);
        assert_eq!(p.bytes_without_aliasing, 2300);
        assert_eq!(p.bytes_with_aliasing, 1500);
        assert_eq!(p.bytes_saved, 800);
    }

    #[test]
    fn packs_beside_live_residents_with_alignment() {
        // a dies before b and c are born; b and c live together and fit
        // side by side in a's block.
        let p = plan(
            vec![
                cand(0, 1000, 0, 0, 1),
                cand(1, 300, 1, 2, 1),
                cand(2, 300, 1, 2, 1),
            ],
            true,
        );
        let b = p.placement(ResourceId(1)).unwrap();
        let c = p.placement(ResourceId(2)).unwrap();
        assert_eq!((b.block, b.offset), (0, 0));
        // c is alive with b: placed after it, aligned to 256.
        assert_eq!((c.block, c.offset), (0, 512));
        assert_eq!(p.blocks.len(), 1);
    }

    #[test]
    fn incompatible_types_do_not_share() {
        let p = plan(
            vec![cand(0, 1000, 0, 0, 0b01), cand(1, 1000, 1, 1, 0b10)],
            true,
        );
        assert_eq!(p.blocks.len(), 2);
        assert_eq!(p.bytes_saved, 0);
    }

    #[test]
    fn type_bits_narrow_to_the_intersection() {
        let p = plan(
            vec![cand(0, 1000, 0, 0, 0b011), cand(1, 1000, 1, 1, 0b110)],
            true,
        );
        assert_eq!(p.blocks.len(), 1);
        assert_eq!(p.blocks[0].type_bits, 0b010);
    }

    #[test]
    fn takeover_keeps_only_the_latest_resident() {
        let p = plan(
            vec![
                cand(0, 1000, 0, 0, 1),
                cand(1, 1000, 1, 1, 1),
                cand(2, 1000, 2, 2, 1),
            ],
            true,
        );
        assert_eq!(
            p.placement(ResourceId(2)).unwrap().takes_over,
            vec![ResourceId(1)]
        );
    }

    #[test]
    fn no_aliasing_option() {
        let p = plan(vec![cand(0, 1000, 0, 0, 1), cand(1, 800, 1, 1, 1)], false);
        assert_eq!(p.blocks.len(), 2);
        assert!(p.placements.iter().all(|p| p.takes_over.is_empty()));
    }
}
