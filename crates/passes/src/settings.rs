//! Render settings: plain data shared by the CLI, the benchmark and tests.

use crate::shadow::ShadowSettings;
use serde::{Deserialize, Serialize};

pub use crate::ao::{AmbientSource, AoMethod, AoSettings};

/// Everything that decides how a frame is rendered.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RenderSettings {
    /// Output width in pixels.
    pub width: u32,
    /// Output height in pixels.
    pub height: u32,
    /// Multiplier from radiance to display before the tone curve.
    pub exposure: f32,
    /// Uniform ambient irradiance (linear RGB), used instead of the sky when
    /// `ao.ambient` is [`AmbientSource::Uniform`].
    pub ambient: [f32; 3],
    /// Radiance where no surface is (linear RGB).
    pub background: [f32; 3],
    /// Shadow maps, filters and bias.
    pub shadows: ShadowSettings,
    /// Ambient occlusion and the ambient light (method, samples, radius, sky).
    #[serde(default)]
    pub ao: AoSettings,
    /// Tiled light lists ([`crate::light_lists`]): the shadow resolve and
    /// the lighting visit only the lights that can reach each screen tile.
    /// The lit image is the same either way; off is the benchmark's
    /// baseline (every pixel evaluates every light).
    #[serde(default = "light_lists_default")]
    pub light_lists: bool,
    /// Cluster culling on the device ([`crate::cluster_cull`]) with one
    /// indirect draw per pipeline, where the device can
    /// ([`penumbra_device::OptionalFeatures::indirect_draws`]); off, or on
    /// a device without it, the CPU culls and draws cluster by cluster.
    /// [`crate::gbuffer::GeometryStats::device_culled`] says which ran.
    #[serde(default = "light_lists_default")]
    pub device_culling: bool,
    /// With device culling, also cull the camera's clusters hidden behind
    /// others: in two phases, first the clusters visible last frame, then
    /// the rest against the depth pyramid of what the first drew (so no
    /// frame misses what it should show). The image is the same either way.
    #[serde(default = "light_lists_default")]
    pub occlusion_culling: bool,
    /// Where no other pass reads the shadows apart and the ambient term is
    /// the environment's, the shadow resolve shades the pixels itself
    /// ([`crate::shadow::resolve::resolve_radiance`]) and no lighting pass
    /// runs. The image is the same within a code value; off is the
    /// baseline (the resolve's summed direct light, read by the lighting).
    #[serde(default = "light_lists_default")]
    pub shade_in_resolve: bool,
    /// Benchmark mode: also run each method's floor pass (the minimal pass
    /// reading the same inputs with no math) so its cost can be compared.
    #[serde(default)]
    pub measure_floors: bool,
    /// Show an intermediate (cascades, atlas, a shadow mask, AO, bent
    /// normals) instead of the lit image; `None` for the lit image.
    #[serde(default)]
    pub debug_view: Option<crate::debug_view::DebugView>,
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self {
            width: 1280,
            height: 720,
            exposure: 0.5,
            ambient: [0.3, 0.34, 0.4],
            background: [0.55, 0.65, 0.85],
            shadows: ShadowSettings::default(),
            ao: AoSettings::default(),
            light_lists: true,
            device_culling: true,
            occlusion_culling: true,
            shade_in_resolve: true,
            measure_floors: false,
            debug_view: None,
        }
    }
}

/// The default of the switches that are on unless turned off.
fn light_lists_default() -> bool {
    true
}

impl RenderSettings {
    /// Whether the G-buffer writes motion vectors: when anything
    /// accumulates over frames.
    pub fn wants_motion_vectors(&self) -> bool {
        self.ao.accumulates() || self.shadows.accumulates()
    }

    /// Whether any pass of the frame traces rays: a ray-traced or hybrid
    /// shadow filter, or ray-traced AO.
    pub fn traces_rays(&self) -> bool {
        self.shadows.filter.traces_rays() || self.ao.method == crate::ao::AoMethod::RayTraced
    }

    /// Whether the resolve records which lookups the hybrid traced: for
    /// the `traced` debug view of a hybrid frame.
    pub fn records_traced_lookups(&self) -> bool {
        matches!(
            self.debug_view,
            Some(crate::debug_view::DebugView::Traced { .. })
        ) && matches!(
            self.shadows.filter,
            crate::shadow::ShadowFilter::Hybrid { .. }
        )
    }

    /// Whether a frame with `light_count` lights uses tiled light lists:
    /// when they are on and the lights fit in a list.
    pub fn uses_light_lists(&self, light_count: u32) -> bool {
        self.light_lists && crate::light_lists::applies(light_count)
    }

    /// Checks the settings, naming the first bad one.
    pub fn validate(&self, max_dimension: u32) -> Result<(), crate::PassesError> {
        let bad = |name: &str, reason: String| {
            Err(crate::PassesError::InvalidSetting {
                name: name.into(),
                reason,
            })
        };
        if self.width == 0 || self.height == 0 {
            return bad(
                "size",
                format!("{}x{} has a zero side", self.width, self.height),
            );
        }
        if self.width > max_dimension || self.height > max_dimension {
            return bad(
                "size",
                format!(
                    "{}x{} exceeds the device limit {max_dimension}",
                    self.width, self.height
                ),
            );
        }
        if !(self.exposure.is_finite() && self.exposure > 0.0) {
            return bad(
                "exposure",
                format!("{} must be a positive number", self.exposure),
            );
        }
        if self
            .ambient
            .iter()
            .chain(&self.background)
            .any(|c| !c.is_finite() || *c < 0.0)
        {
            return bad(
                "ambient",
                format!("{:?} must be non-negative numbers", self.ambient),
            );
        }
        Ok(())
    }
}
