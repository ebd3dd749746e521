//! `penumbra bench` end to end, small: two shadow families of three
//! variants and one AO variant on `bench` at 64×64; every output exists and
//! parses, every variant has its floor, and every shadow variant is scored
//! against the scene's one truth (soft: its sun has a size) with the hard
//! reference's numbers beside it. Reruns with error budgets derived from
//! the first run's errors, each excluding some variants, check that the
//! budget's choice is the cheapest variant within it.
//!
//! `bench --images` (a second test): the exported 16-bit maps decode to
//! the values the bench scored, so the MAE recomputed from the PNGs is the
//! reported one within quantization; with point lights the truth is hard.

use std::path::Path;
use std::process::Command;

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
}

/// Two families of three shadow variants whose worst is over the derived
/// budget: in `shadows` the slowest (grid3), in `atlas` the cheapest
/// (res0.5, the smallest tiles), so a choice that ignored the budget or
/// the times would show.
const VARIANTS: &str = "hard,hw2x2,grid3,res0.5,res1,res2,hemisphere8";
const LABELS: [&str; 7] = [
    "hard",
    "hw2x2",
    "grid3",
    "res0.5",
    "res1",
    "res2",
    "hemisphere8",
];

/// Runs `penumbra bench` on `bench` at 64×64 into `out` with `--budget
/// budget`; returns its stdout and stderr. `cache` keeps the reference cache of this
/// test out of the user's, and lets the second run reuse the first's.
fn bench(out: &Path, cache: &Path, budget: &str) -> (String, String) {
    bench_variants(VARIANTS, out, cache, budget)
}

/// [`bench`] with other variants.
fn bench_variants(variants: &str, out: &Path, cache: &Path, budget: &str) -> (String, String) {
    bench_with(&["--scenes", "bench"], variants, out, cache, budget)
}

/// [`bench`] with other variants and `extra` arguments.
fn bench_with(
    extra: &[&str],
    variants: &str,
    out: &Path,
    cache: &Path,
    budget: &str,
) -> (String, String) {
    let output = Command::new(env!("CARGO_BIN_EXE_penumbra"))
        .arg("bench")
        .args(extra)
        .args([
            "--variants",
            variants,
            "--size",
            "64x64",
            "--frames",
            "2",
            "--reference-samples",
            "2",
            "--budget",
            budget,
            "--out",
        ])
        .arg(out)
        .env("PENUMBRA_CACHE_DIR", cache)
        .output()
        .expect("running penumbra");
    let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    assert!(
        output.status.success(),
        "penumbra bench failed\nstdout:\n{stdout}\nstderr:\n{stderr}"
    );
    (stdout, stderr)
}

#[test]
fn bench_writes_every_output() {
    let root =
        Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("bench-smoke-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let (out, cache) = (root.join("out"), root.join("cache"));
    let (stdout, stderr) = bench(&out, &cache, "1.0");
    // Without a font the charts are drawn without text and still pass below.
    if stderr.contains("no font found") {
        penumbra_testenv::skip_or_fail(
            "no chart font (package fonts-dejavu-core, from scripts/ensure-deps.sh): chart text not drawn",
        );
    }

    // CSV: a header and one numeric row per variant.
    let csv = read(&out.join("results.csv"));
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("a header").split(',').collect();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), LABELS.len(), "{csv}");
    let column = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("no column {name}"))
    };
    for row in &rows {
        assert_eq!(row.len(), header.len());
        assert_eq!(row[column("scene")], "bench");
        let (family, reference) = (row[column("family")], row[column("reference")]);
        // The sun of `bench` has a size: every shadow variant, hard filters
        // included, is scored against the soft truth.
        assert!(
            [("shadows", "soft"), ("atlas", "soft"), ("ao", "ambient")]
                .contains(&(family, reference)),
            "{family} against {reference}"
        );
        if family != "ao" {
            assert_eq!(
                row[column("mae")],
                row[column("soft_mae")],
                "{family} {}: the primary MAE is not the soft truth's",
                row[column("label")]
            );
            for name in ["hard_mae", "hard_rmse", "hard_misclassified"] {
                let cell = row[column(name)];
                assert!(cell.parse::<f64>().is_ok(), "{name} = `{cell}`");
            }
        }
        for name in [
            "gpu_ms",
            "floor_ms",
            "ratio",
            "mae",
            "rmse",
            "misclassified",
            "flip",
            "ssim",
        ] {
            let cell = row[column(name)];
            let value: f64 = cell
                .parse()
                .unwrap_or_else(|_| panic!("{name} = `{cell}` is not a number"));
            assert!(value.is_finite() && value >= 0.0, "{name} = {value}");
        }
        let mae: f64 = row[column("mae")].parse().unwrap();
        assert!(mae <= 1.0);
    }
    let labels: Vec<&str> = rows.iter().map(|r| r[column("label")]).collect();
    assert_eq!(labels, LABELS);
    // The two references differ, so the check above tells them apart.
    assert!(
        rows.iter()
            .any(|r| r[column("family")] != "ao" && r[column("hard_mae")] != r[column("mae")]),
        "the hard and soft references agree everywhere: {csv}"
    );

    // JSON: run info and results with per-pass medians.
    let json: serde_json::Value =
        serde_json::from_str(&read(&out.join("results.json"))).expect("valid JSON");
    for key in ["device", "driver", "api", "cpus", "command", "compile"] {
        assert!(!json["run"][key].is_null(), "run.{key} missing");
    }
    let results = json["results"].as_array().expect("results array");
    assert_eq!(results.len(), LABELS.len());
    for r in results {
        for key in [
            "family",
            "label",
            "gpu_ms",
            "floor_ms",
            "ratio",
            "mae",
            "rmse",
            "misclassified",
            "flip",
            "ssim",
            "pareto",
        ] {
            assert!(!r[key].is_null(), "results[].{key} missing in {r}");
        }
        let passes = r["passes"].as_object().expect("per-pass medians");
        // Each effect's own floor: tiles and resolve for shadows, ao.floor for AO.
        let floors: &[&str] = if r["family"] == "ao" {
            &["ao.floor", "ao.ssao"]
        } else {
            &["shadow.resolve", "shadow.resolve.floor"]
        };
        for pass in floors {
            assert!(passes.contains_key(*pass), "no {pass} in {passes:?}");
        }
    }
    assert!(!json["budget_choices"]
        .as_array()
        .expect("budget choices")
        .is_empty());

    // Chart: a PNG that decodes.
    let chart = out.join("charts").join("bench-shadows.png");
    let img = image::open(&chart).unwrap_or_else(|e| panic!("decoding {}: {e}", chart.display()));
    assert!(img.width() > 100 && img.height() > 100);

    // Report: names both variants, the truth and embeds the chart.
    let report = read(&out.join("report.md"));
    for needle in [
        "hard",
        "hw2x2",
        "charts/bench-shadows.png",
        "Pareto",
        "compile",
        "Truth: soft visibility",
        "| hard MAE |",
    ] {
        assert!(
            report.contains(needle),
            "report.md lacks `{needle}`:\n{report}"
        );
    }

    // The budget's choice is printed.
    assert!(
        stdout.contains("no more than the scene needs"),
        "no budget choice printed:\n{stdout}"
    );

    budget_choices_are_the_cheapest_within(&json, &root, &cache);
    a_variants_error_does_not_depend_on_the_others(&json, &root, &cache);
    let _ = std::fs::remove_dir_all(&root);
}

/// A variant measured alone has the error it has beside others: `hard`
/// after `res2` (larger tiles) must not inherit their sizes through the
/// atlas planner's hysteresis.
fn a_variants_error_does_not_depend_on_the_others(
    first: &serde_json::Value,
    root: &Path,
    cache: &Path,
) {
    let out = root.join("alone");
    bench_variants("hard", &out, cache, "1.0");
    let alone: serde_json::Value =
        serde_json::from_str(&read(&out.join("results.json"))).expect("valid JSON");
    let mae = |json: &serde_json::Value| {
        members(json, "shadows")
            .into_iter()
            .find(|m| m.0 == "hard")
            .expect("hard measured")
            .2
    };
    assert_eq!(
        mae(&alone),
        mae(first),
        "`hard` alone and `hard` beside res0.5..res2 have different errors"
    );
}

/// `(label, gpu_ms, mae)` of every result of `family` in a results.json.
fn members(json: &serde_json::Value, family: &str) -> Vec<(String, f64, f64)> {
    json["results"]
        .as_array()
        .expect("results array")
        .iter()
        .filter(|r| r["family"] == family)
        .map(|r| {
            let number = |key: &str| r[key].as_f64().unwrap_or_else(|| panic!("{key} in {r}"));
            (
                r["label"].as_str().expect("label").to_string(),
                number("gpu_ms"),
                number("mae"),
            )
        })
        .collect()
}

/// Reruns the bench with MAE budgets from `first`'s errors (errors are
/// deterministic, timings are not, so budgets come from errors and each
/// choice is judged against its rerun's own times). A loose budget halfway
/// between the largest second-worst and the smallest worst error of the two
/// shadow families excludes each one's worst variant; a tight one halfway
/// between the atlas family's two best errors (its errors follow the
/// resolution, far apart) leaves only its best. Each family's choice must
/// be the fastest within (or, with none within, the most accurate is
/// named); two reruns make a choice that ignores the budget show unless the
/// timings happen to agree with it twice.
fn budget_choices_are_the_cheapest_within(first: &serde_json::Value, root: &Path, cache: &Path) {
    let errors = |family: &str| {
        let mut errors: Vec<f64> = members(first, family).iter().map(|m| m.2).collect();
        errors.sort_by(f64::total_cmp);
        errors
    };
    let (shadows, atlas) = (errors("shadows"), errors("atlas"));
    let second_worst = shadows[shadows.len() - 2].max(atlas[atlas.len() - 2]);
    let worst = shadows[shadows.len() - 1].min(atlas[atlas.len() - 1]);
    for (low, high) in [(second_worst, worst), (atlas[0], atlas[1])] {
        assert!(
            high > low * 1.1,
            "no room for a budget between {low} and {high}: {shadows:?} {atlas:?}"
        );
    }
    let loose = (second_worst + worst) / 2.0;
    let tight = (atlas[0] + atlas[1]) / 2.0;
    check_budget(loose, &[("shadows", 2), ("atlas", 2)], root, cache);
    check_budget(tight, &[("atlas", 1)], root, cache);
}

/// One rerun with `budget`: in each of `excluding`'s families exactly that
/// many variants are within and the rest over; every family's choice is
/// the cheapest within.
fn check_budget(budget: f64, excluding: &[(&str, usize)], root: &Path, cache: &Path) {
    let out = root.join(format!("budget-{budget}"));
    let (stdout, _) = bench(&out, cache, &budget.to_string());
    let json: serde_json::Value =
        serde_json::from_str(&read(&out.join("results.json"))).expect("valid JSON");
    let choices = json["budget_choices"].as_array().expect("budget choices");
    assert_eq!(choices.len(), 3, "{choices:?}");
    for family in ["shadows", "atlas", "ao"] {
        let rows = members(&json, family);
        let (within, over): (Vec<_>, Vec<_>) = rows.iter().partition(|m| m.2 <= budget);
        if let Some(&(_, n)) = excluding.iter().find(|(f, _)| *f == family) {
            assert!(
                !over.is_empty() && within.len() == n,
                "budget {budget} should keep {n} of {rows:?} and exclude the rest"
            );
        }
        let choice = choices
            .iter()
            .find(|c| c["family"] == family)
            .unwrap_or_else(|| panic!("no {family} choice in {choices:?}"));
        let label = choice["label"].as_str();
        match within.iter().min_by(|a, b| a.1.total_cmp(&b.1)) {
            Some(cheapest) => {
                assert!(
                    !over.iter().any(|m| Some(m.0.as_str()) == label),
                    "{choice} is over budget {budget}: {rows:?}"
                );
                assert_eq!(
                    label,
                    Some(cheapest.0.as_str()),
                    "budget {budget}: {choice} is not the cheapest within of {rows:?}"
                );
                assert_eq!(choice["gpu_ms"].as_f64(), Some(cheapest.1), "{choice}");
                assert_eq!(choice["mae"].as_f64(), Some(cheapest.2), "{choice}");
                let line = format!("bench / {family}: {} at ", cheapest.0);
                assert!(
                    stdout.contains(&line) && stdout.contains("no more than the scene needs"),
                    "no `{line}` choice printed:\n{stdout}"
                );
            }
            None => {
                let best = rows.iter().min_by(|a, b| a.2.total_cmp(&b.2)).unwrap();
                assert_eq!(label, None, "{choice} although none of {rows:?} is within");
                assert_eq!(choice["best"].as_str(), Some(best.0.as_str()), "{choice}");
            }
        }
    }
}

/// A 16-bit grey PNG as visibilities in 0..1, checked to be `size`.
fn map(dir: &Path, file: &serde_json::Value, size: u32) -> Vec<f64> {
    let path = dir.join(
        file.as_str()
            .unwrap_or_else(|| panic!("no file name: {file}")),
    );
    let img = image::open(&path).unwrap_or_else(|e| panic!("decoding {}: {e}", path.display()));
    assert_eq!(img.color(), image::ColorType::L16, "{}", path.display());
    assert_eq!(
        (img.width(), img.height()),
        (size, size),
        "{}",
        path.display()
    );
    img.to_luma16()
        .into_raw()
        .into_iter()
        .map(|v| f64::from(v) / 65535.0)
        .collect()
}

/// Mean absolute difference of `a` and `b` where `mask` is set.
fn masked_mae(a: &[f64], b: &[f64], mask: &[f64]) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for ((a, b), m) in a.iter().zip(b).zip(mask) {
        if *m > 0.5 {
            sum += (a - b).abs();
            n += 1;
        }
    }
    assert!(n > 0, "no scored pixel");
    sum / n as f64
}

/// `bench --images`: per scene and camera a view.json naming camera,
/// lights and files; the reference PNGs decode to the values the bench
/// scored against (MAE from the PNGs = reported MAE within 16-bit
/// quantization, for the truth, the hard reference and AO); with
/// `--light-radius-scale 0` the lights are points and the truth is hard.
#[test]
fn bench_exports_the_truth() {
    let root =
        Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("bench-images-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let cache = root.join("cache");
    // Half a level for each of the two maps, per pixel, so at most one level on the mean.
    let quantization = 1.0 / 65535.0 + 1e-9;
    for (scale, variants, truth) in [
        ("4", "hard,pcss16x16,hemisphere8", "soft"),
        ("0", "hard,poisson16", "hard"),
    ] {
        let (out, images) = (
            root.join(format!("out{scale}")),
            root.join(format!("img{scale}")),
        );
        bench_with(
            &[
                "--scenes",
                "bench,room",
                "--light-radius-scale",
                scale,
                "--images",
                images.to_str().expect("a UTF-8 path"),
            ],
            variants,
            &out,
            &cache,
            "1.0",
        );
        let json: serde_json::Value =
            serde_json::from_str(&read(&out.join("results.json"))).expect("valid JSON");
        let results = json["results"].as_array().expect("results array");
        for scene in ["bench", "room"] {
            let dir = images.join(format!("{scene}-camera0"));
            let view: serde_json::Value =
                serde_json::from_str(&read(&dir.join("view.json"))).expect("valid view.json");
            assert_eq!(view["scene"], scene);
            assert_eq!(view["size"], serde_json::json!([64, 64]));
            assert_eq!(view["truth"], truth, "{scene} at scale {scale}");
            for key in [
                "position",
                "rotation_xyzw",
                "projection",
                "view_matrix_column_major",
            ] {
                assert!(!view["camera"][key].is_null(), "camera.{key} missing");
            }
            let foreground = map(&dir, &view["foreground"], 64);
            if scene == "bench" {
                // Rows run top to bottom: `bench`'s camera sees sky above, ground below.
                let row = |y: usize| foreground[y * 64..(y + 1) * 64].iter().sum::<f64>();
                assert_eq!(
                    (row(0), row(63)),
                    (0.0, 64.0),
                    "foreground.png upside down?"
                );
            }
            let lights = view["lights"].as_array().expect("lights");
            assert!(!lights.is_empty());
            for r in results.iter().filter(|r| r["scene"] == scene) {
                let label = r["label"].as_str().expect("label");
                if r["family"] == "ao" {
                    let ambient = &view["ambient"];
                    let reference = map(&dir, &ambient["reference"], 64);
                    let captured = map(&dir, &ambient["variants"][label], 64);
                    let mae = masked_mae(&reference, &captured, &foreground);
                    let reported = r["mae"].as_f64().expect("mae");
                    assert!(
                        (mae - reported).abs() <= quantization,
                        "{scene} {label}: MAE {mae} from the PNGs, {reported} reported"
                    );
                    continue;
                }
                assert_eq!(r["reference"], truth, "{scene} {label}");
                for (i, light) in lights.iter().enumerate() {
                    assert_eq!(light["truth"], truth, "{scene} light {i}");
                    assert!(light["source_radius"].as_f64().is_some(), "{light}");
                    let channel = &r["channels"][i];
                    let scored = map(&dir, &light["scored"], 64);
                    let captured = map(&dir, &light["variants"][label], 64);
                    for (file, stats) in [
                        (&light["truth_file"], &channel["truth"]),
                        (&light["reference"]["hard"], &channel["hard"]),
                    ] {
                        let Some(reported) = stats["mae"].as_f64() else {
                            continue; // no scored pixel of this light
                        };
                        let mae = masked_mae(&map(&dir, file, 64), &captured, &scored);
                        assert!(
                            (mae - reported).abs() <= quantization,
                            "{scene} {label} light {i} ({file}): MAE {mae} from the PNGs, \
                             {reported} reported"
                        );
                    }
                    assert_eq!(
                        light["reference"]["soft"].is_null(),
                        truth == "hard",
                        "{scene} light {i}: a soft map exactly when a light has a size"
                    );
                }
                if truth == "hard" {
                    assert_eq!(r["mae"], r["hard"]["mae"], "{scene} {label}");
                }
            }
        }
    }
    let _ = std::fs::remove_dir_all(&root);
}
