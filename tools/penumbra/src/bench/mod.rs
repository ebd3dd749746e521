//! `penumbra bench`: every variant of every chosen effect family, on every
//! chosen scene, timed on the GPU and measured against the ground truth.
//!
//! Per scene: one renderer; every variant of the run is prepared first (so
//! pipeline compile time is reported apart from the frames); one frame
//! captures depth and normals, from which the reference tracer
//! (`penumbra-reference`, cached on disk) computes hard visibility, soft
//! visibility (when a light has a size) and ambient visibility at exactly
//! those surface points. Every shadow variant is scored against the
//! scene's one truth, soft for lights with a size and hard for points
//! ([`measure::ScoredReference`]). Then per variant: warm-up, timed frames
//! and one captured frame ([`measure`]). Outputs ([`report`]):
//! `results.csv`, `results.json`, `charts/*.png` ([`charts`]) and
//! `report.md` in `--out`; with `--sweeps DIR` the report also draws the
//! stability sweeps the tests recorded ([`sweeps`]); with `--images DIR`
//! every captured and reference map is written as 16-bit PNG with its
//! camera and lights ([`images`]).
//!
//! The light source radius is scaled by `--light-radius-scale` in the
//! renderer and in the reference alike (default 4: the real sun's 0.27°
//! gives penumbrae too thin to tell PCSS variants apart at benchmark sizes).

pub mod charts;
pub mod images;
pub mod measure;
pub mod report;
pub mod scaling;
pub mod scaling_environment;
pub mod scaling_geometry;
pub mod sweeps;
pub mod temporal;
pub mod variants;

use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use measure::ScoredReference;
use penumbra_device::{DeviceOptions, Gpu};
use penumbra_passes::scene::{Camera, Scene};
use penumbra_passes::shadow::{ShadowFilter, ShadowSettings};
use penumbra_passes::{CaptureTarget, RenderSettings, Renderer};
use penumbra_reference::{AoParams, Reference, Request, SoftShadowParams};
use report::{Compile, Row, RunInfo};
use std::path::PathBuf;
use variants::{Family, Target, Variant};

/// Most timed frames: the executor keeps this many frames of timings.
pub const MAX_FRAMES: u32 = 240;

/// `penumbra bench` options.
#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Scenes, comma-separated: built-in names (bench, room, street, crevices, demo, plaza,
    /// foliage, forest, gallery) or glTF paths.
    #[arg(long, value_delimiter = ',', default_value = "bench")]
    pub scenes: Vec<String>,
    /// Variants, comma-separated: families (shadows, bias, cascades, atlas, ao) and/or labels
    /// (hard, hw2x2, poisson16, pcss16x16-adaptive, bias-auto, tight-c4, res0.5, horizon16-half, ...);
    /// `none` with --sweeps draws only the sweeps.
    #[arg(long, default_value = "shadows,bias,cascades,atlas,ao")]
    pub variants: String,
    /// Output size as WIDTHxHEIGHT.
    #[arg(long, default_value = "1280x720", value_parser = crate::parse_size)]
    pub size: (u32, u32),
    /// Timed frames per variant (after 2 warm-up frames); the median is reported.
    #[arg(long, default_value_t = 10)]
    pub frames: u32,
    /// Split the timed frames into this many rounds over all variants (fairer on a busy machine).
    #[arg(long, default_value_t = 1)]
    pub rounds: u32,
    /// Output directory.
    #[arg(long, default_value = "bench-out")]
    pub out: PathBuf,
    /// Print, per scene and family, the cheapest variant whose MAE is at most this.
    #[arg(long)]
    pub budget: Option<f64>,
    /// Reference samples per axis per point: K×K rays for soft shadows and AO (16 = 256).
    #[arg(long, default_value_t = 16)]
    pub reference_samples: u32,
    /// Where the shadow truth is traced: `cpu` (the reference crate), or
    /// `gpu` (ray queries at the same surface points: one ray for the hard
    /// truth, K×K for the soft one; AO stays on the CPU). Without ray
    /// queries `gpu` falls back to `cpu`, and the report says so.
    #[arg(long, value_enum, default_value = "cpu")]
    pub reference: ReferenceSource,
    /// Scale of every light's source radius, in the renderer and the reference (PCSS penumbrae).
    #[arg(long, default_value_t = 4.0)]
    pub light_radius_scale: f32,
    /// Which of each scene's cameras to use (0-based); scenes without cameras are framed automatically.
    #[arg(long, default_value_t = 0)]
    pub camera: usize,
    /// Also draw the stability sweeps recorded by the test suite in this directory
    /// (`./penumbra.sh test` writes them to target/sweeps) into the report.
    #[arg(long)]
    pub sweeps: Option<PathBuf>,
    /// Also write, per scene and camera, every variant's captured visibility and the
    /// reference's as 16-bit grey PNG, with a view.json of camera, lights and files, into DIR.
    #[arg(long, value_name = "DIR")]
    pub images: Option<PathBuf>,
    /// Run a scaling study instead of the variants: `lights` times `plaza`
    /// with 1, 4, 16, 64 and 256 lights, with and without light lists and
    /// cached tiles, camera still and moving (--size, --frames), into
    /// --out as scaling-lights.{csv,md,png}; `geometry` times the one scene
    /// of --scenes (its --camera) instanced --copies times, in view and out
    /// of view, with device and CPU culling (--size, --frames, --rounds),
    /// into --out as scaling-geometry.{csv,md,png}; `environment` lights
    /// every scene of --scenes with every map of --environments cut into
    /// 0..64 shadowed lights, SH x AO or SSDO for the rest, and charts GPU
    /// time against the error of the irradiance, into --out as
    /// scaling-environment.{csv,md} and one PNG per scene and map;
    /// `temporal` renders the AO and shadow variants of --variants along an
    /// orbit, a dolly, a strafe and a moving prop of --frames frames on
    /// every scene of --scenes and charts their error and flicker frame by
    /// frame (with ghosts behind the prop), into --out as temporal.{csv,md}
    /// and two PNGs per scene and path.
    #[arg(long, value_enum)]
    pub scaling: Option<Scaling>,
    /// Copy counts of `--scaling geometry`, comma-separated (1 is always measured).
    #[arg(long, value_delimiter = ',', default_values_t = scaling_geometry::DEFAULT_COPIES)]
    pub copies: Vec<usize>,
    /// Maps of `--scaling environment`, comma-separated: `sky` (the built-in
    /// sky) or Radiance HDR files.
    #[arg(long, value_delimiter = ',', default_value = "sky,assets/studio.hdr")]
    pub environments: Vec<String>,
}

/// The scaling studies of `--scaling`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Scaling {
    /// Cost against the number of lights ([`scaling::lights`]).
    Lights,
    /// Cost against the number of triangles ([`scaling_geometry::geometry`]).
    Geometry,
    /// Environment lighting's error against its cost as the map becomes
    /// shadowed lights ([`scaling_environment::environment`]).
    Environment,
    /// Error, flicker and ghosting over the frames of scripted paths ([`temporal::temporal`]).
    Temporal,
}

fn check(args: &BenchArgs) -> Result<()> {
    if !(1..=MAX_FRAMES).contains(&args.frames) {
        bail!("--frames {} must be 1..={MAX_FRAMES}", args.frames);
    }
    if !(1..=args.frames).contains(&args.rounds) {
        bail!(
            "--rounds {} must be 1..=--frames ({})",
            args.rounds,
            args.frames
        );
    }
    let traced_max = penumbra_passes::shadow::MAX_RAYS;
    if args.reference == ReferenceSource::Gpu && args.reference_samples.pow(2) > traced_max {
        bail!(
            "--reference-samples {} with --reference gpu traces {} rays per point: at most {traced_max}",
            args.reference_samples,
            args.reference_samples.pow(2)
        );
    }
    if !(1..=penumbra_reference::MAX_SAMPLES_PER_AXIS).contains(&args.reference_samples) {
        bail!(
            "--reference-samples {} must be 1..={} (per axis)",
            args.reference_samples,
            penumbra_reference::MAX_SAMPLES_PER_AXIS
        );
    }
    if !(args.light_radius_scale.is_finite() && args.light_radius_scale >= 0.0) {
        bail!(
            "--light-radius-scale {} must be a non-negative number",
            args.light_radius_scale
        );
    }
    if let Some(b) = args.budget {
        if !(b.is_finite() && b >= 0.0) {
            bail!("--budget {b} must be a non-negative number");
        }
    }
    if args.scenes.iter().all(|s| s.trim().is_empty()) {
        bail!("--scenes names no scene");
    }
    Ok(())
}

fn command_line() -> String {
    std::env::args()
        .map(|a| {
            if a.is_empty() || a.contains(|c: char| c.is_whitespace() || c == '\'' || c == '"') {
                format!("'{}'", a.replace('\'', "'\\''"))
            } else {
                a
            }
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// The surface points of `frame` on a regular grid about `columns` pixels
/// across (every pixel at that width and below), `None` elsewhere: the
/// studies' truth is a mean over pixels, which a regular subset estimates
/// well at a fraction of a full frame's rays.
fn grid_points(
    reference: &Reference,
    frame: &penumbra_passes::FrameCapture,
    columns: u32,
) -> Result<penumbra_reference::SurfacePoints> {
    let mut points = reference.surface_points(frame)?;
    let stride = frame.width.div_ceil(columns).max(1) as usize;
    let width = frame.width as usize;
    for (i, p) in points.points.iter_mut().enumerate() {
        if !((i % width).is_multiple_of(stride) && (i / width).is_multiple_of(stride)) {
            *p = None;
        }
    }
    Ok(points)
}

/// The scene names of `--scenes`, trimmed, empty ones left out.
fn scene_names(args: &BenchArgs) -> Vec<&str> {
    args.scenes
        .iter()
        .map(|s| s.trim())
        .filter(|s| !s.is_empty())
        .collect()
}

fn camera_of(scene: &Scene, name: &str, index: usize) -> Result<Camera> {
    match scene.cameras.get(index) {
        Some(c) => Ok(c.clone()),
        None if scene.cameras.is_empty() => Ok(Camera::framing(&scene.bounds())),
        None => bail!(
            "scene `{name}` has {} camera(s); --camera {index} does not exist",
            scene.cameras.len()
        ),
    }
}

/// Runs the benchmark.
pub fn run(
    options: &DeviceOptions,
    args: &BenchArgs,
    progress: &crate::progress::Progress,
) -> Result<()> {
    check(args)?;
    if let Some(Scaling::Lights) = args.scaling {
        std::fs::create_dir_all(&args.out)
            .with_context(|| format!("creating {}", args.out.display()))?;
        let gpu = Gpu::new(options).context("creating the Vulkan device")?;
        scaling::lights(&gpu, &args.out, args.size, args.frames)?;
        if progress.mode() != crate::progress::Mode::Quiet {
            eprintln!(
                "penumbra: wrote {}",
                args.out.join("scaling-lights.md").display()
            );
        }
        return Ok(());
    }
    if let Some(Scaling::Geometry) = args.scaling {
        let quiet = progress.mode() == crate::progress::Mode::Quiet;
        return scaling_geometry_run(options, args, quiet);
    }
    if let Some(Scaling::Environment) = args.scaling {
        let environments = scaling_environment::environments(&args.environments)?;
        let scenes = scene_names(args);
        std::fs::create_dir_all(&args.out)
            .with_context(|| format!("creating {}", args.out.display()))?;
        let gpu = Gpu::new(options).context("creating the Vulkan device")?;
        let study = scaling_environment::Study {
            scenes: &scenes,
            camera: args.camera,
            environments: &environments,
            size: args.size,
            frames: args.frames,
            reference_samples: args.reference_samples,
        };
        scaling_environment::environment(&gpu, &args.out, &study)?;
        if progress.mode() != crate::progress::Mode::Quiet {
            eprintln!(
                "penumbra: wrote {}",
                args.out.join("scaling-environment.md").display()
            );
        }
        return Ok(());
    }
    let variant_options = variants::Options {
        size: args.size,
        light_radius_scale: args.light_radius_scale,
    };
    if let Some(Scaling::Temporal) = args.scaling {
        let variants = variants::resolve(&args.variants, &variant_options)?;
        let scenes = scene_names(args);
        std::fs::create_dir_all(&args.out)
            .with_context(|| format!("creating {}", args.out.display()))?;
        let gpu = Gpu::new(options).context("creating the Vulkan device")?;
        let study = temporal::Study {
            scenes: &scenes,
            camera: args.camera,
            variants: &variants,
            frames: args.frames,
            reference_samples: args.reference_samples,
        };
        temporal::temporal(&gpu, &args.out, &study)?;
        if progress.mode() != crate::progress::Mode::Quiet {
            eprintln!("penumbra: wrote {}", args.out.join("temporal.md").display());
        }
        return Ok(());
    }
    let variants = if args.variants.trim() == "none" {
        if args.sweeps.is_none() {
            bail!("--variants none measures nothing: give variants, or --sweeps DIR");
        }
        Vec::new()
    } else {
        variants::resolve(&args.variants, &variant_options)?
    };
    let scenes = scene_names(args);
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let gpu = Gpu::new(options).context("creating the Vulkan device")?;
    let device = gpu.info().clone();
    let mut info = RunInfo {
        command: command_line(),
        device: device.name.clone(),
        device_type: device.device_type.clone(),
        driver: device.driver_name.clone(),
        driver_info: device.driver_info.clone(),
        api: format!(
            "{}.{}.{}",
            device.api_version.0, device.api_version.1, device.api_version.2
        ),
        cpus: std::thread::available_parallelism().map_or(1, |n| n.get()),
        size: args.size,
        frames: args.frames,
        rounds: args.rounds,
        warmup_frames: measure::WARMUP_FRAMES,
        light_radius_scale: args.light_radius_scale,
        reference_samples: args.reference_samples,
        compile: Vec::new(),
        notes: Vec::new(),
        budget: args.budget,
    };
    let variants = skip_untraceable(variants, &device, &mut info.notes);
    let reference_source = match args.reference {
        ReferenceSource::Gpu if !device.features.ray_query => {
            let note = format!(
                "--reference gpu needs ray queries (VK_KHR_ray_query), which {} lacks: the CPU \
                 reference was used",
                device.name
            );
            eprintln!("penumbra: {note}");
            info.notes.push(note);
            ReferenceSource::Cpu
        }
        ReferenceSource::Gpu => {
            info.notes.push(
                "shadow truth traced on the device with ray queries (--reference gpu); AO's on \
                 the CPU"
                    .into(),
            );
            ReferenceSource::Gpu
        }
        ReferenceSource::Cpu => ReferenceSource::Cpu,
    };

    let total = (scenes.len() * variants.len()) as u64;
    let bar = if progress.mode() == crate::progress::Mode::Quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(total)
    };
    bar.set_length(total);
    // On a terminal the pipeline builds show in this bar's message; in a
    // log the one-line notice stands alone.
    let progress = progress.clone().with_host(bar.clone());
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{bar:32}] {pos}/{len} {msg} ({elapsed}, eta {eta})",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    let mut rows: Vec<Row> = Vec::new();
    for name in scenes.iter().filter(|_| !variants.is_empty()) {
        bar.set_message(format!("{name}: preparing"));
        let scene =
            Scene::from_name_or_path(name).with_context(|| format!("loading scene `{name}`"))?;
        for warning in &scene.warnings {
            bar.suspend(|| eprintln!("penumbra: warning: {warning}"));
        }
        let camera = camera_of(&scene, name, args.camera)?;
        let mut renderer = Renderer::new_with_progress(&gpu, &scene, progress.hook())
            .with_context(|| format!("preparing the renderer for `{name}`"))?;
        let base_ms = renderer.pipelines().compile_ms();
        for v in &variants {
            renderer
                .prepare(&v.settings)
                .with_context(|| format!("building the pipelines of `{}`", v.label))?;
        }
        progress.finish();
        renderer.set_progress(None);
        info.compile.push(Compile {
            scene: name.to_string(),
            base_ms,
            variants_ms: renderer.pipelines().compile_ms() - base_ms,
            pipelines: renderer.pipelines().len(),
        });

        bar.set_message(format!("{name}: reference"));
        let reference = scene_reference(
            &mut renderer,
            &scene,
            &camera,
            &variants,
            (args, reference_source),
            &bar,
        )
        .with_context(|| format!("computing the reference of `{name}`"))?;
        let mut export = args
            .images
            .as_ref()
            .map(|dir| {
                images::Export::new(dir, name, args.camera, &camera, args, &reference)
                    .with_context(|| format!("writing the reference images of `{name}`"))
            })
            .transpose()?;
        if let (Some(export), true) = (&mut export, scene.cameras.is_empty()) {
            export.framed_automatically();
        }
        let mut timers: Vec<measure::Timer> =
            variants.iter().map(|_| measure::Timer::default()).collect();
        for round in 0..args.rounds {
            for (v, timer) in variants.iter().zip(&mut timers) {
                bar.set_message(format!("{name}: {} (timing)", v.label));
                let warmup = if round == 0 {
                    measure::WARMUP_FRAMES
                } else {
                    1
                };
                let frames = measure::frames_in_round(args.frames, args.rounds, round);
                timer
                    .round(&mut renderer, &camera, v, warmup, frames)
                    .with_context(|| format!("timing `{}` on `{name}`", v.label))?;
                if args.rounds == 1 {
                    bar.inc(1);
                }
            }
        }
        for (v, timer) in variants.iter().zip(&timers) {
            bar.set_message(format!("{name}: {} (error)", v.label));
            let measured = measure::measure_errors(&mut renderer, &camera, v, &reference)
                .with_context(|| format!("measuring `{}` on `{name}`", v.label))?;
            if let Some(export) = &mut export {
                export
                    .variant(v, &measured.visibility)
                    .with_context(|| format!("writing the images of `{}` on `{name}`", v.label))?;
            }
            let truth = if v.family.is_shadow() {
                reference.truth_kind
            } else {
                Target::Ambient
            };
            rows.push(Row::new(
                name,
                v,
                truth,
                timer.timing(v.family),
                measured.errors,
            ));
            if args.rounds > 1 {
                bar.inc(1);
            }
        }
        if let Some(export) = export {
            let path = export.finish()?;
            bar.suspend(|| eprintln!("penumbra: wrote {}", path.display()));
        }
        renderer.finish()?;
    }
    bar.finish_and_clear();
    let messages = gpu.validation_log().messages();
    if !messages.is_empty() {
        for m in &messages {
            eprintln!("penumbra: validation: {}", m.text);
        }
        bail!(
            "{} validation message(s) during the benchmark",
            messages.len()
        );
    }

    report::mark_pareto(&mut rows);
    let choices = args
        .budget
        .map(|b| report::choose(&rows, b))
        .unwrap_or_default();
    let text = charts::font_available();
    if !text {
        let notice = format!(
            "no font found ({} or $PENUMBRA_CHART_FONT; Debian: fonts-dejavu-core): charts are drawn without text",
            charts::FONT_PATHS[0]
        );
        eprintln!("penumbra: {notice}");
        info.notes.push(notice);
    }
    let charts_dir = args.out.join("charts");
    let charts_drawn = match report::draw_charts(&charts_dir, &rows, text) {
        Ok(_) => true,
        Err(e) => {
            let notice = format!("charts not drawn: {e:#}");
            eprintln!("penumbra: {notice}");
            info.notes.push(notice);
            false
        }
    };
    let write = |file: &str, contents: &str| {
        let path = args.out.join(file);
        std::fs::write(&path, contents).with_context(|| format!("writing {}", path.display()))
    };
    write("results.csv", &report::csv(&rows))?;
    write("results.json", &report::json(&info, &rows, &choices)?)?;
    let mut markdown = report::markdown(&info, &rows, &choices, charts_drawn);
    if let Some(dir) = &args.sweeps {
        markdown += &sweeps::section(dir, &charts_dir, text)?;
    }
    write("report.md", &markdown)?;

    print_table(&rows);
    if let Some(budget) = args.budget {
        println!("\nbudget: MAE <= {budget}");
        for c in &choices {
            println!("  {}", report::choice_line(c, budget));
        }
    }
    eprintln!(
        "penumbra: wrote {} (results.csv, results.json, report.md, charts/)",
        args.out.display()
    );
    Ok(())
}

/// `--scaling geometry`: the one scene of `--scenes`, its `--camera`, the `--copies`.
fn scaling_geometry_run(options: &DeviceOptions, args: &BenchArgs, quiet: bool) -> Result<()> {
    let copies = scaling_geometry::copy_counts(&args.copies)?;
    let names = scene_names(args);
    let [name] = names[..] else {
        bail!(
            "--scaling geometry instances one scene; --scenes names {}",
            names.len()
        );
    };
    let scene =
        Scene::from_name_or_path(name).with_context(|| format!("loading scene `{name}`"))?;
    for warning in &scene.warnings {
        eprintln!("penumbra: warning: {warning}");
    }
    let camera = camera_of(&scene, name, args.camera)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let gpu = Gpu::new(options).context("creating the Vulkan device")?;
    let study = scaling_geometry::Study {
        name,
        scene: &scene,
        camera: &camera,
        copies: &copies,
        size: args.size,
        frames: args.frames,
        rounds: args.rounds,
    };
    scaling_geometry::geometry(&gpu, &args.out, &study)?;
    if !quiet {
        eprintln!(
            "penumbra: wrote {}",
            args.out.join("scaling-geometry.md").display()
        );
    }
    Ok(())
}

/// Where the benchmark's shadow truth is traced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ReferenceSource {
    /// The reference crate, on the CPU.
    Cpu,
    /// Ray queries on the device, at the same surface points.
    Gpu,
}

/// Captures depth and normals with the base settings and evaluates what
/// `variants` need at those points: the shadow truth from `source`, AO's
/// on the CPU.
fn scene_reference(
    renderer: &mut Renderer,
    scene: &Scene,
    camera: &Camera,
    variants: &[Variant],
    (args, source): (&BenchArgs, ReferenceSource),
    bar: &ProgressBar,
) -> Result<ScoredReference> {
    let base = RenderSettings {
        width: args.size.0,
        height: args.size.1,
        ..RenderSettings::default()
    };
    let frame = renderer.capture_frame(
        camera,
        &base,
        &[CaptureTarget::Depth, CaptureTarget::Normal],
    )?;
    let lights: Vec<_> = penumbra_passes::renderer::effective_lights(scene)
        .into_iter()
        .map(|mut l| {
            l.source_radius *= args.light_radius_scale;
            l
        })
        .collect();
    let reference = Reference::with_lights(scene, lights.clone())?;
    let points = reference.surface_points(&frame)?;
    let k = args.reference_samples;
    let shadows = variants.iter().any(|v| v.family.is_shadow());
    let traced = shadows && source == ReferenceSource::Gpu;
    let mut request = Request {
        hard: shadows && !traced,
        ..Request::default()
    };
    let soft = shadows && lights.iter().any(measure::has_size);
    // The soft map is the truth of every light with a size, whatever filter is scored.
    if soft && !traced {
        request = request.with_soft(SoftShadowParams {
            samples_per_axis: k,
        });
    }
    if let Some(v) = variants.iter().find(|v| v.family == Family::Ao) {
        request =
            request.with_ambient(AoParams::new(v.settings.ao.radius).with_samples_per_axis(k));
    }
    let mut maps = bar.suspend(|| reference.evaluate_points(&points, &request))?;
    if traced {
        let mut trace = |rays| traced_truth(renderer, camera, args, rays, &maps.foreground);
        maps.hard = Some(trace(1)?);
        if soft {
            maps.soft = Some(trace(k * k)?);
        }
    }
    ScoredReference::new(maps, lights)
}

/// Each light's visibility traced with `rays` rays per pixel (at the
/// surface points the CPU reference uses: the camera ray's exact hits),
/// NaN where `foreground` has no surface, as the reference fills them.
fn traced_truth(
    renderer: &mut Renderer,
    camera: &Camera,
    args: &BenchArgs,
    rays: u32,
    foreground: &[bool],
) -> Result<Vec<Vec<f32>>> {
    let settings = RenderSettings {
        width: args.size.0,
        height: args.size.1,
        shadows: ShadowSettings {
            light_radius_scale: args.light_radius_scale,
            ..ShadowSettings::with_filter(ShadowFilter::RayTraced { rays })
        },
        ..RenderSettings::default()
    };
    renderer.reset_shadow_history();
    let frame = renderer.capture_frame(camera, &settings, &[CaptureTarget::ShadowMask])?;
    let mut lights = frame
        .shadow_visibility
        .context("the traced truth has no shadow mask")?;
    for light in &mut lights {
        for (v, &surface) in light.iter_mut().zip(foreground) {
            if !surface {
                *v = f32::NAN;
            }
        }
    }
    Ok(lights)
}

fn print_table(rows: &[Row]) {
    let num = |v: Option<f64>, d: usize| v.map_or("-".to_string(), |v| format!("{v:.d$}"));
    println!(
        "{:<10} {:<9} {:<20} {:<7} {:>8} {:>8} {:>6} {:>8} {:>8} {:>8} {:>8} {:>8} {:>7} {:>7} {:>6}",
        "scene",
        "family",
        "variant",
        "truth",
        "gpu ms",
        "floor ms",
        "ratio",
        "resolve",
        "MAE",
        "RMSE",
        "miscl",
        "hard MAE",
        "FLIP",
        "SSIM",
        "pareto"
    );
    for r in rows {
        println!(
            "{:<10} {:<9} {:<20} {:<7} {:>8} {:>8} {:>6} {:>8} {:>8} {:>8} {:>8} {:>8} {:>7} {:>7} {:>6}",
            r.scene,
            r.family.name(),
            r.label,
            r.reference.name(),
            num(r.gpu_ms, 3),
            num(r.floor_ms, 3),
            num(r.ratio, 2),
            num(r.resolve_ms, 3),
            num(r.mae, 4),
            num(r.rmse, 4),
            num(r.misclassified, 4),
            num(r.hard.map(|e| e.mae), 4),
            num(r.flip, 4),
            num(r.ssim, 4),
            if r.pareto { "*" } else { "" }
        );
    }
}

/// `variants` less the ray-traced ones where `device` has no ray queries;
/// a note in `notes` (and on stderr) says which were skipped and why.
fn skip_untraceable(
    variants: Vec<variants::Variant>,
    device: &penumbra_device::DeviceInfo,
    notes: &mut Vec<String>,
) -> Vec<variants::Variant> {
    if device.features.ray_query {
        return variants;
    }
    let (kept, skipped): (Vec<_>, Vec<_>) = variants
        .into_iter()
        .partition(|v| !v.settings.traces_rays());
    if !skipped.is_empty() {
        let labels: Vec<&str> = skipped.iter().map(|v| v.label.as_str()).collect();
        let note = format!(
            "skipped {}: ray-traced variants need ray queries (VK_KHR_ray_query), which {} lacks",
            labels.join(", "),
            device.name
        );
        eprintln!("penumbra: {note}");
        notes.push(note);
    }
    kept
}
