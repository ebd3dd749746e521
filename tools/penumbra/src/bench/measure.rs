//! Measuring one variant: GPU time per pass over timed frames, and its
//! error against the scene's reference maps.
//!
//! # Time
//! After [`Renderer::prepare`] and two warm-up frames (the driver compiles
//! shaders at their first use), the profile is cleared and `frames` frames
//! are rendered with no capture and with the floor passes on
//! ([`RenderSettings::measure_floors`]). With several rounds (`--rounds`)
//! the timed frames are split into rounds that visit every variant in
//! turn, each round after one more untimed frame, so that a slow spell of
//! a shared machine is spread over all variants instead of falling on one. Per pass, the median GPU time over
//! those frames; the effect's time is the sum of its passes' medians
//! ([`effect_ms`]), its floor the sum of its `*.floor` passes: for shadows
//! each tile's floor (the same casters drawn depth-only with an empty
//! fragment stage) plus the resolve's (the same G-buffer reads and mask
//! writes with no lookup); for AO `ao.floor` (the working surface read and
//! a visibility written at the working resolution, no estimate).
//!
//! # Error
//! One more frame, captured without floors: the shadow mask (or the ambient
//! visibility) and the display image. Per light channel, mean absolute
//! error, RMSE and the fraction misclassified (`|d| > 0.5`) against the
//! reference, over the pixels that have a surface and receive the light
//! (elsewhere the light contributes nothing whatever the mask says); the
//! pooled numbers count every scored pixel of every light once.
//!
//! Every shadow variant is scored against one truth per scene, the
//! physically right visibility ([`ScoredReference::truth`]): per light the
//! soft reference where the light has a size, the hard one where it is a
//! true point. The numbers against the hard reference (and the soft one)
//! are kept beside it. Then the same frame lit with the truth
//! ([`Renderer::set_visibility_override`]) gives the image the variant
//! should have produced; FLIP and SSIM compare the two display images.

use super::variants::{Family, Target, Variant};
use anyhow::{Context, Result};
use penumbra_frame::profile::{FrameTimings, Profile};
use penumbra_passes::scene::Camera;
use penumbra_passes::scene::Light;
use penumbra_passes::{CaptureTarget, FrameCapture, RenderSettings, Renderer};
use penumbra_reference::metrics;
use penumbra_reference::ReferenceMaps;
use serde::Serialize;
use std::collections::BTreeMap;
use std::time::Instant;

/// Warm-up frames before the timed ones.
pub const WARMUP_FRAMES: u32 = 2;

/// Map errors over one set of pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ErrorStats {
    /// Pixels compared.
    pub pixels: usize,
    /// Mean absolute error.
    pub mae: f64,
    /// Root mean squared error.
    pub rmse: f64,
    /// Fraction with `|reference − test| > 0.5`.
    pub misclassified: f64,
}

impl From<metrics::ErrorSummary> for ErrorStats {
    fn from(s: metrics::ErrorSummary) -> Self {
        Self {
            pixels: s.pixels,
            mae: s.mae,
            rmse: s.rmse,
            misclassified: s.misclassified,
        }
    }
}

/// Errors of one light's channel of the shadow mask.
#[derive(Debug, Clone, Serialize)]
pub struct ChannelErrors {
    /// The light's index.
    pub light: usize,
    /// The light's name.
    pub name: String,
    /// This light's truth: `Soft` where it has a size, else `Hard`.
    pub truth_kind: Target,
    /// Against the truth (the primary error).
    pub truth: Option<ErrorStats>,
    /// Against the hard reference.
    pub hard: Option<ErrorStats>,
    /// Against the soft reference (when computed).
    pub soft: Option<ErrorStats>,
}

/// Timings of one variant.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Timing {
    /// Sum of the effect's pass medians (ms).
    pub gpu_ms: Option<f64>,
    /// Sum of the effect's floor pass medians (ms).
    pub floor_ms: Option<f64>,
    /// Median of the whole frame's GPU time, floors included (ms).
    pub frame_ms: Option<f64>,
    /// Wall time of the first warm-up frame (ms): includes the driver's
    /// shader compilation at first use.
    pub first_frame_ms: f64,
    /// Frames the medians are taken over.
    pub timed_frames: usize,
    /// Median GPU ms of every pass.
    pub passes: BTreeMap<String, f64>,
}

/// Errors and image metrics of one variant.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Errors {
    /// Against the scene's truth (shadows) or the ambient reference (AO).
    pub primary: Option<ErrorStats>,
    /// Pooled over lights, against the hard reference (shadow families).
    pub hard: Option<ErrorStats>,
    /// Pooled over lights, against the soft reference (when computed).
    pub soft: Option<ErrorStats>,
    /// Per light.
    pub channels: Vec<ChannelErrors>,
    /// Mean FLIP of the display image against it lit with the reference.
    pub flip: Option<f64>,
    /// Mean SSIM of the same pair.
    pub ssim: Option<f64>,
    /// Why the image metrics are missing, if they are.
    pub image_note: Option<String>,
    /// Adaptive filters: the fraction of lookups that ran the full kernel.
    pub full_kernel_fraction: Option<f64>,
}

/// Whether a pass belongs to `family`'s effect (floors excluded).
pub fn is_effect_pass(family: Family, name: &str) -> bool {
    if family.is_shadow() {
        name.starts_with("shadow.") && !name.ends_with(".floor")
    } else {
        (name.starts_with("ao.") && !is_floor_pass(family, name)) || name == "lighting.direct"
    }
}

/// Whether a pass is one of `family`'s floors.
pub fn is_floor_pass(family: Family, name: &str) -> bool {
    if family.is_shadow() {
        name.starts_with("shadow.") && name.ends_with(".floor")
    } else {
        name == "ao.floor"
    }
}

/// Sum of the medians of the passes `keep` selects, `None` when none ran.
pub fn effect_ms(passes: &BTreeMap<String, f64>, keep: impl Fn(&str) -> bool) -> Option<f64> {
    let selected: Vec<f64> = passes
        .iter()
        .filter(|(name, _)| keep(name))
        .map(|(_, ms)| *ms)
        .collect();
    (!selected.is_empty()).then(|| selected.iter().sum())
}

/// The timed frames of one variant, collected over one or more rounds.
#[derive(Debug, Default)]
pub struct Timer {
    frames: Vec<FrameTimings>,
    first_frame_ms: Option<f64>,
}

impl Timer {
    /// Renders `warmup` untimed frames of `variant` (the first round's
    /// first frame is timed on the wall clock), then `frames` timed frames
    /// whose timings are kept.
    pub fn round(
        &mut self,
        renderer: &mut Renderer,
        camera: &Camera,
        variant: &Variant,
        warmup: u32,
        frames: u32,
    ) -> Result<()> {
        let settings = RenderSettings {
            measure_floors: true,
            ..variant.settings.clone()
        };
        renderer.prepare(&settings)?;
        // Each variant's tiles are sized as in a run of its own, not held at
        // the previous variant's sizes by the planner's hysteresis.
        renderer.reset_shadow_history();
        for i in 0..warmup {
            let start = Instant::now();
            renderer.render(camera, &settings, &[])?;
            if i == 0 && self.first_frame_ms.is_none() {
                renderer.finish()?;
                self.first_frame_ms = Some(start.elapsed().as_secs_f64() * 1e3);
            }
        }
        renderer.finish()?;
        renderer.executor_mut().clear_profile();
        for _ in 0..frames {
            renderer.render(camera, &settings, &[])?;
        }
        renderer.finish()?;
        self.frames.extend(renderer.executor().profile().frames);
        renderer.executor_mut().clear_profile();
        Ok(())
    }

    /// Medians over every kept frame, attributed to `family`'s passes.
    pub fn timing(&self, family: Family) -> Timing {
        let profile = Profile::new(self.frames.clone());
        let passes: BTreeMap<String, f64> = profile
            .summary()
            .into_iter()
            .filter_map(|s| s.gpu_ms_median.map(|ms| (s.name, ms)))
            .collect();
        Timing {
            gpu_ms: effect_ms(&passes, |n| is_effect_pass(family, n)),
            floor_ms: effect_ms(&passes, |n| is_floor_pass(family, n)),
            frame_ms: profile.gpu_frame_ms_median(),
            first_frame_ms: self.first_frame_ms.unwrap_or(0.0),
            timed_frames: self.frames.len(),
            passes,
        }
    }
}

/// Frames of round `round` of `rounds` when `frames` are split over them
/// (the first rounds take the remainder).
pub fn frames_in_round(frames: u32, rounds: u32, round: u32) -> u32 {
    let rounds = rounds.max(1);
    frames / rounds + u32::from(round < frames % rounds)
}

/// The reference maps of a scene, restricted to the pixels they score.
pub struct ScoredReference {
    /// The maps as the reference crate returned them.
    pub maps: ReferenceMaps,
    /// The lights as the reference evaluated them (source radius scaled), in mask order.
    pub lights: Vec<Light>,
    /// Names of the lights, in mask order.
    pub light_names: Vec<String>,
    /// The scene's shadow truth: soft, hard or mixed ([`Target::of_lights`]).
    pub truth_kind: Target,
    /// Per light, its truth (NaN for background): the soft map where the
    /// light has a size, the hard map where it is a point. `None` when no
    /// shadow reference was computed.
    pub truth_maps: Option<Vec<Vec<f32>>>,
    /// Per light, the truth with NaN where the pixel is not scored.
    pub truth: Option<Vec<Vec<f32>>>,
    /// Per light, hard visibility with NaN where the pixel is not scored.
    pub hard: Option<Vec<Vec<f32>>>,
    /// Per light, soft visibility with NaN where the pixel is not scored.
    pub soft: Option<Vec<Vec<f32>>>,
}

/// Whether a light's physically right visibility is soft: it has a size.
pub fn has_size(light: &Light) -> bool {
    light.source_radius > 0.0
}

/// Per light, the truth: `soft[i]` where `sized[i]`, else `hard[i]`. A
/// sized light without a soft map is an error (the request asked for too little).
pub fn physical_truth(
    sized: &[bool],
    hard: &[Vec<f32>],
    soft: Option<&[Vec<f32>]>,
) -> Result<Vec<Vec<f32>>> {
    sized
        .iter()
        .enumerate()
        .map(|(i, &sized)| {
            let map = if sized {
                soft.and_then(|s| s.get(i))
                    .with_context(|| format!("light {i} has a size but no soft reference"))?
            } else {
                hard.get(i)
                    .with_context(|| format!("light {i} has no hard reference"))?
            };
            Ok(map.clone())
        })
        .collect()
}

impl ScoredReference {
    /// Builds the truth of `lights` (as evaluated, in mask order) from
    /// `maps` and masks every shadow channel with [`ReferenceMaps::receives`].
    pub fn new(maps: ReferenceMaps, lights: Vec<Light>) -> Result<Self> {
        let sized: Vec<bool> = lights.iter().map(has_size).collect();
        let truth_maps = maps
            .hard
            .as_ref()
            .map(|hard| physical_truth(&sized, hard, maps.soft.as_deref()))
            .transpose()?;
        let restrict = |channels: Option<&Vec<Vec<f32>>>| -> Result<Option<Vec<Vec<f32>>>> {
            channels
                .map(|c| {
                    c.iter()
                        .zip(&maps.receives)
                        .map(|(v, r)| metrics::masked(v, r))
                        .collect::<Result<Vec<_>, _>>()
                })
                .transpose()
                .map_err(Into::into)
        };
        let hard = restrict(maps.hard.as_ref())?;
        let soft = restrict(maps.soft.as_ref())?;
        let truth = restrict(truth_maps.as_ref())?;
        Ok(Self {
            light_names: lights.iter().map(|l| l.name.clone()).collect(),
            truth_kind: Target::of_lights(&sized),
            lights,
            maps,
            truth_maps,
            truth,
            hard,
            soft,
        })
    }

    /// Per light, its truth's kind (`Soft` or `Hard`).
    pub fn light_truth(&self, light: usize) -> Target {
        if self.lights.get(light).is_some_and(has_size) {
            Target::Soft
        } else {
            Target::Hard
        }
    }
}

/// Per-channel and pooled errors of `test` against `reference` channels
/// (NaN where not scored); channels without a scored pixel are `None`.
fn channel_errors(
    reference: &[Vec<f32>],
    test: &[Vec<f32>],
) -> Result<(Vec<Option<ErrorStats>>, Option<ErrorStats>)> {
    let mut per = Vec::new();
    let (mut all_ref, mut all_test) = (Vec::new(), Vec::new());
    for (i, r) in reference.iter().enumerate() {
        let t = test
            .get(i)
            .with_context(|| format!("the captured shadow mask has no channel for light {i}"))?;
        per.push(match metrics::summarize(r, t) {
            Ok(s) => Some(s.into()),
            Err(penumbra_reference::ReferenceError::NoPixels { .. }) => None,
            Err(e) => return Err(e.into()),
        });
        all_ref.extend_from_slice(r);
        all_test.extend_from_slice(t);
    }
    let pooled = match metrics::summarize(&all_ref, &all_test) {
        Ok(s) => Some(s.into()),
        Err(penumbra_reference::ReferenceError::NoPixels { .. }) => None,
        Err(e) => return Err(e.into()),
    };
    Ok((per, pooled))
}

/// A variant's errors and what it captured.
pub struct Measured {
    /// Its errors.
    pub errors: Errors,
    /// Shadow families: per light, the captured shadow mask; AO: one
    /// channel, the ambient visibility (0..1, row-major, rows top to bottom).
    pub visibility: Vec<Vec<f32>>,
}

/// Frames a variant that accumulates AO over frames renders before the one
/// scored: an orbit of this many steps ending at the camera.
pub const TEMPORAL_ORBIT_FRAMES: u32 = 8;
/// Degrees per step of that orbit.
pub const TEMPORAL_ORBIT_DEGREES: f32 = 0.5;
/// Distance ahead of the camera of the orbit's pivot, in meters.
pub const TEMPORAL_ORBIT_PIVOT: f32 = 4.0;

/// Captures `variant` once and measures it against `reference` (AO or
/// shadows accumulated over frames after [`TEMPORAL_ORBIT_FRAMES`] frames of a
/// slow orbit that ends at `camera`).
pub fn measure_errors(
    renderer: &mut Renderer,
    camera: &Camera,
    variant: &Variant,
    reference: &ScoredReference,
) -> Result<Measured> {
    let settings = RenderSettings {
        measure_floors: false,
        ..variant.settings.clone()
    };
    let size = (settings.width, settings.height);
    let visibility = if variant.family.is_shadow() {
        CaptureTarget::ShadowMask
    } else {
        CaptureTarget::AmbientVisibility
    };
    renderer.reset_shadow_history();
    if settings.ao.accumulates() || settings.shadows.accumulates() {
        // What the history holds is scored as issue 19 states its target:
        // after a slow orbit that ends at the camera.
        renderer.reset_temporal_history();
        for k in (1..=TEMPORAL_ORBIT_FRAMES).rev() {
            let step = camera.orbited(-TEMPORAL_ORBIT_DEGREES * k as f32, TEMPORAL_ORBIT_PIVOT);
            renderer.render(&step, &settings, &[])?;
        }
    }
    let submission = renderer.render(camera, &settings, &[visibility, CaptureTarget::Display])?;
    let (full, lookups) = renderer.shadow_kernel_counts(submission)?;
    let frame = renderer.read_capture(submission)?;
    let mut errors = Errors {
        full_kernel_fraction: (settings.shadows.filter.counts_lookups() && lookups > 0)
            .then(|| f64::from(full) / f64::from(lookups)),
        ..Errors::default()
    };
    if variant.family.is_shadow() {
        let mask = frame
            .shadow_visibility
            .as_ref()
            .context("the frame has no shadow mask")?;
        let truth = reference
            .truth
            .as_ref()
            .map(|r| channel_errors(r, mask))
            .transpose()?;
        let hard = reference
            .hard
            .as_ref()
            .map(|r| channel_errors(r, mask))
            .transpose()?;
        let soft = reference
            .soft
            .as_ref()
            .map(|r| channel_errors(r, mask))
            .transpose()?;
        errors.hard = hard.as_ref().and_then(|h| h.1);
        errors.soft = soft.as_ref().and_then(|s| s.1);
        errors.channels = reference
            .light_names
            .iter()
            .enumerate()
            .map(|(i, name)| ChannelErrors {
                light: i,
                name: name.clone(),
                truth_kind: reference.light_truth(i),
                truth: truth.as_ref().and_then(|t| t.0.get(i).copied().flatten()),
                hard: hard.as_ref().and_then(|h| h.0.get(i).copied().flatten()),
                soft: soft.as_ref().and_then(|s| s.0.get(i).copied().flatten()),
            })
            .collect();
        errors.primary = truth.as_ref().and_then(|t| t.1);
    } else {
        let test = frame
            .ambient_visibility
            .as_ref()
            .context("the frame has no ambient visibility")?;
        let ambient = reference
            .maps
            .ambient
            .as_ref()
            .context("the reference has no ambient visibility")?;
        errors.primary = match metrics::summarize(&ambient.visibility, test) {
            Ok(s) => Some(s.into()),
            Err(penumbra_reference::ReferenceError::NoPixels { .. }) => None,
            Err(e) => return Err(e.into()),
        };
    }
    image_metrics(
        renderer,
        camera,
        variant,
        &settings,
        &frame,
        reference,
        size,
        &mut errors,
    )?;
    let visibility = if variant.family.is_shadow() {
        frame.shadow_visibility.unwrap_or_default()
    } else {
        frame.ambient_visibility.into_iter().collect()
    };
    Ok(Measured { errors, visibility })
}

/// FLIP and SSIM of `frame`'s display image against the same frame lit
/// with the truth (shadows) or the reference ambient visibility (AO).
#[allow(clippy::too_many_arguments)]
fn image_metrics(
    renderer: &mut Renderer,
    camera: &Camera,
    variant: &Variant,
    settings: &RenderSettings,
    frame: &FrameCapture,
    reference: &ScoredReference,
    size: (u32, u32),
    errors: &mut Errors,
) -> Result<()> {
    if settings.ao.method == penumbra_passes::settings::AoMethod::Ssdo {
        errors.image_note = Some(
            "SSDO lights the ambient term with its own irradiance, which the visibility \
             override does not replace: no reference image"
                .into(),
        );
        return Ok(());
    }
    let (shadow, ambient) = if variant.family.is_shadow() {
        (reference.truth_maps.as_deref(), None)
    } else {
        let ambient = reference.maps.ambient.as_ref();
        (None, ambient.map(|a| a.visibility.as_slice()))
    };
    if shadow.is_none() && ambient.is_none() {
        errors.image_note = Some("no reference map for this variant's target".into());
        return Ok(());
    }
    renderer.set_visibility_override(size, shadow, ambient)?;
    let lit = renderer.capture_frame(camera, settings, &[CaptureTarget::Display]);
    renderer.set_visibility_override(size, None, None)?;
    let lit = lit?;
    let (Some(test), Some(truth)) = (frame.display.as_ref(), lit.display.as_ref()) else {
        errors.image_note = Some("the display image was not captured".into());
        return Ok(());
    };
    let (w, h) = size;
    let test = metrics::rgba8_to_rgb8(test);
    let truth = metrics::rgba8_to_rgb8(truth);
    errors.flip = Some(f64::from(metrics::flip_mean_rgb8(&truth, &test, w, h)?));
    errors.ssim = match metrics::ssim_rgb8(&truth, &test, w, h) {
        Ok(v) => Some(v),
        Err(penumbra_reference::ReferenceError::ImageTooSmall { .. }) => {
            errors.image_note = Some("image smaller than the SSIM window: no SSIM".into());
            None
        }
        Err(e) => return Err(e.into()),
    };
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passes_are_attributed_to_their_effect() {
        let passes: BTreeMap<String, f64> = [
            ("gbuffer", 1.0),
            ("shadow.light0.cascade0", 0.5),
            ("shadow.light0.cascade0.floor", 0.25),
            ("shadow.light0.cascade1", 0.5),
            ("shadow.light0.cascade1.floor", 0.25),
            ("shadow.resolve", 2.0),
            ("shadow.resolve.floor", 0.125),
            ("lighting", 3.0),
            ("lighting.floor", 1.0),
            ("ao.ssao", 1.5),
            ("ao.blur.x", 0.25),
            ("ao.floor", 0.375),
            ("lighting.direct", 0.5),
        ]
        .into_iter()
        .map(|(n, v)| (n.to_string(), v))
        .collect();
        let time = |f| effect_ms(&passes, |n| is_effect_pass(f, n));
        let floor = |f| effect_ms(&passes, |n| is_floor_pass(f, n));
        assert_eq!(time(Family::Shadows), Some(3.0));
        assert_eq!(floor(Family::Cascades), Some(0.625));
        assert_eq!(time(Family::Ao), Some(2.25));
        assert_eq!(floor(Family::Ao), Some(0.375));
    }

    #[test]
    fn frames_split_over_rounds() {
        assert_eq!(
            (0..3)
                .map(|r| frames_in_round(10, 3, r))
                .collect::<Vec<_>>(),
            [4, 3, 3]
        );
        assert_eq!(frames_in_round(10, 1, 0), 10);
        assert_eq!((0..4).map(|r| frames_in_round(4, 4, r)).sum::<u32>(), 4);
    }

    #[test]
    fn the_truth_is_soft_only_for_lights_with_a_size() {
        let hard = vec![vec![0.0, 1.0], vec![0.0, 0.0]];
        let soft = vec![vec![0.25, 0.75], vec![0.5, 0.5]];
        assert_eq!(
            physical_truth(&[true, false], &hard, Some(&soft)).unwrap(),
            [vec![0.25, 0.75], vec![0.0, 0.0]]
        );
        assert_eq!(physical_truth(&[false, false], &hard, None).unwrap(), hard);
        assert!(physical_truth(&[false, true], &hard, None).is_err());
    }

    #[test]
    fn pooled_errors_skip_unscored_pixels() {
        let nan = f32::NAN;
        let reference = vec![vec![1.0, 0.0, nan], vec![nan, nan, nan]];
        let test = vec![vec![1.0, 1.0, 0.0], vec![0.0, 0.0, 0.0]];
        let (per, pooled) = channel_errors(&reference, &test).unwrap();
        assert_eq!(per[0].unwrap().pixels, 2);
        assert_eq!(per[0].unwrap().misclassified, 0.5);
        assert!(per[1].is_none());
        let pooled = pooled.unwrap();
        assert_eq!(pooled.pixels, 2);
        assert!((pooled.mae - 0.5).abs() < 1e-12);
    }
}
