//! Error and flicker over frames (`penumbra bench --scaling temporal`,
//! issue 19): each AO variant of `--variants` on each scene of `--scenes`,
//! along scripted camera paths ([`CameraPath`]) of `--frames` frames from
//! the scene's camera, each variant in a renderer of its own so that its
//! history is its own. Per frame and variant:
//! - the error: mean |visibility − exact| against the reference's ambient
//!   visibility at that frame's surface points (on a grid about
//!   [`TRUTH_COLUMNS`] pixels across);
//! - the flicker: mean |visibility − the previous frame's| at the grid
//!   pixels whose exact visibility changed by less than
//!   [`STILL_TRUTH`] between the frames (what changes there is noise and
//!   lag, not the scene);
//! - the GPU time of its AO passes.
//!
//! Written into `--out` as `temporal.csv`, `temporal.md` and two figures per
//! scene and path, `temporal-<scene>-<path>-error.png` and `-flicker.png`.

use super::sweeps;
use super::variants::{Family, Variant};
use anyhow::{bail, Context, Result};
use penumbra_device::Gpu;
use penumbra_frame::profile::median;
use penumbra_passes::scene::{Camera, Scene};
use penumbra_passes::{CaptureTarget, RenderSettings, Renderer};
use penumbra_reference::{AoParams, Reference, Request, Sweep};
use std::fmt::Write as _;
use std::path::Path;

/// The truth is traced on a grid about this many pixels across.
pub const TRUTH_COLUMNS: u32 = 160;

/// Pixels whose exact visibility changed by less than this between two
/// frames count for the flicker.
pub const STILL_TRUTH: f32 = 0.01;

/// A scripted camera motion, per frame from the scene's camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CameraPath {
    /// 0.5° a frame about a point 4 m ahead.
    Orbit,
    /// 2 cm a frame forward.
    Dolly,
    /// 5 cm a frame to the right.
    Strafe,
}

impl CameraPath {
    /// Every path, in report order.
    pub const ALL: [CameraPath; 3] = [CameraPath::Orbit, CameraPath::Dolly, CameraPath::Strafe];

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            CameraPath::Orbit => "orbit",
            CameraPath::Dolly => "dolly",
            CameraPath::Strafe => "strafe",
        }
    }

    /// The camera at `frame` (0: `start` itself).
    pub fn camera(self, start: &Camera, frame: u32) -> Camera {
        let f = frame as f32;
        match self {
            CameraPath::Orbit => start.orbited(0.5 * f, 4.0),
            CameraPath::Dolly => Camera {
                position: start.position + start.forward() * (0.02 * f),
                ..start.clone()
            },
            CameraPath::Strafe => Camera {
                position: start.position + start.rotation * glam::Vec3::X * (0.05 * f),
                ..start.clone()
            },
        }
    }
}

/// One variant's frame on one path.
#[derive(Debug, Clone)]
pub struct Row {
    /// Scene name.
    pub scene: String,
    /// Path name.
    pub path: &'static str,
    /// Variant label.
    pub variant: String,
    /// Frame index along the path.
    pub frame: u32,
    /// Mean |visibility − exact|.
    pub error: f64,
    /// Mean frame-to-frame change where the truth stood still (`None` for
    /// the first frame).
    pub flicker: Option<f64>,
    /// GPU time of the AO passes, ms.
    pub ao_ms: f64,
}

/// What one study measures.
pub struct Study<'a> {
    /// Scene names.
    pub scenes: &'a [&'a str],
    /// Which camera of each scene starts the paths.
    pub camera: usize,
    /// The AO variants.
    pub variants: &'a [Variant],
    /// Frames per path.
    pub frames: u32,
    /// The reference's samples per axis per point.
    pub reference_samples: u32,
}

/// Mean |a − b| over the pixels where `keep` holds and both are finite.
fn mean_difference(a: &[f32], b: &[f32], keep: impl Fn(usize) -> bool) -> Option<f64> {
    let (mut sum, mut count) = (0.0f64, 0usize);
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        if x.is_finite() && y.is_finite() && keep(i) {
            sum += f64::from((x - y).abs());
            count += 1;
        }
    }
    (count > 0).then(|| sum / count as f64)
}

/// The GPU time of the latest frame's AO passes.
fn ao_ms(renderer: &Renderer) -> f64 {
    renderer
        .executor()
        .profile()
        .frames
        .last()
        .map_or(0.0, |f| {
            f.passes
                .iter()
                .filter(|p| super::measure::is_effect_pass(Family::Ao, &p.name))
                .filter_map(|p| p.gpu_ms)
                .sum::<f64>()
        })
}

/// One scene along every path.
fn scene_rows(gpu: &Gpu, study: &Study, name: &str) -> Result<Vec<Row>> {
    let scene =
        Scene::from_name_or_path(name).with_context(|| format!("loading scene `{name}`"))?;
    let start = super::camera_of(&scene, name, study.camera)?;
    let reference = Reference::new(&scene)?;
    let mut renderers = study
        .variants
        .iter()
        .map(|_| Renderer::new(gpu, &scene))
        .collect::<Result<Vec<_>, _>>()?;
    let targets = [
        CaptureTarget::Depth,
        CaptureTarget::Normal,
        CaptureTarget::AmbientVisibility,
    ];
    let mut rows = Vec::new();
    for path in CameraPath::ALL {
        for r in &mut renderers {
            r.reset_temporal_history();
        }
        let mut previous: Vec<Option<Vec<f32>>> = vec![None; study.variants.len()];
        let mut previous_truth: Option<Vec<f32>> = None;
        for frame in 0..study.frames {
            let camera = path.camera(&start, frame);
            let mut truth: Option<Vec<f32>> = None;
            for (k, (variant, renderer)) in study.variants.iter().zip(&mut renderers).enumerate() {
                renderer.executor_mut().clear_profile();
                let settings = RenderSettings {
                    measure_floors: false,
                    ..variant.settings.clone()
                };
                let captured = renderer.capture_frame(&camera, &settings, &targets)?;
                let exact = match &mut truth {
                    Some(t) => t,
                    None => {
                        let points = super::grid_points(&reference, &captured, TRUTH_COLUMNS)?;
                        let request = Request::default().with_ambient(
                            AoParams::new(settings.ao.radius)
                                .with_samples_per_axis(study.reference_samples),
                        );
                        let maps = reference.evaluate_points(&points, &request)?;
                        truth.insert(maps.ambient.context("no ambient truth")?.visibility)
                    }
                };
                let visibility = captured
                    .ambient_visibility
                    .context("the frame has no ambient visibility")?;
                let error = mean_difference(&visibility, exact, |_| true).unwrap_or(f64::NAN);
                let flicker = match (&previous[k], &previous_truth) {
                    (Some(before), Some(truth_before)) => {
                        mean_difference(&visibility, before, |i| {
                            (exact[i] - truth_before[i]).abs() < STILL_TRUTH
                        })
                    }
                    _ => None,
                };
                rows.push(Row {
                    scene: name.to_string(),
                    path: path.name(),
                    variant: variant.label.clone(),
                    frame,
                    error,
                    flicker,
                    ao_ms: ao_ms(renderer),
                });
                previous[k] = Some(visibility);
            }
            previous_truth = truth;
        }
        eprintln!(
            "penumbra: temporal: {name}, {}: {} frames",
            path.name(),
            study.frames
        );
    }
    for r in &mut renderers {
        r.finish()?;
    }
    Ok(rows)
}

/// Runs the study and writes its CSV, markdown and figures into `out`.
pub fn temporal(gpu: &Gpu, out: &Path, study: &Study) -> Result<Vec<Row>> {
    if let Some(v) = study.variants.iter().find(|v| v.family != Family::Ao) {
        bail!(
            "--scaling temporal measures AO variants; `{}` is a {} variant",
            v.label,
            v.family.name()
        );
    }
    if study.variants.is_empty() {
        bail!("--scaling temporal needs AO variants, e.g. --variants hemisphere4,hemisphere4-temporal,hemisphere64");
    }
    let mut rows = Vec::new();
    for name in study.scenes {
        rows.extend(scene_rows(gpu, study, name)?);
    }
    let write = |file: &str, text: String| {
        let path = out.join(file);
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))
    };
    write("temporal.csv", csv(&rows))?;
    write("temporal.md", markdown(&rows, study))?;
    let text = super::charts::font_available();
    for scene in study.scenes {
        for path in CameraPath::ALL {
            for (what, flicker) in [("error", false), ("flicker", true)] {
                let mut sweep = Sweep::new(
                    &format!("temporal-{scene}-{}-{what}", path.name()),
                    &format!("AO {what} over frames: `{scene}`, {}", path.name()),
                    "frame",
                    if flicker {
                        "mean |change| where the truth stands still"
                    } else {
                        "mean |visibility - exact|"
                    },
                );
                for r in rows
                    .iter()
                    .filter(|r| r.scene == *scene && r.path == path.name())
                {
                    let y = if flicker { r.flicker } else { Some(r.error) };
                    if let Some(y) = y {
                        sweep.push(&r.variant, r.frame.into(), y);
                    }
                }
                let file = out.join(format!("temporal-{scene}-{}-{what}.png", path.name()));
                sweeps::draw(&file, &sweep, text)?;
            }
        }
    }
    Ok(rows)
}

/// The rows as CSV, one line per variant and frame.
pub fn csv(rows: &[Row]) -> String {
    let mut text = String::from("scene,path,variant,frame,error,flicker,ao_ms\n");
    for r in rows {
        let _ = writeln!(
            text,
            "{},{},{},{},{:.5},{},{:.3}",
            r.scene,
            r.path,
            r.variant,
            r.frame,
            r.error,
            r.flicker.map_or(String::new(), |f| format!("{f:.5}")),
            r.ao_ms
        );
    }
    text
}

/// Per scene, path and variant: the error at the first and last frame, the
/// mean flicker and the median AO time.
pub fn markdown(rows: &[Row], study: &Study) -> String {
    let mut text = format!(
        "# AO over frames ({} frames per path; truth: {}² rays per point on a grid about {TRUTH_COLUMNS} pixels across)\n\n| scene | path | variant | error, first frame | error, last frame | mean flicker | AO ms (median) |\n|---|---|---|---|---|---|---|\n",
        study.frames, study.reference_samples
    );
    for scene in study.scenes {
        for path in CameraPath::ALL {
            for v in study.variants {
                let series: Vec<&Row> = rows
                    .iter()
                    .filter(|r| r.scene == *scene && r.path == path.name() && r.variant == v.label)
                    .collect();
                let (Some(first), Some(last)) = (series.first(), series.last()) else {
                    continue;
                };
                let flicker: Vec<f64> = series.iter().filter_map(|r| r.flicker).collect();
                let mean_flicker = flicker.iter().sum::<f64>() / flicker.len().max(1) as f64;
                let mut ms: Vec<f64> = series.iter().map(|r| r.ao_ms).collect();
                let _ = writeln!(
                    text,
                    "| {scene} | {} | {} | {:.4} | {:.4} | {:.4} | {:.1} |",
                    path.name(),
                    v.label,
                    first.error,
                    last.error,
                    mean_flicker,
                    median(&mut ms).unwrap_or(0.0)
                );
            }
        }
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_start_at_the_camera_and_move() {
        let start = Camera::looking_at("c", glam::Vec3::new(0.0, 1.0, 5.0), glam::Vec3::ZERO, 0.8);
        for path in CameraPath::ALL {
            assert!((path.camera(&start, 0).position - start.position).length() < 1e-5);
            assert!((path.camera(&start, 4).position - start.position).length() > 0.05);
        }
    }

    #[test]
    fn flicker_counts_only_where_kept() {
        let a = [0.5, 1.0, f32::NAN];
        let b = [0.0, 1.0, 0.0];
        assert_eq!(mean_difference(&a, &b, |_| true), Some(0.25));
        assert_eq!(mean_difference(&a, &b, |i| i == 1), Some(0.0));
        assert_eq!(mean_difference(&a, &b, |i| i == 2), None);
    }
}
