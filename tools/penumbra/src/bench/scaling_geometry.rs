//! Cost as the geometry grows (`penumbra bench --scaling geometry`,
//! issue 17): one scene (`--scenes`, `bench` by default, seen by its
//! `--camera`) instanced [`DEFAULT_COPIES`] times (`--copies`), in
//! two layouts ([`Layout`]):
//!
//! - **in view**: the copies side by side in a square grid in x/z, the
//!   camera turned as the scene's but moved to frame the grid, every copy
//!   inside its frustum (at 1× too, so that at the square counts 1, 4, 16,
//!   64 the grid covers about the same pixels and the per-pixel passes
//!   cost about the same);
//! - **out of view**: the original where it is, seen by the scene's camera
//!   as at 1×, and the other copies in a grid behind the camera (every
//!   corner of every copy behind the eye, so outside the frustum whatever
//!   its field of view): the frame should cost about what 1× costs. The
//!   copies still widen the scene's bounds, which the cascades' range is
//!   clamped to, so the cascades may stretch further and draw more of the
//!   original: the *shadow triangles* column shows it.
//!
//! Each is rendered with the renderer's default culling (on the device,
//! `RenderSettings::device_culling`: frustum, facing away and, with
//! `occlusion_culling`, occlusion in two phases) and with the CPU path
//! (frustum only, one draw per cluster). The lights stay as the scene has
//! them: directional lights shine on every copy, point and spot lights
//! stay with the original copy only, so the number of lights does not grow
//! with the copies (that is `--scaling lights`).
//!
//! Settings: the command line's PCSS 16/16 shadows, but with ambient
//! occlusion off (its cost is per pixel, the same at any triangle count,
//! and at benchmark sizes it would hide the geometry's share) and cached
//! shadow tiles off (with a still camera every cascade would be reused
//! and the shadow passes' geometry cost would not show; off, every tile is
//! drawn every frame, as when the camera moves).
//!
//! Per configuration: the median GPU frame time and CPU frame time, the
//! median of each pass group's GPU time, what the G-buffer drew in the
//! last frame ([`penumbra_passes::gbuffer::GeometryStats`]) and the
//! triangles the shadow planner culled into the tiles. Written as
//! `scaling-geometry.csv`, `scaling-geometry.md` (also printed) and
//! `scaling-geometry.png` (time against triangles, log-log).

use super::scaling::{self, Line};
use anyhow::{bail, Context, Result};
use glam::Vec3;
use penumbra_device::Gpu;
use penumbra_frame::profile::FrameTimings;
use penumbra_passes::gbuffer::GeometryStats;
use penumbra_passes::scene::{Aabb, Camera, Mesh, Projection, Scene};
use penumbra_passes::{RenderSettings, Renderer};
use plotters::style::RGBColor;
use std::fmt::Write as _;
use std::path::Path;

/// The copy counts measured unless `--copies` says otherwise.
pub const DEFAULT_COPIES: [usize; 4] = [1, 4, 16, 64];

/// Most copies `--copies` accepts (each is a full copy of the scene's
/// vertices in memory and on the device).
pub const MAX_COPIES: usize = 1024;

/// Space between neighbouring copies, as a fraction of the scene's
/// footprint.
const GAP: f32 = 0.05;

/// Margin of the in-view camera's fit: the grid's extent is enlarged by
/// this factor before the camera is placed to see it.
const FIT_MARGIN: f32 = 1.05;

/// The pass groups reported, by name prefix.
const GROUPS: [(&str, &str); 6] = [
    // Both G-buffer passes when occlusion culling splits it in two.
    ("gbuffer", "gbuffer"),
    // Both culling phases, and the depth pyramid between them.
    ("cluster_cull", "cluster_cull"),
    ("depth_pyramid", "depth_pyramid"),
    ("tiles", "shadow.light"),
    ("resolve", "shadow.resolve"),
    ("lighting", "lighting"),
];

/// Where the copies go.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// Side by side, all inside the view of a camera that frames them.
    InView,
    /// The original in view, the other copies behind the camera.
    OutOfView,
}

impl Layout {
    /// Both layouts, in table order.
    pub const ALL: [Layout; 2] = [Layout::InView, Layout::OutOfView];

    /// The name used in the tables.
    pub fn name(self) -> &'static str {
        match self {
            Layout::InView => "in view",
            Layout::OutOfView => "out of view",
        }
    }
}

/// A scene instanced for one configuration, with the camera that sees it.
#[derive(Debug, Clone)]
pub struct Instanced {
    /// The copies' meshes (copy 0 first, in the original's mesh order),
    /// the original's materials, lights and cameras.
    pub scene: Scene,
    /// The camera to render with.
    pub camera: Camera,
}

/// `mesh` moved by `offset`, named as copy `copy`.
fn translated(mesh: &Mesh, offset: Vec3, copy: usize) -> Mesh {
    Mesh {
        name: format!("{} (copy {copy})", mesh.name),
        positions: mesh.positions.iter().map(|p| *p + offset).collect(),
        // Rounding is monotonic, so the moved bounds are exactly the bounds
        // of the moved positions.
        bounds: Aabb {
            min: mesh.bounds.min + offset,
            max: mesh.bounds.max + offset,
        },
        ..mesh.clone()
    }
}

/// `scene` with one copy per offset (the first is usually zero: the
/// original in place).
fn with_copies(scene: &Scene, offsets: &[Vec3]) -> Scene {
    let meshes = offsets
        .iter()
        .enumerate()
        .flat_map(|(copy, &offset)| {
            scene
                .meshes
                .iter()
                .map(move |m| translated(m, offset, copy))
        })
        .collect();
    Scene {
        name: format!("{} x{}", scene.name, offsets.len()),
        meshes,
        ..scene.clone()
    }
}

/// The eight corners of `b`.
fn corners(b: &Aabb) -> [Vec3; 8] {
    std::array::from_fn(|i| {
        Vec3::new(
            if i & 1 == 0 { b.min.x } else { b.max.x },
            if i & 2 == 0 { b.min.y } else { b.max.y },
            if i & 4 == 0 { b.min.z } else { b.max.z },
        )
    })
}

/// `camera`, turned as it is, moved so that it sees all of `bounds`
/// (enlarged by [`FIT_MARGIN`] about its centre) in an image of `aspect`,
/// with its far plane (when it has one) beyond the farthest corner.
fn fitted(camera: &Camera, bounds: &Aabb, aspect: f32) -> Camera {
    let (right, up, forward) = (
        camera.rotation * Vec3::X,
        camera.rotation * Vec3::Y,
        camera.forward(),
    );
    let centre = bounds.center();
    // Corners relative to the centre, in the camera's axes, enlarged.
    let local: Vec<Vec3> = corners(bounds)
        .iter()
        .map(|&p| {
            let q = p - centre;
            Vec3::new(
                q.dot(right) * FIT_MARGIN,
                q.dot(up) * FIT_MARGIN,
                q.dot(forward),
            )
        })
        .collect();
    let mut camera = camera.clone();
    match &mut camera.projection {
        Projection::Perspective {
            yfov, znear, zfar, ..
        } => {
            let ty = (*yfov * 0.5).tan();
            let tx = ty * aspect;
            // The eye at centre - forward·d sees a point at depth d + z
            // when |x| <= (d + z)·tx and |y| <= (d + z)·ty.
            let d = local
                .iter()
                .map(|c| (c.x.abs() / tx).max(c.y.abs() / ty).max(*znear) - c.z)
                .fold(0.0f32, f32::max);
            camera.position = centre - forward * d;
            if let Some(far) = zfar {
                let farthest = local.iter().map(|c| d + c.z).fold(0.0f32, f32::max);
                *far = far.max(farthest * 1.1);
            }
        }
        Projection::Orthographic {
            xmag,
            ymag,
            znear,
            zfar,
        } => {
            let half_w = local.iter().map(|c| c.x.abs()).fold(0.0f32, f32::max);
            let half_h = local.iter().map(|c| c.y.abs()).fold(0.0f32, f32::max);
            let depth = local.iter().map(|c| c.z.abs()).fold(0.0f32, f32::max);
            // The image's aspect decides the width from `ymag`.
            *ymag = half_h.max(half_w / aspect);
            *xmag = *ymag * aspect;
            let d = depth + *znear + 1.0;
            camera.position = centre - forward * d;
            *zfar = zfar.max(d + depth + 1.0);
        }
    }
    camera
}

/// Side of the smallest square grid with `n` cells.
fn grid_side(n: usize) -> usize {
    (1..).find(|s| s * s >= n).unwrap_or(1)
}

/// `scene`, as `camera` sees it in an image of `aspect`, made of `copies`
/// copies laid out as `layout` says (see the module's docs); with the
/// camera to render them with. `copies` of 0 counts as 1.
pub fn instance(
    scene: &Scene,
    camera: &Camera,
    copies: usize,
    layout: Layout,
    aspect: f32,
) -> Instanced {
    let copies = copies.max(1);
    let bounds = scene.bounds();
    let size = bounds.size().max(Vec3::splat(1e-3));
    match layout {
        Layout::InView => {
            let side = grid_side(copies);
            let step = Vec3::new(size.x, 0.0, size.z) * (1.0 + GAP);
            let offsets: Vec<Vec3> = (0..copies)
                .map(|i| Vec3::new((i % side) as f32 * step.x, 0.0, (i / side) as f32 * step.z))
                .collect();
            let scene = with_copies(scene, &offsets);
            let camera = fitted(camera, &scene.bounds(), aspect);
            Instanced { scene, camera }
        }
        Layout::OutOfView if copies == 1 => Instanced {
            scene: with_copies(scene, &[Vec3::ZERO]),
            camera: camera.clone(),
        },
        Layout::OutOfView => {
            let forward = camera.forward();
            // Backwards along the ground, the columns across it; straight
            // back and along the camera's right when it looks steeply up
            // or down.
            let level = Vec3::new(-forward.x, 0.0, -forward.z);
            let (back, across) = if level.length() > 0.3 {
                let back = level.normalize();
                (back, Vec3::Y.cross(back).normalize())
            } else {
                (-forward, camera.rotation * Vec3::X)
            };
            // Neighbours `step` apart (along `back`, `across` or both) are
            // farther apart than size.x + size.y + size.z in the L1 norm,
            // so their boxes are apart along some axis.
            let step = (size.x + size.y + size.z) * (1.0 + GAP);
            // How far back a copy must go for its nearest corner to be
            // behind the eye (`back` points against `forward`, `across` is
            // square to it), plus half a cell; and at least a cell, so
            // that it is apart from the original.
            let ahead = corners(&bounds)
                .iter()
                .map(|&p| (p - camera.position).dot(forward))
                .fold(f32::NEG_INFINITY, f32::max);
            let start = (ahead.max(0.0) / -back.dot(forward) + 0.5 * step).max(step);
            let side = grid_side(copies - 1);
            let centre = (side as f32 - 1.0) * 0.5;
            let offsets: Vec<Vec3> = std::iter::once(Vec3::ZERO)
                .chain((0..copies - 1).map(|j| {
                    let (column, row) = ((j % side) as f32, (j / side) as f32);
                    back * (start + row * step) + across * ((column - centre) * step)
                }))
                .collect();
            Instanced {
                scene: with_copies(scene, &offsets),
                camera: camera.clone(),
            }
        }
    }
}

/// One measured configuration.
#[derive(Debug, Clone)]
pub struct Row {
    /// Copies of the scene.
    pub copies: usize,
    /// Triangles in the instanced scene.
    pub triangles: usize,
    /// Where the copies are.
    pub layout: Layout,
    /// Whether device culling was asked for (`false`: the CPU path).
    pub device: bool,
    /// Median GPU frame time, ms.
    pub frame_ms: f64,
    /// Median CPU frame time (graph, recording, submission), ms.
    pub cpu_ms: f64,
    /// Median GPU time per pass group of [`GROUPS`], ms.
    pub groups: Vec<f64>,
    /// What the G-buffer drew in the last timed frame.
    pub stats: GeometryStats,
    /// Triangles the shadow planner culled into the tiles drawn in the
    /// last timed frame (its CPU cluster test, on both paths).
    pub shadow_triangles: u64,
    /// Shadow tiles drawn in the last timed frame.
    pub tiles: usize,
}

impl Row {
    /// The culling mode's name: `device` or `cpu`.
    pub fn mode(&self) -> &'static str {
        if self.device {
            "device"
        } else {
            "cpu"
        }
    }

    /// Median GPU time of the device's culling: both phases and the depth
    /// pyramid, ms.
    pub fn culling_ms(&self) -> f64 {
        self.group("cluster_cull") + self.group("depth_pyramid")
    }

    /// Median GPU time of pass group `name` of [`GROUPS`], ms.
    pub fn group(&self, name: &str) -> f64 {
        GROUPS
            .iter()
            .position(|(n, _)| *n == name)
            .map_or(0.0, |i| self.groups[i])
    }
}

/// What `--scaling geometry` measures.
#[derive(Debug, Clone)]
pub struct Study<'a> {
    /// The scene's name (built-in or path), for the tables.
    pub name: &'a str,
    /// The scene.
    pub scene: &'a Scene,
    /// The camera of its 1× frame.
    pub camera: &'a Camera,
    /// Copy counts, increasing, starting at 1.
    pub copies: &'a [usize],
    /// Image size.
    pub size: (u32, u32),
    /// Timed frames per configuration.
    pub frames: u32,
    /// Rounds the timed frames are split into, each over every
    /// configuration (1..=`frames`).
    pub rounds: u32,
}

/// The study's render settings at `size`, culling on the device or not.
fn settings(size: (u32, u32), device: bool) -> RenderSettings {
    let mut settings = scaling::command_line_settings(size);
    settings.ao.method = penumbra_passes::settings::AoMethod::Off;
    settings.shadows.cache_tiles = false;
    settings.device_culling = device;
    settings
}

/// The copy counts to measure: `copies` sorted, without repeats, with 1
/// (the ratios' baseline) added when missing.
pub fn copy_counts(copies: &[usize]) -> Result<Vec<usize>> {
    if let Some(c) = copies.iter().find(|c| !(1..=MAX_COPIES).contains(*c)) {
        bail!("--copies {c} must be 1..={MAX_COPIES}");
    }
    let mut counts: Vec<usize> = copies.iter().copied().chain([1]).collect();
    counts.sort_unstable();
    counts.dedup();
    Ok(counts)
}

/// One instanced scene being timed, with its renderer.
struct Prepared {
    copies: usize,
    layout: Layout,
    instanced: Instanced,
    renderer: Renderer,
}

/// What one configuration has kept: its timed frames so far and what its
/// latest frame drew.
#[derive(Default)]
struct Kept {
    frames: Vec<FrameTimings>,
    stats: GeometryStats,
    shadow_triangles: u64,
    tiles: usize,
}

/// Runs the study: every copy count, layout and culling mode, timed in
/// `study.rounds` rounds over all of them (a machine's changing load then
/// falls on every configuration alike), then writes its CSV, markdown
/// (also printed) and chart into `out`.
pub fn geometry(gpu: &Gpu, out: &Path, study: &Study) -> Result<Vec<Row>> {
    let aspect = study.size.0 as f32 / study.size.1 as f32;
    let mut prepared = Vec::new();
    for &copies in study.copies {
        for layout in Layout::ALL {
            let instanced = instance(study.scene, study.camera, copies, layout, aspect);
            let mut renderer = Renderer::new(gpu, &instanced.scene)
                .with_context(|| format!("preparing {copies} copies ({})", layout.name()))?;
            for device in [true, false] {
                renderer.prepare(&settings(study.size, device))?;
            }
            prepared.push(Prepared {
                copies,
                layout,
                instanced,
                renderer,
            });
        }
    }
    let mut kept: Vec<[Kept; 2]> = prepared.iter().map(|_| Default::default()).collect();
    for round in 0..study.rounds {
        let warmup = if round == 0 {
            scaling::WARMUP_FRAMES
        } else {
            1
        };
        let frames = super::measure::frames_in_round(study.frames, study.rounds, round);
        for (p, kept) in prepared.iter_mut().zip(&mut kept) {
            for (device, kept) in [true, false].into_iter().zip(kept) {
                let settings = settings(study.size, device);
                // Tiles sized as in a run of their own.
                p.renderer.reset_shadow_history();
                let camera = &p.instanced.camera;
                let timings = scaling::time_frames(
                    &mut p.renderer,
                    &settings,
                    (warmup, frames),
                    |_| camera.clone(),
                    |_| {},
                )
                .with_context(|| {
                    format!(
                        "timing {} copies ({}, {} culling)",
                        p.copies,
                        p.layout.name(),
                        if device { "device" } else { "cpu" }
                    )
                })?;
                kept.frames.extend(timings);
                kept.stats = p.renderer.geometry_stats();
                let drawn = p
                    .renderer
                    .shadow_stats()
                    .tiles
                    .iter()
                    .filter(|t| t.rendered);
                kept.shadow_triangles = drawn.clone().map(|t| t.triangles).sum();
                kept.tiles = drawn.count();
            }
        }
    }
    let mut rows = Vec::new();
    for (p, kept) in prepared.iter().zip(&kept) {
        for (device, kept) in [true, false].into_iter().zip(kept) {
            let timed = scaling::medians(&kept.frames, &GROUPS);
            let row = Row {
                copies: p.copies,
                triangles: p.instanced.scene.triangle_count(),
                layout: p.layout,
                device,
                frame_ms: timed.frame_ms,
                cpu_ms: timed.cpu_ms,
                groups: timed.groups,
                stats: kept.stats,
                shadow_triangles: kept.shadow_triangles,
                tiles: kept.tiles,
            };
            if device && !row.stats.device_culled {
                eprintln!("penumbra: scaling: this device cannot cull on the device; the `device` rows ran the CPU path");
            }
            eprintln!(
                "penumbra: scaling: {:>4} copies ({:>9} triangles), {:<11}, {:<6}: frame {:.1} ms, gbuffer {:.1} ms, {} of {} clusters drawn, {} draw calls",
                row.copies,
                row.triangles,
                row.layout.name(),
                row.mode(),
                row.frame_ms,
                row.group("gbuffer"),
                row.stats.draws,
                row.stats.clusters,
                row.stats.draw_calls,
            );
            rows.push(row);
        }
    }
    let write = |name: &str, text: &str| {
        let path = out.join(name);
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))
    };
    let table = markdown(&rows, study);
    write("scaling-geometry.csv", &csv(&rows))?;
    write("scaling-geometry.md", &table)?;
    print!("{table}");
    let chart = out.join("scaling-geometry.png");
    draw(&chart, &rows, study.name, super::charts::font_available())
        .map_err(|e| anyhow::anyhow!("drawing {}: {e}", chart.display()))?;
    Ok(rows)
}

/// One row's values, times to `decimals` places: the columns of both
/// tables (the markdown leaves out the tile count and the culling flag).
fn cells(r: &Row, decimals: usize) -> Vec<String> {
    let ms = |v: f64| format!("{v:.decimals$}");
    let s = &r.stats;
    let mut cells = vec![
        r.copies.to_string(),
        r.triangles.to_string(),
        r.layout.name().to_string(),
        r.mode().to_string(),
        ms(r.frame_ms),
        ms(r.cpu_ms),
    ];
    cells.extend(r.groups.iter().map(|&g| ms(g)));
    cells.extend(
        [
            s.clusters,
            s.draws,
            s.triangles as usize,
            s.draw_calls,
            s.outside,
            s.facing_away,
            s.occluded,
        ]
        .map(|n| n.to_string()),
    );
    cells
}

/// The rows as CSV, one line per configuration.
pub fn csv(rows: &[Row]) -> String {
    let mut text = String::from("copies,triangles,layout,culling,frame_ms,cpu_ms");
    for (name, _) in GROUPS {
        let _ = write!(text, ",{name}_ms");
    }
    text.push_str(",clusters,clusters_drawn,triangles_drawn,draw_calls,outside,facing_away,occluded,device_culled,shadow_triangles,shadow_tiles\n");
    for r in rows {
        let _ = writeln!(
            text,
            "{},{},{},{}",
            cells(r, 3).join(","),
            r.stats.device_culled,
            r.shadow_triangles,
            r.tiles
        );
    }
    text
}

/// `a / b`, or `-` when `b` is not positive.
fn ratio(a: f64, b: f64) -> String {
    if b > 0.0 {
        format!("{:.2}×", a / b)
    } else {
        "-".to_string()
    }
}

/// The rows as a markdown table, with what its columns mean and the
/// ratios that matter: out-of-view frames against 1×, device against CPU
/// G-buffer, draw calls.
pub fn markdown(rows: &[Row], study: &Study) -> String {
    let mut text = format!(
        "# Geometry scaling on `{}` ({}x{}, PCSS 16/16, AO off, shadow tiles redrawn every frame; medians of {} frames after {}, in {} round(s) over all configurations)\n\n",
        study.name,
        study.size.0,
        study.size.1,
        study.frames,
        scaling::WARMUP_FRAMES,
        study.rounds,
    );
    text.push_str("| copies | triangles | layout | culling | frame ms | cpu ms |");
    for (name, _) in GROUPS {
        let _ = write!(text, " {name} ms |");
    }
    text.push_str(" clusters | drawn | triangles drawn | draw calls | outside | facing away | occluded | shadow triangles |\n|");
    text.push_str(&"---|".repeat(6 + GROUPS.len() + 8));
    text.push('\n');
    for r in rows {
        let _ = writeln!(
            text,
            "| {} | {} |",
            cells(r, 1).join(" | "),
            r.shadow_triangles
        );
    }
    text.push_str(concat!(
        "\nColumns: *copies* of the scene and the *triangles* they hold; *layout*: side by side ",
        "with the camera moved to frame them all (*in view*; at 1× too, so its 1× is not the ",
        "scene's own view), or the original as its camera sees it and the others behind the ",
        "camera (*out of view*); *culling*: clusters culled on the device ",
        "and drawn indirectly, one draw per pipeline and G-buffer pass (*device*: the renderer's ",
        "defaults, frustum, facing and occlusion culling), or on the CPU against the frustum, one ",
        "draw per cluster (*cpu*); *frame ms*: median GPU time of the frame; *cpu ms*: median CPU time to ",
        "build, record and submit it; then the median GPU time of the G-buffer (both its passes ",
        "with occlusion culling), the device's cluster culling (both phases), the depth pyramid ",
        "between them, the shadow tiles (`shadow.light*`), the shadow resolve and the lighting \
         (0 where the resolve shades the pixels itself); ",
        "from the G-buffer's last frame: the scene's *clusters*, those *drawn*, the *triangles ",
        "drawn*, the *draw calls*, the clusters *outside* the camera's frustum, those *facing ",
        "away* from it (one-sided) and those *occluded* by what the first phase drew (the last ",
        "two culled on the device only); *shadow triangles*: what the shadow planner culled ",
        "into the tiles drawn.\n\n",
    ));
    let find = |copies: usize, layout: Layout, device: bool| {
        rows.iter()
            .find(|r| r.copies == copies && r.layout == layout && r.device == device)
    };
    text.push_str("Out-of-view frames against 1× (issue 17's target: at most 1.2×):\n\n");
    for device in [true, false] {
        let Some(one) = find(1, Layout::OutOfView, device) else {
            continue;
        };
        for r in rows
            .iter()
            .filter(|r| r.layout == Layout::OutOfView && r.device == device && r.copies > 1)
        {
            let verdict = if r.frame_ms <= 1.2 * one.frame_ms {
                "within"
            } else {
                "over"
            };
            let _ = writeln!(
                text,
                "- {}, {}× ({:.1} % outside the view): frame {:.1} ms against {:.1} ms, {} ({verdict} the target); G-buffer {}; shadow triangles {} against {}",
                r.mode(),
                r.copies,
                100.0 * (r.copies - 1) as f64 / r.copies as f64,
                r.frame_ms,
                one.frame_ms,
                ratio(r.frame_ms, one.frame_ms),
                ratio(r.group("gbuffer"), one.group("gbuffer")),
                r.shadow_triangles,
                one.shadow_triangles,
            );
        }
    }
    text.push_str("\nDevice against CPU culling, per configuration:\n\n");
    for r in rows.iter().filter(|r| r.device) {
        let Some(cpu) = find(r.copies, r.layout, false) else {
            continue;
        };
        let _ = writeln!(
            text,
            "- {}× {}: G-buffer {:.1} ms (+ {:.1} ms culling and depth pyramid) on the device, {:.1} ms on the CPU path (device / cpu, culling included: {}); frame {}; draw calls {} against {}; CPU frame {:.1} against {:.1} ms",
            r.copies,
            r.layout.name(),
            r.group("gbuffer"),
            r.culling_ms(),
            cpu.group("gbuffer"),
            ratio(r.group("gbuffer") + r.culling_ms(), cpu.group("gbuffer")),
            ratio(r.frame_ms, cpu.frame_ms),
            r.stats.draw_calls,
            cpu.stats.draw_calls,
            r.cpu_ms,
            cpu.cpu_ms,
        );
    }
    text
}

/// Frame (thick) and G-buffer (thin) time against triangles, log-log, one
/// colour per layout and culling mode.
fn draw(
    path: &Path,
    rows: &[Row],
    name: &str,
    text: bool,
) -> Result<(), Box<dyn std::error::Error>> {
    let colours = [
        (Layout::InView, true, RGBColor(40, 90, 170)),
        (Layout::InView, false, RGBColor(200, 40, 40)),
        (Layout::OutOfView, true, RGBColor(60, 160, 90)),
        (Layout::OutOfView, false, RGBColor(230, 140, 30)),
    ];
    let mut lines = Vec::new();
    for (layout, device, colour) in colours {
        let series: Vec<&Row> = rows
            .iter()
            .filter(|r| r.layout == layout && r.device == device)
            .collect();
        let mode = if device { "device" } else { "cpu" };
        for (what, width) in [("frame", 3), ("gbuffer", 1)] {
            lines.push(Line {
                label: Some(format!("{}, {mode}: {what}", layout.name())),
                colour,
                width,
                points: series
                    .iter()
                    .map(|r| {
                        let ms = if what == "frame" {
                            r.frame_ms
                        } else {
                            r.group("gbuffer")
                        };
                        (r.triangles as f64, ms)
                    })
                    .collect(),
            });
        }
    }
    scaling::log_log_chart(
        path,
        (
            &format!("Cost against triangles ({name})"),
            "triangles in the scene",
            "GPU ms (median)",
        ),
        &lines,
        // Eight legend entries: room for them above the lines.
        6.0,
        text,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Mat4;
    use penumbra_passes::shadow::views::aabb_in_view;

    /// The camera's world → clip matrix for an image of `aspect`.
    fn view_proj(camera: &Camera, aspect: f32) -> Mat4 {
        camera.projection_matrix(aspect) * camera.view_matrix()
    }

    fn bench() -> (Scene, Camera) {
        let scene = Scene::builtin("bench").unwrap();
        let camera = scene.cameras[0].clone();
        (scene, camera)
    }

    /// Whether every corner of `b` projects inside the clip volume.
    fn wholly_inside(view_proj: &Mat4, b: &Aabb) -> bool {
        corners(b).iter().all(|&p| {
            let c = *view_proj * p.extend(1.0);
            c.w > 0.0 && c.x.abs() <= c.w && c.y.abs() <= c.w && c.z >= 0.0 && c.z <= c.w
        })
    }

    #[test]
    fn triangle_counts_multiply() {
        let (scene, camera) = bench();
        for layout in Layout::ALL {
            for copies in [1, 4, 9, 16] {
                let i = instance(&scene, &camera, copies, layout, 16.0 / 9.0);
                assert_eq!(
                    i.scene.triangle_count(),
                    copies * scene.triangle_count(),
                    "{copies} copies, {layout:?}"
                );
                assert_eq!(i.scene.meshes.len(), copies * scene.meshes.len());
                assert_eq!(i.scene.lights, scene.lights);
                assert_eq!(i.scene.materials.len(), scene.materials.len());
                for m in &i.scene.meshes {
                    assert_eq!(m.bounds, Aabb::from_points(&m.positions), "{}", m.name);
                }
            }
        }
    }

    #[test]
    fn one_copy_is_the_scene_as_it_is() {
        let (scene, camera) = bench();
        for layout in Layout::ALL {
            let i = instance(&scene, &camera, 1, layout, 16.0 / 9.0);
            for (a, b) in i.scene.meshes.iter().zip(&scene.meshes) {
                assert_eq!(a.positions, b.positions);
            }
        }
        // Out of view, 1× is the scene as its camera sees it.
        let i = instance(&scene, &camera, 1, Layout::OutOfView, 16.0 / 9.0);
        assert_eq!(i.camera, camera);
    }

    #[test]
    fn out_of_view_copies_are_outside_the_frustum() {
        let (scene, _) = bench();
        let aspect = 16.0 / 9.0;
        for camera in &scene.cameras {
            let i = instance(&scene, camera, 64, Layout::OutOfView, aspect);
            assert_eq!(&i.camera, camera);
            let vp = view_proj(&i.camera, aspect);
            let n = scene.meshes.len();
            for (a, b) in i.scene.meshes[..n].iter().zip(&scene.meshes) {
                assert_eq!(a.positions, b.positions, "copy 0 is the original");
            }
            for m in &i.scene.meshes[n..] {
                assert!(
                    !aabb_in_view(&vp, m.bounds.min, m.bounds.max),
                    "{} is in the view of {}",
                    m.name,
                    camera.name
                );
            }
            // The copies do not overlap one another.
            let copy_bounds: Vec<Aabb> = i
                .scene
                .meshes
                .chunks(n)
                .map(|c| c.iter().fold(Aabb::EMPTY, |b, m| b.union(m.bounds)))
                .collect();
            for (a, x) in copy_bounds.iter().enumerate() {
                for y in &copy_bounds[a + 1..] {
                    assert!(
                        x.max.cmplt(y.min).any() || y.max.cmplt(x.min).any(),
                        "{x:?} overlaps {y:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn in_view_copies_are_all_inside_the_frustum() {
        let (scene, _) = bench();
        for aspect in [16.0 / 9.0, 0.5] {
            for camera in &scene.cameras {
                for copies in [1, 2, 4, 16, 64] {
                    let i = instance(&scene, camera, copies, Layout::InView, aspect);
                    assert_eq!(i.camera.rotation, camera.rotation);
                    let vp = view_proj(&i.camera, aspect);
                    for m in &i.scene.meshes {
                        assert!(
                            wholly_inside(&vp, &m.bounds),
                            "{} not wholly in the view of {} ({copies} copies)",
                            m.name,
                            camera.name
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn copy_counts_start_at_one_and_increase() {
        assert_eq!(copy_counts(&[16, 4, 4, 64]).unwrap(), vec![1, 4, 16, 64]);
        assert_eq!(copy_counts(&DEFAULT_COPIES).unwrap(), DEFAULT_COPIES);
        assert!(copy_counts(&[0]).is_err());
        assert!(copy_counts(&[MAX_COPIES + 1]).is_err());
    }

    #[test]
    fn tables_have_a_line_per_row() {
        let (scene, camera) = bench();
        let row = |copies: usize, layout: Layout, device: bool, frame_ms: f64| Row {
            copies,
            triangles: copies * 100,
            layout,
            device,
            frame_ms,
            cpu_ms: 1.0,
            groups: vec![1.0; GROUPS.len()],
            stats: GeometryStats {
                clusters: copies * 10,
                draws: 10,
                triangles: 1000,
                draw_calls: if device { 2 } else { 10 },
                outside: copies * 10 - 10,
                device_culled: device,
                ..GeometryStats::default()
            },
            shadow_triangles: 500,
            tiles: 4,
        };
        let rows = [
            row(1, Layout::OutOfView, true, 10.0),
            row(4, Layout::OutOfView, true, 11.0),
            row(1, Layout::OutOfView, false, 10.0),
            row(4, Layout::OutOfView, false, 13.0),
        ];
        let csv = csv(&rows);
        assert_eq!(csv.lines().count(), 5);
        assert!(
            csv.lines()
                .nth(2)
                .unwrap()
                .starts_with("4,400,out of view,device,11.000,1.000"),
            "{csv}"
        );
        let study = Study {
            name: "bench",
            scene: &scene,
            camera: &camera,
            copies: &[1, 4],
            size: (64, 32),
            frames: 3,
            rounds: 1,
        };
        let md = markdown(&rows, &study);
        assert!(
            md.contains("| 4 | 400 | out of view | device | 11.0 | 1.0 |"),
            "{md}"
        );
        assert!(md.contains("1.10× (within the target)"), "{md}");
        assert!(md.contains("1.30× (over the target)"), "{md}");
        assert!(md.contains("draw calls 2 against 10"), "{md}");
    }
}
