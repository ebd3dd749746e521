//! What every pass of a frame reads: the frame's sizes, camera, per-frame
//! buffers, descriptor arena and shared samplers. It lives beneath the
//! passes and the [`crate::renderer`] facade that fills it in, so passes
//! depend downward only.

use glam::Mat4;
use penumbra_device::ash::vk;
use penumbra_device::{DescriptorArena, Sampler};
use penumbra_frame::Handle;
use std::cell::RefCell;

/// Samplers shared by the passes.
pub struct Samplers {
    /// Nearest, clamped (texel-exact reads of screen buffers).
    pub nearest: Sampler,
    /// Linear, clamped.
    pub linear: Sampler,
    /// Linear, repeating (material textures).
    pub linear_repeat: Sampler,
    /// Depth comparison with linear filtering: hardware 2×2 PCF.
    pub compare: Sampler,
}

/// What every pass of a frame may read: sizes, per-frame buffers and the
/// per-frame descriptor arena.
pub struct FrameInputs<'a> {
    /// Output size in pixels.
    pub size: (u32, u32),
    /// Frame uniforms (`FrameData` in shaders/common/frame.glsl).
    pub uniforms: Handle<penumbra_frame::Buffer>,
    /// The light list (`GpuLight[]`).
    pub lights: Handle<penumbra_frame::Buffer>,
    /// Number of lights in the list.
    pub light_count: u32,
    /// Scene positions.
    pub positions: Handle<penumbra_frame::Buffer>,
    /// Scene normals, uvs and vertex colours.
    pub attributes: Handle<penumbra_frame::Buffer>,
    /// Scene indices.
    pub indices: Handle<penumbra_frame::Buffer>,
    /// Descriptor sets for this frame.
    pub arena: &'a RefCell<DescriptorArena>,
    /// Per material: its texture's descriptor set, if textured.
    pub material_sets: &'a [Option<vk::DescriptorSet>],
    /// Shared samplers.
    pub samplers: &'a Samplers,
    /// The camera's view-projection, for culling what the camera cannot see.
    pub view_proj: Mat4,
}
