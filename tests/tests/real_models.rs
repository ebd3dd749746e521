//! Public glTF sample models (`../shared/scenes/valid`, beside the checkout)
//! render without errors or validation messages, and each gives a
//! plausible image: the model covers its projected bounds and stands out
//! from the background; where it turns several faces to the light its
//! shading spreads and follows the exact direct light; its shadow mask
//! agrees with the ray-traced reference, finds the shadows the model casts
//! on itself, and those shadows darken the image. Skipped with a notice
//! when the folder is absent.

use penumbra_passes::scene::{Aabb, Camera, LightKind, Scene};
use penumbra_passes::shadow::{ShadowFilter, ShadowSettings};
use penumbra_passes::{CaptureTarget, FrameCapture, RenderSettings, Renderer};
use penumbra_reference::{Reference, Request};
use penumbra_tests::{assert_no_validation_messages, validated_gpu};
use std::path::{Path, PathBuf};

const SIZE: u32 = 192;

fn models(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            models(&path, out);
        } else if matches!(
            path.extension().and_then(|e| e.to_str()),
            Some("gltf" | "glb")
        ) {
            out.push(path);
        }
    }
}

/// The pixel rectangle `[x0, x1) × [y0, y1)` the bounds' corners project
/// to, clamped to the image; the whole image when a corner lies behind the
/// camera (the projection of such a box is unbounded).
fn projected_rect(bounds: &Aabb, frame: &FrameCapture) -> [u32; 4] {
    let (w, h) = (frame.width as f32, frame.height as f32);
    let (mut lo, mut hi) = (glam::Vec2::splat(f32::INFINITY), glam::Vec2::NEG_INFINITY);
    for i in 0..8 {
        let corner = glam::Vec3::new(
            if i & 1 == 0 {
                bounds.min.x
            } else {
                bounds.max.x
            },
            if i & 2 == 0 {
                bounds.min.y
            } else {
                bounds.max.y
            },
            if i & 4 == 0 {
                bounds.min.z
            } else {
                bounds.max.z
            },
        );
        let clip = frame.view_proj * corner.extend(1.0);
        if clip.w <= 1e-6 {
            return [0, 0, frame.width, frame.height];
        }
        let ndc = clip.truncate() / clip.w;
        let pixel = glam::Vec2::new((ndc.x * 0.5 + 0.5) * w, (ndc.y * 0.5 + 0.5) * h);
        lo = lo.min(pixel);
        hi = hi.max(pixel);
    }
    // One pixel of slack: rasterization covers a pixel whose centre is inside.
    let clamp = |v: f32, max: f32| v.clamp(0.0, max) as u32;
    [
        clamp(lo.x.floor() - 1.0, w),
        clamp(lo.y.floor() - 1.0, h),
        clamp(hi.x.ceil() + 1.0, w),
        clamp(hi.y.ceil() + 1.0, h),
    ]
}

/// Relative luminance of an sRGB-encoded pixel, 0..1 (on the encoded values:
/// a measure of visible contrast, not of radiance).
fn luma(p: &[u8]) -> f32 {
    (0.2126 * f32::from(p[0]) + 0.7152 * f32::from(p[1]) + 0.0722 * f32::from(p[2])) / 255.0
}

fn percentile(sorted: &[f32], q: f32) -> f32 {
    sorted[((sorted.len() - 1) as f32 * q).round() as usize]
}

/// Pearson correlation of two equally long series (0 when one is constant).
fn pearson(a: &[f32], b: &[f32]) -> f32 {
    let n = a.len() as f64;
    let mean = |v: &[f32]| v.iter().map(|&x| f64::from(x)).sum::<f64>() / n;
    let (ma, mb) = (mean(a), mean(b));
    let (mut cov, mut va, mut vb) = (0.0, 0.0, 0.0);
    for (&x, &y) in a.iter().zip(b) {
        let (dx, dy) = (f64::from(x) - ma, f64::from(y) - mb);
        cov += dx * dy;
        va += dx * dx;
        vb += dy * dy;
    }
    if va == 0.0 || vb == 0.0 {
        0.0
    } else {
        (cov / (va * vb).sqrt()) as f32
    }
}

/// Checks one model's frame; `Err` says what is implausible.
fn judge(scene: &Scene, frame: &FrameCapture) -> Result<String, String> {
    let (w, h) = (frame.width, frame.height);
    let display = frame.display.as_ref().expect("display captured");
    let mask = &frame.shadow_visibility.as_ref().expect("mask captured")[0];
    let reference = Reference::new(scene).map_err(|e| format!("reference: {e}"))?;
    let exact = reference
        .evaluate(frame, &Request::hard())
        .map_err(|e| format!("reference: {e}"))?;
    let foreground = &exact.foreground;
    let (hard, receives) = (&exact.hard.as_ref().unwrap()[0], &exact.receives[0]);
    // Coverage: the model fills a good part of the rectangle its bounds
    // project to (any solid's silhouette does) and draws nothing outside it.
    let [x0, y0, x1, y1] = projected_rect(&scene.bounds(), frame);
    let rect_area = (x1.saturating_sub(x0) * y1.saturating_sub(y0)).max(1);
    let (mut inside, mut outside) = (0u32, 0u32);
    for y in 0..h {
        for x in 0..w {
            if foreground[(y * w + x) as usize] {
                if (x0..x1).contains(&x) && (y0..y1).contains(&y) {
                    inside += 1;
                } else {
                    outside += 1;
                }
            }
        }
    }
    let coverage = inside as f32 / rect_area as f32;
    if coverage < 0.2 {
        return Err(format!(
            "covers {:.1}% of its projected bounds {x0}..{x1} x {y0}..{y1} (want >= 20%)",
            coverage * 100.0
        ));
    }
    if outside > (inside / 100).max(2) {
        return Err(format!(
            "{outside} pixels outside its projected bounds ({inside} inside)"
        ));
    }

    // The model stands out from the background: the background colour is
    // the most common one of the pixels the model leaves empty.
    let pixels: Vec<usize> = (0..(w * h) as usize).filter(|&i| foreground[i]).collect();
    let rgb = |i: usize| [display[i * 4], display[i * 4 + 1], display[i * 4 + 2]];
    let mut empty: Vec<[u8; 3]> = (0..(w * h) as usize)
        .filter(|&i| !foreground[i])
        .map(rgb)
        .collect();
    empty.sort_unstable();
    let background = empty
        .chunk_by(|a, b| a == b)
        .max_by_key(|run| run.len())
        .map(|run| run[0]);
    if let Some(bg) = background {
        let like_background = pixels
            .iter()
            .filter(|&&i| rgb(i).iter().zip(bg).all(|(&a, b)| a.abs_diff(b) <= 4))
            .count();
        if like_background * 20 > pixels.len() {
            return Err(format!(
                "{like_background} of {} model pixels have the background colour {bg:?}",
                pixels.len()
            ));
        }
    }

    // Shading follows the geometry: where the model turns several faces to
    // the light, the image shows a range of values, brighter where the
    // exact direct light (n·l times the traced visibility) is stronger. A
    // model with one orientation (a flat square) may be one colour.
    let light = &reference.lights()[0];
    let normals = frame.normal.as_ref().expect("normals captured");
    // n·l per pixel (0 for background).
    let n_dot_l: Vec<f32> = (0..(w * h) as usize)
        .map(|i| {
            let Some(position) = frame.world_position(i as u32 % w, i as u32 / w) else {
                return 0.0;
            };
            let to_light = match light.kind {
                LightKind::Directional { direction } => -direction,
                LightKind::Point { position: at, .. } | LightKind::Spot { position: at, .. } => {
                    (at - position).normalize_or_zero()
                }
            };
            normals[i].dot(to_light).max(0.0)
        })
        .collect();
    let direct: Vec<f32> = pixels.iter().map(|&i| n_dot_l[i] * hard[i]).collect();
    let lumas: Vec<f32> = pixels
        .iter()
        .map(|&i| luma(&display[i * 4..i * 4 + 4]))
        .collect();
    let spread = |v: &[f32]| {
        let mut sorted = v.to_vec();
        sorted.sort_by(f32::total_cmp);
        percentile(&sorted, 0.95) - percentile(&sorted, 0.05)
    };
    let (direct_spread, luma_spread) = (spread(&direct), spread(&lumas));
    let correlation = pearson(&direct, &lumas);
    if direct_spread >= 0.2 {
        if luma_spread < 0.05 {
            return Err(format!(
                "luminance 5th..95th percentile spread {luma_spread:.3} (want >= 0.05) \
                 where the direct light spreads {direct_spread:.2}: flat shading"
            ));
        }
        if correlation < 0.5 {
            return Err(format!(
                "luminance follows the exact direct light with correlation {correlation:.2} \
                 (want >= 0.5)"
            ));
        }
    }

    // Shadows: at pixels facing the light, away from the exact shadow's
    // edges (one pixel: the engine's shadows are thin at this size), the
    // mask says what the ray tracer says.
    let exact_lit = |x: i64, y: i64| -> Option<bool> {
        if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
            return None;
        }
        let i = (y as u32 * w + x as u32) as usize;
        receives[i].then(|| hard[i] > 0.5)
    };
    let (mut scored, mut agree, mut found) = (0u32, 0u32, 0u32);
    let (mut lit, mut shadowed) = (Vec::new(), Vec::new());
    for y in 0..h as i64 {
        for x in 0..w as i64 {
            let Some(is_lit) = exact_lit(x, y) else {
                continue;
            };
            let near_edge = (-1..=1).any(|dy| {
                (-1..=1).any(|dx| exact_lit(x + dx, y + dy).is_some_and(|v| v != is_lit))
            });
            if near_edge {
                continue;
            }
            let i = (y as u32 * w + x as u32) as usize;
            scored += 1;
            agree += u32::from((mask[i] > 0.5) == is_lit);
            let l = (n_dot_l[i], luma(&display[i * 4..i * 4 + 4]));
            if is_lit {
                lit.push(l);
            } else {
                found += u32::from(mask[i] <= 0.5);
                shadowed.push(l);
            }
        }
    }
    if lit.len() < 20 {
        return Err(format!(
            "{} lit pixels facing the light: nothing in light to judge",
            lit.len()
        ));
    }
    let agreement = agree as f32 / scored as f32;
    if agreement < 0.9 {
        return Err(format!(
            "shadow mask agrees with the reference at {:.1}% of {scored} pixels (want >= 90%)",
            agreement * 100.0
        ));
    }
    let mut shadow_summary = String::new();
    // Where the model shadows itself, the mask finds those shadows (a mask
    // with none would still agree almost everywhere) and they darken the image.
    if shadowed.len() >= 20 {
        let recall = found as f32 / shadowed.len() as f32;
        if recall < 0.5 {
            return Err(format!(
                "the mask finds {found} of the {} pixels the model shadows (want >= 50%)",
                shadowed.len()
            ));
        }
        // Each shadowed pixel that faces the light well against the lit
        // pixels that face it as much (n·l within 0.05): darker than their median.
        let (mut judged, mut darker) = (0u32, 0u32);
        for &(n_l, l) in shadowed.iter().filter(|(n_l, _)| *n_l >= 0.3) {
            let mut peers: Vec<f32> = lit
                .iter()
                .filter(|(m, _)| (m - n_l).abs() <= 0.05)
                .map(|&(_, l)| l)
                .collect();
            if peers.len() < 5 {
                continue;
            }
            peers.sort_by(f32::total_cmp);
            judged += 1;
            darker += u32::from(l < percentile(&peers, 0.5) - 0.02);
        }
        if judged >= 10 && darker * 10 < judged * 7 {
            return Err(format!(
                "{darker} of {judged} shadowed pixels are darker than lit pixels facing \
                 the light as much (want >= 70%): shadows do not darken the image"
            ));
        }
        shadow_summary = format!(", {darker} of {judged} shadowed pixels darker");
    }
    Ok(format!(
        "coverage {:.0}%, direct light spread {direct_spread:.2}, luminance spread \
         {luma_spread:.2}, correlation {correlation:.2}, {} lit / {} shadowed ({found} found), \
         agreement {:.1}%{shadow_summary}",
        coverage * 100.0,
        lit.len(),
        shadowed.len(),
        agreement * 100.0
    ))
}

#[test]
fn sample_models_render_cleanly() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/scenes/valid");
    if !dir.is_dir() {
        // CI lays shared/ beside the clone: a skip there is a setup failure.
        penumbra_testenv::skip_or_fail(&format!("{} not present", dir.display()));
        return;
    }
    let mut files = Vec::new();
    models(&dir, &mut files);
    files.sort();
    assert!(!files.is_empty(), "no models under {}", dir.display());
    let gpu = validated_gpu();
    // Shadows on (the library's default has none): the models shadow
    // themselves under the default sun.
    let settings = RenderSettings {
        width: SIZE,
        height: SIZE,
        shadows: ShadowSettings::with_filter(ShadowFilter::Hw2x2),
        ..RenderSettings::default()
    };
    let mut failures = Vec::new();
    for file in files {
        let scene = Scene::load(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        // Framed, not the file's camera: the whole model is in view, and the
        // near plane fits it, so positions rebuilt from depth are precise
        // enough for the traced reference (the engine's own camera has near
        // 0.05 at 1600 units: depth steps of a few units, self-shadowing rays).
        let camera = Camera::framing(&scene.bounds());
        // Shadows reach the model's far side, whatever its units (the
        // engine is modelled in millimetres: hundreds of "metres").
        let bounds = scene.bounds();
        let mut settings = settings.clone();
        settings.shadows.cascades.max_distance = settings
            .shadows
            .cascades
            .max_distance
            .max((camera.position - bounds.center()).length() + bounds.size().length());
        let mut renderer =
            Renderer::new(&gpu, &scene).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        let frame = renderer
            .capture_frame(
                &camera,
                &settings,
                &[
                    CaptureTarget::Display,
                    CaptureTarget::Depth,
                    CaptureTarget::Normal,
                    CaptureTarget::ShadowMask,
                ],
            )
            .unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        assert_no_validation_messages(&gpu);
        match judge(&scene, &frame) {
            Ok(summary) => eprintln!("{}: {summary}", file.display()),
            Err(why) => failures.push(format!("{}: {why}", file.display())),
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
