//! `penumbra view SCENE`: the interactive viewer.
//!
//! A winit window with a Vulkan swapchain (`penumbra_device::surface`); each
//! frame the renderer writes into the acquired swapchain image through the
//! embedding API (`Renderer::render_into_with`), whose submission waits on
//! the acquire semaphore and signals the present semaphore.
//!
//! Controls:
//! - left drag: orbit around the target; right drag: look around (fly);
//!   middle drag: pan; wheel: zoom; W A S D: move, Q / E: down / up
//!   (Shift: faster);
//! - 0: shadows off; 1-9: shadow filter families (hard, hw2x2, grid,
//!   Poisson, jittered, adaptive, PCSS, adaptive PCSS, filterable maps),
//!   pressing the same key again cycles the family's sizes (or kinds);
//! - C: cascade count (1-4); F: cascade fit (stable / tight);
//! - O: ambient-occlusion method; V: debug view (cascades, atlas,
//!   visibility, AO, bent normals, lit); Y: vsync on/off;
//! - R: save the current camera (as an explicit pose), settings and debug
//!   view as a recipe, `penumbra-recipe-N.json` (the first free N) in the
//!   working folder or `--recipe-dir`, with the frame beside it as
//!   `penumbra-recipe-N.VIEW.png` (the golden name `penumbra regress`
//!   reads); `penumbra render --recipe` renders it again;
//! - H: print this help; Esc: quit.
//!
//! `--save-recipe-at-exit FILE` does what R does on the last frame of
//! `--frames` (the frame beside it as FILE with `.png`), so a test can save
//! a recipe without a keyboard; `--orbit DEGREES` starts the camera orbited
//! away from the scene's camera, so that test shows the pose is saved.
//!
//! The title shows the settings and the median GPU time of each pass group
//! over the last frames.

use anyhow::{anyhow, bail, Context, Result};
use glam::{Quat, Vec3};
use penumbra_device::ash::vk;
use penumbra_device::surface::{Surface, Swapchain};
use penumbra_device::{DeviceOptions, Gpu};
use penumbra_frame::execute::{SemaphoreOp, SubmitSync};
use penumbra_passes::recipe::{scene_reference, Recipe, RecipeCamera, RecipeView};
use penumbra_passes::scene::{Camera, Scene};
use penumbra_passes::settings::AoMethod;
use penumbra_passes::shadow::{CascadeFit, ShadowFilter};
use penumbra_passes::{
    CaptureTarget, DebugView, ExternalTarget, PassesError, RenderSettings, Renderer,
};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};
use winit::application::ApplicationHandler;
use winit::dpi::PhysicalSize;
use winit::event::{
    DeviceEvent, DeviceId, ElementState, MouseButton, MouseScrollDelta, WindowEvent,
};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::{KeyCode, ModifiersState, PhysicalKey};
use winit::raw_window_handle::{HasDisplayHandle, HasWindowHandle};
use winit::window::{Window, WindowId};

/// Debug views selectable on the command line.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum ViewArg {
    /// Cascade index of the first directional light per pixel.
    Cascades,
    /// The shadow atlas depth with tile outlines.
    Atlas,
    /// The shadow visibility of one light (`--view-light`).
    Visibility,
    /// The ambient visibility (needs an AO method).
    Ao,
    /// The AO pass's bent normals (hemisphere, horizon or SSDO).
    BentNormals,
    /// Lights in each pixel's tiled light list (grey: count / all lights).
    LightLists,
    /// Where the hybrid traced one light (`--view-light`; red) instead of
    /// trusting its map (needs `--shadows hybrid`).
    Traced,
}

impl ViewArg {
    /// The renderer's debug view (`light` for `visibility`).
    pub fn debug_view(self, light: u32) -> DebugView {
        match self {
            ViewArg::Cascades => DebugView::Cascades,
            ViewArg::Atlas => DebugView::Atlas,
            ViewArg::Visibility => DebugView::Visibility { light },
            ViewArg::Ao => DebugView::Ao,
            ViewArg::BentNormals => DebugView::BentNormals,
            ViewArg::LightLists => DebugView::LightLists,
            ViewArg::Traced => DebugView::Traced { light },
        }
    }
}

/// `penumbra view` options.
#[derive(clap::Args)]
pub struct ViewArgs {
    /// A built-in scene (demo, bench, room, street, crevices, plaza, foliage, forest, gallery) or a
    /// .gltf/.glb path.
    #[arg(default_value = "demo")]
    scene: String,
    /// Which of the scene's cameras to start from (0-based).
    #[arg(long, default_value_t = 0)]
    camera: usize,
    /// Initial window size as WIDTHxHEIGHT.
    #[arg(long, default_value = "1280x720", value_parser = super::parse_size)]
    size: (u32, u32),
    /// Present without waiting for vertical blank (IMMEDIATE or MAILBOX where supported).
    #[arg(long)]
    no_vsync: bool,
    /// Exit after this many presented frames, at least 1 (for tests and timing runs).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    frames: Option<u64>,
    /// Write the last frame as a PNG and exit (after `--frames`, default 1).
    #[arg(long)]
    screenshot: Option<PathBuf>,
    /// Initial debug view.
    #[arg(long, value_enum)]
    view: Option<ViewArg>,
    /// Initial ambient-occlusion method (off, hemisphere, disc, horizon, ssdo, ray-traced).
    #[arg(long, default_value = "off")]
    ao: String,
    /// For tests: ask for this window size half-way through `--frames`; the
    /// run ends only once frames of the new size are presented.
    #[arg(long, value_parser = super::parse_size)]
    resize_to: Option<(u32, u32)>,
    /// Start from the recipe FILE: its scene, camera, size, settings and
    /// first view (instead of SCENE, --camera, --size, --view and --ao).
    #[arg(long, value_name = "FILE", conflicts_with_all = ["scene", "camera", "size", "view", "ao"])]
    recipe: Option<PathBuf>,
    /// The folder R saves recipes into (default: the working folder).
    #[arg(long, value_name = "DIR")]
    recipe_dir: Option<PathBuf>,
    /// Save the last frame's recipe to FILE and the frame beside it as a
    /// PNG (FILE with `.png`), then exit (after `--frames`, default 1).
    #[arg(long, value_name = "FILE")]
    save_recipe_at_exit: Option<PathBuf>,
    /// Start with the camera orbited around its target by this many
    /// degrees (yaw), as a left drag would.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    orbit: f32,
}

const HELP: &str = "\
penumbra view: left drag orbit, right drag look, middle drag pan, wheel zoom,
  W/A/S/D move, Q/E down/up (Shift: faster)
  0 shadows off, 1-9 filter families (again: next size), C cascades, F fit,
  O occlusion method, V debug view, Y vsync, R save a recipe and the frame,
  H help, Esc quit";

/// Radians of orbit per pixel of left drag.
const ORBIT_PER_PIXEL: f32 = 0.006;

/// Orbit/fly camera state around the scene's camera.
struct CameraRig {
    base: Camera,
    target: Vec3,
    distance: f32,
    yaw: f32,
    pitch: f32,
    speed: f32,
}

impl CameraRig {
    fn new(camera: Camera, scene: &Scene) -> Self {
        let bounds = scene.bounds();
        let forward = camera.forward();
        let (center, size) = if bounds.is_empty() {
            (camera.position + forward * 5.0, 10.0)
        } else {
            (bounds.center(), bounds.size().length().max(1e-3))
        };
        let distance = (center - camera.position).dot(forward).max(size * 0.05);
        let target = camera.position + forward * distance;
        let back = -forward;
        Self {
            yaw: back.z.atan2(back.x),
            pitch: back.y.clamp(-1.0, 1.0).asin(),
            target,
            distance,
            speed: size * 0.25,
            base: camera,
        }
    }

    fn back(&self) -> Vec3 {
        Vec3::new(
            self.pitch.cos() * self.yaw.cos(),
            self.pitch.sin(),
            self.pitch.cos() * self.yaw.sin(),
        )
    }

    fn camera(&self) -> Camera {
        let mut c = self.base.clone();
        c.position = self.target + self.back() * self.distance;
        let forward = -self.back();
        let right = forward.cross(Vec3::Y).normalize_or(Vec3::X);
        let up = right.cross(forward);
        c.rotation = Quat::from_mat3(&glam::Mat3::from_cols(right, up, -forward));
        c
    }

    fn orbit(&mut self, dx: f32, dy: f32) {
        // 0.006 radians per pixel dragged (`--orbit` divides by it).
        self.yaw += dx * ORBIT_PER_PIXEL;
        self.pitch = (self.pitch + dy * ORBIT_PER_PIXEL).clamp(-1.5, 1.5);
    }

    /// Turns the view around the eye (the target moves).
    fn look(&mut self, dx: f32, dy: f32) {
        let eye = self.target + self.back() * self.distance;
        self.yaw += dx * 0.004;
        self.pitch = (self.pitch + dy * 0.004).clamp(-1.5, 1.5);
        self.target = eye - self.back() * self.distance;
    }

    fn pan(&mut self, dx: f32, dy: f32) {
        let c = self.camera();
        let right = c.rotation * Vec3::X;
        let up = c.rotation * Vec3::Y;
        let scale = self.distance * 0.0015;
        self.target += (-right * dx + up * dy) * scale;
    }

    fn zoom(&mut self, steps: f32) {
        self.distance = (self.distance * 0.88f32.powf(steps)).max(0.05);
    }

    fn fly(&mut self, forward: f32, right: f32, up: f32, seconds: f32) {
        let c = self.camera();
        let f = c.forward();
        let r = c.rotation * Vec3::X;
        self.target += (f * forward + r * right + Vec3::Y * up) * self.speed * seconds;
    }
}

/// Filter family of a shadow filter: the index of its key (1-9) minus one.
fn family(filter: ShadowFilter) -> Option<usize> {
    Some(match filter {
        ShadowFilter::Off => return None,
        ShadowFilter::Hard => 0,
        ShadowFilter::Hw2x2 => 1,
        ShadowFilter::Grid { .. } => 2,
        ShadowFilter::Poisson { .. } => 3,
        ShadowFilter::Jittered { .. } => 4,
        ShadowFilter::Adaptive { .. } => 5,
        ShadowFilter::Pcss {
            adaptive: false, ..
        } => 6,
        ShadowFilter::Pcss { adaptive: true, .. } => 7,
        ShadowFilter::Moments { .. } => 8,
        // Not on a key: the viewer's device may not trace rays.
        ShadowFilter::RayTraced { .. } | ShadowFilter::Hybrid { .. } => return None,
    })
}

/// The filter key `n` (1-9) selects: the family's first variant, or the
/// next one of the family when the current filter is already in it.
fn filter_for_key(current: ShadowFilter, n: usize) -> Option<ShadowFilter> {
    let members: Vec<ShadowFilter> = ShadowFilter::all_variants()
        .into_iter()
        .filter(|f| family(*f) == Some(n - 1))
        .collect();
    let first = *members.first()?;
    Some(match members.iter().position(|f| *f == current) {
        Some(i) => members[(i + 1) % members.len()],
        None => first,
    })
}

/// Whether the settings produce what `view` reads.
fn view_available(view: DebugView, s: &RenderSettings) -> bool {
    match view {
        DebugView::Cascades | DebugView::Atlas | DebugView::Visibility { .. } => {
            s.shadows.filter.enabled()
        }
        DebugView::Ao => s.ao.method != AoMethod::Off,
        DebugView::BentNormals => s.ao.ambient_params().bent_normal,
        DebugView::LightLists => s.light_lists,
        DebugView::Traced { .. } => {
            matches!(
                s.shadows.filter,
                penumbra_passes::shadow::ShadowFilter::Hybrid { .. }
            )
        }
    }
}

/// The next debug view the settings can show, after `current` (`None`: lit).
fn next_view(current: Option<DebugView>, s: &RenderSettings) -> Option<DebugView> {
    let mut v = current;
    loop {
        v = DebugView::next(v);
        match v {
            Some(view) if !view_available(view, s) => continue,
            other => return other,
        }
    }
}

/// `penumbra-recipe-N.json` in `dir`, the first N with neither a recipe
/// nor a frame of any view (earlier saves are never overwritten).
fn next_recipe_path(dir: &std::path::Path) -> PathBuf {
    let taken: Vec<String> = std::fs::read_dir(dir)
        .map(|entries| {
            entries
                .filter_map(|e| e.ok()?.file_name().into_string().ok())
                .collect()
        })
        .unwrap_or_default();
    (1u32..)
        .find(|n| {
            let stem = format!("penumbra-recipe-{n}.");
            !taken
                .iter()
                .any(|f| f.starts_with(&stem) && (f.ends_with(".json") || f.ends_with(".png")))
        })
        .map(|n| dir.join(format!("penumbra-recipe-{n}.json")))
        .expect("a free recipe name")
}

/// The frame saved beside the recipe `recipe` for `view`: `NAME.VIEW.png`,
/// the name of that view's golden for `penumbra regress`.
fn recipe_frame_path(recipe: &std::path::Path, view: &RecipeView) -> PathBuf {
    recipe.with_extension(format!("{}.png", view.name()))
}

/// Groups pass names by their first component (`shadow.tile3` → `shadow`).
fn pass_group(name: &str) -> &str {
    name.split(['.', '[']).next().unwrap_or(name)
}

/// Everything that exists once the window does. Field order is drop order:
/// the swapchain (and its surface) before the window.
struct Viewer {
    swapchain: Swapchain,
    renderer: Renderer,
    gpu: Gpu,
    window: Arc<Window>,
}

struct App {
    options: DeviceOptions,
    progress: crate::progress::Progress,
    args_frames: Option<u64>,
    resize_to: Option<(u32, u32)>,
    resize_requested: Option<Instant>,
    screenshot: Option<PathBuf>,
    recipe_dir: PathBuf,
    save_recipe_at_exit: Option<PathBuf>,
    /// R was pressed: the next frame is captured and saved as a recipe.
    save_recipe_pending: bool,
    size: (u32, u32),
    vsync: bool,
    scene: Scene,
    scene_name: String,
    rig: CameraRig,
    settings: RenderSettings,
    viewer: Option<Viewer>,
    error: Option<anyhow::Error>,
    resize: Option<vk::Extent2D>,
    presented: u64,
    buttons: [bool; 3],
    cursor: Option<(f64, f64)>,
    keys_down: Vec<KeyCode>,
    modifiers: ModifiersState,
    last_tick: Instant,
    last_title: Instant,
    fps_frames: u64,
    notice: Option<String>,
    group_ms: BTreeMap<String, f64>,
    fps: f64,
}

impl App {
    fn fail(&mut self, event_loop: &ActiveEventLoop, e: anyhow::Error) {
        if self.error.is_none() {
            self.error = Some(e);
        }
        event_loop.exit();
    }

    fn create(&mut self, event_loop: &ActiveEventLoop) -> Result<()> {
        let attributes = Window::default_attributes()
            .with_title(format!("penumbra — {}", self.scene_name))
            .with_inner_size(PhysicalSize::new(self.size.0, self.size.1));
        let window = Arc::new(
            event_loop
                .create_window(attributes)
                .context("creating the window")?,
        );
        let display = window.display_handle().context("display handle")?.as_raw();
        let handle = window.window_handle().context("window handle")?.as_raw();
        let options = self.options.clone().with_presentation(display)?;
        let gpu = Gpu::new(&options).context("creating the Vulkan device")?;
        // SAFETY: the window outlives the surface: `Viewer` drops the
        // swapchain (which owns the surface) before the window; `gpu` was
        // created with `with_presentation` for this very display.
        let surface = unsafe { Surface::new(&gpu, display, handle) }?;
        let inner = window.inner_size();
        let extent = vk::Extent2D {
            width: inner.width.max(1),
            height: inner.height.max(1),
        };
        let swapchain = Swapchain::new(
            &gpu,
            surface,
            extent,
            self.vsync,
            vk::ImageUsageFlags::TRANSFER_SRC,
        )?;
        // The window stays empty until the pipelines exist: on a first run
        // that is the long wait the progress explains.
        let mut renderer = Renderer::new_with_progress(&gpu, &self.scene, self.progress.hook())
            .context("preparing the renderer")?;
        renderer.prepare(&self.settings)?;
        renderer.set_progress(None);
        self.progress.first_frame();
        eprintln!(
            "penumbra: viewing `{}` on {}: {}x{} {:?}, {:?}",
            self.scene_name,
            gpu.info().name,
            swapchain.extent().width,
            swapchain.extent().height,
            swapchain.format(),
            swapchain.present_mode()
        );
        self.viewer = Some(Viewer {
            swapchain,
            renderer,
            gpu,
            window,
        });
        Ok(())
    }

    fn last_frame(&self) -> Option<u64> {
        let exits = self.screenshot.is_some() || self.save_recipe_at_exit.is_some();
        match (self.args_frames, exits) {
            (Some(n), _) => Some(n.max(1)),
            (None, true) => Some(1),
            (None, false) => None,
        }
    }

    /// Writes the recipe of this frame (`camera`, the settings it was
    /// rendered with) to `path` and its image beside it as a PNG.
    fn save_recipe(
        &self,
        path: &std::path::Path,
        camera: &Camera,
        image: &penumbra_passes::Capture,
    ) -> Result<()> {
        let view = RecipeView::from_debug_view(self.settings.debug_view);
        let png = recipe_frame_path(path, &view);
        let recipe = Recipe::new(
            scene_reference(&self.scene_name, path),
            RecipeCamera::from_camera(camera),
            self.settings.clone(),
            vec![view],
        );
        recipe.save(path)?;
        image::save_buffer(
            &png,
            &image.rgba,
            image.width,
            image.height,
            image::ExtendedColorType::Rgba8,
        )
        .with_context(|| format!("writing {}", png.display()))?;
        eprintln!(
            "penumbra: saved the recipe {} and the frame {}",
            path.display(),
            png.display()
        );
        Ok(())
    }

    /// Renders and presents one frame. Returns `false` when done.
    fn frame(&mut self) -> Result<bool> {
        let now = Instant::now();
        let dt = now.duration_since(self.last_tick).as_secs_f32().min(0.1);
        self.last_tick = now;
        self.apply_held_keys(dt);
        let mut last = self.last_frame().is_some_and(|n| self.presented + 1 >= n);
        let half = self.last_frame().unwrap_or(2) / 2;
        let Some(viewer) = self.viewer.as_mut() else {
            return Ok(true);
        };
        if let Some(extent) = self.resize.take() {
            viewer.swapchain.recreate(extent, self.vsync)?;
        }
        let Some(image) = viewer.swapchain.acquire(u64::MAX)? else {
            // Out of date or minimized: rebuild at the window's size.
            let inner = viewer.window.inner_size();
            if inner.width > 0 && inner.height > 0 {
                self.resize = Some(vk::Extent2D {
                    width: inner.width,
                    height: inner.height,
                });
            } else {
                std::thread::sleep(Duration::from_millis(20));
            }
            return Ok(true);
        };
        if let Some((w, h)) = self.resize_to {
            if self.resize_requested.is_none() && self.presented >= half {
                let _ = viewer.window.request_inner_size(PhysicalSize::new(w, h));
                self.resize_requested = Some(Instant::now());
            }
            // The last frame must have the new size (unless the window
            // system ignored the request for 10 s).
            let resized = image.extent
                == vk::Extent2D {
                    width: w,
                    height: h,
                };
            let waited = self
                .resize_requested
                .is_some_and(|t| t.elapsed() > Duration::from_secs(10));
            last &= resized || waited;
        }
        self.settings.width = image.extent.width;
        self.settings.height = image.extent.height;
        let camera = self.rig.camera();
        let target = ExternalTarget::swapchain(image.image, image.format, image.extent);
        let sync = SubmitSync {
            waits: vec![SemaphoreOp::binary(
                image.acquired,
                vk::PipelineStageFlags2::COLOR_ATTACHMENT_OUTPUT,
            )],
            signals: vec![SemaphoreOp::binary(
                image.present,
                vk::PipelineStageFlags2::ALL_COMMANDS,
            )],
        };
        let save_now = self.save_recipe_pending || (last && self.save_recipe_at_exit.is_some());
        let captures: &[CaptureTarget] = if save_now || (last && self.screenshot.is_some()) {
            &[CaptureTarget::Display]
        } else {
            &[]
        };
        let submission = match viewer.renderer.render_into_with(
            &camera,
            &self.settings,
            &target,
            captures,
            &sync,
        ) {
            Ok(s) => s,
            Err(PassesError::MissingInput { pass, input })
                if self.settings.debug_view.is_some() =>
            {
                // The debug view's input is missing this frame: back to the
                // lit image (the acquired image still gets a frame).
                self.notice = Some(format!("{pass} needs {input}"));
                eprintln!("penumbra: {pass} needs {input}; showing the lit image");
                self.settings.debug_view = None;
                viewer.renderer.render_into_with(
                    &camera,
                    &self.settings,
                    &target,
                    captures,
                    &sync,
                )?
            }
            Err(e) => return Err(e.into()),
        };
        viewer
            .swapchain
            .submitted(&image, submission.timeline_value);
        if viewer.swapchain.present(image)? {
            let inner = viewer.window.inner_size();
            self.resize = Some(vk::Extent2D {
                width: inner.width,
                height: inner.height,
            });
        }
        self.presented += 1;
        self.fps_frames += 1;
        if self.presented == 1 {
            // The first frame ends the wait the progress explains.
            if self.progress.mode() == crate::progress::Mode::Terminal {
                viewer.renderer.executor().wait(submission)?;
            }
            self.progress.finish();
        }
        // Read once: the screenshot and the recipe's frame are the same image.
        let image = if !captures.is_empty() {
            let frame = viewer.renderer.read_capture(submission)?;
            Some(
                frame
                    .display_capture()
                    .context("the display image was not captured")?,
            )
        } else {
            None
        };
        if let Some(image) = &image {
            // The settings are the ones this frame used (a debug view whose
            // input was missing has been dropped above).
            if self.save_recipe_pending {
                self.save_recipe_pending = false;
                let path = next_recipe_path(&self.recipe_dir);
                self.save_recipe(&path, &camera, image)?;
            }
            if last {
                if let Some(path) = &self.save_recipe_at_exit {
                    self.save_recipe(path, &camera, image)?;
                }
            }
        }
        if last {
            if let (Some(path), Some(image)) = (self.screenshot.clone(), image) {
                image::save_buffer(
                    &path,
                    &image.rgba,
                    image.width,
                    image.height,
                    image::ExtendedColorType::Rgba8,
                )
                .with_context(|| format!("writing {}", path.display()))?;
                eprintln!(
                    "penumbra: wrote {} ({}x{})",
                    path.display(),
                    image.width,
                    image.height
                );
            }
            return Ok(false);
        }
        self.update_title(false);
        Ok(true)
    }

    fn update_title(&mut self, force: bool) {
        let elapsed = self.last_title.elapsed();
        if !force && elapsed < Duration::from_millis(500) {
            return;
        }
        let Some(viewer) = self.viewer.as_mut() else {
            return;
        };
        if elapsed.as_secs_f64() > 0.0 && self.fps_frames > 0 {
            self.fps = self.fps_frames as f64 / elapsed.as_secs_f64();
        }
        self.fps_frames = 0;
        self.last_title = Instant::now();
        // Median per pass over the frames since the last update, summed per group.
        let summary = viewer.renderer.executor().profile().summary();
        if !summary.is_empty() {
            self.group_ms.clear();
            for p in &summary {
                if let Some(ms) = p.gpu_ms_median {
                    *self
                        .group_ms
                        .entry(pass_group(&p.name).to_string())
                        .or_default() += ms;
                }
            }
            viewer.renderer.executor_mut().clear_profile();
        }
        let total: f64 = self.group_ms.values().sum();
        let mut groups: Vec<_> = self.group_ms.iter().collect();
        groups.sort_by(|a, b| b.1.total_cmp(a.1));
        let passes: Vec<String> = groups
            .iter()
            .take(6)
            .map(|(name, ms)| format!("{name} {ms:.1}"))
            .collect();
        let s = &self.settings;
        let view = s
            .debug_view
            .map_or_else(|| "lit".to_string(), |v| v.to_string());
        let mut title = format!(
            "penumbra — {} — {} · {} cascades {:?} · ao {} · {} · {} — GPU {:.1} ms ({}) · {:.0} fps",
            self.scene_name,
            s.shadows.filter.label(),
            s.shadows.cascades.count,
            s.shadows.cascades.fit,
            s.ao.method.name(),
            view,
            if self.vsync { "vsync" } else { "no vsync" },
            total,
            passes.join(", "),
            self.fps
        );
        if let Some(n) = &self.notice {
            title.push_str(" — ");
            title.push_str(n);
        }
        viewer.window.set_title(&title);
    }

    fn apply_held_keys(&mut self, dt: f32) {
        let held = |k| self.keys_down.contains(&k);
        let axis = |plus, minus| f32::from(u8::from(held(plus))) - f32::from(u8::from(held(minus)));
        let forward = axis(KeyCode::KeyW, KeyCode::KeyS);
        let right = axis(KeyCode::KeyD, KeyCode::KeyA);
        let up = axis(KeyCode::KeyE, KeyCode::KeyQ);
        if forward != 0.0 || right != 0.0 || up != 0.0 {
            let boost = if self.modifiers.shift_key() { 4.0 } else { 1.0 };
            self.rig.fly(forward, right, up, dt * boost);
        }
    }

    fn key(&mut self, event_loop: &ActiveEventLoop, code: KeyCode) {
        let s = &mut self.settings;
        self.notice = None;
        match code {
            KeyCode::Escape => event_loop.exit(),
            KeyCode::Digit0 => s.shadows.filter = ShadowFilter::Off,
            KeyCode::Digit1
            | KeyCode::Digit2
            | KeyCode::Digit3
            | KeyCode::Digit4
            | KeyCode::Digit5
            | KeyCode::Digit6
            | KeyCode::Digit7
            | KeyCode::Digit8
            | KeyCode::Digit9 => {
                let n = match code {
                    KeyCode::Digit1 => 1,
                    KeyCode::Digit2 => 2,
                    KeyCode::Digit3 => 3,
                    KeyCode::Digit4 => 4,
                    KeyCode::Digit5 => 5,
                    KeyCode::Digit6 => 6,
                    KeyCode::Digit7 => 7,
                    KeyCode::Digit8 => 8,
                    _ => 9,
                };
                if let Some(f) = filter_for_key(s.shadows.filter, n) {
                    s.shadows.filter = f;
                }
            }
            KeyCode::KeyC => s.shadows.cascades.count = s.shadows.cascades.count % 4 + 1,
            KeyCode::KeyF => {
                s.shadows.cascades.fit = match s.shadows.cascades.fit {
                    CascadeFit::Stable => CascadeFit::Tight,
                    _ => CascadeFit::Stable,
                }
            }
            KeyCode::KeyO => {
                // Ray-traced AO only where the device traces rays.
                let traces = self
                    .viewer
                    .as_ref()
                    .is_some_and(|v| v.gpu.info().features.ray_query);
                let all: Vec<AoMethod> = AoMethod::ALL
                    .into_iter()
                    .filter(|m| traces || !m.traces_rays())
                    .collect();
                let i = all.iter().position(|m| *m == s.ao.method).unwrap_or(0);
                s.ao.method = all[(i + 1) % all.len()];
            }
            KeyCode::KeyV => s.debug_view = next_view(s.debug_view, s),
            KeyCode::KeyY => {
                self.vsync = !self.vsync;
                if let Some(v) = &self.viewer {
                    self.resize = Some(v.swapchain.extent());
                }
            }
            KeyCode::KeyR => self.save_recipe_pending = true,
            KeyCode::KeyH => println!("{HELP}"),
            _ => return,
        }
        // A debug view whose input the new settings no longer make.
        if let Some(view) = self.settings.debug_view {
            if !view_available(view, &self.settings) {
                self.settings.debug_view = None;
            }
        }
        self.update_title(true);
    }
}

impl ApplicationHandler for App {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.viewer.is_none() {
            if let Err(e) = self.create(event_loop) {
                self.fail(event_loop, e);
            }
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        match event {
            WindowEvent::CloseRequested => event_loop.exit(),
            WindowEvent::Resized(size) => {
                self.resize = Some(vk::Extent2D {
                    width: size.width,
                    height: size.height,
                });
            }
            WindowEvent::ModifiersChanged(m) => self.modifiers = m.state(),
            WindowEvent::KeyboardInput { event, .. } => {
                let PhysicalKey::Code(code) = event.physical_key else {
                    return;
                };
                match event.state {
                    ElementState::Pressed => {
                        if !self.keys_down.contains(&code) {
                            self.keys_down.push(code);
                        }
                        if !event.repeat {
                            self.key(event_loop, code);
                        }
                    }
                    ElementState::Released => self.keys_down.retain(|k| *k != code),
                }
            }
            WindowEvent::MouseInput { state, button, .. } => {
                let index = match button {
                    MouseButton::Left => 0,
                    MouseButton::Right => 1,
                    MouseButton::Middle => 2,
                    _ => return,
                };
                self.buttons[index] = state == ElementState::Pressed;
            }
            WindowEvent::CursorMoved { position, .. } => {
                if let Some((x, y)) = self.cursor {
                    let (dx, dy) = ((position.x - x) as f32, (position.y - y) as f32);
                    if self.buttons[0] {
                        self.rig.orbit(dx, dy);
                    } else if self.buttons[1] {
                        self.rig.look(-dx, -dy);
                    } else if self.buttons[2] {
                        self.rig.pan(dx, dy);
                    }
                }
                self.cursor = Some((position.x, position.y));
            }
            WindowEvent::CursorLeft { .. } => self.cursor = None,
            WindowEvent::MouseWheel { delta, .. } => {
                let steps = match delta {
                    MouseScrollDelta::LineDelta(_, y) => y,
                    MouseScrollDelta::PixelDelta(p) => (p.y / 40.0) as f32,
                };
                self.rig.zoom(steps);
            }
            WindowEvent::RedrawRequested => match self.frame() {
                Ok(true) => {}
                Ok(false) => event_loop.exit(),
                Err(e) => self.fail(event_loop, e),
            },
            _ => {}
        }
    }

    fn device_event(&mut self, _event_loop: &ActiveEventLoop, _id: DeviceId, _event: DeviceEvent) {}

    fn about_to_wait(&mut self, _event_loop: &ActiveEventLoop) {
        if let Some(v) = &self.viewer {
            v.window.request_redraw();
        }
    }
}

/// The scene, camera, settings (of the first view) and scene name (from
/// the working folder) of `penumbra view --recipe FILE`.
fn start_from_recipe(path: &std::path::Path) -> Result<(Scene, Camera, RenderSettings, String)> {
    let recipe = Recipe::load(path)?;
    let dir = path.parent().unwrap_or(std::path::Path::new(""));
    let (scene, camera) = recipe.scene_and_camera(dir)?;
    let settings = recipe.view_settings(recipe.views[0]);
    // Recipes saved from here name the scene from the working folder.
    let scene_name = if penumbra_passes::scene::BUILTIN_SCENES.contains(&recipe.scene.as_str()) {
        recipe.scene.clone()
    } else {
        dir.join(&recipe.scene).to_string_lossy().into_owned()
    };
    Ok((scene, camera, settings, scene_name))
}

/// Runs the viewer until the window closes, Esc, or `--frames`.
pub fn run(
    options: &DeviceOptions,
    args: &ViewArgs,
    progress: &crate::progress::Progress,
) -> Result<()> {
    if let Some(path) = &args.screenshot {
        crate::check_png_path("--screenshot", path)?;
    }
    if let Some(path) = &args.save_recipe_at_exit {
        crate::check_folder("--save-recipe-at-exit", path)?;
    }
    let recipe_dir = args
        .recipe_dir
        .clone()
        .unwrap_or_else(|| PathBuf::from("."));
    if !recipe_dir.is_dir() {
        bail!("--recipe-dir {}: not a folder", recipe_dir.display());
    }
    let (scene, camera, settings, scene_name) = match &args.recipe {
        Some(path) => start_from_recipe(path)?,
        None => {
            let scene = Scene::from_name_or_path(&args.scene)
                .with_context(|| format!("loading scene `{}`", args.scene))?;
            let camera = crate::scene_camera(&scene, &args.scene, args.camera)?;
            let ao = AoMethod::ALL
                .into_iter()
                .find(|m| m.name() == args.ao)
                .ok_or_else(|| {
                    anyhow!(
                        "--ao {}: not one of off, hemisphere, disc, horizon, ssdo, ray-traced",
                        args.ao
                    )
                })?;
            let mut settings = RenderSettings {
                width: args.size.0,
                height: args.size.1,
                ..RenderSettings::default()
            };
            settings.shadows.filter = ShadowFilter::Hw2x2;
            settings.ao.method = ao;
            settings.debug_view = args.view.map(|v| v.debug_view(0));
            (scene, camera, settings, args.scene.clone())
        }
    };
    for warning in &scene.warnings {
        eprintln!("penumbra: warning: {warning}");
    }
    let event_loop = EventLoop::new().context(
        "opening the window system (is DISPLAY or WAYLAND_DISPLAY set? under CI run Xvfb)",
    )?;
    event_loop.set_control_flow(ControlFlow::Poll);
    let mut app = App {
        options: options.clone(),
        progress: progress.clone(),
        args_frames: args.frames,
        screenshot: args.screenshot.clone(),
        recipe_dir,
        save_recipe_at_exit: args.save_recipe_at_exit.clone(),
        save_recipe_pending: false,
        size: (settings.width, settings.height),
        vsync: !args.no_vsync,
        rig: {
            let mut rig = CameraRig::new(camera, &scene);
            if args.orbit != 0.0 {
                rig.orbit(args.orbit.to_radians() / ORBIT_PER_PIXEL, 0.0);
            }
            rig
        },
        scene,
        scene_name,
        settings,
        viewer: None,
        error: None,
        resize: None,
        resize_to: args.resize_to,
        resize_requested: None,
        presented: 0,
        buttons: [false; 3],
        cursor: None,
        keys_down: Vec::new(),
        modifiers: ModifiersState::empty(),
        last_tick: Instant::now(),
        last_title: Instant::now(),
        fps_frames: 0,
        notice: None,
        group_ms: BTreeMap::new(),
        fps: 0.0,
    };
    event_loop
        .run_app(&mut app)
        .context("running the event loop")?;
    if let Some(e) = app.error.take() {
        return Err(e);
    }
    let viewer = app.viewer.take();
    if let Some(v) = viewer {
        let Viewer {
            swapchain,
            mut renderer,
            gpu,
            window,
        } = v;
        renderer.finish()?;
        drop(swapchain);
        drop(renderer);
        drop(window);
        eprintln!("penumbra: {} frame(s) presented", app.presented);
        let messages = gpu.validation_log().messages();
        if !messages.is_empty() {
            for m in &messages {
                eprintln!("penumbra: validation: {}", m.text);
            }
            bail!("{} validation message(s) in the viewer", messages.len());
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn filter_keys_cycle_families() {
        let f = filter_for_key(ShadowFilter::Off, 3).unwrap();
        assert_eq!(f, ShadowFilter::Grid { size: 3 });
        let g = filter_for_key(f, 3).unwrap();
        assert_eq!(g, ShadowFilter::Grid { size: 5 });
        assert_eq!(filter_for_key(ShadowFilter::Grid { size: 7 }, 3), Some(f));
        for n in 1..=8 {
            assert!(filter_for_key(ShadowFilter::Off, n).is_some(), "key {n}");
        }
    }

    #[test]
    fn view_cycle_skips_missing_inputs() {
        let mut s = RenderSettings::default();
        s.shadows.filter = ShadowFilter::Hw2x2;
        s.ao.method = AoMethod::Disc;
        let mut seen = Vec::new();
        let mut v = None;
        while let Some(x) = next_view(v, &s) {
            seen.push(x);
            v = Some(x);
        }
        assert!(seen.contains(&DebugView::Ao));
        assert!(!seen.contains(&DebugView::BentNormals));
        assert_eq!(pass_group("shadow.tile3"), "shadow");
    }

    #[test]
    fn recipe_names_skip_earlier_saves() {
        let dir = std::env::temp_dir().join(format!("penumbra-view-names-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        assert_eq!(next_recipe_path(&dir), dir.join("penumbra-recipe-1.json"));
        std::fs::write(dir.join("penumbra-recipe-1.json"), "{}").unwrap();
        // A frame left without its recipe still takes its number.
        std::fs::write(dir.join("penumbra-recipe-2.lit.png"), "").unwrap();
        assert_eq!(next_recipe_path(&dir), dir.join("penumbra-recipe-3.json"));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn rig_reproduces_the_start_camera() {
        let scene = Scene::builtin("bench").unwrap();
        let start = scene.cameras[0].clone();
        let rig = CameraRig::new(start.clone(), &scene);
        let c = rig.camera();
        assert!((c.position - start.position).length() < 1e-3);
        assert!(c.forward().dot(start.forward()) > 0.9999);
    }
}
