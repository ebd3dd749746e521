//! The viewer under a virtual X server (Xvfb) with lavapipe and validation:
//! it opens a window, presents frames through the swapchain, handles a
//! resize (`--resize-to`) and no-vsync presentation, and writes its last
//! frame; the screenshot must show the scene. An X screenshot of the
//! window taken with `xwd` while it runs must show it too. A recipe the
//! viewer saves (camera moved away from the scene's) renders offscreen,
//! with `penumbra render --recipe`, to the viewer's frame within the
//! portable comparison's default tolerance.
//!
//! `Xvfb` and `xwd` come with `scripts/ensure-deps.sh` (packages `xvfb` and
//! `x11-apps`). Where one is missing the test, or its X screenshot part,
//! is skipped with a notice, and fails under CI (`penumbra_testenv`).

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use penumbra_testenv::{find_program, skip_or_fail};

/// A private X server, killed on drop.
struct Xvfb {
    child: Child,
    display: String,
}

impl Xvfb {
    /// Starts `Xvfb` on a free display (it picks one and reports it through
    /// `-displayfd`), black root window, no TCP.
    fn start(binary: &Path) -> Xvfb {
        let mut child = Command::new(binary)
            .args([
                "-displayfd",
                "1",
                "-screen",
                "0",
                "800x600x24",
                "-nolisten",
                "tcp",
                "-br",
            ])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("starting Xvfb");
        let stdout = child.stdout.take().expect("Xvfb stdout");
        let mut line = String::new();
        BufReader::new(stdout)
            .read_line(&mut line)
            .expect("reading Xvfb's display number");
        let number = line.trim();
        assert!(
            !number.is_empty() && number.chars().all(|c| c.is_ascii_digit()),
            "Xvfb did not report a display: {line:?}"
        );
        Xvfb {
            child,
            display: format!(":{number}"),
        }
    }
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn temp_path(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("penumbra-viewer-{}-{name}", std::process::id()))
}

/// Decoded RGBA8 pixels of a PNG.
fn load_png(path: &Path) -> (u32, u32, Vec<u8>) {
    let image = image::open(path)
        .unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
        .to_rgba8();
    (image.width(), image.height(), image.into_raw())
}

/// Whether an RGBA8 image shows a scene: many colours and real contrast.
fn shows_scene(rgba: &[u8]) -> Result<(), String> {
    let mut colors: Vec<[u8; 3]> = rgba.chunks_exact(4).map(|p| [p[0], p[1], p[2]]).collect();
    let luma: Vec<u32> = colors
        .iter()
        .map(|c| (u32::from(c[0]) * 3 + u32::from(c[1]) * 6 + u32::from(c[2])) / 10)
        .collect();
    let (min, max) = (luma.iter().min().copied(), luma.iter().max().copied());
    colors.sort_unstable();
    colors.dedup();
    match (min, max) {
        (Some(lo), Some(hi)) if colors.len() > 50 && hi - lo > 60 => Ok(()),
        _ => Err(format!(
            "{} distinct colours, luminance {min:?}..{max:?}",
            colors.len()
        )),
    }
}

fn run_viewer(display: &str, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_penumbra"))
        .args(["--validation", "view", "demo"])
        .args(args)
        .env("DISPLAY", display)
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .expect("running penumbra view")
}

#[test]
fn viewer_presents_resizes_and_writes_a_screenshot() {
    let Some(xvfb) = find_program("Xvfb") else {
        skip_or_fail(
            "Xvfb is not installed (package xvfb, from scripts/ensure-deps.sh): no viewer test",
        );
        return;
    };
    let server = Xvfb::start(&xvfb);

    // Vsync, a resize half-way, a screenshot of the last (resized) frame.
    let shot = temp_path("resized.png");
    let out = run_viewer(
        &server.display,
        &[
            "--size",
            "320x180",
            "--frames",
            "6",
            "--resize-to",
            "256x192",
            "--screenshot",
            shot.to_str().unwrap(),
        ],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "penumbra view failed:\n{stderr}");
    assert!(
        !stderr.contains("validation:"),
        "validation messages:\n{stderr}"
    );
    let (w, h, rgba) = load_png(&shot);
    assert_eq!(
        (w, h),
        (256, 192),
        "the last frame has the resized window's size"
    );
    if let Err(e) = shows_scene(&rgba) {
        panic!("the screenshot does not show the scene: {e}");
    }
    let _ = std::fs::remove_file(&shot);

    // Without vsync (IMMEDIATE or MAILBOX where the surface has them).
    let shot = temp_path("novsync.png");
    let out = run_viewer(
        &server.display,
        &[
            "--size",
            "200x120",
            "--no-vsync",
            "--frames",
            "3",
            "--screenshot",
            shot.to_str().unwrap(),
        ],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "penumbra view --no-vsync failed:\n{stderr}"
    );
    assert!(
        !stderr.contains("validation:"),
        "validation messages:\n{stderr}"
    );
    let (_, _, rgba) = load_png(&shot);
    shows_scene(&rgba).expect("the no-vsync screenshot shows the scene");
    let _ = std::fs::remove_file(&shot);

    x_screenshot(&server.display);
}

/// With `xwd`: while the viewer runs, grab the X root window and check the
/// window's pixels (what the swapchain presented) show the scene.
fn x_screenshot(display: &str) {
    let Some(xwd) = find_program("xwd") else {
        skip_or_fail(
            "xwd is not installed (package x11-apps, from scripts/ensure-deps.sh): no X screenshot",
        );
        return;
    };
    let mut viewer = Command::new(env!("CARGO_BIN_EXE_penumbra"))
        .args(["view", "demo", "--size", "240x160", "--frames", "100000"])
        .env("DISPLAY", display)
        .env_remove("WAYLAND_DISPLAY")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("starting the viewer");
    let dump = temp_path("root.xwd");
    let start = Instant::now();
    let mut last_error = String::from("no X screenshot taken");
    let mut found = false;
    while start.elapsed() < Duration::from_secs(90) {
        std::thread::sleep(Duration::from_millis(500));
        if let Ok(Some(status)) = viewer.try_wait() {
            last_error = format!("the viewer exited early: {status}");
            break;
        }
        let ok = Command::new(&xwd)
            .args(["-root", "-silent", "-out"])
            .arg(&dump)
            .env("DISPLAY", display)
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            continue;
        }
        let Ok(bytes) = std::fs::read(&dump) else {
            continue;
        };
        match window_pixels(&bytes) {
            Ok((w, h, rgba)) => match shows_scene(&rgba) {
                Ok(()) => {
                    assert_eq!((w, h), (240, 160), "the window's presented area");
                    found = true;
                    break;
                }
                Err(e) => last_error = format!("window {w}x{h}: {e}"),
            },
            Err(e) => last_error = e,
        }
    }
    let _ = viewer.kill();
    let _ = viewer.wait();
    let _ = std::fs::remove_file(&dump);
    assert!(
        found,
        "the X screenshot never showed the scene: {last_error}"
    );
}

/// The non-black bounding box of an XWD dump (24-bit TrueColor, 32 bits per
/// pixel) as RGBA8: the viewer's window on the black root.
fn window_pixels(xwd: &[u8]) -> Result<(u32, u32, Vec<u8>), String> {
    let word = |i: usize| -> Result<u32, String> {
        xwd.get(4 * i..4 * i + 4)
            .map(|b| u32::from_be_bytes([b[0], b[1], b[2], b[3]]))
            .ok_or_else(|| "truncated XWD header".to_string())
    };
    let header_size = word(0)? as usize;
    let (version, format, width, height) = (word(1)?, word(2)?, word(4)?, word(5)?);
    let byte_order = word(7)?;
    let bits_per_pixel = word(11)?;
    let bytes_per_line = word(12)? as usize;
    let ncolors = word(19)? as usize;
    if version != 7 || format != 2 || bits_per_pixel != 32 {
        return Err(format!(
            "unsupported XWD: version {version}, format {format}, {bits_per_pixel} bpp"
        ));
    }
    let (red_mask, green_mask, blue_mask) = (word(14)?, word(15)?, word(16)?);
    let data = header_size + ncolors * 12;
    let pixel = |x: u32, y: u32| -> Option<[u8; 3]> {
        let i = data + y as usize * bytes_per_line + x as usize * 4;
        let b = xwd.get(i..i + 4)?;
        let v = if byte_order == 0 {
            u32::from_le_bytes([b[0], b[1], b[2], b[3]])
        } else {
            u32::from_be_bytes([b[0], b[1], b[2], b[3]])
        };
        let channel = |mask: u32| ((v & mask) >> mask.trailing_zeros()) as u8;
        Some([channel(red_mask), channel(green_mask), channel(blue_mask)])
    };
    let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0, 0);
    for y in 0..height {
        for x in 0..width {
            if pixel(x, y).ok_or("truncated XWD data")? != [0, 0, 0] {
                x0 = x0.min(x);
                y0 = y0.min(y);
                x1 = x1.max(x);
                y1 = y1.max(y);
            }
        }
    }
    if x0 > x1 {
        return Err("the X screen is black (no window content yet)".into());
    }
    let (w, h) = (x1 - x0 + 1, y1 - y0 + 1);
    let mut rgba = Vec::with_capacity((w * h * 4) as usize);
    for y in y0..=y1 {
        for x in x0..=x1 {
            let [r, g, b] = pixel(x, y).unwrap_or_default();
            rgba.extend_from_slice(&[r, g, b, 255]);
        }
    }
    Ok((w, h, rgba))
}

/// Renders `recipe` offscreen with `penumbra render --recipe` into `out`.
fn render_recipe(recipe: &Path, out: &Path) -> (u32, u32, Vec<u8>) {
    let result = Command::new(env!("CARGO_BIN_EXE_penumbra"))
        .args(["--validation", "render", "--recipe"])
        .arg(recipe)
        .arg("--out")
        .arg(out)
        .output()
        .expect("running penumbra render --recipe");
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(
        result.status.success() && !stderr.contains("validation:"),
        "penumbra render --recipe {} failed:\n{stderr}",
        recipe.display()
    );
    load_png(out)
}

#[test]
fn a_recipe_saved_by_the_viewer_reproduces_its_frame() {
    let Some(xvfb) = find_program("Xvfb") else {
        skip_or_fail(
            "Xvfb is not installed (package xvfb, from scripts/ensure-deps.sh): no viewer recipe test",
        );
        return;
    };
    let server = Xvfb::start(&xvfb);
    let dir = temp_path("recipe");
    std::fs::create_dir_all(&dir).unwrap();
    let recipe = dir.join("orbited.json");
    // The camera orbited away from the scene's, AO on: the recipe must
    // carry the pose and the settings, not only the scene.
    let out = run_viewer(
        &server.display,
        &[
            "--size",
            "160x120",
            "--frames",
            "3",
            "--orbit",
            "35",
            "--ao",
            "hemisphere",
            "--save-recipe-at-exit",
            recipe.to_str().unwrap(),
        ],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "penumbra view failed:\n{stderr}");
    assert!(
        !stderr.contains("validation:"),
        "validation messages:\n{stderr}"
    );
    let text = std::fs::read_to_string(&recipe).expect("the viewer wrote the recipe");
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert!(json["camera"]["pose"].is_object(), "{text}");
    assert_eq!(json["settings"]["ao"]["method"], "hemisphere", "{text}");
    // Named as `penumbra regress` names the view's golden.
    let (w, h, frame) = load_png(&recipe.with_extension("lit.png"));
    assert_eq!((w, h), (160, 120));
    shows_scene(&frame).expect("the viewer's frame shows the scene");

    let tolerance = penumbra_compare::Tolerance::default();
    let (rw, rh, replay) = render_recipe(&recipe, &dir.join("replay.png"));
    assert_eq!((rw, rh), (w, h), "the recipe's size");
    let comparison = penumbra_compare::compare(&frame, &replay, w, h, &tolerance).unwrap();
    if let Some(why) = comparison.failure(&tolerance) {
        panic!(
            "the recipe does not reproduce the viewer's frame: {why} ({})",
            comparison.summary()
        );
    }

    // The pose matters: the scene's own camera gives another image, so a
    // recipe that lost the viewer's camera would fail above.
    let mut unmoved = json.clone();
    unmoved["camera"] = serde_json::json!({ "index": 0 });
    let unmoved_path = dir.join("unmoved.json");
    std::fs::write(
        &unmoved_path,
        serde_json::to_string_pretty(&unmoved).unwrap(),
    )
    .unwrap();
    let (_, _, other) = render_recipe(&unmoved_path, &dir.join("unmoved.png"));
    let comparison = penumbra_compare::compare(&frame, &other, w, h, &tolerance).unwrap();
    assert!(
        !comparison.passes(&tolerance),
        "the orbited frame passes as the scene camera's: {}",
        comparison.summary()
    );
    let _ = std::fs::remove_dir_all(&dir);
}
