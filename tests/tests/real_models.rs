//! Public glTF sample models (`../shared/scenes/valid`, beside the checkout)
//! render without errors or validation messages. Skipped with a notice when
//! the folder is absent.

use penumbra_passes::scene::{Camera, Scene};
use penumbra_passes::{RenderSettings, Renderer};
use penumbra_tests::{assert_no_validation_messages, validated_gpu};
use std::path::{Path, PathBuf};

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
    let settings = RenderSettings {
        width: 128,
        height: 128,
        ..RenderSettings::default()
    };
    for file in files {
        let scene = Scene::load(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        let camera = scene
            .cameras
            .first()
            .cloned()
            .unwrap_or_else(|| Camera::framing(&scene.bounds()));
        let mut renderer =
            Renderer::new(&gpu, &scene).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        let capture = renderer
            .capture(&camera, &settings)
            .unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        // Something other than the background must be visible.
        let background = &capture.rgba[..4].to_vec();
        let covered = capture
            .rgba
            .chunks_exact(4)
            .filter(|p| p != background)
            .count();
        assert!(covered > 0, "{}: nothing visible", file.display());
        assert_no_validation_messages(&gpu);
    }
}
