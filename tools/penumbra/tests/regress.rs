//! `penumbra regress`: the example folder of recipes passes against its
//! goldens and its reports parse; in a copy with one setting changed in one
//! recipe, a golden removed and a broken recipe added, exactly those fail
//! (with actual and difference images for the changed views only), a
//! golden of no view is warned about, and the run goes on to the end;
//! `--bless` then writes the goldens from the captures.

use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The recipe whose setting the test changes, and the one whose golden it removes.
const CHANGED: &str = "bench-pcss";
const UNBLESSED: (&str, &str) = ("room-point", "ao");

fn examples() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../examples/regress")
}

fn regress(dir: &Path, extra: &[&str], reports: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_penumbra"))
        .args(["--validation", "--quiet", "regress"])
        .arg(dir)
        .arg("--report")
        .arg(reports.join("report.json"))
        .arg("--junit")
        .arg(reports.join("junit.xml"))
        .arg("--out")
        .arg(reports.join("failures"))
        .args(extra)
        .output()
        .expect("running penumbra regress")
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// The goldens directly in `dir`, as `(recipe, view)`.
fn goldens(dir: &Path) -> Vec<(String, String)> {
    let mut found: Vec<(String, String)> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| {
            let name = e.unwrap().file_name().into_string().unwrap();
            let stem = name.strip_suffix(".png")?;
            let (recipe, view) = stem.split_once('.')?;
            Some((recipe.to_string(), view.to_string()))
        })
        .collect();
    found.sort();
    found
}

/// `(recipe, view) -> result` from a JSON report, and the recipes' errors.
fn results(report: &Value) -> (BTreeMap<(String, String), String>, BTreeMap<String, String>) {
    let mut views = BTreeMap::new();
    let mut errors = BTreeMap::new();
    for r in report["recipes"].as_array().unwrap() {
        let recipe = r["recipe"].as_str().unwrap().to_string();
        if let Some(e) = r["error"].as_str() {
            errors.insert(recipe.clone(), e.to_string());
        }
        for v in r["views"].as_array().unwrap() {
            let key = (recipe.clone(), v["view"].as_str().unwrap().to_string());
            views.insert(key, v["result"].as_str().unwrap().to_string());
        }
    }
    (views, errors)
}

fn read_report(reports: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(reports.join("report.json")).unwrap()).unwrap()
}

/// `(classname, name, failure/error element or "")` of every testcase.
fn junit_cases(reports: &Path) -> Vec<(String, String, String)> {
    let xml = std::fs::read_to_string(reports.join("junit.xml")).unwrap();
    let doc = roxmltree::Document::parse(&xml).unwrap_or_else(|e| panic!("{e}\n{xml}"));
    let suite = doc.root_element();
    assert_eq!(suite.tag_name().name(), "testsuites");
    suite
        .descendants()
        .filter(|n| n.has_tag_name("testcase"))
        .map(|case| {
            let verdict = case
                .children()
                .find(|n| n.has_tag_name("failure") || n.has_tag_name("error"))
                .map(|n| n.tag_name().name().to_string())
                .unwrap_or_default();
            let attr = |a| case.attribute(a).unwrap().to_string();
            (attr("classname"), attr("name"), verdict)
        })
        .collect()
}

/// Copies the recipes and goldens directly in `from` (not subfolders) to `to`.
fn copy_folder(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let path = entry.unwrap().path();
        if path.is_file() {
            std::fs::copy(&path, to.join(path.file_name().unwrap())).unwrap();
        }
    }
}

fn rgba(path: &Path) -> Vec<u8> {
    image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgba8()
        .into_raw()
}

#[test]
fn example_recipes_pass_and_one_changed_setting_fails_only_its_views() {
    let tmp = std::env::temp_dir().join(format!("penumbra-regress-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    let clean = tmp.join("clean");
    std::fs::create_dir_all(&clean).unwrap();
    let expected = goldens(&examples());
    assert!(expected.len() >= 6, "examples/regress holds {expected:?}");

    // The folder as kept in the repository passes.
    let o = regress(&examples(), &[], &clean);
    assert!(o.status.success(), "{}", text(&o));
    let report = read_report(&clean);
    assert_eq!(report["passed"], true, "{report:#}");
    let (views, errors) = results(&report);
    assert!(errors.is_empty(), "{errors:?}");
    assert_eq!(views.keys().cloned().collect::<Vec<_>>(), expected);
    assert!(views.values().all(|r| r == "pass"), "{views:?}");
    let cases = junit_cases(&clean);
    assert_eq!(cases.len(), expected.len(), "{cases:?}");
    assert!(cases.iter().all(|c| c.2.is_empty()), "{cases:?}");
    let table = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        table.lines().filter(|l| l.contains(" pass")).count(),
        expected.len(),
        "{table}"
    );
    assert!(
        !clean.join("failures").exists(),
        "a passing run writes no images"
    );

    // A copy with one setting changed, one golden gone and a broken recipe.
    let changed = tmp.join("changed");
    copy_folder(&examples(), &changed);
    let recipe_path = changed.join(format!("{CHANGED}.json"));
    let mut recipe: Value = serde_json::from_slice(&std::fs::read(&recipe_path).unwrap()).unwrap();
    let radius = &mut recipe["settings"]["shadows"]["light_radius_scale"];
    assert!(radius.is_number(), "{recipe:#}");
    *radius = 12.0.into();
    std::fs::write(&recipe_path, serde_json::to_string_pretty(&recipe).unwrap()).unwrap();
    let (unblessed, view) = UNBLESSED;
    std::fs::remove_file(changed.join(format!("{unblessed}.{view}.png"))).unwrap();
    std::fs::write(
        changed.join("broken.json"),
        "{\"version\": 1, \"scene\": 5}",
    )
    .unwrap();
    // A golden of a view the recipe does not have (say, one dropped from it).
    let orphan = changed.join(format!("{CHANGED}.ao.png"));
    std::fs::copy(changed.join(format!("{CHANGED}.lit.png")), &orphan).unwrap();
    let reports = tmp.join("reports");
    std::fs::create_dir_all(&reports).unwrap();
    let o = regress(&changed, &[], &reports);
    let out = text(&o);
    assert!(!o.status.success(), "{out}");
    assert!(
        out.contains("--bless"),
        "a missing golden says how to make it: {out}"
    );

    assert!(
        out.contains(&format!("{} is no view of its recipe", orphan.display())),
        "{out}"
    );
    let report = read_report(&reports);
    assert_eq!(report["passed"], false);
    assert_eq!(report["orphan_goldens"], serde_json::json!([orphan]));
    let (views, errors) = results(&report);
    assert_eq!(errors.keys().collect::<Vec<_>>(), ["broken"], "{errors:?}");
    assert!(errors["broken"].contains("broken.json"), "{errors:?}");
    assert_eq!(
        views.keys().cloned().collect::<Vec<_>>(),
        expected,
        "the run went on"
    );
    let failed: Vec<&(String, String)> = views
        .iter()
        .filter(|(_, r)| *r == "fail")
        .map(|(k, _)| k)
        .collect();
    assert!(!failed.is_empty(), "{views:?}");
    assert!(failed.iter().all(|(r, _)| r == CHANGED), "{views:?}");
    assert!(
        failed.iter().any(|(_, v)| v == "visibility0"),
        "a softer shadow changes the light's visibility: {views:?}"
    );
    for ((recipe, v), result) in &views {
        let expect = if (recipe.as_str(), v.as_str()) == UNBLESSED {
            "missing"
        } else if failed.contains(&&(recipe.clone(), v.clone())) {
            "fail"
        } else {
            "pass"
        };
        assert_eq!(result, expect, "{recipe}.{v}");
    }

    // Images for the failed views, and only for them.
    let mut written: Vec<String> = std::fs::read_dir(reports.join("failures"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    written.sort();
    let mut want: Vec<String> = failed
        .iter()
        .flat_map(|(r, v)| {
            [
                format!("{r}.{v}-actual.png"),
                format!("{r}.{v}-difference.png"),
            ]
        })
        .collect();
    want.sort();
    assert_eq!(written, want);
    for (r, v) in &failed {
        let golden = rgba(&changed.join(format!("{r}.{v}.png")));
        let actual = rgba(&reports.join("failures").join(format!("{r}.{v}-actual.png")));
        assert_eq!(golden.len(), actual.len());
        assert_ne!(golden, actual, "{r}.{v}: the actual image is the capture");
    }

    // JUnit: a failure per failed or missing view, an error for the broken recipe.
    let cases = junit_cases(&reports);
    assert_eq!(cases.len(), expected.len() + 1, "{cases:?}");
    for (class, name, verdict) in &cases {
        let expect = match views
            .get(&(class.clone(), name.clone()))
            .map(String::as_str)
        {
            Some("fail" | "missing") => "failure",
            Some(_) => "",
            None => {
                assert_eq!((class.as_str(), name.as_str()), ("broken", "recipe"));
                "error"
            }
        };
        assert_eq!(verdict, expect, "{class}.{name}");
    }

    // --bless (the broken recipe and the orphan removed) writes the goldens
    // from the captures.
    std::fs::remove_file(changed.join("broken.json")).unwrap();
    std::fs::remove_file(&orphan).unwrap();
    let o = regress(&changed, &["--bless"], &reports);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(goldens(&changed), expected);
    let (r, v) = failed[0];
    assert_eq!(
        rgba(&changed.join(format!("{r}.{v}.png"))),
        rgba(&reports.join("failures").join(format!("{r}.{v}-actual.png"))),
        "the blessed golden is the capture that failed before"
    );
    let _ = std::fs::remove_dir_all(&tmp);
}
