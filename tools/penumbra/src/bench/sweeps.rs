//! The stability sweeps of the report: the curves the test suite recorded
//! ([`penumbra_reference::Sweep`], written by `./penumbra.sh test` to
//! `target/sweeps`), drawn one figure each (plotters, like [`super::charts`])
//! with the test's threshold as a dashed line, and listed in `report.md`.

use super::charts::SIZE;
use anyhow::{Context, Result};
use penumbra_reference::Sweep;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;
use std::fmt::Write as _;
use std::ops::Range;
use std::path::Path;

/// Line colours, cycled over a sweep's series (paler on each pass).
const PALETTE: [RGBColor; 8] = [
    RGBColor(40, 90, 170),
    RGBColor(200, 40, 40),
    RGBColor(40, 150, 70),
    RGBColor(230, 140, 20),
    RGBColor(130, 60, 170),
    RGBColor(30, 160, 170),
    RGBColor(120, 120, 120),
    RGBColor(190, 90, 150),
];

/// The PNG file name of a sweep's figure.
pub fn figure_name(sweep: &Sweep) -> String {
    let stem: String = sweep
        .name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("sweep-{stem}.png")
}

/// Draws `sweep` into a PNG at `path`, with text when `text` is set.
pub fn draw(path: &Path, sweep: &Sweep, text: bool) -> Result<()> {
    let (w, h) = SIZE;
    let mut buffer = vec![0u8; (w * h * 3) as usize];
    let points = sweep.series.iter().flat_map(|s| s.points.iter());
    let (mut x, mut y) = (
        (f64::INFINITY, f64::NEG_INFINITY),
        (f64::INFINITY, f64::NEG_INFINITY),
    );
    for p in points.filter(|p| p[0].is_finite() && p[1].is_finite()) {
        x = (x.0.min(p[0]), x.1.max(p[0]));
        y = (y.0.min(p[1]), y.1.max(p[1]));
    }
    if !x.0.is_finite() {
        anyhow::bail!("sweep `{}` has no finite point", sweep.name);
    }
    if let Some(t) = sweep.threshold {
        y = (y.0.min(t), y.1.max(t));
    }
    let pad = ((y.1 - y.0) * 0.08).max(1e-3);
    let y_range = (y.0 - pad).min(0.0f64.max(y.0 - pad))..y.1 + pad;
    let result = if sweep.log_x && x.0 > 0.0 {
        let x_range = (x.0 / 1.3..x.1 * 1.3).log_scale();
        render(&mut buffer, sweep, x_range, y_range, text)
    } else {
        let xpad = ((x.1 - x.0) * 0.05).max(1e-3);
        render(&mut buffer, sweep, x.0 - xpad..x.1 + xpad, y_range, text)
    };
    result.map_err(|e| anyhow::anyhow!("drawing {}: {e}", path.display()))?;
    image::save_buffer(path, &buffer, w, h, image::ExtendedColorType::Rgb8)
        .with_context(|| format!("writing {}", path.display()))
}

fn render<X>(
    buffer: &mut [u8],
    sweep: &Sweep,
    x_range: X,
    y_range: Range<f64>,
    text: bool,
) -> Result<(), Box<dyn std::error::Error>>
where
    X: AsRangedCoord<Value = f64>,
    X::CoordDescType: ValueFormatter<f64>,
{
    let root = BitMapBackend::with_buffer(buffer, SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    let mut builder = ChartBuilder::on(&root);
    builder.margin(20);
    if text {
        builder
            .caption(&sweep.title, ("sans-serif", 20))
            .x_label_area_size(48)
            .y_label_area_size(72);
    }
    let mut chart = builder.build_cartesian_2d(x_range, y_range.clone())?;
    let mut mesh = chart.configure_mesh();
    mesh.light_line_style(RGBColor(235, 235, 235));
    if text {
        mesh.x_desc(sweep.x_label.as_str())
            .y_desc(sweep.y_label.as_str())
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 16));
    }
    mesh.draw()?;
    let (x0, x1) = {
        let xs: Vec<f64> = sweep
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p[0]))
            .collect();
        (
            xs.iter().copied().fold(f64::INFINITY, f64::min),
            xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        )
    };
    if let Some(t) = sweep.threshold {
        let limit = chart.draw_series(DashedLineSeries::new(
            [(x0, t), (x1, t)],
            8,
            6,
            BLACK.stroke_width(1),
        ))?;
        if text {
            limit.label(format!("test limit {t}")).legend(|(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(1))
            });
        }
    }
    for (i, series) in sweep.series.iter().enumerate() {
        // Past the palette, the colours come again paler, so every series
        // stays told apart in the legend.
        let cycle = i / PALETTE.len();
        let color = PALETTE[i % PALETTE.len()].mix(1.0 / (1.0 + cycle as f64));
        let points: Vec<(f64, f64)> = series.points.iter().map(|p| (p[0], p[1])).collect();
        let line = chart.draw_series(LineSeries::new(
            points.iter().copied(),
            color.stroke_width(2),
        ))?;
        if text {
            line.label(series.label.as_str()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
        }
        chart.draw_series(points.iter().map(|&p| Circle::new(p, 3, color.filled())))?;
    }
    if text {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
    }
    root.present()?;
    Ok(())
}

/// Reads every sweep in `dir`, draws each into `charts` and returns the
/// report's "Stability sweeps" section (figures, and per sweep a table of
/// its points). A figure that cannot be drawn is noted in the section.
pub fn section(dir: &Path, charts: &Path, text: bool) -> Result<String> {
    let sweeps =
        Sweep::read_dir(dir).with_context(|| format!("reading the sweeps in {}", dir.display()))?;
    std::fs::create_dir_all(charts).with_context(|| format!("creating {}", charts.display()))?;
    let mut md = String::new();
    let _ = writeln!(md, "\n## Stability sweeps\n");
    let _ = writeln!(
        md,
        "Recorded by the test suite (`./penumbra.sh test`) in `{}`; each figure is one test, its dashed line the limit the test asserts.\n",
        dir.display()
    );
    if sweeps.is_empty() {
        let _ = writeln!(md, "No sweep was found: run the tests first.");
    }
    for sweep in &sweeps {
        let file = figure_name(sweep);
        let _ = writeln!(md, "### {}\n", sweep.title);
        match draw(&charts.join(&file), sweep, text) {
            Ok(()) => {
                let _ = writeln!(md, "![{}](charts/{file})\n", sweep.title);
            }
            Err(e) => {
                let _ = writeln!(md, "(figure not drawn: {e:#})\n");
            }
        }
        let _ = writeln!(md, "| series | {} | {} |", sweep.x_label, sweep.y_label);
        let _ = writeln!(md, "|---|---:|---:|");
        for series in &sweep.series {
            for p in &series.points {
                let _ = writeln!(md, "| {} | {} | {:.4} |", series.label, p[0], p[1]);
            }
        }
        md.push('\n');
    }
    Ok(md)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sections_draw_every_sweep_and_name_bad_files() {
        let root =
            std::env::temp_dir().join(format!("penumbra-sweep-section-{}", std::process::id()));
        let (dir, charts) = (root.join("sweeps"), root.join("charts"));
        let _ = std::fs::remove_dir_all(&root);
        let mut linear = Sweep::new("acne", "Acne", "elevation", "acne (%)").with_threshold(0.5);
        linear.push("auto", 2.0, 0.1);
        linear.push("auto", 88.0, 0.0);
        linear.push("constant", 2.0, 43.0);
        let mut log = Sweep::new("near-far", "Near/far", "ratio", "wrong (%)").with_log_x();
        log.push("auto", 1e2, 0.0);
        log.push("auto", 1e6, 71.0);
        linear.write(&dir).unwrap();
        log.write(&dir).unwrap();
        let md = section(&dir, &charts, false).unwrap();
        for needle in [
            "charts/sweep-acne.png",
            "charts/sweep-near-far.png",
            "| constant | 2 | 43.0000 |",
        ] {
            assert!(md.contains(needle), "{needle} missing:\n{md}");
        }
        for file in ["sweep-acne.png", "sweep-near-far.png"] {
            let img = image::open(charts.join(file)).unwrap();
            assert_eq!((img.width(), img.height()), SIZE);
        }
        std::fs::write(dir.join("bad.json"), "[").unwrap();
        let e = format!("{:#}", section(&dir, &charts, false).unwrap_err());
        assert!(e.contains("bad.json"), "{e}");
        let _ = std::fs::remove_dir_all(&root);
    }
}
