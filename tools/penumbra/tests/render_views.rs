//! `penumbra render --view ...`: debug views from the command line, with
//! validation; a view whose input is off fails with a message naming it.

use std::process::Command;

fn penumbra(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_penumbra"))
        .arg("--validation")
        .args(args)
        .output()
        .expect("running penumbra")
}

#[test]
fn render_writes_debug_views() {
    let dir = std::env::temp_dir().join(format!("penumbra-views-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut sizes = Vec::new();
    for view in ["cascades", "atlas", "visibility", "ao", "bent-normals"] {
        let out = dir.join(format!("{view}.png"));
        let o = penumbra(&[
            "render",
            "bench",
            "--size",
            "96x64",
            "--shadows",
            "hw2x2",
            "--ao",
            "horizon",
            "--view",
            view,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(
            o.status.success(),
            "--view {view}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let bytes = std::fs::read(&out).unwrap();
        sizes.push(bytes);
    }
    // Five different images.
    for i in 0..sizes.len() {
        for j in i + 1..sizes.len() {
            assert_ne!(sizes[i], sizes[j], "views {i} and {j} wrote the same PNG");
        }
    }
    let o = penumbra(&[
        "render",
        "bench",
        "--size",
        "64x64",
        "--ao",
        "off",
        "--view",
        "ao",
        "--out",
        dir.join("x.png").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("ambient visibility") && stderr.contains("--ao"),
        "{stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
