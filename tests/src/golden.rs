//! Golden images of the test suite: where they live, blessing, and checks
//! through the portable comparison of `penumbra-compare`.
//!
//! The comparison forgives two code values of rounding per channel and
//! judges what remains by FLIP's mean and by the count of visibly changed
//! pixels (see `penumbra-compare`).

use std::path::{Path, PathBuf};

pub use penumbra_compare::{Comparison, Tolerance};

/// [`penumbra_compare::compare`] for images the test made itself: a size
/// mismatch is a bug in the test, so it panics.
pub fn compare(
    reference: &[u8],
    test: &[u8],
    width: u32,
    height: u32,
    tolerance: &Tolerance,
) -> Comparison {
    penumbra_compare::compare(reference, test, width, height, tolerance)
        .unwrap_or_else(|e| panic!("{e}"))
}

/// [`penumbra_compare::flip_error`] for two renders on one machine (no
/// rounding forgiven): the mean FLIP and the colour-mapped error map.
pub fn flip_error(reference: &[u8], test: &[u8], width: u32, height: u32) -> (f32, Vec<u8>) {
    penumbra_compare::flip_error(reference, test, width, height).unwrap_or_else(|e| panic!("{e}"))
}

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
