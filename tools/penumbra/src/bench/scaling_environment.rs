//! Environment lighting, error against cost (`penumbra bench --scaling
//! environment`, issue 22): each scene of `--scenes` lit by each map of
//! `--environments`, whose bright part is cut into N = [`LIGHT_COUNTS`]
//! shadowed directional lights (N = 0: the whole map is ambient light), the
//! rest lighting the ambient term one of two ways: SH irradiance times
//! hemisphere AO, or SSDO (without its bounce: the truth has no
//! interreflection). Shadows are PCSS 16/16, the command line's default.
//!
//! Per configuration: the median GPU frame with the shadow tiles cached
//! (the steady state of a still camera), the first frame after the map
//! changed (every tile drawn), the median of each pass group, the shadow
//! atlas's tiles, and the mean absolute error of the irradiance the
//! renderer lit each pixel with against the reference tracer's (the map
//! importance-sampled with visibility at the rasterizer's surface points,
//! on a grid of about [`TRUTH_COLUMNS`] pixels across), relative to the
//! map's unshadowed irradiance there
//! ([`penumbra_passes::environment_lights::relative_error`]).
//!
//! Written into `--out` as `scaling-environment.csv`,
//! `scaling-environment.md` and one chart per scene and map,
//! `scaling-environment-<scene>-<map>.png` (GPU time against error, each
//! point labelled with its method and N). A map whose bright part gives
//! fewer lights than asked is measured up to the most it gives.

use super::charts;
use super::scaling::{command_line_settings, medians, time_frames, WARMUP_FRAMES};
use anyhow::{bail, Context, Result};
use glam::Vec3;
use penumbra_device::Gpu;
use penumbra_passes::ao::environment::EnvironmentImage;
use penumbra_passes::environment_lights::{
    mean_luminance, relative_error, rendered_irradiance, unshadowed_irradiance,
    DEFAULT_THRESHOLD_FACTOR, IRRADIANCE_CAPTURES, MAX_LIGHTS,
};
use penumbra_passes::scene::{Camera, Scene};
use penumbra_passes::settings::{AoMethod, AoSettings};
use penumbra_passes::shadow::ShadowStats;
use penumbra_passes::{RenderSettings, Renderer};
use penumbra_reference::Reference;
use std::fmt::Write as _;
use std::path::Path;

/// The environment light counts measured (0: the whole map is ambient).
pub const LIGHT_COUNTS: [usize; 8] = [0, 1, 2, 4, 8, 16, 32, 64];
const _: () = assert!(LIGHT_COUNTS[LIGHT_COUNTS.len() - 1] <= MAX_LIGHTS);

/// The truth is traced on a grid of about this many pixels across (every
/// pixel at that width and below): the error is a mean over pixels, which
/// a regular subset estimates well, at a fraction of a full frame's rays.
pub const TRUTH_COLUMNS: u32 = 320;

/// The pass groups reported, by name prefix.
const GROUPS: [(&str, &str); 4] = [
    ("tiles", "shadow.light"),
    ("resolve", "shadow.resolve"),
    ("ao", "ao."),
    ("lighting", "lighting"),
];

/// The ambient terms compared: name and AO settings.
fn ambient_methods() -> [(&'static str, AoSettings); 2] {
    [
        ("sh-ao", AoSettings::with_method(AoMethod::Hemisphere)),
        (
            "ssdo",
            AoSettings {
                bounce: 0.0,
                ..AoSettings::with_method(AoMethod::Ssdo)
            },
        ),
    ]
}

/// An environment map and the name it is reported by.
pub struct NamedMap {
    /// `sky` for the built-in sky, else the file's stem.
    pub name: String,
    /// The map.
    pub map: EnvironmentImage,
}

/// The maps of `--environments`: `sky` is the built-in sky, anything else
/// a Radiance HDR file.
pub fn environments(list: &[String]) -> Result<Vec<NamedMap>> {
    let mut maps = Vec::new();
    for entry in list.iter().map(|s| s.trim()).filter(|s| !s.is_empty()) {
        let (name, map) = if entry == "sky" {
            ("sky".to_string(), EnvironmentImage::builtin_sky()?)
        } else {
            let path = Path::new(entry);
            let stem = path
                .file_stem()
                .map_or(entry.to_string(), |s| s.to_string_lossy().into_owned());
            (stem, EnvironmentImage::read_hdr(path)?)
        };
        if maps.iter().any(|m: &NamedMap| m.name == name) {
            bail!("--environments names `{name}` twice");
        }
        maps.push(NamedMap { name, map });
    }
    if maps.is_empty() {
        bail!("--environments names no map");
    }
    Ok(maps)
}

/// What one study measures.
pub struct Study<'a> {
    /// Scene names (built-in or glTF paths).
    pub scenes: &'a [&'a str],
    /// Which camera of each scene.
    pub camera: usize,
    /// The maps.
    pub environments: &'a [NamedMap],
    /// Output size.
    pub size: (u32, u32),
    /// Timed frames per configuration.
    pub frames: u32,
    /// The reference's samples per axis per point.
    pub reference_samples: u32,
}

/// One measured configuration.
#[derive(Debug, Clone)]
pub struct Row {
    /// Scene name.
    pub scene: String,
    /// Map name.
    pub environment: String,
    /// Ambient method (`sh-ao` or `ssdo`).
    pub method: &'static str,
    /// Environment lights asked for.
    pub requested: usize,
    /// Environment lights the map gave (fewer when its bright part is small).
    pub lights: usize,
    /// Median GPU frame time with the tiles cached, ms.
    pub frame_ms: f64,
    /// GPU time of the first frame after the map changed (every tile drawn), ms.
    pub cold_frame_ms: f64,
    /// Median GPU time per pass group of [`GROUPS`], ms.
    pub groups: Vec<f64>,
    /// Relative mean absolute error of the irradiance.
    pub error: f64,
    /// Texels of the scene's own lights' tiles.
    pub scene_light_texels: u64,
    /// Shadow views that got no tile.
    pub dropped: usize,
    /// Shadow views scaled down to fit the atlas.
    pub scaled_down: usize,
}

/// The truth on the grid of [`TRUTH_COLUMNS`] (NaN elsewhere and for
/// background).
fn truth(
    reference: &Reference,
    frame: &penumbra_passes::FrameCapture,
    map: &EnvironmentImage,
    samples: u32,
) -> Result<Vec<Vec3>> {
    let points = super::grid_points(reference, frame, TRUTH_COLUMNS)?;
    Ok(reference.environment_map_irradiance(&points, map, samples)?)
}

fn scene_light_texels(stats: &ShadowStats, own: usize) -> u64 {
    stats
        .tiles
        .iter()
        .filter(|t| t.light < own)
        .map(|t| u64::from(t.size) * u64::from(t.size))
        .sum()
}

/// Measures one scene under every map, count and method.
fn scene_rows(gpu: &Gpu, study: &Study, name: &str) -> Result<Vec<Row>> {
    let scene =
        Scene::from_name_or_path(name).with_context(|| format!("loading scene `{name}`"))?;
    for warning in &scene.warnings {
        eprintln!("penumbra: warning: {warning}");
    }
    let camera: Camera = super::camera_of(&scene, name, study.camera)?;
    let mut renderer = Renderer::new(gpu, &scene)?;
    let own = renderer.light_count() as usize;
    let reference = Reference::new(&scene)?;
    let mut rows = Vec::new();
    for environment in study.environments {
        let threshold = DEFAULT_THRESHOLD_FACTOR * mean_luminance(&environment.map);
        let mut exact: Option<Vec<Vec3>> = None;
        let mut scale: Option<Vec<Option<Vec3>>> = None;
        let mut previous: Option<usize> = None;
        'counts: for requested in LIGHT_COUNTS {
            for (first, (method, ao)) in ambient_methods().into_iter().enumerate() {
                let settings = RenderSettings {
                    ao,
                    ..command_line_settings(study.size)
                };
                renderer.prepare(&settings)?;
                // Setting the map forgets the cached tiles: the next frame
                // draws every one.
                let lights = renderer.set_environment_with_lights(
                    &environment.name,
                    &environment.map,
                    requested,
                    threshold,
                )?;
                // A map whose bright part is small gives no more lights
                // beyond some N: the rest would repeat the last ones.
                if first == 0 && previous.replace(lights.len()) == Some(lights.len()) {
                    break 'counts;
                }
                let cold =
                    time_frames(&mut renderer, &settings, (0, 1), |_| camera.clone(), |_| {})?;
                let mut stats = ShadowStats::default();
                let warm = time_frames(
                    &mut renderer,
                    &settings,
                    (WARMUP_FRAMES, study.frames),
                    |_| camera.clone(),
                    |r| stats = r.shadow_stats().clone(),
                )?;
                let frame = renderer.capture_frame(&camera, &settings, &IRRADIANCE_CAPTURES)?;
                let exact = match &mut exact {
                    Some(e) => e,
                    None => exact.insert(
                        truth(
                            &reference,
                            &frame,
                            &environment.map,
                            study.reference_samples,
                        )
                        .with_context(|| {
                            format!("tracing the truth of `{name}` under `{}`", environment.name)
                        })?,
                    ),
                };
                let sh = renderer.environment().read_sh(gpu)?;
                // N = 0 comes first: its SH is the whole map's.
                let scale = scale.get_or_insert_with(|| unshadowed_irradiance(&frame, &sh));
                let rendered =
                    rendered_irradiance(&frame, &sh, &lights, own, settings.ao.sky_intensity);
                let timed = medians(&warm, &GROUPS);
                let row = Row {
                    scene: name.to_string(),
                    environment: environment.name.clone(),
                    method,
                    requested,
                    lights: lights.len(),
                    frame_ms: timed.frame_ms,
                    cold_frame_ms: medians(&cold, &[]).frame_ms,
                    groups: timed.groups,
                    error: relative_error(&rendered, exact, scale),
                    scene_light_texels: scene_light_texels(&stats, own),
                    dropped: stats.dropped,
                    scaled_down: stats.scaled_down,
                };
                eprintln!(
                    "penumbra: environment: {name}, {}, {method}, {} lights: frame {:.1} ms (first {:.1} ms), relative error {:.4}",
                    row.environment, row.lights, row.frame_ms, row.cold_frame_ms, row.error
                );
                rows.push(row);
            }
        }
    }
    renderer.finish()?;
    Ok(rows)
}

/// Runs the study and writes its CSV, markdown and charts into `out`.
pub fn environment(gpu: &Gpu, out: &Path, study: &Study) -> Result<Vec<Row>> {
    let mut rows = Vec::new();
    for name in study.scenes {
        rows.extend(scene_rows(gpu, study, name)?);
    }
    let write = |name: &str, text: String| {
        let path = out.join(name);
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))
    };
    write("scaling-environment.csv", csv(&rows))?;
    write("scaling-environment.md", markdown(&rows, study))?;
    let text = charts::font_available();
    for (scene, environment) in pairs(&rows) {
        let members: Vec<&Row> = rows
            .iter()
            .filter(|r| r.scene == scene && r.environment == environment)
            .collect();
        let costs: Vec<(f64, f64)> = members.iter().map(|r| (r.frame_ms, r.error)).collect();
        let front = charts::pareto_front(&costs);
        let points: Vec<charts::Point> = members
            .iter()
            .enumerate()
            .map(|(i, r)| charts::Point {
                label: format!("{} N={}", r.method, r.lights),
                ms: r.frame_ms,
                error: r.error,
                pareto: front.contains(&i),
            })
            .collect();
        charts::draw(
            &out.join(chart_name(&scene, &environment)),
            &format!("`{scene}` under `{environment}`: GPU frame time against error"),
            "MAE of the environment irradiance / its unshadowed value",
            &points,
            text,
        )?;
    }
    Ok(rows)
}

/// Each (scene, map) of the rows, in order.
fn pairs(rows: &[Row]) -> Vec<(String, String)> {
    let mut pairs: Vec<(String, String)> = Vec::new();
    for r in rows {
        let pair = (r.scene.clone(), r.environment.clone());
        if !pairs.contains(&pair) {
            pairs.push(pair);
        }
    }
    pairs
}

/// File name of the chart of `scene` under `environment`.
pub fn chart_name(scene: &str, environment: &str) -> String {
    let clean = |s: &str| -> String {
        s.chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '-' {
                    c
                } else {
                    '_'
                }
            })
            .collect()
    };
    format!(
        "scaling-environment-{}-{}.png",
        clean(scene),
        clean(environment)
    )
}

/// The rows as CSV, one line per configuration.
pub fn csv(rows: &[Row]) -> String {
    let mut text = String::from("scene,environment,method,requested,lights,frame_ms,cold_frame_ms");
    for (name, _) in GROUPS {
        let _ = write!(text, ",{name}_ms");
    }
    text.push_str(",relative_error,scene_light_texels,dropped,scaled_down\n");
    for r in rows {
        let _ = write!(
            text,
            "{},{},{},{},{},{:.3},{:.3}",
            r.scene, r.environment, r.method, r.requested, r.lights, r.frame_ms, r.cold_frame_ms
        );
        for g in &r.groups {
            let _ = write!(text, ",{g:.3}");
        }
        let _ = writeln!(
            text,
            ",{:.5},{},{},{}",
            r.error, r.scene_light_texels, r.dropped, r.scaled_down
        );
    }
    text
}

/// The smallest light count whose error is within 10 % of the best of
/// `series` (by increasing count): where the curve flattens.
pub fn flattens_at(series: &[&Row]) -> Option<usize> {
    let best = series.iter().map(|r| r.error).fold(f64::INFINITY, f64::min);
    series
        .iter()
        .find(|r| r.error <= 1.1 * best)
        .map(|r| r.lights)
}

/// The rows as a markdown table, with per scene, map and method the
/// error of the whole map as ambient light, the best N and where the
/// curve flattens, SSDO's target (N lights with SSDO at most half the
/// error of SSDO alone at some N ≤ 16) and what the lights cost the
/// scene's own tiles.
pub fn markdown(rows: &[Row], study: &Study) -> String {
    let mut text = format!(
        "# Environment lights: error against cost ({}x{}, PCSS 16/16; medians of {} frames after {WARMUP_FRAMES}; truth: {}² map and cosine samples per point on a grid about {TRUTH_COLUMNS} pixels across)\n\n",
        study.size.0, study.size.1, study.frames, study.reference_samples
    );
    text.push_str("| scene | map | ambient | lights | frame ms | first frame ms |");
    for (name, _) in GROUPS {
        let _ = write!(text, " {name} ms |");
    }
    text.push_str(" error ÷ unshadowed | scene tiles (texels) | scaled down / dropped views |\n|---|---|---|---|---|---|");
    text.push_str(&"---|".repeat(GROUPS.len() + 3));
    text.push('\n');
    for r in rows {
        let _ = write!(
            text,
            "| {} | {} | {} | {} | {:.1} | {:.1} |",
            r.scene, r.environment, r.method, r.lights, r.frame_ms, r.cold_frame_ms
        );
        for g in &r.groups {
            let _ = write!(text, " {g:.1} |");
        }
        let _ = writeln!(
            text,
            " {:.4} | {} | {} / {} |",
            r.error, r.scene_light_texels, r.scaled_down, r.dropped
        );
    }
    text.push('\n');
    for (scene, environment) in pairs(rows) {
        for (method, _) in ambient_methods() {
            let series: Vec<&Row> = rows
                .iter()
                .filter(|r| r.scene == scene && r.environment == environment && r.method == method)
                .collect();
            let (Some(alone), Some(most)) = (series.first(), series.last()) else {
                continue;
            };
            let best = series[1..]
                .iter()
                .filter(|r| r.requested <= 16)
                .min_by(|a, b| a.error.total_cmp(&b.error));
            let _ = write!(
                text,
                "- `{scene}` under `{environment}`, {method}: {:.4} all ambient",
                alone.error
            );
            if let Some(best) = best {
                let _ = write!(
                    text,
                    "; best with N ≤ 16: {:.4} at N = {} ({:.2}× the error, {:.2}× the frame)",
                    best.error,
                    best.lights,
                    best.error / alone.error.max(1e-12),
                    best.frame_ms / alone.frame_ms.max(1e-12)
                );
            }
            if let Some(n) = flattens_at(&series) {
                let _ = write!(text, "; within 10 % of its best from N = {n}");
            }
            let _ = writeln!(
                text,
                "; the scene's own tiles at N = {}: {:.0} % of their texels at N = 0, {} views dropped",
                most.lights,
                100.0 * most.scene_light_texels as f64 / alone.scene_light_texels.max(1) as f64,
                most.dropped
            );
        }
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(method: &'static str, lights: usize, error: f64) -> Row {
        Row {
            scene: "demo".into(),
            environment: "studio".into(),
            method,
            requested: lights,
            lights,
            frame_ms: 10.0 + lights as f64,
            cold_frame_ms: 20.0,
            groups: vec![1.0; GROUPS.len()],
            error,
            scene_light_texels: 1 << 20,
            dropped: 0,
            scaled_down: 0,
        }
    }

    #[test]
    fn the_curve_flattens_where_the_error_nears_its_best() {
        let rows = [
            row("ssdo", 0, 0.3),
            row("ssdo", 1, 0.05),
            row("ssdo", 2, 0.021),
            row("ssdo", 4, 0.02),
        ];
        let series: Vec<&Row> = rows.iter().collect();
        assert_eq!(flattens_at(&series), Some(2));
    }

    #[test]
    fn tables_have_a_line_per_row_and_a_summary_per_series() {
        let rows = [row("sh-ao", 0, 0.06), row("sh-ao", 4, 0.02)];
        let csv = csv(&rows);
        assert_eq!(csv.lines().count(), 3);
        assert!(csv
            .lines()
            .nth(2)
            .unwrap()
            .starts_with("demo,studio,sh-ao,4,4,14.000,20.000"));
        let study = Study {
            scenes: &["demo"],
            camera: 0,
            environments: &[],
            size: (64, 32),
            frames: 3,
            reference_samples: 4,
        };
        let md = markdown(&rows, &study);
        assert!(
            md.contains("| demo | studio | sh-ao | 4 | 14.0 | 20.0 |"),
            "{md}"
        );
        assert!(
            md.contains("best with N ≤ 16: 0.0200 at N = 4 (0.33× the error"),
            "{md}"
        );
    }

    #[test]
    fn environments_are_the_sky_or_files_named_by_their_stem() {
        let maps = environments(&["sky".into()]).unwrap();
        assert_eq!(maps[0].name, "sky");
        assert!(environments(&["sky".into(), " sky".into()]).is_err());
        let missing = environments(&["no/such/map.hdr".into()]).err().unwrap();
        assert!(
            format!("{missing:#}").contains("no/such/map.hdr"),
            "{missing:#}"
        );
    }
}
