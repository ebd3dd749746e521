//! `penumbra`: the command-line program.
//!
//! - `penumbra render SCENE --out PNG`: render a scene headless to a PNG (the main job).
//!   `--save-recipe FILE` also writes the command line's capture recipe;
//!   `penumbra render --recipe FILE` renders one again (see `recipe.rs`).
//! - `penumbra bench`: every variant's GPU time against its error (see `bench/mod.rs`).
//! - `penumbra info`: the Vulkan device, driver, limits and optional features,
//!   and what the cache folder holds.
//! - `penumbra view SCENE`: the interactive viewer (see `view.rs`).
//! - `penumbra regress DIR`: render a folder of recipes and compare each
//!   view with its golden (see `regress.rs`).
//!
//! A first run compiles shaders and builds pipelines before anything else;
//! `progress.rs` says so. Options that can be checked without the GPU
//! (output folders, counts) are checked before the device is created.

// Every unsafe block says why it is sound (issue 15); keep it that way.
#![warn(clippy::undocumented_unsafe_blocks)]

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use penumbra_device::{DeviceOptions, Gpu};
use penumbra_passes::ao::environment::EnvironmentImage;
use penumbra_passes::environment_lights::mean_luminance;
use penumbra_passes::scene::{Camera, Scene};
use penumbra_passes::settings::{AmbientSource, AoMethod, AoSettings};
use penumbra_passes::shadow::{
    BiasMode, CascadeFit, ContactShadowSettings, MomentKind, MomentSettings, ShadowFilter,
    ShadowSettings,
};
use penumbra_passes::{CaptureTarget, RenderSettings, Renderer};
use std::io::Write;
use std::path::PathBuf;

mod bench;
mod progress;
mod recipe;
mod regress;
mod view;

#[derive(Parser)]
#[command(
    name = "penumbra",
    version,
    about = "Penumbra: shadow and ambient-occlusion renderer on Vulkan"
)]
struct Cli {
    /// Enable the Vulkan validation layer with synchronization validation
    /// (also `PENUMBRA_VALIDATION=1`); any message fails the command.
    #[arg(long, global = true)]
    validation: bool,
    /// Pick the Vulkan device by index or name fragment (also `PENUMBRA_DEVICE`).
    #[arg(long, global = true)]
    device: Option<String>,
    /// Print no progress or notices (warnings and errors still show).
    #[arg(long, short, global = true)]
    quiet: bool,
    /// Bypass the on-disk caches (SPIR-V, pipelines, reference; also
    /// `PENUMBRA_NO_CACHE=1`) and Mesa's shader cache, to time a cold start.
    #[arg(long, global = true)]
    no_cache: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Print the chosen Vulkan device, driver, API version, key limits and optional features.
    Info,
    /// Render a scene headless and write a PNG.
    Render(RenderArgs),
    /// Open a window on a scene: orbit/fly camera, keys for shadow, AO and debug views.
    View(view::ViewArgs),
    /// Time every shadow/AO variant on the GPU and measure its error against the ray-traced reference.
    Bench(bench::BenchArgs),
    /// Render every recipe in a folder, compare each view with its golden beside it, report (--bless writes the goldens).
    Regress(regress::RegressArgs),
}

/// Shadow filters selectable on the command line.
#[derive(Clone, Copy, ValueEnum)]
enum ShadowArg {
    /// No shadows.
    Off,
    /// One nearest depth compare.
    Hard,
    /// Hardware 2x2 comparison filtering.
    Hw2x2,
    /// N x N hardware taps (--grid-size 3|5|7).
    Grid,
    /// Poisson-disk PCF with --taps taps, rotated per pixel.
    Poisson,
    /// Jittered stratified grid of --taps taps.
    Jittered,
    /// Poisson PCF with four probe taps; the full kernel only in penumbrae.
    Adaptive,
    /// Percentage-closer soft shadows (--blocker-taps, --taps).
    Pcss,
    /// PCSS that skips both kernels where a subgroup's blocker probes agree (lit or umbra).
    PcssAdaptive,
    /// Variance shadow map (filterable; --moment-bits, --moment-blur, --bleed-reduction).
    Vsm,
    /// Exponential VSM with the positive warp (--evsm-exponents).
    Evsm2,
    /// Exponential VSM with both warps.
    Evsm4,
    /// Four-moment shadow map (Hamburger bound).
    Msm,
    /// Rays traced with ray queries, no map (--rays per light; 1: hard).
    RayTraced,
    /// PCSS 16x16, with --rays rays traced where it cannot decide.
    Hybrid,
}

/// Depth-bias modes.
#[derive(Clone, Copy, ValueEnum)]
enum BiasArg {
    /// Constant offset in depth units.
    Constant,
    /// Hardware slope-scaled bias.
    Slope,
    /// Normal offset in shadow texels.
    NormalOffset,
    /// Receiver-plane depth bias.
    ReceiverPlane,
    /// Derived from texel size and receiver slope (default).
    Auto,
}

/// Cascade fit modes.
#[derive(Clone, Copy, ValueEnum)]
enum FitArg {
    /// Bounding sphere snapped to texels: no shimmer.
    Stable,
    /// Asymmetric frustum fitted to slice and scene.
    Tight,
}

/// Ambient-occlusion methods selectable on the command line.
#[derive(Clone, Copy, ValueEnum)]
enum AoArg {
    /// No ambient occlusion.
    Off,
    /// Cosine-weighted hemisphere samples.
    Hemisphere,
    /// Screen-space disc obscurance (cheapest).
    Disc,
    /// Horizon-based (GTAO: slices x steps, analytic visible arc).
    Horizon,
    /// Directional occlusion of the sky with one indirect bounce.
    Ssdo,
    /// Cosine-weighted rays traced against the scene (needs ray queries).
    RayTraced,
}

/// Sources of the ambient light.
#[derive(Clone, Copy, ValueEnum)]
enum AmbientArg {
    /// The built-in sky (SH irradiance).
    Sky,
    /// The uniform ambient colour.
    Uniform,
}

/// The `--ao*` options.
#[derive(clap::Args)]
struct AoArgs {
    /// Ambient-occlusion method.
    #[arg(long, value_enum, default_value = "hemisphere")]
    ao: AoArg,
    /// Samples per pixel (4..=64): rays, disc taps, SSDO directions, or horizon depth taps.
    #[arg(long, default_value_t = AoSettings::default().samples)]
    ao_samples: u32,
    /// Horizon slices (1..=8, at most samples / 2).
    #[arg(long, default_value_t = AoSettings::default().slices)]
    ao_slices: u32,
    /// Occlusion radius in world units (meters).
    #[arg(long, default_value_t = AoSettings::default().radius)]
    ao_radius: f32,
    /// Hemisphere and SSDO: spread each ray's test point from R towards the
    /// surface (0..=1; 1 is the classic SSDO's random offset).
    #[arg(long, default_value_t = AoSettings::default().ray_jitter)]
    ao_ray_jitter: f32,
    /// Hemisphere: test points per ray (1..=4; more catch thinner occluders).
    #[arg(long, default_value_t = AoSettings::default().ray_points)]
    ao_ray_points: u32,
    /// Compute occlusion at half resolution.
    #[arg(long)]
    ao_half_res: bool,
    /// Skip the depth-aware blur.
    #[arg(long)]
    ao_no_blur: bool,
    /// Accumulate the occlusion (and SSDO's irradiance) over frames: the
    /// sampling pattern moves every frame and a history that follows the
    /// camera averages them (see --frames).
    #[arg(long)]
    ao_temporal: bool,
    /// Also darken the direct light by the ambient visibility.
    #[arg(long)]
    ao_diffuse: bool,
    /// Do not light the ambient term along the bent normal.
    #[arg(long)]
    ao_no_bent_normal: bool,
    /// SSDO bounce strength (0: no bounce).
    #[arg(long, default_value_t = AoSettings::default().bounce)]
    ao_bounce: f32,
    /// Where the ambient light comes from.
    #[arg(long, value_enum, default_value = "sky")]
    ambient: AmbientArg,
    /// Scale of the sky's radiance.
    #[arg(long, default_value_t = AoSettings::default().sky_intensity)]
    sky_intensity: f32,
    /// Also write the ambient visibility (white: unoccluded) as a grey PNG.
    #[arg(long)]
    ao_out: Option<PathBuf>,
}

fn ao_settings(args: &AoArgs) -> AoSettings {
    AoSettings {
        method: match args.ao {
            AoArg::Off => AoMethod::Off,
            AoArg::Hemisphere => AoMethod::Hemisphere,
            AoArg::Disc => AoMethod::Disc,
            AoArg::Horizon => AoMethod::Horizon,
            AoArg::Ssdo => AoMethod::Ssdo,
            AoArg::RayTraced => AoMethod::RayTraced,
        },
        samples: args.ao_samples,
        slices: args.ao_slices,
        radius: args.ao_radius,
        ray_jitter: args.ao_ray_jitter,
        ray_points: args.ao_ray_points,
        half_resolution: args.ao_half_res,
        blur: !args.ao_no_blur,
        affects_diffuse: args.ao_diffuse,
        bent_normals: !args.ao_no_bent_normal,
        bounce: args.ao_bounce,
        ambient: match args.ambient {
            AmbientArg::Sky => AmbientSource::Sky,
            AmbientArg::Uniform => AmbientSource::Uniform,
        },
        sky_intensity: args.sky_intensity,
        temporal: args.ao_temporal,
    }
}

#[derive(clap::Args)]
struct RenderArgs {
    /// A built-in scene (demo, bench, room, street, crevices, plaza, foliage, forest, gallery) or a path
    /// to a .gltf/.glb file.
    #[arg(default_value = "demo")]
    scene: String,
    /// Which of the scene's cameras to use (0-based); without cameras the scene is framed automatically.
    #[arg(long, default_value_t = 0)]
    camera: usize,
    /// Output image size as WIDTHxHEIGHT.
    #[arg(long, default_value = "1280x720", value_parser = parse_size)]
    size: (u32, u32),
    /// Frames to render (at least 1; the last one is written); more than one shows progress and steadies timings.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    frames: u32,
    /// Output PNG path.
    #[arg(long, default_value = "penumbra.png")]
    out: PathBuf,
    /// Move the camera this many meters along its right axis every frame
    /// (frame 0 at the scene's camera), to time camera motion: with
    /// `--stats`, what the shadow cache redraws or scrolls.
    #[arg(
        long,
        value_name = "METERS",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    strafe: f32,
    /// Shadow method.
    #[arg(long, value_enum, default_value = "pcss")]
    shadows: ShadowArg,
    /// Filter taps (poisson, jittered, adaptive, pcss).
    #[arg(long, default_value_t = 16)]
    taps: u32,
    /// Rays per light per pixel of `--shadows ray-traced` (1: the hard
    /// shadow; more: soft, over the light's source), and per traced lookup
    /// of `--shadows hybrid`.
    #[arg(long, default_value_t = 1)]
    rays: u32,
    /// Blocker-search taps (pcss).
    #[arg(long, default_value_t = 16)]
    blocker_taps: u32,
    /// Grid filter size (3, 5, 7).
    #[arg(long, default_value_t = 3)]
    grid_size: u32,
    /// Kernel radius in texels (poisson, jittered, adaptive).
    #[arg(long, default_value_t = 1.5)]
    filter_radius: f32,
    /// Scale every light's source radius (soft shadow size) by this factor.
    #[arg(long, default_value_t = 1.0)]
    light_radius_scale: f32,
    /// Depth-bias mode.
    #[arg(long, value_enum, default_value = "auto")]
    bias: BiasArg,
    /// Cascades per directional light (1..=8).
    #[arg(long, default_value_t = 4)]
    cascades: u32,
    /// Cascade fit mode.
    #[arg(long, value_enum, default_value = "stable")]
    fit: FitArg,
    /// Split cascades over the whole view depth instead of the visible depth
    /// range (which comes from a depth reduction of an earlier frame, so it
    /// takes effect from the third frame: see --frames).
    #[arg(long)]
    no_depth_range_fit: bool,
    /// Shadow atlas budget side in texels (a power of two).
    #[arg(long, default_value_t = 8192)]
    atlas_size: u32,
    /// Evaluate every light at every pixel instead of only the lights in
    /// each screen tile's light list (the same image, slower: the baseline
    /// the lists are measured against).
    #[arg(long)]
    no_light_lists: bool,
    /// Light the frame in a pass of its own after the shadow resolve, instead
    /// of letting the resolve shade the pixels (the same image within a code
    /// value: the baseline the fused pass is measured against).
    #[arg(long)]
    separate_lighting: bool,
    /// Cull clusters and draw them on the CPU, one draw call each, instead
    /// of culling on the device with one indirect draw per pipeline (the
    /// baseline; also what runs on a device without indirect draws).
    #[arg(long)]
    cpu_culling: bool,
    /// Keep the camera's clusters hidden behind others (device culling's
    /// two-phase occlusion test against a depth pyramid): the baseline.
    #[arg(long)]
    no_occlusion_culling: bool,
    /// Also run and time each pass's floor (the same inputs and outputs with
    /// the math left out: the G-buffer's triangles depth-only, each shadow
    /// tile with an empty fragment stage...), as `bench` does; see `--stats`.
    #[arg(long)]
    measure_floors: bool,
    /// Draw every shadow tile every frame instead of keeping the atlas and
    /// redrawing only the tiles whose content changed (the same image:
    /// the baseline the cache is measured against).
    #[arg(long)]
    no_shadow_cache: bool,
    /// Cached tiles that moved by whole texels (cascades following the
    /// camera) scroll, copying what the atlas holds and drawing only the
    /// exposed strips, when they draw at least this many caster triangles;
    /// lighter ones are drawn whole. 0 scrolls every one.
    #[arg(long, value_name = "TRIANGLES", default_value_t = penumbra_passes::shadow::ShadowSettings::default().scroll_min_triangles)]
    scroll_min_triangles: u64,
    /// Add screen-space contact shadows: a march toward each light through
    /// the depth buffer restores the shadow at the base of casters that the
    /// map's texels and bias detach.
    #[arg(long)]
    contact_shadows: bool,
    /// Accumulate each light's visibility over frames: the filters'
    /// rotated patterns move every frame and a history that follows the
    /// camera averages them (see --frames).
    #[arg(long)]
    shadows_temporal: bool,
    /// Samples of the contact-shadow march.
    #[arg(long, value_name = "N", default_value_t = ContactShadowSettings::default().steps)]
    contact_steps: u32,
    /// Length of the contact-shadow march toward the light, meters.
    #[arg(long, value_name = "METERS", default_value_t = ContactShadowSettings::default().length)]
    contact_length: f32,
    /// How thick visible surfaces are assumed by the contact-shadow march, meters.
    #[arg(long, value_name = "METERS", default_value_t = ContactShadowSettings::default().thickness)]
    contact_thickness: f32,
    /// Bits per channel of a filterable map's moments (vsm, evsm2, evsm4, msm): 16 or 32.
    #[arg(long, value_name = "BITS", default_value_t = 32)]
    moment_bits: u32,
    /// Side of a filterable map's box prefilter in texels (odd; 1: none).
    #[arg(long, value_name = "TEXELS", default_value_t = MomentSettings::default().blur)]
    moment_blur: u32,
    /// Light-bleeding reduction of filterable maps, 0..0.95 (0: the plain bound).
    #[arg(long, value_name = "AMOUNT", default_value_t = MomentSettings::default().bleed_reduction)]
    bleed_reduction: f32,
    /// EVSM exponents, positive and negative warp (clamped to what the moments' bits hold).
    #[arg(long, value_name = "POS,NEG", value_delimiter = ',', num_args = 2, default_values_t = MomentSettings::default().exponents)]
    evsm_exponents: Vec<f32>,
    #[command(flatten)]
    ao: AoArgs,
    /// Exposure (radiance multiplier before the tone curve).
    #[arg(long, default_value_t = RenderSettings::default().exposure)]
    exposure: f32,
    /// Print per-pass timings (median over the frames), the shadow atlas and
    /// the shadow resolve variant (`shadow_resolve`: filter, shader defines) as JSON on stdout.
    #[arg(long)]
    stats: bool,
    /// Write a Chrome trace (JSON; opens in Perfetto or chrome://tracing) of
    /// every frame's GPU pass times and CPU recording times.
    #[arg(long)]
    trace: Option<PathBuf>,
    /// Write a debug view instead of the lit image.
    #[arg(long, value_enum)]
    view: Option<view::ViewArg>,
    /// The light `--view visibility` shows.
    #[arg(long, default_value_t = 0)]
    view_light: u32,
    /// Render the recipe FILE (scene, camera, frames, size, settings,
    /// views) instead of a command line. Only --out goes with it (every
    /// other option is refused: the recipe decides); several views are
    /// written to --out's name with `-VIEW` appended (shot-lit.png, shot-ao.png).
    #[arg(long, value_name = "FILE", conflicts_with_all = RECIPE_CONFLICTS)]
    recipe: Option<PathBuf>,
    /// After rendering, write the recipe of this command line (scene,
    /// --camera, --frames, size, every setting, --view) to FILE as JSON.
    /// Recipes do not carry --sky.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["sky", "sky_lights"])]
    save_recipe: Option<PathBuf>,
    /// Light the ambient term (--ambient sky) from this equirectangular
    /// Radiance HDR map (2:1) instead of the built-in sky.
    #[arg(long, value_name = "FILE")]
    sky: Option<PathBuf>,
    /// Turn --sky about the vertical by this many degrees (from -Z toward +X).
    #[arg(
        long,
        value_name = "DEGREES",
        default_value_t = 0.0,
        requires = "sky",
        allow_negative_numbers = true
    )]
    sky_rotation: f32,
    /// Cut the environment's bright part (the built-in sky's or --sky's)
    /// into this many shadowed directional lights by median cut; the rest
    /// stays ambient.
    #[arg(long, value_name = "N", default_value_t = 0)]
    sky_lights: usize,
    /// What --sky-lights counts as bright: luminance above this many times
    /// the map's mean.
    #[arg(long, value_name = "FACTOR", default_value_t = penumbra_passes::environment_lights::DEFAULT_THRESHOLD_FACTOR)]
    sky_light_threshold: f32,
}

/// The render options a recipe decides, refused beside `--recipe`.
const RECIPE_CONFLICTS: [&str; 58] = [
    "rays",
    "scene",
    "camera",
    "strafe",
    "size",
    "frames",
    "shadows",
    "taps",
    "blocker_taps",
    "grid_size",
    "filter_radius",
    "light_radius_scale",
    "bias",
    "cascades",
    "fit",
    "no_depth_range_fit",
    "atlas_size",
    "no_light_lists",
    "separate_lighting",
    "cpu_culling",
    "no_occlusion_culling",
    "measure_floors",
    "no_shadow_cache",
    "scroll_min_triangles",
    "contact_shadows",
    "contact_steps",
    "contact_length",
    "contact_thickness",
    "shadows_temporal",
    "moment_bits",
    "moment_blur",
    "bleed_reduction",
    "evsm_exponents",
    "sky",
    "sky_rotation",
    "sky_lights",
    "sky_light_threshold",
    "ao",
    "ao_samples",
    "ao_slices",
    "ao_radius",
    "ao_ray_jitter",
    "ao_ray_points",
    "ao_temporal",
    "ao_half_res",
    "ao_no_blur",
    "ao_diffuse",
    "ao_no_bent_normal",
    "ao_bounce",
    "ambient",
    "sky_intensity",
    "ao_out",
    "exposure",
    "stats",
    "trace",
    "view",
    "view_light",
    "save_recipe",
];

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("`{s}` is not WIDTHxHEIGHT, e.g. 1280x720"))?;
    let parse = |v: &str| {
        v.trim()
            .parse::<u32>()
            .map_err(|_| format!("`{v}` in `{s}` is not a positive integer"))
    };
    let (w, h) = (parse(w)?, parse(h)?);
    if w == 0 || h == 0 {
        return Err(format!("size `{s}` must be at least 1x1"));
    }
    Ok((w, h))
}

fn main() {
    tracing_subscriber::fmt()
        .with_env_filter(
            // winit warns about harmless X server quirks (Xvfb has no XSETTINGS).
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| "warn,winit=error".into()),
        )
        .with_writer(std::io::stderr)
        // Colour codes are for a terminal; a log or a pipe gets plain text.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    let cli = Cli::parse();
    if cli.no_cache {
        // Read by the device crate and by Mesa when the device is created,
        // which is later and on this thread: no other thread reads the
        // environment yet.
        std::env::set_var("PENUMBRA_NO_CACHE", "1");
        std::env::set_var("MESA_SHADER_CACHE_DISABLE", "true");
    }
    if let Err(e) = run(cli) {
        eprintln!("penumbra: error: {e:#}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> Result<()> {
    let options = DeviceOptions {
        validation: cli.validation.then_some(true),
        device: cli.device,
        ..DeviceOptions::default()
    };
    let progress = progress::Progress::new(progress::Mode::detect(cli.quiet));
    match cli.command {
        Command::Info => {
            let gpu = Gpu::new(&options).context("creating the Vulkan device")?;
            print!("{}", gpu.info());
            print!("{}", cache_report());
        }
        Command::Render(args) => render(&options, &args, &progress)?,
        Command::View(args) => view::run(&options, &args, &progress)?,
        Command::Bench(args) => bench::run(&options, &args, &progress)?,
        Command::Regress(args) => regress::run(&options, &args, &progress)?,
    }
    Ok(())
}

/// The cache folder and what it holds, for `penumbra info`.
fn cache_report() -> String {
    use penumbra_device::pipeline::stored_pipeline_caches;
    use penumbra_device::shader::{cache_dir_setting, cached_spirv, caches_disabled};
    let kib = |bytes: u64| bytes.div_ceil(1024);
    let Some(dir) = cache_dir_setting() else {
        return "cache: none (no PENUMBRA_CACHE_DIR, XDG_CACHE_HOME or HOME)\n".to_string();
    };
    let mut out = format!("cache: {}", dir.display());
    if caches_disabled() {
        out.push_str(" (bypassed: --no-cache or PENUMBRA_NO_CACHE)");
    } else if !dir.is_dir() {
        out.push_str(" (empty: the first render fills it)");
    }
    out.push('\n');
    let (shaders, shader_bytes) = cached_spirv(&dir);
    out.push_str(&format!(
        "  shaders: {shaders} SPIR-V modules ({} KiB)\n",
        kib(shader_bytes)
    ));
    let caches = stored_pipeline_caches(&dir);
    if caches.is_empty() {
        out.push_str("  pipelines: 0 (no pipeline cache yet)\n");
    }
    for c in caches {
        let file = c.path.file_name().unwrap_or_default().to_string_lossy();
        out.push_str(&format!(
            "  pipelines: {} ({file}, {} KiB)\n",
            c.pipelines,
            kib(c.bytes)
        ));
    }
    out
}

/// Fails unless `path` can be written as a PNG: its folder exists and its
/// name ends in `.png`, checked before any GPU work so a typo costs nothing.
fn check_png_path(option: &str, path: &std::path::Path) -> Result<()> {
    check_folder(option, path)?;
    if !path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"))
    {
        bail!(
            "{option} {}: the output is a PNG, so the name must end in .png",
            path.display()
        );
    }
    Ok(())
}

/// Fails unless the folder `path` would be written into exists.
fn check_folder(option: &str, path: &std::path::Path) -> Result<()> {
    if path.as_os_str().is_empty() {
        bail!("{option} is empty: give a file name");
    }
    if path.is_dir() {
        bail!("{option} {}: names a folder, not a file", path.display());
    }
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() && !dir.is_dir() => bail!(
            "{option} {}: the folder {} does not exist",
            path.display(),
            dir.display()
        ),
        _ => Ok(()),
    }
}

fn shadow_settings(args: &RenderArgs) -> ShadowSettings {
    let moments = |kind| ShadowFilter::Moments {
        kind,
        bits: args.moment_bits,
    };
    let mut s = ShadowSettings::with_filter(match args.shadows {
        ShadowArg::Off => ShadowFilter::Off,
        ShadowArg::Hard => ShadowFilter::Hard,
        ShadowArg::Hw2x2 => ShadowFilter::Hw2x2,
        ShadowArg::Grid => ShadowFilter::Grid {
            size: args.grid_size,
        },
        ShadowArg::Poisson => ShadowFilter::Poisson { taps: args.taps },
        ShadowArg::Jittered => ShadowFilter::Jittered { taps: args.taps },
        ShadowArg::Adaptive => ShadowFilter::Adaptive { taps: args.taps },
        ShadowArg::Pcss | ShadowArg::PcssAdaptive => ShadowFilter::Pcss {
            blocker_taps: args.blocker_taps,
            filter_taps: args.taps,
            adaptive: matches!(args.shadows, ShadowArg::PcssAdaptive),
        },
        ShadowArg::Vsm => moments(MomentKind::Vsm),
        ShadowArg::Evsm2 => moments(MomentKind::Evsm2),
        ShadowArg::Evsm4 => moments(MomentKind::Evsm4),
        ShadowArg::Msm => moments(MomentKind::Msm),
        ShadowArg::RayTraced => ShadowFilter::RayTraced { rays: args.rays },
        ShadowArg::Hybrid => ShadowFilter::Hybrid { rays: args.rays },
    });
    s.moments = MomentSettings {
        blur: args.moment_blur,
        bleed_reduction: args.bleed_reduction,
        exponents: [args.evsm_exponents[0], args.evsm_exponents[1]],
    };
    s.filter_radius = args.filter_radius;
    s.light_radius_scale = args.light_radius_scale;
    s.bias.mode = match args.bias {
        BiasArg::Constant => BiasMode::Constant,
        BiasArg::Slope => BiasMode::SlopeScaled,
        BiasArg::NormalOffset => BiasMode::NormalOffset,
        BiasArg::ReceiverPlane => BiasMode::ReceiverPlane,
        BiasArg::Auto => BiasMode::Auto,
    };
    s.cascades.count = args.cascades;
    s.cascades.depth_range_fit = !args.no_depth_range_fit;
    s.cascades.fit = match args.fit {
        FitArg::Stable => CascadeFit::Stable,
        FitArg::Tight => CascadeFit::Tight,
    };
    s.atlas_size = args.atlas_size;
    s.cache_tiles = !args.no_shadow_cache;
    s.scroll_min_triangles = args.scroll_min_triangles;
    s.contact = ContactShadowSettings {
        enabled: args.contact_shadows,
        steps: args.contact_steps,
        length: args.contact_length,
        thickness: args.contact_thickness,
    };
    s.temporal = args.shadows_temporal;
    s
}

/// Camera `index` of `scene` (named `name` in the error), or one that frames
/// the whole scene when the scene has no cameras.
pub(crate) fn scene_camera(scene: &Scene, name: &str, index: usize) -> Result<Camera> {
    match scene.cameras.get(index) {
        Some(c) => Ok(c.clone()),
        None if scene.cameras.is_empty() => Ok(Camera::framing(&scene.bounds())),
        None => bail!(
            "scene `{name}` has {} camera(s); --camera {index} does not exist",
            scene.cameras.len()
        ),
    }
}
fn render(options: &DeviceOptions, args: &RenderArgs, progress: &progress::Progress) -> Result<()> {
    if let Some(path) = &args.recipe {
        return recipe::render(options, path, &args.out, progress);
    }
    let start = std::time::Instant::now();
    if !args.strafe.is_finite() {
        bail!("--strafe {}: give a finite distance in meters", args.strafe);
    }
    if !args.sky_rotation.is_finite() {
        bail!(
            "--sky-rotation {}: give a finite angle in degrees",
            args.sky_rotation
        );
    }
    if !(args.sky_light_threshold.is_finite() && args.sky_light_threshold >= 0.0) {
        bail!(
            "--sky-light-threshold {}: give a non-negative factor",
            args.sky_light_threshold
        );
    }
    let most = penumbra_passes::environment_lights::MAX_LIGHTS;
    if args.sky_lights > most {
        bail!("--sky-lights {}: at most {most}", args.sky_lights);
    }
    check_png_path("--out", &args.out)?;
    if let Some(path) = &args.save_recipe {
        check_folder("--save-recipe", path)?;
    }
    if let Some(path) = &args.ao.ao_out {
        check_png_path("--ao-out", path)?;
    }
    if let Some(path) = &args.trace {
        check_folder("--trace", path)?;
    }
    let scene = Scene::from_name_or_path(&args.scene)
        .with_context(|| format!("loading scene `{}`", args.scene))?;
    for warning in &scene.warnings {
        eprintln!("penumbra: warning: {warning}");
    }
    let camera = scene_camera(&scene, &args.scene, args.camera)?;
    tracing::info!("creating the Vulkan device");
    let gpu = Gpu::new(options).context("creating the Vulkan device")?;
    let mut renderer = Renderer::new_with_progress(&gpu, &scene, progress.hook())
        .context("preparing the renderer")?;
    if args.sky.is_some() || args.sky_lights > 0 {
        let (name, map) = match &args.sky {
            Some(path) => (
                path.display().to_string(),
                EnvironmentImage::read_hdr(path)?.rotated(args.sky_rotation),
            ),
            None => ("sky.hdr".to_string(), EnvironmentImage::builtin_sky()?),
        };
        let threshold = args.sky_light_threshold * mean_luminance(&map);
        let lights =
            renderer.set_environment_with_lights(&name, &map, args.sky_lights, threshold)?;
        if args.sky_lights > 0 && progress.mode() != progress::Mode::Quiet {
            eprintln!(
                "penumbra: {} environment light(s) from {name} above luminance {threshold:.3}",
                lights.len()
            );
        }
    }
    let settings = RenderSettings {
        width: args.size.0,
        height: args.size.1,
        exposure: args.exposure,
        shadows: shadow_settings(args),
        ao: ao_settings(&args.ao),
        debug_view: args.view.map(|v| v.debug_view(args.view_light)),
        light_lists: !args.no_light_lists,
        shade_in_resolve: !args.separate_lighting,
        device_culling: !args.cpu_culling,
        occlusion_culling: !args.no_occlusion_culling,
        measure_floors: args.measure_floors,
        ..RenderSettings::default()
    };
    // The settings' own pipelines (the shadow resolve variant, a debug
    // view) are built now, so the progress covers them and ends before the frames.
    renderer.prepare(&settings)?;
    renderer.set_progress(None);
    progress.first_frame();
    let frames = args.frames;
    let show_frames = frames > 1 && progress.mode() == progress::Mode::Terminal;
    let mut last = None;
    for i in 0..frames {
        let captures: &[CaptureTarget] = if i + 1 == frames {
            if args.ao.ao_out.is_some() {
                &[CaptureTarget::Display, CaptureTarget::AmbientVisibility]
            } else {
                &[CaptureTarget::Display]
            }
        } else {
            &[]
        };
        let mut moved = camera.clone();
        moved.position += camera.rotation * glam::Vec3::X * (args.strafe * i as f32);
        let submission = renderer.render(&moved, &settings, captures)?;
        if i == 0 {
            // The spinner lasts until the driver's first-use compiles are done.
            if progress.mode() == progress::Mode::Terminal {
                renderer.executor().wait(submission)?;
            }
            progress.finish();
        }
        last = Some(submission);
        // A counter redrawn with \r is for a terminal; a log gets the final line only.
        if show_frames {
            eprint!("\rpenumbra: frame {}/{frames}", i + 1);
            let _ = std::io::stderr().flush();
        }
    }
    if show_frames {
        eprintln!();
    }
    let submission = last.context("no frame rendered")?;
    let frame = renderer.read_capture(submission)?;
    if let Some(path) = &args.ao.ao_out {
        let visibility = frame
            .ambient_visibility
            .as_ref()
            .context("--ao-out needs an --ao method")?;
        let grey: Vec<u8> = visibility
            .iter()
            .map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8)
            .collect();
        image::save_buffer(
            path,
            &grey,
            frame.width,
            frame.height,
            image::ExtendedColorType::L8,
        )
        .with_context(|| format!("writing {}", path.display()))?;
    }
    let image = frame
        .display_capture()
        .context("the display image was not captured")?;
    image::save_buffer(
        &args.out,
        &image.rgba,
        image.width,
        image.height,
        image::ExtendedColorType::Rgba8,
    )
    .with_context(|| format!("writing {}", args.out.display()))?;
    renderer.finish()?;
    if progress.mode() != progress::Mode::Quiet {
        eprintln!(
            "penumbra: wrote {} ({}x{}, scene `{}`, {} triangles) in {:.0} ms",
            args.out.display(),
            image.width,
            image.height,
            args.scene,
            scene.triangle_count(),
            start.elapsed().as_secs_f64() * 1e3
        );
    }
    if let Some(path) = &args.trace {
        let trace = renderer.executor().profile().to_chrome_trace();
        std::fs::write(path, serde_json::to_string(&trace)?)
            .with_context(|| format!("writing {}", path.display()))?;
        if progress.mode() != progress::Mode::Quiet {
            eprintln!("penumbra: wrote the trace {}", path.display());
        }
    }
    if args.stats {
        let profile = renderer.executor().profile();
        // The resolve variant the frames bound, so a reader can tell which
        // filter ran, not only that a resolve pass did.
        let resolve = renderer.resolve_variant().map(|variant| {
            serde_json::json!({
                "filter": settings.shadows.filter.label(),
                "variant": variant.label(),
                "built": renderer.pipelines().get(variant).is_ok(),
            })
        });
        let json = serde_json::json!({
            "profile": profile.to_json(),
            "pipelines": renderer.pipelines().len(),
            "pipeline_compile_ms": renderer.pipelines().compile_ms(),
            "transient_bytes": renderer.executor().memory_stats().transient_bytes,
            "transient_bytes_saved": renderer.executor().memory_stats().bytes_saved,
            "gbuffer": renderer.geometry_stats(),
            "shadows": renderer.shadow_stats(),
            "shadow_resolve": resolve,
        });
        println!("{}", serde_json::to_string_pretty(&json)?);
    }
    let messages = gpu.validation_log().messages();
    if !messages.is_empty() {
        for m in &messages {
            eprintln!("penumbra: validation: {}", m.text);
        }
        bail!("{} validation message(s) during the render", messages.len());
    }
    if let Some(path) = &args.save_recipe {
        let recipe = recipe::command_line_recipe(path, &args.scene, args.camera, frames, &settings);
        recipe::save(&recipe, path, progress.mode() == progress::Mode::Quiet)?;
    }
    Ok(())
}
