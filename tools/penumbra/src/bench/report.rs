//! The benchmark's outputs: `results.csv`, `results.json`, `report.md`
//! and the charts, plus the `--budget` choice.

use super::charts;
use super::measure::{ChannelErrors, ErrorStats, Errors, Timing};
use super::variants::{Family, Target};
use anyhow::{Context, Result};
use penumbra_passes::RenderSettings;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One scene × variant.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// The scene.
    pub scene: String,
    /// The variant's family.
    pub family: Family,
    /// The variant's label.
    pub label: String,
    /// What the primary error is measured against: the scene's truth
    /// (shadows: soft, hard or mixed, from its lights' sizes) or ambient.
    pub reference: Target,
    /// The effect's GPU ms (sum of its passes' medians).
    pub gpu_ms: Option<f64>,
    /// The effect's floor ms.
    pub floor_ms: Option<f64>,
    /// gpu_ms / floor_ms.
    pub ratio: Option<f64>,
    /// Shadow families: the resolve pass alone (where the filters differ).
    pub resolve_ms: Option<f64>,
    /// Primary mean absolute error.
    pub mae: Option<f64>,
    /// Primary RMSE.
    pub rmse: Option<f64>,
    /// Primary misclassified fraction.
    pub misclassified: Option<f64>,
    /// Pixels scored for the primary error.
    pub pixels: Option<usize>,
    /// Mean FLIP of the final image against it lit with the reference.
    pub flip: Option<f64>,
    /// Mean SSIM of the same pair.
    pub ssim: Option<f64>,
    /// Pooled errors against the hard reference (shadows), kept beside the truth's.
    pub hard: Option<ErrorStats>,
    /// Pooled errors against the soft reference.
    pub soft: Option<ErrorStats>,
    /// Per light.
    pub channels: Vec<ChannelErrors>,
    /// Adaptive filters: fraction of lookups that ran the full kernel.
    pub full_kernel_fraction: Option<f64>,
    /// Median GPU ms of the whole frame (floors included).
    pub frame_ms: Option<f64>,
    /// Wall ms of the first warm-up frame (driver compilation included).
    pub first_frame_ms: f64,
    /// Frames the medians are taken over.
    pub timed_frames: usize,
    /// Why image metrics are missing, if they are.
    pub note: Option<String>,
    /// Whether no other variant of its scene and family beats it on both
    /// time and MAE.
    pub pareto: bool,
    /// Median GPU ms of every pass.
    pub passes: BTreeMap<String, f64>,
    /// The settings it rendered with.
    pub settings: RenderSettings,
}

impl Row {
    /// A row from a variant's measurements against `truth`.
    pub fn new(
        scene: &str,
        variant: &super::variants::Variant,
        truth: Target,
        timing: Timing,
        errors: Errors,
    ) -> Self {
        let ratio = match (timing.gpu_ms, timing.floor_ms) {
            (Some(t), Some(f)) if f > 0.0 => Some(t / f),
            _ => None,
        };
        Row {
            scene: scene.to_string(),
            family: variant.family,
            label: variant.label.clone(),
            reference: truth,
            gpu_ms: timing.gpu_ms,
            floor_ms: timing.floor_ms,
            ratio,
            resolve_ms: variant
                .family
                .is_shadow()
                .then(|| timing.passes.get("shadow.resolve").copied())
                .flatten(),
            mae: errors.primary.map(|e| e.mae),
            rmse: errors.primary.map(|e| e.rmse),
            misclassified: errors.primary.map(|e| e.misclassified),
            pixels: errors.primary.map(|e| e.pixels),
            flip: errors.flip,
            ssim: errors.ssim,
            hard: errors.hard,
            soft: errors.soft,
            channels: errors.channels,
            full_kernel_fraction: errors.full_kernel_fraction,
            frame_ms: timing.frame_ms,
            first_frame_ms: timing.first_frame_ms,
            timed_frames: timing.timed_frames,
            note: errors.image_note,
            pareto: false,
            passes: timing.passes,
            settings: variant.settings.clone(),
        }
    }

    fn point(&self) -> Option<(f64, f64)> {
        Some((self.gpu_ms?, self.mae?))
    }
}

/// Sets [`Row::pareto`] within each scene × family.
pub fn mark_pareto(rows: &mut [Row]) {
    for (scene, family) in groups(rows) {
        let members: Vec<usize> = (0..rows.len())
            .filter(|&i| {
                rows[i].scene == scene && rows[i].family == family && rows[i].point().is_some()
            })
            .collect();
        let points: Vec<(f64, f64)> = members.iter().filter_map(|&i| rows[i].point()).collect();
        for k in charts::pareto_front(&points) {
            rows[members[k]].pareto = true;
        }
    }
}

/// The (scene, family) groups of `rows`, in first-seen order.
pub fn groups(rows: &[Row]) -> Vec<(String, Family)> {
    let mut out: Vec<(String, Family)> = Vec::new();
    for r in rows {
        if !out.iter().any(|(s, f)| *s == r.scene && *f == r.family) {
            out.push((r.scene.clone(), r.family));
        }
    }
    out
}

/// What a run measured besides the rows.
#[derive(Debug, Clone, Serialize)]
pub struct RunInfo {
    /// The command line.
    pub command: String,
    /// Device name.
    pub device: String,
    /// Device type.
    pub device_type: String,
    /// Driver name.
    pub driver: String,
    /// Driver version text.
    pub driver_info: String,
    /// Vulkan API version.
    pub api: String,
    /// CPUs available to the process.
    pub cpus: usize,
    /// Output size.
    pub size: (u32, u32),
    /// Timed frames per variant.
    pub frames: u32,
    /// Rounds the timed frames were split into.
    pub rounds: u32,
    /// Warm-up frames per variant.
    pub warmup_frames: u32,
    /// Light source radius scale.
    pub light_radius_scale: f32,
    /// Reference samples per axis.
    pub reference_samples: u32,
    /// Pipeline build time per scene.
    pub compile: Vec<Compile>,
    /// Notes (skipped families, missing font).
    pub notes: Vec<String>,
    /// `--budget`, if given.
    pub budget: Option<f64>,
}

/// Pipeline build time of one scene's renderer.
#[derive(Debug, Clone, Serialize)]
pub struct Compile {
    /// The scene.
    pub scene: String,
    /// Milliseconds for the pipelines every frame needs (built by `Renderer::new`).
    pub base_ms: f64,
    /// Milliseconds for the variants of this run, all prepared before any timing.
    pub variants_ms: f64,
    /// Pipelines in the set afterwards.
    pub pipelines: usize,
}

/// The cheapest variant of a scene and family within the budget.
#[derive(Debug, Clone, Serialize)]
pub struct Choice {
    /// The scene.
    pub scene: String,
    /// The family.
    pub family: Family,
    /// The chosen label, `None` when no variant is within the budget.
    pub label: Option<String>,
    /// Its GPU ms.
    pub gpu_ms: Option<f64>,
    /// Its MAE.
    pub mae: Option<f64>,
    /// The most accurate variant when none is within the budget.
    pub best: Option<String>,
}

/// For each scene and family: the cheapest variant with MAE ≤ `budget`.
pub fn choose(rows: &[Row], budget: f64) -> Vec<Choice> {
    groups(rows)
        .into_iter()
        .map(|(scene, family)| {
            let members: Vec<&Row> = rows
                .iter()
                .filter(|r| r.scene == scene && r.family == family && r.point().is_some())
                .collect();
            let within = members
                .iter()
                .filter(|r| r.mae.is_some_and(|e| e <= budget))
                .min_by(|a, b| {
                    a.gpu_ms
                        .unwrap_or(f64::INFINITY)
                        .total_cmp(&b.gpu_ms.unwrap_or(f64::INFINITY))
                });
            let best = members.iter().min_by(|a, b| {
                a.mae
                    .unwrap_or(f64::INFINITY)
                    .total_cmp(&b.mae.unwrap_or(f64::INFINITY))
            });
            match within {
                Some(r) => Choice {
                    scene,
                    family,
                    label: Some(r.label.clone()),
                    gpu_ms: r.gpu_ms,
                    mae: r.mae,
                    best: None,
                },
                None => Choice {
                    scene,
                    family,
                    label: None,
                    gpu_ms: best.and_then(|r| r.gpu_ms),
                    mae: best.and_then(|r| r.mae),
                    best: best.map(|r| r.label.clone()),
                },
            }
        })
        .collect()
}

/// One line per choice, as printed and in the report.
pub fn choice_line(c: &Choice, budget: f64) -> String {
    let num = |v: Option<f64>, digits: usize| v.map_or("-".into(), |v| format!("{v:.digits$}"));
    match &c.label {
        Some(label) => format!(
            "{} / {}: {label} at {} ms (MAE {} <= {budget}): no more than the scene needs",
            c.scene,
            c.family.name(),
            num(c.gpu_ms, 3),
            num(c.mae, 4)
        ),
        None => format!(
            "{} / {}: no variant within MAE {budget}; the most accurate is {} (MAE {}, {} ms)",
            c.scene,
            c.family.name(),
            c.best.as_deref().unwrap_or("-"),
            num(c.mae, 4),
            num(c.gpu_ms, 3)
        ),
    }
}

/// Quotes a CSV field when it needs it.
fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// Columns of `results.csv`.
pub const CSV_COLUMNS: [&str; 21] = [
    "scene",
    "family",
    "label",
    "reference",
    "gpu_ms",
    "floor_ms",
    "ratio",
    "resolve_ms",
    "mae",
    "rmse",
    "misclassified",
    "flip",
    "ssim",
    "hard_mae",
    "hard_rmse",
    "hard_misclassified",
    "soft_mae",
    "full_kernel_fraction",
    "frame_ms",
    "first_frame_ms",
    "pareto",
];

/// `results.csv`: one row per scene × variant, empty cells for missing values.
pub fn csv(rows: &[Row]) -> String {
    let num = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.6}"));
    let mut out = CSV_COLUMNS.join(",");
    out.push('\n');
    for r in rows {
        let fields = [
            csv_field(&r.scene),
            r.family.name().into(),
            csv_field(&r.label),
            r.reference.name().into(),
            num(r.gpu_ms),
            num(r.floor_ms),
            num(r.ratio),
            num(r.resolve_ms),
            num(r.mae),
            num(r.rmse),
            num(r.misclassified),
            num(r.flip),
            num(r.ssim),
            num(r.hard.map(|e| e.mae)),
            num(r.hard.map(|e| e.rmse)),
            num(r.hard.map(|e| e.misclassified)),
            num(r.soft.map(|e| e.mae)),
            num(r.full_kernel_fraction),
            num(r.frame_ms),
            num(Some(r.first_frame_ms)),
            r.pareto.to_string(),
        ];
        out.push_str(&fields.join(","));
        out.push('\n');
    }
    out
}

/// `results.json`.
pub fn json(info: &RunInfo, rows: &[Row], choices: &[Choice]) -> Result<String> {
    let value = serde_json::json!({
        "run": info,
        "results": rows,
        "budget_choices": choices,
    });
    Ok(serde_json::to_string_pretty(&value)?)
}

/// File name of the chart of one scene and family, under `charts/`.
pub fn chart_name(scene: &str, family: Family) -> String {
    let scene: String = scene
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("{scene}-{}.png", family.name())
}

/// Draws every chart into `dir`; the paths written.
pub fn draw_charts(dir: &Path, rows: &[Row], text: bool) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut written = Vec::new();
    for (scene, family) in groups(rows) {
        let points: Vec<charts::Point> = rows
            .iter()
            .filter(|r| r.scene == scene && r.family == family)
            .filter_map(|r| {
                let (ms, error) = r.point()?;
                Some(charts::Point {
                    label: r.label.clone(),
                    ms,
                    error,
                    pareto: r.pareto,
                })
            })
            .collect();
        if points.is_empty() {
            continue;
        }
        let path = dir.join(chart_name(&scene, family));
        let truth = rows
            .iter()
            .find(|r| r.scene == scene && r.family == family)
            .map_or(Target::Ambient, |r| r.reference);
        let error_name = match truth {
            Target::Ambient => "MAE of the ambient visibility".to_string(),
            t => format!("MAE of the shadow mask against the {} truth", t.name()),
        };
        charts::draw(
            &path,
            &format!("{} on `{scene}`: GPU time against error", family.name()),
            &error_name,
            &points,
            text,
        )?;
        written.push(path);
    }
    Ok(written)
}

fn cell(v: Option<f64>, digits: usize) -> String {
    v.map_or("–".into(), |v| format!("{v:.digits$}"))
}

/// `report.md`.
pub fn markdown(info: &RunInfo, rows: &[Row], choices: &[Choice], charts_drawn: bool) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# Penumbra benchmark\n");
    let _ = writeln!(md, "- Command: `{}`", info.command);
    let _ = writeln!(
        md,
        "- Device: {} ({}); driver {} ({}); Vulkan {}",
        info.device, info.device_type, info.driver, info.driver_info, info.api
    );
    let _ = writeln!(md, "- CPUs: {}", info.cpus);
    let _ = writeln!(
        md,
        "- {}×{} pixels; per variant {} warm-up frames, then the median of {} timed frames{}",
        info.size.0,
        info.size.1,
        info.warmup_frames,
        info.frames,
        if info.rounds > 1 {
            format!(
                " in {} rounds over all variants (one more untimed frame before each later round)",
                info.rounds
            )
        } else {
            String::new()
        }
    );
    let _ = writeln!(
        md,
        "- Light source radius scale {} (renderer and reference alike); reference {}×{} = {} samples per point",
        info.light_radius_scale,
        info.reference_samples,
        info.reference_samples,
        info.reference_samples * info.reference_samples
    );
    for note in &info.notes {
        let _ = writeln!(md, "- Note: {note}");
    }
    let _ = writeln!(md, "\n## How it is measured\n");
    let _ = writeln!(
        md,
        "- **GPU ms**: the sum of the median GPU times (timestamps) of the effect's passes: \
         shadows `shadow.*` except `*.floor` (tile passes and the resolve), AO `ao.*` and SSDO's \
         `lighting.direct`. **Floor**: the sum of the effect's `*.floor` passes, the minimal work \
         each method cannot avoid: for shadows each tile's floor (the same casters drawn \
         depth-only with an empty fragment stage) and the resolve's (`shadow.resolve.floor`: the \
         same G-buffer reads and mask writes, no lookup); for AO `ao.floor` (the working surface \
         read and a visibility written at the working resolution, no estimate). **ratio** = GPU \
         ms / floor. Per-pass medians are in results.json."
    );
    let _ = writeln!(
        md,
        "- **Errors** (MAE, RMSE, misclassified = fraction with |d| > 0.5): the captured shadow mask \
         (or ambient visibility) against the ray-traced reference at the same surface points. \
         Background pixels are skipped; for shadows, only pixels that receive the light (in range, \
         in the cone, facing it) are scored, per light, and the numbers pool all lights. Every \
         shadow variant of a scene is scored against one truth, the scene's physically right \
         visibility: per light the soft reference where the light has a size (source radius > 0 \
         after the scale above), the hard reference where it is a true point (column *truth*: \
         soft, hard, or mixed when the scene has both); each section says which truth its chart \
         uses. The errors against the hard reference are kept beside it (*hard MAE*, *hard \
         miscl.*; results.csv and results.json also have the soft reference's). Misclassified is \
         most meaningful against a hard truth."
    );
    let _ = writeln!(
        md,
        "- **FLIP / SSIM**: the final image against the same frame lit with the reference \
         visibility (or ambient visibility) in place of the pass's. AO variants render without \
         shadows and light the ambient term along the normal (no bent normal), so the pair differs \
         only in the occlusion; SSDO has no reference image."
    );
    let _ = writeln!(
        md,
        "- **Pareto**: variants that no other variant of the chart beats on both GPU time and MAE \
         (★ in the tables, the line in the charts)."
    );
    let _ = writeln!(md, "\n## Pipeline compile time\n");
    let _ = writeln!(
        md,
        "Measured separately from the frames: all variants of the run are prepared before any is timed.\n"
    );
    let _ = writeln!(
        md,
        "| scene | base pipelines (ms) | this run's variants (ms) | pipelines |"
    );
    let _ = writeln!(md, "|---|---:|---:|---:|");
    for c in &info.compile {
        let _ = writeln!(
            md,
            "| {} | {:.1} | {:.1} | {} |",
            c.scene, c.base_ms, c.variants_ms, c.pipelines
        );
    }
    for (scene, family) in groups(rows) {
        let members: Vec<&Row> = rows
            .iter()
            .filter(|r| r.scene == scene && r.family == family)
            .collect();
        let _ = writeln!(md, "\n## `{scene}`: {}\n", family.name());
        let _ = writeln!(md, "{}\n", truth_line(&members));
        let _ = writeln!(
            md,
            "| variant | truth | GPU ms | floor ms | ratio | resolve ms | MAE | RMSE | misclassified | hard MAE | hard miscl. | FLIP | SSIM | full kernel | Pareto |"
        );
        let _ = writeln!(
            md,
            "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|:---:|"
        );
        for r in &members {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                r.label,
                r.reference.name(),
                cell(r.gpu_ms, 3),
                cell(r.floor_ms, 3),
                cell(r.ratio, 2),
                cell(r.resolve_ms, 3),
                cell(r.mae, 4),
                cell(r.rmse, 4),
                cell(r.misclassified, 4),
                cell(r.hard.map(|e| e.mae), 4),
                cell(r.hard.map(|e| e.misclassified), 4),
                cell(r.flip, 4),
                cell(r.ssim, 4),
                r.full_kernel_fraction
                    .map_or("".into(), |f| format!("{:.1}%", f * 100.0)),
                if r.pareto { "★" } else { "" }
            );
        }
        let mut front: Vec<&&Row> = members.iter().filter(|r| r.pareto).collect();
        front.sort_by(|a, b| a.gpu_ms.unwrap_or(0.0).total_cmp(&b.gpu_ms.unwrap_or(0.0)));
        let _ = writeln!(
            md,
            "\nPareto front (fastest first): {}",
            if front.is_empty() {
                "none (no variant has both a time and an error)".to_string()
            } else {
                front
                    .iter()
                    .map(|r| format!("`{}`", r.label))
                    .collect::<Vec<_>>()
                    .join(", ")
            }
        );
        for r in members.iter().filter(|r| r.note.is_some()) {
            let _ = writeln!(md, "\n`{}`: {}", r.label, r.note.as_deref().unwrap_or(""));
        }
        if charts_drawn {
            let name = chart_name(&scene, family);
            let _ = writeln!(md, "\n![{} on {scene}](charts/{name})", family.name());
        }
    }
    let targets = target_lines(rows);
    if !targets.is_empty() {
        let _ = writeln!(md, "\n## Performance targets\n");
        for line in targets {
            let _ = writeln!(md, "- {line}");
        }
    }
    if let Some(budget) = info.budget {
        let _ = writeln!(md, "\n## Budget: MAE ≤ {budget}\n");
        for c in choices {
            let _ = writeln!(md, "- {}", choice_line(c, budget));
        }
    }
    md
}

/// The sentence that says which truth a chart's rows (one scene and
/// family) are scored against, naming each light's.
pub fn truth_line(members: &[&Row]) -> String {
    let Some(first) = members.first() else {
        return String::new();
    };
    let lights = |kind: Target| {
        first
            .channels
            .iter()
            .filter(|c| c.truth_kind == kind)
            .map(|c| format!("`{}`", c.name))
            .collect::<Vec<_>>()
            .join(", ")
    };
    match first.reference {
        Target::Ambient => {
            "Truth: the reference ambient visibility (cosine-weighted rays within the AO radius)."
                .to_string()
        }
        Target::Soft => format!(
            "Truth: soft visibility, sampled over each light's extent; every light has a size ({}). \
             *hard MAE* is against the hard reference.",
            lights(Target::Soft)
        ),
        Target::Hard => format!(
            "Truth: hard visibility (one ray per light); every light is a true point ({}).",
            lights(Target::Hard)
        ),
        Target::Mixed => format!(
            "Truth: soft visibility for the lights with a size ({}), hard for the point lights ({}). \
             *hard MAE* is against the hard reference for all.",
            lights(Target::Soft),
            lights(Target::Hard)
        ),
    }
}

/// AO's target: the cheapest variant of a scene with at most the MAE of
/// 64-sample `hemisphere`, at no more than this fraction of its cost.
pub const AO_TARGET_RATIO: f64 = 0.2;
/// Adaptive PCSS's target: at most this fraction of plain PCSS's resolve
/// time with the same taps, at equal error.
pub const ADAPTIVE_PCSS_TARGET_RATIO: f64 = 0.5;

/// The performance targets that this run's rows can check, one line each:
/// AO against `hemisphere64`, adaptive PCSS against `pcss16x16` (both need
/// their baseline in the run).
pub fn target_lines(rows: &[Row]) -> Vec<String> {
    let mut lines = Vec::new();
    let find =
        |scene: &str, label: &str| rows.iter().find(|r| r.scene == scene && r.label == label);
    let met = |ok: bool| if ok { "met" } else { "not met" };
    let mut scenes: Vec<String> = Vec::new();
    for (scene, _) in groups(rows) {
        if !scenes.contains(&scene) {
            scenes.push(scene);
        }
    }
    for scene in scenes {
        if let Some((base_ms, base_mae)) =
            find(&scene, "hemisphere64").and_then(|b| Some((b.gpu_ms?, b.mae?)))
        {
            let best = rows
                .iter()
                .filter(|r| r.scene == scene && r.family == Family::Ao && r.label != "hemisphere64")
                .filter_map(|r| Some((r, r.gpu_ms?, r.mae?)))
                .filter(|&(_, _, mae)| mae <= base_mae)
                .min_by(|a, b| a.1.total_cmp(&b.1));
            lines.push(match best {
                Some((r, ms, mae)) => format!(
                    "`{scene}`, AO: `{}` has MAE {mae:.6} ≤ `hemisphere64`'s {base_mae:.6} at \
                     {:.3}× its cost ({ms:.1} / {base_ms:.1} ms); target ≤ {AO_TARGET_RATIO}×: {}",
                    r.label,
                    ms / base_ms,
                    met(ms / base_ms <= AO_TARGET_RATIO)
                ),
                None => format!(
                    "`{scene}`, AO: no other variant has at most `hemisphere64`'s MAE \
                     ({base_mae:.6}); target not met"
                ),
            });
        }
        let resolve = |label: &str| find(&scene, label).and_then(|r| Some((r.resolve_ms?, r.mae?)));
        if let (Some((plain_ms, plain_mae)), Some((adaptive_ms, adaptive_mae))) =
            (resolve("pcss16x16"), resolve("pcss16x16-adaptive"))
        {
            let ratio = adaptive_ms / plain_ms;
            lines.push(format!(
                "`{scene}`, shadows: `pcss16x16-adaptive` resolves in {ratio:.3}× the time of \
                 `pcss16x16` ({adaptive_ms:.1} / {plain_ms:.1} ms), MAE {adaptive_mae:.6} against \
                 {plain_mae:.6}; target ≤ {ADAPTIVE_PCSS_TARGET_RATIO}× at equal error: {}",
                met(ratio <= ADAPTIVE_PCSS_TARGET_RATIO && adaptive_mae <= plain_mae)
            ));
        }
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bench::variants::{self, Options};

    fn row(label: &str, ms: f64, mae: f64) -> Row {
        let options = Options {
            size: (8, 8),
            light_radius_scale: 1.0,
        };
        let v = variants::resolve(label, &options).unwrap().remove(0);
        let truth = if v.family.is_shadow() {
            Target::Soft
        } else {
            Target::Ambient
        };
        Row::new(
            "bench",
            &v,
            truth,
            Timing {
                gpu_ms: Some(ms),
                floor_ms: Some(ms / 2.0),
                ..Timing::default()
            },
            Errors {
                primary: Some(ErrorStats {
                    pixels: 10,
                    mae,
                    rmse: mae,
                    misclassified: 0.0,
                }),
                ..Errors::default()
            },
        )
    }

    #[test]
    fn budget_picks_the_cheapest_within() {
        let mut rows = vec![
            row("hard", 1.0, 0.2),
            row("hw2x2", 1.5, 0.1),
            row("grid7", 4.0, 0.05),
            row("grid5", 5.0, 0.08),
        ];
        mark_pareto(&mut rows);
        assert_eq!(
            rows.iter().map(|r| r.pareto).collect::<Vec<_>>(),
            [true, true, true, false]
        );
        let c = choose(&rows, 0.1);
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].label.as_deref(), Some("hw2x2"));
        assert!(choice_line(&c[0], 0.1).contains("no more than the scene needs"));
        let c = choose(&rows, 0.01);
        assert_eq!(c[0].label, None);
        assert_eq!(c[0].best.as_deref(), Some("grid7"));
        assert_eq!(rows[0].ratio, Some(2.0));
    }

    #[test]
    fn targets_compare_against_their_baselines() {
        let mut rows = vec![
            row("hemisphere64", 100.0, 0.010),
            row("hemisphere4", 19.0, 0.011),
            row("hemisphere8", 25.0, 0.009),
            row("pcss16x16", 80.0, 0.002),
            row("pcss16x16-adaptive", 60.0, 0.002),
        ];
        rows[3].resolve_ms = Some(80.0);
        rows[4].resolve_ms = Some(60.0);
        let lines = target_lines(&rows);
        assert_eq!(lines.len(), 2);
        assert!(lines[0].contains("`hemisphere8`") && lines[0].contains("0.250×"));
        assert!(lines[0].ends_with("not met"));
        assert!(lines[1].contains("0.750×") && lines[1].ends_with("not met"));
        rows[1].mae = Some(0.009);
        assert!(target_lines(&rows)[0].contains("`hemisphere4`"));
        assert!(target_lines(&rows)[0].ends_with(": met"));
        assert!(target_lines(&rows[1..3]).is_empty());
    }

    #[test]
    fn each_chart_names_its_truth() {
        let channel = |light: usize, name: &str, truth_kind| ChannelErrors {
            light,
            name: name.into(),
            truth_kind,
            truth: None,
            hard: None,
            soft: None,
        };
        let mut r = row("hard", 1.0, 0.2);
        r.hard = Some(ErrorStats {
            pixels: 10,
            mae: 0.125,
            rmse: 0.25,
            misclassified: 0.0625,
        });
        r.channels = vec![
            channel(0, "sun", Target::Soft),
            channel(1, "bulb", Target::Hard),
        ];
        r.reference = Target::Mixed;
        let line = truth_line(&[&r]);
        assert!(line.contains("soft visibility for the lights with a size (`sun`)"));
        assert!(line.contains("hard for the point lights (`bulb`)"));
        r.reference = Target::Soft;
        assert!(truth_line(&[&r]).starts_with("Truth: soft"));
        r.reference = Target::Hard;
        assert!(truth_line(&[&r]).starts_with("Truth: hard"));
        let info = RunInfo {
            command: "penumbra bench".into(),
            device: "d".into(),
            device_type: "cpu".into(),
            driver: "x".into(),
            driver_info: "y".into(),
            api: "1.3.0".into(),
            cpus: 2,
            size: (8, 8),
            frames: 1,
            rounds: 1,
            warmup_frames: 2,
            light_radius_scale: 4.0,
            reference_samples: 2,
            compile: Vec::new(),
            notes: Vec::new(),
            budget: None,
        };
        r.reference = Target::Mixed;
        let md = markdown(&info, &[r.clone()], &[], false);
        assert!(md.contains("hard for the point lights (`bulb`)"), "{md}");
        // The hard reference's numbers stand beside the truth's in the table.
        assert!(
            md.contains("| hard | mixed |") && md.contains("| 0.1250 | 0.0625 |"),
            "{md}"
        );
        let text = csv(&[r]);
        let (header, line) = text.split_once('\n').unwrap();
        let cells: Vec<&str> = line.trim_end().split(',').collect();
        let at = |name: &str| cells[header.split(',').position(|h| h == name).unwrap()];
        assert_eq!(
            (
                at("reference"),
                at("mae"),
                at("hard_mae"),
                at("hard_misclassified")
            ),
            ("mixed", "0.200000", "0.125000", "0.062500")
        );
    }

    #[test]
    fn csv_has_a_header_and_one_line_per_row() {
        let rows = vec![row("hard", 1.0, 0.2), row("hw2x2", 1.5, 0.1)];
        let text = csv(&rows);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 3);
        assert!(lines
            .iter()
            .all(|l| l.split(',').count() == CSV_COLUMNS.len()));
        assert_eq!(csv_field("a,b"), "\"a,b\"");
    }
}
