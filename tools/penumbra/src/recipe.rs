//! Recipes on the command line (`penumbra_passes::recipe` holds the format):
//!
//! - `penumbra render --recipe FILE [--out PNG]` renders every view of the
//!   recipe. Everything a capture depends on is in the recipe, so every
//!   other render option is refused with it (only `--out` and the global
//!   options remain): a command line that silently overrode part of a
//!   recipe would no longer reproduce it. One view is written to `--out`;
//!   several to `--out`'s name with the view appended (`shot.png` becomes
//!   `shot-lit.png`, `shot-ao.png`, ...).
//! - `penumbra render ... --save-recipe FILE` renders as usual and then
//!   writes the recipe of the command line (scene, `--camera`, `--frames`,
//!   size, every setting, `--view`). It is written after the render, so a
//!   recipe exists only for a command line that works, with the PNG it
//!   makes beside it (a golden for `penumbra regress`).
//! - The viewer saves recipes of its current camera and settings (`view.rs`).

use anyhow::{bail, Context, Result};
use penumbra_device::{DeviceOptions, Gpu};
use penumbra_passes::recipe::{
    render_recipe_with, scene_reference, Recipe, RecipeCamera, RecipeView, ViewCapture,
};
use penumbra_passes::{RenderSettings, Renderer};
use std::path::{Path, PathBuf};

/// The recipe of a command line: `scene` as given (a built-in name or a
/// path from the working folder), the scene's camera `camera`, `frames`
/// frames, and `settings` (whose debug view becomes the one view).
pub fn command_line_recipe(
    recipe_path: &Path,
    scene: &str,
    camera: usize,
    frames: u32,
    settings: &RenderSettings,
) -> Recipe {
    let mut recipe = Recipe::new(
        scene_reference(scene, recipe_path),
        RecipeCamera::Index(camera),
        settings.clone(),
        vec![RecipeView::from_debug_view(settings.debug_view)],
    );
    recipe.frames = frames;
    recipe
}

/// Writes `recipe` to `path` and says so.
pub fn save(recipe: &Recipe, path: &Path, quiet: bool) -> Result<()> {
    recipe.save(path)?;
    if !quiet {
        eprintln!("penumbra: wrote the recipe {}", path.display());
    }
    Ok(())
}

/// Where view `view` of a recipe with `views` views is written: `out`
/// itself for one view, else `out` with `-<view>` before its extension.
pub fn view_output(out: &Path, view: &str, views: usize) -> PathBuf {
    if views == 1 {
        return out.to_path_buf();
    }
    let stem = out.file_stem().unwrap_or_default().to_string_lossy();
    let name = match out.extension() {
        Some(ext) => format!("{stem}-{view}.{}", ext.to_string_lossy()),
        None => format!("{stem}-{view}"),
    };
    out.with_file_name(name)
}

/// Writes one capture as an RGBA8 PNG.
pub fn write_png(path: &Path, capture: &ViewCapture) -> Result<()> {
    image::save_buffer(
        path,
        &capture.rgba,
        capture.width,
        capture.height,
        image::ExtendedColorType::Rgba8,
    )
    .with_context(|| format!("writing {}", path.display()))
}

/// Fails on any validation message the device logged.
pub fn check_validation(gpu: &Gpu, what: &str) -> Result<()> {
    let messages = gpu.validation_log().messages();
    if !messages.is_empty() {
        for m in &messages {
            eprintln!("penumbra: validation: {}", m.text);
        }
        bail!("{} validation message(s) {what}", messages.len());
    }
    Ok(())
}

/// `penumbra render --recipe FILE --out PNG`.
pub fn render(
    options: &DeviceOptions,
    path: &Path,
    out: &Path,
    progress: &crate::progress::Progress,
) -> Result<()> {
    let start = std::time::Instant::now();
    let recipe = Recipe::load(path)?;
    // Every output is checked before the device exists.
    let outputs: Vec<PathBuf> = recipe
        .views
        .iter()
        .map(|v| view_output(out, &v.name(), recipe.views.len()))
        .collect();
    for output in &outputs {
        crate::check_png_path("--out", output)?;
    }
    let dir = path.parent().unwrap_or(Path::new(""));
    let (scene, _) = recipe.scene_and_camera(dir)?;
    for warning in &scene.warnings {
        eprintln!("penumbra: warning: {warning}");
    }
    let gpu = Gpu::new(options).context("creating the Vulkan device")?;
    let mut renderer = Renderer::new_with_progress(&gpu, &scene, progress.hook())
        .context("preparing the renderer")?;
    // Every view's pipelines now, so the progress covers them.
    for view in &recipe.views {
        renderer
            .prepare(&recipe.view_settings(*view))
            .with_context(|| format!("{}: view `{view}`", recipe.file_name()))?;
    }
    renderer.set_progress(None);
    progress.first_frame();
    let captures = render_recipe_with(&mut renderer, &scene, &recipe)?;
    progress.finish();
    renderer.finish()?;
    for (capture, output) in captures.iter().zip(&outputs) {
        write_png(output, capture)?;
        if progress.mode() != crate::progress::Mode::Quiet {
            eprintln!(
                "penumbra: wrote {} ({}x{}, view {}, recipe {})",
                output.display(),
                capture.width,
                capture.height,
                capture.view,
                path.display()
            );
        }
    }
    if progress.mode() != crate::progress::Mode::Quiet {
        eprintln!(
            "penumbra: rendered {} view(s) of `{}` in {:.0} ms",
            captures.len(),
            recipe.scene,
            start.elapsed().as_secs_f64() * 1e3
        );
    }
    check_validation(&gpu, "during the render")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn several_views_get_their_names_appended() {
        let out = Path::new("shots/bench.png");
        assert_eq!(view_output(out, "lit", 1), out);
        assert_eq!(
            view_output(out, "visibility0", 2),
            Path::new("shots/bench-visibility0.png")
        );
        assert_eq!(view_output(Path::new("x"), "ao", 3), Path::new("x-ao"));
    }
}
