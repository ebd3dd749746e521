//! Loading the public glTF test models (valid and invalid), and every error
//! path with small broken documents generated here.

use std::path::{Path, PathBuf};

use glam::{Vec3, Vec4};
use penumbra_passes::scene::{
    AccessorProblem, AlphaMode, BufferProblem, LightKind, NodeProblem, PrimitiveProblem,
    Projection, Scene, SceneError,
};
use serde_json::{json, Value};

// ---------------------------------------------------------------------------
// The shared test models
// ---------------------------------------------------------------------------

/// `../shared/scenes` beside the workspace, found by walking up from this
/// crate. Missing, the tests fail: a silent skip would pass a CI that lost them.
fn shared_scenes() -> PathBuf {
    let here = Path::new(env!("CARGO_MANIFEST_DIR"));
    here.ancestors()
        .map(|a| a.join("shared").join("scenes"))
        .find(|p| p.join("valid").is_dir())
        .unwrap_or_else(|| {
            panic!(
                "the shared test models were not found: expected shared/scenes/valid \
                 beside the repository (../shared/scenes), searched upwards from {}",
                here.display()
            )
        })
}

fn load_shared(relative: &str) -> Result<Scene, SceneError> {
    Scene::load(shared_scenes().join(relative))
}

fn expect_valid(relative: &str) -> Scene {
    match load_shared(relative) {
        Ok(scene) => scene,
        Err(e) => panic!("{relative} should load: {e}"),
    }
}

/// Loads an invalid model, checks the message names the file, returns the error.
fn expect_invalid(relative: &str) -> SceneError {
    let result = load_shared(relative);
    let error = match result {
        Ok(_) => panic!("{relative} should be rejected"),
        Err(e) => e,
    };
    let message = error.to_string();
    let file_name = Path::new(relative).file_name().unwrap().to_str().unwrap();
    assert!(
        message.contains(file_name),
        "message should name {file_name}: {message}"
    );
    println!("{relative}: {message}");
    error
}

#[test]
fn every_valid_model_loads() {
    let root = shared_scenes();
    let mut count = 0;
    for dir in std::fs::read_dir(root.join("valid")).unwrap() {
        for file in std::fs::read_dir(dir.unwrap().path()).unwrap() {
            let path = file.unwrap().path();
            let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
            if ext == "gltf" || ext == "glb" {
                let scene = Scene::load(&path).unwrap_or_else(|e| panic!("{e}"));
                assert!(scene.triangle_count() > 0, "{}", path.display());
                assert!(!scene.bounds().is_empty());
                count += 1;
            }
        }
    }
    assert!(count >= 5, "found only {count} valid models");
}

#[test]
fn box_textured_has_its_texture() {
    let scene = expect_valid("valid/BoxTextured-glTF/BoxTextured.gltf");
    assert_eq!(scene.meshes.len(), 1);
    assert_eq!(scene.triangle_count(), 12);
    let mesh = &scene.meshes[0];
    let material = &scene.materials[mesh.material];
    let texture = material.base_color_texture.as_ref().expect("texture");
    assert_eq!(texture.name, "CesiumLogoFlat.png");
    assert!(texture.width > 0 && texture.height > 0);
    assert_eq!(
        texture.rgba8.len(),
        (texture.width * texture.height * 4) as usize
    );
    assert_eq!(mesh.uvs.as_ref().map(Vec::len), Some(mesh.positions.len()));
    assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
}

#[test]
fn engine_glb_flattens_many_nodes() {
    let scene = expect_valid("valid/2CylinderEngine-glTF-Binary/2CylinderEngine.glb");
    assert!(scene.meshes.len() > 20, "{} meshes", scene.meshes.len());
    assert!(scene.triangle_count() > 50_000);
    for mesh in &scene.meshes {
        assert_eq!(mesh.positions.len(), mesh.normals.len());
        assert!(mesh
            .indices
            .iter()
            .all(|&i| (i as usize) < mesh.positions.len()));
        assert!(mesh.normals.iter().all(|n| (n.length() - 1.0).abs() < 1e-3));
    }
}

#[test]
fn cameras_model_keeps_both_projections() {
    let scene = expect_valid("valid/cameras/Cameras.gltf");
    assert_eq!(scene.cameras.len(), 2);
    assert!(matches!(
        scene.cameras[0].projection,
        Projection::Perspective { yfov, zfar: Some(_), .. } if (yfov - 0.7).abs() < 1e-6
    ));
    assert!(matches!(
        scene.cameras[1].projection,
        Projection::Orthographic { .. }
    ));
    assert!((scene.cameras[0].position - Vec3::new(0.5, 0.5, 3.0)).length() < 1e-6);
    // The square has no normals: flat ones are computed (2 triangles, 6 vertices).
    assert_eq!(scene.triangle_count(), 2);
    assert_eq!(scene.meshes[0].positions.len(), 6);
}

#[test]
fn skin_is_ignored_with_a_notice() {
    let scene = expect_valid("valid/simple_skin/simple_skin.gltf");
    assert!(
        scene.warnings.iter().any(|w| w.contains("skin")),
        "{:?}",
        scene.warnings
    );
    assert!(scene.warnings.iter().any(|w| w.contains("animation")));
}

#[test]
fn morph_targets_and_animation_are_ignored_with_notices() {
    let scene = expect_valid("valid/AnimatedMorphCube-glTF/AnimatedMorphCube.gltf");
    assert!(
        scene.warnings.iter().any(|w| w.contains("morph")),
        "{:?}",
        scene.warnings
    );
    assert!(scene.warnings.iter().any(|w| w.contains("animation")));
    // Each kind is reported once.
    assert_eq!(
        scene
            .warnings
            .iter()
            .filter(|w| w.contains("morph"))
            .count(),
        1
    );
}

#[test]
fn index_out_of_range_is_rejected() {
    for file in [
        "invalid/IndexOutOfRange/IndexOutOfRange.gltf",
        "invalid/IndexOutOfRange/AllIndicesOutOfRange.gltf",
    ] {
        let error = expect_invalid(file);
        match error {
            SceneError::Accessor(e) => {
                assert!(matches!(
                    e.problem,
                    AccessorProblem::IndexOutOfRange {
                        vertex_count: 24,
                        ..
                    }
                ));
                assert_eq!(e.accessor, 0);
                assert_eq!(e.semantic, "indices");
                assert!(e.to_string().contains("mesh 0 \"Mesh\" primitive 0"));
            }
            other => panic!("unexpected error {other}"),
        }
    }
}

#[test]
fn missing_bin_is_rejected() {
    let error = expect_invalid("invalid/MissingBin/BoxTextured.gltf");
    assert!(error.to_string().contains("BoxTextured0.bin"), "{error}");
    assert!(matches!(
        error,
        SceneError::Buffer {
            problem: BufferProblem::Unreadable { .. },
            ..
        }
    ));
}

#[test]
fn infinite_values_are_rejected() {
    let error = expect_invalid("invalid/BoxWithInfinites-glTF-Binary/BoxWithInfinites.glb");
    match error {
        SceneError::Accessor(e) => {
            assert!(matches!(e.problem, AccessorProblem::NonFinite { .. }));
            assert_eq!(e.semantic, "POSITION");
        }
        other => panic!("unexpected error {other}"),
    }
}

#[test]
fn incorrect_vertex_arrays_are_rejected() {
    let error = expect_invalid("invalid/IncorrectVertexArrays/Cube.gltf");
    // The first bad primitive is "TruncatedCube": 35 vertices are not whole triangles.
    assert!(
        matches!(
            error,
            SceneError::Primitive {
                problem: PrimitiveProblem::NotTriangles { count: 35, .. },
                ..
            }
        ),
        "{error}"
    );
    assert!(error.to_string().contains("TruncatedCube"));
}

// ---------------------------------------------------------------------------
// Generated documents
// ---------------------------------------------------------------------------

fn base64(bytes: &[u8]) -> String {
    const ALPHABET: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::new();
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            *chunk.get(1).unwrap_or(&0),
            *chunk.get(2).unwrap_or(&0),
        ];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(ALPHABET[((n >> (18 - 6 * k)) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

fn f32_bytes(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

fn data_uri(bytes: &[u8]) -> String {
    format!("data:application/octet-stream;base64,{}", base64(bytes))
}

/// One triangle in the XY plane (counter-clockwise seen from +Z), positions
/// then u16 indices in one embedded buffer; node 0 "tri" places mesh 0 "tri".
fn triangle_doc() -> Value {
    let mut bin = f32_bytes(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
    bin.extend([0u8, 0, 1, 0, 2, 0, 0, 0]);
    json!({
        "asset": { "version": "2.0" },
        "scene": 0,
        "scenes": [{ "nodes": [0] }],
        "nodes": [{ "name": "tri", "mesh": 0 }],
        "meshes": [{ "name": "tri", "primitives": [{ "attributes": { "POSITION": 0 }, "indices": 1 }] }],
        "accessors": [
            { "bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
              "min": [0, 0, 0], "max": [1, 1, 0] },
            { "bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR" }
        ],
        "bufferViews": [
            { "buffer": 0, "byteOffset": 0, "byteLength": 36 },
            { "buffer": 0, "byteOffset": 36, "byteLength": 6 }
        ],
        "buffers": [{ "byteLength": 44, "uri": data_uri(&bin) }]
    })
}

fn load(doc: &Value) -> Result<Scene, SceneError> {
    Scene::load_from_slice(doc.to_string().as_bytes(), "generated.gltf")
}

fn load_err(doc: &Value) -> SceneError {
    match load(doc) {
        Ok(_) => panic!("document should be rejected"),
        Err(e) => {
            let message = e.to_string();
            assert!(message.contains("generated.gltf"), "{message}");
            e
        }
    }
}

#[test]
fn generated_triangle_loads_with_flat_normal() {
    let scene = load(&triangle_doc()).unwrap();
    assert_eq!(scene.meshes.len(), 1);
    let mesh = &scene.meshes[0];
    assert_eq!(mesh.name, "tri/tri");
    assert_eq!(mesh.triangle_count(), 1);
    assert!(mesh.normals.iter().all(|n| (*n - Vec3::Z).length() < 1e-6));
    assert_eq!(mesh.bounds.max, Vec3::new(1.0, 1.0, 0.0));
    // No material: the default one is appended.
    assert_eq!(scene.materials[mesh.material].name, "default");
    assert_eq!(scene.materials[mesh.material].base_color, Vec4::ONE);
}

#[test]
fn non_finite_matrix_is_rejected() {
    let mut doc = triangle_doc();
    // 1e39 does not fit in f32: it parses as infinity.
    doc["nodes"][0]["matrix"] = json!([1e39, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]);
    let error = load_err(&doc);
    assert!(matches!(
        error,
        SceneError::Node {
            problem: NodeProblem::NonFiniteTransform { part: "matrix" },
            ..
        }
    ));
    assert!(error.to_string().contains("node 0 \"tri\""), "{error}");
}

#[test]
fn overflowing_world_transform_is_rejected() {
    let mut doc = triangle_doc();
    doc["nodes"] = json!([
        { "name": "big", "scale": [1e30, 1e30, 1e30], "children": [1] },
        { "name": "tri", "scale": [1e30, 1e30, 1e30], "mesh": 0 }
    ]);
    let error = load_err(&doc);
    assert!(matches!(error, SceneError::Node { .. }), "{error}");
}

#[test]
fn zero_rotation_is_rejected() {
    let mut doc = triangle_doc();
    doc["nodes"][0]["rotation"] = json!([0, 0, 0, 0]);
    assert!(matches!(
        load_err(&doc),
        SceneError::Node {
            problem: NodeProblem::ZeroRotation,
            ..
        }
    ));
}

#[test]
fn truncated_buffer_is_rejected() {
    let mut doc = triangle_doc();
    doc["buffers"][0]["byteLength"] = json!(100);
    let error = load_err(&doc);
    assert!(matches!(
        error,
        SceneError::Buffer {
            problem: BufferProblem::Truncated {
                expected: 100,
                actual: 44
            },
            ..
        }
    ));
    assert!(error.to_string().contains("buffer 0"));
}

#[test]
fn mixed_primitives_draw_the_triangles_and_warn_about_the_rest() {
    let mut doc = triangle_doc();
    // The triangle's own accessors drawn as points, lines and a line strip beside it.
    doc["meshes"] = json!([
        { "name": "tri", "primitives": [
            { "attributes": { "POSITION": 0 }, "mode": 0 },
            { "attributes": { "POSITION": 0 }, "indices": 1 },
            { "attributes": { "POSITION": 0 }, "mode": 3 }
        ] },
        { "name": "guides", "primitives": [
            { "attributes": { "POSITION": 0 }, "indices": 1, "mode": 1 },
            { "attributes": { "POSITION": 0 }, "mode": 1 }
        ] }
    ]);
    doc["nodes"] = json!([{ "name": "tri", "mesh": 0 }, { "name": "guides", "mesh": 1 }]);
    doc["scenes"] = json!([{ "nodes": [0, 1] }]);
    let scene = load(&doc).unwrap();
    assert_eq!(scene.meshes.len(), 1, "only the triangle is drawn");
    assert_eq!(scene.meshes[0].name, "tri/tri#1");
    assert_eq!(scene.triangle_count(), 1);
    let skipped: Vec<&String> = scene
        .warnings
        .iter()
        .filter(|w| w.contains("skipped"))
        .collect();
    assert_eq!(skipped.len(), 3, "one warning per mode: {skipped:?}");
    for (mode, count, first) in [
        ("POINTS", 1, "mesh 0 \"tri\" primitive 0"),
        ("LINE_STRIP", 1, "mesh 0 \"tri\" primitive 2"),
        ("LINES", 2, "mesh 1 \"guides\" primitive 0"),
    ] {
        let prefix = format!("generated.gltf: {count} {mode} primitive(s) skipped");
        assert!(
            skipped
                .iter()
                .any(|w| w.starts_with(&prefix) && w.contains(first)),
            "no warning {prefix:?} naming {first}: {skipped:?}"
        );
    }
}

#[test]
fn lines_only_give_an_empty_scene_with_a_warning() {
    let mut doc = triangle_doc();
    doc["meshes"][0]["primitives"][0]["mode"] = json!(1);
    let scene = load(&doc).unwrap();
    assert!(scene.meshes.is_empty());
    assert_eq!(
        scene.warnings,
        vec![
            "generated.gltf: 1 LINES primitive(s) skipped (mesh 0 \"tri\" primitive 0): \
             only triangles are drawn, cast shadows and occlude"
                .to_owned()
        ]
    );
}

#[test]
fn absurd_count_is_rejected_before_allocating() {
    let mut doc = triangle_doc();
    doc["accessors"][0]["count"] = json!(1u64 << 29);
    match load_err(&doc) {
        SceneError::Accessor(e) => {
            assert!(matches!(e.problem, AccessorProblem::TooMany { .. }));
            assert_eq!(e.semantic, "POSITION");
        }
        other => panic!("unexpected {other}"),
    }
}

#[test]
fn instancing_bomb_is_refused_before_decoding() {
    // 33 nodes place one mesh of 2^20 vertices: 33 * 2^20 > 2^25. The buffer
    // holds nothing, so only a check made before reading can give this error.
    let mut doc = triangle_doc();
    let count = 1u64 << 20;
    doc["accessors"][0]["count"] = json!(count);
    doc["accessors"][1]["count"] = json!(count);
    doc["bufferViews"][0]["byteLength"] = json!(count * 12);
    doc["bufferViews"][1] =
        json!({ "buffer": 0, "byteOffset": count * 12, "byteLength": count * 2 });
    doc["buffers"][0] = json!({ "byteLength": count * 14 });
    doc["nodes"] = json!((0..33).map(|_| json!({ "mesh": 0 })).collect::<Vec<_>>());
    doc["scenes"][0]["nodes"] = json!((0..33).collect::<Vec<_>>());
    let error = load_err(&doc);
    assert!(
        matches!(
            error,
            SceneError::TooLarge { what: "vertices", count, limit, .. }
                if count == 33 * (1 << 20) && limit == 1 << 25
        ),
        "{error}"
    );
}

#[test]
fn accessor_past_its_view_is_rejected() {
    let mut doc = triangle_doc();
    doc["accessors"][0]["count"] = json!(1000);
    match load_err(&doc) {
        SceneError::Accessor(e) => assert!(
            matches!(e.problem, AccessorProblem::OutOfView { view: 0, .. }),
            "{e}"
        ),
        other => panic!("unexpected {other}"),
    }
    // A large stride runs off the end as well.
    let mut doc = triangle_doc();
    doc["bufferViews"][0]["byteStride"] = json!(16);
    assert!(matches!(load_err(&doc), SceneError::Accessor(_)));
}

#[test]
fn view_past_its_buffer_is_rejected() {
    let mut doc = triangle_doc();
    doc["bufferViews"][0]["byteLength"] = json!(4000);
    match load_err(&doc) {
        SceneError::Accessor(e) => assert!(
            matches!(
                e.problem,
                AccessorProblem::ViewOutOfBuffer { buffer: 0, .. }
            ),
            "{e}"
        ),
        other => panic!("unexpected {other}"),
    }
}

#[test]
fn out_of_range_index_is_rejected() {
    let mut bin = f32_bytes(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
    bin.extend([0u8, 0, 1, 0, 7, 0, 0, 0]);
    let mut doc = triangle_doc();
    doc["buffers"][0]["uri"] = json!(data_uri(&bin));
    match load_err(&doc) {
        SceneError::Accessor(e) => assert!(matches!(
            e.problem,
            AccessorProblem::IndexOutOfRange {
                position: 2,
                index: 7,
                vertex_count: 3
            }
        )),
        other => panic!("unexpected {other}"),
    }
}

#[test]
fn non_finite_position_is_rejected() {
    let mut bin = f32_bytes(&[0.0, 0.0, 0.0, f32::INFINITY, 0.0, 0.0, 0.0, f32::NAN, 0.0]);
    bin.extend([0u8, 0, 1, 0, 2, 0, 0, 0]);
    let mut doc = triangle_doc();
    doc["buffers"][0]["uri"] = json!(data_uri(&bin));
    match load_err(&doc) {
        SceneError::Accessor(e) => {
            assert!(matches!(
                e.problem,
                AccessorProblem::NonFinite { element: 1 }
            ))
        }
        other => panic!("unexpected {other}"),
    }
}

#[test]
fn attribute_count_mismatch_is_rejected() {
    let mut doc = triangle_doc();
    // NORMAL reuses the position view with one element fewer.
    doc["accessors"]
        .as_array_mut()
        .unwrap()
        .push(json!({ "bufferView": 0, "componentType": 5126, "count": 2, "type": "VEC3" }));
    doc["meshes"][0]["primitives"][0]["attributes"]["NORMAL"] = json!(2);
    match load_err(&doc) {
        SceneError::Accessor(e) => {
            assert!(matches!(
                e.problem,
                AccessorProblem::CountMismatch {
                    count: 2,
                    expected: 3
                }
            ));
            assert_eq!(e.semantic, "NORMAL");
            assert_eq!(e.accessor, 2);
        }
        other => panic!("unexpected {other}"),
    }
}

#[test]
fn wrong_accessor_type_is_rejected() {
    let mut doc = triangle_doc();
    doc["accessors"][1]["componentType"] = json!(5126);
    match load_err(&doc) {
        SceneError::Accessor(e) => assert!(matches!(e.problem, AccessorProblem::Format { .. })),
        other => panic!("unexpected {other}"),
    }
}

#[test]
fn non_triangle_count_is_rejected() {
    let mut doc = triangle_doc();
    doc["accessors"][1]["count"] = json!(2);
    assert!(matches!(
        load_err(&doc),
        SceneError::Primitive {
            problem: PrimitiveProblem::NotTriangles {
                count: 2,
                what: "indices"
            },
            ..
        }
    ));
}

#[test]
fn sparse_accessor_is_rejected() {
    let mut doc = triangle_doc();
    doc["accessors"][0]["sparse"] = json!({
        "count": 1,
        "indices": { "bufferView": 1, "componentType": 5123 },
        "values": { "bufferView": 0 }
    });
    match load_err(&doc) {
        SceneError::Accessor(e) => assert!(matches!(e.problem, AccessorProblem::Sparse)),
        other => panic!("unexpected {other}"),
    }
}

#[test]
fn nonexistent_file_is_rejected() {
    let path = std::env::temp_dir().join("penumbra-no-such-scene.gltf");
    let error = Scene::load(&path).expect_err("should fail");
    assert!(matches!(error, SceneError::Io { .. }));
    assert!(error.to_string().contains("penumbra-no-such-scene.gltf"));
}

#[test]
fn malformed_json_is_rejected() {
    let error = Scene::load_from_slice(b"{ \"asset\": ", "broken.gltf").expect_err("should fail");
    assert!(matches!(error, SceneError::Json { .. }));
    assert!(error.to_string().starts_with("broken.gltf: "));
}

#[test]
fn dangling_indices_are_rejected_without_panicking() {
    let mut doc = triangle_doc();
    doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = json!(99);
    let error = load_err(&doc);
    assert!(matches!(error, SceneError::Validation { .. }));
    assert!(error.to_string().contains("POSITION"), "{error}");

    let mut doc = triangle_doc();
    doc["meshes"][0]["primitives"][0]["indices"] = json!(99);
    let error = load_err(&doc);
    assert!(
        matches!(&error, SceneError::Validation { path, .. } if path.contains("indices")),
        "{error}"
    );
}

/// A Draco-compressed triangle as exporters write it: the accessors keep
/// their counts and bounds but have no buffer view; the primitive's extension
/// points at the compressed bytes.
fn draco_doc() -> Value {
    let mut doc = triangle_doc();
    doc["extensionsUsed"] = json!(["KHR_mesh_quantization", "KHR_draco_mesh_compression"]);
    doc["extensionsRequired"] = json!(["KHR_mesh_quantization", "KHR_draco_mesh_compression"]);
    doc["accessors"][0]
        .as_object_mut()
        .unwrap()
        .remove("bufferView");
    doc["accessors"][1]
        .as_object_mut()
        .unwrap()
        .remove("bufferView");
    doc["meshes"][0]["primitives"][0]["extensions"] = json!({
        "KHR_draco_mesh_compression": { "bufferView": 0, "attributes": { "POSITION": 0 } }
    });
    doc["bufferViews"] = json!([{ "buffer": 0, "byteOffset": 0, "byteLength": 44 }]);
    doc
}

#[test]
fn draco_is_refused_by_naming_the_extension() {
    let error = load_err(&draco_doc());
    let message = error.to_string();
    assert!(
        matches!(
            &error,
            SceneError::UnsupportedExtension { extension, index: 1, .. }
                if extension == "KHR_draco_mesh_compression"
        ),
        "{message}"
    );
    assert!(
        message.starts_with(
            "generated.gltf: extensionsRequired[1]: the required extension \
             KHR_draco_mesh_compression is not supported (its meshes are compressed"
        ),
        "{message}"
    );
    assert!(message.contains("KHR_mesh_quantization"), "{message}");

    // Required but unknown to everyone: named, without a hint.
    let mut doc = triangle_doc();
    doc["extensionsRequired"] = json!(["EXT_made_up"]);
    let message = load_err(&doc).to_string();
    assert!(
        message.contains("extensionsRequired[0]: the required extension EXT_made_up"),
        "{message}"
    );
}

#[test]
fn supported_required_extensions_load() {
    let mut doc = triangle_doc();
    doc["extensionsUsed"] = json!(["KHR_lights_punctual", "KHR_mesh_quantization"]);
    doc["extensionsRequired"] = json!(["KHR_lights_punctual", "KHR_mesh_quantization"]);
    let scene = load(&doc).unwrap();
    assert_eq!(scene.triangle_count(), 1);
}

/// A glTF 1.0 document: collections are objects keyed by id.
fn gltf1_doc() -> Value {
    json!({
        "asset": { "version": "1.0" },
        "scene": "defaultScene",
        "scenes": { "defaultScene": { "nodes": ["tri"] } },
        "nodes": { "tri": { "meshes": ["tri"] } },
        "meshes": { "tri": { "primitives": [
            { "attributes": { "POSITION": "positions" }, "indices": "indices", "mode": 4 }
        ] } },
        "accessors": {
            "positions": { "bufferView": "view", "byteOffset": 0, "componentType": 5126,
                           "count": 3, "type": "VEC3" },
            "indices": { "bufferView": "view", "byteOffset": 36, "componentType": 5123,
                         "count": 3, "type": "SCALAR" }
        },
        "bufferViews": { "view": { "buffer": "data", "byteOffset": 0, "byteLength": 44 } },
        "buffers": { "data": { "byteLength": 44, "type": "arraybuffer", "uri": "tri.bin" } }
    })
}

fn expect_version_error(error: SceneError, version: &str, evidence: &str) {
    let message = error.to_string();
    match &error {
        SceneError::UnsupportedVersion {
            version: v,
            evidence: e,
            ..
        } => {
            assert_eq!(v, version, "{message}");
            assert!(e.contains(evidence), "{message}");
        }
        _ => panic!("expected a version error, got: {message}"),
    }
    assert!(
        message.contains(&format!("glTF {version} is not supported, only glTF 2.0")),
        "{message}"
    );
}

#[test]
fn gltf_1_is_refused_by_naming_the_version() {
    expect_version_error(load_err(&gltf1_doc()), "1.0", "asset.version");

    // Without a version, the 1.0 shape gives it away.
    let mut doc = gltf1_doc();
    doc.as_object_mut().unwrap().remove("asset");
    expect_version_error(load_err(&doc), "1.0", "\"accessors\" being an object");

    // Binary glTF 1.0: GLB container version 1.
    let json = gltf1_doc().to_string();
    let mut glb = b"glTF".to_vec();
    glb.extend(1u32.to_le_bytes());
    glb.extend((20 + json.len() as u32).to_le_bytes());
    glb.extend((json.len() as u32).to_le_bytes());
    glb.extend(0u32.to_le_bytes());
    glb.extend(json.as_bytes());
    let error = Scene::load_from_slice(&glb, "generated.glb").expect_err("must fail");
    expect_version_error(error, "1.0", "GLB header");
}

#[test]
fn other_versions_are_checked_as_the_spec_says() {
    let with_asset = |asset: Value| {
        let mut doc = triangle_doc();
        doc["asset"] = asset;
        load(&doc)
    };
    // Any 2.x is readable unless minVersion asks for more than 2.0.
    assert!(with_asset(json!({ "version": "2.1" })).is_ok());
    assert!(with_asset(json!({ "version": "2.0.1" })).is_ok());
    assert!(with_asset(json!({ "version": "2.1", "minVersion": "2.0" })).is_ok());
    let error = with_asset(json!({ "version": "2.1", "minVersion": "2.1" })).unwrap_err();
    expect_version_error(error, "2.1", "asset.minVersion");
    let error = with_asset(json!({ "version": "3.0" })).unwrap_err();
    expect_version_error(error, "3.0", "asset.version");
}

#[test]
fn used_extensions_are_noted() {
    let mut doc = triangle_doc();
    doc["extensionsUsed"] = json!(["KHR_materials_clearcoat"]);
    let scene = load(&doc).unwrap();
    assert!(scene
        .warnings
        .iter()
        .any(|w| w.contains("KHR_materials_clearcoat")));
}

#[test]
fn node_cycle_is_rejected() {
    let mut doc = triangle_doc();
    doc["nodes"] = json!([
        { "name": "a", "children": [1] },
        { "name": "b", "children": [0], "mesh": 0 }
    ]);
    match load(&doc) {
        // Either the validator or the traversal must catch it; neither may hang.
        Err(SceneError::Node {
            problem: NodeProblem::NotATree,
            ..
        })
        | Err(SceneError::Validation { .. }) => {}
        other => panic!("unexpected {other:?}"),
    }
}

#[test]
fn bad_glb_container_is_rejected() {
    let mut glb = b"glTF".to_vec();
    glb.extend(2u32.to_le_bytes());
    glb.extend(1u32.to_le_bytes()); // length smaller than the header itself
    let error = Scene::load_from_slice(&glb, "bad.glb").expect_err("fail");
    assert!(matches!(error, SceneError::Container { .. }));
    glb.truncate(8);
    glb.extend(u32::MAX.to_le_bytes());
    assert!(Scene::load_from_slice(&glb, "bad.glb").is_err());
}

#[test]
fn external_buffer_from_memory_is_rejected() {
    let mut doc = triangle_doc();
    doc["buffers"][0]["uri"] = json!("triangle.bin");
    assert!(matches!(
        load_err(&doc),
        SceneError::Buffer {
            problem: BufferProblem::ExternalInMemory { .. },
            ..
        }
    ));
}

#[test]
fn zero_area_mesh_is_skipped_with_a_warning() {
    let mut bin = f32_bytes(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 2.0, 0.0, 0.0]);
    bin.extend([0u8, 0, 1, 0, 2, 0, 0, 0]);
    let mut doc = triangle_doc();
    doc["buffers"][0]["uri"] = json!(data_uri(&bin));
    let scene = load(&doc).unwrap();
    assert!(scene.meshes.is_empty());
    assert!(scene.warnings.iter().any(|w| w.contains("zero area")));
    assert!(scene.bounds().is_empty());
}

#[test]
fn empty_primitive_is_skipped_with_a_warning() {
    let mut doc = triangle_doc();
    doc["accessors"][1]["count"] = json!(0);
    let scene = load(&doc).unwrap();
    assert!(scene.meshes.is_empty());
    assert!(scene.warnings.iter().any(|w| w.contains("no triangles")));
}

#[test]
fn mirrored_node_flips_winding() {
    let mut doc = triangle_doc();
    doc["nodes"][0]["scale"] = json!([-1, 1, 1]);
    let scene = load(&doc).unwrap();
    let mesh = &scene.meshes[0];
    let p = |i: usize| mesh.positions[mesh.indices[i] as usize];
    let geometric = (p(1) - p(0)).cross(p(2) - p(0)).normalize();
    // The mirrored triangle still faces +Z, and its winding agrees with its normal.
    assert!((geometric - Vec3::Z).length() < 1e-6, "{geometric}");
    assert!(mesh.normals.iter().all(|n| n.dot(geometric) > 0.99));
}

#[test]
fn non_uniform_scale_keeps_normals_perpendicular() {
    // A triangle tilted 45 degrees with explicit normals, stretched along Y.
    let s = std::f32::consts::FRAC_1_SQRT_2;
    let mut bin = f32_bytes(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0]);
    bin.extend([0u8, 0, 1, 0, 2, 0, 0, 0]);
    bin.extend(f32_bytes(&[0.0, -s, s, 0.0, -s, s, 0.0, -s, s]));
    let mut doc = triangle_doc();
    doc["buffers"][0] = json!({ "byteLength": bin.len(), "uri": data_uri(&bin) });
    doc["bufferViews"]
        .as_array_mut()
        .unwrap()
        .push(json!({ "buffer": 0, "byteOffset": 44, "byteLength": 36 }));
    doc["accessors"]
        .as_array_mut()
        .unwrap()
        .push(json!({ "bufferView": 2, "componentType": 5126, "count": 3, "type": "VEC3" }));
    doc["accessors"][0]["max"] = json!([1, 1, 1]);
    doc["meshes"][0]["primitives"][0]["attributes"]["NORMAL"] = json!(2);
    doc["nodes"][0]["scale"] = json!([1, 4, 1]);
    let scene = load(&doc).unwrap();
    let mesh = &scene.meshes[0];
    let edge = mesh.positions[2] - mesh.positions[0];
    for n in &mesh.normals {
        assert!((n.length() - 1.0).abs() < 1e-5);
        assert!(
            n.dot(edge).abs() < 1e-5,
            "normal {n} not perpendicular to {edge}"
        );
    }
}

#[test]
fn triangle_strip_is_converted() {
    // Four vertices of a unit square as a strip: two triangles, both facing +Z.
    let mut bin = f32_bytes(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0]);
    bin.extend([0u8; 4]);
    let mut doc = triangle_doc();
    doc["buffers"][0] = json!({ "byteLength": bin.len(), "uri": data_uri(&bin) });
    doc["bufferViews"][0]["byteLength"] = json!(48);
    doc["accessors"][0]["count"] = json!(4);
    let primitive = &mut doc["meshes"][0]["primitives"][0];
    primitive["mode"] = json!(5);
    primitive.as_object_mut().unwrap().remove("indices");
    let scene = load(&doc).unwrap();
    let mesh = &scene.meshes[0];
    assert_eq!(mesh.triangle_count(), 2);
    for t in mesh.indices.chunks(3) {
        let [a, b, c] = [t[0], t[1], t[2]].map(|i| mesh.positions[i as usize]);
        assert!((b - a).cross(c - a).z > 0.0);
    }
}

#[test]
fn missing_texture_falls_back_to_the_factor() {
    let mut doc = triangle_doc();
    doc["images"] = json!([{ "uri": "does-not-exist.png" }]);
    doc["textures"] = json!([{ "source": 0 }]);
    doc["materials"] = json!([{
        "name": "textured",
        "pbrMetallicRoughness": { "baseColorFactor": [0.5, 0.25, 1, 1], "baseColorTexture": { "index": 0 } }
    }]);
    doc["meshes"][0]["primitives"][0]["material"] = json!(0);

    // From memory, and from a file whose directory lacks the image.
    let dir = std::env::temp_dir().join(format!("penumbra-scene-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("textured.gltf");
    std::fs::write(&path, doc.to_string()).unwrap();
    let from_file = Scene::load(&path);
    std::fs::remove_dir_all(&dir).ok();
    for scene in [load(&doc).unwrap(), from_file.unwrap()] {
        let material = &scene.materials[0];
        assert!(material.base_color_texture.is_none());
        assert_eq!(material.base_color, Vec4::new(0.5, 0.25, 1.0, 1.0));
        assert!(scene.meshes[0].uvs.is_none());
        assert!(
            scene
                .warnings
                .iter()
                .any(|w| w.contains("does-not-exist.png")),
            "{:?}",
            scene.warnings
        );
    }
}

fn with_lights(lights: Value, nodes: Value) -> Value {
    let mut doc = triangle_doc();
    doc["extensionsUsed"] = json!(["KHR_lights_punctual"]);
    doc["extensions"] = json!({ "KHR_lights_punctual": { "lights": lights } });
    let mut all = vec![json!({ "name": "tri", "mesh": 0 })];
    all.extend(nodes.as_array().unwrap().iter().cloned());
    doc["scenes"][0]["nodes"] = json!((0..all.len()).collect::<Vec<_>>());
    doc["nodes"] = Value::Array(all);
    doc
}

#[test]
fn punctual_lights_and_their_extras() {
    let down = [
        -std::f32::consts::FRAC_1_SQRT_2,
        0.0,
        0.0,
        std::f32::consts::FRAC_1_SQRT_2,
    ];
    let doc = with_lights(
        json!([
            { "name": "sun", "type": "directional", "intensity": 3, "extras": { "angular_radius": 0.00465 } },
            { "name": "lamp", "type": "spot", "color": [1, 0.5, 0.25], "intensity": 50, "range": 20,
              "spot": { "innerConeAngle": 0.3, "outerConeAngle": 0.6 }, "extras": { "source_radius": 0.1 } },
            { "name": "bulb", "type": "point", "intensity": 10 }
        ]),
        json!([
            { "rotation": down, "extensions": { "KHR_lights_punctual": { "light": 0 } } },
            { "translation": [1, 5, 2], "rotation": down, "scale": [3, 3, 3],
              "extensions": { "KHR_lights_punctual": { "light": 1 } } },
            { "translation": [0, 2, 0], "extensions": { "KHR_lights_punctual": { "light": 2 } } }
        ]),
    );
    let scene = load(&doc).unwrap();
    assert_eq!(scene.lights.len(), 3);
    let sun = &scene.lights[0];
    match sun.kind {
        LightKind::Directional { direction } => assert!((direction - Vec3::NEG_Y).length() < 1e-5),
        ref other => panic!("{other:?}"),
    }
    assert!((sun.source_radius - 0.00465).abs() < 1e-7);
    assert_eq!(sun.intensity, 3.0);
    let lamp = &scene.lights[1];
    match lamp.kind {
        LightKind::Spot {
            position,
            direction,
            range,
            inner_cone,
            outer_cone,
        } => {
            assert!((position - Vec3::new(1.0, 5.0, 2.0)).length() < 1e-6);
            assert!((direction - Vec3::NEG_Y).length() < 1e-5, "{direction}");
            assert_eq!(range, Some(20.0));
            assert_eq!((inner_cone, outer_cone), (0.3, 0.6));
        }
        ref other => panic!("{other:?}"),
    }
    assert_eq!(lamp.color, Vec3::new(1.0, 0.5, 0.25));
    assert!((lamp.source_radius - 0.1).abs() < 1e-7);
    let bulb = &scene.lights[2];
    assert_eq!(
        bulb.kind,
        LightKind::Point {
            position: Vec3::new(0.0, 2.0, 0.0),
            range: None
        }
    );
    assert_eq!(bulb.source_radius, 0.0);
    assert_eq!(bulb.color, Vec3::ONE);
}

#[test]
fn bad_lights_are_rejected() {
    let node = json!([{ "extensions": { "KHR_lights_punctual": { "light": 0 } } }]);
    for light in [
        json!({ "name": "cone", "type": "spot", "spot": { "innerConeAngle": 0.7, "outerConeAngle": 0.6 } }),
        json!({ "name": "radius", "type": "point", "extras": { "source_radius": -1 } }),
        json!({ "name": "radius", "type": "point", "extras": { "source_radius": "big" } }),
        json!({ "name": "range", "type": "point", "range": 0 }),
        json!({ "name": "dim", "type": "point", "intensity": -2 }),
    ] {
        let error = load_err(&with_lights(json!([light]), node.clone()));
        assert!(matches!(error, SceneError::Light { .. }), "{error}");
        assert!(error.to_string().contains("light 0"), "{error}");
    }
}

#[test]
fn camera_matrices() {
    let mut doc = triangle_doc();
    doc["cameras"] = json!([{ "name": "cam", "type": "perspective",
        "perspective": { "yfov": 1.0, "znear": 0.5, "zfar": 50 } }]);
    // At (0, 0, 10), scaled (ignored), looking down -Z at the triangle.
    doc["nodes"]
        .as_array_mut()
        .unwrap()
        .push(json!({ "translation": [0, 0, 10], "scale": [2, 2, 2], "camera": 0 }));
    doc["scenes"][0]["nodes"] = json!([0, 1]);
    let scene = load(&doc).unwrap();
    let camera = &scene.cameras[0];
    assert_eq!(camera.name, "cam");
    assert!((camera.forward() - Vec3::NEG_Z).length() < 1e-6);
    let view = camera.view_matrix();
    assert!(view.transform_point3(Vec3::new(0.0, 0.0, 10.0)).length() < 1e-5);
    let proj = camera.projection_matrix(2.0);
    let clip = |p: Vec3| {
        let c = proj * view * p.extend(1.0);
        c.truncate() / c.w
    };
    // Near plane at depth 0, far plane at depth 1, +Y up in the world is -Y in NDC.
    assert!(clip(Vec3::new(0.0, 0.0, 9.5)).z.abs() < 1e-5);
    assert!((clip(Vec3::new(0.0, 0.0, -40.0)).z - 1.0).abs() < 1e-5);
    assert!(clip(Vec3::new(0.0, 1.0, 0.0)).y < 0.0);
    assert!(clip(Vec3::new(1.0, 0.0, 0.0)).x > 0.0);
}

#[test]
fn bad_cameras_are_rejected() {
    for perspective in [
        json!({ "yfov": 0, "znear": 0.1 }),
        json!({ "yfov": 1, "znear": 0 }),
        json!({ "yfov": 1, "znear": 1, "zfar": 0.5 }),
    ] {
        let mut doc = triangle_doc();
        doc["cameras"] = json!([{ "type": "perspective", "perspective": perspective }]);
        doc["nodes"][0]["camera"] = json!(0);
        let error = load_err(&doc);
        assert!(matches!(error, SceneError::Camera { .. }), "{error}");
    }
}

#[test]
fn triangle_fan_is_converted() {
    // A unit square, counter-clockwise, as a fan around its first corner.
    let mut bin = f32_bytes(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0, 0.0]);
    bin.extend([0u8; 4]);
    let mut doc = triangle_doc();
    doc["buffers"][0] = json!({ "byteLength": bin.len(), "uri": data_uri(&bin) });
    doc["bufferViews"][0]["byteLength"] = json!(48);
    doc["accessors"][0]["count"] = json!(4);
    let primitive = &mut doc["meshes"][0]["primitives"][0];
    primitive["mode"] = json!(6);
    primitive.as_object_mut().unwrap().remove("indices");
    let mesh = &load(&doc).unwrap().meshes[0];
    assert_eq!(mesh.triangle_count(), 2);
    for t in mesh.indices.chunks(3) {
        let [a, b, c] = [t[0], t[1], t[2]].map(|i| mesh.positions[i as usize]);
        assert!((b - a).cross(c - a).z > 0.0);
    }
}

#[test]
fn quantized_positions_load() {
    // KHR_mesh_quantization: positions as unsigned shorts, scaled by the node.
    // 3 vertices of 4 shorts each: VEC3 padded to 8 bytes by the stride.
    let mut bin: Vec<u8> = [0u16, 0, 0, 0, 100, 0, 0, 0, 0, 100, 0, 0]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    bin.extend([0u8, 0, 1, 0, 2, 0, 0, 0]);
    let mut doc = triangle_doc();
    doc["extensionsUsed"] = json!(["KHR_mesh_quantization"]);
    doc["extensionsRequired"] = json!(["KHR_mesh_quantization"]);
    doc["buffers"][0] = json!({ "byteLength": bin.len(), "uri": data_uri(&bin) });
    doc["bufferViews"][0] =
        json!({ "buffer": 0, "byteOffset": 0, "byteLength": 24, "byteStride": 8 });
    doc["bufferViews"][1]["byteOffset"] = json!(24);
    doc["accessors"][0]["componentType"] = json!(5123);
    doc["accessors"][0]["max"] = json!([100, 100, 0]);
    doc["nodes"][0]["scale"] = json!([0.01, 0.01, 0.01]);
    let scene = load(&doc).unwrap();
    assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
    let mesh = &scene.meshes[0];
    assert!((mesh.bounds.max - Vec3::new(1.0, 1.0, 0.0)).length() < 1e-6);
}

/// Truncated and randomly corrupted files must give errors or scenes, never panics.
#[test]
fn corrupted_inputs_never_panic() {
    let glb = penumbra_passes::scene::builtin_scene_bytes("demo").unwrap();
    let gltf = triangle_doc().to_string().into_bytes();
    for source in [glb, gltf.as_slice()] {
        let step = (source.len() / 400).max(1);
        for len in (0..source.len()).step_by(step) {
            let _ = Scene::load_from_slice(&source[..len], "truncated");
        }
        // A fixed-seed LCG picks bytes to overwrite.
        let mut state = 0x1234_5678u32;
        let mut next = || {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            state
        };
        for _ in 0..3000 {
            let mut bytes = source.to_vec();
            for _ in 0..1 + next() % 4 {
                let at = next() as usize % bytes.len();
                bytes[at] = (next() >> 24) as u8;
            }
            let _ = Scene::load_from_slice(&bytes, "corrupted");
        }
    }
}

// ---------------------------------------------------------------------------
// Inputs the fuzzer found (fuzz/, scripts/fuzz.sh)
// ---------------------------------------------------------------------------

/// The shared models' side files (buffers, images) in one flat folder, as
/// scripts/fuzz.sh hands them to the fuzzer, so that a crasher which reads
/// one of them reproduces here.
fn fuzz_side_files() -> PathBuf {
    fn copy_from(dir: &Path, into: &Path) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
            if path.is_dir() {
                copy_from(&path, into);
            } else if !matches!(ext, "gltf" | "glb" | "md") {
                std::fs::copy(&path, into.join(path.file_name().unwrap())).unwrap();
            }
        }
    }
    let into = Path::new(env!("CARGO_TARGET_TMPDIR")).join("fuzz-side-files");
    std::fs::create_dir_all(&into).unwrap();
    copy_from(&shared_scenes(), &into);
    into
}

/// Every input kept in `tests/fuzz-regressions/` gives a scene or an error that
/// starts with the input's name; none may panic.
#[test]
fn fuzz_regressions_give_scenes_or_clear_errors() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz-regressions");
    let base = fuzz_side_files();
    let mut inputs: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_none_or(|e| e != "md"))
        .collect();
    inputs.sort();
    assert!(!inputs.is_empty(), "no inputs in {}", dir.display());
    let mut failures = Vec::new();
    for path in &inputs {
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let bytes = std::fs::read(path).unwrap();
        let loaded =
            std::panic::catch_unwind(|| Scene::load_from_slice_with_base(&bytes, &name, &base));
        match loaded {
            Ok(Ok(_)) => println!("{name}: loads"),
            Ok(Err(e)) => {
                let message = e.to_string();
                println!("{message}");
                if !message.starts_with(&format!("{name}: ")) {
                    failures.push(format!(
                        "{name}: the error does not name the input: {message}"
                    ));
                }
            }
            Err(panic) => {
                let what = panic
                    .downcast_ref::<String>()
                    .map(String::as_str)
                    .or_else(|| panic.downcast_ref::<&str>().copied())
                    .unwrap_or("(no message)");
                failures.push(format!("{name}: panicked: {what}"));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// `triangle_doc` with a COLOR_0 accessor of `kind`: normalized unsigned
/// bytes in VEC4, or floats in VEC3.
fn coloured_triangle(vec4_bytes: bool) -> Value {
    let mut doc = triangle_doc();
    let mut bin = f32_bytes(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
    bin.extend([0u8, 0, 1, 0, 2, 0, 0, 0]);
    let (colour, accessor) = if vec4_bytes {
        (
            vec![255u8, 0, 0, 255, 0, 255, 0, 128, 0, 0, 255, 0],
            json!({ "bufferView": 2, "componentType": 5121, "normalized": true,
                    "count": 3, "type": "VEC4" }),
        )
    } else {
        (
            f32_bytes(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]),
            json!({ "bufferView": 2, "componentType": 5126, "count": 3, "type": "VEC3" }),
        )
    };
    doc["bufferViews"]
        .as_array_mut()
        .unwrap()
        .push(json!({ "buffer": 0, "byteOffset": 44, "byteLength": colour.len() }));
    bin.extend(&colour);
    doc["accessors"].as_array_mut().unwrap().push(accessor);
    doc["meshes"][0]["primitives"][0]["attributes"]["COLOR_0"] = json!(2);
    doc["buffers"][0] = json!({ "byteLength": bin.len(), "uri": data_uri(&bin) });
    doc
}

#[test]
fn vertex_colours_are_read_in_both_forms() {
    // Flat normals give each triangle its own vertices, in index order.
    let bytes = load(&coloured_triangle(true)).unwrap();
    let colors = bytes.meshes[0].colors.as_ref().unwrap();
    assert_eq!(colors[0], Vec4::new(1.0, 0.0, 0.0, 1.0));
    assert!((colors[1] - Vec4::new(0.0, 1.0, 0.0, 128.0 / 255.0)).length() < 1e-6);
    assert_eq!(colors[2], Vec4::new(0.0, 0.0, 1.0, 0.0));
    let floats = load(&coloured_triangle(false)).unwrap();
    let colors = floats.meshes[0].colors.as_ref().unwrap();
    assert_eq!(colors[2], Vec4::new(0.0, 0.0, 1.0, 1.0));
    assert!(load(&triangle_doc()).unwrap().meshes[0].colors.is_none());
}

/// `triangle_doc` with the given materials; the triangle uses material 0.
fn triangle_with_materials(materials: Value) -> Value {
    let mut doc = triangle_doc();
    doc["materials"] = materials;
    doc["meshes"][0]["primitives"][0]["material"] = json!(0);
    doc
}

#[test]
fn alpha_modes_and_cutoffs_are_read() {
    let scene = load(&triangle_with_materials(json!([
        { "name": "solid" },
        { "name": "mask default", "alphaMode": "MASK" },
        { "name": "mask 0.3", "alphaMode": "MASK", "alphaCutoff": 0.3 },
        { "name": "opaque with cutoff", "alphaMode": "OPAQUE", "alphaCutoff": 0.7 },
        { "name": "two-sided leaf", "alphaMode": "MASK", "alphaCutoff": 0.25, "doubleSided": true }
    ])))
    .unwrap();
    let modes: Vec<(AlphaMode, bool)> = scene
        .materials
        .iter()
        .map(|m| (m.alpha, m.double_sided))
        .collect();
    assert_eq!(
        modes,
        [
            (AlphaMode::Opaque, false),
            (AlphaMode::Mask { cutoff: 0.5 }, false),
            (AlphaMode::Mask { cutoff: 0.3 }, false),
            (AlphaMode::Opaque, false),
            (AlphaMode::Mask { cutoff: 0.25 }, true),
        ]
    );
    assert_eq!(AlphaMode::Mask { cutoff: 0.3 }.cutoff(), Some(0.3));
    assert_eq!(AlphaMode::Opaque.cutoff(), None);
    assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
    // The glTF default material (no `material` on the primitive) is opaque and single-sided.
    let default = load(&triangle_doc()).unwrap();
    assert_eq!(default.materials[0].name, "default");
    assert_eq!(default.materials[0].alpha, AlphaMode::Opaque);
    assert!(!default.materials[0].double_sided);
}

#[test]
fn blend_is_masked_at_one_half_with_one_warning_per_material() {
    let scene = load(&triangle_with_materials(json!([
        { "name": "glass", "alphaMode": "BLEND", "alphaCutoff": 0.9 },
        { "name": "smoke", "alphaMode": "BLEND", "doubleSided": true },
        { "name": "solid" }
    ])))
    .unwrap();
    assert_eq!(scene.materials[0].alpha, AlphaMode::Mask { cutoff: 0.5 });
    assert_eq!(scene.materials[1].alpha, AlphaMode::Mask { cutoff: 0.5 });
    assert!(scene.materials[1].double_sided);
    assert_eq!(scene.materials[2].alpha, AlphaMode::Opaque);
    assert_eq!(scene.warnings.len(), 2, "{:?}", scene.warnings);
    for (warning, name) in scene.warnings.iter().zip(["\"glass\"", "\"smoke\""]) {
        assert!(warning.contains("generated.gltf"), "{warning}");
        assert!(warning.contains(name), "{warning}");
        assert!(warning.contains("BLEND"), "{warning}");
    }
}

#[test]
fn bad_cutoffs_are_replaced_with_a_warning() {
    // 1e39 does not fit in f32 and parses as infinity.
    let doc = triangle_with_materials(json!([
        { "name": "negative", "alphaMode": "MASK", "alphaCutoff": -0.25 },
        { "name": "huge", "alphaMode": "MASK", "alphaCutoff": 1e39 },
        { "name": "above one", "alphaMode": "MASK", "alphaCutoff": 1.5 }
    ]));
    let scene = load(&doc).unwrap();
    assert_eq!(scene.materials[0].alpha, AlphaMode::Mask { cutoff: 0.0 });
    assert_eq!(scene.materials[1].alpha, AlphaMode::Mask { cutoff: 0.5 });
    // Legal: the whole surface is cut out.
    assert_eq!(scene.materials[2].alpha, AlphaMode::Mask { cutoff: 1.5 });
    assert_eq!(scene.warnings.len(), 2, "{:?}", scene.warnings);
    assert!(scene.warnings[0].contains("\"negative\"") && scene.warnings[0].contains("-0.25"));
    assert!(scene.warnings[1].contains("\"huge\""));
    // An unknown mode is a validation error naming the element.
    let error = load_err(&triangle_with_materials(
        json!([{ "name": "odd", "alphaMode": "CUTOUT" }]),
    ));
    assert!(error.to_string().contains("materials[0]"), "{error}");
}

#[test]
fn texture_alpha_is_kept() {
    // A 2x1 RGBA image: an opaque red texel and a transparent green one.
    let mut png = Vec::new();
    let pixels = image::RgbaImage::from_raw(2, 1, vec![255, 0, 0, 255, 0, 255, 0, 0]).unwrap();
    pixels
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .unwrap();
    let mut doc = triangle_with_materials(json!([{
        "name": "leaf",
        "alphaMode": "MASK",
        "doubleSided": true,
        "pbrMetallicRoughness": { "baseColorTexture": { "index": 0 } }
    }]));
    doc["images"] = json!([{ "uri": format!("data:image/png;base64,{}", base64(&png)) }]);
    doc["textures"] = json!([{ "source": 0 }]);
    let scene = load(&doc).unwrap();
    let texture = scene.materials[0].base_color_texture.as_ref().unwrap();
    assert_eq!((texture.width, texture.height), (2, 1));
    assert_eq!(texture.rgba8, [255, 0, 0, 255, 0, 255, 0, 0]);
}
