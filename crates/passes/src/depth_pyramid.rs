//! The depth pyramid (shaders/depth_pyramid.glsl) that occlusion culling
//! tests cluster boxes against: level 0 is half the G-buffer's size, each
//! texel the farthest depth of the 2×2 below it (and of the odd last row
//! or column), down to one texel. The levels are rows of floats in one
//! buffer (see the shader for why not image mips). Built from the depth of what the first
//! culling phase drew (the clusters visible last frame), so whatever it
//! hides is hidden by geometry of this frame.

use crate::frame_inputs::FrameInputs;
use crate::pipelines::{compute_layout, PipelineSet, ShaderVariant};
use crate::PassesError;
use penumbra_device::ash::vk;
use penumbra_device::{DescriptorWriter, Gpu};
use penumbra_frame::{Access, Buffer, BufferDesc, Graph, Handle, Image};

/// The pass's shader variant.
pub fn variant() -> ShaderVariant {
    ShaderVariant::new("depth_pyramid.glsl", &[])
}

/// Builds the reduction pipeline.
pub fn build_pipelines(set: &mut PipelineSet, gpu: &Gpu) -> Result<(), PassesError> {
    use vk::DescriptorType as D;
    let types = [D::COMBINED_IMAGE_SAMPLER, D::STORAGE_BUFFER];
    let layout = compute_layout(gpu, "depth_pyramid.layout", &types, 12)?;
    set.add_compute(variant(), &layout)
}

/// The pyramid of a `size`-pixel frame: level 0's size and the level count
/// (down to one texel).
pub fn extent((w, h): (u32, u32)) -> ((u32, u32), u32) {
    let base = (w.div_ceil(2).max(1), h.div_ceil(2).max(1));
    let levels = 32 - base.0.max(base.1).leading_zeros();
    (base, levels)
}

/// Size of level `level` of a pyramid whose level 0 is `base`: halving,
/// rounding down, at least 1 (`pyramid_size` in
/// shaders/common/depth_pyramid.glsl).
pub fn level_size(base: (u32, u32), level: u32) -> (u32, u32) {
    ((base.0 >> level).max(1), (base.1 >> level).max(1))
}

/// Floats in a pyramid of `levels` levels over `base`.
pub fn texel_count(base: (u32, u32), levels: u32) -> u64 {
    (0..levels)
        .map(|l| {
            let (w, h) = level_size(base, l);
            u64::from(w) * u64::from(h)
        })
        .sum()
}

/// A built pyramid: its buffer and shape.
#[derive(Debug, Clone, Copy)]
pub struct DepthPyramid {
    /// The levels' floats.
    pub buffer: Handle<Buffer>,
    /// Level 0's size.
    pub base: (u32, u32),
    /// Number of levels.
    pub levels: u32,
}

/// Adds the reduction passes over `depth` (the G-buffer's) and returns the
/// pyramid.
pub fn build<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    depth: Handle<Image>,
    pipelines: &'a PipelineSet,
) -> DepthPyramid {
    let (base, levels) = extent(frame.size);
    let bytes = texel_count(base, levels) * 4;
    let mut buffer = g.create_buffer("depth_pyramid", BufferDesc::new(bytes));
    for level in 0..levels {
        let mut pass = g.add_pass(format!("depth_pyramid.level{level}"));
        pass.read(depth, Access::ComputeSampled);
        buffer = if level == 0 {
            pass.write(buffer, Access::ComputeStorageWrite)
        } else {
            pass.write(buffer, Access::ComputeStorageReadWrite)
        };
        let (w, h) = level_size(base, level);
        let (arena, sampler, written) = (frame.arena, frame.samplers.nearest.raw(), buffer);
        pass.record(move |ctx| {
            let pipeline = pipelines.get(&variant())?;
            let set = arena
                .borrow_mut()
                .allocate(pipeline.layout().set_layouts()[0])?;
            DescriptorWriter::new()
                .sampled(0, ctx.image_view(depth, None)?, sampler, ctx.layout(depth)?)
                .buffer(
                    1,
                    vk::DescriptorType::STORAGE_BUFFER,
                    ctx.buffer(written)?,
                    0,
                    vk::WHOLE_SIZE,
                )
                .write(ctx.device, set);
            pipeline.bind(ctx.device, ctx.cmd);
            pipeline.bind_sets(ctx.device, ctx.cmd, &[set]);
            let push = [base.0, base.1, level];
            pipeline.push_constants(ctx.device, ctx.cmd, bytemuck::cast_slice(&push));
            // SAFETY: `ctx.cmd` is the frame's command buffer, recording while the executor runs
            // this pass, and the executor recorded the pass's barriers first; the compute pipeline
            // and its set (the declared depth and pyramid buffer) are bound above; the group
            // counts cover the level, whose texels lie inside the buffer (`texel_count`).
            unsafe {
                ctx.device
                    .cmd_dispatch(ctx.cmd, w.div_ceil(8), h.div_ceil(8), 1)
            };
            Ok(())
        });
    }
    DepthPyramid {
        buffer,
        base,
        levels,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_follow_vulkans_mip_sizes_down_to_one_texel() {
        assert_eq!(extent((1280, 720)), ((640, 360), 10));
        assert_eq!(level_size((640, 360), 4), (40, 22));
        assert_eq!(level_size((640, 360), 9), (1, 1));
        assert_eq!(extent((5, 3)), ((3, 2), 2));
        assert_eq!(level_size((3, 2), 1), (1, 1));
        assert_eq!(extent((1, 1)), ((1, 1), 1));
        assert_eq!(texel_count((3, 2), 2), 6 + 1);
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
