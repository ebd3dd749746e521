//! `penumbra regress DIR`: frame-capture regression testing over a folder of
//! recipes.
//!
//! - **Which recipes:** every `*.json` file directly in DIR, in file-name
//!   order. Subfolders are not searched, so the failure images (by default
//!   `DIR/failures/`) and anything else kept below DIR are never taken for
//!   recipes; a report written into DIR itself (`--report DIR/x.json`) is
//!   skipped too.
//! - **Rendering:** one device for the whole folder; each recipe gets its
//!   own renderer and is captured by `penumbra_passes::recipe`'s
//!   `render_recipe_with` (what `render_recipe` does, with the renderer made
//!   here so a first run's shader builds show progress like other commands).
//! - **Goldens:** beside the recipe, one PNG per view, named
//!   `NAME.VIEW.png` (`shadows.json` with views `lit` and `visibility0`
//!   gives `shadows.lit.png` and `shadows.visibility0.png`). `--bless`
//!   writes them from the current captures (not from a render that raised
//!   validation messages). A golden of a recipe for a view it does not
//!   have (a view dropped or renamed) is warned about and listed in the
//!   JSON report as `orphan_goldens`; it fails nothing.
//! - **Comparison:** `penumbra_compare` with its default [`Tolerance`]
//!   (rounding forgiven, then mean FLIP and visibly changed pixels), the
//!   same judgement as Penumbra's own goldens.
//! - **Failures:** `NAME.VIEW-actual.png` and `NAME.VIEW-difference.png`
//!   (the FLIP map) in `--out` (default `DIR/failures/`); the images of a
//!   view that passes again are removed, so the folder shows the last run.
//! - **Result:** a table on stdout, optionally a JSON report (`--report`)
//!   and a JUnit XML report (`--junit`: one testcase per view, `failure`
//!   for a regression or a missing golden, `error` for a recipe that could
//!   not be read or rendered). A bad recipe does not stop the run; any
//!   regression, missing golden or bad recipe makes the exit code non-zero.

use crate::check_folder;
use crate::progress::{Mode, Progress};
use anyhow::{bail, Context, Result};
use penumbra_compare::{compare, Comparison, Tolerance};
use penumbra_device::{DeviceOptions, Gpu};
use penumbra_passes::recipe::{render_recipe_with, Recipe, ViewCapture};
use penumbra_passes::Renderer;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The options of `penumbra regress`.
#[derive(clap::Args)]
pub struct RegressArgs {
    /// Folder of recipes: every `*.json` directly in it (not its
    /// subfolders), each with its goldens beside it as `NAME.VIEW.png`.
    dir: PathBuf,
    /// Write the goldens from the current captures instead of comparing.
    #[arg(long)]
    bless: bool,
    /// Also write the results as JSON to this file.
    #[arg(long, value_name = "FILE")]
    report: Option<PathBuf>,
    /// Also write the results as JUnit XML (for CI systems) to this file.
    #[arg(long, value_name = "FILE")]
    junit: Option<PathBuf>,
    /// Folder for the actual and difference images of failing views
    /// (created when needed; default `DIR/failures`).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
}

/// What became of one view.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "kebab-case")]
enum Outcome {
    /// Within the tolerance of its golden.
    Pass,
    /// Beyond the tolerance, or of another size than its golden.
    Fail,
    /// No golden yet (run with `--bless`).
    Missing,
    /// The golden was (re)written.
    Blessed,
    /// The golden could not be read or written.
    Error,
}

impl Outcome {
    fn label(&self) -> &'static str {
        match self {
            Outcome::Pass => "pass",
            Outcome::Fail => "FAIL",
            Outcome::Missing => "missing",
            Outcome::Blessed => "blessed",
            Outcome::Error => "error",
        }
    }

    fn is_ok(&self) -> bool {
        matches!(self, Outcome::Pass | Outcome::Blessed)
    }
}

/// The figures of a comparison that the table and the reports show.
#[derive(Clone, Debug, Serialize)]
struct Figures {
    mean_flip: f32,
    visible_pixels: usize,
    max_difference: u8,
    beyond_rounding: usize,
    max_flip: f32,
}

impl From<&Comparison> for Figures {
    fn from(c: &Comparison) -> Self {
        Figures {
            mean_flip: c.mean_flip,
            visible_pixels: c.visible_pixels,
            max_difference: c.max_difference,
            beyond_rounding: c.beyond_rounding,
            max_flip: c.max_flip,
        }
    }
}

/// One view of one recipe.
#[derive(Clone, Debug, Serialize)]
struct ViewResult {
    view: String,
    result: Outcome,
    golden: PathBuf,
    /// Why it did not pass (for the table, the reports and CI).
    #[serde(skip_serializing_if = "Option::is_none")]
    message: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    figures: Option<Figures>,
    #[serde(skip_serializing_if = "Option::is_none")]
    actual: Option<PathBuf>,
    #[serde(skip_serializing_if = "Option::is_none")]
    difference: Option<PathBuf>,
}

/// One recipe: its views, or why it could not be rendered.
#[derive(Clone, Debug, Serialize)]
struct RecipeResult {
    recipe: String,
    file: PathBuf,
    seconds: f64,
    /// The recipe could not be read or rendered, or the render raised
    /// validation messages.
    #[serde(skip_serializing_if = "Option::is_none")]
    error: Option<String>,
    views: Vec<ViewResult>,
}

impl RecipeResult {
    fn is_ok(&self) -> bool {
        self.error.is_none() && self.views.iter().all(|v| v.result.is_ok())
    }
}

/// Counts over a run.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
struct Totals {
    recipes: usize,
    views: usize,
    passed: usize,
    failed: usize,
    missing: usize,
    blessed: usize,
    /// Views whose golden could not be read or written, plus bad recipes.
    errors: usize,
}

fn totals(results: &[RecipeResult]) -> Totals {
    let mut t = Totals {
        recipes: results.len(),
        ..Totals::default()
    };
    for r in results {
        t.errors += usize::from(r.error.is_some());
        for v in &r.views {
            t.views += 1;
            match v.result {
                Outcome::Pass => t.passed += 1,
                Outcome::Fail => t.failed += 1,
                Outcome::Missing => t.missing += 1,
                Outcome::Blessed => t.blessed += 1,
                Outcome::Error => t.errors += 1,
            }
        }
    }
    t
}

/// Runs `penumbra regress`.
pub fn run(options: &DeviceOptions, args: &RegressArgs, progress: &Progress) -> Result<()> {
    let quiet = progress.mode() == Mode::Quiet;
    for (option, path) in [("--report", &args.report), ("--junit", &args.junit)] {
        if let Some(path) = path {
            check_folder(option, path)?;
        }
    }
    let skip: Vec<PathBuf> = [&args.report, &args.junit]
        .into_iter()
        .flatten()
        .filter_map(|p| p.canonicalize().ok())
        .collect();
    let recipes = recipe_files(&args.dir, &skip)?;
    let out_dir = args
        .out
        .clone()
        .unwrap_or_else(|| args.dir.join("failures"));
    let tolerance = Tolerance::default();
    let gpu = Gpu::new(options).context("creating the Vulkan device")?;
    let mut results = Vec::new();
    for file in &recipes {
        let name = recipe_name(file);
        if !quiet {
            eprintln!("penumbra: regress: {name}");
        }
        let start = Instant::now();
        let rendered = render(&gpu, file, &args.dir, progress);
        // Validation messages belong to the recipe that raised them.
        let messages = gpu.validation_log().take();
        let mut result = RecipeResult {
            recipe: name.clone(),
            file: file.clone(),
            seconds: start.elapsed().as_secs_f64(),
            error: None,
            views: Vec::new(),
        };
        match rendered {
            Ok(captures) => {
                for capture in &captures {
                    let golden = args.dir.join(format!("{name}.{}.png", capture.view));
                    result.views.push(if args.bless && !messages.is_empty() {
                        // A render the validation layer objected to pins nothing.
                        let why = "not blessed: the render raised validation messages";
                        view_result(&capture.view, Outcome::Error, golden, Some(why.into()))
                    } else if args.bless {
                        bless(capture, golden)
                    } else {
                        check(capture, golden, &name, &out_dir, &tolerance)
                    });
                }
            }
            Err(e) => result.error = Some(e),
        }
        if !messages.is_empty() {
            let mut text = format!("{} validation message(s) during the render", messages.len());
            for m in &messages {
                let _ = write!(text, "\n{}", m.text);
            }
            result.error = Some(match result.error.take() {
                Some(e) => format!("{e}\n{text}"),
                None => text,
            });
        }
        results.push(result);
    }
    print!("{}", table(&results));
    let orphans = orphan_goldens(&args.dir, &results);
    for golden in &orphans {
        eprintln!(
            "penumbra: warning: {} is no view of its recipe (remove it, or add the view)",
            golden.display()
        );
    }
    if let Some(path) = &args.report {
        let json = json_report(&args.dir, args.bless, &tolerance, &results, &orphans);
        std::fs::write(path, serde_json::to_string_pretty(&json)? + "\n")
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(path) = &args.junit {
        std::fs::write(path, junit_report(&args.dir, &results))
            .with_context(|| format!("writing {}", path.display()))?;
    }
    let t = totals(&results);
    let summary = format!(
        "{} recipe(s), {} view(s): {} passed, {} failed, {} missing, {} blessed, {} error(s)",
        t.recipes, t.views, t.passed, t.failed, t.missing, t.blessed, t.errors
    );
    if !results.iter().all(RecipeResult::is_ok) {
        let mut hint = String::new();
        if t.missing > 0 {
            hint.push_str("; run with --bless to write the missing goldens");
        }
        if t.failed > 0 {
            let _ = write!(
                hint,
                "; actual and difference images in {}",
                out_dir.display()
            );
        }
        bail!("{} did not pass: {summary}{hint}", args.dir.display());
    }
    if !quiet {
        eprintln!("penumbra: regress: {summary}");
    }
    Ok(())
}

/// Reads and renders one recipe: what `render_recipe` does, with the
/// renderer made here so that a first run's shader and pipeline builds show
/// progress as in the other commands.
fn render(
    gpu: &Gpu,
    file: &Path,
    dir: &Path,
    progress: &Progress,
) -> Result<Vec<ViewCapture>, String> {
    let recipe = Recipe::load(file).map_err(|e| e.to_string())?;
    let scene = recipe.load_scene(dir).map_err(|e| e.to_string())?;
    for warning in &scene.warnings {
        eprintln!("penumbra: warning: {}: {warning}", file.display());
    }
    let mut renderer = Renderer::new_with_progress(gpu, &scene, progress.hook())
        .map_err(|e| format!("{}: preparing the renderer: {e}", file.display()))?;
    let captures = render_recipe_with(&mut renderer, &scene, &recipe);
    progress.finish();
    let captures = captures.map_err(|e| e.to_string())?;
    renderer
        .finish()
        .map_err(|e| format!("{}: finishing the frames: {e}", file.display()))?;
    Ok(captures)
}

/// The recipes in `dir` (see the module docs), sorted, without `skip`.
fn recipe_files(dir: &Path, skip: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let entries =
        std::fs::read_dir(dir).with_context(|| format!("reading the folder {}", dir.display()))?;
    let mut files = Vec::new();
    for entry in entries {
        let path = entry
            .with_context(|| format!("reading the folder {}", dir.display()))?
            .path();
        let is_json = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("json"));
        if !is_json || !path.is_file() {
            continue;
        }
        if path.canonicalize().is_ok_and(|p| skip.contains(&p)) {
            continue;
        }
        files.push(path);
    }
    if files.is_empty() {
        bail!("{} holds no *.json recipes", dir.display());
    }
    files.sort();
    Ok(files)
}

/// Goldens in `dir` of a recipe that rendered (`NAME.*.png`) for a view it
/// no longer has: left behind when a view was dropped or renamed, they
/// would pin nothing without anyone noticing.
fn orphan_goldens(dir: &Path, results: &[RecipeResult]) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut orphans: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|path| {
            let Some(name) = path.file_name().and_then(|n| n.to_str()) else {
                return false;
            };
            let Some(stem) = name.strip_suffix(".png") else {
                return false;
            };
            results.iter().filter(|r| r.error.is_none()).any(|r| {
                stem.strip_prefix(&r.recipe)
                    .and_then(|rest| rest.strip_prefix('.'))
                    .is_some_and(|view| {
                        !view.contains('.') && !r.views.iter().any(|v| v.view == view)
                    })
            })
        })
        .collect();
    orphans.sort();
    orphans
}

/// The recipe's name: its file name without `.json`.
fn recipe_name(file: &Path) -> String {
    file.file_stem()
        .unwrap_or_default()
        .to_string_lossy()
        .into_owned()
}

fn view_result(
    view: &str,
    result: Outcome,
    golden: PathBuf,
    message: Option<String>,
) -> ViewResult {
    ViewResult {
        view: view.to_string(),
        result,
        golden,
        message,
        figures: None,
        actual: None,
        difference: None,
    }
}

fn write_rgba(path: &Path, capture: &ViewCapture) -> Result<(), String> {
    crate::recipe::write_png(path, capture).map_err(|e| format!("{e:#}"))
}

fn bless(capture: &ViewCapture, golden: PathBuf) -> ViewResult {
    match write_rgba(&golden, capture) {
        Ok(()) => view_result(&capture.view, Outcome::Blessed, golden, None),
        Err(e) => view_result(&capture.view, Outcome::Error, golden, Some(e)),
    }
}

/// Compares one capture with its golden; on failure writes the actual and
/// difference images into `out_dir`.
fn check(
    capture: &ViewCapture,
    golden: PathBuf,
    recipe: &str,
    out_dir: &Path,
    tolerance: &Tolerance,
) -> ViewResult {
    let stem = format!("{recipe}.{}", capture.view);
    let actual = out_dir.join(format!("{stem}-actual.png"));
    let difference = out_dir.join(format!("{stem}-difference.png"));
    if !golden.is_file() {
        let message = format!(
            "no golden {}: run with --bless to write it",
            golden.display()
        );
        return view_result(&capture.view, Outcome::Missing, golden, Some(message));
    }
    let reference = match image::open(&golden) {
        Ok(image) => image.to_rgba8(),
        Err(e) => {
            let message = format!("reading the golden {}: {e}", golden.display());
            return view_result(&capture.view, Outcome::Error, golden, Some(message));
        }
    };
    let (mut result, comparison) = if reference.dimensions() != (capture.width, capture.height) {
        let message = format!(
            "the golden is {}x{}, the capture {}x{}",
            reference.width(),
            reference.height(),
            capture.width,
            capture.height
        );
        (
            view_result(&capture.view, Outcome::Fail, golden, Some(message)),
            None,
        )
    } else {
        match compare(
            reference.as_raw(),
            &capture.rgba,
            capture.width,
            capture.height,
            tolerance,
        ) {
            Ok(c) => {
                let mut r = match c.failure(tolerance) {
                    None => view_result(&capture.view, Outcome::Pass, golden, None),
                    Some(reason) => view_result(&capture.view, Outcome::Fail, golden, Some(reason)),
                };
                r.figures = Some(Figures::from(&c));
                (r, Some(c))
            }
            Err(e) => (
                view_result(&capture.view, Outcome::Error, golden, Some(e.to_string())),
                None,
            ),
        }
    };
    if result.result == Outcome::Pass {
        // Images of an earlier failure would mislead whoever opens the folder.
        let _ = std::fs::remove_file(&actual);
        let _ = std::fs::remove_file(&difference);
        return result;
    }
    if result.result != Outcome::Fail {
        return result;
    }
    let written = std::fs::create_dir_all(out_dir)
        .map_err(|e| format!("creating {}: {e}", out_dir.display()))
        .and_then(|()| write_rgba(&actual, capture))
        .and_then(|()| {
            result.actual = Some(actual);
            let Some(c) = &comparison else {
                return Ok(());
            };
            image::save_buffer(
                &difference,
                &c.difference_image(),
                c.width,
                c.height,
                image::ExtendedColorType::Rgb8,
            )
            .map_err(|e| format!("writing {}: {e}", difference.display()))?;
            result.difference = Some(difference);
            Ok(())
        });
    if let Err(e) = written {
        let message = result.message.take().unwrap_or_default();
        result.message = Some(format!("{message}; {e}"));
    }
    result
}

/// The results as a text table, one row per view (or per bad recipe).
fn table(results: &[RecipeResult]) -> String {
    let mut rows = vec![[
        "recipe".to_string(),
        "view".to_string(),
        "result".to_string(),
        "mean FLIP".to_string(),
        "visible px".to_string(),
        "max diff".to_string(),
    ]];
    let mut notes = Vec::new();
    for r in results {
        for v in &r.views {
            let (mean, visible, max) = match &v.figures {
                Some(f) => (
                    format!("{:.5}", f.mean_flip),
                    f.visible_pixels.to_string(),
                    f.max_difference.to_string(),
                ),
                None => ("-".into(), "-".into(), "-".into()),
            };
            rows.push([
                r.recipe.clone(),
                v.view.clone(),
                v.result.label().to_string(),
                mean,
                visible,
                max,
            ]);
            if let Some(m) = &v.message {
                notes.push(format!("{}.{}: {m}", r.recipe, v.view));
            }
        }
        if let Some(e) = &r.error {
            rows.push([
                r.recipe.clone(),
                "-".into(),
                "error".into(),
                "-".into(),
                "-".into(),
                "-".into(),
            ]);
            notes.push(format!("{}: {e}", r.recipe));
        }
    }
    let mut widths = [0usize; 6];
    for row in &rows {
        for (w, cell) in widths.iter_mut().zip(row) {
            *w = (*w).max(cell.chars().count());
        }
    }
    let mut out = String::new();
    for row in &rows {
        let mut line = String::new();
        for (i, (cell, w)) in row.iter().zip(widths).enumerate() {
            // Text columns left-aligned, figures right-aligned.
            let _ = if i < 3 {
                write!(line, "{cell:<w$}  ")
            } else {
                write!(line, "{cell:>w$}  ")
            };
        }
        out.push_str(line.trim_end());
        out.push('\n');
    }
    for note in notes {
        out.push_str(&note);
        out.push('\n');
    }
    out
}

fn json_report(
    dir: &Path,
    bless: bool,
    tolerance: &Tolerance,
    results: &[RecipeResult],
    orphans: &[PathBuf],
) -> serde_json::Value {
    serde_json::json!({
        "dir": dir,
        "bless": bless,
        "orphan_goldens": orphans,
        "passed": results.iter().all(RecipeResult::is_ok),
        "totals": totals(results),
        "tolerance": {
            "rounding": tolerance.rounding,
            "mean_flip": tolerance.mean_flip,
            "visible_flip": tolerance.visible_flip,
            "visible_pixels": tolerance.visible_pixels,
        },
        "recipes": results,
    })
}

/// `text` escaped for XML 1.0 content, or for an attribute value when
/// `attribute` is set (where a raw newline would be read back as a space).
/// Characters XML 1.0 cannot hold at all become U+FFFD.
fn xml_escape(text: &str, attribute: bool) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            '\n' if attribute => out.push_str("&#10;"),
            '\r' if attribute => out.push_str("&#13;"),
            '\t' if attribute => out.push_str("&#9;"),
            '\t' | '\n' | '\r' => out.push(c),
            c if (c as u32) < 0x20 || matches!(c, '\u{FFFE}' | '\u{FFFF}') => out.push('\u{FFFD}'),
            c => out.push(c),
        }
    }
    out
}

/// The results as JUnit XML: a testsuite for DIR, a testcase per view
/// (`classname` the recipe) with a `failure` for a regression or a missing
/// golden and an `error` for a golden that could not be read, and a
/// testcase `recipe` with an `error` for a recipe that could not be read
/// or rendered.
fn junit_report(dir: &Path, results: &[RecipeResult]) -> String {
    let t = totals(results);
    let tests = t.views + results.iter().filter(|r| r.error.is_some()).count();
    let failures = t.failed + t.missing;
    let seconds: f64 = results.iter().map(|r| r.seconds).sum();
    let suite = xml_escape(&format!("penumbra regress {}", dir.display()), true);
    let mut xml = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let _ = writeln!(
        xml,
        "<testsuites name=\"{suite}\" tests=\"{tests}\" failures=\"{failures}\" errors=\"{}\" time=\"{seconds:.3}\">",
        t.errors
    );
    let _ = writeln!(
        xml,
        "  <testsuite name=\"{suite}\" tests=\"{tests}\" failures=\"{failures}\" errors=\"{}\" skipped=\"0\" time=\"{seconds:.3}\">",
        t.errors
    );
    for r in results {
        let class = xml_escape(&r.recipe, true);
        // One render gives every view of a recipe; its time is shared out.
        let cases = r.views.len() + usize::from(r.error.is_some());
        let time = r.seconds / cases.max(1) as f64;
        for v in &r.views {
            let name = xml_escape(&v.view, true);
            let _ = write!(
                xml,
                "    <testcase classname=\"{class}\" name=\"{name}\" time=\"{time:.3}\""
            );
            let kind = match v.result {
                Outcome::Pass | Outcome::Blessed => None,
                Outcome::Fail => Some(("failure", "regression")),
                Outcome::Missing => Some(("failure", "missing-golden")),
                Outcome::Error => Some(("error", "golden")),
            };
            let Some((element, kind)) = kind else {
                xml.push_str("/>\n");
                continue;
            };
            let message = v.message.clone().unwrap_or_default();
            let mut body = message.clone();
            if let Some(f) = &v.figures {
                let _ = write!(
                    body,
                    "\nmean FLIP {:.5}, {} visibly changed pixels, max channel difference {}, {} pixels beyond rounding, max FLIP {:.3}",
                    f.mean_flip, f.visible_pixels, f.max_difference, f.beyond_rounding, f.max_flip
                );
            }
            let _ = write!(body, "\ngolden: {}", v.golden.display());
            for (what, path) in [("actual", &v.actual), ("difference", &v.difference)] {
                if let Some(p) = path {
                    let _ = write!(body, "\n{what}: {}", p.display());
                }
            }
            let _ = writeln!(
                xml,
                ">\n      <{element} type=\"{kind}\" message=\"{}\">{}</{element}>\n    </testcase>",
                xml_escape(&message, true),
                xml_escape(&body, false)
            );
        }
        if let Some(e) = &r.error {
            let first = e.lines().next().unwrap_or_default();
            let _ = writeln!(
                xml,
                "    <testcase classname=\"{class}\" name=\"recipe\" time=\"{time:.3}\">\n      <error type=\"recipe\" message=\"{}\">{}</error>\n    </testcase>",
                xml_escape(first, true),
                xml_escape(&format!("{e}\nrecipe: {}", r.file.display()), false)
            );
        }
    }
    xml.push_str("  </testsuite>\n</testsuites>\n");
    xml
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Vec<RecipeResult> {
        let figures = Figures {
            mean_flip: 0.02,
            visible_pixels: 300,
            max_difference: 90,
            beyond_rounding: 310,
            max_flip: 0.8,
        };
        let mut failed = view_result(
            "visibility0",
            Outcome::Fail,
            PathBuf::from("d/a&b.visibility0.png"),
            Some("mean FLIP 0.02 > 0.001 <\"quoted\">\nsecond line\u{1}".into()),
        );
        failed.figures = Some(figures);
        vec![
            RecipeResult {
                recipe: "a&b".into(),
                file: PathBuf::from("d/a&b.json"),
                seconds: 1.0,
                error: None,
                views: vec![
                    view_result("lit", Outcome::Pass, PathBuf::from("d/a&b.lit.png"), None),
                    failed,
                ],
            },
            RecipeResult {
                recipe: "broken".into(),
                file: PathBuf::from("d/broken.json"),
                seconds: 0.0,
                error: Some("d/broken.json: line 3 column 7: unknown field `<x>`".into()),
                views: Vec::new(),
            },
        ]
    }

    /// Markup characters, newlines and control characters in names and
    /// messages survive a real XML parser, and the counts add up.
    #[test]
    fn junit_report_parses_and_keeps_the_text() {
        let xml = junit_report(Path::new("d"), &sample());
        let doc = roxmltree::Document::parse(&xml).unwrap_or_else(|e| panic!("{e}\n{xml}"));
        let suite = doc
            .descendants()
            .find(|n| n.has_tag_name("testsuite"))
            .unwrap();
        assert_eq!(suite.attribute("tests"), Some("3"));
        assert_eq!(suite.attribute("failures"), Some("1"));
        assert_eq!(suite.attribute("errors"), Some("1"));
        let cases: Vec<_> = suite
            .children()
            .filter(|n| n.has_tag_name("testcase"))
            .collect();
        assert_eq!(cases.len(), 3);
        assert_eq!(cases[0].attribute("classname"), Some("a&b"));
        let failure = cases[1]
            .children()
            .find(|n| n.has_tag_name("failure"))
            .unwrap();
        assert_eq!(
            failure.attribute("message"),
            Some("mean FLIP 0.02 > 0.001 <\"quoted\">\nsecond line\u{FFFD}")
        );
        assert!(failure.text().unwrap().contains("300 visibly changed"));
        let error = cases[2]
            .children()
            .find(|n| n.has_tag_name("error"))
            .unwrap();
        assert!(error.attribute("message").unwrap().contains("`<x>`"));
    }

    #[test]
    fn table_lists_every_view_and_the_bad_recipe() {
        let table = table(&sample());
        let lines: Vec<&str> = table.lines().collect();
        assert!(lines[0].starts_with("recipe"), "{table}");
        assert!(
            lines[1].contains("lit") && lines[1].contains("pass"),
            "{table}"
        );
        assert!(
            lines[2].contains("FAIL") && lines[2].contains("0.02000") && lines[2].contains("300"),
            "{table}"
        );
        assert!(
            lines[3].starts_with("broken") && lines[3].contains("error"),
            "{table}"
        );
        assert!(table.contains("broken: d/broken.json: line 3"), "{table}");
    }
}
