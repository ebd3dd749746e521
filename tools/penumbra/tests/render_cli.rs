//! The main job from the command line: `penumbra render` writes a PNG,
//! per-pass timings as JSON (`--stats`) and a Chrome trace (`--trace`),
//! with validation on; bad input gets a clear error naming what is wrong.

use std::process::Command;

/// Fails the test with the program's stderr unless it succeeded.
fn assert_succeeded(out: &std::process::Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn penumbra() -> Command {
    Command::new(env!("CARGO_BIN_EXE_penumbra"))
}

#[test]
fn render_writes_png_stats_and_trace() {
    let dir = std::env::temp_dir().join(format!("penumbra-render-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (png, trace) = (dir.join("bench.png"), dir.join("trace.json"));
    let out = penumbra()
        .args([
            "--validation",
            "render",
            "bench",
            "--size",
            "96x64",
            "--frames",
            "3",
            "--shadows",
            "hw2x2",
            "--stats",
        ])
        .arg("--out")
        .arg(&png)
        .arg("--trace")
        .arg(&trace)
        .output()
        .unwrap();
    assert_succeeded(&out);
    let image = image::open(&png).unwrap();
    assert_eq!((image.width(), image.height()), (96, 64));
    let stats: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let passes = stats["profile"]["passes"].as_array().unwrap();
    assert!(
        passes
            .iter()
            .any(|p| p["name"] == "shadow.resolve" && p["gpu_ms_median"].is_number()),
        "{stats}"
    );
    let trace: serde_json::Value = serde_json::from_slice(&std::fs::read(&trace).unwrap()).unwrap();
    let events = trace["traceEvents"].as_array().unwrap();
    assert!(events.iter().any(|e| e["cat"] == "gpu") && events.iter().any(|e| e["cat"] == "cpu"));
    let _ = std::fs::remove_dir_all(dir);
}

/// The main job's defaults show what the renderer is for: soft shadows
/// and ambient occlusion, not a bare lit image. The stats name the PCSS
/// resolve variant, and the shadows behave as only PCSS does here: their
/// penumbrae widen with the light's size (every other filter ignores it).
#[test]
fn the_default_render_has_soft_shadows_and_occlusion() {
    let dir = std::env::temp_dir().join(format!("penumbra-default-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let png = dir.join("default.png");
    let out = penumbra()
        .args([
            "--validation",
            "render",
            "demo",
            "--size",
            "64x48",
            "--stats",
        ])
        .arg("--out")
        .arg(&png)
        .output()
        .unwrap();
    assert_succeeded(&out);
    let stats: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let names: Vec<&str> = stats["profile"]["passes"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|p| p["name"].as_str())
        .collect();
    for pass in ["shadow.resolve", "ao.ssao"] {
        assert!(names.contains(&pass), "no {pass} in {names:?}");
    }
    let resolve = &stats["shadow_resolve"];
    let filter = resolve["filter"].as_str().unwrap_or_default();
    let variant = resolve["variant"].as_str().unwrap_or_default();
    assert!(filter.starts_with("pcss"), "default filter: {resolve}");
    // FILTER_MODE 5 is the PCSS branch of shadow_resolve.glsl.
    assert!(
        variant.contains("FILTER_MODE=5") && resolve["built"] == true,
        "default resolve variant: {resolve}"
    );

    // Visibility of the sun, as the default filter resolves it, for the
    // scene's sun and for one 60 times wider (16 degrees).
    let penumbra_pixels = |scale: &str| {
        let mask = dir.join(format!("visibility-{scale}.png"));
        let out = penumbra()
            .args([
                "--validation",
                "render",
                "demo",
                "--size",
                "128x96",
                "--view",
                "visibility",
                "--light-radius-scale",
                scale,
            ])
            .arg("--out")
            .arg(&mask)
            .output()
            .unwrap();
        assert_succeeded(&out);
        let grey = image::open(&mask).unwrap().to_luma8();
        // Neither lit nor in umbra, with a margin for rounding.
        grey.pixels().filter(|p| (8..248).contains(&p.0[0])).count()
    };
    let (sun, wide) = (penumbra_pixels("1"), penumbra_pixels("60"));
    // Measured: 693 and 1568 pixels; a filter that ignores the light's
    // size gives the same count twice.
    assert!(
        wide as f64 >= 1.5 * sun as f64,
        "penumbra pixels {sun} with the sun, {wide} with a 60x wider sun: \
         the default filter does not follow the light's size"
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn bad_input_names_the_problem() {
    let cases: [(&[&str], &str); 9] = [
        (&["render", "no-such-scene"], "no-such-scene"),
        (
            &[
                "render",
                "demo",
                "--contact-shadows",
                "--contact-steps",
                "0",
            ],
            "shadows.contact.steps",
        ),
        (
            &["render", "demo", "--contact-shadows", "--contact-length=-1"],
            "shadows.contact.length",
        ),
        (
            &["render", "demo", "--shadows", "vsm", "--moment-blur", "4"],
            "shadows.moments.blur",
        ),
        (
            &["render", "demo", "--shadows", "msm", "--moment-bits", "8"],
            "moments of 8 bits",
        ),
        (
            &["render", "demo", "--sky", "no-such-sky.hdr"],
            "no-such-sky.hdr",
        ),
        (&["render", "demo", "--size", "0x10"], "0x10"),
        (&["render", "demo", "--camera", "7"], "--camera 7"),
        (
            &["render", "demo", "--cascades", "12", "--shadows", "hard"],
            "cascades",
        ),
    ];
    for (args, needle) in cases {
        let out = penumbra()
            .args(args)
            .arg("--out")
            .arg(std::env::temp_dir().join("penumbra-never.png"))
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(
            stderr.contains(needle),
            "{args:?}: expected `{needle}` in: {stderr}"
        );
    }
}
