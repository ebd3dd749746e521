//! Penumbra's effects layer: the scene model, and (as they are written) the
//! passes that render shadows and ambient occlusion from it and the
//! `Renderer` facade that strings them into a frame graph.
//!
//! - [`scene`]: world-space meshes, materials, lights and cameras loaded from
//!   glTF 2.0 files or from the built-in scenes.
//! - [`gpu_scene`]: the scene's geometry and materials in GPU buffers.
//! - [`pipelines`]: shader variants (file + defines) and the pipelines built
//!   from them up front.
//! - One module per effect, each a free function that adds its passes to the
//!   frame graph: [`gbuffer`], [`light_lists`] (which lights reach each
//!   screen tile), [`shadow`], [`ao`] (screen-space ambient and directional
//!   occlusion, and the environment light), [`lighting`], [`tonemap`].
//! - [`frame_inputs`]: what every pass of a frame reads, beneath the passes
//!   (they depend on it, never on the facade).
//! - [`renderer`]: the facade that builds each frame's graph from
//!   (scene, camera, [`settings::RenderSettings`]).
//! - [`soak`]: long runs of changing settings that check memory stays flat
//!   (the soak benchmark and the test suite's short soak).
//! - [`target`]: application-owned render targets (the embedding API);
//!   [`debug_view`]: cascades, atlas, shadow visibility, AO and bent normals
//!   as images (`settings.debug_view`).
//! - [`recipe`]: capture recipes (scene, camera, settings, views in one
//!   versioned JSON file) and rendering them.
//!
//! # Embedding
//!
//! A host application can keep its own Vulkan objects and hand the renderer
//! an image to draw into:
//!
//! 1. **Context.** Wrap the host's instance, device and queue with
//!    `penumbra_device::Gpu::from_raw` (a `RawDevice` lists the handles
//!    and what the host must have enabled: Vulkan 1.3 with
//!    `dynamicRendering`, `synchronization2` and `timelineSemaphore`; the
//!    context never destroys them), or let the renderer create everything
//!    with `Gpu::new`. When the host submits to the same queue from another
//!    thread it does so through `Gpu::with_queue`.
//! 2. **Renderer.** `Renderer::new(&gpu, &scene)` uploads the scene and
//!    builds its pipelines.
//! 3. **Target.** Describe the host's image as an [`ExternalTarget`]: handle,
//!    format, extent, the state it is in (`ResourceState::Undefined` when
//!    its contents do not matter) and the state to leave it in (e.g.
//!    `Access::FragmentShaderSampled` or `Access::TransferSrc`). It needs
//!    `COLOR_ATTACHMENT` usage plus what the final state needs.
//! 4. **Frames.** [`Renderer::render_into`] imports the image into the
//!    frame graph, which derives every transition, and writes the display
//!    image into it (scaled when the extents differ, sRGB-encoded for UNORM
//!    formats). [`Renderer::render_into_with`] adds captures and
//!    semaphores to wait on and signal
//!    (`penumbra_frame::execute::SubmitSync`), e.g. a swapchain's acquire
//!    and present semaphores with [`ExternalTarget::swapchain`].
//! 5. **Moving objects.** `Renderer::set_mesh_transform(mesh, transform)`
//!    places a scene mesh anew (relative to how it was loaded) for the next
//!    frame: its vertices are copied in on the GPU before the frame reads
//!    them, and only the cached shadow tiles it leaves or enters are redrawn.
//! 6. **Synchronization and timings.** The returned `Submission`'s
//!    `timeline_value` is signalled on the context's timeline when the frame
//!    is done: `renderer.executor().wait(submission)` blocks on it. Work the
//!    host submits later to the same queue is ordered after the frame's
//!    final barrier. `renderer.executor().profile()` holds each pass's GPU
//!    and CPU times (after `renderer.finish()`, or once frames-in-flight
//!    slots are reused).
//!
//! ```no_run
//! # use penumbra_device::{ash::vk, DeviceOptions, Gpu};
//! # use penumbra_frame::{Access, ResourceState};
//! # use penumbra_passes::{scene::Scene, ExternalTarget, RenderSettings, Renderer};
//! # fn demo(host_image: vk::Image) -> Result<(), Box<dyn std::error::Error>> {
//! let gpu = Gpu::new(&DeviceOptions::default())?; // or unsafe { Gpu::from_raw(raw) }
//! let scene = Scene::builtin("demo")?;
//! let mut renderer = Renderer::new(&gpu, &scene)?;
//! let settings = RenderSettings { width: 640, height: 360, ..RenderSettings::default() };
//! let target = ExternalTarget::new(host_image, vk::Format::R8G8B8A8_SRGB,
//!     vk::Extent2D { width: 640, height: 360 })
//!     .with_final_state(ResourceState::Access(Access::TransferSrc));
//! let submission = renderer.render_into(&scene.cameras[0], &settings, &target)?;
//! renderer.executor().wait(submission)?;
//! renderer.finish()?;
//! for pass in renderer.executor().profile().summary() {
//!     println!("{}: {:?} ms", pass.name, pass.gpu_ms_median);
//! }
//! # Ok(()) }
//! ```
//!
//! `examples/embed` is a complete host (own instance, device, image,
//! readback); `penumbra view` presents through `penumbra_device::surface`.

// Every unsafe block says why it is sound (issue 15); keep it that way.
#![warn(clippy::undocumented_unsafe_blocks)]

pub mod ao;
pub mod capture;
pub mod cluster_cull;
pub mod debug_view;
pub mod depth_pyramid;
pub mod environment_lights;
pub mod frame_inputs;
pub mod gbuffer;
pub mod gpu_scene;
pub mod history;
pub mod light_lists;
pub mod lighting;
pub mod pipelines;
pub mod ray_scene;
pub mod recipe;
pub mod renderer;
pub mod scene;
pub mod settings;
pub mod shadow;
pub mod soak;
pub mod target;
pub mod tonemap;

pub use capture::{Capture, CaptureTarget, FrameCapture};
pub use debug_view::DebugView;
pub use renderer::Renderer;
pub use settings::RenderSettings;
pub use target::ExternalTarget;

/// Errors of the effects layer.
#[derive(Debug, thiserror::Error)]
pub enum PassesError {
    /// A device-layer failure.
    #[error(transparent)]
    Device(#[from] penumbra_device::DeviceError),
    /// A frame failed to compile or execute.
    #[error(transparent)]
    Frame(#[from] penumbra_frame::execute::FrameError),
    /// A frame graph declaration error.
    #[error(transparent)]
    Graph(#[from] penumbra_frame::GraphError),
    /// A scene failed to load.
    #[error(transparent)]
    Scene(#[from] scene::SceneError),
    /// A pass asked for a pipeline that was not built up front.
    #[error("no pipeline for shader variant {0} (not built up front)")]
    MissingPipeline(String),
    /// A setting is impossible.
    #[error("invalid setting `{name}`: {reason}")]
    InvalidSetting {
        /// The setting.
        name: String,
        /// Why.
        reason: String,
    },
    /// A pass was declared without an input its shader variant reads.
    #[error("pass `{pass}` needs {input}, which was not given")]
    MissingInput {
        /// The pass.
        pass: String,
        /// What is missing.
        input: String,
    },
    /// An environment map could not be decoded or used.
    #[error("environment `{name}`: {reason}")]
    Environment {
        /// The environment's name (file or built-in).
        name: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A capture was requested from a frame rendered without one.
    #[error("the frame was rendered without a capture")]
    NoCapture,
}
