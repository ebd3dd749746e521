//! `penumbra-device`: the Vulkan layer of Penumbra.
//!
//! - [`Gpu`]: instance, validation (with synchronization validation and a
//!   message log tests can assert on), device choice (discrete, integrated,
//!   then CPU; `PENUMBRA_DEVICE` overrides), one graphics+compute queue,
//!   submissions on a timeline semaphore, deferred destruction.
//! - [`Buffer`], [`Image`], [`ImageView`], [`Sampler`], [`MemoryBlock`]: named
//!   RAII resources; memory only through gpu-allocator.
//! - [`transfer`]: staging uploads and readbacks.
//! - [`ShaderCompiler`]: GLSL variants to SPIR-V with shaderc, cached in memory and on disk.
//! - [`pipeline`]: layouts, graphics (dynamic rendering) and compute pipelines, a disk pipeline cache.
//! - [`TimestampPool`]: GPU timestamps in nanoseconds; [`DescriptorArena`]: per-frame descriptor sets.
//! - [`surface`]: window surfaces and swapchains (the viewer, presenting hosts).
//! - [`accel`]: acceleration structures for ray queries (where the device has them).
//! - [`Gpu::from_raw`]: a context on an application's own instance, device
//!   and queue, which it does not destroy ([`RawDevice`] lists what must be enabled).
//!
//! Errors are one enum, [`DeviceError`], whose messages name the object or file.

// Every unsafe block says why it is sound (issue 15); keep it that way.
#![warn(clippy::undocumented_unsafe_blocks)]

pub mod accel;
mod descriptors;
mod error;
mod gpu;
pub mod pipeline;
mod query;
mod resources;
pub mod shader;
pub mod surface;
pub mod transfer;
mod validation;

pub use ash;
pub use descriptors::{DescriptorArena, DescriptorWriter};
pub use error::{BindProblem, DeviceError, Result};
pub use gpu::{
    label_text, DeviceInfo, DeviceOptions, Gpu, KeyLimits, OptionalFeatures, RawDevice, DEVICE_ENV,
    VALIDATION_ENV,
};
pub use pipeline::{GraphicsDesc, Pipeline, PipelineCache, PipelineLayout};
pub use query::TimestampPool;
pub use resources::{
    format_aspect, format_texel_size, Buffer, Image, ImageInfo, ImageView, Memory, MemoryBlock,
    Sampler,
};
pub use shader::{ShaderCompiler, ShaderSources, ShaderStage};
pub use validation::{Severity, ValidationLog, ValidationMessage};
