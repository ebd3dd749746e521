//! `penumbra bench` end to end, small: two shadow variants and one AO
//! variant on `bench` at 64×64 with a budget; every output exists and
//! parses, and every variant has its floor.

use std::path::Path;
use std::process::Command;

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
}

#[test]
fn bench_writes_every_output() {
    let out =
        Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("bench-smoke-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let output = Command::new(env!("CARGO_BIN_EXE_penumbra"))
        .args([
            "bench",
            "--scenes",
            "bench",
            "--variants",
            "hard,hw2x2,hemisphere8",
            "--size",
            "64x64",
            "--frames",
            "2",
            "--reference-samples",
            "2",
            "--budget",
            "1.0",
            "--out",
        ])
        .arg(&out)
        // Keep the reference cache of this test out of the user's.
        .env("PENUMBRA_CACHE_DIR", out.join("cache"))
        .output()
        .expect("running penumbra");
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        output.status.success(),
        "penumbra bench failed\nstdout:\n{stdout}\nstderr:\n{stderr}"
    );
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
    assert_eq!(rows.len(), 3, "{csv}");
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
        assert!(
            [("shadows", "hard"), ("ao", "ambient")].contains(&(family, reference)),
            "{family} against {reference}"
        );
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
    assert_eq!(labels, ["hard", "hw2x2", "hemisphere8"]);

    // JSON: run info and results with per-pass medians.
    let json: serde_json::Value =
        serde_json::from_str(&read(&out.join("results.json"))).expect("valid JSON");
    for key in ["device", "driver", "api", "cpus", "command", "compile"] {
        assert!(!json["run"][key].is_null(), "run.{key} missing");
    }
    let results = json["results"].as_array().expect("results array");
    assert_eq!(results.len(), 3);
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

    // Report: names both variants and embeds the chart.
    let report = read(&out.join("report.md"));
    for needle in [
        "hard",
        "hw2x2",
        "charts/bench-shadows.png",
        "Pareto",
        "compile",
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
    let _ = std::fs::remove_dir_all(&out);
}
