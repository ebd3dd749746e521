//! `penumbra-reference`: the ground truth every Penumbra effect is measured
//! against, a CPU ray tracer over the scene's triangles.
//!
//! The renderer's G-buffer decides *where* the reference looks: a
//! [`SurfacePoints`] list is built from a [`penumbra_passes::FrameCapture`]'s
//! depth and normals (or from any list of positions and normals), and the
//! reference evaluates exact visibility and occlusion at exactly those points,
//! so the error measured afterwards is the effect's own and not the
//! rasterizer's.
//!
//! - [`Tracer`]: a BVH (from the `obvhs` crate) over every scene triangle with
//!   a watertight ray/triangle test; any-hit occlusion of a segment, closest
//!   hit, and the surface offset that keeps a ray from hitting the surface it
//!   starts on (see [`Tracer::epsilon`]). Alpha-tested materials are cut out
//!   where their alpha is below the cutoff, sampled as the renderer samples.
//! - [`Reference`]: the quantities, per point, in parallel (rayon) and
//!   deterministic (per-point, per-sample hashes; identical across runs and
//!   thread counts):
//!   - [`Reference::hard_visibility`]: one ray per light;
//!   - [`Reference::soft_visibility`]: stratified samples over the light's
//!     extent (a disk for point and spot lights, a cone of directions for the sun);
//!   - [`Reference::ambient`]: ambient visibility `1 − occlusion` with
//!     cosine-weighted binary occlusion within a radius, and the bent normal;
//!   - [`Reference::environment_irradiance`]: the occluded sky's irradiance
//!     over π from the same rays;
//!   - [`Reference::environment_map_irradiance`]: a map's irradiance with
//!     visibility to any distance, importance-sampled from the map and the
//!     cosine lobe (the truth for environment lights and their ambient).
//!
//!   [`Reference::evaluate`] does several of these for a frame capture and
//!   returns [`ReferenceMaps`] with background pixels set to NaN.
//! - [`Cache`]: results on disk keyed by a hash of everything they depend on,
//!   so a benchmark rerun is instant; a miss or a corrupt file recomputes.
//! - [`metrics`]: mean absolute error, RMSE and the misclassified fraction over
//!   non-background pixels, FLIP and SSIM for whole images.
//!
//! - [`sweep`]: stability sweeps as data, recorded by the tests and drawn by
//!   `penumbra bench --sweeps`.
//!
//! A progress bar is drawn on stderr while a quantity is computed, only when
//! stderr is a terminal.

#![warn(missing_docs)]
// Every unsafe block says why it is sound (issue 15); keep it that way.
#![warn(clippy::undocumented_unsafe_blocks)]

mod cache;
mod cutout;
mod environment;
pub mod metrics;
mod points;
mod reference;
mod sampling;
pub mod sweep;
mod tracer;

pub use cache::Cache;
pub use points::{SurfacePoint, SurfacePoints};
pub use reference::{
    Ambient, AoParams, Reference, ReferenceMaps, Request, SoftShadowParams, MAX_SAMPLES_PER_AXIS,
};
pub use sampling::{hash_u32, sample_hash};
pub use sweep::{Series, Sweep, SweepError};
pub use tracer::{Tracer, EPSILON_SCALE};

/// Bumped whenever a change to this crate can change a result, so that
/// results cached by an older version are never read.
pub const CODE_VERSION: u32 = 2;

/// Errors of the reference tracer and its metrics.
#[derive(Debug, thiserror::Error)]
pub enum ReferenceError {
    /// A frame capture lacks an image the reference needs.
    #[error("the frame capture has no {target} image (capture CaptureTarget::{target})")]
    MissingCapture {
        /// The capture target's name.
        target: &'static str,
    },
    /// Two inputs that must have the same number of elements do not.
    #[error("{what}: expected {expected} elements, got {actual}")]
    SizeMismatch {
        /// Which input.
        what: String,
        /// The number it must have.
        expected: usize,
        /// The number it has.
        actual: usize,
    },
    /// A light cannot be evaluated.
    #[error("light {index} (`{name}`): {reason}")]
    InvalidLight {
        /// Index in the light list.
        index: usize,
        /// The light's name.
        name: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A parameter is out of its range.
    #[error("invalid parameter `{name}`: {reason}")]
    InvalidParameter {
        /// The parameter.
        name: &'static str,
        /// Why.
        reason: String,
    },
    /// A metric was asked of images or maps with no pixel to compare.
    #[error("{metric}: no pixel to compare (every reference pixel is background)")]
    NoPixels {
        /// The metric.
        metric: &'static str,
    },
    /// A test value at a non-background pixel is NaN or infinite.
    #[error("{metric}: the test value at pixel {index} is not finite ({value})")]
    NonFiniteTest {
        /// The metric.
        metric: &'static str,
        /// Pixel index.
        index: usize,
        /// The value found.
        value: f32,
    },
    /// An image is too small for a metric's window.
    #[error("{metric}: a {width}×{height} image is smaller than the {window}×{window} window")]
    ImageTooSmall {
        /// The metric.
        metric: &'static str,
        /// Image width.
        width: u32,
        /// Image height.
        height: u32,
        /// Window side.
        window: u32,
    },
}

/// Result with [`ReferenceError`].
pub type Result<T, E = ReferenceError> = std::result::Result<T, E>;
