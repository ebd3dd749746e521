//! Barrier derivation: the Khronos synchronization examples, per-layer
//! tracking, range merging, WAR/RAR rules, imported states, aliasing takeover.

mod common;

use ash::vk;
use ash::vk::Handle as _;
use common::*;
use penumbra_frame::*;
use vk::AccessFlags2 as A;
use vk::ImageLayout as L;
use vk::PipelineStageFlags2 as S;

const FRAG_TESTS: S =
    S::from_raw(S::EARLY_FRAGMENT_TESTS.as_raw() | S::LATE_FRAGMENT_TESTS.as_raw());

fn full(mips: u32, layers: u32) -> SubresourceRange {
    SubresourceRange::new(0, mips, 0, layers)
}

/// (src stage, src access, dst stage, dst access, old layout, new layout)
fn masks(b: &ImageBarrier) -> (S, A, S, A, L, L) {
    (
        b.src_stage,
        b.src_access,
        b.dst_stage,
        b.dst_access,
        b.old_layout,
        b.new_layout,
    )
}

fn bmasks(b: &BufferBarrier) -> (S, A, S, A) {
    (b.src_stage, b.src_access, b.dst_stage, b.dst_access)
}

#[test]
fn khronos_depth_write_then_fragment_sampled() {
    let mut g = Graph::new();
    let depth = g.create_image("depth", ImageDesc::d2(DEPTH, 64, 64));
    let out = sink(&mut g, "out");
    let depth = g
        .add_pass("prepass")
        .write(depth, Access::DepthAttachmentWrite);
    let mut p = g.add_pass("shade");
    p.read(depth, Access::FragmentShaderSampled);
    let out = p.write(out, Access::ColorAttachmentWrite);
    g.mark_output(out);
    let plan = compile(g);

    let first = one_image_barrier(&plan, "prepass", "depth");
    assert_eq!(first.range, full(1, 1));
    assert_eq!(
        masks(&first),
        (
            S::NONE,
            A::NONE,
            FRAG_TESTS,
            A::DEPTH_STENCIL_ATTACHMENT_READ | A::DEPTH_STENCIL_ATTACHMENT_WRITE,
            L::UNDEFINED,
            L::DEPTH_ATTACHMENT_OPTIMAL
        )
    );
    let b = one_image_barrier(&plan, "shade", "depth");
    assert_eq!(
        masks(&b),
        (
            FRAG_TESTS,
            A::DEPTH_STENCIL_ATTACHMENT_WRITE,
            S::FRAGMENT_SHADER,
            A::SHADER_SAMPLED_READ,
            L::DEPTH_ATTACHMENT_OPTIMAL,
            L::DEPTH_READ_ONLY_OPTIMAL
        )
    );
}

#[test]
fn khronos_compute_storage_write_then_compute_storage_read() {
    let mut g = Graph::new();
    let buf = g.create_buffer("particles", BufferDesc::new(4096));
    let img = g.create_image("field", ImageDesc::d2(HDR, 32, 32));
    let mut p = g.add_pass("simulate");
    let buf = p.write(buf, Access::ComputeStorageWrite);
    let img = p.write(img, Access::ComputeStorageWrite);
    let mut p = g.add_pass("integrate");
    p.read(buf, Access::ComputeStorageRead)
        .read(img, Access::ComputeStorageRead);
    p.side_effect();
    let plan = compile(g);

    // A fresh transient buffer needs no barrier before its first write.
    assert!(buffer_barriers(&plan, "simulate", "particles").is_empty());
    let b = one_buffer_barrier(&plan, "integrate", "particles");
    assert_eq!(
        bmasks(&b),
        (
            S::COMPUTE_SHADER,
            A::SHADER_STORAGE_WRITE,
            S::COMPUTE_SHADER,
            A::SHADER_STORAGE_READ
        )
    );
    let i = one_image_barrier(&plan, "integrate", "field");
    assert_eq!(
        masks(&i),
        (
            S::COMPUTE_SHADER,
            A::SHADER_STORAGE_WRITE,
            S::COMPUTE_SHADER,
            A::SHADER_STORAGE_READ,
            L::GENERAL,
            L::GENERAL
        )
    );
}

#[test]
fn khronos_compute_write_then_fragment_sampled() {
    let mut g = Graph::new();
    let img = g.create_image("ao", ImageDesc::d2(COLOR, 32, 32));
    let out = sink(&mut g, "out");
    let img = g.add_pass("ssao").write(img, Access::ComputeStorageWrite);
    let mut p = g.add_pass("light");
    p.read(img, Access::FragmentShaderSampled);
    let out = p.write(out, Access::ColorAttachmentWrite);
    g.mark_output(out);
    let plan = compile(g);

    assert_eq!(
        masks(&one_image_barrier(&plan, "ssao", "ao")),
        (
            S::NONE,
            A::NONE,
            S::COMPUTE_SHADER,
            A::SHADER_STORAGE_WRITE,
            L::UNDEFINED,
            L::GENERAL
        )
    );
    assert_eq!(
        masks(&one_image_barrier(&plan, "light", "ao")),
        (
            S::COMPUTE_SHADER,
            A::SHADER_STORAGE_WRITE,
            S::FRAGMENT_SHADER,
            A::SHADER_SAMPLED_READ,
            L::GENERAL,
            L::SHADER_READ_ONLY_OPTIMAL
        )
    );
}

#[test]
fn khronos_transfer_dst_then_fragment_sampled() {
    let mut g = Graph::new();
    let tex = g.create_image("lut", ImageDesc::d2(COLOR, 16, 16));
    let out = sink(&mut g, "out");
    let tex = g.add_pass("upload").write(tex, Access::TransferDst);
    let mut p = g.add_pass("draw");
    p.read(tex, Access::FragmentShaderSampled);
    let out = p.write(out, Access::ColorAttachmentWrite);
    g.mark_output(out);
    let plan = compile(g);

    assert_eq!(
        masks(&one_image_barrier(&plan, "draw", "lut")),
        (
            S::TRANSFER,
            A::TRANSFER_WRITE,
            S::FRAGMENT_SHADER,
            A::SHADER_SAMPLED_READ,
            L::TRANSFER_DST_OPTIMAL,
            L::SHADER_READ_ONLY_OPTIMAL
        )
    );
}

#[test]
fn khronos_color_write_then_transfer_src_and_host_readback() {
    let mut g = Graph::new();
    let color = g.create_image("color", ImageDesc::d2(COLOR, 16, 16));
    let staging = g.create_buffer("staging", BufferDesc::new(16 * 16 * 4));
    let color = g
        .add_pass("render")
        .write(color, Access::ColorAttachmentWrite);
    let mut p = g.add_pass("copy");
    p.read(color, Access::TransferSrc);
    let staging = p.write(staging, Access::TransferDst);
    let mut p = g.add_pass("map");
    p.read(staging, Access::HostRead).side_effect();
    let plan = compile(g);

    assert_eq!(plan.pass_names(), ["render", "copy", "map"]);
    assert_eq!(
        masks(&one_image_barrier(&plan, "copy", "color")),
        (
            S::COLOR_ATTACHMENT_OUTPUT,
            A::COLOR_ATTACHMENT_WRITE,
            S::TRANSFER,
            A::TRANSFER_READ,
            L::COLOR_ATTACHMENT_OPTIMAL,
            L::TRANSFER_SRC_OPTIMAL
        )
    );
    assert_eq!(
        bmasks(&one_buffer_barrier(&plan, "map", "staging")),
        (S::TRANSFER, A::TRANSFER_WRITE, S::HOST, A::HOST_READ)
    );
}

#[test]
fn khronos_compute_write_then_indirect_and_vertex_read() {
    for (access, stage, acc) in [
        (
            Access::IndirectBuffer,
            S::DRAW_INDIRECT,
            A::INDIRECT_COMMAND_READ,
        ),
        (
            Access::VertexBuffer,
            S::VERTEX_ATTRIBUTE_INPUT,
            A::VERTEX_ATTRIBUTE_READ,
        ),
        (Access::IndexBuffer, S::INDEX_INPUT, A::INDEX_READ),
    ] {
        let mut g = Graph::new();
        let args = g.create_buffer("args", BufferDesc::new(256));
        let out = sink(&mut g, "out");
        let args = g.add_pass("cull").write(args, Access::ComputeStorageWrite);
        let mut p = g.add_pass("draw");
        p.read(args, access);
        let out = p.write(out, Access::ColorAttachmentWrite);
        g.mark_output(out);
        let plan = compile(g);
        assert_eq!(
            bmasks(&one_buffer_barrier(&plan, "draw", "args")),
            (S::COMPUTE_SHADER, A::SHADER_STORAGE_WRITE, stage, acc),
            "{access:?}"
        );
    }

    // Both uses in one pass: one barrier with the union.
    let mut g = Graph::new();
    let buf = g.create_buffer("buf", BufferDesc::new(256));
    let buf = g.add_pass("gen").write(buf, Access::ComputeStorageWrite);
    let mut p = g.add_pass("draw");
    p.read(buf, Access::IndirectBuffer)
        .read(buf, Access::VertexBuffer)
        .side_effect();
    let plan = compile(g);
    assert_eq!(
        bmasks(&one_buffer_barrier(&plan, "draw", "buf")),
        (
            S::COMPUTE_SHADER,
            A::SHADER_STORAGE_WRITE,
            S::DRAW_INDIRECT | S::VERTEX_ATTRIBUTE_INPUT,
            A::INDIRECT_COMMAND_READ | A::VERTEX_ATTRIBUTE_READ
        )
    );
}

#[test]
fn war_needs_only_an_execution_dependency_and_the_layout_transition() {
    let mut g = Graph::new();
    let tex = g.create_image("tex", ImageDesc::d2(COLOR, 16, 16));
    let out = sink(&mut g, "out");
    let tex = g.add_pass("fill").write(tex, Access::ColorAttachmentWrite);
    let mut p = g.add_pass("use");
    p.read(tex, Access::FragmentShaderSampled);
    let out = p.write(out, Access::ColorAttachmentWrite);
    // Named to sort first: only the WAR edge keeps it after `use`.
    let tex = g
        .add_pass("a_overwrite")
        .write(tex, Access::ColorAttachmentWrite);
    g.mark_output(out);
    g.mark_output(tex);
    let plan = compile(g);

    assert_eq!(plan.pass_names(), ["fill", "use", "a_overwrite"]);
    assert_eq!(
        masks(&one_image_barrier(&plan, "a_overwrite", "tex")),
        (
            S::FRAGMENT_SHADER,
            A::NONE,
            S::COLOR_ATTACHMENT_OUTPUT,
            A::COLOR_ATTACHMENT_WRITE,
            L::SHADER_READ_ONLY_OPTIMAL,
            L::COLOR_ATTACHMENT_OPTIMAL
        )
    );

    // Same layout (storage buffer): a pure execution dependency.
    let mut g = Graph::new();
    let buf = g.create_buffer("buf", BufferDesc::new(64));
    let buf = g.add_pass("init").write(buf, Access::ComputeStorageWrite);
    g.add_pass("read")
        .read(buf, Access::ComputeStorageRead)
        .side_effect();
    let buf = g
        .add_pass("rewrite")
        .write(buf, Access::ComputeStorageWrite);
    g.mark_output(buf);
    let plan = compile(g);
    assert_eq!(
        bmasks(&one_buffer_barrier(&plan, "rewrite", "buf")),
        (
            S::COMPUTE_SHADER,
            A::NONE,
            S::COMPUTE_SHADER,
            A::SHADER_STORAGE_WRITE
        )
    );
}

#[test]
fn read_after_read_same_layout_is_free_other_stages_are_covered() {
    let mut g = Graph::new();
    let tex = g.create_image("tex", ImageDesc::d2(COLOR, 16, 16));
    let tex = g.add_pass("fill").write(tex, Access::ColorAttachmentWrite);
    for (name, access) in [
        ("a_frag", Access::FragmentShaderSampled),
        ("b_frag", Access::FragmentShaderSampled),
        ("c_compute", Access::ComputeSampled),
        ("d_compute", Access::ComputeSampled),
    ] {
        g.add_pass(name).read(tex, access).side_effect();
    }
    let tex = g
        .add_pass("e_write")
        .write(tex, Access::ComputeStorageWrite);
    g.mark_output(tex);
    let plan = compile(g);

    assert_eq!(
        plan.pass_names(),
        [
            "fill",
            "a_frag",
            "b_frag",
            "c_compute",
            "d_compute",
            "e_write"
        ]
    );
    assert_eq!(
        masks(&one_image_barrier(&plan, "a_frag", "tex")),
        (
            S::COLOR_ATTACHMENT_OUTPUT,
            A::COLOR_ATTACHMENT_WRITE,
            S::FRAGMENT_SHADER,
            A::SHADER_SAMPLED_READ,
            L::COLOR_ATTACHMENT_OPTIMAL,
            L::SHADER_READ_ONLY_OPTIMAL
        )
    );
    assert!(image_barriers(&plan, "b_frag", "tex").is_empty());
    // A reader in another stage is still covered (widened dst); the write
    // reached it through the transition `a_frag` waited for.
    assert_eq!(
        masks(&one_image_barrier(&plan, "c_compute", "tex")),
        (
            S::FRAGMENT_SHADER,
            A::NONE,
            S::FRAGMENT_SHADER | S::COMPUTE_SHADER,
            A::SHADER_SAMPLED_READ,
            L::SHADER_READ_ONLY_OPTIMAL,
            L::SHADER_READ_ONLY_OPTIMAL
        )
    );
    assert!(image_barriers(&plan, "d_compute", "tex").is_empty());
    // The next write waits for every reader stage since the last write.
    assert_eq!(
        masks(&one_image_barrier(&plan, "e_write", "tex")),
        (
            S::FRAGMENT_SHADER | S::COMPUTE_SHADER,
            A::NONE,
            S::COMPUTE_SHADER,
            A::SHADER_STORAGE_WRITE,
            L::SHADER_READ_ONLY_OPTIMAL,
            L::GENERAL
        )
    );
}

#[test]
fn read_after_read_without_transition_waits_on_the_write() {
    // Storage reads share GENERAL with the write: no transition, so a new
    // reader stage waits on the write itself.
    let mut g = Graph::new();
    let img = g.create_image("img", ImageDesc::d2(COLOR, 16, 16));
    let img = g.add_pass("w").write(img, Access::ComputeStorageWrite);
    g.add_pass("r1")
        .read(img, Access::ComputeStorageRead)
        .side_effect();
    g.add_pass("r2")
        .read(img, Access::ComputeStorageRead)
        .side_effect();
    g.add_pass("r3")
        .read(img, Access::FragmentStorageRead)
        .side_effect();
    let plan = compile(g);
    assert_eq!(
        masks(&one_image_barrier(&plan, "r1", "img")),
        (
            S::COMPUTE_SHADER,
            A::SHADER_STORAGE_WRITE,
            S::COMPUTE_SHADER,
            A::SHADER_STORAGE_READ,
            L::GENERAL,
            L::GENERAL
        )
    );
    assert!(image_barriers(&plan, "r2", "img").is_empty());
    assert_eq!(
        masks(&one_image_barrier(&plan, "r3", "img")),
        (
            S::COMPUTE_SHADER,
            A::SHADER_STORAGE_WRITE,
            S::COMPUTE_SHADER | S::FRAGMENT_SHADER,
            A::SHADER_STORAGE_READ,
            L::GENERAL,
            L::GENERAL
        )
    );
}

#[test]
fn reads_after_a_transition_chain_through_the_first_reader() {
    // Write, then a transition read in fragment, then a compute read in the
    // same layout: the second waits on the first reader's stage.
    let mut g = Graph::new();
    let tex = g.create_image("tex", ImageDesc::d2(COLOR, 16, 16));
    let tex = g.add_pass("fill").write(tex, Access::ColorAttachmentWrite);
    g.add_pass("a")
        .read(tex, Access::FragmentShaderSampled)
        .side_effect();
    g.add_pass("b")
        .read(tex, Access::ComputeSampled)
        .side_effect();
    let plan = compile(g);
    assert_eq!(
        masks(&one_image_barrier(&plan, "b", "tex")),
        (
            S::FRAGMENT_SHADER,
            A::NONE,
            S::FRAGMENT_SHADER | S::COMPUTE_SHADER,
            A::SHADER_SAMPLED_READ,
            L::SHADER_READ_ONLY_OPTIMAL,
            L::SHADER_READ_ONLY_OPTIMAL
        )
    );
}

#[test]
fn per_layer_transitions_stay_per_layer() {
    let mut g = Graph::new();
    let atlas = g.create_image("atlas", ImageDesc::d2(DEPTH, 64, 64).with_layers(2));
    let out = sink(&mut g, "out");
    let atlas = g.add_pass("shadow0").write_range(
        atlas,
        SubresourceRange::layer(0),
        Access::DepthAttachmentWrite,
    );
    let mut p = g.add_pass("shadow1");
    p.read_range(
        atlas,
        SubresourceRange::layer(0),
        Access::FragmentShaderSampled,
    );
    let atlas = p.write_range(
        atlas,
        SubresourceRange::layer(1),
        Access::DepthAttachmentWrite,
    );
    let mut p = g.add_pass("light");
    p.read(atlas, Access::FragmentShaderSampled);
    let out = p.write(out, Access::ColorAttachmentWrite);
    g.mark_output(out);
    let plan = compile(g);

    assert_eq!(plan.pass_names(), ["shadow0", "shadow1", "light"]);
    let b0 = one_image_barrier(&plan, "shadow0", "atlas");
    assert_eq!(b0.range, SubresourceRange::layer(0));
    assert_eq!(b0.new_layout, L::DEPTH_ATTACHMENT_OPTIMAL);

    let b = image_barriers(&plan, "shadow1", "atlas");
    assert_eq!(b.len(), 2, "{plan}");
    let l0 = b
        .iter()
        .find(|b| b.range == SubresourceRange::layer(0))
        .unwrap();
    let l1 = b
        .iter()
        .find(|b| b.range == SubresourceRange::layer(1))
        .unwrap();
    assert_eq!(
        masks(l0),
        (
            FRAG_TESTS,
            A::DEPTH_STENCIL_ATTACHMENT_WRITE,
            S::FRAGMENT_SHADER,
            A::SHADER_SAMPLED_READ,
            L::DEPTH_ATTACHMENT_OPTIMAL,
            L::DEPTH_READ_ONLY_OPTIMAL
        )
    );
    // Layer 1 does not get layer 0's transition: it starts undefined.
    assert_eq!(
        masks(l1),
        (
            S::NONE,
            A::NONE,
            FRAG_TESTS,
            A::DEPTH_STENCIL_ATTACHMENT_READ | A::DEPTH_STENCIL_ATTACHMENT_WRITE,
            L::UNDEFINED,
            L::DEPTH_ATTACHMENT_OPTIMAL
        )
    );
    // Sampling the whole atlas only moves layer 1; layer 0 is already readable.
    let last = one_image_barrier(&plan, "light", "atlas");
    assert_eq!(last.range, SubresourceRange::layer(1));
    assert_eq!(last.old_layout, L::DEPTH_ATTACHMENT_OPTIMAL);
}

#[test]
fn identical_transitions_merge_into_one_range() {
    let mut g = Graph::new();
    let env = g.create_image("env", ImageDesc::cube(HDR, 32));
    let mut env_h = env;
    for face in 0..6 {
        env_h = g.add_pass(format!("face{face}")).write_range(
            env_h,
            SubresourceRange::layer(face),
            Access::ColorAttachmentWrite,
        );
    }
    g.add_pass("sky")
        .read(env_h, Access::FragmentShaderSampled)
        .side_effect();
    let plan = compile(g);

    for face in 0..6 {
        let b = one_image_barrier(&plan, &format!("face{face}"), "env");
        assert_eq!(b.range, SubresourceRange::layer(face));
    }
    let b = one_image_barrier(&plan, "sky", "env");
    assert_eq!(b.range, full(1, 6), "all six faces in one barrier");
    assert_eq!(b.old_layout, L::COLOR_ATTACHMENT_OPTIMAL);

    // Rectangles across mips; gaps are not bridged.
    let mut g = Graph::new();
    let img = g.create_image(
        "pyramid",
        ImageDesc::d2(COLOR, 64, 64).with_mips(3).with_layers(3),
    );
    let img = g.add_pass("clear").write(img, Access::TransferDst);
    let mut p = g.add_pass("use");
    p.read_range(
        img,
        SubresourceRange::new(1, 2, 0, 2),
        Access::ComputeSampled,
    )
    .read_range(
        img,
        SubresourceRange::new(0, 1, 2, 1),
        Access::ComputeSampled,
    )
    .read_range(
        img,
        SubresourceRange::new(0, 1, 0, 1),
        Access::ComputeSampled,
    )
    .side_effect();
    let plan = compile(g);
    assert_eq!(
        one_image_barrier(&plan, "clear", "pyramid").range,
        full(3, 3)
    );
    let mut ranges: Vec<SubresourceRange> = image_barriers(&plan, "use", "pyramid")
        .iter()
        .map(|b| b.range)
        .collect();
    ranges.sort();
    assert_eq!(
        ranges,
        [
            SubresourceRange::new(0, 1, 0, 1),
            SubresourceRange::new(0, 1, 2, 1),
            SubresourceRange::new(1, 2, 0, 2),
        ]
    );
}

#[test]
fn compatible_reads_in_one_pass_share_a_barrier() {
    // Read-only depth test while sampling the same depth (soft particles).
    let mut g = Graph::new();
    let depth = g.create_image("depth", ImageDesc::d2(DEPTH, 32, 32));
    let out = sink(&mut g, "out");
    let depth = g
        .add_pass("prepass")
        .write(depth, Access::DepthAttachmentWrite);
    let mut p = g.add_pass("particles");
    p.read(depth, Access::DepthAttachmentRead)
        .read(depth, Access::FragmentShaderSampled);
    let out = p.write(out, Access::ColorAttachmentReadWrite);
    g.mark_output(out);
    // `out` is read-write, so its first content must exist: write it first.
    let plan = g.compile(&FakeSizer::default());
    assert!(matches!(plan, Err(GraphError::ReadBeforeWrite { .. })));

    let mut g = Graph::new();
    let depth = g.create_image("depth", ImageDesc::d2(DEPTH, 32, 32));
    let depth = g
        .add_pass("prepass")
        .write(depth, Access::DepthAttachmentWrite);
    g.add_pass("particles")
        .read(depth, Access::DepthAttachmentRead)
        .read(depth, Access::FragmentShaderSampled)
        .side_effect();
    let plan = compile(g);
    assert_eq!(
        masks(&one_image_barrier(&plan, "particles", "depth")),
        (
            FRAG_TESTS,
            A::DEPTH_STENCIL_ATTACHMENT_WRITE,
            FRAG_TESTS | S::FRAGMENT_SHADER,
            A::DEPTH_STENCIL_ATTACHMENT_READ | A::SHADER_SAMPLED_READ,
            L::DEPTH_ATTACHMENT_OPTIMAL,
            L::DEPTH_READ_ONLY_OPTIMAL
        )
    );
}

#[test]
fn imported_history_starts_and_ends_in_declared_states() {
    let mut g = Graph::new();
    let history = g.import_image(
        "history",
        ImageDesc::d2(HDR, 32, 32),
        imported_image(
            Access::FragmentShaderSampled.into(),
            Some(Access::FragmentShaderSampled.into()),
        ),
    );
    // No mark_output: writing an import keeps the pass.
    let _ = g
        .add_pass("taa")
        .write(history, Access::ColorAttachmentWrite);
    let plan = compile(g);

    assert_eq!(plan.pass_names(), ["taa"]);
    assert_eq!(
        masks(&one_image_barrier(&plan, "taa", "history")),
        (
            S::FRAGMENT_SHADER,
            A::NONE,
            S::COLOR_ATTACHMENT_OUTPUT,
            A::COLOR_ATTACHMENT_WRITE,
            L::SHADER_READ_ONLY_OPTIMAL,
            L::COLOR_ATTACHMENT_OPTIMAL
        )
    );
    assert_eq!(plan.final_barriers.images.len(), 1);
    assert_eq!(
        masks(&plan.final_barriers.images[0]),
        (
            S::COLOR_ATTACHMENT_OUTPUT,
            A::COLOR_ATTACHMENT_WRITE,
            S::FRAGMENT_SHADER,
            A::SHADER_SAMPLED_READ,
            L::COLOR_ATTACHMENT_OPTIMAL,
            L::SHADER_READ_ONLY_OPTIMAL
        )
    );
}

#[test]
fn swapchain_acquire_and_present() {
    let mut g = Graph::new();
    let target = g.import_image(
        "swapchain",
        ImageDesc::d2(vk::Format::B8G8R8A8_SRGB, 64, 64),
        imported_image(
            ResourceState::swapchain_acquired(),
            Some(Access::Present.into()),
        ),
    );
    let _ = g
        .add_pass("tonemap")
        .write(target, Access::ColorAttachmentWrite);
    let plan = compile(g);
    assert_eq!(
        masks(&one_image_barrier(&plan, "tonemap", "swapchain")),
        (
            S::COLOR_ATTACHMENT_OUTPUT,
            A::NONE,
            S::COLOR_ATTACHMENT_OUTPUT,
            A::COLOR_ATTACHMENT_WRITE,
            L::UNDEFINED,
            L::COLOR_ATTACHMENT_OPTIMAL
        )
    );
    assert_eq!(
        masks(&plan.final_barriers.images[0]),
        (
            S::COLOR_ATTACHMENT_OUTPUT,
            A::COLOR_ATTACHMENT_WRITE,
            S::NONE,
            A::NONE,
            L::COLOR_ATTACHMENT_OPTIMAL,
            L::PRESENT_SRC_KHR
        )
    );
}

#[test]
fn imported_states_without_work() {
    let mut g = Graph::new();
    // Already in its final state: nothing to do.
    g.import_image(
        "same",
        ImageDesc::d2(COLOR, 8, 8),
        imported_image(
            Access::FragmentShaderSampled.into(),
            Some(Access::FragmentShaderSampled.into()),
        ),
    );
    // Unused but must change layout: a final transition from the initial state.
    g.import_image(
        "moved",
        ImageDesc::d2(COLOR, 8, 8),
        imported_image(
            Access::TransferDst.into(),
            Some(Access::FragmentShaderSampled.into()),
        ),
    );
    // No final state: left as the graph leaves it.
    g.import_image(
        "free",
        ImageDesc::d2(COLOR, 8, 8),
        imported_image(ResourceState::Undefined, None),
    );
    let plan = compile(g);
    assert!(plan.passes.is_empty());
    assert_eq!(plan.final_barriers.images.len(), 1, "{plan}");
    let b = plan.final_barriers.images[0];
    assert_eq!(b.resource, id_of(&plan, "moved"));
    assert_eq!(
        masks(&b),
        (
            S::TRANSFER,
            A::TRANSFER_WRITE,
            S::FRAGMENT_SHADER,
            A::SHADER_SAMPLED_READ,
            L::TRANSFER_DST_OPTIMAL,
            L::SHADER_READ_ONLY_OPTIMAL
        )
    );
}

#[test]
fn imported_readback_buffer_final_host_read() {
    let mut g = Graph::new();
    let color = g.create_image("color", ImageDesc::d2(COLOR, 8, 8));
    let readback = g.import_buffer(
        "readback",
        BufferDesc::new(256),
        ImportedBuffer {
            raw: vk::Buffer::null(),
            initial: ResourceState::Undefined,
            final_state: Some(Access::HostRead.into()),
        },
    );
    let color = g
        .add_pass("draw")
        .write(color, Access::ColorAttachmentWrite);
    let mut p = g.add_pass("copy");
    p.read(color, Access::TransferSrc);
    let _ = p.write(readback, Access::TransferDst);
    let plan = compile(g);
    assert_eq!(plan.pass_names(), ["draw", "copy"]);
    assert!(buffer_barriers(&plan, "copy", "readback").is_empty());
    assert_eq!(
        bmasks(&plan.final_barriers.buffers[0]),
        (S::TRANSFER, A::TRANSFER_WRITE, S::HOST, A::HOST_READ)
    );
}

#[test]
fn aliased_transient_waits_for_the_previous_occupant() {
    let build = || {
        let mut g = Graph::new();
        let a = g.create_image("a_tex", ImageDesc::d2(COLOR, 64, 64));
        let b = g.create_image("b_tex", ImageDesc::d2(COLOR, 64, 64));
        let c = g.create_image("c_tex", ImageDesc::d2(COLOR, 64, 64));
        let out = sink(&mut g, "out");
        let a = g.add_pass("p1").write(a, Access::ColorAttachmentWrite);
        let mut p = g.add_pass("p2");
        p.read(a, Access::FragmentShaderSampled);
        let b = p.write(b, Access::ColorAttachmentWrite);
        let mut p = g.add_pass("p3");
        p.read(b, Access::ComputeSampled);
        let c = p.write(c, Access::ComputeStorageWrite);
        let mut p = g.add_pass("p4");
        p.read(c, Access::FragmentShaderSampled);
        let out = p.write(out, Access::ColorAttachmentWrite);
        g.mark_output(out);
        g
    };
    let plan = compile(build());
    let place = |n: &str| plan.aliasing.placement(id_of(&plan, n)).unwrap().clone();
    let (pa, pb, pc, pout) = (place("a_tex"), place("b_tex"), place("c_tex"), place("out"));
    // a and b live together (p2): separate memory. c reuses a's, out reuses b's.
    assert_ne!(pa.block, pb.block);
    assert_eq!((pc.block, pc.offset), (pa.block, pa.offset));
    assert_eq!(pc.takes_over, vec![id_of(&plan, "a_tex")]);
    assert_eq!((pout.block, pout.offset), (pb.block, 0));
    assert_eq!(pout.takes_over, vec![id_of(&plan, "b_tex")]);
    assert_eq!(plan.aliasing.blocks.len(), 2);
    assert_eq!(plan.aliasing.bytes_without_aliasing, 3 * 16384 + 256);
    assert_eq!(plan.aliasing.bytes_with_aliasing, 2 * 16384);
    assert_eq!(plan.aliasing.bytes_saved, 256 + 16384);

    // c's first barrier waits on a's last use (fragment sampling), from UNDEFINED.
    assert_eq!(
        masks(&one_image_barrier(&plan, "p3", "c_tex")),
        (
            S::FRAGMENT_SHADER,
            A::NONE,
            S::COMPUTE_SHADER,
            A::SHADER_STORAGE_WRITE,
            L::UNDEFINED,
            L::GENERAL
        )
    );
    assert_eq!(
        masks(&one_image_barrier(&plan, "p4", "out")),
        (
            S::COMPUTE_SHADER,
            A::NONE,
            S::COLOR_ATTACHMENT_OUTPUT,
            A::COLOR_ATTACHMENT_WRITE,
            L::UNDEFINED,
            L::COLOR_ATTACHMENT_OPTIMAL
        )
    );

    // Without aliasing the same transient has nothing to wait for.
    let plan = build()
        .compile_with(
            &FakeSizer::default(),
            CompileOptions {
                alias_memory: false,
            },
        )
        .unwrap();
    assert_eq!(plan.aliasing.blocks.len(), 4);
    assert_eq!(plan.aliasing.bytes_saved, 0);
    assert_eq!(
        masks(&one_image_barrier(&plan, "p3", "c_tex")),
        (
            S::NONE,
            A::NONE,
            S::COMPUTE_SHADER,
            A::SHADER_STORAGE_WRITE,
            L::UNDEFINED,
            L::GENERAL
        )
    );
}

#[test]
fn aliased_buffer_waits_for_the_occupants_last_write() {
    let mut g = Graph::new();
    let s1 = g.create_buffer("scratch1", BufferDesc::new(1024));
    let s2 = g.create_buffer("scratch2", BufferDesc::new(1024));
    let keep = g.create_buffer("keep", BufferDesc::new(64));
    // p1 writes scratch1 (never read) and keep; p2 reads keep, writes scratch2.
    let mut p = g.add_pass("p1");
    let _ = p.write(s1, Access::ComputeStorageWrite);
    let keep = p.write(keep, Access::ComputeStorageWrite);
    let mut p = g.add_pass("p2");
    p.read(keep, Access::ComputeStorageRead);
    let s2 = p.write(s2, Access::TransferDst);
    g.mark_output(s2);
    let plan = compile(g);
    let p2 = plan.aliasing.placement(id_of(&plan, "scratch2")).unwrap();
    assert_eq!(p2.takes_over, vec![id_of(&plan, "scratch1")]);
    assert_eq!(
        bmasks(&one_buffer_barrier(&plan, "p2", "scratch2")),
        (
            S::COMPUTE_SHADER,
            A::SHADER_STORAGE_WRITE,
            S::TRANSFER,
            A::TRANSFER_WRITE
        )
    );
}

#[test]
fn vk_conversion() {
    let b = ImageBarrier {
        resource: ResourceId(0),
        range: SubresourceRange::new(1, 2, 3, 4),
        src_stage: S::COMPUTE_SHADER,
        src_access: A::SHADER_STORAGE_WRITE,
        dst_stage: S::FRAGMENT_SHADER,
        dst_access: A::SHADER_SAMPLED_READ,
        old_layout: L::GENERAL,
        new_layout: L::DEPTH_STENCIL_READ_ONLY_OPTIMAL,
    };
    let image = vk::Image::from_raw(7);
    let v = b.to_vk(image, aspect_mask(vk::Format::D24_UNORM_S8_UINT));
    assert_eq!(v.image, image);
    assert_eq!(v.src_stage_mask, S::COMPUTE_SHADER);
    assert_eq!(v.dst_access_mask, A::SHADER_SAMPLED_READ);
    assert_eq!(v.new_layout, L::DEPTH_STENCIL_READ_ONLY_OPTIMAL);
    assert_eq!(v.src_queue_family_index, vk::QUEUE_FAMILY_IGNORED);
    assert_eq!(
        v.subresource_range.aspect_mask,
        vk::ImageAspectFlags::DEPTH | vk::ImageAspectFlags::STENCIL
    );
    assert_eq!(
        (
            v.subresource_range.base_mip_level,
            v.subresource_range.level_count,
            v.subresource_range.base_array_layer,
            v.subresource_range.layer_count
        ),
        (1, 2, 3, 4)
    );
    let bb = BufferBarrier {
        resource: ResourceId(1),
        src_stage: S::TRANSFER,
        src_access: A::TRANSFER_WRITE,
        dst_stage: S::HOST,
        dst_access: A::HOST_READ,
    };
    let v = bb.to_vk(vk::Buffer::from_raw(9));
    assert_eq!((v.offset, v.size), (0, vk::WHOLE_SIZE));
    assert_eq!(v.dst_stage_mask, S::HOST);
}

/// A top-level acceleration structure rebuilt in a frame and traced by a
/// compute pass: its storage, last traced by the slot's previous frame,
/// waits for that trace (write after read) and is made visible to the
/// trace; the scratch waits for its previous build; the host-written
/// instances are made visible to the build.
#[test]
fn acceleration_structure_build_then_ray_query() {
    let imported = |g: &mut Graph<'static>, name: &str, initial: Access| {
        g.import_buffer(
            name,
            BufferDesc::new(4096),
            ImportedBuffer {
                raw: vk::Buffer::null(),
                initial: initial.into(),
                final_state: None,
            },
        )
    };
    let mut g = Graph::new();
    let instances = imported(&mut g, "instances", Access::HostWrite);
    let scratch = imported(&mut g, "scratch", Access::AccelerationStructureScratch);
    let tlas = imported(&mut g, "tlas", Access::ComputeAccelerationStructureRead);
    let out = g.create_image("out", ImageDesc::d2(COLOR, 8, 8));
    let mut build = g.add_pass("build");
    build.read(instances, Access::AccelerationStructureBuildInput);
    let _ = build.write(scratch, Access::AccelerationStructureScratch);
    let tlas = build.write(tlas, Access::AccelerationStructureWrite);
    let mut trace = g.add_pass("trace");
    trace.read(tlas, Access::ComputeAccelerationStructureRead);
    let out = trace.write(out, Access::ComputeStorageWrite);
    g.mark_output(out);
    let plan = compile(g);
    assert_eq!(plan.pass_names(), ["build", "trace"]);
    const BUILD: S = S::ACCELERATION_STRUCTURE_BUILD_KHR;
    assert_eq!(
        bmasks(&one_buffer_barrier(&plan, "build", "instances")),
        (S::HOST, A::HOST_WRITE, BUILD, A::SHADER_READ)
    );
    assert_eq!(
        bmasks(&one_buffer_barrier(&plan, "build", "tlas")),
        (
            S::COMPUTE_SHADER,
            A::NONE,
            BUILD,
            A::ACCELERATION_STRUCTURE_WRITE_KHR
        )
    );
    assert_eq!(
        bmasks(&one_buffer_barrier(&plan, "build", "scratch")),
        (
            BUILD,
            A::ACCELERATION_STRUCTURE_WRITE_KHR,
            BUILD,
            A::ACCELERATION_STRUCTURE_READ_KHR | A::ACCELERATION_STRUCTURE_WRITE_KHR
        )
    );
    assert_eq!(
        bmasks(&one_buffer_barrier(&plan, "trace", "tlas")),
        (
            BUILD,
            A::ACCELERATION_STRUCTURE_WRITE_KHR,
            S::COMPUTE_SHADER,
            A::ACCELERATION_STRUCTURE_READ_KHR
        )
    );
}

/// A frame that traces the structure without rebuilding it: read after
/// read, no barrier.
#[test]
fn acceleration_structure_traced_again_needs_no_barrier() {
    let mut g = Graph::new();
    let tlas = g.import_buffer(
        "tlas",
        BufferDesc::new(4096),
        ImportedBuffer {
            raw: vk::Buffer::null(),
            initial: Access::ComputeAccelerationStructureRead.into(),
            final_state: None,
        },
    );
    let out = g.create_image("out", ImageDesc::d2(COLOR, 8, 8));
    let mut trace = g.add_pass("trace");
    trace.read(tlas, Access::ComputeAccelerationStructureRead);
    let out = trace.write(out, Access::ComputeStorageWrite);
    g.mark_output(out);
    let plan = compile(g);
    assert!(buffer_barriers(&plan, "trace", "tlas").is_empty());
}
