//! Tiled light lists (shaders/light_lists.glsl): a compute pass that gives
//! each [`TILE`]×[`TILE`]-pixel screen tile a bitmask of the lights that can
//! reach a visible surface in it, from each light's range sphere and spot
//! cone against the tile's depth bounds (directional lights reach every
//! tile). The shadow resolve and the lighting pass then visit only those
//! lights, so their cost follows the lights around a pixel instead of all
//! of the scene's (issue 18).
//!
//! One invocation handles one tile (reading its 256 depths itself), with no
//! shared memory or barriers: on lavapipe a 16×16 workgroup reducing the
//! depths with shared atomics and barriers cost several times more.
//!
//! The tests are conservative: a light left out of a tile has zero
//! attenuation at every pixel of it, so the lit image does not change. Its
//! shadow-mask channel there reads 1 (the light does not reach).

use crate::frame_inputs::FrameInputs;
use crate::gbuffer::GBuffer;
use crate::pipelines::{compute_layout, PipelineSet, ShaderVariant};
use crate::PassesError;
use penumbra_device::ash::vk;
use penumbra_device::{DescriptorWriter, Gpu};
use penumbra_frame::{Access, Buffer, BufferDesc, Graph, Handle};

/// Side of a tile in pixels (`LIGHT_TILE` in shaders/common/light_lists.glsl).
pub const TILE: u32 = 16;

/// The pass's shader variant.
pub fn variant() -> ShaderVariant {
    ShaderVariant::new("light_lists.glsl", &[])
}

/// Builds the pass's pipeline.
pub fn build_pipelines(set: &mut PipelineSet, gpu: &Gpu) -> Result<(), PassesError> {
    use vk::DescriptorType as D;
    let types = [
        D::UNIFORM_BUFFER,
        D::STORAGE_BUFFER,
        D::COMBINED_IMAGE_SAMPLER,
        D::STORAGE_BUFFER,
    ];
    let layout = compute_layout(gpu, "light_lists.layout", &types, 0)?;
    set.add_compute(variant(), &layout)
}

/// Tiles across and down for a `size` in pixels.
pub fn tile_counts(size: (u32, u32)) -> (u32, u32) {
    (size.0.div_ceil(TILE), size.1.div_ceil(TILE))
}

/// Bytes of the lists for `light_count` lights at `size`: one u32 per 32
/// lights per tile.
pub fn list_bytes(size: (u32, u32), light_count: u32) -> u64 {
    let (x, y) = tile_counts(size);
    u64::from(x) * u64::from(y) * u64::from(light_count.div_ceil(32)).max(1) * 4
}

/// Whether a frame with `light_count` lights gets lists: any light at all.
pub fn applies(light_count: u32) -> bool {
    light_count > 0
}

/// Adds the pass and returns the lists (`uint[]`, see
/// shaders/common/light_lists.glsl for the layout).
pub fn light_lists<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    gbuffer: &GBuffer,
    pipelines: &'a PipelineSet,
) -> Handle<Buffer> {
    let lists = g.create_buffer(
        "light_lists.tiles",
        BufferDesc::new(list_bytes(frame.size, frame.light_count)),
    );
    let mut pass = g.add_pass("light_lists");
    pass.read(gbuffer.depth, Access::ComputeSampled);
    pass.read(frame.uniforms, Access::ComputeUniformBuffer);
    pass.read(frame.lights, Access::ComputeStorageRead);
    let lists = pass.write(lists, Access::ComputeStorageWrite);
    let (depth, uniforms, lights, arena, sampler) = (
        gbuffer.depth,
        frame.uniforms,
        frame.lights,
        frame.arena,
        frame.samplers.nearest.raw(),
    );
    let (tiles_x, tiles_y) = tile_counts(frame.size);
    pass.record(move |ctx| {
        let pipeline = pipelines.get(&variant())?;
        let set = arena
            .borrow_mut()
            .allocate(pipeline.layout().set_layouts()[0])?;
        let storage = vk::DescriptorType::STORAGE_BUFFER;
        DescriptorWriter::new()
            .buffer(
                0,
                vk::DescriptorType::UNIFORM_BUFFER,
                ctx.buffer(uniforms)?,
                0,
                vk::WHOLE_SIZE,
            )
            .buffer(1, storage, ctx.buffer(lights)?, 0, vk::WHOLE_SIZE)
            .sampled(2, ctx.image_view(depth, None)?, sampler, ctx.layout(depth)?)
            .buffer(3, storage, ctx.buffer(lists)?, 0, vk::WHOLE_SIZE)
            .write(ctx.device, set);
        pipeline.bind(ctx.device, ctx.cmd);
        pipeline.bind_sets(ctx.device, ctx.cmd, &[set]);
        // SAFETY: `ctx.cmd` is the frame's command buffer, recording while the executor runs this
        // pass, and the executor recorded the pass's barriers first; the compute pipeline and its
        // set (the declared depth, uniforms, lights and lists) are bound above; one invocation
        // per tile in groups of 8×8, and the lists buffer holds every tile's words
        // (`list_bytes`).
        unsafe {
            ctx.device
                .cmd_dispatch(ctx.cmd, tiles_x.div_ceil(8), tiles_y.div_ceil(8), 1)
        };
        Ok(())
    });
    lists
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_follow_tiles_and_lights() {
        assert_eq!(tile_counts((1280, 720)), (80, 45));
        assert_eq!(tile_counts((17, 1)), (2, 1));
        assert_eq!(list_bytes((32, 16), 1), 2 * 4);
        assert_eq!(list_bytes((32, 16), 33), 2 * 2 * 4);
        assert!(applies(1) && applies(4096));
        assert!(!applies(0));
    }

    #[test]
    fn shader_compiles() {
        let compiler =
            penumbra_device::ShaderCompiler::new(crate::pipelines::shader_sources(), None).unwrap();
        compiler
            .compile(variant().file, penumbra_device::ShaderStage::Compute, &[])
            .unwrap();
    }
}
