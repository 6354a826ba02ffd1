//! The paper's figures for trained runs: the learning curve of `fig:hybridplot` (mean over runs
//! of the 20-episode average return, a one-standard-deviation band, the deterministic
//! benchmark's mean as a line) and the return distribution of `fig:qsac_distr` (overlaid
//! histograms), both as PNG and SVG in the house style of [`crate::plot`].

use std::path::Path;

use plotters::prelude::*;

fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

use crate::plot::{
    BENCHMARK_COLOR, FONT_FAMILY, LEGEND_WIDTH, Labels, Mark, PALETTE, PlotError, Series,
    draw_legend, line_chart_png_svg, styled_mesh, write_png_svg_atomic,
};

/// Trailing mean over the last `window` values (fewer at the start).
pub fn moving_average(values: &[f64], window: usize) -> Vec<f64> {
    let w = window.max(1);
    let mut out = Vec::with_capacity(values.len());
    let mut sum = 0.0;
    for (i, v) in values.iter().enumerate() {
        sum += v;
        if i >= w {
            sum -= values[i - w];
        }
        out.push(sum / (i + 1).min(w) as f64);
    }
    out
}

/// A mean curve over runs with its band.
#[derive(Clone, Debug, PartialEq)]
pub struct Curve {
    pub label: String,
    /// Episode numbers (1-based).
    pub x: Vec<f64>,
    pub mean: Vec<f64>,
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
}

/// Mean and population standard deviation over runs of each run's `window`-episode moving
/// average, up to the shortest run.
pub fn curve_over_runs(label: &str, returns: &[Vec<f64>], window: usize) -> Curve {
    let n = returns.iter().map(Vec::len).min().unwrap_or(0);
    let avgs: Vec<Vec<f64>> = returns
        .iter()
        .map(|r| moving_average(&r[..n], window))
        .collect();
    let k = avgs.len().max(1) as f64;
    let mut c = Curve {
        label: label.to_string(),
        x: (1..=n).map(|e| e as f64).collect(),
        mean: Vec::with_capacity(n),
        lo: Vec::with_capacity(n),
        hi: Vec::with_capacity(n),
    };
    for i in 0..n {
        let m = avgs.iter().map(|a| a[i]).sum::<f64>() / k;
        let var = avgs.iter().map(|a| (a[i] - m).powi(2)).sum::<f64>() / k;
        c.mean.push(m);
        c.lo.push(m - var.sqrt());
        c.hi.push(m + var.sqrt());
    }
    c
}

/// Writes the learning curve as `<stem>.png` and `<stem>.svg` (both atomically): each curve
/// with its band, and the deterministic benchmark's mean as a line.
pub fn learning_curve(
    stem: &Path,
    title: &str,
    curves: &[Curve],
    benchmark_mu: f64,
) -> Result<(), PlotError> {
    if curves.iter().all(|c| c.x.is_empty()) {
        return Err(PlotError::BadData {
            what: "learning curve",
            reason: "no episodes".into(),
        });
    }
    let x1 = curves
        .iter()
        .flat_map(|c| c.x.last())
        .fold(1.0f64, |a, &b| a.max(b));
    let bench_x = [0.0, x1];
    let bench_y = [benchmark_mu; 2];
    let mut series: Vec<Series> = curves
        .iter()
        .map(|c| Series {
            label: &c.label,
            x: &c.x,
            y: &c.mean,
            band: Some((&c.lo, &c.hi)),
        })
        .collect();
    series.push(Series {
        label: "deterministic benchmark",
        x: &bench_x,
        y: &bench_y,
        band: None,
    });
    let labels = Labels {
        title,
        x: "episode",
        y: "return (20-episode average)",
    };
    line_chart_png_svg(stem, &labels, &series)
}

/// Overlaid return histograms (`(label, returns)` each; a set whose label names the benchmark
/// gets the benchmark's colour), each normalised to a fraction of its episodes; written as
/// `path` (PNG) and the same name with `.svg`.
pub fn return_distribution(
    path: &Path,
    title: &str,
    sets: &[(&str, &[f64])],
    bins: usize,
) -> Result<(), PlotError> {
    let all = sets
        .iter()
        .flat_map(|(_, v)| v.iter())
        .filter(|v| v.is_finite());
    let (lo, hi) = all.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
        (a.min(v), b.max(v))
    });
    if lo > hi {
        return Err(PlotError::BadData {
            what: "return distribution",
            reason: "no finite returns".into(),
        });
    }
    let (lo, hi) = if hi > lo {
        (lo, hi)
    } else {
        (lo - 1.0, hi + 1.0)
    };
    let bins = bins.max(1);
    let width = (hi - lo) / bins as f64;
    let counts: Vec<Vec<f64>> = sets
        .iter()
        .map(|(_, v)| {
            let mut c = vec![0.0; bins];
            let n = v.iter().filter(|x| x.is_finite()).count().max(1) as f64;
            for x in v.iter().filter(|x| x.is_finite()) {
                c[(((x - lo) / width) as usize).min(bins - 1)] += 1.0 / n;
            }
            c
        })
        .collect();
    let top = counts.iter().flatten().fold(0.0f64, |a, &b| a.max(b)) * 1.1 + 1e-9;
    let mut k = 0;
    let colors: Vec<RGBColor> = sets
        .iter()
        .map(|(label, _)| {
            if label.contains("benchmark") {
                BENCHMARK_COLOR
            } else {
                k += 1;
                PALETTE[(k - 1) % PALETTE.len()]
            }
        })
        .collect();
    let hist = Hist {
        title,
        lo,
        hi,
        top,
        width,
        counts: &counts,
        labels: sets.iter().map(|(l, _)| *l).collect(),
        colors,
    };
    write_png_svg_atomic(
        &path.with_extension(""),
        (1100, 600),
        |root| hist.draw(root),
        |root| hist.draw(root),
    )
}

/// What [`return_distribution`] draws, on either backend.
struct Hist<'a> {
    title: &'a str,
    lo: f64,
    hi: f64,
    top: f64,
    width: f64,
    counts: &'a [Vec<f64>],
    labels: Vec<&'a str>,
    colors: Vec<RGBColor>,
}

impl Hist<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<(), String> {
        root.fill(&WHITE).map_err(err)?;
        let (w, _) = root.dim_in_pixel();
        let (main, legend) = root.split_horizontally(w.saturating_sub(LEGEND_WIDTH));
        let mut chart = ChartBuilder::on(&main)
            .caption(self.title, (FONT_FAMILY, 22))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(64)
            .build_cartesian_2d(self.lo..self.hi, 0.0..self.top)
            .map_err(err)?;
        styled_mesh(&mut chart, "return", "fraction of episodes")?;
        for (c, color) in self.counts.iter().zip(&self.colors) {
            chart
                .draw_series(c.iter().enumerate().map(|(i, &h)| {
                    let a = self.lo + self.width * i as f64;
                    Rectangle::new([(a, 0.0), (a + self.width, h)], color.mix(0.45).filled())
                }))
                .map_err(err)?;
        }
        let entries: Vec<(&str, RGBColor, Mark)> = self
            .labels
            .iter()
            .zip(&self.colors)
            .map(|(l, c)| (*l, *c, Mark::Block))
            .collect();
        draw_legend(&legend, &entries)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moving_average_and_band() {
        // Window 2 over 1, 3, 5: 1, (1+3)/2, (3+5)/2.
        assert_eq!(moving_average(&[1.0, 3.0, 5.0], 2), vec![1.0, 2.0, 4.0]);
        let c = curve_over_runs("x", &[vec![0.0, 0.0], vec![2.0, 4.0, 9.0]], 1);
        // Two runs, cut to 2 episodes: means 1 and 2, population std 1 and 2.
        assert_eq!(c.mean, vec![1.0, 2.0]);
        assert_eq!(c.lo, vec![0.0, 0.0]);
        assert_eq!(c.hi, vec![2.0, 4.0]);
    }
}
