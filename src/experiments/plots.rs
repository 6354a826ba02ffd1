//! The paper's figures for trained runs: the learning curve of `fig:hybridplot` (mean over runs
//! of the 20-episode average return, a one-standard-deviation band, the deterministic
//! benchmark's mean as a line) and the return distribution of `fig:qsac_distr` (overlaid
//! histograms), both as PNG and SVG in the house style of [`crate::plot`], the solved band
//! `[mu - sigma, mu]` shaded on the curves.

use std::path::Path;

use crate::plot::{
    ChartStyle, HBand, Histograms, Labels, PlotError, Series, bin_counts, display_name,
    line_chart_styled, write_png_svg_atomic,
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
    /// Legend entry.
    pub label: String,
    /// Episode numbers (1-based).
    pub x: Vec<f64>,
    /// Mean return over the runs at each episode.
    pub mean: Vec<f64>,
    /// Lower edge of the band.
    pub lo: Vec<f64>,
    /// Upper edge of the band.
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
/// (its label a display name, see [`display_name`]) with its one-std band, the deterministic
/// benchmark's mean `benchmark_mu` as a line, and the solved band `[mu - sigma, mu]` shaded,
/// always in the y range.
pub fn learning_curve(
    stem: &Path,
    title: &str,
    curves: &[Curve],
    benchmark_mu: f64,
    benchmark_sigma: f64,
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
    let names: Vec<String> = curves.iter().map(|c| display_name(&c.label)).collect();
    let mut series: Vec<Series> = curves
        .iter()
        .zip(&names)
        .map(|(c, name)| Series {
            label: name,
            x: &c.x,
            y: &c.mean,
            band: Some((&c.lo, &c.hi)),
        })
        .collect();
    series.push(Series {
        label: "deterministic benchmark μ",
        x: &bench_x,
        y: &bench_y,
        band: None,
    });
    let labels = Labels {
        title,
        x: "episode",
        y: "return (20-episode average)",
    };
    let style = ChartStyle {
        band: Some(HBand {
            label: "solved: μ − σ to μ",
            lo: benchmark_mu - benchmark_sigma,
            hi: benchmark_mu,
        }),
        ..ChartStyle::default()
    };
    line_chart_styled(stem, &labels, &series, &style)
}

/// Overlaid return histograms (`(label, returns)` each, labels shown as display names; a set
/// whose label names the benchmark gets the benchmark's colour), each normalised to a
/// fraction of its episodes and drawn as an outline, so overlapping sets stay apart; written
/// as `path` (PNG) and the same name with `.svg`.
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
    let range = if hi > lo {
        (lo, hi)
    } else {
        (lo - 1.0, hi + 1.0)
    };
    let names: Vec<String> = sets.iter().map(|(l, _)| display_name(l)).collect();
    let labels = Labels {
        title,
        x: "return",
        y: "fraction of episodes",
    };
    let hist = Histograms {
        labels: &labels,
        range,
        sets: sets
            .iter()
            .zip(&names)
            .map(|((_, v), name)| {
                let n = v.iter().filter(|x| x.is_finite()).count().max(1) as f64;
                (name.as_str(), bin_counts(v, range, bins, n))
            })
            .collect(),
    };
    write_png_svg_atomic(
        &path.with_extension(""),
        (900, 600),
        |root| hist.draw(root),
        |root| hist.draw(root),
    )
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
