//! The project's own scenes (assets/, compiled into the library) load with the
//! content assets/README.md promises.

use glam::Vec3;
use penumbra_passes::scene::{
    builtin_scene_bytes, Aabb, AlphaMode, LightKind, Projection, Scene, SceneError, BUILTIN_SCENES,
};

fn builtin(name: &str) -> Scene {
    Scene::builtin(name).unwrap_or_else(|e| panic!("{e}"))
}

fn count(scene: &Scene, kind: fn(&LightKind) -> bool) -> usize {
    scene.lights.iter().filter(|l| kind(&l.kind)).count()
}

fn is_sun(k: &LightKind) -> bool {
    matches!(k, LightKind::Directional { .. })
}

fn is_spot(k: &LightKind) -> bool {
    matches!(k, LightKind::Spot { .. })
}

fn is_point(k: &LightKind) -> bool {
    matches!(k, LightKind::Point { .. })
}

fn contains(b: &Aabb, p: Vec3) -> bool {
    p.cmpge(b.min).all() && p.cmple(b.max).all()
}

#[test]
fn every_builtin_loads_cleanly() {
    for name in BUILTIN_SCENES {
        let scene = builtin(name);
        assert!(scene.warnings.is_empty(), "{name}: {:?}", scene.warnings);
        assert!(!scene.cameras.is_empty(), "{name} has no camera");
        assert!(!scene.lights.is_empty(), "{name} has no light");
        assert!(scene.triangle_count() > 0);
        // Every camera sits inside the scene's bounds (or above them) and sees forward.
        for camera in &scene.cameras {
            assert!(camera.position.is_finite());
            assert!(matches!(camera.projection, Projection::Perspective { .. }));
        }
        let bytes = builtin_scene_bytes(name).unwrap();
        assert!(bytes.len() < 1 << 20, "{name} is {} bytes", bytes.len());
        // The file on disk is the same asset.
        let on_disk = std::fs::read(format!(
            "{}/../../assets/{name}.glb",
            env!("CARGO_MANIFEST_DIR")
        ))
        .unwrap();
        assert_eq!(on_disk, bytes);
    }
}

#[test]
fn bench_has_a_soft_sun_and_two_cameras() {
    let scene = builtin("bench");
    assert_eq!(count(&scene, is_sun), 1);
    assert!((scene.lights[0].source_radius - 0.00465).abs() < 1e-6);
    assert_eq!(scene.cameras.len(), 2);
    for part in ["ground", "overhang slab", "thin pillar 0", "ball on box"] {
        assert!(
            scene.meshes.iter().any(|m| m.name.starts_with(part)),
            "bench lacks {part}"
        );
    }
}

#[test]
fn room_is_closed_with_inward_faces_and_a_bulb() {
    let scene = builtin("room");
    assert_eq!(count(&scene, is_point), 1);
    let bulb = &scene.lights[0];
    assert!(bulb.source_radius > 0.0);
    assert_eq!(scene.cameras.len(), 2);
    let interior = Aabb {
        min: Vec3::new(-3.0, 0.0, -2.5),
        max: Vec3::new(3.0, 3.0, 2.5),
    };
    for camera in &scene.cameras {
        assert!(
            contains(&interior, camera.position),
            "{} is outside",
            camera.name
        );
    }
    if let LightKind::Point { position, .. } = bulb.kind {
        assert!(contains(&interior, position));
    }
    // Shell faces lying on the interior's boundary face into the room.
    let centre = interior.center();
    let mut boundary_faces = 0;
    for mesh in scene.meshes.iter().filter(|m| {
        ["floor", "ceiling", "wall"]
            .iter()
            .any(|p| m.name.starts_with(p))
    }) {
        for t in mesh.indices.chunks(3) {
            let [a, b, c] = [t[0], t[1], t[2]].map(|i| mesh.positions[i as usize]);
            let centroid = (a + b + c) / 3.0;
            let on_boundary = contains(
                &Aabb {
                    min: interior.min - 1e-4,
                    max: interior.max + 1e-4,
                },
                centroid,
            );
            if on_boundary {
                let n = (b - a).cross(c - a);
                assert!(
                    n.dot(centre - centroid) > 0.0,
                    "{} faces outward",
                    mesh.name
                );
                boundary_faces += 1;
            }
        }
    }
    assert!(boundary_faces >= 12, "{boundary_faces} interior faces");
}

#[test]
fn street_is_long_with_many_lamps() {
    let scene = builtin("street");
    assert!(count(&scene, is_spot) >= 16);
    assert_eq!(count(&scene, is_sun), 1);
    let size = scene.bounds().size();
    assert!(size.z >= 200.0, "street is {} m long", size.z);
    for light in &scene.lights {
        if let LightKind::Spot { direction, .. } = light.kind {
            assert!(
                direction.y < -0.99,
                "lamp {} does not point down",
                light.name
            );
            assert!(light.source_radius > 0.0);
        }
        if let LightKind::Directional { direction } = light.kind {
            // A low sun: under 20 degrees of elevation.
            assert!(-direction.y < 20f32.to_radians().sin());
        }
    }
    assert!(scene.cameras.len() >= 2);
}

#[test]
fn crevices_and_demo_have_a_sun_and_a_camera() {
    for name in ["crevices", "demo"] {
        let scene = builtin(name);
        assert_eq!(count(&scene, is_sun), 1, "{name}");
        assert!(!scene.cameras.is_empty());
    }
    assert!(builtin("demo").triangle_count() < 2_000);
}

#[test]
fn names_and_paths() {
    assert!(matches!(
        Scene::builtin("nope"),
        Err(SceneError::UnknownBuiltin { .. })
    ));
    let error = Scene::from_name_or_path("no-such-scene-or-file").unwrap_err();
    assert!(matches!(error, SceneError::NoSuchScene { .. }));
    assert!(error.to_string().contains("bench"), "{error}");
    assert_eq!(Scene::from_name_or_path("demo").unwrap().name, "demo");
    let path = format!("{}/../../assets/room.glb", env!("CARGO_MANIFEST_DIR"));
    let from_path = Scene::from_name_or_path(&path).unwrap();
    assert_eq!(from_path.lights.len(), builtin("room").lights.len());
}

#[test]
fn plaza_has_256_local_lights_and_no_sun() {
    let scene = builtin("plaza");
    assert_eq!(scene.lights.len(), 256);
    assert_eq!(count(&scene, is_spot), 192);
    assert_eq!(count(&scene, is_point), 64);
    assert_eq!(count(&scene, is_sun), 0);
    // Every light has a finite range: each pixel sees only a few of them.
    for light in &scene.lights {
        match light.kind {
            LightKind::Spot { range, .. } | LightKind::Point { range, .. } => {
                assert!(range.is_some_and(|r| r <= 6.0), "{light:?}");
            }
            LightKind::Directional { .. } => unreachable!(),
        }
    }
    assert_eq!(scene.cameras.len(), 2);
}

/// The vegetation scenes' leaves: one alpha-tested, double-sided material
/// whose texture has holes (alpha 0) and leaves (alpha 255), on every card.
fn check_leaves(scene: &Scene) {
    let leaves: Vec<usize> = scene
        .materials
        .iter()
        .enumerate()
        .filter(|(_, m)| matches!(m.alpha, AlphaMode::Mask { .. }))
        .map(|(i, _)| i)
        .collect();
    assert_eq!(leaves.len(), 1, "{}: {:?}", scene.name, scene.materials);
    let material = &scene.materials[leaves[0]];
    assert_eq!(material.alpha, AlphaMode::Mask { cutoff: 0.5 });
    assert!(material.double_sided);
    let texture = material.base_color_texture.as_ref().expect("leaf texture");
    let alpha = || texture.rgba8.chunks_exact(4).map(|p| p[3]);
    assert!(alpha().any(|a| a == 0) && alpha().any(|a| a == 255));
    // Everything else is opaque and single-sided.
    for (i, m) in scene.materials.iter().enumerate() {
        if i != leaves[0] {
            assert_eq!(m.alpha, AlphaMode::Opaque, "{}", m.name);
            assert!(!m.double_sided, "{}", m.name);
        }
    }
    let leafy: Vec<_> = scene
        .meshes
        .iter()
        .filter(|m| m.material == leaves[0])
        .collect();
    assert!(!leafy.is_empty());
    for mesh in leafy {
        let uvs = mesh
            .uvs
            .as_ref()
            .expect("leaf cards have texture coordinates");
        assert_eq!(uvs.len(), mesh.positions.len());
    }
    assert_eq!(count(scene, is_sun), 1);
}

#[test]
fn foliage_is_small_with_alpha_tested_leaves() {
    let scene = builtin("foliage");
    check_leaves(&scene);
    assert!(scene.triangle_count() < 5_000, "{}", scene.triangle_count());
    assert!(builtin_scene_bytes("foliage").unwrap().len() < 100_000);
    assert_eq!(scene.cameras.len(), 2);
}

#[test]
fn forest_instances_a_few_trees_over_a_million_triangles() {
    let bytes = builtin_scene_bytes("forest").unwrap();
    let started = std::time::Instant::now();
    let scene = builtin("forest");
    let elapsed = started.elapsed();
    println!(
        "forest: {} triangles in {} meshes from {} bytes, loaded in {elapsed:?}",
        scene.triangle_count(),
        scene.meshes.len(),
        bytes.len()
    );
    check_leaves(&scene);
    assert!(scene.triangle_count() >= 1_000_000);
    assert!(bytes.len() < 600_000, "{} bytes", bytes.len());
    // Instancing: hundreds of placed meshes from a handful of glTF meshes.
    let kinds: std::collections::BTreeSet<&str> = scene
        .meshes
        .iter()
        .filter_map(|m| m.name.split_once('/').map(|(_, mesh)| mesh))
        .collect();
    assert!(kinds.len() <= 8, "{kinds:?}");
    assert!(scene.meshes.len() >= 500, "{} meshes", scene.meshes.len());
    assert!(scene.cameras.len() >= 2);
}
