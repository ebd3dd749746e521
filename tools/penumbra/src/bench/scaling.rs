//! Cost as the number of lights grows (`penumbra bench --scaling lights`,
//! issue 18): `plaza`'s lights nearest its centre, [`LIGHT_COUNTS`] of them,
//! each rendered two ways — the renderer's defaults (tiled light lists,
//! cached shadow tiles) and the baseline without them (every light at every
//! pixel, every tile every frame) — with the camera still and with it
//! strafing across the plaza; PCSS 16/16 and hemisphere AO, the command
//! line's defaults. Per configuration: the median frame time,
//! the median of each pass group's time, and the tiles drawn per frame.
//! Written as `scaling-lights.csv`, `scaling-lights.md` and
//! `scaling-lights.png` (time against light count, log-log).

use anyhow::{Context, Result};
use glam::Vec3;
use penumbra_device::Gpu;
use penumbra_frame::profile::{median, FrameTimings, Profile};
use penumbra_passes::scene::{Camera, Scene};
use penumbra_passes::shadow::ShadowFilter;
use penumbra_passes::{RenderSettings, Renderer};
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::Path;

/// The light counts measured.
pub const LIGHT_COUNTS: [usize; 5] = [1, 4, 16, 64, 256];

/// Untimed frames before the timed ones (the first draws every tile).
pub(super) const WARMUP_FRAMES: u32 = 2;

/// Meters the moving camera strafes per frame.
const STRAFE_PER_FRAME: f32 = 0.05;

/// The pass groups reported, by name prefix.
const GROUPS: [(&str, &str); 6] = [
    ("gbuffer", "gbuffer"),
    ("light_lists", "light_lists"),
    ("tiles", "shadow.light"),
    ("resolve", "shadow.resolve"),
    ("lighting", "lighting"),
    ("ao", "ao."),
];

/// One measured configuration.
#[derive(Debug, Clone)]
pub struct Row {
    /// Lights in the scene.
    pub lights: usize,
    /// `defaults` (lists and cache) or `baseline` (neither).
    pub mode: &'static str,
    /// Whether the camera moved every frame.
    pub moving: bool,
    /// Median GPU frame time, ms.
    pub frame_ms: f64,
    /// Median GPU time per pass group of [`GROUPS`], ms.
    pub groups: Vec<f64>,
    /// Mean tiles drawn per timed frame.
    pub tiles_drawn: f64,
    /// Shadow views of the frame.
    pub views: usize,
}

impl Row {
    fn group(&self, name: &str) -> f64 {
        GROUPS
            .iter()
            .position(|(n, _)| *n == name)
            .map_or(0.0, |i| self.groups[i])
    }

    /// Resolve plus lighting, ms.
    pub fn resolve_and_lighting(&self) -> f64 {
        self.group("resolve") + self.group("lighting")
    }
}

/// `plaza` with only its `count` lights nearest the centre.
fn plaza_with(count: usize) -> Result<Scene> {
    let mut scene = Scene::builtin("plaza").context("loading plaza")?;
    let distance = |l: &penumbra_passes::scene::Light| match l.kind {
        penumbra_passes::scene::LightKind::Spot { position, .. }
        | penumbra_passes::scene::LightKind::Point { position, .. } => position.length(),
        penumbra_passes::scene::LightKind::Directional { .. } => 0.0,
    };
    scene
        .lights
        .sort_by(|a, b| distance(a).total_cmp(&distance(b)));
    scene.lights.truncate(count);
    Ok(scene)
}

/// Median over frames of the summed GPU time of the passes whose name
/// starts with `prefix` (frames where none ran count as zero).
fn group_median(frames: &[FrameTimings], prefix: &str) -> f64 {
    let mut sums: Vec<f64> = frames
        .iter()
        .map(|f| {
            f.passes
                .iter()
                .filter(|p| p.name.starts_with(prefix) && !p.name.ends_with(".floor"))
                .filter_map(|p| p.gpu_ms)
                .sum::<f64>()
                + 0.0 // an empty sum is -0.0
        })
        .collect();
    median(&mut sums).unwrap_or(0.0)
}

/// Median frame and pass-group times of some frames ([`medians`]).
#[derive(Debug, Clone)]
pub(super) struct Timed {
    /// Median GPU frame time, ms.
    pub frame_ms: f64,
    /// Median CPU time per frame (graph build, recording, submission), ms.
    pub cpu_ms: f64,
    /// Median GPU time per pass group, in the order of the groups asked for, ms.
    pub groups: Vec<f64>,
}

/// Renders `warmup` untimed frames, then `frames` timed ones, frame `i`
/// (counted from the first warm-up frame) seen by `camera_at(i)`; `each`
/// sees the renderer after every timed frame is submitted. Returns the
/// timed frames' timings (the renderer's profile is left empty).
pub(super) fn time_frames(
    renderer: &mut Renderer,
    settings: &RenderSettings,
    (warmup, frames): (u32, u32),
    camera_at: impl Fn(u32) -> Camera,
    mut each: impl FnMut(&Renderer),
) -> Result<Vec<FrameTimings>> {
    for i in 0..warmup {
        renderer.render(&camera_at(i), settings, &[])?;
    }
    renderer.finish()?;
    renderer.executor_mut().clear_profile();
    for i in 0..frames {
        renderer.render(&camera_at(warmup + i), settings, &[])?;
        each(renderer);
    }
    renderer.finish()?;
    let timings = renderer.executor().profile().frames;
    renderer.executor_mut().clear_profile();
    Ok(timings)
}

/// Medians over `frames`: the GPU frame, the CPU frame and the GPU time
/// of each group of `groups` (name, pass name prefix).
pub(super) fn medians(frames: &[FrameTimings], groups: &[(&str, &str)]) -> Timed {
    let profile = Profile::new(frames.to_vec());
    let mut cpu: Vec<f64> = frames.iter().map(|f| f.cpu_total_ms).collect();
    Timed {
        frame_ms: profile.gpu_frame_ms_median().unwrap_or(0.0),
        cpu_ms: median(&mut cpu).unwrap_or(0.0),
        groups: groups
            .iter()
            .map(|(_, prefix)| group_median(frames, prefix))
            .collect(),
    }
}

/// Renders and times one configuration.
fn measure(
    gpu: &Gpu,
    scene: &Scene,
    settings: &RenderSettings,
    moving: bool,
    frames: u32,
) -> Result<Row> {
    let mut renderer = Renderer::new(gpu, scene)?;
    renderer.prepare(settings)?;
    let start = scene
        .cameras
        .first()
        .cloned()
        .unwrap_or_else(|| Camera::framing(&scene.bounds()));
    let camera_at = |frame: u32| {
        let mut c = start.clone();
        if moving {
            c.position += Vec3::X * STRAFE_PER_FRAME * frame as f32;
        }
        c
    };
    let mut drawn = 0usize;
    let mut views = 0usize;
    let timings = time_frames(
        &mut renderer,
        settings,
        (WARMUP_FRAMES, frames),
        camera_at,
        |r| {
            drawn += r.shadow_stats().tiles_rendered;
            views = r.shadow_stats().tiles.len();
        },
    )?;
    let timed = medians(&timings, &GROUPS);
    Ok(Row {
        lights: scene.lights.len(),
        mode: if settings.light_lists {
            "defaults"
        } else {
            "baseline"
        },
        moving,
        frame_ms: timed.frame_ms,
        groups: timed.groups,
        tiles_drawn: drawn as f64 / frames.max(1) as f64,
        views,
    })
}

/// The command line's defaults at `size`: PCSS 16/16 shadows and
/// hemisphere AO, so frames are what `render` draws.
pub(super) fn command_line_settings(size: (u32, u32)) -> RenderSettings {
    let mut settings = RenderSettings {
        width: size.0,
        height: size.1,
        ..RenderSettings::default()
    };
    settings.shadows.filter = ShadowFilter::Pcss {
        blocker_taps: 16,
        filter_taps: 16,
        adaptive: false,
    };
    settings.ao.method = penumbra_passes::settings::AoMethod::Hemisphere;
    settings
}

/// Runs the light-count scaling study at `size` with `frames` timed frames
/// per configuration and writes its CSV, markdown and chart into `out`.
pub fn lights(gpu: &Gpu, out: &Path, size: (u32, u32), frames: u32) -> Result<Vec<Row>> {
    let mut rows = Vec::new();
    for count in LIGHT_COUNTS {
        let scene = plaza_with(count)?;
        for defaults in [true, false] {
            let mut settings = command_line_settings(size);
            settings.light_lists = defaults;
            settings.shadows.cache_tiles = defaults;
            for moving in [false, true] {
                let row = measure(gpu, &scene, &settings, moving, frames)?;
                eprintln!(
                    "penumbra: scaling: {count:>3} lights, {}, camera {}: frame {:.1} ms, resolve + lighting {:.1} ms, {:.1} of {} tiles drawn per frame",
                    row.mode,
                    if moving { "moving" } else { "still" },
                    row.frame_ms,
                    row.resolve_and_lighting(),
                    row.tiles_drawn,
                    row.views,
                );
                rows.push(row);
            }
        }
    }
    let write = |name: &str, text: String| {
        let path = out.join(name);
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))
    };
    write("scaling-lights.csv", csv(&rows))?;
    write("scaling-lights.md", markdown(&rows, size, frames))?;
    let chart = out.join("scaling-lights.png");
    draw(&chart, &rows, super::charts::font_available())
        .map_err(|e| anyhow::anyhow!("drawing {}: {e}", chart.display()))?;
    Ok(rows)
}

/// The rows as CSV, one line per configuration.
pub fn csv(rows: &[Row]) -> String {
    let mut text = String::from("lights,mode,camera,frame_ms");
    for (name, _) in GROUPS {
        let _ = write!(text, ",{name}_ms");
    }
    text.push_str(",tiles_drawn,views\n");
    for r in rows {
        let _ = write!(
            text,
            "{},{},{},{:.3}",
            r.lights,
            r.mode,
            if r.moving { "moving" } else { "still" },
            r.frame_ms
        );
        for g in &r.groups {
            let _ = write!(text, ",{g:.3}");
        }
        let _ = writeln!(text, ",{:.2},{}", r.tiles_drawn, r.views);
    }
    text
}

/// The rows as a markdown table, with the growth of resolve + lighting
/// from the fewest to the most lights per mode and camera.
pub fn markdown(rows: &[Row], size: (u32, u32), frames: u32) -> String {
    let mut text = format!(
        "# Light-count scaling on `plaza` ({}x{}, PCSS 16/16, hemisphere AO; medians of {frames} frames after {WARMUP_FRAMES})\n\n",
        size.0, size.1
    );
    text.push_str("| lights | mode | camera | frame ms | resolve + lighting ms |");
    for (name, _) in GROUPS {
        let _ = write!(text, " {name} ms |");
    }
    text.push_str(" tiles drawn / views |\n|---|---|---|---|---|");
    text.push_str(&"---|".repeat(GROUPS.len() + 1));
    text.push('\n');
    for r in rows {
        let _ = write!(
            text,
            "| {} | {} | {} | {:.1} | {:.1} |",
            r.lights,
            r.mode,
            if r.moving { "moving" } else { "still" },
            r.frame_ms,
            r.resolve_and_lighting()
        );
        for g in &r.groups {
            let _ = write!(text, " {g:.1} |");
        }
        let _ = writeln!(text, " {:.1} / {} |", r.tiles_drawn, r.views);
    }
    text.push('\n');
    for mode in ["defaults", "baseline"] {
        for moving in [false, true] {
            let series: Vec<&Row> = rows
                .iter()
                .filter(|r| r.mode == mode && r.moving == moving)
                .collect();
            if let (Some(first), Some(last)) = (series.first(), series.last()) {
                let _ = writeln!(
                    text,
                    "- {mode}, camera {}: resolve + lighting {:.1} → {:.1} ms from {} to {} lights ({:.2}×); frame {:.1} → {:.1} ms ({:.2}×)",
                    if moving { "moving" } else { "still" },
                    first.resolve_and_lighting(),
                    last.resolve_and_lighting(),
                    first.lights,
                    last.lights,
                    last.resolve_and_lighting() / first.resolve_and_lighting().max(1e-9),
                    first.frame_ms,
                    last.frame_ms,
                    last.frame_ms / first.frame_ms.max(1e-9),
                );
            }
        }
    }
    text
}

/// One line of a [`log_log_chart`].
#[derive(Debug, Clone)]
pub(super) struct Line {
    /// Legend entry; `None` draws the line without one.
    pub label: Option<String>,
    /// Colour.
    pub colour: RGBColor,
    /// Stroke width in pixels.
    pub width: u32,
    /// (x, y) points, in drawing order; y values at or below zero are
    /// drawn at the chart's floor.
    pub points: Vec<(f64, f64)>,
}

/// Draws `lines` on logarithmic x and y axes into the PNG at `path`, with
/// `title`, the axes named `x_desc` and `y_desc` and a legend in the upper
/// left when `text` (a font is available). The y axis reaches `headroom`
/// times the largest value, which leaves the legend room above the lines.
pub(super) fn log_log_chart(
    path: &Path,
    (title, x_desc, y_desc): (&str, &str, &str),
    lines: &[Line],
    headroom: f64,
    text: bool,
) -> Result<(), Box<dyn std::error::Error>> {
    let (w, h) = super::charts::SIZE;
    let mut buffer = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (w, h)).into_drawing_area();
        root.fill(&WHITE)?;
        let points = || lines.iter().flat_map(|l| l.points.iter().copied());
        let max_y = points().map(|p| p.1).fold(1.0, f64::max) * headroom;
        let min_y = points()
            .map(|p| p.1)
            .filter(|v| *v > 0.0)
            .fold(max_y, f64::min)
            * 0.7;
        let max_x = points().map(|p| p.0).fold(1.0, f64::max) * 1.3;
        let min_x = points()
            .map(|p| p.0)
            .filter(|v| *v > 0.0)
            .fold(max_x, f64::min)
            * 0.8;
        let mut builder = ChartBuilder::on(&root);
        builder.margin(20);
        if text {
            builder
                .caption(title, ("sans-serif", 24))
                .x_label_area_size(48)
                .y_label_area_size(72);
        }
        let mut chart = builder.build_cartesian_2d(
            (min_x..max_x).log_scale(),
            (min_y.max(0.01)..max_y).log_scale(),
        )?;
        let mut mesh = chart.configure_mesh();
        if text {
            mesh.x_desc(x_desc).y_desc(y_desc);
        }
        mesh.draw()?;
        for line in lines {
            let points: Vec<(f64, f64)> = line
                .points
                .iter()
                .map(|&(x, y)| (x, y.max(min_y)))
                .collect();
            let style = line.colour.stroke_width(line.width);
            let series = chart.draw_series(LineSeries::new(points, style))?;
            if let (true, Some(label)) = (text, &line.label) {
                series
                    .label(label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
            }
        }
        if text {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .position(SeriesLabelPosition::UpperLeft)
                .draw()?;
        }
        root.present()?;
    }
    image::save_buffer(path, &buffer, w, h, image::ExtendedColorType::Rgb8)?;
    Ok(())
}

/// Time against light count, both logarithmic: frame and resolve +
/// lighting per mode, camera still (solid) and moving (thin).
fn draw(path: &Path, rows: &[Row], text: bool) -> Result<(), Box<dyn std::error::Error>> {
    let colours = [
        ("defaults", "frame", RGBColor(40, 90, 170)),
        ("defaults", "resolve + lighting", RGBColor(60, 160, 90)),
        ("baseline", "frame", RGBColor(200, 40, 40)),
        ("baseline", "resolve + lighting", RGBColor(230, 140, 30)),
    ];
    let mut lines = Vec::new();
    for (mode, what, colour) in colours {
        for moving in [false, true] {
            let points = rows
                .iter()
                .filter(|r| r.mode == mode && r.moving == moving)
                .map(|r| {
                    let ms = if what == "frame" {
                        r.frame_ms
                    } else {
                        r.resolve_and_lighting()
                    };
                    (r.lights as f64, ms)
                })
                .collect();
            lines.push(Line {
                label: (!moving).then(|| format!("{mode}: {what}")),
                colour,
                width: if moving { 1 } else { 3 },
                points,
            });
        }
    }
    log_log_chart(
        path,
        ("Cost against lights (plaza)", "lights", "GPU ms (median)"),
        &lines,
        1.5,
        text,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plaza_subsets_keep_the_nearest_lights() {
        let all = plaza_with(256).unwrap();
        assert_eq!(all.lights.len(), 256);
        let four = plaza_with(4).unwrap();
        assert_eq!(four.lights.len(), 4);
        assert_eq!(plaza_with(1).unwrap().lights.len(), 1);
    }

    #[test]
    fn tables_have_a_line_per_row() {
        let row = Row {
            lights: 4,
            mode: "defaults",
            moving: true,
            frame_ms: 10.0,
            groups: vec![1.0; GROUPS.len()],
            tiles_drawn: 0.5,
            views: 4,
        };
        let csv = csv(&[row.clone(), row.clone()]);
        assert_eq!(csv.lines().count(), 3);
        assert!(csv
            .lines()
            .nth(1)
            .unwrap()
            .starts_with("4,defaults,moving,10.000"));
        let md = markdown(&[row], (64, 32), 3);
        assert!(
            md.contains("| 4 | defaults | moving | 10.0 | 2.0 |"),
            "{md}"
        );
    }
}
