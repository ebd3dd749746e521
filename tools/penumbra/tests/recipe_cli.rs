//! Recipes on the command line: `penumbra render ... --save-recipe FILE`
//! writes the recipe of a command line, and `penumbra render --recipe FILE`
//! reproduces that command line's image byte for byte (one machine, one
//! driver: the render is deterministic). Several views go to one file each;
//! a broken recipe fails naming the file and the field; options a recipe
//! decides are refused beside it.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn penumbra() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_penumbra"));
    c.arg("--validation");
    c
}

/// Fails the test with the program's stderr unless it succeeded cleanly.
fn assert_succeeded(out: &Output, what: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{what} failed:\n{stderr}");
    assert!(!stderr.contains("validation:"), "{what}:\n{stderr}");
}

fn temp_dir(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("penumbra-recipe-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Width, height and RGBA8 pixels of a PNG.
fn pixels(path: &Path) -> (u32, u32, Vec<u8>) {
    let image = image::open(path)
        .unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
        .to_rgba8();
    (image.width(), image.height(), image.into_raw())
}

/// The demo scene as a file (not a built-in name), so the recipe has to
/// find it from another folder.
fn demo_file() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/demo.glb")
}

/// Settings away from the defaults, so a recipe that dropped one would show.
const SETTINGS: &[&str] = &[
    "--size",
    "96x64",
    "--frames",
    "2",
    "--shadows",
    "poisson",
    "--taps",
    "8",
    "--filter-radius",
    "2.5",
    "--bias",
    "slope",
    "--cascades",
    "2",
    "--fit",
    "tight",
    "--atlas-size",
    "2048",
    "--ao",
    "horizon",
    "--ao-samples",
    "8",
    "--ao-radius",
    "0.8",
    "--exposure",
    "0.7",
];

#[test]
fn a_saved_recipe_reproduces_the_command_line_exactly() {
    let dir = temp_dir("reproduce");
    let (png, recipe) = (dir.join("cmd.png"), dir.join("recipes/demo.json"));
    std::fs::create_dir_all(recipe.parent().unwrap()).unwrap();
    let out = penumbra()
        .arg("render")
        .arg(demo_file())
        .args(SETTINGS)
        .arg("--out")
        .arg(&png)
        .arg("--save-recipe")
        .arg(&recipe)
        .output()
        .unwrap();
    assert_succeeded(&out, "render --save-recipe");
    let text = std::fs::read_to_string(&recipe).unwrap();
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(json["version"], 1, "{text}");
    assert_eq!(json["frames"], 2, "{text}");
    assert_eq!(json["views"], serde_json::json!(["lit"]), "{text}");
    assert_eq!(json["settings"]["shadows"]["atlas_size"], 2048, "{text}");
    // The scene is found relative to the recipe, not the working folder.
    let scene = json["scene"].as_str().unwrap();
    assert!(Path::new(scene).is_relative(), "{text}");

    // From another working folder.
    let replay = dir.join("replay.png");
    let out = penumbra()
        .current_dir(std::env::temp_dir())
        .args(["render", "--recipe"])
        .arg(&recipe)
        .arg("--out")
        .arg(&replay)
        .output()
        .unwrap();
    assert_succeeded(&out, "render --recipe");
    let (a, b) = (pixels(&png), pixels(&replay));
    assert_eq!((b.0, b.1), (96, 64));
    assert!(a == b, "the recipe's image differs from the command line's");

    // Several views: one file each, named after the view; the lit one is
    // the same image again.
    let mut multi: serde_json::Value = json.clone();
    multi["views"] = serde_json::json!(["lit", "ao"]);
    let multi_path = dir.join("recipes/multi.json");
    std::fs::write(&multi_path, serde_json::to_string_pretty(&multi).unwrap()).unwrap();
    let out = penumbra()
        .args(["render", "--recipe"])
        .arg(&multi_path)
        .arg("--out")
        .arg(dir.join("multi.png"))
        .output()
        .unwrap();
    assert_succeeded(&out, "render --recipe (two views)");
    assert!(pixels(&dir.join("multi-lit.png")) == a, "view lit");
    assert!(!dir.join("multi.png").exists());

    // The AO view equals `--view ao` of the same command line.
    let ao_png = dir.join("ao.png");
    let out = penumbra()
        .arg("render")
        .arg(demo_file())
        .args(SETTINGS)
        .args(["--view", "ao", "--out"])
        .arg(&ao_png)
        .output()
        .unwrap();
    assert_succeeded(&out, "render --view ao");
    let ao = pixels(&ao_png);
    assert!(ao != a, "the AO view is not the lit image");
    assert!(pixels(&dir.join("multi-ao.png")) == ao, "view ao");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_debug_view_is_saved_as_the_recipes_view() {
    let dir = temp_dir("view");
    let (png, recipe) = (dir.join("mask.png"), dir.join("mask.json"));
    let out = penumbra()
        .args([
            "render",
            "bench",
            "--size",
            "80x48",
            "--shadows",
            "hw2x2",
            "--ao",
            "off",
            "--view",
            "visibility",
            "--view-light",
            "0",
            "--out",
        ])
        .arg(&png)
        .arg("--save-recipe")
        .arg(&recipe)
        .output()
        .unwrap();
    assert_succeeded(&out, "render --view visibility --save-recipe");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&recipe).unwrap()).unwrap();
    assert_eq!(json["scene"], "bench");
    assert_eq!(json["views"], serde_json::json!(["visibility0"]));
    assert_eq!(json["settings"]["debug_view"], serde_json::Value::Null);
    let replay = dir.join("replay.png");
    let out = penumbra()
        .args(["render", "--recipe"])
        .arg(&recipe)
        .arg("--out")
        .arg(&replay)
        .output()
        .unwrap();
    assert_succeeded(&out, "render --recipe");
    assert!(pixels(&png) == pixels(&replay), "the mask differs");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn broken_recipes_and_extra_options_are_refused_by_name() {
    let dir = temp_dir("broken");
    let good = dir.join("good.json");
    let out = penumbra()
        .args([
            "render",
            "bench",
            "--size",
            "32x32",
            "--shadows",
            "off",
            "--ao",
            "off",
        ])
        .arg("--out")
        .arg(dir.join("good.png"))
        .arg("--save-recipe")
        .arg(&good)
        .output()
        .unwrap();
    assert_succeeded(&out, "render --save-recipe");
    let text = std::fs::read_to_string(&good).unwrap();

    let fails = |name: &str, text: &str, expected: &[&str]| {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        let out = penumbra()
            .args(["render", "--recipe"])
            .arg(&path)
            .arg("--out")
            .arg(dir.join("never.png"))
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{name} rendered:\n{stderr}");
        let file = path.display().to_string();
        assert!(
            stderr.contains(&file),
            "{name}: the error does not name the file:\n{stderr}"
        );
        for e in expected {
            assert!(stderr.contains(e), "{name}: no `{e}` in:\n{stderr}");
        }
        assert!(!dir.join("never.png").exists());
    };
    // A misspelt field deep in the settings.
    fails(
        "typo.json",
        &text.replacen("\"radius\"", "\"radious\"", 1),
        &["`settings.ao.radious`", "unknown field"],
    );
    // A value of the wrong type.
    fails(
        "type.json",
        &text.replacen("\"width\": 32", "\"width\": \"wide\"", 1),
        &["`settings.width`", "invalid type"],
    );
    // A camera the scene does not have.
    fails(
        "camera.json",
        &text.replacen("\"index\": 0", "\"index\": 9", 1),
        &["`camera.index`", "camera 9 does not exist"],
    );
    // Another format version.
    fails(
        "version.json",
        &text.replacen("\"version\": 1", "\"version\": 2", 1),
        &["`version`", "version 2 is not supported"],
    );

    // Options the recipe decides are refused beside it.
    for extra in [&["--size", "64x64"][..], &["--shadows", "pcss"], &["demo"]] {
        let out = penumbra()
            .args(["render", "--recipe"])
            .arg(&good)
            .args(extra)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{extra:?} was accepted");
        assert!(
            stderr.contains("cannot be used with"),
            "{extra:?}:\n{stderr}"
        );
    }
    let _ = std::fs::remove_dir_all(dir);
}
