//! The all-views accuracy sweep (issue 16): every built-in scene, every
//! camera, every light, with the default filter and bias, scored per view
//! against the reference tracer.
//!
//! Per view it measures:
//! - hard shadows: the fraction of lit-receiver pixels (facing the light,
//!   within its reach) whose rendered and exact hard visibility disagree;
//! - PCSS: the mean absolute error against the light's physical truth (soft
//!   for lights with a size, hard for true points), and for point lights the
//!   same within 8 texels of a cube-face edge;
//! - AO: the signed error over pixels whose exact ambient visibility is below
//!   0.9, and the mean absolute error of each 8-pixel border band against the
//!   interior.

use crate::{assert_no_validation_messages, validated_gpu};
use glam::{Mat4, Vec3};
use penumbra_device::Gpu;
use penumbra_passes::ao::{AoMethod, AoSettings};
use penumbra_passes::scene::{LightKind, Scene};
use penumbra_passes::shadow::{ShadowFilter, ShadowSettings};
use penumbra_passes::{CaptureTarget, FrameCapture, RenderSettings, Renderer};
use penumbra_reference::{AoParams, Reference, Request, SoftShadowParams};

/// Every built-in scene the sweep covers.
pub const SCENES: [&str; 5] = ["bench", "demo", "crevices", "room", "street"];

/// Image size of the shadow views.
pub const SHADOW_SIZE: (u32, u32) = (320, 180);
/// Image size of the AO views.
pub const AO_SIZE: (u32, u32) = (160, 90);
/// Width in pixels of each border band of the AO views.
pub const BORDER_BAND: u32 = 8;
/// Distance in texels from a cube-face edge within which PCSS's error is
/// reported separately.
pub const FACE_EDGE_TEXELS: f32 = 8.0;

/// Lights that reach fewer pixels of a view than this are reported, not
/// held to the limits: a handful of pixels is no fraction.
pub const MIN_RECEIVERS: usize = 1000;

/// The default PCSS filter of the CLI and the bench (16 blocker and 16
/// filter taps).
pub const PCSS: ShadowFilter = ShadowFilter::Pcss {
    blocker_taps: 16,
    filter_taps: 16,
    adaptive: false,
};

/// One light seen from one camera.
#[derive(Debug, Clone)]
pub struct LightReport {
    /// Index in the scene's lights.
    pub light: usize,
    /// The light's name.
    pub name: String,
    /// Whether PCSS is scored against the soft truth (the light has a size).
    pub soft_truth: bool,
    /// Lit-receiver pixels (facing the light, within its reach).
    pub receivers: usize,
    /// Of those, the ones the exact hard shadow puts in shadow.
    pub exact_shadowed: usize,
    /// Receivers whose hard-filter visibility disagrees with the exact one.
    pub hard_misclassified: usize,
    /// Receivers the hard filter lights where the truth is shadowed.
    pub hard_leaks: usize,
    /// PCSS's mean absolute error against the physical truth.
    pub pcss_mae: f64,
    /// Point lights: PCSS's MAE and pixel count within
    /// [`FACE_EDGE_TEXELS`] of a cube-face edge.
    pub pcss_face_edges: Option<(f64, usize)>,
    /// Pixels strictly between 0.1 and 0.9, rendered by PCSS and exact.
    pub penumbra_pixels: (usize, usize),
}

impl LightReport {
    /// The hard filter's misclassified fraction of receivers.
    pub fn hard_fraction(&self) -> f64 {
        self.hard_misclassified as f64 / self.receivers.max(1) as f64
    }
}

/// The AO of one camera.
#[derive(Debug, Clone, Default)]
pub struct AoReport {
    /// Pixels whose exact ambient visibility is below 0.9.
    pub occluded_pixels: usize,
    /// Mean signed error (rendered − exact) over those.
    pub occluded_signed: f64,
    /// Mean absolute error over every surface pixel.
    pub mae: f64,
    /// MAE over the interior (all but the border bands).
    pub interior_mae: f64,
    /// MAE of the left, right, top and bottom bands.
    pub band_mae: [f64; 4],
    /// Surface pixels in each band.
    pub band_pixels: [usize; 4],
}

impl AoReport {
    /// How much worse than the interior the worst border band with at
    /// least [`MIN_OCCLUDED`] surface pixels is (0 when none is worse).
    pub fn worst_band(&self) -> f64 {
        self.band_mae
            .iter()
            .zip(self.band_pixels)
            .filter(|(_, n)| *n >= MIN_OCCLUDED)
            .map(|(m, _)| m - self.interior_mae)
            .fold(0.0f64, f64::max)
    }
}

/// AO: views with fewer occluded pixels (or bands with fewer surface
/// pixels) than this are reported, not judged.
pub const MIN_OCCLUDED: usize = 100;

/// One camera of one scene.
#[derive(Debug, Clone)]
pub struct ViewReport {
    /// Scene name.
    pub scene: String,
    /// Camera index.
    pub camera: usize,
    /// Camera name.
    pub camera_name: String,
    /// Every light that reaches a pixel of the view.
    pub lights: Vec<LightReport>,
    /// The default AO.
    pub ao: AoReport,
}

impl ViewReport {
    /// One line per light and one for AO.
    pub fn lines(&self) -> Vec<String> {
        let view = format!(
            "{} camera {} ({})",
            self.scene, self.camera, self.camera_name
        );
        let mut out: Vec<String> = self
            .lights
            .iter()
            .map(|l| {
                let edges = l
                    .pcss_face_edges
                    .map(|(mae, n)| format!(", face edges {mae:.4} ({n} px)"))
                    .unwrap_or_default();
                format!(
                    "{view}: light {} `{}`: {} receivers ({} shadowed): hard {:.3}% ({} leaks), \
                     pcss MAE {:.4} vs {} truth{edges}, penumbra px {} (exact {})",
                    l.light,
                    l.name,
                    l.receivers,
                    l.exact_shadowed,
                    100.0 * l.hard_fraction(),
                    l.hard_leaks,
                    l.pcss_mae,
                    if l.soft_truth { "soft" } else { "hard" },
                    l.penumbra_pixels.0,
                    l.penumbra_pixels.1,
                )
            })
            .collect();
        let a = &self.ao;
        out.push(format!(
            "{view}: AO: signed {:+.4} over {} px below 0.9, MAE {:.4}, interior {:.4}, \
             bands l/r/t/b {:.4} {:.4} {:.4} {:.4}",
            a.occluded_signed,
            a.occluded_pixels,
            a.mae,
            a.interior_mae,
            a.band_mae[0],
            a.band_mae[1],
            a.band_mae[2],
            a.band_mae[3]
        ));
        out
    }
}

/// The settings of a view: shadows with `filter` and the default bias,
/// `ao` (off for the shadow views).
pub fn view_settings(size: (u32, u32), filter: ShadowFilter, ao: AoSettings) -> RenderSettings {
    RenderSettings {
        width: size.0,
        height: size.1,
        shadows: ShadowSettings::with_filter(filter),
        ao,
        ..RenderSettings::default()
    }
}

/// The default AO of the CLI: hemisphere with the default samples and blur.
pub fn default_ao() -> AoSettings {
    AoSettings::with_method(AoMethod::Hemisphere)
}

/// What the shadow views capture: the surface and the shadow mask.
pub const SHADOW_TARGETS: [CaptureTarget; 3] = [
    CaptureTarget::Depth,
    CaptureTarget::Normal,
    CaptureTarget::ShadowMask,
];

/// Captures `targets` of `scene`'s camera `camera` with `settings`, after
/// forgetting earlier frames' shadow tile sizes (so a view does not depend on
/// what was rendered before it), with no validation message allowed.
pub fn capture(
    gpu: &Gpu,
    renderer: &mut Renderer,
    scene: &Scene,
    camera: usize,
    settings: &RenderSettings,
    targets: &[CaptureTarget],
) -> FrameCapture {
    renderer.reset_shadow_history();
    let frame = renderer
        .capture_frame(&scene.cameras[camera], settings, targets)
        .unwrap_or_else(|e| panic!("{} camera {camera}: {e}", scene.name));
    assert_no_validation_messages(gpu);
    frame
}

/// Measures every camera of the built-in scene `name`.
pub fn sweep_scene(name: &str) -> Vec<ViewReport> {
    let gpu = validated_gpu();
    let scene = Scene::builtin(name).unwrap();
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let reference = Reference::new(&scene).unwrap();
    (0..scene.cameras.len())
        .map(|camera| ViewReport {
            scene: name.into(),
            camera,
            camera_name: scene.cameras[camera].name.clone(),
            lights: shadow_view(&gpu, &mut renderer, &scene, &reference, camera),
            ao: ao_view(
                &gpu,
                &mut renderer,
                &scene,
                &reference,
                camera,
                &default_ao(),
            ),
        })
        .collect()
}

fn shadow_view(
    gpu: &Gpu,
    renderer: &mut Renderer,
    scene: &Scene,
    reference: &Reference,
    camera: usize,
) -> Vec<LightReport> {
    let targets = SHADOW_TARGETS;
    let no_ao = AoSettings::default();
    let hard_settings = view_settings(SHADOW_SIZE, ShadowFilter::Hard, no_ao.clone());
    let hard = capture(gpu, renderer, scene, camera, &hard_settings, &targets);
    let pcss_settings = view_settings(SHADOW_SIZE, PCSS, no_ao);
    let pcss = capture(gpu, renderer, scene, camera, &pcss_settings, &targets);
    let maps = reference
        .evaluate(
            &hard,
            &Request::hard().with_soft(SoftShadowParams {
                samples_per_axis: 12,
            }),
        )
        .unwrap();
    let exact_hard = maps.hard.as_ref().unwrap();
    let exact_soft = maps.soft.as_ref().unwrap();
    let hard_vis = hard.shadow_visibility.as_ref().unwrap();
    let pcss_vis = pcss.shadow_visibility.as_ref().unwrap();
    let mut out = Vec::new();
    for (light, l) in scene.lights.iter().enumerate() {
        let receives = &maps.receives[light];
        let scored: Vec<usize> = (0..receives.len())
            .filter(|&i| maps.foreground[i] && receives[i])
            .collect();
        if scored.is_empty() {
            continue;
        }
        let soft_truth = l.source_radius > 0.0;
        let truth = if soft_truth {
            &exact_soft[light]
        } else {
            &exact_hard[light]
        };
        let lit = |v: f32| v > 0.5;
        let mut report = LightReport {
            light,
            name: l.name.clone(),
            soft_truth,
            receivers: scored.len(),
            exact_shadowed: 0,
            hard_misclassified: 0,
            hard_leaks: 0,
            pcss_mae: 0.0,
            pcss_face_edges: None,
            penumbra_pixels: (0, 0),
        };
        let penumbra = |v: f32| v > 0.1 && v < 0.9;
        let mut abs_sum = 0.0f64;
        for &i in &scored {
            let exact_lit = lit(exact_hard[light][i]);
            report.exact_shadowed += usize::from(!exact_lit);
            report.hard_misclassified += usize::from(lit(hard_vis[light][i]) != exact_lit);
            report.hard_leaks += usize::from(lit(hard_vis[light][i]) && !exact_lit);
            abs_sum += f64::from((pcss_vis[light][i] - truth[i]).abs());
            report.penumbra_pixels.0 += usize::from(penumbra(pcss_vis[light][i]));
            report.penumbra_pixels.1 += usize::from(penumbra(truth[i]));
        }
        report.pcss_mae = abs_sum / scored.len() as f64;
        if report.receivers >= MIN_RECEIVERS {
            let (w, h) = (pcss.width, pcss.height);
            let stem = format!("{}-camera{camera}-light{light}", scene.name);
            save_comparison(&format!("{stem}-pcss"), &pcss_vis[light], truth, w, h);
            save_comparison(
                &format!("{stem}-hard"),
                &hard_vis[light],
                &exact_hard[light],
                w,
                h,
            );
        }
        if let LightKind::Point { position, .. } = l.kind {
            let edge = face_edge_distance(&pcss, renderer, light, position);
            let near: Vec<usize> = scored
                .iter()
                .copied()
                .filter(|&i| edge[i].is_some_and(|d| d < FACE_EDGE_TEXELS))
                .collect();
            let sum: f64 = near
                .iter()
                .map(|&i| f64::from((pcss_vis[light][i] - truth[i]).abs()))
                .sum();
            report.pcss_face_edges = Some((sum / near.len().max(1) as f64, near.len()));
        }
        out.push(report);
    }
    out
}

/// The AO of `scene`'s camera `camera` with `ao` at [`AO_SIZE`] against the
/// reference at the same radius; its images (see [`save_comparison`]) are
/// named after the scene, camera and method.
pub fn ao_view(
    gpu: &Gpu,
    renderer: &mut Renderer,
    scene: &Scene,
    reference: &Reference,
    camera: usize,
    ao: &AoSettings,
) -> AoReport {
    let radius = ao.radius;
    let method = ao.method;
    let settings = view_settings(AO_SIZE, ShadowFilter::Off, ao.clone());
    let frame = capture(
        gpu,
        renderer,
        scene,
        camera,
        &settings,
        &[
            CaptureTarget::Depth,
            CaptureTarget::Normal,
            CaptureTarget::AmbientVisibility,
        ],
    );
    let maps = reference
        .evaluate(
            &frame,
            &Request::default().with_ambient(AoParams::new(radius)),
        )
        .unwrap();
    let exact = &maps.ambient.as_ref().unwrap().visibility;
    let rendered = frame.ambient_visibility.as_ref().unwrap();
    let (w, h) = (frame.width, frame.height);
    // The default method's images keep their names.
    let suffix = if method == default_ao().method {
        String::new()
    } else {
        format!("-{}", method.name())
    };
    save_comparison(
        &format!("{}-camera{camera}-ao{suffix}", scene.name),
        rendered,
        exact,
        w,
        h,
    );
    let mut report = AoReport::default();
    let (mut signed, mut all, mut interior) = (0.0f64, (0.0f64, 0usize), (0.0f64, 0usize));
    let mut bands = [(0.0f64, 0usize); 4];
    for y in 0..h {
        for x in 0..w {
            let i = (y * w + x) as usize;
            if !maps.foreground[i] {
                continue;
            }
            let error = f64::from(rendered[i] - exact[i]);
            if exact[i] < 0.9 {
                report.occluded_pixels += 1;
                signed += error;
            }
            let add = |acc: &mut (f64, usize)| {
                acc.0 += error.abs();
                acc.1 += 1;
            };
            add(&mut all);
            let in_band = [
                x < BORDER_BAND,
                x >= w - BORDER_BAND,
                y < BORDER_BAND,
                y >= h - BORDER_BAND,
            ];
            for (band, inside) in bands.iter_mut().zip(in_band) {
                if inside {
                    add(band);
                }
            }
            if !in_band.contains(&true) {
                add(&mut interior);
            }
        }
    }
    let mean = |acc: (f64, usize)| acc.0 / acc.1.max(1) as f64;
    report.occluded_signed = signed / report.occluded_pixels.max(1) as f64;
    report.mae = mean(all);
    report.interior_mae = mean(interior);
    report.band_mae = bands.map(mean);
    report.band_pixels = bands.map(|b| b.1);
    report
}

/// Where the sweep writes its images: `target/accuracy` of the workspace.
pub fn image_dir() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/accuracy")
}

/// Writes rendered | exact | signed difference (mid grey is no error) side
/// by side as `name.png` in [`image_dir`], for a reader to see where a view
/// is wrong. Background (NaN in the exact map) is black. Not fatal.
pub fn save_comparison(name: &str, rendered: &[f32], exact: &[f32], w: u32, h: u32) {
    let code = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    let mut pixels = vec![0u8; (w * 3 * h) as usize];
    for y in 0..h {
        for x in 0..w {
            let i = (y * w + x) as usize;
            if exact[i].is_nan() {
                continue;
            }
            let row = (y * w * 3) as usize;
            pixels[row + x as usize] = code(rendered[i]);
            pixels[row + (w + x) as usize] = code(exact[i]);
            pixels[row + (2 * w + x) as usize] = code(0.5 + 0.5 * (rendered[i] - exact[i]));
        }
    }
    let dir = image_dir();
    let path = dir.join(format!("{name}.png"));
    let written = std::fs::create_dir_all(&dir)
        .map_err(|e| e.to_string())
        .and_then(|_| {
            image::save_buffer(&path, &pixels, w * 3, h, image::ExtendedColorType::L8)
                .map_err(|e| e.to_string())
        });
    if let Err(e) = written {
        eprintln!("warning: {} not written: {e}", path.display());
    }
}

/// Per pixel, the distance in texels of the light's own cube-face map from
/// the point's direction to the nearest edge of the region its face owns
/// (where its major axis changes). `None` for background and for points the
/// light cannot reach.
pub fn face_edge_distance(
    frame: &FrameCapture,
    renderer: &Renderer,
    light: usize,
    position: Vec3,
) -> Vec<Option<f32>> {
    const AXES: [Vec3; 6] = [
        Vec3::X,
        Vec3::NEG_X,
        Vec3::Y,
        Vec3::NEG_Y,
        Vec3::Z,
        Vec3::NEG_Z,
    ];
    const NAMES: [&str; 6] = ["+x", "-x", "+y", "-y", "+z", "-z"];
    // Texels per tangent unit of each face, from its own view: a point one
    // unit along the axis and one across projects to ndc 1/tan(half fov),
    // and the inner tile spans ndc -1..1 over its side.
    let stats = renderer.shadow_stats();
    let texels_per_tangent: Vec<Option<f32>> = (0..6)
        .map(|f| {
            let name = format!("shadow.light{light}.face{}", NAMES[f]);
            let tile = stats.tiles.iter().find(|t| t.name == name)?;
            let view_proj = Mat4::from_cols_array(&tile.view_proj);
            let across = AXES[(f / 2 * 2 + 2) % 6];
            let clip = view_proj * (position + AXES[f] + across).extend(1.0);
            let ndc = (clip.truncate() / clip.w).truncate().abs().max_element();
            // The projection's ndc -1..1 spans the whole tile, guard band included.
            Some(ndc * 0.5 * tile.size as f32)
        })
        .collect();
    (0..frame.width * frame.height)
        .map(|i| {
            let p = frame.world_position(i % frame.width, i / frame.width)?;
            let d = p - position;
            let a = d.abs();
            let face = penumbra_passes::shadow::views::cube_face_for_direction(d);
            let major = a.max_element();
            if major <= 0.0 {
                return None;
            }
            let minor = (a.x + a.y + a.z - major - a.min_element()) / major;
            let per_tangent = texels_per_tangent[face]?;
            Some((1.0 - minor) * per_tangent)
        })
        .collect()
}
