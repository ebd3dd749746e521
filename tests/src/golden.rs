//! Golden-image comparison that tolerates rounding and catches local losses.
//!
//! Another CPU, driver or LLVM version renders the same frame a code value or
//! two apart in places (measured: at most 1/255 per channel between two
//! machines). FLIP's power curve turns such a shift over a large flat area
//! into a large mean error, while a mean alone bounds a small local loss only
//! loosely. So a comparison runs in two steps:
//!
//! 1. **Rounding is ignored:** every pixel whose channels all lie within
//!    [`Tolerance::rounding`] code values of the golden is taken as equal to
//!    the golden before FLIP sees it. A global ±1 or ±2 shift vanishes.
//! 2. **What remains is judged by FLIP twice:** by its mean over the image,
//!    and by how many pixels exceed a visible error level (a lost contact
//!    shadow or a missing 16×16 object is a few hundred such pixels, while a
//!    shadow test that flips on another machine's rounding is a handful of
//!    isolated ones).

use std::path::{Path, PathBuf};

/// Set to `1` to (re)write goldens from the current output instead of comparing.
pub const BLESS_ENV: &str = "PENUMBRA_BLESS";

/// Where goldens live: `tests/goldens/`.
pub fn golden_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("goldens")
}

/// Where failing comparisons write their actual and difference images.
pub fn failure_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/golden-failures")
}

/// What a comparison forgives and what it does not.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerance {
    /// A pixel whose every channel is within this many code values of the
    /// golden counts as equal to it (rounding on another machine).
    pub rounding: u8,
    /// The largest mean FLIP error allowed once rounding is ignored.
    pub mean_flip: f32,
    /// The FLIP error from which a pixel counts as visibly wrong.
    pub visible_flip: f32,
    /// How many pixels may change visibly: isolated pixels whose shadow
    /// test or coverage flips with rounding (a 16×16 loss is 256).
    pub visible_pixels: usize,
}

impl Default for Tolerance {
    /// Two code values of rounding (measured between machines: one); a mean
    /// FLIP of 0.001 (a pcss16x16 mask against pcss32x32 is 0.0022); a
    /// visibly changed pixel is FLIP 0.1 or more (three code values
    /// everywhere reach it in dark areas), and at most 24 of them.
    fn default() -> Self {
        Tolerance {
            rounding: 2,
            mean_flip: 0.001,
            visible_flip: 0.1,
            visible_pixels: 24,
        }
    }
}

/// The figures of one comparison.
#[derive(Clone, Debug)]
pub struct Comparison {
    /// Width of the compared images.
    pub width: u32,
    /// Height of the compared images.
    pub height: u32,
    /// Largest per-channel difference anywhere (alpha ignored), in code values.
    pub max_difference: u8,
    /// Pixels with a channel beyond the rounding tolerance.
    pub beyond_rounding: usize,
    /// Mean FLIP error after rounding is ignored.
    pub mean_flip: f32,
    /// Pixels beyond rounding whose FLIP error reaches the visible level.
    pub visible_pixels: usize,
    /// Largest FLIP error of any pixel after rounding is ignored.
    pub max_flip: f32,
    /// The FLIP error map after rounding is ignored, one value per pixel.
    pub flip_map: Vec<f32>,
}

impl Comparison {
    /// Why the comparison fails `tolerance`, or `None` when it passes.
    pub fn failure(&self, tolerance: &Tolerance) -> Option<String> {
        let mut reasons = Vec::new();
        if self.mean_flip > tolerance.mean_flip {
            reasons.push(format!(
                "mean FLIP {:.5} > {}",
                self.mean_flip, tolerance.mean_flip
            ));
        }
        if self.visible_pixels > tolerance.visible_pixels {
            reasons.push(format!(
                "{} pixels at FLIP >= {} (at most {} allowed)",
                self.visible_pixels, tolerance.visible_flip, tolerance.visible_pixels
            ));
        }
        (!reasons.is_empty()).then(|| reasons.join(", "))
    }

    /// Whether the comparison passes `tolerance`.
    pub fn passes(&self, tolerance: &Tolerance) -> bool {
        self.failure(tolerance).is_none()
    }

    /// One line of figures for logs and failure messages.
    pub fn summary(&self) -> String {
        format!(
            "max channel difference {}, {} pixels beyond rounding, mean FLIP {:.5}, {} visibly changed pixels, max FLIP {:.3}",
            self.max_difference,
            self.beyond_rounding,
            self.mean_flip,
            self.visible_pixels,
            self.max_flip
        )
    }

    /// The FLIP map as a colour-mapped RGB8 image (magma: black is no error).
    pub fn difference_image(&self) -> Vec<u8> {
        let lut = nv_flip::magma_lut();
        nv_flip::FlipImageFloat::with_data(self.width, self.height, &self.flip_map)
            .apply_color_lut(&lut)
            .to_vec()
    }
}

fn rgb(rgba: &[u8]) -> Vec<u8> {
    rgba.chunks_exact(4)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect()
}

/// FLIP error map between two RGB8 images of one size.
fn flip_map(reference_rgb: &[u8], test_rgb: &[u8], width: u32, height: u32) -> Vec<f32> {
    let reference = nv_flip::FlipImageRgb8::with_data(width, height, reference_rgb);
    let test = nv_flip::FlipImageRgb8::with_data(width, height, test_rgb);
    nv_flip::flip(reference, test, nv_flip::DEFAULT_PIXELS_PER_DEGREE).to_vec()
}

/// Compares two RGBA8 images of one size (alpha ignored) under `tolerance`'s
/// rounding; [`Comparison::failure`] then judges the figures.
pub fn compare(
    golden: &[u8],
    test: &[u8],
    width: u32,
    height: u32,
    tolerance: &Tolerance,
) -> Comparison {
    let pixels = (width * height) as usize;
    assert_eq!(
        golden.len(),
        pixels * 4,
        "golden is not {width}x{height} RGBA8"
    );
    assert_eq!(
        test.len(),
        pixels * 4,
        "image is not {width}x{height} RGBA8"
    );
    let golden = rgb(golden);
    let mut forgiven = rgb(test);
    let mut max_difference = 0u8;
    let mut changed = vec![false; pixels];
    for ((g, t), changed) in golden
        .chunks_exact(3)
        .zip(forgiven.chunks_exact_mut(3))
        .zip(&mut changed)
    {
        let difference = g.iter().zip(t.iter()).map(|(a, b)| a.abs_diff(*b)).max();
        let difference = difference.unwrap_or(0);
        max_difference = max_difference.max(difference);
        if difference <= tolerance.rounding {
            t.copy_from_slice(g);
        } else {
            *changed = true;
        }
    }
    let beyond_rounding = changed.iter().filter(|&&c| c).count();
    let flip_map = if beyond_rounding == 0 {
        vec![0.0; pixels]
    } else {
        flip_map(&golden, &forgiven, width, height)
    };
    let mean_flip = flip_map.iter().sum::<f32>() / pixels as f32;
    // FLIP's spatial filter spreads one changed pixel's error over its
    // neighbours; only pixels that changed themselves are counted.
    let visible_pixels = flip_map
        .iter()
        .zip(&changed)
        .filter(|&(&e, &c)| c && e >= tolerance.visible_flip)
        .count();
    let max_flip = flip_map.iter().copied().fold(0.0, f32::max);
    Comparison {
        width,
        height,
        max_difference,
        beyond_rounding,
        mean_flip,
        visible_pixels,
        max_flip,
        flip_map,
    }
}

/// Mean FLIP error between two RGBA8 images of one size (alpha ignored),
/// with no rounding forgiven: for comparisons of two renders on one machine.
/// Also returns the error map as a colour-mapped RGB8 image.
pub fn flip_error(reference: &[u8], test: &[u8], width: u32, height: u32) -> (f32, Vec<u8>) {
    let tolerance = Tolerance {
        rounding: 0,
        ..Tolerance::default()
    };
    let comparison = compare(reference, test, width, height, &tolerance);
    (comparison.mean_flip, comparison.difference_image())
}

/// Reads the golden `name` (an RGBA8 PNG in [`golden_dir`]).
pub fn load(name: &str) -> Result<image::RgbaImage, String> {
    let path = golden_path(name);
    image::open(&path).map(|img| img.to_rgba8()).map_err(|e| {
        format!(
            "golden {} unreadable ({e}); run with {BLESS_ENV}=1 to create it",
            path.display()
        )
    })
}

fn golden_path(name: &str) -> PathBuf {
    golden_dir().join(format!("{name}.png"))
}

fn write_png(path: &Path, data: &[u8], width: u32, height: u32, kind: image::ExtendedColorType) {
    if let Err(e) = image::save_buffer(path, data, width, height, kind) {
        panic!("cannot write {}: {e}", path.display());
    }
}

/// Compares `rgba` with `tests/goldens/{name}.png` under `tolerance`.
/// Returns why it fails, after writing `{name}-actual.png` and
/// `{name}-difference.png` into [`failure_dir`]; with `PENUMBRA_BLESS=1`
/// rewrites the golden instead.
pub fn check_with(
    name: &str,
    rgba: &[u8],
    width: u32,
    height: u32,
    tolerance: &Tolerance,
) -> Result<Comparison, String> {
    let path = golden_path(name);
    if std::env::var(BLESS_ENV).is_ok_and(|v| v == "1") {
        if let Err(e) = std::fs::create_dir_all(golden_dir()) {
            panic!("cannot create {}: {e}", golden_dir().display());
        }
        write_png(&path, rgba, width, height, image::ExtendedColorType::Rgba8);
        eprintln!("blessed {}", path.display());
        return Ok(compare(rgba, rgba, width, height, tolerance));
    }
    let golden = load(name)?;
    if (golden.width(), golden.height()) != (width, height) {
        return Err(format!(
            "golden {} is {}x{}, the image {width}x{height}",
            path.display(),
            golden.width(),
            golden.height()
        ));
    }
    let comparison = compare(golden.as_raw(), rgba, width, height, tolerance);
    eprintln!("{name}: {}", comparison.summary());
    let Some(reason) = comparison.failure(tolerance) else {
        return Ok(comparison);
    };
    let dir = failure_dir();
    if let Err(e) = std::fs::create_dir_all(&dir) {
        panic!("cannot create {}: {e}", dir.display());
    }
    let actual = dir.join(format!("{name}-actual.png"));
    let difference = dir.join(format!("{name}-difference.png"));
    write_png(
        &actual,
        rgba,
        width,
        height,
        image::ExtendedColorType::Rgba8,
    );
    let map = comparison.difference_image();
    write_png(
        &difference,
        &map,
        width,
        height,
        image::ExtendedColorType::Rgb8,
    );
    Err(format!(
        "{name}: {reason} ({}); actual: {}, difference: {}, golden: {}",
        comparison.summary(),
        actual.display(),
        difference.display(),
        path.display()
    ))
}

/// Compares `rgba` with its golden under the default [`Tolerance`] and
/// panics with the figures and the written images when it fails.
pub fn check(name: &str, rgba: &[u8], width: u32, height: u32) {
    if let Err(e) = check_with(name, rgba, width, height, &Tolerance::default()) {
        panic!("{e}");
    }
}

/// Checks several goldens and reports every failure at the end, so one
/// failing golden does not hide the others.
#[derive(Default)]
pub struct Checks {
    failures: Vec<String>,
}

impl Checks {
    /// An empty set of checks.
    pub fn new() -> Checks {
        Checks::default()
    }

    /// Compares `rgba` with its golden under the default [`Tolerance`] and
    /// keeps the failure, if any, for [`Checks::finish`].
    pub fn check(&mut self, name: &str, rgba: &[u8], width: u32, height: u32) {
        if let Err(e) = check_with(name, rgba, width, height, &Tolerance::default()) {
            eprintln!("{e}");
            self.failures.push(e);
        }
    }

    /// Panics listing every failed golden, if any failed.
    pub fn finish(self) {
        assert!(
            self.failures.is_empty(),
            "{} golden(s) failed:\n{}",
            self.failures.len(),
            self.failures.join("\n")
        );
    }
}
