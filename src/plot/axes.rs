//! Axes: a [`Scale`] (linear, or a real base-10 log axis: the values on a log scale, never
//! their logarithms on a linear one), its padded range and tick labels, and the house mesh
//! (a light grid, the axis descriptions, ticks without spurious decimals).

use plotters::coord::ranged1d::ValueFormatter;
use plotters::prelude::*;

use super::{FONT_FAMILY, err};

/// How an axis maps values to positions.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Scale {
    /// Values map linearly to positions.
    #[default]
    Linear,
    /// Base 10; values that are not positive are left out.
    Log,
}

impl Scale {
    /// Whether `v` has a place on this axis.
    pub(super) fn admits(self, v: f64) -> bool {
        v.is_finite() && (self == Scale::Linear || v > 0.0)
    }

    /// The axis range for `values`: padded by 5% of the span, or on a log axis by a factor
    /// 1.25 each side and widened to hold at least one power of ten (so the axis has a
    /// labelled tick). A flat linear range is widened by 1.
    pub(super) fn padded_range(self, values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
        let (lo, hi) = values
            .filter(|&v| self.admits(v))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            });
        if lo > hi {
            return None;
        }
        Some(match self {
            Scale::Linear => {
                let pad = if hi > lo { 0.05 * (hi - lo) } else { 1.0 };
                (lo - pad, hi + pad)
            }
            Scale::Log => {
                let (lo, hi) = (lo / 1.25, hi * 1.25);
                let decade = 10f64.powf(hi.log10().floor());
                (lo.min(decade), hi)
            }
        })
    }

    /// `v`'s position along an axis of `range`, 0 at its start and 1 at its end.
    pub(super) fn fraction(self, v: f64, (lo, hi): (f64, f64)) -> f64 {
        match self {
            Scale::Linear => (v - lo) / (hi - lo),
            Scale::Log => (v.max(lo).ln() - lo.ln()) / (hi.ln() - lo.ln()),
        }
    }

    /// The tick label of `v` on this axis.
    pub(super) fn label(self, v: f64) -> String {
        match self {
            Scale::Linear => tick(v),
            Scale::Log => log_tick(v),
        }
    }
}

/// A tick label: integers without decimals (episodes, counts), others with at most three
/// significant decimals and no trailing zeros.
pub fn tick(v: f64) -> String {
    if (v - v.round()).abs() < 1e-9 * v.abs().max(1.0) {
        return format!("{:.0}", v.round());
    }
    let s = format!("{v:.3}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// A tick label on a log axis: three significant digits without trailing zeros, and powers
/// of ten outside `[0.001, 10000]` as `1e-5`, `1e6` (a linear [`tick`] would print 0.0001
/// as "0").
pub fn log_tick(v: f64) -> String {
    if !(v.is_finite() && v > 0.0) {
        return tick(v);
    }
    let exp = v.log10();
    let power = exp.round();
    if (exp - power).abs() < 1e-9 && !(-3.0..=4.0).contains(&power) {
        return format!("1e{}", power as i32);
    }
    let decimals = (2 - exp.floor() as i32).max(0) as usize;
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// The house mesh on linear axes: a light grid, the axis descriptions, tick labels by
/// [`tick`].
pub fn styled_mesh<'a, 'b, DB, X, Y>(
    chart: &'b mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    x_desc: &str,
    y_desc: &str,
) -> Result<(), String>
where
    DB: DrawingBackend,
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    scaled_mesh(chart, x_desc, y_desc, (Scale::Linear, Scale::Linear))
}

/// The house mesh with each axis's tick labels for its scale ([`tick`], [`log_tick`]).
pub(super) fn scaled_mesh<DB, X, Y>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<X, Y>>,
    x_desc: &str,
    y_desc: &str,
    (x_scale, y_scale): (Scale, Scale),
) -> Result<(), String>
where
    DB: DrawingBackend,
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    chart
        .configure_mesh()
        .light_line_style(TRANSPARENT)
        .bold_line_style(BLACK.mix(0.08))
        .x_label_formatter(&|v| x_scale.label(*v))
        .y_label_formatter(&|v| y_scale.label(*v))
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style((FONT_FAMILY, 14))
        .axis_desc_style((FONT_FAMILY, 16))
        .draw()
        .map_err(err)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_on_log_axes() {
        for (v, want) in [
            (1e-5, "1e-5"),
            (1e-3, "0.001"),
            (0.02, "0.02"),
            (1.0, "1"),
            (2.5, "2.5"),
            (300.0, "300"),
            (1e4, "10000"),
            (1e6, "1e6"),
        ] {
            assert_eq!(log_tick(v), want, "{v}");
        }
    }
}
