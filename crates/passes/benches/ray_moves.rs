//! What moving a mesh costs frames that trace rays (issue 21): wall time
//! per frame of ray-traced hard shadows with the scene still and with one
//! mesh moved before every frame, on `demo` and the million-triangle
//! `forest` at 640×360. The median of 5 rounds of 12 frames each, rounds
//! of both kinds interleaved.
//!
//! `cargo bench -p penumbra-passes --bench ray_moves`

use glam::{Mat4, Vec3};
use penumbra_device::{DeviceOptions, Gpu};
use penumbra_passes::scene::Scene;
use penumbra_passes::shadow::{ShadowFilter, ShadowSettings};
use penumbra_passes::{RenderSettings, Renderer};
use std::time::Instant;

const FRAMES: usize = 12;
const ROUNDS: usize = 5;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let gpu = Gpu::new(&DeviceOptions::default())?;
    if !gpu.info().features.ray_query {
        println!("{} has no ray queries: nothing to time", gpu.info().name);
        return Ok(());
    }
    println!("device: {} ({})", gpu.info().name, gpu.info().driver_info);
    println!(
        "{:<8} {:>10} {:>10} {:>7}",
        "scene", "still ms", "moving ms", "ratio"
    );
    for name in ["demo", "forest"] {
        let scene = Scene::builtin(name)?;
        let mut renderer = Renderer::new(&gpu, &scene)?;
        let settings = RenderSettings {
            width: 640,
            height: 360,
            shadows: ShadowSettings::with_filter(ShadowFilter::RayTraced { rays: 1 }),
            ..RenderSettings::default()
        };
        let camera = &scene.cameras[0];
        // The mesh with the most triangles moves (the first is the ground).
        let mesh = (1..scene.meshes.len())
            .max_by_key(|&m| scene.meshes[m].indices.len())
            .unwrap_or(0);
        for _ in 0..3 {
            renderer.render(camera, &settings, &[])?;
        }
        renderer.finish()?;
        let (mut still, mut moving) = (Vec::new(), Vec::new());
        let mut step = 0;
        for _ in 0..ROUNDS {
            for moves in [false, true] {
                let start = Instant::now();
                for _ in 0..FRAMES {
                    if moves {
                        step += 1;
                        let offset = Vec3::new(0.01 * (step % 20) as f32, 0.0, 0.0);
                        renderer.set_mesh_transform(mesh, Mat4::from_translation(offset))?;
                    }
                    renderer.render(camera, &settings, &[])?;
                }
                renderer.finish()?;
                let ms = start.elapsed().as_secs_f64() * 1e3 / FRAMES as f64;
                if moves {
                    moving.push(ms);
                } else {
                    still.push(ms);
                }
            }
        }
        let (still, moving) = (median(still), median(moving));
        println!(
            "{name:<8} {still:>10.2} {moving:>10.2} {:>7.2}",
            moving / still
        );
    }
    Ok(())
}
