//! `penumbra-frame`: the frame graph (render graph) of Penumbra.
//!
//! Effects declare, each frame, the resources they create or import and the
//! passes that read and write them; the graph compiles that into a plan the
//! GPU executor (`execute.rs`, built on `penumbra-device`) runs. Declaration,
//! compilation and aliasing are pure logic: they know `ash::vk` types but no
//! device, so they are tested without a GPU.
//!
//! ```
//! use ash::vk;
//! use penumbra_frame::*;
//!
//! struct Sizer;
//! impl MemorySizer for Sizer {
//!     fn image_requirements(&self, d: &ImageDesc, _: vk::ImageUsageFlags) -> MemoryRequirement {
//!         let size = u64::from(d.extent.width * d.extent.height) * 4;
//!         MemoryRequirement { size, alignment: 256, type_bits: 1 }
//!     }
//!     fn buffer_requirements(&self, d: &BufferDesc, _: vk::BufferUsageFlags) -> MemoryRequirement {
//!         MemoryRequirement { size: d.size, alignment: 256, type_bits: 1 }
//!     }
//! }
//!
//! let mut g = Graph::new();
//! let depth = g.create_image("gbuffer.depth", ImageDesc::d2(vk::Format::D32_SFLOAT, 256, 256));
//! let mut p = g.add_pass("gbuffer");
//! let depth = p.write(depth, Access::DepthAttachmentWrite);
//! p.record(move |ctx| {
//!     let _view = ctx.image_view(depth, None)?;
//!     Ok(())
//! });
//! g.mark_output(depth);
//! let plan = g.compile(&Sizer).unwrap();
//! assert_eq!(plan.pass_names(), ["gbuffer"]);
//! ```
//!
//! Pieces:
//! - [`access`]: the access table (stages, access masks, layouts, usage);
//! - [`Graph`] / [`PassBuilder`]: declaration with typed, versioned
//!   [`Handle`]s and per-subresource ranges;
//! - [`Graph::compile`]: culling, ordering, barriers ([`compile`] module docs
//!   give every rule);
//! - [`alias`]: transient lifetimes and memory aliasing;
//! - [`plan_cache`]: reusing last frame's plan when the graph is unchanged;
//! - [`PassContext`] / [`ResourceResolver`]: what record closures see.
//!
//! How the executor consumes a [`CompiledGraph`]:
//! 1. allocate each [`MemoryBlock`] of `plan.aliasing.blocks`; for each
//!    transient with a [`Placement`], create it from `desc` with exactly
//!    `image_usage` / `buffer_usage` and bind it at (block, offset); check
//!    imported resources' usage contains theirs;
//! 2. for each `i` in `0..plan.passes.len()`: record `passes[i].barriers` as
//!    one `vkCmdPipelineBarrier2` (via [`ImageBarrier::to_vk`] with
//!    [`aspect_mask`] and [`BufferBarrier::to_vk`]), then take the closure
//!    with [`CompiledGraph::take_record`] and call it with a
//!    [`PassContext::new`] built from `&plan.passes[i]` and `&plan.resources`;
//! 3. record `plan.final_barriers`.

// Every unsafe block says why it is sound (issue 15); keep it that way.
#![warn(clippy::undocumented_unsafe_blocks)]

pub mod access;
pub mod alias;
pub mod compile;
mod context;
mod error;
pub mod execute;
mod graph;
mod hash;
pub mod plan_cache;
pub mod profile;
mod resource;

pub use access::{
    aspect_mask, has_depth, has_stencil, is_depth_stencil_format, Access, AccessInfo, AccessTarget,
};
pub use alias::{AliasPlan, Lifetime, MemoryBlock, MemoryRequirement, MemorySizer, Placement};
pub use compile::{
    BarrierGroup, BufferBarrier, CompileOptions, CompiledGraph, CompiledPass, ImageBarrier,
    ResourceInfo,
};
pub use context::{PassContext, ResourceResolver};
pub use error::{GraphError, PassError, MARK_OUTPUT};
pub use graph::{Graph, PassAccess, PassBuilder, RecordFn};
pub use plan_cache::PlanCache;
pub use resource::{
    Buffer, BufferDesc, Handle, Image, ImageDesc, Import, ImportedBuffer, ImportedImage,
    ImportedRaw, ResourceDesc, ResourceId, ResourceKind, ResourceState, ResourceType,
    SubresourceRange, MAX_SUBRESOURCES,
};
