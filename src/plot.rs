//! Shared plotting helpers on plotters' bitmap backend: registration of the shipped font
//! (`assets/DejaVuSans.ttf`; plotters is built without system font libraries, so every text
//! draw fails with `FontUnavailable` until [`ensure_fonts`] ran), the house style every figure
//! shares (one palette, a light grid, tick labels without spurious decimals, the legend beside
//! the data rather than over it), and small line, scatter and histogram charts written
//! atomically as PNG (line charts and histograms also as SVG).

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::prelude::*;

/// The font every qsac chart uses, shipped in the repository (license next to it).
pub const FONT_FAMILY: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("drawing {path}: {message}")]
    Draw { path: PathBuf, message: String },
    #[error("writing {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{what}: {reason}")]
    BadData { what: &'static str, reason: String },
}

/// Registers the shipped TTF under [`FONT_FAMILY`] (normal, bold and italic styles all map to
/// it). Idempotent and cheap; call it before any drawing that has text.
pub fn ensure_fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        for style in [
            FontStyle::Normal,
            FontStyle::Bold,
            FontStyle::Italic,
            FontStyle::Oblique,
        ] {
            // The bytes are a valid TTF compiled into the binary; failure is a build error.
            plotters::style::register_font(FONT_FAMILY, style, FONT_BYTES)
                .unwrap_or_else(|_| panic!("assets/DejaVuSans.ttf is not a valid font"));
        }
    });
}

/// Draws into a temporary PNG next to `path` and renames it into place, so a reader never sees
/// a half-written file. `draw` receives the root drawing area.
pub fn write_png_atomic<F>(path: &Path, size: (u32, u32), draw: F) -> Result<(), PlotError>
where
    F: FnOnce(&DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>) -> Result<(), String>,
{
    ensure_fonts();
    // plotters picks the image format from the extension, so the temp name keeps `.png`.
    let tmp = tmp_path(path, "png");
    {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        let drawn = draw(&root).and_then(|_| root.present().map_err(|e| e.to_string()));
        if let Err(message) = drawn {
            let _ = std::fs::remove_file(&tmp);
            return Err(PlotError::Draw {
                path: path.to_path_buf(),
                message,
            });
        }
    }
    std::fs::rename(&tmp, path).map_err(|source| PlotError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// `dir/.name.tmp-<pid>.ext` for `dir/name`.
pub fn tmp_path(path: &Path, ext: &str) -> PathBuf {
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp-{}.{ext}", std::process::id()))
}

fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// Finite range of `values` padded by 5% (a flat range is widened by 1).
fn padded_range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if lo > hi {
        return None;
    }
    let pad = if hi > lo { 0.05 * (hi - lo) } else { 1.0 };
    Some((lo - pad, hi + pad))
}

/// One line of a [`line_chart`], with an optional shaded band `(lower, upper)` per point (for
/// mean +- std learning curves).
pub struct Series<'a> {
    pub label: &'a str,
    pub x: &'a [f64],
    pub y: &'a [f64],
    pub band: Option<(&'a [f64], &'a [f64])>,
}

/// Titles and axis labels of a chart.
pub struct Labels<'a> {
    pub title: &'a str,
    pub x: &'a str,
    pub y: &'a str,
}

/// The one palette of every qsac figure (Tableau 10 without its red, which is reserved for
/// the deterministic benchmark).
pub const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
];

/// The deterministic benchmark's colour, in every figure.
pub const BENCHMARK_COLOR: RGBColor = RGBColor(214, 39, 40);

/// Width of the legend column to the right of the data.
pub const LEGEND_WIDTH: u32 = 250;

/// A tick label: integers without decimals (episodes, counts), others with at most three
/// significant decimals and no trailing zeros.
pub fn tick(v: f64) -> String {
    if (v - v.round()).abs() < 1e-9 * v.abs().max(1.0) {
        return format!("{:.0}", v.round());
    }
    let s = format!("{v:.3}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// The mark a legend entry shows.
#[derive(Clone, Copy, Debug)]
pub enum Mark {
    Line,
    Block,
}

/// Draws a legend into `area` (the column beside the chart): one entry per line, its mark in
/// its colour, wrapped labels.
pub fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    entries: &[(&str, RGBColor, Mark)],
) -> Result<(), String> {
    let font = (FONT_FAMILY, 15).into_font().color(&BLACK);
    let mut y = 60;
    for (label, color, mark) in entries {
        match mark {
            Mark::Line => area
                .draw(&PathElement::new(
                    vec![(8, y + 8), (32, y + 8)],
                    color.stroke_width(3),
                ))
                .map_err(err)?,
            Mark::Block => area
                .draw(&Rectangle::new(
                    [(10, y + 2), (30, y + 14)],
                    color.mix(0.6).filled(),
                ))
                .map_err(err)?,
        }
        for (k, line) in wrap(label, 26).iter().enumerate() {
            area.draw(&Text::new(
                line.clone(),
                (40, y + 18 * k as i32),
                font.clone(),
            ))
            .map_err(err)?;
        }
        y += 18 * wrap(label, 26).len() as i32 + 10;
    }
    Ok(())
}

fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines = vec![String::new()];
    for word in text.split_whitespace() {
        let last = lines.last_mut().expect("one line");
        if !last.is_empty() && last.len() + 1 + word.len() > width {
            lines.push(word.to_string());
        } else {
            if !last.is_empty() {
                last.push(' ');
            }
            last.push_str(word);
        }
    }
    lines
}

/// The house mesh: a light grid, the axis descriptions, tick labels by [`tick`].
pub fn styled_mesh<'a, 'b, DB, X, Y>(
    chart: &'b mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    x_desc: &str,
    y_desc: &str,
) -> Result<(), String>
where
    DB: DrawingBackend,
    X: plotters::coord::ranged1d::Ranged<ValueType = f64>
        + plotters::coord::ranged1d::ValueFormatter<f64>,
    Y: plotters::coord::ranged1d::Ranged<ValueType = f64>
        + plotters::coord::ranged1d::ValueFormatter<f64>,
{
    chart
        .configure_mesh()
        .light_line_style(TRANSPARENT)
        .bold_line_style(BLACK.mix(0.08))
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style((FONT_FAMILY, 14))
        .axis_desc_style((FONT_FAMILY, 16))
        .draw()
        .map_err(err)
}

/// Draws with `draw` into `<stem>.png` and `<stem>.svg`, both atomically.
pub fn write_png_svg_atomic(
    stem: &Path,
    size: (u32, u32),
    draw_png: impl FnOnce(&DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>) -> Result<(), String>,
    draw_svg: impl FnOnce(&DrawingArea<SVGBackend<'_>, plotters::coord::Shift>) -> Result<(), String>,
) -> Result<(), PlotError> {
    write_png_atomic(&stem.with_extension("png"), size, draw_png)?;
    ensure_fonts();
    let svg = stem.with_extension("svg");
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
        draw_svg(&root)
            .and_then(|_| root.present().map_err(err))
            .map_err(|message| PlotError::Draw {
                path: svg.clone(),
                message,
            })?;
    }
    let tmp = tmp_path(&svg, "svg");
    let io = |source| PlotError::Io {
        path: svg.clone(),
        source,
    };
    std::fs::write(&tmp, text).map_err(io)?;
    std::fs::rename(&tmp, &svg).map_err(io)
}

/// Line chart of several series (with optional bands) and a legend, as PNG.
pub fn line_chart(path: &Path, labels: &Labels, series: &[Series]) -> Result<(), PlotError> {
    let ranges = line_chart_ranges(series)?;
    write_png_atomic(path, (900, 600), |root| {
        draw_line_chart(root, labels, series, ranges)
    })
}

/// The same chart as [`line_chart`], written as `<stem>.png` and `<stem>.svg` (both atomically).
pub fn line_chart_png_svg(
    stem: &Path,
    labels: &Labels,
    series: &[Series],
) -> Result<(), PlotError> {
    let ranges = line_chart_ranges(series)?;
    write_png_svg_atomic(
        stem,
        (1100, 600),
        |root| draw_line_chart(root, labels, series, ranges),
        |root| draw_line_chart(root, labels, series, ranges),
    )
}

type Ranges = ((f64, f64), (f64, f64));

/// Checks the series' lengths and returns the padded x and y ranges (bands included).
fn line_chart_ranges(series: &[Series]) -> Result<Ranges, PlotError> {
    for s in series {
        if s.x.len() != s.y.len()
            || s.band
                .is_some_and(|(l, u)| l.len() != s.x.len() || u.len() != s.x.len())
        {
            return Err(PlotError::BadData {
                what: "line_chart",
                reason: format!("series `{}` has mismatched lengths", s.label),
            });
        }
    }
    let xs = series.iter().flat_map(|s| s.x.iter().copied());
    let ys = series.iter().flat_map(|s| {
        s.y.iter().copied().chain(
            s.band
                .into_iter()
                .flat_map(|(l, u)| l.iter().chain(u).copied()),
        )
    });
    match (padded_range(xs), padded_range(ys)) {
        (Some(x), Some(y)) => Ok((x, y)),
        _ => Err(PlotError::BadData {
            what: "line_chart",
            reason: "no finite points".into(),
        }),
    }
}

/// The most points a line is drawn through: about one per pixel of the plot's width. Wide
/// strokes are drawn segment by segment, and segments far shorter than a pixel come out as
/// a broken line, so a long series (5000 episodes) is drawn through every k-th point.
const MAX_DRAWN_POINTS: usize = 800;

/// The indices of a series of `n` points that are drawn: every k-th, and the last.
fn drawn_points(n: usize) -> impl DoubleEndedIterator<Item = usize> + Clone {
    let step = n.div_ceil(MAX_DRAWN_POINTS).max(1);
    let last = n.checked_sub(1).filter(|l| l % step != 0);
    (0..n).step_by(step).chain(last)
}

fn draw_line_chart<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    labels: &Labels,
    series: &[Series],
    ((x0, x1), (y0, y1)): Ranges,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(err)?;
    let (w, _) = root.dim_in_pixel();
    let (main, legend) = root.split_horizontally(w.saturating_sub(LEGEND_WIDTH));
    let mut chart = ChartBuilder::on(&main)
        .caption(labels.title, (FONT_FAMILY, 22))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(64)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    styled_mesh(&mut chart, labels.x, labels.y)?;
    let mut entries = Vec::new();
    let mut k = 0;
    for s in series {
        // The deterministic benchmark has its own colour in every figure.
        let color = if s.label.contains("benchmark") {
            BENCHMARK_COLOR
        } else {
            k += 1;
            PALETTE[(k - 1) % PALETTE.len()]
        };
        let keep = drawn_points(s.x.len());
        if let Some((lo, hi)) = s.band {
            let upper = keep.clone().map(|i| (s.x[i], hi[i]));
            let lower = keep.clone().rev().map(|i| (s.x[i], lo[i]));
            let poly: Vec<(f64, f64)> = upper.chain(lower).collect();
            chart
                .draw_series(std::iter::once(Polygon::new(poly, color.mix(0.18))))
                .map_err(err)?;
        }
        chart
            .draw_series(LineSeries::new(
                keep.map(|i| (s.x[i], s.y[i])),
                color.stroke_width(2),
            ))
            .map_err(err)?;
        entries.push((s.label, color, Mark::Line));
    }
    draw_legend(&legend, &entries)
}

/// A colour for `t` in `[0, 1]` on a viridis-like ramp (dark blue, teal, green, yellow).
pub fn colormap(t: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    } * (STOPS.len() - 1) as f64;
    let i = (t.floor() as usize).min(STOPS.len() - 2);
    let f = t - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let lerp = |x: f64, y: f64| (x + f * (y - x)).round() as u8;
    RGBColor(lerp(a.0, b.0), lerp(a.1, b.1), lerp(a.2, b.2))
}

/// Scatter plot of points `(x[i], y[i])` coloured by `value[i]`, with a colour bar, as PNG
/// (the paper's "return / steps as a function of the target position" figures).
pub fn scatter_colored(
    path: &Path,
    labels: &Labels,
    value_label: &str,
    x: &[f64],
    y: &[f64],
    value: &[f64],
) -> Result<(), PlotError> {
    if x.len() != y.len() || x.len() != value.len() {
        return Err(PlotError::BadData {
            what: "scatter_colored",
            reason: "x, y and value lengths differ".into(),
        });
    }
    let (Some((x0, x1)), Some((y0, y1))) = (
        padded_range(x.iter().copied()),
        padded_range(y.iter().copied()),
    ) else {
        return Err(PlotError::BadData {
            what: "scatter_colored",
            reason: "no finite points".into(),
        });
    };
    let (vmin, vmax) = value
        .iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    let span = if vmax > vmin { vmax - vmin } else { 1.0 };
    write_png_atomic(path, (820, 700), |root| {
        root.fill(&WHITE).map_err(err)?;
        let (main, bar) = root.split_horizontally(700);
        let mut chart = ChartBuilder::on(&main)
            .caption(labels.title, (FONT_FAMILY, 22))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(56)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(err)?;
        styled_mesh(&mut chart, labels.x, labels.y)?;
        chart
            .draw_series(x.iter().zip(y).zip(value).map(|((&px, &py), &v)| {
                Circle::new((px, py), 2, colormap((v - vmin) / span).filled())
            }))
            .map_err(err)?;
        let mut cb = ChartBuilder::on(&bar)
            .margin_top(64)
            .margin_bottom(56)
            .margin_right(8)
            .y_label_area_size(60)
            .caption(value_label, (FONT_FAMILY, 16))
            .build_cartesian_2d(0.0..1.0, vmin..vmin + span)
            .map_err(err)?;
        cb.configure_mesh()
            .disable_x_mesh()
            .disable_x_axis()
            .disable_y_mesh()
            .y_label_style((FONT_FAMILY, 14))
            .draw()
            .map_err(err)?;
        let n = 100;
        cb.draw_series((0..n).map(|k| {
            let a = vmin + span * k as f64 / n as f64;
            let b = vmin + span * (k + 1) as f64 / n as f64;
            Rectangle::new(
                [(0.0, a), (1.0, b)],
                colormap((k as f64 + 0.5) / n as f64).filled(),
            )
        }))
        .map_err(err)?;
        Ok(())
    })
}

/// Histogram of `values` in `bins` equal-width bins, as PNG.
pub fn histogram(
    path: &Path,
    labels: &Labels,
    values: &[f64],
    bins: usize,
) -> Result<(), PlotError> {
    let Some((lo, hi)) = padded_range(values.iter().copied()) else {
        return Err(PlotError::BadData {
            what: "histogram",
            reason: "no finite values".into(),
        });
    };
    let bins = bins.max(1);
    let width = (hi - lo) / bins as f64;
    let mut counts = vec![0u32; bins];
    for v in values.iter().filter(|v| v.is_finite()) {
        counts[(((v - lo) / width) as usize).min(bins - 1)] += 1;
    }
    let top = counts.iter().copied().max().unwrap_or(1).max(1) as f64 * 1.05;
    write_png_atomic(path, (900, 600), |root| {
        root.fill(&WHITE).map_err(err)?;
        let mut chart = ChartBuilder::on(root)
            .caption(labels.title, (FONT_FAMILY, 24))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(64)
            .build_cartesian_2d(lo..hi, 0.0..top)
            .map_err(err)?;
        styled_mesh(&mut chart, labels.x, labels.y)?;
        chart
            .draw_series(counts.iter().enumerate().map(|(i, &c)| {
                let a = lo + width * i as f64;
                Rectangle::new([(a, 0.0), (a + width, c as f64)], PALETTE[0].filled())
            }))
            .map_err(err)?;
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colormap_ends_and_clamps() {
        assert_eq!(colormap(0.0), RGBColor(68, 1, 84));
        assert_eq!(colormap(1.0), RGBColor(253, 231, 37));
        assert_eq!(colormap(-3.0), colormap(0.0));
        assert_eq!(colormap(f64::NAN), colormap(0.0));
    }

    #[test]
    fn charts_write_png_files() {
        let dir = std::env::temp_dir().join(format!("qsac-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let x: Vec<f64> = (0..50).map(|i| i as f64).collect();
        let y: Vec<f64> = x.iter().map(|v| v.sin()).collect();
        let lo: Vec<f64> = y.iter().map(|v| v - 0.2).collect();
        let hi: Vec<f64> = y.iter().map(|v| v + 0.2).collect();
        let labels = Labels {
            title: "t",
            x: "x",
            y: "y",
        };
        let s = [Series {
            label: "sin",
            x: &x,
            y: &y,
            band: Some((&lo, &hi)),
        }];
        line_chart(&dir.join("line.png"), &labels, &s).unwrap();
        scatter_colored(&dir.join("scatter.png"), &labels, "v", &x, &y, &x).unwrap();
        histogram(&dir.join("hist.png"), &labels, &y, 10).unwrap();
        for f in ["line.png", "scatter.png", "hist.png"] {
            let bytes = std::fs::read(dir.join(f)).unwrap();
            assert_eq!(&bytes[1..4], b"PNG", "{f} is a PNG");
        }
        // No temp files left behind.
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 3);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn mismatched_lengths_are_an_error() {
        let labels = Labels {
            title: "t",
            x: "x",
            y: "y",
        };
        let r = scatter_colored(
            Path::new("/nonexistent/x.png"),
            &labels,
            "v",
            &[1.0],
            &[1.0, 2.0],
            &[1.0],
        );
        assert!(matches!(r, Err(PlotError::BadData { .. })));
    }
}
