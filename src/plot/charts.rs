//! The charts: line charts (per-point bands, a shaded [`HBand`], linear or log axes), the
//! coloured scatter with its colour bar, and histograms (one set filled, several as
//! outlines), each as PNG and SVG through [`super::write_png_svg_atomic`].

use std::path::Path;

use plotters::coord::Shift;
use plotters::coord::ranged1d::ValueFormatter;
use plotters::prelude::*;

use super::axes::{Scale, scaled_mesh, styled_mesh, tick};
use super::legend::{along, draw_boxed_legend, emptiest_corner, legend_box_size};
use super::{
    BENCHMARK_COLOR, FONT_FAMILY, Labels, PlotError, entry_colors, err, write_png_svg_atomic,
};

/// A horizontal band across the whole plot: the region a reader must judge (the solved band
/// `[mu - sigma, mu]` of a learning curve). Drawn shaded under the data, always in range.
#[derive(Clone, Copy, Debug)]
pub struct HBand<'a> {
    /// Legend entry of the band.
    pub label: &'a str,
    /// Lower edge, in data units.
    pub lo: f64,
    /// Upper edge, in data units.
    pub hi: f64,
}

/// How a line chart is drawn beyond its data: the axes' scales and an optional band.
#[derive(Clone, Copy, Debug, Default)]
pub struct ChartStyle<'a> {
    /// Scale of the x axis.
    pub x: Scale,
    /// Scale of the y axis.
    pub y: Scale,
    /// A shaded horizontal band, if any.
    pub band: Option<HBand<'a>>,
}

/// One line of a line chart, with an optional shaded band `(lower, upper)` per point (for
/// mean ± std learning curves).
pub struct Series<'a> {
    /// Legend entry.
    pub label: &'a str,
    /// x values.
    pub x: &'a [f64],
    /// y values, one per x.
    pub y: &'a [f64],
    /// Per point, the band's `(lower, upper)` edges.
    pub band: Option<(&'a [f64], &'a [f64])>,
}

/// The size of every line chart and histogram.
const CHART_SIZE: (u32, u32) = (900, 600);

/// Line chart of several series (with optional bands), linear axes, as `<stem>.png` and
/// `<stem>.svg` (both atomically; `stem` may carry an extension, which is replaced).
pub fn line_chart_png_svg(
    stem: &Path,
    labels: &Labels,
    series: &[Series],
) -> Result<(), PlotError> {
    line_chart_styled(stem, labels, series, &ChartStyle::default())
}

/// [`line_chart_png_svg`] with the axes' scales and a shaded band of `style`.
pub fn line_chart_styled(
    stem: &Path,
    labels: &Labels,
    series: &[Series],
    style: &ChartStyle,
) -> Result<(), PlotError> {
    let ranges = line_chart_ranges(series, style)?;
    let chart = LineChart {
        labels,
        series,
        style,
        ranges,
    };
    write_png_svg_atomic(
        &stem.with_extension(""),
        CHART_SIZE,
        |root| chart.draw(root),
        |root| chart.draw(root),
    )
}

type Ranges = ((f64, f64), (f64, f64));

/// Checks the series' lengths and returns the padded x and y ranges (bands included, the
/// style's band too).
fn line_chart_ranges(series: &[Series], style: &ChartStyle) -> Result<Ranges, PlotError> {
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
    let band = style.band.into_iter().flat_map(|b| [b.lo, b.hi]);
    match (
        style.x.padded_range(xs),
        style.y.padded_range(ys.chain(band)),
    ) {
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

/// What a line chart draws, on either backend and any pair of scales.
struct LineChart<'a> {
    labels: &'a Labels<'a>,
    series: &'a [Series<'a>],
    style: &'a ChartStyle<'a>,
    ranges: Ranges,
}

impl LineChart<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        root.fill(&WHITE).map_err(err)?;
        let ((x0, x1), (y0, y1)) = self.ranges;
        let mut builder = ChartBuilder::on(root);
        builder
            .caption(self.labels.title, (FONT_FAMILY, 22))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(64);
        match (self.style.x, self.style.y) {
            (Scale::Linear, Scale::Linear) => {
                self.draw_on(builder.build_cartesian_2d(x0..x1, y0..y1).map_err(err)?)
            }
            (Scale::Log, Scale::Linear) => self.draw_on(
                builder
                    .build_cartesian_2d((x0..x1).log_scale(), y0..y1)
                    .map_err(err)?,
            ),
            (Scale::Linear, Scale::Log) => self.draw_on(
                builder
                    .build_cartesian_2d(x0..x1, (y0..y1).log_scale())
                    .map_err(err)?,
            ),
            (Scale::Log, Scale::Log) => self.draw_on(
                builder
                    .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())
                    .map_err(err)?,
            ),
        }
    }

    fn draw_on<'a, DB, X, Y>(
        &self,
        mut chart: ChartContext<'a, DB, Cartesian2d<X, Y>>,
    ) -> Result<(), String>
    where
        DB: DrawingBackend + 'a,
        X: Ranged<ValueType = f64> + ValueFormatter<f64>,
        Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
    {
        let (xs, ys) = (self.style.x, self.style.y);
        let ((x0, x1), (y0, y1)) = self.ranges;
        scaled_mesh(&mut chart, self.labels.x, self.labels.y, (xs, ys))?;
        // What the legend must not cover, in fractions of the plot.
        let mut occupied = Vec::new();
        let frac = |x: f64, y: f64| (xs.fraction(x, (x0, x1)), ys.fraction(y, (y0, y1)));
        let mut legend = Vec::new();
        if let Some(band) = self.style.band {
            let color = BENCHMARK_COLOR;
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(x0, band.lo.max(y0)), (x1, band.hi.min(y1))],
                    color.mix(0.12).filled(),
                )))
                .map_err(err)?
                .label(band.label)
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 6), (x + 22, y + 6)], color.mix(0.3).filled())
                });
            let (_, b0) = frac(x0, band.lo.max(y0));
            let (_, b1) = frac(x0, band.hi.min(y1));
            // Weighted: the band is what the reader must see.
            occupied.push((0.0, 1.0, b0, b1, 1000.0));
            legend.push(band.label);
        }
        let colors = entry_colors(self.series.iter().map(|s| s.label));
        for (s, &color) in self.series.iter().zip(&colors) {
            let keep: Vec<usize> = drawn_points(s.x.len())
                .filter(|&i| xs.admits(s.x[i]) && ys.admits(s.y[i]))
                .collect();
            if let Some((lo, hi)) = s.band {
                // Band edges outside a log axis are clamped to it, not dropped.
                let clamp = |v: f64| if ys.admits(v) { v.clamp(y0, y1) } else { y0 };
                let upper = keep.iter().map(|&i| (s.x[i], clamp(hi[i])));
                let lower = keep.iter().rev().map(|&i| (s.x[i], clamp(lo[i])));
                let poly: Vec<(f64, f64)> = upper.chain(lower).collect();
                let edge: Vec<(f64, f64)> = poly.iter().map(|&(x, y)| frac(x, y)).collect();
                along(&edge, 0.5, &mut occupied);
                chart
                    .draw_series(std::iter::once(Polygon::new(poly, color.mix(0.18))))
                    .map_err(err)?;
            }
            let line: Vec<(f64, f64)> = keep.iter().map(|&i| (s.x[i], s.y[i])).collect();
            let pts: Vec<(f64, f64)> = line.iter().map(|&(x, y)| frac(x, y)).collect();
            along(&pts, 1.0, &mut occupied);
            chart
                .draw_series(LineSeries::new(line, color.stroke_width(2)))
                .map_err(err)?
                .label(s.label)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 22, y)], color.stroke_width(3))
                });
            legend.push(s.label);
        }
        let plot_px = chart.plotting_area().dim_in_pixel();
        let corner = emptiest_corner(&occupied, legend_box_size(legend.into_iter(), plot_px));
        draw_boxed_legend(&mut chart, corner)
    }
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

/// Scatter plot of points `(x[i], y[i])` coloured by `value[i]`, with a colour bar, as
/// `path` (PNG) and the same name with `.svg` (the paper's "return / steps as a function of
/// the target position" figures).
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
    let (Some(xr), Some(yr)) = (
        Scale::Linear.padded_range(x.iter().copied()),
        Scale::Linear.padded_range(y.iter().copied()),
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
    let scatter = Scatter {
        labels,
        value_label,
        points: (x, y, value),
        ranges: (xr, yr),
        values: (vmin, span),
    };
    write_png_svg_atomic(
        &path.with_extension(""),
        (820, 700),
        |root| scatter.draw(root),
        |root| scatter.draw(root),
    )
}

/// What [`scatter_colored`] draws, on either backend.
struct Scatter<'a> {
    labels: &'a Labels<'a>,
    value_label: &'a str,
    points: (&'a [f64], &'a [f64], &'a [f64]),
    ranges: Ranges,
    /// The colour bar's lowest value and span.
    values: (f64, f64),
}

impl Scatter<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let ((x0, x1), (y0, y1)) = self.ranges;
        let (vmin, span) = self.values;
        let (x, y, value) = self.points;
        root.fill(&WHITE).map_err(err)?;
        let (main, bar) = root.split_horizontally(700);
        let mut chart = ChartBuilder::on(&main)
            .caption(self.labels.title, (FONT_FAMILY, 22))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(56)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(err)?;
        styled_mesh(&mut chart, self.labels.x, self.labels.y)?;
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
            .caption(self.value_label, (FONT_FAMILY, 16))
            .build_cartesian_2d(0.0..1.0, vmin..vmin + span)
            .map_err(err)?;
        cb.configure_mesh()
            .disable_x_mesh()
            .disable_x_axis()
            .disable_y_mesh()
            .y_label_formatter(&|v| tick(*v))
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
    }
}

/// Counts of `values` in `bins` equal-width bins over `(lo, hi)`, each divided by `per`
/// (1 for counts, the number of values for fractions). Values outside the range or not
/// finite are not counted.
pub fn bin_counts(values: &[f64], (lo, hi): (f64, f64), bins: usize, per: f64) -> Vec<f64> {
    let bins = bins.max(1);
    let width = (hi - lo) / bins as f64;
    let mut counts = vec![0.0; bins];
    for v in values
        .iter()
        .filter(|v| v.is_finite() && **v >= lo && **v <= hi)
    {
        counts[(((v - lo) / width) as usize).min(bins - 1)] += 1.0 / per;
    }
    counts
}

/// Histograms over common bins, on either backend: one set filled, several as outlines (so
/// where they overlap each stays readable), with a boxed legend where there are labels.
pub struct Histograms<'a> {
    /// Title and axis labels.
    pub labels: &'a Labels<'a>,
    /// `(lo, hi)` of the bins.
    pub range: (f64, f64),
    /// Per set: its label (empty: no legend entry) and its bin heights.
    pub sets: Vec<(&'a str, Vec<f64>)>,
}

impl Histograms<'_> {
    /// Draw the histograms onto `root` (white background first); the error is the backend's
    /// message.
    pub fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        root.fill(&WHITE).map_err(err)?;
        let (lo, hi) = self.range;
        let top = self
            .sets
            .iter()
            .flat_map(|(_, c)| c.iter())
            .fold(0.0f64, |a, &b| a.max(b));
        let top = if top > 0.0 { top * 1.1 } else { 1.0 };
        let mut chart = ChartBuilder::on(root)
            .caption(self.labels.title, (FONT_FAMILY, 22))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(64)
            .build_cartesian_2d(lo..hi, 0.0..top)
            .map_err(err)?;
        styled_mesh(&mut chart, self.labels.x, self.labels.y)?;
        let colors = entry_colors(self.sets.iter().map(|(l, _)| *l));
        let outlines = self.sets.len() > 1;
        let mut occupied = Vec::new();
        let mut legend = Vec::new();
        for ((label, counts), &color) in self.sets.iter().zip(&colors) {
            let width = (hi - lo) / counts.len().max(1) as f64;
            for (i, &h) in counts.iter().enumerate() {
                let a = (i as f64 * width) / (hi - lo);
                occupied.push((a, a + width / (hi - lo), 0.0, h / top, 1.0));
            }
            let anno = if outlines {
                // A step outline: up and across each bin, back down at the end.
                let mut path = vec![(lo, 0.0)];
                for (i, &h) in counts.iter().enumerate() {
                    let a = lo + width * i as f64;
                    path.push((a, h));
                    path.push((a + width, h));
                }
                path.push((hi, 0.0));
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        path,
                        color.stroke_width(2),
                    )))
                    .map_err(err)?
            } else {
                chart
                    .draw_series(counts.iter().enumerate().map(|(i, &h)| {
                        let a = lo + width * i as f64;
                        Rectangle::new([(a, 0.0), (a + width, h)], color.mix(0.75).filled())
                    }))
                    .map_err(err)?
            };
            if label.is_empty() {
                continue;
            }
            anno.label(*label);
            if outlines {
                anno.legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 22, y)], color.stroke_width(3))
                });
            } else {
                anno.legend(move |(x, y)| {
                    Rectangle::new([(x, y - 6), (x + 22, y + 6)], color.mix(0.75).filled())
                });
            }
            legend.push(*label);
        }
        if legend.is_empty() {
            return Ok(());
        }
        let plot_px = chart.plotting_area().dim_in_pixel();
        let corner = emptiest_corner(&occupied, legend_box_size(legend.into_iter(), plot_px));
        draw_boxed_legend(&mut chart, corner)
    }
}

/// Histogram of `values` in `bins` equal-width bins, as `path` (PNG) and the same name with
/// `.svg`.
pub fn histogram(
    path: &Path,
    labels: &Labels,
    values: &[f64],
    bins: usize,
) -> Result<(), PlotError> {
    let Some(range) = Scale::Linear.padded_range(values.iter().copied()) else {
        return Err(PlotError::BadData {
            what: "histogram",
            reason: "no finite values".into(),
        });
    };
    let hist = Histograms {
        labels,
        range,
        sets: vec![("", bin_counts(values, range, bins, 1.0))],
    };
    write_png_svg_atomic(
        &path.with_extension(""),
        CHART_SIZE,
        |root| hist.draw(root),
        |root| hist.draw(root),
    )
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use super::*;

    fn tmp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("qsac-plot-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    const LABELS: Labels = Labels {
        title: "t",
        x: "x",
        y: "y",
    };

    #[test]
    fn colormap_ends_and_clamps() {
        assert_eq!(colormap(0.0), RGBColor(68, 1, 84));
        assert_eq!(colormap(1.0), RGBColor(253, 231, 37));
        assert_eq!(colormap(-3.0), colormap(0.0));
        assert_eq!(colormap(f64::NAN), colormap(0.0));
    }

    #[test]
    fn every_chart_writes_a_png_and_an_svg() {
        let dir = tmp_dir("all");
        let x: Vec<f64> = (0..50).map(|i| i as f64).collect();
        let y: Vec<f64> = x.iter().map(|v| v.sin()).collect();
        let lo: Vec<f64> = y.iter().map(|v| v - 0.2).collect();
        let hi: Vec<f64> = y.iter().map(|v| v + 0.2).collect();
        let s = [Series {
            label: "sin",
            x: &x,
            y: &y,
            band: Some((&lo, &hi)),
        }];
        line_chart_png_svg(&dir.join("line"), &LABELS, &s).unwrap();
        let band = ChartStyle {
            band: Some(HBand {
                label: "solved",
                lo: 2.0,
                hi: 3.0,
            }),
            ..ChartStyle::default()
        };
        line_chart_styled(&dir.join("band.png"), &LABELS, &s, &band).unwrap();
        scatter_colored(&dir.join("scatter.png"), &LABELS, "v", &x, &y, &x).unwrap();
        histogram(&dir.join("hist.png"), &LABELS, &y, 10).unwrap();
        let mut want = Vec::new();
        for f in ["band", "hist", "line", "scatter"] {
            let png = std::fs::read(dir.join(format!("{f}.png"))).unwrap();
            assert_eq!(&png[1..4], b"PNG", "{f}.png is a PNG");
            let svg = std::fs::read_to_string(dir.join(format!("{f}.svg"))).unwrap();
            assert!(svg.starts_with("<svg"), "{f}.svg is an SVG");
            want.extend([format!("{f}.png"), format!("{f}.svg")]);
        }
        // No temp files left behind.
        assert_eq!(names(&dir), want);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn log_axes_leave_out_what_they_cannot_show() {
        let dir = tmp_dir("log");
        // Zeros and negatives have no place on a log axis: the rest is drawn, no panic.
        let x = [0.0, 1e-3, 1e-2, 1e-1, 1.0];
        let y = [-1.0, 0.5, 5.0, 50.0, 5e4];
        let lo = [-2.0, -0.5, 4.0, 40.0, 4e4];
        let s = [Series {
            label: "parameter shift",
            x: &x,
            y: &y,
            band: Some((&lo, &y)),
        }];
        let log = ChartStyle {
            x: Scale::Log,
            y: Scale::Log,
            band: None,
        };
        line_chart_styled(&dir.join("loglog"), &LABELS, &s, &log).unwrap();
        let svg = std::fs::read_to_string(dir.join("loglog.svg")).unwrap();
        // Ticks are the values, at powers of ten, not their logarithms.
        for label in ["0.001", "0.01", "0.1", "10000"] {
            assert!(
                svg.contains(&format!("\n{label}\n")),
                "tick {label} in the SVG"
            );
        }
        // Nothing positive: an error, not an empty figure.
        let none = [Series {
            label: "n",
            x: &[-1.0, 0.0],
            y: &[1.0, 2.0],
            band: None,
        }];
        let r = line_chart_styled(&dir.join("none"), &LABELS, &none, &log);
        assert!(matches!(r, Err(PlotError::BadData { .. })));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn degenerate_data_draws_or_is_an_error() {
        let dir = tmp_dir("edge");
        // One point, a flat line, a flat histogram: drawn (a flat range is widened).
        let one = [Series {
            label: "one",
            x: &[3.0],
            y: &[7.0],
            band: None,
        }];
        line_chart_png_svg(&dir.join("one"), &LABELS, &one).unwrap();
        histogram(&dir.join("flat"), &LABELS, &[2.0; 5], 4).unwrap();
        let nan = [Series {
            label: "nan",
            x: &[f64::NAN],
            y: &[f64::NAN],
            band: None,
        }];
        assert!(matches!(
            line_chart_png_svg(&dir.join("nan"), &LABELS, &nan),
            Err(PlotError::BadData { .. })
        ));
        assert!(matches!(
            histogram(&dir.join("empty"), &LABELS, &[], 4),
            Err(PlotError::BadData { .. })
        ));
        let mismatched = [Series {
            label: "m",
            x: &[1.0, 2.0],
            y: &[1.0],
            band: None,
        }];
        assert!(matches!(
            line_chart_png_svg(&dir.join("m"), &LABELS, &mismatched),
            Err(PlotError::BadData { .. })
        ));
        assert_eq!(names(&dir), ["flat.png", "flat.svg", "one.png", "one.svg"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn mismatched_lengths_are_an_error() {
        let r = scatter_colored(
            Path::new("/nonexistent/x.png"),
            &LABELS,
            "v",
            &[1.0],
            &[1.0, 2.0],
            &[1.0],
        );
        assert!(matches!(r, Err(PlotError::BadData { .. })));
    }
}
