//! Shadow settings: plain data (serde), shared by the API, the CLI and the benchmark.

use serde::{Deserialize, Serialize};

/// How the shadow test filters the map (percentage-closer filtering:
/// compare a neighbourhood of texels, average the results).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ShadowFilter {
    /// No shadows: every light is fully visible.
    #[default]
    Off,
    /// One nearest depth compare (the baseline).
    Hard,
    /// Hardware bilinear comparison (2×2 percentage-closer filtering).
    Hw2x2,
    /// `size`×`size` hardware 2×2 taps one texel apart (3, 5 or 7): a
    /// tent-weighted (size+1)² texel footprint from size² samples.
    Grid {
        /// Taps per side.
        size: u32,
    },
    /// `taps` hardware taps on a Poisson disk of [`ShadowSettings::filter_radius`]
    /// texels, rotated per pixel by interleaved gradient noise (8, 16, 32, 64).
    Poisson {
        /// Number of taps.
        taps: u32,
    },
    /// A stratified `sqrt(taps)`² grid, jittered per pixel (for comparison with Poisson).
    Jittered {
        /// Number of taps (a square number).
        taps: u32,
    },
    /// Poisson PCF with four probe taps first; the full kernel only where
    /// the probes disagree (the penumbra).
    Adaptive {
        /// Taps of the full kernel.
        taps: u32,
    },
    /// Percentage-closer soft shadows: a blocker search over the region set
    /// by the light's source radius, the penumbra width from receiver and
    /// average blocker distance, then Poisson PCF of that radius.
    Pcss {
        /// Blocker-search taps.
        blocker_taps: u32,
        /// Filter taps.
        filter_taps: u32,
        /// Probe four blocker taps first; where a whole subgroup's probes
        /// find no blocker it is lit, where they and four filter probes all
        /// hit it is umbra, and only elsewhere do the full kernels run
        /// (needs subgroup votes in compute; without them the full kernels
        /// run everywhere, see `penumbra info`).
        adaptive: bool,
    },
    /// A filterable map: moments of depth rendered from each tile, blurred
    /// per tile ([`MomentSettings::blur`]) and read with one bilinear
    /// lookup; visibility is bounded from the moments (see [`MomentKind`]).
    Moments {
        /// Which moments.
        kind: MomentKind,
        /// Bits per channel of the stored moments: 16 or 32.
        bits: u32,
    },
    /// Rays traced through the scene's acceleration structures with ray
    /// queries ([`crate::ray_scene`]; devices with `VK_KHR_ray_query`
    /// only): no map. One ray toward each light's centre gives the exact
    /// hard shadow; more are spread over the light's source (its disc, or
    /// for the sun its cone of directions), stratified and rotated per
    /// pixel, for the soft one.
    RayTraced {
        /// Rays per light per pixel (1..=[`MAX_RAYS`]).
        rays: u32,
    },
    /// Shadow maps with rays where they cannot decide (issue 21): PCSS
    /// 16×16 everywhere, and where its filter finds a visibility strictly
    /// between 0 and 1 (a penumbra: 1–3 % of lookups on the built-in
    /// scenes), `rays` rays over the light's source as
    /// [`ShadowFilter::RayTraced`] traces them instead. Needs ray
    /// queries; its counters hold the traced lookups
    /// ([`crate::Renderer::shadow_kernel_counts`]).
    Hybrid {
        /// Rays per traced lookup (1..=[`MAX_RAYS`]).
        rays: u32,
    },
}

/// What a filterable shadow map stores, and how visibility is bounded from it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MomentKind {
    /// Variance shadow maps: depth and its square; Chebyshev's inequality.
    Vsm,
    /// Exponential VSM, one warp: exp(c+ d) and its square.
    Evsm2,
    /// Exponential VSM, both warps: exp(c+ d), -exp(-c- d) and their squares;
    /// the smaller of the two bounds.
    Evsm4,
    /// Four moments of depth (d, d², d³, d⁴) and the Hamburger bound
    /// (moment shadow mapping); 16-bit maps store them through an
    /// optimized linear quantization.
    Msm,
}

impl MomentKind {
    /// Every kind.
    pub const ALL: [MomentKind; 4] = [
        MomentKind::Vsm,
        MomentKind::Evsm2,
        MomentKind::Evsm4,
        MomentKind::Msm,
    ];

    /// The label, e.g. `evsm4`.
    pub fn name(self) -> &'static str {
        match self {
            MomentKind::Vsm => "vsm",
            MomentKind::Evsm2 => "evsm2",
            MomentKind::Evsm4 => "evsm4",
            MomentKind::Msm => "msm",
        }
    }

    /// The value of the shaders' `MOMENT_KIND` define.
    pub fn define(self) -> u32 {
        match self {
            MomentKind::Vsm => 0,
            MomentKind::Evsm2 => 1,
            MomentKind::Evsm4 => 2,
            MomentKind::Msm => 3,
        }
    }
}

/// Largest EVSM exponent whose warped square fits a 16-bit float (65504).
pub const EVSM_MAX_EXPONENT_16: f32 = 5.54;
/// Largest EVSM exponent whose warped square fits a 32-bit float.
pub const EVSM_MAX_EXPONENT_32: f32 = 42.0;

/// How filterable maps ([`ShadowFilter::Moments`]) are made and read.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MomentSettings {
    /// Side of the box prefilter in texels (odd, 1..=15; 1: none), applied
    /// separably within each tile.
    pub blur: u32,
    /// Light-bleeding reduction, 0..1: visibility below it reads 0 and the
    /// rest is stretched to 0..1 (0: the plain bound).
    pub bleed_reduction: f32,
    /// EVSM exponents (positive warp, negative warp), each clamped to what
    /// the map's format holds ([`EVSM_MAX_EXPONENT_16`], [`EVSM_MAX_EXPONENT_32`]).
    pub exponents: [f32; 2],
}

impl Default for MomentSettings {
    fn default() -> Self {
        Self {
            blur: 5,
            bleed_reduction: 0.2,
            exponents: [40.0, 5.0],
        }
    }
}

impl MomentSettings {
    /// The exponents a map of `bits` per channel is built with.
    pub fn clamped_exponents(&self, bits: u32) -> [f32; 2] {
        let max = if bits == 16 {
            EVSM_MAX_EXPONENT_16
        } else {
            EVSM_MAX_EXPONENT_32
        };
        self.exponents.map(|e| e.min(max))
    }
}

/// Most rays per light per pixel of the ray-traced filters (the
/// benchmark's traced truth uses up to 32×32).
pub const MAX_RAYS: u32 = 1024;

/// Blocker-search and filter taps of the hybrid's PCSS.
pub const HYBRID_PCSS_TAPS: u32 = 16;

/// Largest tap count of any kernel (the Poisson disk's size).
pub const MAX_TAPS: u32 = 64;

impl ShadowFilter {
    /// Whether shadow maps are rendered at all.
    pub fn enabled(self) -> bool {
        self != ShadowFilter::Off
    }

    /// Whether the filter counts how often the full kernel ran.
    pub fn adaptive(self) -> bool {
        matches!(
            self,
            ShadowFilter::Adaptive { .. } | ShadowFilter::Pcss { adaptive: true, .. }
        )
    }

    /// The shader defines of this filter.
    pub fn defines(self) -> Vec<(&'static str, String)> {
        let mode = |m: u32| ("FILTER_MODE", m.to_string());
        match self {
            ShadowFilter::Off | ShadowFilter::Hard => vec![mode(0)],
            ShadowFilter::Hw2x2 => vec![mode(1)],
            ShadowFilter::Grid { size } => vec![mode(2), ("GRID_SIZE", size.to_string())],
            ShadowFilter::Poisson { taps } => vec![mode(3), ("TAPS", taps.to_string())],
            ShadowFilter::Jittered { taps } => vec![mode(4), ("TAPS", taps.to_string())],
            ShadowFilter::Adaptive { taps } => vec![
                mode(3),
                ("TAPS", taps.to_string()),
                ("ADAPTIVE", "1".into()),
            ],
            ShadowFilter::Pcss {
                blocker_taps,
                filter_taps,
                adaptive,
            } => vec![
                mode(5),
                ("TAPS", filter_taps.to_string()),
                ("BLOCKER_TAPS", blocker_taps.to_string()),
                ("ADAPTIVE", u32::from(adaptive).to_string()),
            ],
            ShadowFilter::RayTraced { rays } => vec![mode(7), ("RAYS", rays.to_string())],
            ShadowFilter::Hybrid { rays } => vec![
                mode(5),
                ("TAPS", HYBRID_PCSS_TAPS.to_string()),
                ("BLOCKER_TAPS", HYBRID_PCSS_TAPS.to_string()),
                ("ADAPTIVE", "0".into()),
                ("HYBRID_RAYS", rays.to_string()),
            ],
            ShadowFilter::Moments { kind, bits } => vec![
                mode(6),
                ("MOMENT_KIND", kind.define().to_string()),
                ("MOMENT_BITS", bits.to_string()),
            ],
        }
    }

    /// The moments this filter reads, if it is a filterable map: kind and bits.
    pub fn moments(self) -> Option<(MomentKind, u32)> {
        match self {
            ShadowFilter::Moments { kind, bits } => Some((kind, bits)),
            _ => None,
        }
    }

    /// A short name, e.g. `poisson16` or `pcss16x16-adaptive`.
    pub fn label(self) -> String {
        match self {
            ShadowFilter::Off => "off".into(),
            ShadowFilter::Hard => "hard".into(),
            ShadowFilter::Hw2x2 => "hw2x2".into(),
            ShadowFilter::Grid { size } => format!("grid{size}"),
            ShadowFilter::Poisson { taps } => format!("poisson{taps}"),
            ShadowFilter::Jittered { taps } => format!("jittered{taps}"),
            ShadowFilter::Adaptive { taps } => format!("adaptive{taps}"),
            ShadowFilter::Pcss {
                blocker_taps,
                filter_taps,
                adaptive,
            } => {
                format!(
                    "pcss{blocker_taps}x{filter_taps}{}",
                    if adaptive { "-adaptive" } else { "" }
                )
            }
            ShadowFilter::Moments { kind, bits } => {
                format!("{}{}", kind.name(), if bits == 16 { "-16" } else { "" })
            }
            ShadowFilter::RayTraced { rays } => format!("rays{rays}"),
            ShadowFilter::Hybrid { rays } => format!("hybrid{rays}"),
        }
    }

    /// Whether the filter traces rays (it needs ray queries and the
    /// scene's acceleration structures).
    pub fn traces_rays(self) -> bool {
        matches!(
            self,
            ShadowFilter::RayTraced { .. } | ShadowFilter::Hybrid { .. }
        )
    }

    /// Whether the filter reads no shadow map at all (no tile is rendered
    /// for it).
    pub fn map_free(self) -> bool {
        matches!(self, ShadowFilter::RayTraced { .. })
    }

    /// Whether the filter counts its lookups: adaptive filters those that
    /// took the full kernel, the hybrid those it traced.
    pub fn counts_lookups(self) -> bool {
        self.adaptive() || matches!(self, ShadowFilter::Hybrid { .. })
    }

    /// Every variant the benchmark compares.
    pub fn all_variants() -> Vec<ShadowFilter> {
        let mut v = vec![ShadowFilter::Hard, ShadowFilter::Hw2x2];
        v.extend([3, 5, 7].map(|size| ShadowFilter::Grid { size }));
        v.extend([8, 16, 32, 64].map(|taps| ShadowFilter::Poisson { taps }));
        v.extend([16, 64].map(|taps| ShadowFilter::Jittered { taps }));
        v.extend([16, 32, 64].map(|taps| ShadowFilter::Adaptive { taps }));
        v.extend([false, true].map(|adaptive| ShadowFilter::Pcss {
            blocker_taps: 16,
            filter_taps: 16,
            adaptive,
        }));
        v.push(ShadowFilter::Pcss {
            blocker_taps: 32,
            filter_taps: 32,
            adaptive: false,
        });
        for kind in MomentKind::ALL {
            v.extend([32, 16].map(|bits| ShadowFilter::Moments { kind, bits }));
        }
        v
    }

    /// Why the filter's parameters are impossible, if they are.
    fn check(self) -> Result<(), String> {
        let taps_ok = |t: u32| (4..=MAX_TAPS).contains(&t);
        match self {
            ShadowFilter::Grid { size } if !(size % 2 == 1 && (1..=9).contains(&size)) => {
                Err(format!("grid size {size} must be odd, 1..=9"))
            }
            ShadowFilter::Poisson { taps } | ShadowFilter::Adaptive { taps } if !taps_ok(taps) => {
                Err(format!("{taps} taps must be 4..={MAX_TAPS}"))
            }
            ShadowFilter::Jittered { taps }
                if !taps_ok(taps) || (taps as f32).sqrt().fract() != 0.0 =>
            {
                Err(format!(
                    "{taps} jittered taps must be a square number 4..={MAX_TAPS}"
                ))
            }
            ShadowFilter::Pcss {
                blocker_taps,
                filter_taps,
                ..
            } if !taps_ok(blocker_taps) || !taps_ok(filter_taps) => Err(format!(
                "{blocker_taps}/{filter_taps} taps must be 4..={MAX_TAPS}"
            )),
            ShadowFilter::Moments { bits, .. } if bits != 16 && bits != 32 => {
                Err(format!("moments of {bits} bits: 16 or 32"))
            }
            ShadowFilter::RayTraced { rays } | ShadowFilter::Hybrid { rays }
                if !(1..=MAX_RAYS).contains(&rays) =>
            {
                Err(format!("{rays} rays must be 1..={MAX_RAYS}"))
            }
            _ => Ok(()),
        }
    }
}

/// How depth bias is derived.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum BiasMode {
    /// A constant offset in stored depth units ([`BiasSettings::constant`]).
    Constant,
    /// Hardware slope-scaled bias while rendering depth ([`BiasSettings::slope`] and
    /// [`BiasSettings::constant`] as the rasterizer's factors).
    SlopeScaled,
    /// Receivers pushed along their normal by [`BiasSettings::normal_offset`] shadow texels.
    NormalOffset,
    /// Receiver-plane bias: the depth slope of the receiver's plane across one
    /// texel, from its normal (exact for planar receivers).
    ReceiverPlane,
    /// The default, from the texel's world size so it holds at every light
    /// angle: hard compares use the receiver's plane at the texel centre
    /// with a small normal offset that vanishes at grazing light (it would
    /// move shadows sideways there); filtered variants a depth bias of half
    /// the texel's depth slope plus a normal offset of at most one texel
    /// (half beyond 60°). See shaders/shadow_resolve.glsl.
    #[default]
    Auto,
}

impl BiasMode {
    /// The value of the shader's `BIAS_MODE` define.
    pub fn define(self) -> &'static str {
        match self {
            BiasMode::Constant => "0",
            BiasMode::SlopeScaled => "1",
            BiasMode::NormalOffset => "2",
            BiasMode::ReceiverPlane => "3",
            BiasMode::Auto => "4",
        }
    }

    /// Every mode, for sweeps and for building all variants up front.
    pub const ALL: [BiasMode; 5] = [
        BiasMode::Constant,
        BiasMode::SlopeScaled,
        BiasMode::NormalOffset,
        BiasMode::ReceiverPlane,
        BiasMode::Auto,
    ];
}

/// Depth bias parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BiasSettings {
    /// Which bias.
    pub mode: BiasMode,
    /// Constant bias in stored depth units (Constant, SlopeScaled).
    pub constant: f32,
    /// Hardware slope factor (SlopeScaled).
    pub slope: f32,
    /// Normal offset in shadow texels (NormalOffset, Auto).
    pub normal_offset: f32,
}

impl Default for BiasSettings {
    fn default() -> Self {
        Self {
            mode: BiasMode::Auto,
            constant: 0.0005,
            slope: 1.5,
            normal_offset: 1.0,
        }
    }
}

/// How a cascade's light frustum is fitted (see [`super::views::FitMode`]).
pub use super::views::FitMode as CascadeFit;

/// Cascaded shadow maps for directional lights.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CascadeSettings {
    /// Number of slices, 1..=8.
    pub count: u32,
    /// Practical split scheme: 0 uniform .. 1 logarithmic.
    pub lambda: f32,
    /// Fit mode.
    pub fit: CascadeFit,
    /// Fraction of each slice blended into the next.
    pub blend: f32,
    /// Shadows end at this view distance (clamped to the camera's far plane and the scene).
    pub max_distance: f32,
    /// World offset of the camera the cascades are fitted to, relative to the
    /// view camera (normally zero). Stability tests move the fit alone with it,
    /// so the pixels stay put and only shimmer could change the image.
    #[serde(default)]
    pub fit_offset: [f32; 3],
    /// Split over the visible depth range (a compute reduction of the depth
    /// buffer, read back a frame or two later) instead of the whole view
    /// depth: the default, since the camera's near plane is usually far
    /// nearer than any surface it sees, and a split from it spends the
    /// first cascade on empty depth (issue 16: bench's hard shadows 0.55 %
    /// -> 0.30 % misclassified, street's low sun 1.09 % -> 0.51 %). Until a
    /// range is known (the first frames, and after a reset) the whole view
    /// depth is split.
    #[serde(default = "cache_tiles_default")]
    pub depth_range_fit: bool,
}

impl Default for CascadeSettings {
    fn default() -> Self {
        Self {
            count: 4,
            lambda: 0.75,
            fit: CascadeFit::Stable,
            blend: 0.1,
            max_distance: 200.0,
            fit_offset: [0.0; 3],
            depth_range_fit: true,
        }
    }
}

/// Everything about shadows.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ShadowSettings {
    /// The filter; `Off` disables shadows.
    pub filter: ShadowFilter,
    /// Side of the shadow atlas budget in texels (a power of two; clamped to the device).
    pub atlas_size: u32,
    /// Multiplies every shadow view's screen-derived resolution.
    pub resolution_scale: f32,
    /// Smallest tile side.
    pub min_tile: u32,
    /// Kernel radius in texels of the Poisson, jittered and adaptive filters.
    pub filter_radius: f32,
    /// Multiplies every light's source radius (PCSS penumbra size); 0 gives
    /// point lights (hard-edged PCSS).
    pub light_radius_scale: f32,
    /// Far/near ratio of spot and point-light maps; `None` chooses it from
    /// the range (far/1000, at least 5 cm). For depth-precision sweeps.
    #[serde(default)]
    pub near_far_ratio: Option<f32>,
    /// Cascades of directional lights.
    pub cascades: CascadeSettings,
    /// Depth bias.
    pub bias: BiasSettings,
    /// Keep the atlas across frames and re-render a tile only when its
    /// content changes ([`super::cache`]). Off re-renders every tile every
    /// frame (the benchmark's way of timing them; floors imply it).
    #[serde(default = "cache_tiles_default")]
    pub cache_tiles: bool,
    /// A cached tile that moved by whole texels scrolls (its held texels
    /// are copied, only the exposed strips drawn) when it draws at least
    /// this many caster triangles; lighter tiles are drawn whole, which is
    /// cheaper there. 0 scrolls every such tile. The default is lavapipe's
    /// break-even: a 2048² cascade is copied in about 35 ms, drawn in
    /// 25–38 ms with 800–2,750 triangles (`street`) and 290 ms with 45,000
    /// (`forest`). On a GPU, where copies are cheap, a lower value pays.
    #[serde(default = "scroll_min_triangles_default")]
    pub scroll_min_triangles: u64,
    /// Screen-space contact shadows, combined with every light's map.
    #[serde(default)]
    pub contact: ContactShadowSettings,
    /// Filterable maps ([`ShadowFilter::Moments`]).
    #[serde(default)]
    pub moments: MomentSettings,
    /// Accumulate each light's visibility over frames ([`super::temporal`]):
    /// the filters' rotated patterns move every frame and each frame's mask
    /// is blended into a history that follows the camera.
    #[serde(default)]
    pub temporal: bool,
}

/// Screen-space contact shadows: from each pixel a short march toward each
/// light through the depth buffer; a sample hidden behind a visible
/// surface (closer to the camera than the sample by less than
/// [`Self::thickness`], and off the receiver's own plane) shadows the
/// pixel. They restore what a map cannot hold at the base of casters: the
/// few centimetres its texels and its bias detach from the contact.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ContactShadowSettings {
    /// Whether they are applied.
    pub enabled: bool,
    /// Samples along the march, 1..=[`MAX_CONTACT_STEPS`].
    pub steps: u32,
    /// March length toward the light, meters (at most the distance to a
    /// local light).
    pub length: f32,
    /// How far behind a visible surface a sample may lie and still count
    /// as hidden by it, meters: surfaces are assumed this thick.
    pub thickness: f32,
}

/// Most samples of a contact-shadow march.
pub const MAX_CONTACT_STEPS: u32 = 64;

impl Default for ContactShadowSettings {
    fn default() -> Self {
        Self {
            enabled: false,
            steps: 12,
            length: 0.25,
            thickness: 0.1,
        }
    }
}

impl ContactShadowSettings {
    /// Samples of the march the shader is built for: 0 when off.
    pub fn shader_steps(&self) -> u32 {
        if self.enabled {
            self.steps
        } else {
            0
        }
    }
}

/// Serde's default of the settings that are on unless a file says
/// otherwise (cached tiles, depth-range fitting).
fn cache_tiles_default() -> bool {
    true
}

fn scroll_min_triangles_default() -> u64 {
    10_000
}

impl Default for ShadowSettings {
    fn default() -> Self {
        Self {
            filter: ShadowFilter::Off,
            atlas_size: 8192,
            resolution_scale: 1.0,
            min_tile: 32,
            filter_radius: 1.5,
            light_radius_scale: 1.0,
            near_far_ratio: None,
            cascades: CascadeSettings::default(),
            bias: BiasSettings::default(),
            cache_tiles: true,
            scroll_min_triangles: scroll_min_triangles_default(),
            contact: ContactShadowSettings::default(),
            moments: MomentSettings::default(),
            temporal: false,
        }
    }
}

impl ShadowSettings {
    /// Whether the mask accumulates over frames: [`Self::temporal`] with
    /// shadows on.
    pub fn accumulates(&self) -> bool {
        self.temporal && self.filter.enabled()
    }

    /// Settings with shadows on with `filter`, everything else default.
    pub fn with_filter(filter: ShadowFilter) -> Self {
        Self {
            filter,
            ..Self::default()
        }
    }

    /// Checks the settings, naming the first impossible one.
    pub fn validate(&self) -> Result<(), crate::PassesError> {
        let bad = |name: &str, reason: String| {
            Err(crate::PassesError::InvalidSetting {
                name: name.into(),
                reason,
            })
        };
        if !self.atlas_size.is_power_of_two() || self.atlas_size < 256 {
            return bad(
                "shadows.atlas_size",
                format!("{} must be a power of two of at least 256", self.atlas_size),
            );
        }
        if !self.min_tile.is_power_of_two() || self.min_tile < 8 || self.min_tile > self.atlas_size
        {
            return bad(
                "shadows.min_tile",
                format!("{} must be a power of two in 8..=atlas_size", self.min_tile),
            );
        }
        if !(self.resolution_scale.is_finite() && self.resolution_scale > 0.0) {
            return bad(
                "shadows.resolution_scale",
                format!("{} must be positive", self.resolution_scale),
            );
        }
        if let Err(reason) = self.filter.check() {
            return bad("shadows.filter", reason);
        }
        if !(self.filter_radius.is_finite() && (0.5..=16.0).contains(&self.filter_radius)) {
            return bad(
                "shadows.filter_radius",
                format!("{} must be 0.5..=16 texels", self.filter_radius),
            );
        }
        if !(self.light_radius_scale.is_finite() && self.light_radius_scale >= 0.0) {
            return bad(
                "shadows.light_radius_scale",
                format!("{} must be a non-negative number", self.light_radius_scale),
            );
        }
        if let Some(ratio) = self.near_far_ratio {
            if !(ratio.is_finite() && ratio >= 2.0) {
                return bad(
                    "shadows.near_far_ratio",
                    format!("{ratio} must be at least 2"),
                );
            }
        }
        let c = &self.cascades;
        if !(1..=8).contains(&c.count) {
            return bad(
                "shadows.cascades.count",
                format!("{} must be 1..=8", c.count),
            );
        }
        if !(0.0..=1.0).contains(&c.lambda) {
            return bad(
                "shadows.cascades.lambda",
                format!("{} must be in 0..=1", c.lambda),
            );
        }
        if !(0.0..=0.5).contains(&c.blend) {
            return bad(
                "shadows.cascades.blend",
                format!("{} must be in 0..=0.5", c.blend),
            );
        }
        if !(c.max_distance.is_finite() && c.max_distance > 0.0) {
            return bad(
                "shadows.cascades.max_distance",
                format!("{} must be positive", c.max_distance),
            );
        }
        let contact = &self.contact;
        if !(1..=MAX_CONTACT_STEPS).contains(&contact.steps) {
            return bad(
                "shadows.contact.steps",
                format!("{} must be 1..={MAX_CONTACT_STEPS}", contact.steps),
            );
        }
        for (name, v) in [("length", contact.length), ("thickness", contact.thickness)] {
            if !(v.is_finite() && v > 0.0) {
                return bad(
                    &format!("shadows.contact.{name}"),
                    format!("{v} must be a positive number of meters"),
                );
            }
        }
        let m = &self.moments;
        if !(m.blur % 2 == 1 && (1..=15).contains(&m.blur)) {
            return bad(
                "shadows.moments.blur",
                format!("{} must be odd, 1..=15 texels", m.blur),
            );
        }
        if !(m.bleed_reduction.is_finite() && (0.0..0.95).contains(&m.bleed_reduction)) {
            return bad(
                "shadows.moments.bleed_reduction",
                format!("{} must be in 0..0.95", m.bleed_reduction),
            );
        }
        for (name, v) in [("positive", m.exponents[0]), ("negative", m.exponents[1])] {
            if !(v.is_finite() && v > 0.0) {
                return bad(
                    &format!("shadows.moments.exponents.{name}"),
                    format!("{v} must be a positive number"),
                );
            }
        }
        let b = &self.bias;
        for (name, v) in [
            ("constant", b.constant),
            ("slope", b.slope),
            ("normal_offset", b.normal_offset),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(
                    &format!("shadows.bias.{name}"),
                    format!("{v} must be a non-negative number"),
                );
            }
        }
        Ok(())
    }
}
