//! Reusing last frame's compiled plan.
//!
//! Most frames declare the same graph as the frame before: the same
//! passes, resources and accesses, only with new record closures (and
//! perhaps another swapchain image imported). Compiling such a graph again
//! would give the same plan, so [`Graph::compile_reusing`] keeps the plan
//! of the last compile in a [`PlanCache`] and, when the new graph's
//! [`Graph::structure_hash`] matches, hands out that plan with the new
//! closures and imported handles in place of culling, ordering, aliasing
//! and barrier derivation.
//!
//! The hash covers everything compiling reads: every resource's name,
//! description and import states (not the raw handle), every pass's name,
//! side-effect flag and accesses in declaration order (resource, range,
//! access kind), the outputs, and the compile options. The memory sizer
//! is assumed to answer the same for the same description and usage, which
//! holds for one device. A graph with a declaration error is always
//! compiled, so its error is reported.
//!
//! The hash is only the fast path: a 64-bit hash can collide, and a
//! collision would hand a frame another graph's barriers and aliasing. So
//! the cache also keeps an owned copy of the structure it hashed, and a
//! hash hit is reused only if the new graph equals that copy field by
//! field (compared in place, so a hit allocates nothing). The copy is kept
//! in a few flat arrays, so making it costs a few allocations, not a few
//! per pass and resource.

use std::hash::{Hash, Hasher};

use crate::access::Access;
use crate::alias::MemorySizer;
use crate::compile::{CompileOptions, CompiledGraph};
use crate::error::GraphError;
use crate::graph::Graph;
use crate::hash::FastHasher;
use crate::resource::{ResourceDesc, ResourceId, ResourceState, SubresourceRange};

/// The plan of the last compile, kept for the next frame.
pub struct PlanCache {
    key: PlanKey,
    plan: CompiledGraph<'static>,
}

impl PlanCache {
    /// The structure hash the cached plan was compiled from.
    pub fn structure_hash(&self) -> u64 {
        self.key.hash
    }

    /// Test hook: the same cache claiming structure hash `hash`, so tests
    /// can simulate a hash collision (the structural comparison must then
    /// refuse the plan). Never needed outside tests.
    #[doc(hidden)]
    pub fn with_forged_hash(mut self, hash: u64) -> Self {
        self.key.hash = hash;
        self
    }
}

/// What a plan was compiled from: the structure hash and the structure
/// itself, from [`Graph::compile_reusing`] for [`CompiledGraph::into_cache`].
#[derive(Debug, Clone, PartialEq)]
pub struct PlanKey {
    hash: u64,
    structure: Structure,
}

impl PlanKey {
    /// The structure hash ([`Graph::structure_hash`]).
    pub fn hash(&self) -> u64 {
        self.hash
    }
}

/// An owned copy of everything [`Graph::structure_hash`] covers, kept
/// beside the cached plan to confirm a hash hit.
#[derive(Debug, Clone, PartialEq)]
struct Structure {
    options: CompileOptions,
    /// Every resource's name, then every pass's, concatenated; `name_ends`
    /// holds where each one ends.
    names: String,
    name_ends: Vec<usize>,
    /// Description and import states (initial, final) per resource.
    resources: Vec<(ResourceDesc, Option<ImportStates>)>,
    /// Side-effect flag and number of accesses per pass.
    passes: Vec<(bool, usize)>,
    /// Every pass's accesses, in pass then declaration order.
    accesses: Vec<(ResourceId, SubresourceRange, Access)>,
    output_roots: Vec<u32>,
    outputs: Vec<ResourceId>,
}

type ImportStates = (ResourceState, Option<ResourceState>);

impl Structure {
    fn of(graph: &Graph<'_>, options: CompileOptions) -> Self {
        let resource_names = graph.resources.iter().map(|r| r.name.as_str());
        let pass_names = graph.passes.iter().map(|p| p.name.as_str());
        let mut names = String::new();
        let mut name_ends = Vec::with_capacity(graph.resources.len() + graph.passes.len());
        for name in resource_names.chain(pass_names) {
            names.push_str(name);
            name_ends.push(names.len());
        }
        Structure {
            options,
            names,
            name_ends,
            resources: graph
                .resources
                .iter()
                .map(|r| {
                    (
                        r.desc,
                        r.import.as_ref().map(|i| (i.initial, i.final_state)),
                    )
                })
                .collect(),
            passes: graph
                .passes
                .iter()
                .map(|p| (p.side_effect, p.accesses.len()))
                .collect(),
            // The graph keeps them flat in the same order already.
            accesses: graph
                .accesses
                .iter()
                .map(|a| (a.resource, a.range, a.access))
                .collect(),
            output_roots: graph.output_roots.clone(),
            outputs: graph.outputs.clone(),
        }
    }

    /// Whether `graph` compiled with `options` has exactly this structure
    /// (compared in place: reusing a plan must not allocate).
    fn matches(&self, graph: &Graph<'_>, options: CompileOptions) -> bool {
        if self.options != options
            || self.resources.len() != graph.resources.len()
            || self.passes.len() != graph.passes.len()
            || self.output_roots != graph.output_roots
            || self.outputs != graph.outputs
        {
            return false;
        }
        let resource_names = graph.resources.iter().map(|r| r.name.as_str());
        let pass_names = graph.passes.iter().map(|p| p.name.as_str());
        let mut start = 0;
        let names_match =
            resource_names
                .chain(pass_names)
                .zip(&self.name_ends)
                .all(|(name, &end)| {
                    let same = self.names.get(start..end) == Some(name);
                    start = end;
                    same
                });
        let resources_match =
            self.resources
                .iter()
                .zip(&graph.resources)
                .all(|((desc, import), r)| {
                    *desc == r.desc
                        && *import == r.import.as_ref().map(|i| (i.initial, i.final_state))
                });
        let passes_match = self
            .passes
            .iter()
            .zip(&graph.passes)
            .all(|(&(side, count), p)| side == p.side_effect && count == p.accesses.len());
        // Both lists are flat in pass order: with equal per-pass counts,
        // comparing them pairwise compares each pass's accesses.
        let accesses_match =
            self.accesses.len() == graph.accesses.len()
                && self.accesses.iter().zip(&graph.accesses).all(
                    |(&(resource, range, access), a)| {
                        resource == a.resource && range == a.range && access == a.access
                    },
                );
        names_match && resources_match && passes_match && accesses_match
    }
}

impl<'a> Graph<'a> {
    /// A hash of everything [`Graph::compile_with`] depends on besides the
    /// sizer (see the module docs); record closures and imported raw
    /// handles do not count.
    pub fn structure_hash(&self, options: CompileOptions) -> u64 {
        let mut h = FastHasher::default();
        options.alias_memory.hash(&mut h);
        self.resources.len().hash(&mut h);
        for r in &self.resources {
            r.name.hash(&mut h);
            r.desc.hash(&mut h);
            match &r.import {
                None => 0u8.hash(&mut h),
                Some(i) => {
                    1u8.hash(&mut h);
                    i.initial.hash(&mut h);
                    i.final_state.hash(&mut h);
                }
            }
        }
        self.passes.len().hash(&mut h);
        for p in &self.passes {
            p.name.hash(&mut h);
            p.side_effect.hash(&mut h);
            p.accesses.len().hash(&mut h);
            for a in &self.accesses[p.accesses.range()] {
                a.resource.hash(&mut h);
                a.range.hash(&mut h);
                a.access.hash(&mut h);
            }
        }
        self.output_roots.hash(&mut h);
        self.outputs.hash(&mut h);
        h.finish()
    }

    /// Compiles like [`Graph::compile_with`], or, when `cache` holds the
    /// plan of a graph with the same structure (equal hash, then equal
    /// structure field by field), reuses it with this graph's record
    /// closures and imported handles. Returns the plan, whether it was
    /// reused, and what it was compiled from (for [`CompiledGraph::into_cache`]).
    pub fn compile_reusing(
        mut self,
        sizer: &dyn MemorySizer,
        options: CompileOptions,
        cache: Option<PlanCache>,
    ) -> Result<(CompiledGraph<'a>, bool, PlanKey), GraphError> {
        let hash = self.structure_hash(options);
        let cache = cache.filter(|c| {
            if c.key.hash != hash {
                return false;
            }
            let same = c.key.structure.matches(&self, options);
            if !same {
                tracing::warn!("frame graph structure hash {hash:#x} collided: compiling afresh");
            }
            same
        });
        match cache {
            Some(cache) if self.errors.is_empty() => {
                let mut plan = cache.plan;
                for info in &mut plan.resources {
                    info.import = self.resources[info.id.index()].import;
                }
                let records = plan
                    .passes
                    .iter()
                    .map(|p| self.passes[p.declaration_index].record.take())
                    .collect();
                Ok((plan.with_records(records), true, cache.key))
            }
            _ => {
                // Copied only when compiling: a reused frame keeps the cached copy.
                let key = PlanKey {
                    hash,
                    structure: Structure::of(&self, options),
                };
                Ok((self.compile_with(sizer, options)?, false, key))
            }
        }
    }
}

impl CompiledGraph<'_> {
    /// Keeps this plan for [`Graph::compile_reusing`] once its record
    /// closures have been taken (any left are dropped).
    pub fn into_cache(self, key: PlanKey) -> PlanCache {
        PlanCache {
            key,
            plan: self.with_records(Vec::new()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::access::Access;
    use crate::alias::MemoryRequirement;
    use crate::resource::{
        BufferDesc, ImageDesc, ImportedImage, ImportedRaw, ResourceState, SubresourceRange,
    };
    use ash::vk;
    use ash::vk::Handle as _;
    use std::rc::Rc;

    struct Sizer;
    impl MemorySizer for Sizer {
        fn image_requirements(&self, d: &ImageDesc, _: vk::ImageUsageFlags) -> MemoryRequirement {
            MemoryRequirement {
                size: u64::from(d.extent.width * d.extent.height) * 4,
                alignment: 256,
                type_bits: 1,
            }
        }
        fn buffer_requirements(
            &self,
            d: &BufferDesc,
            _: vk::BufferUsageFlags,
        ) -> MemoryRequirement {
            MemoryRequirement {
                size: d.size,
                alignment: 256,
                type_bits: 1,
            }
        }
    }

    /// What a test frame varies.
    #[derive(Clone, Copy)]
    struct Variation {
        swapchain: u64,
        size: u32,
        sampled_in_compute: bool,
        last_name: &'static str,
    }

    const BASE: Variation = Variation {
        swapchain: 0x1000,
        size: 64,
        sampled_in_compute: false,
        last_name: "post",
    };

    /// depth -> shade (samples depth) -> a copy into an imported swapchain
    /// image. Pass `k`'s closure holds `markers[k]`, so which closure a
    /// plan entry got shows in the markers' reference counts.
    fn frame(v: Variation, markers: &[Rc<()>; 3]) -> Graph<'static> {
        let mut g = Graph::new();
        let desc = |f| ImageDesc::d2(f, v.size, v.size);
        let depth = g.create_image("depth", desc(vk::Format::D32_SFLOAT));
        let color = g.create_image("color", desc(vk::Format::R8G8B8A8_UNORM));
        let target = g.import_image(
            "swapchain",
            desc(vk::Format::B8G8R8A8_UNORM),
            ImportedImage {
                raw: vk::Image::from_raw(v.swapchain),
                initial: ResourceState::swapchain_acquired(),
                final_state: Some(ResourceState::Raw {
                    stage: vk::PipelineStageFlags2::NONE,
                    access: vk::AccessFlags2::NONE,
                    layout: vk::ImageLayout::PRESENT_SRC_KHR,
                }),
            },
        );
        let hold = |k: usize| {
            let m = markers[k].clone();
            move |_: &mut crate::PassContext<'_>| {
                let _ = &m;
                Ok(())
            }
        };
        let mut p = g.add_pass("depth");
        let depth = p.write(depth, Access::DepthAttachmentWrite);
        p.record(hold(0));
        let mut p = g.add_pass("shade");
        p.read(
            depth,
            if v.sampled_in_compute {
                Access::ComputeSampled
            } else {
                Access::FragmentShaderSampled
            },
        );
        let color = p.write(color, Access::ColorAttachmentWrite);
        p.record(hold(1));
        let mut p = g.add_pass(v.last_name);
        p.read(color, Access::TransferSrc);
        let _ = p.write_range(target, SubresourceRange::mip(0), Access::TransferDst);
        p.record(hold(2));
        g
    }

    fn markers() -> [Rc<()>; 3] {
        [Rc::new(()), Rc::new(()), Rc::new(())]
    }

    fn compile(
        v: Variation,
        markers: &[Rc<()>; 3],
        cache: Option<PlanCache>,
    ) -> (CompiledGraph<'static>, bool, PlanKey) {
        frame(v, markers)
            .compile_reusing(&Sizer, CompileOptions::default(), cache)
            .unwrap()
    }

    #[test]
    fn an_unchanged_graph_reuses_the_plan_with_its_own_closures_and_imports() {
        let (old, new) = (markers(), markers());
        let (first, reused, hash) = compile(BASE, &old, None);
        assert!(!reused);
        let fresh = frame(BASE, &markers()).compile(&Sizer).unwrap();
        // Caching drops the closures left in the plan.
        let cache = first.into_cache(hash);
        assert!(old.iter().all(|m| Rc::strong_count(m) == 1));
        let next = Variation {
            swapchain: 0x2000,
            ..BASE
        };
        let (mut second, reused, _) = compile(next, &new, Some(cache));
        assert!(reused, "the same structure should reuse the plan");
        // The same plan as a fresh compile...
        assert_eq!(second.passes, fresh.passes);
        assert_eq!(second.final_barriers, fresh.final_barriers);
        assert_eq!(second.aliasing, fresh.aliasing);
        assert_eq!(second.culled, fresh.culled);
        // ...with this frame's imported image and closures, in plan order.
        let swapchain = second
            .resources
            .iter()
            .find(|r| r.name == "swapchain")
            .unwrap();
        assert_eq!(
            swapchain.import.unwrap().raw,
            ImportedRaw::Image(vk::Image::from_raw(0x2000))
        );
        assert_eq!(second.pass_names(), ["depth", "shade", "post"]);
        for (position, marker) in new.iter().enumerate() {
            assert_eq!(Rc::strong_count(marker), 2);
            drop(second.take_record(position).expect("a closure"));
            assert_eq!(Rc::strong_count(marker), 1, "plan entry {position}");
        }
    }

    #[test]
    fn any_structural_change_compiles_again() {
        let m = markers();
        let changes = [
            Variation { size: 128, ..BASE },
            Variation {
                sampled_in_compute: true,
                ..BASE
            },
            Variation {
                last_name: "present",
                ..BASE
            },
        ];
        for change in changes {
            let (plan, _, hash) = compile(BASE, &m, None);
            let (changed, reused, _) = compile(change, &m, Some(plan.into_cache(hash)));
            assert!(!reused, "a changed graph must be compiled");
            let fresh = frame(change, &m).compile(&Sizer).unwrap();
            assert_eq!(changed.passes, fresh.passes);
            assert_eq!(changed.resources, fresh.resources);
        }
        // Import states count (they decide the first and last barriers)...
        let (plan, _, hash) = compile(BASE, &m, None);
        let mut g = frame(BASE, &m);
        let before = g.structure_hash(CompileOptions::default());
        g.resources[2].import.as_mut().unwrap().initial = ResourceState::Undefined;
        assert_ne!(g.structure_hash(CompileOptions::default()), before);
        let (_, reused, _) = g
            .compile_reusing(
                &Sizer,
                CompileOptions::default(),
                Some(plan.into_cache(hash)),
            )
            .unwrap();
        assert!(!reused);
        // ...and so do the options.
        let g = frame(BASE, &m);
        assert_ne!(
            g.structure_hash(CompileOptions {
                alias_memory: false
            }),
            g.structure_hash(CompileOptions::default())
        );
    }

    #[test]
    fn a_declaration_error_is_reported_even_with_a_matching_cache() {
        let m = markers();
        let (plan, _, hash) = compile(BASE, &m, None);
        let mut g = frame(BASE, &m);
        g.errors.push(GraphError::ReadBeforeWrite {
            pass: "broken".into(),
            resource: "depth".into(),
        });
        let result = g.compile_reusing(
            &Sizer,
            CompileOptions::default(),
            Some(plan.into_cache(hash)),
        );
        assert!(result.is_err());
    }
}
