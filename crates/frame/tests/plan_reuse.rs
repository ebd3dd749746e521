//! Reusing last frame's compiled plan (no GPU): an unchanged graph gets the
//! cached plan, any change to its structure compiles afresh, and a hash
//! collision between two different graphs never hands out the wrong plan.
//! Every plan, reused or not, must equal a fresh compile of its own graph.

mod common;

use ash::vk;
use ash::vk::Handle as _;
use common::*;
use penumbra_frame::plan_cache::PlanKey;
use penumbra_frame::*;

/// Everything a test frame can vary. Only `swapchain` (a raw handle) is
/// outside the structure.
#[derive(Clone, Copy, Debug)]
struct Frame {
    swapchain: u64,
    size: u32,
    hdr: bool,
    blur_in_compute: bool,
    history_is_output: bool,
    history_initial: ResourceState,
    present_final: ResourceState,
    whole_target: bool,
    debug_pass: bool,
    debug_side_effect: bool,
    light_buffer_bytes: u64,
    options: CompileOptions,
}

const BASE: Frame = Frame {
    swapchain: 0x1000,
    size: 64,
    hdr: true,
    blur_in_compute: true,
    history_is_output: true,
    history_initial: ResourceState::Access(Access::FragmentShaderSampled),
    present_final: ResourceState::Raw {
        stage: vk::PipelineStageFlags2::NONE,
        access: vk::AccessFlags2::NONE,
        layout: vk::ImageLayout::PRESENT_SRC_KHR,
    },
    whole_target: false,
    debug_pass: true,
    debug_side_effect: true,
    light_buffer_bytes: 4096,
    options: CompileOptions { alias_memory: true },
};

/// upload lights -> depth -> shade (reads depth, lights, last frame's
/// history) -> blur -> copy into history and into the imported swapchain
/// image; optionally a debug pass with a side effect. Transients of
/// several sizes give the aliasing something to decide.
fn graph(f: Frame) -> Graph<'static> {
    let mut g = Graph::new();
    let color = if f.hdr { HDR } else { COLOR };
    let lights = g.create_buffer("lights", BufferDesc::new(f.light_buffer_bytes));
    let depth = g.create_image("depth", ImageDesc::d2(DEPTH, f.size, f.size));
    let lit = g.create_image("lit", ImageDesc::d2(color, f.size, f.size));
    let blurred = g.create_image("blurred", ImageDesc::d2(color, f.size, f.size));
    let history = g.import_image(
        "history",
        ImageDesc::d2(color, f.size, f.size),
        imported_image(
            f.history_initial,
            Some(ResourceState::Access(Access::FragmentShaderSampled)),
        ),
    );
    let target = g.import_image(
        "swapchain",
        ImageDesc::d2(COLOR, f.size, f.size).with_mips(2),
        ImportedImage {
            raw: vk::Image::from_raw(f.swapchain),
            initial: ResourceState::swapchain_acquired(),
            final_state: Some(f.present_final),
        },
    );

    let lights = g.add_pass("upload").write(lights, Access::TransferDst);
    let depth = g
        .add_pass("depth")
        .write(depth, Access::DepthAttachmentWrite);
    let mut p = g.add_pass("shade");
    p.read(depth, Access::FragmentShaderSampled)
        .read(lights, Access::FragmentUniformBuffer)
        .read(history, Access::FragmentShaderSampled);
    let lit = p.write(lit, Access::ColorAttachmentWrite);
    let (read, write) = if f.blur_in_compute {
        (Access::ComputeSampled, Access::ComputeStorageWrite)
    } else {
        (Access::FragmentShaderSampled, Access::ColorAttachmentWrite)
    };
    let mut p = g.add_pass("blur");
    p.read(lit, read);
    let blurred = p.write(blurred, write);
    resolve(&mut g, f, blurred, history, target);
    if f.debug_pass {
        let scratch = sink(&mut g, "debug.scratch");
        let mut p = g.add_pass("debug");
        p.read(depth, Access::FragmentShaderSampled);
        let _ = p.write(scratch, Access::ColorAttachmentWrite);
        if f.debug_side_effect {
            p.side_effect();
        }
    }
    g
}

/// The copies out of `blurred`: into the history (an output when asked) and
/// into the swapchain image (mip 0 or every mip).
fn resolve(
    g: &mut Graph<'static>,
    f: Frame,
    blurred: Handle<Image>,
    history: Handle<Image>,
    target: Handle<Image>,
) {
    let mut p = g.add_pass("keep history");
    p.read(blurred, Access::TransferSrc);
    let history = p.write(history, Access::TransferDst);
    if f.history_is_output {
        g.mark_output(history);
    }
    let mut p = g.add_pass("present copy");
    p.read(blurred, Access::TransferSrc);
    let range = if f.whole_target {
        SubresourceRange::new(0, 2, 0, 1)
    } else {
        SubresourceRange::mip(0)
    };
    let _ = p.write_range(target, range, Access::TransferDst);
}

fn compile_frame(f: Frame, cache: Option<PlanCache>) -> (CompiledGraph<'static>, bool, PlanKey) {
    match graph(f).compile_reusing(&FakeSizer::default(), f.options, cache) {
        Ok(result) => result,
        Err(e) => panic!("compile failed: {e}"),
    }
}

/// `plan` is what compiling `f`'s graph from scratch gives.
fn assert_plan_of(plan: &CompiledGraph<'_>, f: Frame, what: &str) {
    let fresh = match graph(f).compile_with(&FakeSizer::default(), f.options) {
        Ok(plan) => plan,
        Err(e) => panic!("compile failed: {e}"),
    };
    assert_eq!(plan.pass_names(), fresh.pass_names(), "{what}: pass order");
    assert_eq!(plan.passes, fresh.passes, "{what}: passes and barriers");
    assert_eq!(
        plan.final_barriers, fresh.final_barriers,
        "{what}: final barriers"
    );
    assert_eq!(plan.culled, fresh.culled, "{what}: culled passes");
    assert_eq!(plan.resources, fresh.resources, "{what}: resources");
    assert_eq!(plan.aliasing, fresh.aliasing, "{what}: memory aliasing");
}

/// One change per structural ingredient the plan depends on.
fn changes() -> Vec<(&'static str, Frame)> {
    vec![
        ("a resource's size", Frame { size: 128, ..BASE }),
        ("a resource's format", Frame { hdr: false, ..BASE }),
        (
            "a buffer's size",
            Frame {
                light_buffer_bytes: 8192,
                ..BASE
            },
        ),
        (
            "an access",
            Frame {
                blur_in_compute: false,
                ..BASE
            },
        ),
        (
            "an access's subresource range",
            Frame {
                whole_target: true,
                ..BASE
            },
        ),
        (
            "an output",
            Frame {
                history_is_output: false,
                ..BASE
            },
        ),
        (
            "an import's initial state",
            Frame {
                history_initial: ResourceState::Undefined,
                ..BASE
            },
        ),
        (
            "an import's final state",
            Frame {
                present_final: ResourceState::Access(Access::TransferSrc),
                ..BASE
            },
        ),
        (
            "a side effect",
            Frame {
                debug_side_effect: false,
                ..BASE
            },
        ),
        (
            "a pass",
            Frame {
                debug_pass: false,
                ..BASE
            },
        ),
        (
            "an option",
            Frame {
                options: CompileOptions {
                    alias_memory: false,
                },
                ..BASE
            },
        ),
    ]
}

#[test]
fn an_unchanged_graph_reuses_last_frames_plan() {
    let (first, reused, key) = compile_frame(BASE, None);
    assert!(!reused, "nothing to reuse on the first frame");
    assert_plan_of(&first, BASE, "first frame");
    let mut cache = Some(first.into_cache(key));
    // Frame after frame with another swapchain image: the same structure.
    for frame in 1..4u64 {
        let f = Frame {
            swapchain: 0x1000 * (frame + 1),
            ..BASE
        };
        let (plan, reused, key) = compile_frame(f, cache.take());
        assert!(
            reused,
            "frame {frame}: an unchanged graph was compiled again"
        );
        assert_plan_of(&plan, f, "reused plan");
        // The plan carries this frame's imported image, not the cached one.
        let swapchain = plan.resources.iter().find(|r| r.name == "swapchain");
        assert_eq!(
            swapchain.and_then(|r| r.import).map(|i| i.raw),
            Some(ImportedRaw::Image(vk::Image::from_raw(f.swapchain))),
            "frame {frame}"
        );
        cache = Some(plan.into_cache(key));
    }
}

#[test]
fn any_structural_change_rebuilds_the_plan() {
    // The changes must really be structural, or the test proves nothing.
    let base_hash = graph(BASE).structure_hash(BASE.options);
    for (what, changed) in changes() {
        assert_ne!(
            graph(changed).structure_hash(changed.options),
            base_hash,
            "{what}: the structure hash ignores it"
        );
        let (plan, _, key) = compile_frame(BASE, None);
        let (rebuilt, reused, key_after) = compile_frame(changed, Some(plan.into_cache(key)));
        assert!(!reused, "{what}: last frame's plan was reused");
        assert_plan_of(&rebuilt, changed, what);
        // The next frame, unchanged again, reuses the rebuilt plan.
        let (again, reused, _) = compile_frame(changed, Some(rebuilt.into_cache(key_after)));
        assert!(reused, "{what}: the rebuilt plan was not kept");
        assert_plan_of(&again, changed, what);
    }
}

#[test]
fn a_hash_collision_never_reuses_another_graphs_plan() {
    for (what, changed) in changes() {
        // Last frame's plan, claiming the hash of this frame's different graph.
        let (plan, _, key) = compile_frame(BASE, None);
        let colliding = graph(changed).structure_hash(changed.options);
        let cache = plan.into_cache(key).with_forged_hash(colliding);
        assert_eq!(cache.structure_hash(), colliding);
        let (rebuilt, reused, key) = compile_frame(changed, Some(cache));
        assert!(
            !reused,
            "{what}: a colliding hash handed out another graph's plan"
        );
        assert_plan_of(&rebuilt, changed, what);
        assert_eq!(key.hash(), colliding, "{what}: the key is the real hash");
    }
    // The same graph under a forged hash is not reused either: the hash
    // stays the gate, the comparison only confirms a hit.
    let (plan, _, key) = compile_frame(BASE, None);
    let forged = plan.into_cache(key).with_forged_hash(!base_hash());
    let (_, reused, _) = compile_frame(BASE, Some(forged));
    assert!(!reused, "a cache under another hash was reused");
}

fn base_hash() -> u64 {
    graph(BASE).structure_hash(BASE.options)
}
