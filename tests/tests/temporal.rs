//! Temporal stability: the camera translates and turns in sub-texel steps
//! over 60 frames; a pixel shimmers when its rendered shadow flips between
//! frames while the exact (traced) shadow at its surface point does not.
//! Stable cascades must show (almost) none: the few pixel-frames left are
//! silhouette pixels whose surface point jumps between objects. The exact
//! zero, with the pixels held still and only the fit moving, is tested in
//! shadows.rs (`stable_cascades_do_not_shimmer_and_tight_ones_do`).

use glam::{Quat, Vec3};
use penumbra_passes::scene::Scene;
use penumbra_passes::shadow::{CascadeFit, ShadowFilter, ShadowSettings};
use penumbra_passes::{CaptureTarget, RenderSettings, Renderer};
use penumbra_reference::{Reference, Request};
use penumbra_tests::sweeps::{self, Sweep};
use penumbra_tests::{assert_no_validation_messages, validated_gpu};

const SIZE: u32 = 128;
const FRAMES: usize = 60;

/// Shimmering pixel-frames and scored pixel-frames over the sequence, and
/// the shimmering pixels of each frame after the first.
fn shimmer(fit: CascadeFit) -> (usize, usize, Vec<usize>) {
    let gpu = validated_gpu();
    let scene = Scene::builtin("bench").unwrap();
    let reference = Reference::new(&scene).unwrap();
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let mut settings = RenderSettings {
        width: SIZE,
        height: SIZE,
        shadows: ShadowSettings::with_filter(ShadowFilter::Hard),
        ..RenderSettings::default()
    };
    settings.shadows.cascades.fit = fit;
    let start = scene.cameras[0].clone();
    let mut previous: Option<(Vec<f32>, Vec<f32>)> = None;
    let (mut count, mut scored) = (0, 0);
    let mut per_frame = Vec::new();
    for frame in 0..FRAMES {
        let t = frame as f32;
        let mut camera = start.clone();
        // 0.7 mm and 0.002° per frame: far below a cascade texel.
        camera.position += Vec3::new(0.7, 0.2, -0.4) * (t * 0.001);
        camera.rotation = Quat::from_rotation_y((t * 0.002).to_radians()) * camera.rotation;
        let capture = renderer
            .capture_frame(
                &camera,
                &settings,
                &[
                    CaptureTarget::Depth,
                    CaptureTarget::Normal,
                    CaptureTarget::ShadowMask,
                ],
            )
            .unwrap();
        let maps = reference.evaluate(&capture, &Request::hard()).unwrap();
        let exact = maps.hard.unwrap().swap_remove(0);
        let rendered = capture.shadow_visibility.unwrap().swap_remove(0);
        // Pixels within two pixels of the exact shadow's edge are left out:
        // there a moving surface point may cross the texel-quantized edge
        // while the exact one stays put, which is resolution, not shimmer.
        let lit = |i: usize| (maps.foreground[i] && maps.receives[0][i]).then(|| exact[i] > 0.5);
        let near_edge = |i: usize| {
            let (x, y) = ((i as u32 % SIZE) as i64, (i as u32 / SIZE) as i64);
            (-2..=2).any(|dy| {
                (-2..=2).any(|dx| {
                    let (nx, ny) = (x + dx, y + dy);
                    nx >= 0
                        && ny >= 0
                        && nx < SIZE as i64
                        && ny < SIZE as i64
                        && lit((ny as u32 * SIZE + nx as u32) as usize) != lit(i)
                })
            })
        };
        if let Some((last_rendered, last_exact)) = &previous {
            let before = count;
            for i in 0..rendered.len() {
                if !maps.foreground[i] || !maps.receives[0][i] || near_edge(i) {
                    continue;
                }
                let exact_same = (exact[i] > 0.5) == (last_exact[i] > 0.5);
                let rendered_flipped = (rendered[i] > 0.5) != (last_rendered[i] > 0.5);
                count += usize::from(exact_same && rendered_flipped);
                scored += 1;
            }
            per_frame.push(count - before);
        }
        previous = Some((rendered, exact));
    }
    assert_no_validation_messages(&gpu);
    (count, scored, per_frame)
}

#[test]
fn stable_cascades_do_not_shimmer_under_camera_motion() {
    let (stable, scored, stable_frames) = shimmer(CascadeFit::Stable);
    let (tight, _, tight_frames) = shimmer(CascadeFit::Tight);
    let mut sweep = Sweep::new(
        "temporal-shimmer",
        "Temporal stability: shimmering pixels per frame, sub-texel camera motion",
        "frame",
        "pixels whose shadow flips while the exact one does not",
    );
    for (label, frames) in [("stable fit", &stable_frames), ("tight fit", &tight_frames)] {
        for (i, n) in frames.iter().enumerate() {
            sweep.push(label, (i + 1) as f64, *n as f64);
        }
    }
    sweeps::record(&sweep);
    eprintln!("shimmering pixel-frames over {FRAMES} frames: stable {stable}, tight {tight}, of {scored} scored");
    assert!(
        stable * 10_000 <= scored,
        "stable cascades shimmered on {stable} of {scored} pixel-frames"
    );
}
