//! A first run says what it is doing, and cheap mistakes fail cheaply.
//!
//! - On a cold cache (a fresh `PENUMBRA_CACHE_DIR`) a render that is not on
//!   a terminal prints one line naming the cache folder; on the warm cache
//!   it prints none, and `--quiet` prints nothing at all.
//! - `penumbra info` reports the folder and how many shaders and pipelines
//!   it holds; `PENUMBRA_NO_CACHE` / `--no-cache` bypass it.
//! - An `--out` whose folder does not exist, or `--frames 0`, fails before
//!   the device is created: the runs name a device that does not exist, so
//!   any GPU work would fail with the device's error instead, and the
//!   `creating the Vulkan device` log line never appears.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn penumbra(cache: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_penumbra"));
    // Output captured by the test is not a terminal: the one-line mode.
    c.env("PENUMBRA_CACHE_DIR", cache)
        .env_remove("PENUMBRA_NO_CACHE")
        .env("RUST_LOG", "warn,penumbra=info");
    c
}

fn temp(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("penumbra-first-run-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// A small render into `dir`, with the cache in `dir/cache`.
fn render(dir: &Path, extra: &[&str]) -> Output {
    let out = penumbra(&dir.join("cache"))
        .args(["--validation"])
        .args(extra)
        .args([
            "render",
            "demo",
            "--size",
            "64x48",
            "--shadows",
            "hw2x2",
            "--stats",
        ])
        .arg("--out")
        .arg(dir.join("out.png"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    out
}

fn notices(text: &str) -> Vec<&str> {
    text.lines()
        .filter(|l| l.contains("compiling shaders"))
        .collect()
}

#[test]
fn a_cold_cache_gets_one_line_and_a_warm_one_none() {
    let dir = temp("cold-warm");
    let cache = dir.join("cache");
    let cold = render(&dir, &[]);
    let text = stderr(&cold);
    let lines = notices(&text);
    assert_eq!(lines.len(), 1, "one notice on a cold cache:\n{text}");
    assert!(
        lines[0].contains("first run") && lines[0].contains(&cache.display().to_string()),
        "the notice says it is a first run and where the cache is: {}",
        lines[0]
    );
    assert!(
        !text.contains('\r') && !text.contains('\u{1b}'),
        "no terminal drawing in a log:\n{text:?}"
    );
    let stats: serde_json::Value = serde_json::from_slice(&cold.stdout).unwrap();
    let pipelines = stats["pipelines"].as_u64().unwrap();

    let warm = stderr(&render(&dir, &[]));
    assert!(
        notices(&warm).is_empty(),
        "no notice on a warm cache:\n{warm}"
    );
    assert!(warm.contains("penumbra: wrote"), "{warm}");

    // `info` counts what the cold run left there.
    let info = penumbra(&cache).arg("info").output().unwrap();
    let report = String::from_utf8_lossy(&info.stdout);
    assert!(info.status.success(), "{}", stderr(&info));
    assert!(
        report.contains(&format!("cache: {}", cache.display())),
        "{report}"
    );
    let spirv = std::fs::read_dir(cache.join("spirv")).unwrap().count();
    assert!(spirv > 0);
    assert!(
        report.contains(&format!("shaders: {spirv} SPIR-V modules")),
        "{report}"
    );
    assert!(
        report.contains(&format!("pipelines: {pipelines} (pipelines-")),
        "info counts the {pipelines} pipelines of the render:\n{report}"
    );
    // --no-cache sets the documented variable, which the report names.
    let bypassed = penumbra(&cache)
        .args(["--no-cache", "info"])
        .output()
        .unwrap();
    assert!(
        String::from_utf8_lossy(&bypassed.stdout)
            .contains("(bypassed: --no-cache or PENUMBRA_NO_CACHE)"),
        "{}",
        String::from_utf8_lossy(&bypassed.stdout)
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn quiet_says_nothing_and_no_cache_leaves_the_folder_empty() {
    let dir = temp("quiet");
    let quiet = stderr(&render(&dir, &["--quiet"]));
    assert!(
        !quiet.lines().any(|l| l.starts_with("penumbra:")),
        "--quiet on a cold cache:\n{quiet}"
    );
    assert!(
        dir.join("cache/spirv").is_dir(),
        "the quiet run still caches"
    );

    // The variable bypasses the caches: every run compiles and says so,
    // and nothing is written. (Mesa's cache stays on here: `--no-cache`
    // also turns it off, which makes a run far too slow for a test.)
    let other = temp("no-cache");
    for _ in 0..2 {
        let out = penumbra(&other.join("cache"))
            .env("PENUMBRA_NO_CACHE", "1")
            .args(["render", "demo", "--size", "64x48", "--shadows", "hw2x2"])
            .arg("--out")
            .arg(other.join("out.png"))
            .output()
            .unwrap();
        let text = stderr(&out);
        assert!(out.status.success(), "{text}");
        let lines = notices(&text);
        assert!(
            lines.len() == 1 && lines[0].contains("caches off"),
            "{text}"
        );
    }
    assert!(!other.join("cache").exists(), "nothing cached");
    let _ = std::fs::remove_dir_all(dir);
    let _ = std::fs::remove_dir_all(other);
}

/// Runs `args` with a device that does not exist: a run that fails with
/// `expect` (and not with the device's error) did no GPU work.
fn fails_before_the_gpu(cache: &Path, args: &[&str], expect: &[&str]) {
    let out = penumbra(cache)
        .args(["--device", "no-such-device"])
        .args(args)
        .output()
        .unwrap();
    let text = stderr(&out);
    assert!(!out.status.success(), "{args:?} succeeded:\n{text}");
    for e in expect {
        assert!(text.contains(e), "{args:?}: expected `{e}` in\n{text}");
    }
    assert!(
        !text.contains("creating the Vulkan device") && !text.contains("no-such-device"),
        "{args:?} reached the device:\n{text}"
    );
}

#[test]
fn cheap_mistakes_fail_before_any_gpu_work() {
    let dir = temp("cheap");
    let cache = dir.join("cache");
    let missing = dir.join("no/such/folder");
    let out_in_missing = missing.join("a.png").display().to_string();
    let good_out = dir.join("a.png").display().to_string();

    // The control: a good --out with the same device reaches the device
    // (logged, then refused), so the check below would see GPU work.
    let control = penumbra(&cache)
        .args([
            "--device",
            "no-such-device",
            "render",
            "demo",
            "--out",
            &good_out,
        ])
        .output()
        .unwrap();
    let text = stderr(&control);
    assert!(
        !control.status.success()
            && text.contains("creating the Vulkan device")
            && text.contains("no-such-device"),
        "{text}"
    );

    fails_before_the_gpu(
        &cache,
        &["render", "demo", "--out", &out_in_missing],
        &["--out", "does not exist", &missing.display().to_string()],
    );
    fails_before_the_gpu(
        &cache,
        &[
            "render",
            "demo",
            "--out",
            &dir.join("a.jpg").display().to_string(),
        ],
        &["--out", ".png"],
    );
    fails_before_the_gpu(
        &cache,
        &[
            "render",
            "demo",
            "--out",
            &good_out,
            "--ao-out",
            &out_in_missing,
        ],
        &["--ao-out", "does not exist"],
    );
    fails_before_the_gpu(
        &cache,
        &[
            "render",
            "demo",
            "--out",
            &good_out,
            "--trace",
            &out_in_missing,
        ],
        &["--trace", "does not exist"],
    );
    fails_before_the_gpu(
        &cache,
        &["render", "demo", "--frames", "0", "--out", &good_out],
        &["--frames", "0"],
    );
    // The viewer checks before it opens a window (no display needed).
    fails_before_the_gpu(
        &cache,
        &["view", "demo", "--screenshot", &out_in_missing],
        &["--screenshot", "does not exist"],
    );
    fails_before_the_gpu(
        &cache,
        &["view", "demo", "--frames", "0"],
        &["--frames", "0"],
    );
    assert!(!dir.join("a.png").exists() && !missing.exists());
    let _ = std::fs::remove_dir_all(dir);
}
