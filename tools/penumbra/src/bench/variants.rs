//! The variants a benchmark run compares: families of settings values, and
//! the `--variants` list (family names or single labels) that picks them.
//!
//! Every variant is a complete [`RenderSettings`]; the benchmark never forks
//! code per variant. Labels are unique across families, so a label names a
//! variant on its own:
//!
//! | family | variants | label |
//! |---|---|---|
//! | `shadows` | [`ShadowFilter::all_variants`], [`CONTACT_FILTERS`] with contact shadows, [`TEMPORAL_FILTERS`] accumulated over frames and [`RAY_TRACED_FILTERS`] (on devices with ray queries) | [`ShadowFilter::label`], e.g. `pcss16x16-adaptive`; `-contact` appended with contact shadows, `-temporal` accumulated |
//! | `bias` | [`BiasMode::ALL`] with the hard filter | `bias-<mode>`, e.g. `bias-receiver-plane` |
//! | `cascades` | fit stable/tight × 1, 2, 4, 8 cascades, hw2x2 | `<fit>-c<count>`, e.g. `tight-c4` |
//! | `atlas` | resolution scale 0.25, 0.5, 1, 2, hw2x2 | `res<scale>`, e.g. `res0.5` |
//! | `ao` | [`AoMethod::ENABLED`] × 4/8/16/32/64 samples × full/half resolution, hemisphere, disc and horizon × 4/8 samples accumulated over frames, and [`RAY_TRACED_AO`] (on devices with ray queries) | `<method><samples>[-half][-temporal]`, e.g. `horizon16-half`, `hemisphere4-temporal`, `ray-traced16` |
//!
//! Beyond the listed ones, any shadow filter label (`poisson24`, `grid5`,
//! `pcss8x32`, with or without `-contact`) and any AO label (`disc12`) is
//! accepted.

use anyhow::{bail, Result};
use penumbra_passes::settings::{AoMethod, AoSettings};
use penumbra_passes::shadow::{BiasMode, CascadeFit, MomentKind, ShadowFilter, ShadowSettings};
use penumbra_passes::RenderSettings;
use serde::Serialize;

/// A family of variants of one effect; one chart and one table each.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Family {
    /// Shadow filters.
    Shadows,
    /// Depth-bias modes (hard filter).
    Bias,
    /// Cascade fit and count (hw2x2).
    Cascades,
    /// Shadow resolution scale (hw2x2).
    Atlas,
    /// Ambient occlusion methods, sample counts and resolutions.
    Ao,
}

impl Family {
    /// Every family, in report order.
    pub const ALL: [Family; 5] = [
        Family::Shadows,
        Family::Bias,
        Family::Cascades,
        Family::Atlas,
        Family::Ao,
    ];

    /// The family's name on the command line and in outputs.
    pub fn name(self) -> &'static str {
        match self {
            Family::Shadows => "shadows",
            Family::Bias => "bias",
            Family::Cascades => "cascades",
            Family::Atlas => "atlas",
            Family::Ao => "ao",
        }
    }

    /// The family called `name`.
    pub fn from_name(name: &str) -> Option<Family> {
        Family::ALL.into_iter().find(|f| f.name() == name)
    }

    /// Whether the family measures the shadow mask (else ambient visibility).
    pub fn is_shadow(self) -> bool {
        self != Family::Ao
    }
}

/// What a row's primary error is measured against: the scene's truth.
///
/// For the shadow families it is the physically right visibility of the
/// scene's lights, not something the variant picks: soft where a light has
/// a size (source radius > 0 after `--light-radius-scale`), hard for a true
/// point (or parallel) light. A hard filter on a scene whose sun has a size
/// is thus scored against the penumbra it fails to draw.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Target {
    /// Hard visibility (one ray): every light of the scene is a point.
    Hard,
    /// Soft visibility over each light's extent: every light has a size.
    Soft,
    /// Soft for the lights with a size, hard for the point lights.
    Mixed,
    /// Ambient visibility within the AO radius.
    Ambient,
}

impl Target {
    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Target::Hard => "hard",
            Target::Soft => "soft",
            Target::Mixed => "mixed",
            Target::Ambient => "ambient",
        }
    }

    /// The shadow truth of lights whose per-light truths are `soft`
    /// (`true`: the light has a size); `Hard` for none.
    pub fn of_lights(soft: &[bool]) -> Target {
        match (soft.iter().any(|&s| s), soft.iter().all(|&s| s)) {
            (true, true) => Target::Soft,
            (true, false) => Target::Mixed,
            (false, _) => Target::Hard,
        }
    }
}

/// One benchmarked configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct Variant {
    /// Its family.
    pub family: Family,
    /// Its unique label.
    pub label: String,
    /// The settings it renders with (size set by the run).
    pub settings: RenderSettings,
}

/// What every variant of a run shares.
#[derive(Debug, Clone, Copy)]
pub struct Options {
    /// Output size.
    pub size: (u32, u32),
    /// Scale of every light's source radius (PCSS penumbra size).
    pub light_radius_scale: f32,
}

/// AO sample counts of the `ao` family.
pub const AO_SAMPLES: [u32; 5] = [4, 8, 16, 32, 64];
/// Sample counts of the `ao` family's variants accumulated over frames
/// (hemisphere, disc and horizon, full resolution).
pub const TEMPORAL_AO_SAMPLES: [u32; 2] = [4, 8];
/// Cascade counts of the `cascades` family.
pub const CASCADE_COUNTS: [u32; 4] = [1, 2, 4, 8];
/// Resolution scales of the `atlas` family.
pub const RESOLUTION_SCALES: [f32; 4] = [0.25, 0.5, 1.0, 2.0];

fn base(options: &Options) -> RenderSettings {
    RenderSettings {
        width: options.size.0,
        height: options.size.1,
        ..RenderSettings::default()
    }
}

fn shadow_variant(
    family: Family,
    label: String,
    shadows: ShadowSettings,
    options: &Options,
) -> Variant {
    Variant {
        family,
        label,
        settings: RenderSettings {
            shadows: ShadowSettings {
                light_radius_scale: options.light_radius_scale,
                ..shadows
            },
            ..base(options)
        },
    }
}

/// The variant of one shadow filter, everything else default.
pub fn filter_variant(filter: ShadowFilter, options: &Options) -> Variant {
    shadow_variant(
        Family::Shadows,
        filter.label(),
        ShadowSettings::with_filter(filter),
        options,
    )
}

/// The filters the `shadows` family also lists accumulated over frames
/// ([`ShadowSettings::temporal`]): those with rotated patterns, and 4
/// traced rays (skipped without ray queries).
pub const TEMPORAL_FILTERS: [ShadowFilter; 3] = [
    ShadowFilter::Poisson { taps: 16 },
    ShadowFilter::Pcss {
        blocker_taps: 16,
        filter_taps: 16,
        adaptive: false,
    },
    ShadowFilter::RayTraced { rays: 4 },
];

/// The variant of one shadow filter accumulated over frames, labelled
/// `<filter>-temporal`.
pub fn temporal_shadow_variant(filter: ShadowFilter, options: &Options) -> Variant {
    let shadows = ShadowSettings {
        temporal: true,
        ..ShadowSettings::with_filter(filter)
    };
    shadow_variant(
        Family::Shadows,
        format!("{}-temporal", filter.label()),
        shadows,
        options,
    )
}

/// The ray-traced filters the `shadows` family also lists: the exact hard
/// shadow (`rays1`), a soft one (`rays16`) and PCSS traced where it is
/// unsure (`hybrid8`, `hybrid16`). Devices without ray queries
/// skip them, and the report says so.
pub const RAY_TRACED_FILTERS: [ShadowFilter; 4] = [
    ShadowFilter::RayTraced { rays: 1 },
    ShadowFilter::RayTraced { rays: 16 },
    ShadowFilter::Hybrid { rays: 8 },
    ShadowFilter::Hybrid { rays: 16 },
];

/// Ray-traced AO in the `ao` family (skipped, with a note, on devices
/// without ray queries): 4 and 16 rays blurred, 4 accumulated over frames.
pub const RAY_TRACED_AO: [AoConfig; 3] = [
    ray_traced_ao(4, false),
    ray_traced_ao(16, false),
    ray_traced_ao(4, true),
];

const fn ray_traced_ao(samples: u32, temporal: bool) -> AoConfig {
    AoConfig {
        method: AoMethod::RayTraced,
        samples,
        half: false,
        ray_points: None,
        temporal,
    }
}

/// The filters the `shadows` family also lists with contact shadows.
pub const CONTACT_FILTERS: [ShadowFilter; 2] = [
    ShadowFilter::Hard,
    ShadowFilter::Pcss {
        blocker_taps: 16,
        filter_taps: 16,
        adaptive: false,
    },
];

/// The variant of one shadow filter with contact shadows (default march),
/// labelled `<filter>-contact`.
pub fn contact_variant(filter: ShadowFilter, options: &Options) -> Variant {
    let mut shadows = ShadowSettings::with_filter(filter);
    shadows.contact.enabled = true;
    shadow_variant(
        Family::Shadows,
        format!("{}-contact", filter.label()),
        shadows,
        options,
    )
}

/// One AO configuration of the benchmark: the method, its samples,
/// whether at half resolution, and the hemisphere's test points per ray
/// (`None`: the default, [`AoSettings::ray_points`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AoConfig {
    /// The method.
    pub method: AoMethod,
    /// Samples per pixel.
    pub samples: u32,
    /// Half resolution.
    pub half: bool,
    /// Test points per ray, when not the default.
    pub ray_points: Option<u32>,
    /// Accumulated over frames ([`AoSettings::temporal`]).
    pub temporal: bool,
}

/// The label of an AO configuration: `hemisphere16`, `horizon8-half`,
/// `hemisphere16-points1`, `hemisphere4-temporal`.
pub fn ao_label(c: AoConfig) -> String {
    format!(
        "{}{}{}{}{}",
        c.method.name(),
        c.samples,
        c.ray_points
            .map(|p| format!("-points{p}"))
            .unwrap_or_default(),
        if c.half { "-half" } else { "" },
        if c.temporal { "-temporal" } else { "" }
    )
}

/// The variant of one AO configuration. Shadows are off, so the AO shows
/// alone in the image metrics, and the ambient term is lit along the
/// normal: the visibility override the image metrics use carries no bent
/// normal, so with bent normals on the two images would differ in more
/// than the occlusion.
pub fn ao_variant(c: AoConfig, options: &Options) -> Variant {
    let defaults = AoSettings::default();
    Variant {
        family: Family::Ao,
        label: ao_label(c),
        settings: RenderSettings {
            ao: AoSettings {
                method: c.method,
                samples: c.samples,
                slices: defaults.slices.min(c.samples / 2).max(1),
                half_resolution: c.half,
                ray_points: c.ray_points.unwrap_or(defaults.ray_points),
                temporal: c.temporal,
                // The history averages what the blur would: accumulated
                // variants run without it.
                blur: !c.temporal,
                bent_normals: false,
                ..defaults
            },
            ..base(options)
        },
    }
}

fn bias_label(mode: BiasMode) -> String {
    let name = match mode {
        BiasMode::Constant => "constant",
        BiasMode::SlopeScaled => "slope-scaled",
        BiasMode::NormalOffset => "normal-offset",
        BiasMode::ReceiverPlane => "receiver-plane",
        BiasMode::Auto => "auto",
    };
    format!("bias-{name}")
}

fn fit_name(fit: CascadeFit) -> &'static str {
    match fit {
        CascadeFit::Stable => "stable",
        CascadeFit::Tight => "tight",
    }
}

/// Every variant of `family`.
pub fn family_variants(family: Family, options: &Options) -> Vec<Variant> {
    match family {
        Family::Shadows => ShadowFilter::all_variants()
            .into_iter()
            .map(|f| filter_variant(f, options))
            .chain(CONTACT_FILTERS.map(|f| contact_variant(f, options)))
            .chain(TEMPORAL_FILTERS.map(|f| temporal_shadow_variant(f, options)))
            .chain(RAY_TRACED_FILTERS.map(|f| filter_variant(f, options)))
            .collect(),
        Family::Bias => BiasMode::ALL
            .into_iter()
            .map(|mode| {
                let mut s = ShadowSettings::with_filter(ShadowFilter::Hard);
                s.bias.mode = mode;
                shadow_variant(Family::Bias, bias_label(mode), s, options)
            })
            .collect(),
        Family::Cascades => [CascadeFit::Stable, CascadeFit::Tight]
            .into_iter()
            .flat_map(|fit| CASCADE_COUNTS.map(|count| (fit, count)))
            .map(|(fit, count)| {
                let mut s = ShadowSettings::with_filter(ShadowFilter::Hw2x2);
                s.cascades.fit = fit;
                s.cascades.count = count;
                shadow_variant(
                    Family::Cascades,
                    format!("{}-c{count}", fit_name(fit)),
                    s,
                    options,
                )
            })
            .collect(),
        Family::Atlas => RESOLUTION_SCALES
            .into_iter()
            .map(|scale| {
                let mut s = ShadowSettings::with_filter(ShadowFilter::Hw2x2);
                s.resolution_scale = scale;
                shadow_variant(Family::Atlas, format!("res{scale}"), s, options)
            })
            .collect(),
        Family::Ao => AoMethod::ENABLED
            .into_iter()
            .flat_map(|m| AO_SAMPLES.map(|s| (m, s)))
            .flat_map(|(method, samples)| {
                [false, true].map(|half| {
                    let c = AoConfig {
                        method,
                        samples,
                        half,
                        ray_points: None,
                        temporal: false,
                    };
                    ao_variant(c, options)
                })
            })
            .chain(
                AoMethod::ENABLED
                    .into_iter()
                    .filter(|&m| m != AoMethod::Ssdo)
                    .flat_map(|m| TEMPORAL_AO_SAMPLES.map(|s| (m, s)))
                    .map(|(method, samples)| {
                        let c = AoConfig {
                            method,
                            samples,
                            half: false,
                            ray_points: None,
                            temporal: true,
                        };
                        ao_variant(c, options)
                    }),
            )
            .chain(RAY_TRACED_AO.map(|c| ao_variant(c, options)))
            .collect(),
    }
}

/// Parses a shadow filter label as [`ShadowFilter::label`] writes it.
pub fn parse_filter(label: &str) -> Option<ShadowFilter> {
    let number = |s: &str| s.parse::<u32>().ok();
    Some(match label {
        "off" => ShadowFilter::Off,
        "hard" => ShadowFilter::Hard,
        "hw2x2" => ShadowFilter::Hw2x2,
        _ => {
            if let Some(n) = label.strip_prefix("grid") {
                ShadowFilter::Grid { size: number(n)? }
            } else if let Some(n) = label.strip_prefix("poisson") {
                ShadowFilter::Poisson { taps: number(n)? }
            } else if let Some(n) = label.strip_prefix("jittered") {
                ShadowFilter::Jittered { taps: number(n)? }
            } else if let Some(n) = label.strip_prefix("adaptive") {
                ShadowFilter::Adaptive { taps: number(n)? }
            } else if let Some(n) = label.strip_prefix("rays") {
                ShadowFilter::RayTraced { rays: number(n)? }
            } else if let Some(n) = label.strip_prefix("hybrid") {
                ShadowFilter::Hybrid { rays: number(n)? }
            } else if let Some(rest) = label.strip_prefix("pcss") {
                let (rest, adaptive) = match rest.strip_suffix("-adaptive") {
                    Some(r) => (r, true),
                    None => (rest, false),
                };
                let (b, f) = rest.split_once('x')?;
                ShadowFilter::Pcss {
                    blocker_taps: number(b)?,
                    filter_taps: number(f)?,
                    adaptive,
                }
            } else {
                let (name, bits) = match label.strip_suffix("-16") {
                    Some(name) => (name, 16),
                    None => (label, 32),
                };
                let kind = MomentKind::ALL.into_iter().find(|k| k.name() == name)?;
                ShadowFilter::Moments { kind, bits }
            }
        }
    })
}

/// Parses an AO label as [`ao_label`] writes it.
pub fn parse_ao(label: &str) -> Option<AoConfig> {
    let (label, temporal) = match label.strip_suffix("-temporal") {
        Some(r) => (r, true),
        None => (label, false),
    };
    let (rest, half) = match label.strip_suffix("-half") {
        Some(r) => (r, true),
        None => (label, false),
    };
    let (rest, ray_points) = match rest.split_once("-points") {
        Some((r, p)) => (r, Some(p.parse::<u32>().ok()?)),
        None => (rest, None),
    };
    let methods = AoMethod::ENABLED.into_iter().chain([AoMethod::RayTraced]);
    methods.into_iter().find_map(|method| {
        let samples = rest.strip_prefix(method.name())?.parse::<u32>().ok()?;
        Some(AoConfig {
            method,
            samples,
            half,
            ray_points,
            temporal,
        })
    })
}

/// The variants named by `spec`, a comma-separated list of family names and
/// labels, without duplicates, in the order given. Each is validated.
pub fn resolve(spec: &str, options: &Options) -> Result<Vec<Variant>> {
    let mut out: Vec<Variant> = Vec::new();
    let push = |v: Variant, out: &mut Vec<Variant>| {
        if !out.iter().any(|o| o.label == v.label) {
            out.push(v);
        }
    };
    for item in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        if let Some(family) = Family::from_name(item) {
            for v in family_variants(family, options) {
                push(v, &mut out);
            }
            continue;
        }
        let listed = Family::ALL
            .into_iter()
            .flat_map(|f| family_variants(f, options))
            .find(|v| v.label == item);
        let contact = item.strip_suffix("-contact").and_then(parse_filter);
        let temporal = item.strip_suffix("-temporal").and_then(parse_filter);
        let variant = match (listed, contact, temporal) {
            (Some(v), _, _) => v,
            (None, Some(filter), _) if filter.enabled() => contact_variant(filter, options),
            (None, _, Some(filter)) if filter.enabled() => temporal_shadow_variant(filter, options),
            (None, _, _) => match (parse_filter(item), parse_ao(item)) {
                (Some(ShadowFilter::Off), _) => {
                    bail!("variant `off` renders no shadows: there is nothing to measure")
                }
                (Some(filter), _) => filter_variant(filter, options),
                (None, Some(c)) => ao_variant(c, options),
                (None, None) => bail!(
                    "unknown variant `{item}`: give a family ({}) or a label such as hard, hw2x2, \
                     poisson16, pcss16x16-adaptive, poisson16-temporal, bias-auto, stable-c4, \
                     res0.5, horizon16-half, hemisphere16-points1",
                    Family::ALL.map(Family::name).join(", ")
                ),
            },
        };
        variant
            .settings
            .shadows
            .validate()
            .and_then(|()| variant.settings.ao.validate())
            .map_err(|e| anyhow::anyhow!("variant `{item}`: {e}"))?;
        push(variant, &mut out);
    }
    if out.is_empty() {
        bail!("--variants names no variant");
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn options() -> Options {
        Options {
            size: (64, 64),
            light_radius_scale: 4.0,
        }
    }

    #[test]
    fn the_truth_follows_the_lights() {
        assert_eq!(Target::of_lights(&[true, true]), Target::Soft);
        assert_eq!(Target::of_lights(&[false, true]), Target::Mixed);
        assert_eq!(Target::of_lights(&[false]), Target::Hard);
        assert_eq!(Target::of_lights(&[]), Target::Hard);
    }

    #[test]
    fn every_filter_label_parses_back() {
        for f in ShadowFilter::all_variants() {
            assert_eq!(parse_filter(&f.label()), Some(f), "{}", f.label());
        }
        assert_eq!(parse_filter("poisson"), None);
        assert_eq!(parse_filter("pcss16"), None);
        assert_eq!(parse_filter("bogus"), None);
    }

    #[test]
    fn labels_are_unique_and_valid() {
        let all: Vec<Variant> = Family::ALL
            .into_iter()
            .flat_map(|f| family_variants(f, &options()))
            .collect();
        for (i, v) in all.iter().enumerate() {
            assert!(
                all[i + 1..].iter().all(|o| o.label != v.label),
                "duplicate label {}",
                v.label
            );
            v.settings.shadows.validate().unwrap();
            v.settings.ao.validate().unwrap();
            if v.family.is_shadow() {
                assert_eq!(v.settings.shadows.light_radius_scale, 4.0);
            } else {
                assert!(!v.settings.shadows.filter.enabled());
            }
        }
        // Every method at full and half resolution, and all but SSDO
        // accumulated over frames.
        assert_eq!(
            family_variants(Family::Ao, &options()).len(),
            AoMethod::ENABLED.len() * AO_SAMPLES.len() * 2
                + (AoMethod::ENABLED.len() - 1) * TEMPORAL_AO_SAMPLES.len()
                + RAY_TRACED_AO.len()
        );
        assert_eq!(family_variants(Family::Cascades, &options()).len(), 8);
    }

    #[test]
    fn ao_labels_parse_back_with_their_ray_points() {
        for label in [
            "hemisphere16",
            "hemisphere16-points1",
            "horizon8-half",
            "hemisphere4-points3-half",
            "hemisphere4-temporal",
            "disc8-half-temporal",
            "ray-traced16",
            "ray-traced4-temporal",
        ] {
            let c = parse_ao(label).unwrap_or_else(|| panic!("{label} does not parse"));
            assert_eq!(ao_label(c), label);
        }
        // Accumulated variants run without the blur.
        let v = resolve("hemisphere4-points1-temporal", &options()).unwrap();
        assert!(v[0].settings.ao.temporal && !v[0].settings.ao.blur);
        assert_eq!(v[0].settings.ao.ray_points, 1);
        let v = resolve("hemisphere16-points1", &options()).unwrap();
        assert_eq!(v[0].settings.ao.ray_points, 1);
        assert_eq!(parse_ao("hemisphere16-pointsx"), None);
        let err = resolve("hemisphere16-points9", &options()).unwrap_err();
        assert!(err.to_string().contains("ao.ray_points"), "{err}");
    }

    #[test]
    fn specs_mix_families_and_labels() {
        let v = resolve("hard,hw2x2,hard", &options()).unwrap();
        assert_eq!(
            v.iter().map(|v| v.label.as_str()).collect::<Vec<_>>(),
            ["hard", "hw2x2"]
        );
        let v = resolve(
            "bias, pcss16x16-adaptive, horizon16-half, poisson24",
            &options(),
        )
        .unwrap();
        assert_eq!(v.len(), 5 + 3);
        assert_eq!(
            v[5].settings.shadows.filter,
            ShadowFilter::Pcss {
                blocker_taps: 16,
                filter_taps: 16,
                adaptive: true
            }
        );
        assert_eq!(v[6].family, Family::Ao);
        assert_eq!(v[6].settings.ao.samples, 16);
        assert!(v[6].settings.ao.half_resolution);
        assert_eq!(
            v[7].settings.shadows.filter,
            ShadowFilter::Poisson { taps: 24 }
        );
        assert!(resolve("nonsense", &options()).is_err());
        assert!(resolve("off", &options()).is_err());
        assert!(resolve("poisson99", &options()).is_err());
        assert!(resolve("", &options()).is_err());
        assert_eq!(
            resolve("stable-c2", &options()).unwrap()[0]
                .settings
                .shadows
                .cascades
                .count,
            2
        );
    }
}
