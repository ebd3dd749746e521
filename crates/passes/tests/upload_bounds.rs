//! Data that would make the GPU read past the end of a buffer is refused
//! before it is uploaded, with an error that names it (validation on).

use glam::{Vec3, Vec4};
use penumbra_device::{DeviceOptions, Gpu};
use penumbra_frame::execute::{Executor, ExecutorOptions};
use penumbra_passes::ao::environment::{build_pipelines, EnvironmentImage};
use penumbra_passes::ao::Environment;
use penumbra_passes::gpu_scene::{Draw, GpuScene};
use penumbra_passes::pipelines::PipelineSet;
use penumbra_passes::scene::{Aabb, AlphaMode, Material, Mesh, Scene};
use penumbra_passes::PassesError;
use std::panic::{catch_unwind, AssertUnwindSafe};

fn gpu() -> Gpu {
    Gpu::new(&DeviceOptions::validated()).expect("a Vulkan 1.3 device with validation")
}

fn triangle_scene(indices: Vec<u32>) -> Scene {
    let positions = vec![Vec3::ZERO, Vec3::X, Vec3::Y];
    Scene {
        name: "triangle".into(),
        meshes: vec![Mesh {
            name: "tri".into(),
            bounds: Aabb::from_points(&positions),
            normals: vec![Vec3::Z; 3],
            positions,
            uvs: None,
            colors: None,
            indices,
            material: 0,
        }],
        materials: vec![Material {
            name: "default".into(),
            base_color: Vec4::ONE,
            base_color_texture: None,
            alpha: AlphaMode::Opaque,
            double_sided: false,
        }],
        lights: vec![],
        cameras: vec![],
        warnings: vec![],
    }
}

#[test]
fn an_index_past_the_vertices_is_refused() {
    let gpu = gpu();
    match GpuScene::upload(&gpu, &triangle_scene(vec![0, 1, 3])) {
        Err(PassesError::InvalidSetting { name, reason }) => {
            assert_eq!(name, "mesh `tri`");
            assert!(reason.contains("index 3"), "{reason}");
        }
        Err(e) => panic!("wrong error: {e}"),
        Ok(_) => panic!("an index past the vertices was uploaded"),
    }
    let scene = GpuScene::upload(&gpu, &triangle_scene(vec![0, 1, 2])).unwrap();
    assert_eq!(scene.draws.len(), 1);
    assert!(gpu.validation_log().messages().is_empty());
}

#[test]
fn a_draw_past_the_index_buffer_is_refused() {
    let gpu = gpu();
    let scene = GpuScene::upload(&gpu, &triangle_scene(vec![0, 1, 2])).unwrap();
    let last = scene.draws[0];
    // One index too many, and a range that starts past the end.
    let bad = [
        Draw {
            index_count: 4,
            ..last
        },
        Draw {
            first_index: u32::MAX,
            ..last
        },
    ];
    let mut refused = Vec::new();
    gpu.run_once("draws", |d, cmd| {
        for draw in &bad {
            let drawn = catch_unwind(AssertUnwindSafe(|| scene.draw(d, cmd, draw)));
            refused.push(drawn.is_err());
        }
    })
    .unwrap();
    assert_eq!(refused, [true, true]);
    assert!(gpu.validation_log().messages().is_empty());
}

#[test]
fn an_environment_with_missing_texels_is_refused() {
    let gpu = gpu();
    let mut executor = Executor::new(&gpu, ExecutorOptions::default()).unwrap();
    let mut pipelines = PipelineSet::new(&gpu).unwrap();
    build_pipelines(&mut pipelines, &gpu).unwrap();
    let short = EnvironmentImage {
        width: 16,
        height: 8,
        texels: vec![[1.0; 3]; 16 * 8 - 1],
    };
    match Environment::load(&gpu, &mut executor, &pipelines, "short", &short) {
        Err(PassesError::Environment { name, reason }) => {
            assert_eq!(name, "short");
            assert!(reason.contains("127 texels"), "{reason}");
        }
        Err(e) => panic!("wrong error: {e}"),
        Ok(_) => panic!("a map with missing texels was uploaded"),
    }
    assert!(gpu.validation_log().messages().is_empty());
}
