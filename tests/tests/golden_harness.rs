//! The golden harness judged in both directions: rounding of a couple of code
//! values passes every golden, while a lost small object, a lost contact
//! shadow or a neighbouring filter variant's image fails.

use penumbra_passes::scene::Scene;
use penumbra_passes::shadow::{ShadowFilter, ShadowSettings};
use penumbra_passes::{CaptureTarget, RenderSettings, Renderer};
use penumbra_tests::golden::{self, compare, Tolerance};
use penumbra_tests::{assert_no_validation_messages, validated_gpu};

/// Every golden in `tests/goldens/` with its name, as RGBA8.
fn all_goldens() -> Vec<(String, image::RgbaImage)> {
    let mut names: Vec<String> = std::fs::read_dir(golden::golden_dir())
        .expect("tests/goldens exists")
        .filter_map(|entry| {
            let name = entry.ok()?.file_name().into_string().ok()?;
            name.strip_suffix(".png").map(str::to_owned)
        })
        .collect();
    names.sort();
    assert!(names.len() >= 20, "only {} goldens found", names.len());
    names
        .into_iter()
        .map(|name| {
            let image = golden::load(&name).unwrap_or_else(|e| panic!("{e}"));
            (name, image)
        })
        .collect()
}

/// `image` with `f` applied to every colour channel (alpha kept).
fn map_channels(image: &[u8], mut f: impl FnMut(usize, u8) -> u8) -> Vec<u8> {
    image
        .iter()
        .enumerate()
        .map(|(i, &c)| if i % 4 == 3 { c } else { f(i / 4, c) })
        .collect()
}

fn shift(c: u8, by: i32) -> u8 {
    (c as i32 + by).clamp(0, 255) as u8
}

/// A small deterministic hash for per-pixel noise.
fn hash(i: usize) -> u32 {
    let mut x = i as u32 ^ 0x9e37_79b9;
    x = (x ^ (x >> 16)).wrapping_mul(0x7feb_352d);
    x = (x ^ (x >> 15)).wrapping_mul(0x846c_a68b);
    x ^ (x >> 16)
}

/// A perturbation: every channel's offset from its pixel's index.
type PixelOffset = fn(usize) -> i32;

/// What another machine's rounding looks like, and more: every channel up
/// or down by one or two code values, everywhere or pixel by pixel.
#[test]
fn rounding_passes_every_golden() {
    let tolerance = Tolerance::default();
    for (name, image) in all_goldens() {
        let (w, h) = image.dimensions();
        let perturbations: [(&str, PixelOffset); 6] = [
            ("+1", |_| 1),
            ("-1", |_| -1),
            ("+2", |_| 2),
            ("-2", |_| -2),
            ("checker ±1", |p| if p % 2 == 0 { 1 } else { -1 }),
            ("noise ±2", |p| (hash(p) % 5) as i32 - 2),
        ];
        for (label, offset) in perturbations {
            let test = map_channels(image.as_raw(), |p, c| shift(c, offset(p)));
            let comparison = compare(image.as_raw(), &test, w, h, &tolerance);
            assert!(
                comparison.passes(&tolerance),
                "{name} shifted {label} fails: {}",
                comparison.summary()
            );
        }
    }
}

/// Rounding forgiveness is no blanket: three code values everywhere is a
/// change of exposure, not rounding, and fails on goldens with wide flat areas.
#[test]
fn three_code_values_everywhere_is_a_change() {
    let tolerance = Tolerance::default();
    let failed = all_goldens()
        .into_iter()
        .filter(|(name, image)| {
            let (w, h) = image.dimensions();
            let test = map_channels(image.as_raw(), |_, c| shift(c, 3));
            let comparison = compare(image.as_raw(), &test, w, h, &tolerance);
            eprintln!("{name} +3: {}", comparison.summary());
            !comparison.passes(&tolerance)
        })
        .count();
    assert!(failed > 0, "a +3 shift passed every golden");
}

/// The 16×16 block with the most detail (largest total difference from the
/// mean of the ring of pixels around it) and that ring's mean colour.
fn most_detailed_block(image: &image::RgbaImage, size: u32) -> ((u32, u32), [u8; 3], u64) {
    let (w, h) = image.dimensions();
    let mut best = ((0, 0), [0; 3], 0);
    for y0 in (1..h - size - 1).step_by(4) {
        for x0 in (1..w - size - 1).step_by(4) {
            let mut ring = [0u64; 3];
            let mut count = 0;
            for y in y0 - 1..=y0 + size {
                for x in x0 - 1..=x0 + size {
                    let inside = (x0..x0 + size).contains(&x) && (y0..y0 + size).contains(&y);
                    if !inside {
                        let p = image.get_pixel(x, y);
                        for c in 0..3 {
                            ring[c] += p[c] as u64;
                        }
                        count += 1;
                    }
                }
            }
            let fill = ring.map(|s| (s / count) as u8);
            let mut detail = 0u64;
            for y in y0..y0 + size {
                for x in x0..x0 + size {
                    let p = image.get_pixel(x, y);
                    detail += (0..3).map(|c| p[c].abs_diff(fill[c]) as u64).sum::<u64>();
                }
            }
            if detail > best.2 {
                best = ((x0, y0), fill, detail);
            }
        }
    }
    best
}

/// Every golden with its most detailed `size`×`size` block painted over
/// with its surroundings' colour (an object or contact shadow gone), and
/// the comparison of each with its golden.
fn erased_patches(size: u32) -> Vec<(String, golden::Comparison)> {
    let tolerance = Tolerance::default();
    all_goldens()
        .into_iter()
        .map(|(name, image)| {
            let (w, h) = image.dimensions();
            let ((x0, y0), fill, _) = most_detailed_block(&image, size);
            let mut erased = image.clone();
            for y in y0..y0 + size {
                for x in x0..x0 + size {
                    erased.get_pixel_mut(x, y).0[..3].copy_from_slice(&fill);
                }
            }
            let comparison = compare(image.as_raw(), erased.as_raw(), w, h, &tolerance);
            (format!("{name} at ({x0}, {y0})"), comparison)
        })
        .collect()
}

/// A lost 16×16 patch fails every golden.
#[test]
fn an_erased_16x16_patch_fails_every_golden() {
    let tolerance = Tolerance::default();
    let results = erased_patches(16);
    for (name, comparison) in &results {
        assert!(
            !comparison.passes(&tolerance),
            "{name}: erasing a 16x16 block passed: {}",
            comparison.summary()
        );
    }
    if let Some((name, c)) = results.iter().min_by_key(|(_, c)| c.visible_pixels) {
        eprintln!("weakest 16x16 erasure caught: {name}: {}", c.summary());
    }
}

/// A lost 6×6 patch (36 pixels) is too small to move the mean FLIP past its
/// limit: the count of visibly changed pixels is what catches it.
#[test]
fn an_erased_6x6_patch_is_caught_by_the_changed_pixel_count() {
    let tolerance = Tolerance::default();
    let results = erased_patches(6);
    let mut by_count_alone = 0;
    for (name, comparison) in &results {
        let reason = comparison.failure(&tolerance);
        eprintln!("6x6 erasure of {name}: {}", comparison.summary());
        assert!(reason.is_some(), "{name}: erasing a 6x6 block passed");
        if comparison.mean_flip <= tolerance.mean_flip {
            by_count_alone += 1;
        }
    }
    assert!(
        by_count_alone >= results.len() / 2,
        "only {by_count_alone} of {} 6x6 erasures depend on the count",
        results.len()
    );
}

/// Pixels where two images differ by more than `level` code values.
fn pixels_differing_by(a: &[u8], b: &[u8], level: u8) -> usize {
    a.chunks_exact(4)
        .zip(b.chunks_exact(4))
        .filter(|(p, q)| (0..3).any(|c| p[c].abs_diff(q[c]) > level))
        .count()
}

/// Neighbouring filter variants' goldens compared with each other: the
/// harness fails them where they really differ (64 pixels or more apart by
/// over 8 code values, three times the rounding) and says that they are
/// alike where not.
#[test]
fn neighbouring_variants_are_told_apart() {
    let tolerance = Tolerance::default();
    let pairs = [
        ("mask-bench-poisson16", "mask-bench-poisson32"),
        ("mask-bench-poisson32", "mask-bench-poisson64"),
        ("mask-bench-poisson8", "mask-bench-poisson16"),
        ("mask-bench-grid3", "mask-bench-grid5"),
        ("mask-bench-grid5", "mask-bench-grid7"),
        ("mask-bench-hard", "mask-bench-hw2x2"),
        ("mask-bench-jittered16", "mask-bench-jittered64"),
        ("mask-bench-adaptive16", "mask-bench-adaptive32"),
        ("mask-bench-pcss16x16", "mask-bench-pcss16x16-adaptive-sg8"),
        (
            "mask-bench-pcss16x16-adaptive-sg8",
            "mask-bench-pcss16x16-adaptive-sg4",
        ),
        ("mask-bench-pcss16x16", "mask-bench-pcss32x32"),
        ("shadow-bench-hard", "shadow-bench-hw2x2"),
        ("ao-crevices-hemisphere", "ao-crevices-disc"),
        ("ao-crevices-horizon", "ao-crevices-horizon-half"),
    ];
    let mut told_apart = 0;
    for (a, b) in pairs {
        let ga = golden::load(a).unwrap_or_else(|e| panic!("{e}"));
        let gb = golden::load(b).unwrap_or_else(|e| panic!("{e}"));
        let (w, h) = ga.dimensions();
        let comparison = compare(ga.as_raw(), gb.as_raw(), w, h, &tolerance);
        let visibly_apart = pixels_differing_by(ga.as_raw(), gb.as_raw(), 8);
        if visibly_apart >= 64 {
            assert!(
                !comparison.passes(&tolerance),
                "{a} and {b} differ by over 8 code values at {visibly_apart} pixels, yet pass: {}",
                comparison.summary()
            );
            told_apart += 1;
            eprintln!("{a} vs {b}: told apart: {}", comparison.summary());
        } else {
            assert!(
                comparison.passes(&tolerance),
                "{a} and {b} differ visibly at only {visibly_apart} pixels, yet fail: {}",
                comparison.summary()
            );
            eprintln!(
                "{a} vs {b}: alike within the tolerance ({visibly_apart} pixels over 8 code values): {}",
                comparison.summary()
            );
        }
    }
    assert!(told_apart >= 8, "only {told_apart} pairs told apart");
}

/// A frame rendered without one of the scene's objects: that object and
/// its shadow are gone. Every removal that changes 256 pixels or more (a
/// 16×16 object) by over 8 code values fails the golden of the full scene,
/// both for the lit image and for the sun's visibility mask.
#[test]
fn a_removed_object_fails_its_golden() {
    let gpu = validated_gpu();
    let tolerance = Tolerance::default();
    let full = Scene::builtin("bench").expect("bench loads");
    let settings = |filter| RenderSettings {
        width: 256,
        height: 256,
        shadows: ShadowSettings::with_filter(filter),
        ..RenderSettings::default()
    };
    let lit_golden = golden::load("shadow-bench-hard").unwrap_or_else(|e| panic!("{e}"));
    let mut mask_settings = settings(ShadowFilter::Hard);
    mask_settings.shadows.light_radius_scale = 4.0;
    let mask_golden = golden::load("mask-bench-hard").unwrap_or_else(|e| panic!("{e}"));
    let mut caught = 0;
    let mut smallest_caught: Option<(String, usize)> = None;
    for removed in 0..full.meshes.len() {
        let mut scene = full.clone();
        let name = scene.meshes.remove(removed).name;
        let mut renderer = Renderer::new(&gpu, &scene).expect("renderer");
        let camera = &full.cameras[0];
        let lit = renderer
            .capture(camera, &settings(ShadowFilter::Hard))
            .expect("capture");
        let frame = renderer
            .capture_frame(camera, &mask_settings, &[CaptureTarget::ShadowMask])
            .expect("capture");
        let mask: Vec<u8> = frame.shadow_visibility.as_ref().expect("mask")[0]
            .iter()
            .flat_map(|v| {
                let g = (v * 255.0).round() as u8;
                [g, g, g, 255]
            })
            .collect();
        for (what, golden, image) in [
            ("lit image", &lit_golden, &lit.rgba),
            ("visibility mask", &mask_golden, &mask),
        ] {
            let changed = pixels_differing_by(golden.as_raw(), image, 8);
            let comparison = compare(golden.as_raw(), image, 256, 256, &tolerance);
            eprintln!(
                "without {name}, {what}: {changed} pixels changed: {}",
                comparison.summary()
            );
            if changed >= 256 {
                assert!(
                    !comparison.passes(&tolerance),
                    "without {name}, the {what} changed at {changed} pixels, yet passed: {}",
                    comparison.summary()
                );
                caught += 1;
            }
            if !comparison.passes(&tolerance)
                && smallest_caught.as_ref().is_none_or(|(_, c)| changed < *c)
            {
                smallest_caught = Some((format!("{name} ({what})"), changed));
            }
        }
    }
    assert!(caught >= 4, "only {caught} removals changed 256 pixels");
    if let Some((what, changed)) = smallest_caught {
        eprintln!("smallest loss caught: without {what}, {changed} pixels changed");
    }
    assert_no_validation_messages(&gpu);
}
