//! Time-against-error charts (PNG, drawn with plotters): one point per
//! variant, labelled; the Pareto front as a line through its variants,
//! which are drawn filled.
//!
//! Text needs a TrueType font, loaded at run time (plotters' `ab_glyph`
//! backend has none built in): `$PENUMBRA_CHART_FONT` when set, else DejaVu
//! Sans where Debian's `fonts-dejavu-core` puts it. Without one the charts
//! are drawn without any text and [`font_available`] says so; a chart is
//! never worth failing a benchmark for.

use anyhow::{Context, Result};
use plotters::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

/// Where a font is looked for when `$PENUMBRA_CHART_FONT` is not set.
pub const FONT_PATHS: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
];

/// Chart size in pixels.
pub const SIZE: (u32, u32) = (960, 640);

/// One variant on a chart.
#[derive(Debug, Clone)]
pub struct Point {
    /// The variant's label.
    pub label: String,
    /// GPU milliseconds.
    pub ms: f64,
    /// Error (MAE).
    pub error: f64,
    /// Whether it is on the Pareto front.
    pub pareto: bool,
}

/// Loads and registers the font once; whether text can be drawn.
pub fn font_available() -> bool {
    static FONT: OnceLock<bool> = OnceLock::new();
    *FONT.get_or_init(|| {
        let candidates: Vec<String> = match std::env::var("PENUMBRA_CHART_FONT") {
            Ok(path) => vec![path],
            Err(_) => FONT_PATHS.iter().map(|p| p.to_string()).collect(),
        };
        candidates.iter().any(|path| {
            let Ok(bytes) = std::fs::read(path) else {
                return false;
            };
            // plotters keeps fonts for the life of the program.
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok()
        })
    })
}

/// Indices of the points no other point beats on both time and error
/// (at most as slow and as wrong, and better in one), by increasing time.
pub fn pareto_front(points: &[(f64, f64)]) -> Vec<usize> {
    let mut front: Vec<usize> = (0..points.len())
        .filter(|&i| {
            let (t, e) = points[i];
            !points
                .iter()
                .enumerate()
                .any(|(j, &(tj, ej))| j != i && tj <= t && ej <= e && (tj < t || ej < e))
        })
        .collect();
    front.sort_by(|&a, &b| {
        points[a]
            .0
            .total_cmp(&points[b].0)
            .then(points[a].1.total_cmp(&points[b].1))
    });
    front
}

/// Draws `points` into a PNG at `path`, with text when `text` is set.
pub fn draw(
    path: &Path,
    title: &str,
    error_name: &str,
    points: &[Point],
    text: bool,
) -> Result<()> {
    let (w, h) = SIZE;
    let mut buffer = vec![0u8; (w * h * 3) as usize];
    render(&mut buffer, title, error_name, points, text)
        .map_err(|e| anyhow::anyhow!("drawing {}: {e}", path.display()))?;
    image::save_buffer(path, &buffer, w, h, image::ExtendedColorType::Rgb8)
        .with_context(|| format!("writing {}", path.display()))
}

/// Most labels per axis.
const AXIS_LABELS: usize = 10;

/// Decimals that tell apart the labels of an axis spanning `span` with at
/// most `labels` ticks: the ticks are at least `span / labels` apart, and
/// at steps of 1, 2 or 5 times a power of ten, so that many decimals show
/// every step (0.0005 needs four; a fixed three printed 0.004 twice).
fn tick_decimals(span: f64, labels: usize) -> usize {
    let step = span / labels.max(1) as f64;
    if !(step.is_finite() && step > 0.0) {
        return 2;
    }
    (-step.log10()).ceil().max(0.0) as usize
}

fn render(
    buffer: &mut [u8],
    title: &str,
    error_name: &str,
    points: &[Point],
    text: bool,
) -> Result<(), Box<dyn std::error::Error>> {
    let root = BitMapBackend::with_buffer(buffer, SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    let max_ms = points.iter().map(|p| p.ms).fold(0.0, f64::max);
    let max_error = points.iter().map(|p| p.error).fold(0.0, f64::max);
    let x_range = 0.0..(max_ms * 1.2).max(1e-3);
    let y_range = 0.0..(max_error * 1.15).max(1e-4);
    let mut builder = ChartBuilder::on(&root);
    builder.margin(20);
    if text {
        builder
            .caption(title, ("sans-serif", 24))
            .x_label_area_size(48)
            .y_label_area_size(72);
    }
    let x_digits = tick_decimals(x_range.end - x_range.start, AXIS_LABELS);
    let y_digits = tick_decimals(y_range.end - y_range.start, AXIS_LABELS);
    let x_label = |v: &f64| format!("{v:.x_digits$}");
    let y_label = |v: &f64| format!("{v:.y_digits$}");
    let mut chart = builder.build_cartesian_2d(x_range, y_range)?;
    let mut mesh = chart.configure_mesh();
    mesh.light_line_style(RGBColor(235, 235, 235));
    if text {
        mesh.x_desc("GPU time (ms)")
            .y_desc(error_name)
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 17))
            .x_labels(AXIS_LABELS)
            .y_labels(AXIS_LABELS)
            .y_label_formatter(&y_label)
            .x_label_formatter(&x_label);
    }
    mesh.draw()?;
    if !text {
        // No label areas: frame the plot so the axes still show.
        let (xs, ys) = (chart.x_range(), chart.y_range());
        chart.draw_series(std::iter::once(Rectangle::new(
            [(xs.start, ys.start), (xs.end, ys.end)],
            BLACK.stroke_width(1),
        )))?;
    }

    let front_color = RGBColor(200, 40, 40);
    let other_color = RGBColor(40, 90, 170);
    let mut front: Vec<&Point> = points.iter().filter(|p| p.pareto).collect();
    front.sort_by(|a, b| a.ms.total_cmp(&b.ms));
    let line = chart.draw_series(LineSeries::new(
        front.iter().map(|p| (p.ms, p.error)),
        front_color.stroke_width(2),
    ))?;
    if text {
        line.label("Pareto front (filled)").legend(move |(x, y)| {
            PathElement::new(vec![(x, y), (x + 20, y)], front_color.stroke_width(2))
        });
    }
    chart.draw_series(points.iter().map(|p| {
        let style = if p.pareto {
            front_color.filled()
        } else {
            other_color.stroke_width(2)
        };
        Circle::new((p.ms, p.error), if p.pareto { 6 } else { 5 }, style)
    }))?;
    if text {
        // Each label goes where it overlaps no marker and no label placed
        // before it (see `place_labels`), in pixel offsets from its point.
        let pixels: Vec<(i32, i32)> = points
            .iter()
            .map(|p| chart.backend_coord(&(p.ms, p.error)))
            .collect();
        let font = ("sans-serif", 14).into_font();
        let sizes: Vec<(i32, i32)> = points
            .iter()
            .map(|p| {
                font.box_size(&p.label)
                    .map(|(w, h)| (w as i32, h as i32))
                    .unwrap_or((8 * p.label.len() as i32, 14))
            })
            .collect();
        let (x0, x1) = chart.plotting_area().get_pixel_range();
        let offsets = place_labels(&pixels, &sizes, (x0.start, x0.end, x1.start, x1.end));
        chart.draw_series(points.iter().zip(offsets).map(|(p, offset)| {
            EmptyElement::at((p.ms, p.error))
                + Text::new(p.label.clone(), offset, font.clone().color(&BLACK))
        }))?;
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
    }
    root.present()?;
    Ok(())
}

/// Offsets (label's top-left corner from its point, pixels) that keep
/// labels of `sizes` clear of every point's marker, of each other and of
/// the edges of `area` (x0, x1, y0, y1): the first free spot of a list
/// of candidates around each point (right, above, below, left, then
/// farther out), else the least overlapping one. Points are placed left
/// to right.
pub fn place_labels(
    points: &[(i32, i32)],
    sizes: &[(i32, i32)],
    area: (i32, i32, i32, i32),
) -> Vec<(i32, i32)> {
    type Rect = (i32, i32, i32, i32);
    let overlap = |a: Rect, b: Rect| -> i64 {
        let w = (a.2.min(b.2) - a.0.max(b.0)).max(0);
        let h = (a.3.min(b.3) - a.1.max(b.1)).max(0);
        i64::from(w) * i64::from(h)
    };
    const MARKER: i32 = 7;
    let markers: Vec<Rect> = points
        .iter()
        .map(|&(x, y)| (x - MARKER, y - MARKER, x + MARKER, y + MARKER))
        .collect();
    let mut order: Vec<usize> = (0..points.len()).collect();
    order.sort_by_key(|&i| (points[i].0, points[i].1));
    let mut placed: Vec<Rect> = Vec::new();
    let mut offsets = vec![(0, 0); points.len()];
    for i in order {
        let (x, y) = points[i];
        let (w, h) = sizes[i];
        let gap = MARKER + 2;
        let mut candidates = vec![
            (gap, -h / 2),
            (gap / 2, -h - gap / 2),
            (gap / 2, gap / 2),
            (-w - gap, -h / 2),
            (-w - gap / 2, -h - gap / 2),
            (-w - gap / 2, gap / 2),
            (-w / 2, -h - gap),
            (-w / 2, gap),
        ];
        for step in 1..=3 {
            let d = step * (h + 2);
            candidates.extend([
                (gap, -h / 2 - d),
                (gap, -h / 2 + d),
                (-w - gap, -h / 2 - d),
                (-w - gap, -h / 2 + d),
            ]);
        }
        let cost = |&(dx, dy): &(i32, i32)| -> i64 {
            let r = (x + dx, y + dy, x + dx + w, y + dy + h);
            let outside =
                i64::from(w) * i64::from(h) - overlap(r, (area.0, area.2, area.1, area.3));
            let hidden: i64 = placed.iter().chain(&markers).map(|&o| overlap(r, o)).sum();
            hidden + 4 * outside
        };
        let best = candidates
            .iter()
            .find(|c| cost(c) == 0)
            .or_else(|| candidates.iter().min_by_key(|c| cost(c)))
            .copied()
            .unwrap_or((gap, -h / 2));
        placed.push((x + best.0, y + best.1, x + best.0 + w, y + best.1 + h));
        offsets[i] = best;
    }
    offsets
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Ticks at a 1-2-5 step of at least `span / labels` (as plotters picks
    /// them) print as distinct labels, for spans from 1e-4 to 1e3.
    #[test]
    fn tick_labels_are_distinct() {
        for exponent in -4..=3 {
            for mantissa in [1.0, 1.15, 2.3, 3.45, 5.75, 8.05] {
                let span = mantissa * 10f64.powi(exponent);
                let digits = tick_decimals(span, AXIS_LABELS);
                let least = span / AXIS_LABELS as f64;
                let power = 10f64.powf(least.log10().floor());
                let step = [1.0, 2.0, 5.0, 10.0]
                    .iter()
                    .map(|m| m * power)
                    .find(|&s| s >= least)
                    .unwrap();
                let labels: Vec<String> = (0..=AXIS_LABELS)
                    .map(|i| i as f64 * step)
                    .take_while(|&v| v <= span)
                    .map(|v| format!("{v:.digits$}"))
                    .collect();
                let mut unique = labels.clone();
                unique.dedup();
                assert_eq!(unique, labels, "span {span}: {digits} digits");
            }
        }
        // The reported case: an error axis of 0.0046 printed 0.004 twice.
        assert_eq!(tick_decimals(0.0046, AXIS_LABELS), 4);
    }

    #[test]
    fn pareto_front_keeps_undominated_points() {
        // (time, error)
        let points = [
            (1.0, 0.5),
            (2.0, 0.2),
            (2.5, 0.3),
            (3.0, 0.1),
            (0.5, 0.9),
            (3.0, 0.1),
        ];
        let front = pareto_front(&points);
        // (2.5, 0.3) is beaten by (2.0, 0.2); equal points both stay.
        assert_eq!(front, vec![4, 0, 1, 3, 5]);
        assert!(pareto_front(&[]).is_empty());
    }

    #[test]
    fn labels_of_close_points_do_not_overlap() {
        let points = [(100, 100), (104, 103), (300, 300), (100, 120)];
        let sizes = [(60, 14), (40, 14), (30, 14), (50, 14)];
        let offsets = place_labels(&points, &sizes, (0, 800, 0, 600));
        let rects: Vec<(i32, i32, i32, i32)> = (0..4)
            .map(|i| {
                let (x, y) = (points[i].0 + offsets[i].0, points[i].1 + offsets[i].1);
                (x, y, x + sizes[i].0, y + sizes[i].1)
            })
            .collect();
        for a in 0..4 {
            for b in a + 1..4 {
                let (ra, rb) = (rects[a], rects[b]);
                let apart = ra.2 <= rb.0 || rb.2 <= ra.0 || ra.3 <= rb.1 || rb.3 <= ra.1;
                assert!(apart, "labels {a} and {b} overlap: {ra:?} {rb:?}");
            }
        }
    }

    #[test]
    fn draws_with_and_without_text() {
        let dir = std::env::temp_dir().join(format!("penumbra-charts-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let points = vec![
            Point {
                label: "hard".into(),
                ms: 0.5,
                error: 0.1,
                pareto: true,
            },
            Point {
                label: "hw2x2".into(),
                ms: 0.6,
                error: 0.05,
                pareto: true,
            },
            Point {
                label: "grid7".into(),
                ms: 2.0,
                error: 0.07,
                pareto: false,
            },
        ];
        let mut runs = vec![false];
        if font_available() {
            runs.push(true);
        }
        for text in runs {
            let path = dir.join(format!("chart-{text}.png"));
            draw(&path, "test", "MAE", &points, text).unwrap();
            let img = image::open(&path).unwrap();
            assert_eq!((img.width(), img.height()), SIZE);
        }
        // A single point or all-zero errors still give a valid range.
        let one = [Point {
            label: "x".into(),
            ms: 0.0,
            error: 0.0,
            pareto: true,
        }];
        draw(&dir.join("one.png"), "one", "MAE", &one, false).unwrap();
        std::fs::remove_dir_all(&dir).ok();
    }
}
