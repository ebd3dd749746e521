//! Depth-range fitting (shaders/depth_range.glsl): a compute reduction of
//! the visible surfaces' nearest and farthest view distance. The cascades
//! of a later frame are split over that range instead of the whole view
//! depth, so their resolution goes where something is on screen. The value
//! reaches the CPU when the frame's slot is reused (frames in flight late).

use crate::frame_inputs::FrameInputs;
use crate::gbuffer::GBuffer;
use crate::pipelines::{compute_layout, PipelineSet, ShaderVariant};
use crate::PassesError;
use penumbra_device::ash::vk;
use penumbra_device::{DescriptorWriter, Gpu};
use penumbra_frame::{Access, Buffer, Graph, Handle};

/// The reduction's shader variant.
pub fn variant() -> ShaderVariant {
    ShaderVariant::new("depth_range.glsl", &[])
}

/// Builds the reduction pipeline.
pub fn build_pipelines(set: &mut PipelineSet, gpu: &Gpu) -> Result<(), PassesError> {
    use vk::DescriptorType as D;
    let types = [
        D::UNIFORM_BUFFER,
        D::COMBINED_IMAGE_SAMPLER,
        D::STORAGE_BUFFER,
    ];
    let layout = compute_layout(gpu, "depth_range.layout", &types, 0)?;
    set.add_compute(variant(), &layout)
}

/// The initial contents of the result buffer: an empty range.
pub const EMPTY: [u32; 2] = [0x7f7f_ffff, 0];

/// Decodes the result buffer: `(nearest, farthest)` view distance, `None`
/// when nothing was visible.
pub fn decode(bytes: &[u8]) -> Option<(f32, f32)> {
    let word = |i: usize| {
        bytes
            .get(4 * i..4 * i + 4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    };
    let (near, far) = (f32::from_bits(word(0)?), f32::from_bits(word(1)?));
    (far > 0.0 && near <= far && near.is_finite() && far.is_finite()).then_some((near, far))
}

/// Pixels on a side of the block one invocation reduces (`RANGE_TILE` in
/// shaders/depth_range.glsl).
const RANGE_TILE: u32 = 16;

/// Invocations per workgroup (`local_size_x` there).
const GROUP: u32 = 64;

/// Workgroups for a `w`×`h` depth image: one invocation per block.
fn groups(w: u32, h: u32) -> u32 {
    (w.div_ceil(RANGE_TILE) * h.div_ceil(RANGE_TILE)).div_ceil(GROUP)
}

/// Adds the reduction of `gbuffer`'s depth into `result` (two u32).
pub fn reduce<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    gbuffer: &GBuffer,
    result: Handle<Buffer>,
    pipelines: &'a PipelineSet,
) {
    let mut pass = g.add_pass("shadow.depth_range");
    pass.read(gbuffer.depth, Access::ComputeSampled);
    pass.read(frame.uniforms, Access::ComputeUniformBuffer);
    let result = pass.write(result, Access::ComputeStorageReadWrite);
    let (depth, uniforms, arena, sampler) = (
        gbuffer.depth,
        frame.uniforms,
        frame.arena,
        frame.samplers.nearest.raw(),
    );
    let (w, h) = frame.size;
    pass.record(move |ctx| {
        let pipeline = pipelines.get(&variant())?;
        let set = arena
            .borrow_mut()
            .allocate(pipeline.layout().set_layouts()[0])?;
        DescriptorWriter::new()
            .buffer(
                0,
                vk::DescriptorType::UNIFORM_BUFFER,
                ctx.buffer(uniforms)?,
                0,
                vk::WHOLE_SIZE,
            )
            .sampled(1, ctx.image_view(depth, None)?, sampler, ctx.layout(depth)?)
            .buffer(
                2,
                vk::DescriptorType::STORAGE_BUFFER,
                ctx.buffer(result)?,
                0,
                vk::WHOLE_SIZE,
            )
            .write(ctx.device, set);
        pipeline.bind(ctx.device, ctx.cmd);
        pipeline.bind_sets(ctx.device, ctx.cmd, &[set]);
        // SAFETY: `ctx.cmd` is the frame's command buffer, recording while the executor runs this
        // pass, and the executor recorded the pass's barriers first; the compute pipeline and its
        // set (the declared depth, uniforms and result buffer) are bound above; the group counts
        // cover the depth image's tiles.
        unsafe { ctx.device.cmd_dispatch(ctx.cmd, groups(w, h), 1, 1) };
        Ok(())
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decodes_ranges() {
        let bytes = |a: u32, b: u32| [a.to_le_bytes(), b.to_le_bytes()].concat();
        assert_eq!(decode(&bytes(EMPTY[0], EMPTY[1])), None);
        assert_eq!(
            decode(&bytes(2.0f32.to_bits(), 30.0f32.to_bits())),
            Some((2.0, 30.0))
        );
    }
}
