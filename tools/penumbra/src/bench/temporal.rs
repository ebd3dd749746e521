//! Error, flicker and ghosting over frames (`penumbra bench --scaling
//! temporal`, issue 19): each variant of `--variants` (AO, or shadow
//! filters whose masks are scored light by light) on each scene of
//! `--scenes`, along scripted paths ([`CameraPath`]) of `--frames` frames
//! from the scene's camera, each variant in a renderer of its own so that
//! its history is its own. Per frame and variant:
//! - the error: mean |visibility − exact| against the reference at that
//!   frame's surface points (on a grid about [`TRUTH_COLUMNS`] pixels
//!   across): the ambient visibility for AO, each light's visibility (soft
//!   where the light has a size) at the points it reaches for shadows;
//! - the flicker: the mean change of each grid point's visibility from
//!   where its surface point was in the frame before (bilinear there),
//!   over the points whose exact visibility stood still (changed by less
//!   than [`STILL_TRUTH`]): what changes there is noise crawling over the
//!   surface, and error that moves with it, not the scene. Following the
//!   surface makes a camera move alone change nothing for an exact
//!   renderer;
//! - on the `moving` path, the ghosts: points whose truth changed (by
//!   more than [`GHOST_ERROR`]) and that stay off by more than it for more
//!   than [`GHOST_FRAMES`] frames in a row after;
//! - the GPU time of the variant's passes (its family's).
//!
//! Written into `--out` as `temporal.csv`, `temporal.md` and two figures per
//! scene and path, `temporal-<scene>-<path>-error.png` and `-flicker.png`.

use super::sweeps;
use super::variants::{Family, Variant};
use anyhow::{bail, Context, Result};
use glam::{Mat4, Vec3};
use penumbra_device::Gpu;
use penumbra_frame::profile::median;
use penumbra_passes::scene::{Camera, Scene};
use penumbra_passes::{CaptureTarget, FrameCapture, RenderSettings, Renderer};
use penumbra_reference::{AoParams, Reference, Request, SoftShadowParams, Sweep};
use std::fmt::Write as _;
use std::path::Path;

/// The truth is traced on a grid about this many pixels across.
pub const TRUTH_COLUMNS: u32 = 160;

/// Points whose exact visibility changed by less than this between two
/// frames count for the flicker.
pub const STILL_TRUTH: f32 = 0.01;

/// A point is off (for the ghosts) when its visibility differs from the
/// truth by more than this, and its truth changed when it moved by more.
pub const GHOST_ERROR: f32 = 0.2;

/// A point off for more than this many frames in a row after its truth
/// changed is a ghost (issue 19's limit).
pub const GHOST_FRAMES: u32 = 4;

/// How far the moving object travels a frame, in pixels at its distance.
pub const MOVING_PIXELS_PER_FRAME: f32 = 5.0;

/// A scripted motion, per frame from the scene's camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CameraPath {
    /// 0.5° a frame about a point 4 m ahead.
    Orbit,
    /// 2 cm a frame forward.
    Dolly,
    /// 5 cm a frame to the right.
    Strafe,
    /// The camera stands still; the scene's most central prop ([`moving_mesh`])
    /// slides to the camera's right, [`MOVING_PIXELS_PER_FRAME`] a frame.
    Moving,
}

impl CameraPath {
    /// Every path, in report order.
    pub const ALL: [CameraPath; 4] = [
        CameraPath::Orbit,
        CameraPath::Dolly,
        CameraPath::Strafe,
        CameraPath::Moving,
    ];

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            CameraPath::Orbit => "orbit",
            CameraPath::Dolly => "dolly",
            CameraPath::Strafe => "strafe",
            CameraPath::Moving => "moving",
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
                position: start.position + start.rotation * Vec3::X * (0.05 * f),
                ..start.clone()
            },
            CameraPath::Moving => start.clone(),
        }
    }
}

/// The mesh the `moving` path slides, and its step a frame: of the meshes
/// whose bounds are 2–50 % of the scene's across (props, not the ground
/// nor a detail), the one whose centre the camera sees nearest the middle
/// of the image; `None` when no such mesh is in view.
pub fn moving_mesh(scene: &Scene, camera: &Camera, (w, h): (u32, u32)) -> Option<(usize, Vec3)> {
    let diagonal = scene.bounds().size().length();
    let proj = camera.projection_matrix(w as f32 / h as f32);
    let view_proj = proj * camera.view_matrix();
    let (index, distance) = scene
        .meshes
        .iter()
        .enumerate()
        .filter(|(_, m)| {
            let across = m.bounds.size().length();
            across >= 0.02 * diagonal && across <= 0.5 * diagonal
        })
        .filter_map(|(i, m)| {
            let clip = view_proj * m.bounds.center().extend(1.0);
            let ndc = clip.truncate() / clip.w;
            (clip.w > 0.0 && ndc.x.abs() < 0.9 && ndc.y.abs() < 0.9)
                .then(|| (i, ndc.x * ndc.x + ndc.y * ndc.y, clip.w))
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _, w_clip)| (i, w_clip))?;
    // A pixel's height at that distance (w is the view distance for a
    // perspective camera, 1 for an orthographic one).
    let pixel = 2.0 * distance / (proj.y_axis.y.abs() * h as f32);
    Some((
        index,
        camera.rotation * Vec3::X * (MOVING_PIXELS_PER_FRAME * pixel),
    ))
}

/// `scene` with mesh `mesh` moved by `offset`, for the reference.
fn translated(scene: &Scene, mesh: usize, offset: Vec3) -> Scene {
    let mut moved = scene.clone();
    moved.translate_mesh(mesh, offset);
    moved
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
    /// Mean change from the surface point's visibility in the frame before,
    /// where the truth stood still (`None` for the first frame).
    pub flicker: Option<f64>,
    /// Ghosts at this frame (`moving` path only).
    pub ghosts: Option<usize>,
    /// GPU time of the variant's passes, ms.
    pub effect_ms: f64,
}

/// What one study measures.
pub struct Study<'a> {
    /// Scene names.
    pub scenes: &'a [&'a str],
    /// Which camera of each scene starts the paths.
    pub camera: usize,
    /// The variants (AO or shadows).
    pub variants: &'a [Variant],
    /// Frames per path.
    pub frames: u32,
    /// The reference's samples per axis per point.
    pub reference_samples: u32,
}

/// Mean |a − b| over the points where both are finite.
fn mean_difference(a: &[f32], b: &[f32]) -> Option<f64> {
    let (mut sum, mut count) = (0.0f64, 0usize);
    for (x, y) in a.iter().zip(b) {
        if x.is_finite() && y.is_finite() {
            sum += f64::from((x - y).abs());
            count += 1;
        }
    }
    (count > 0).then(|| sum / count as f64)
}

/// The GPU time of the latest frame's passes of `family`.
fn effect_ms(renderer: &Renderer, family: Family) -> f64 {
    renderer
        .executor()
        .profile()
        .frames
        .last()
        .map_or(0.0, |f| {
            f.passes
                .iter()
                .filter(|p| super::measure::is_effect_pass(family, &p.name))
                .filter_map(|p| p.gpu_ms)
                .sum::<f64>()
        })
}

/// One variant's frame: its capture and its visibility, channel after
/// channel (one for AO, one per light for shadows: the mask's first
/// `lights` channels), `pixels` each.
struct Frame {
    capture: FrameCapture,
    visibility: Vec<f32>,
    pixels: usize,
}

impl Frame {
    fn of(capture: FrameCapture, family: Family, lights: usize) -> Result<Frame> {
        let pixels = (capture.width * capture.height) as usize;
        let visibility = if family.is_shadow() {
            let mask = capture
                .shadow_visibility
                .as_ref()
                .context("the frame has no shadow mask")?;
            mask.get(..lights)
                .context("the mask has fewer layers than lights")?
                .concat()
        } else {
            capture
                .ambient_visibility
                .clone()
                .context("the frame has no ambient visibility")?
        };
        Ok(Frame {
            capture,
            visibility,
            pixels,
        })
    }
}

/// The exact visibility at `frame`'s grid points, laid out like
/// [`Frame::visibility`] (NaN off the grid, and for shadows where a light
/// does not reach).
fn truth(
    reference: &Reference,
    frame: &FrameCapture,
    family: Family,
    settings: &RenderSettings,
    samples: u32,
) -> Result<Vec<f32>> {
    let points = super::grid_points(reference, frame, TRUTH_COLUMNS)?;
    if !family.is_shadow() {
        let request = Request::default()
            .with_ambient(AoParams::new(settings.ao.radius).with_samples_per_axis(samples));
        let maps = reference.evaluate_points(&points, &request)?;
        return Ok(maps.ambient.context("no ambient truth")?.visibility);
    }
    let request = Request::hard().with_soft(SoftShadowParams {
        samples_per_axis: samples,
    });
    let maps = reference.evaluate_points(&points, &request)?;
    let (hard, soft) = (
        maps.hard.context("no hard truth")?,
        maps.soft.context("no soft truth")?,
    );
    let mut out = Vec::new();
    for (light, l) in reference.lights().iter().enumerate() {
        let exact = if l.source_radius > 0.0 {
            &soft[light]
        } else {
            &hard[light]
        };
        out.extend(exact.iter().enumerate().map(|(i, &v)| {
            if maps.foreground[i] && maps.receives[light][i] {
                v
            } else {
                f32::NAN
            }
        }));
    }
    Ok(out)
}

/// The flicker of `now` against `before` (see the module's overview):
/// over the grid points with a truth, where `still(index)` holds (an
/// index into the visibility's layout), seen from `eye`.
fn flicker(
    now: &Frame,
    before: &Frame,
    exact: &[f32],
    eye: Vec3,
    still: impl Fn(usize) -> bool,
) -> Option<f64> {
    let (mut sum, mut count) = (0.0f64, 0usize);
    let channels = now.visibility.len() / now.pixels.max(1);
    let width = now.capture.width;
    for i in 0..now.pixels {
        if !(0..channels).any(|c| exact[c * now.pixels + i].is_finite()) {
            continue;
        }
        let (x, y) = (i as u32 % width, i as u32 / width);
        let Some(p) = now.capture.world_position(x, y) else {
            continue;
        };
        // Neighbours on the same surface lie within a few pixels.
        let Some(texels) = before.capture.texels_around(p, 0.02 * p.distance(eye)) else {
            continue;
        };
        for c in 0..channels {
            let k = c * now.pixels + i;
            if !exact[k].is_finite() || !still(k) {
                continue;
            }
            let then: f32 = texels
                .iter()
                .map(|&(j, w)| before.visibility[c * before.pixels + j] * w)
                .sum();
            sum += f64::from((now.visibility[k] - then).abs());
            count += 1;
        }
    }
    (count > 0).then(|| sum / count as f64)
}

/// Per point, frames off by more than [`GHOST_ERROR`] since its truth last
/// changed by more than that (`None`: not since a change).
#[derive(Default)]
struct GhostRuns(Vec<Option<u32>>);

impl GhostRuns {
    /// Advances one frame; returns the points off for more than
    /// [`GHOST_FRAMES`] frames in a row.
    fn step(&mut self, visibility: &[f32], exact: &[f32], exact_before: &[f32]) -> usize {
        self.0.resize(exact.len(), None);
        let mut ghosts = 0;
        for (k, run) in self.0.iter_mut().enumerate() {
            let (e, b) = (exact[k], exact_before[k]);
            if !(e.is_finite() && b.is_finite()) {
                *run = None;
                continue;
            }
            if (e - b).abs() > GHOST_ERROR {
                *run = Some(0);
            }
            if let Some(frames) = run {
                if (visibility[k] - e).abs() > GHOST_ERROR {
                    *frames += 1;
                    ghosts += usize::from(*frames > GHOST_FRAMES);
                } else {
                    *run = None;
                }
            }
        }
        ghosts
    }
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
    let size = study
        .variants
        .first()
        .map_or((0, 0), |v| (v.settings.width, v.settings.height));
    let moving = moving_mesh(&scene, &start, size);
    let mut rows = Vec::new();
    for path in CameraPath::ALL {
        if path == CameraPath::Moving && moving.is_none() {
            eprintln!("penumbra: temporal: {name}: no prop in view to move; `moving` skipped");
            continue;
        }
        for r in &mut renderers {
            r.reset_temporal_history();
        }
        let mut previous: Vec<Option<Frame>> = study.variants.iter().map(|_| None).collect();
        let mut ghosts: Vec<GhostRuns> = study
            .variants
            .iter()
            .map(|_| GhostRuns::default())
            .collect();
        // The truths of the frame before, for AO and for shadows.
        let mut truth_before: [Option<Vec<f32>>; 2] = [None, None];
        for frame in 0..study.frames {
            let camera = path.camera(&start, frame);
            let moved = moving
                .filter(|_| path == CameraPath::Moving)
                .map(|(mesh, step)| (mesh, step * frame as f32));
            let moved_reference = moved
                .map(|(mesh, offset)| Reference::new(&translated(&scene, mesh, offset)))
                .transpose()?;
            let reference = moved_reference.as_ref().unwrap_or(&reference);
            let mut truths: [Option<Vec<f32>>; 2] = [None, None];
            for (k, (variant, renderer)) in study.variants.iter().zip(&mut renderers).enumerate() {
                if let Some((mesh, offset)) = moved {
                    renderer.set_mesh_transform(mesh, Mat4::from_translation(offset))?;
                }
                renderer.executor_mut().clear_profile();
                let settings = RenderSettings {
                    measure_floors: false,
                    ..variant.settings.clone()
                };
                let family = variant.family;
                let targets = [
                    CaptureTarget::Depth,
                    CaptureTarget::Normal,
                    if family.is_shadow() {
                        CaptureTarget::ShadowMask
                    } else {
                        CaptureTarget::AmbientVisibility
                    },
                ];
                let captured = Frame::of(
                    renderer.capture_frame(&camera, &settings, &targets)?,
                    family,
                    reference.lights().len(),
                )?;
                let slot = usize::from(family.is_shadow());
                let exact = match &mut truths[slot] {
                    Some(t) => t,
                    None => truths[slot].insert(truth(
                        reference,
                        &captured.capture,
                        family,
                        &settings,
                        study.reference_samples,
                    )?),
                };
                let exact: &[f32] = exact;
                let error = mean_difference(&captured.visibility, exact).unwrap_or(f64::NAN);
                let before_truth = truth_before[slot].as_deref();
                let still = |i: usize| match (path, before_truth) {
                    // The camera stands: a pixel keeps its surface point.
                    (CameraPath::Moving, Some(b)) => (exact[i] - b[i]).abs() < STILL_TRUTH,
                    // A still scene: a surface point's truth stands.
                    _ => true,
                };
                let flicker = previous[k]
                    .as_ref()
                    .and_then(|before| flicker(&captured, before, exact, camera.position, still));
                let ghosts = match (path, before_truth) {
                    (CameraPath::Moving, Some(b)) => {
                        Some(ghosts[k].step(&captured.visibility, exact, b))
                    }
                    (CameraPath::Moving, None) => Some(0),
                    _ => None,
                };
                rows.push(Row {
                    scene: name.to_string(),
                    path: path.name(),
                    variant: variant.label.clone(),
                    frame,
                    error,
                    flicker,
                    ghosts,
                    effect_ms: effect_ms(renderer, family),
                });
                previous[k] = Some(captured);
            }
            truth_before = truths;
        }
        if let Some((mesh, _)) = moving.filter(|_| path == CameraPath::Moving) {
            for r in &mut renderers {
                r.set_mesh_transform(mesh, Mat4::IDENTITY)?;
            }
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
    if study.variants.is_empty() {
        bail!(
            "--scaling temporal needs variants, e.g. --variants \
             hemisphere4,hemisphere4-temporal,poisson16,poisson16-temporal"
        );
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
                    &format!("{what} over frames: `{scene}`, {}", path.name()),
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
    let mut text = String::from("scene,path,variant,frame,error,flicker,ghosts,ms\n");
    for r in rows {
        let _ = writeln!(
            text,
            "{},{},{},{},{:.5},{},{},{:.3}",
            r.scene,
            r.path,
            r.variant,
            r.frame,
            r.error,
            r.flicker.map_or(String::new(), |f| format!("{f:.5}")),
            r.ghosts.map_or(String::new(), |g| g.to_string()),
            r.effect_ms
        );
    }
    text
}

/// Per scene, path and variant: the error at the first and last frame and
/// at its worst, the mean flicker, the most ghosts at a frame (`moving`)
/// and the median time of the variant's passes.
pub fn markdown(rows: &[Row], study: &Study) -> String {
    let mut text = format!(
        "# Visibility over frames ({} frames per path; truth: {}² rays per point on a grid about {TRUTH_COLUMNS} pixels across; flicker follows the surface; ghosts: points off by more than {GHOST_ERROR} for more than {GHOST_FRAMES} frames after their truth changed)\n\n| scene | path | variant | error, first frame | error, last frame | worst error | mean flicker | ghosts (most) | ms (median) |\n|---|---|---|---|---|---|---|---|---|\n",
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
                let worst = series.iter().map(|r| r.error).fold(0.0, f64::max);
                let ghosts = series
                    .iter()
                    .filter_map(|r| r.ghosts)
                    .max()
                    .map_or("-".to_string(), |g| g.to_string());
                let mut ms: Vec<f64> = series.iter().map(|r| r.effect_ms).collect();
                let _ = writeln!(
                    text,
                    "| {scene} | {} | {} | {:.4} | {:.4} | {worst:.4} | {:.4} | {ghosts} | {:.1} |",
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
            // The moving path moves a prop, not the camera.
            let moves = (path.camera(&start, 4).position - start.position).length() > 0.05;
            assert_eq!(moves, path != CameraPath::Moving, "{}", path.name());
        }
    }

    #[test]
    fn the_moving_prop_is_in_view_and_steps_five_pixels() {
        let scene = Scene::builtin("bench").unwrap();
        let camera = scene.cameras[0].clone();
        let (mesh, step) = moving_mesh(&scene, &camera, (320, 180)).expect("bench has props");
        let view_proj = camera.projection_matrix(320.0 / 180.0) * camera.view_matrix();
        let centre = scene.meshes[mesh].bounds.center();
        let pixel = |p: glam::Vec3| {
            let clip = view_proj * p.extend(1.0);
            glam::Vec2::new(clip.x, clip.y) / clip.w * glam::Vec2::new(160.0, 90.0)
        };
        let moved = (pixel(centre + step) - pixel(centre)).length();
        assert!(
            (moved - MOVING_PIXELS_PER_FRAME).abs() < 0.5,
            "{moved} pixels"
        );
    }

    #[test]
    fn differences_skip_points_without_truth() {
        let a = [0.5, 1.0, f32::NAN];
        let b = [0.0, 1.0, 0.0];
        assert_eq!(mean_difference(&a, &b), Some(0.25));
        assert_eq!(mean_difference(&a[2..], &b[2..]), None);
    }

    #[test]
    fn a_ghost_is_a_point_off_for_too_long_after_its_truth_changed() {
        let mut runs = GhostRuns::default();
        // Point 0: the truth drops and the estimate lags for 6 frames;
        // point 1: always off by the same, its truth never changes.
        let before = [1.0, 0.5];
        let exact = [0.0, 0.5];
        let lagging = [1.0, 0.9];
        let mut ghosts = vec![runs.step(&lagging, &exact, &before)];
        for _ in 0..5 {
            ghosts.push(runs.step(&lagging, &exact, &exact));
        }
        assert_eq!(ghosts, [0, 0, 0, 0, 1, 1]);
        // Caught up: no ghost any more.
        assert_eq!(runs.step(&[0.0, 0.9], &exact, &exact), 0);
    }
}
