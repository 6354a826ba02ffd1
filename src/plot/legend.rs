//! The legend of a chart, boxed inside the plot (not a column beside it) in the corner whose
//! box covers the least of what is drawn; a shaded band the reader must judge weighs most.

use plotters::prelude::*;

use super::{FONT_FAMILY, err};

/// The corner of the plot the legend box goes in: the one whose box would cover the least
/// of what is drawn. `occupied` holds `(x0, x1, y0, y1, weight)` in fractions of the plot
/// (0 to 1 from the lower left; a point has `x0 == x1`); `box_size` is the legend's size in
/// fractions of the plot. Ties go to the upper right, then upper left, lower right, lower
/// left.
pub(super) fn emptiest_corner(
    occupied: &[(f64, f64, f64, f64, f64)],
    box_size: (f64, f64),
) -> SeriesLabelPosition {
    let (bw, bh) = (box_size.0.min(1.0), box_size.1.min(1.0));
    let corners = [
        (
            SeriesLabelPosition::UpperRight,
            (1.0 - bw, 1.0),
            (1.0 - bh, 1.0),
        ),
        (SeriesLabelPosition::UpperLeft, (0.0, bw), (1.0 - bh, 1.0)),
        (SeriesLabelPosition::LowerRight, (1.0 - bw, 1.0), (0.0, bh)),
        (SeriesLabelPosition::LowerLeft, (0.0, bw), (0.0, bh)),
    ];
    let cost = |(x0, x1): (f64, f64), (y0, y1): (f64, f64)| -> f64 {
        occupied
            .iter()
            .filter(|(a0, a1, b0, b1, _)| *a0 <= x1 && *a1 >= x0 && *b0 <= y1 && *b1 >= y0)
            .map(|o| o.4)
            .sum()
    };
    let mut best = (f64::INFINITY, SeriesLabelPosition::UpperRight);
    for (pos, xs, ys) in corners {
        let c = cost(xs, ys);
        if c < best.0 {
            best = (c, pos);
        }
    }
    best.1
}

/// The legend box's size in fractions of a plot area of `plot_px` pixels, for `labels` in
/// the legend font (about 8 px a character, 22 px a row, the mark and the margins).
pub(super) fn legend_box_size<'a>(
    labels: impl Iterator<Item = &'a str>,
    plot_px: (u32, u32),
) -> (f64, f64) {
    let (mut rows, mut widest) = (0usize, 0usize);
    for l in labels {
        rows += 1;
        widest = widest.max(l.chars().count());
    }
    let w = 8.0 * widest as f64 + 60.0;
    let h = 22.0 * rows as f64 + 24.0;
    (w / plot_px.0.max(1) as f64, h / plot_px.1.max(1) as f64)
}

/// Points along the polyline `pts` (fractions of the plot) at most 1% of the plot apart, so
/// a long straight segment still marks the corners it crosses.
pub(super) fn along(pts: &[(f64, f64)], weight: f64, out: &mut Vec<(f64, f64, f64, f64, f64)>) {
    for (i, &(x, y)) in pts.iter().enumerate() {
        out.push((x, x, y, y, weight));
        if let Some(&(nx, ny)) = pts.get(i + 1) {
            let steps = (((nx - x).hypot(ny - y)) / 0.01).ceil().min(200.0) as usize;
            for s in 1..steps {
                let t = s as f64 / steps as f64;
                let (px, py) = (x + t * (nx - x), y + t * (ny - y));
                out.push((px, px, py, py, weight));
            }
        }
    }
}

/// Draws the series' legend boxed inside the plot at `corner`, in the house font.
pub(super) fn draw_boxed_legend<'a, DB: DrawingBackend + 'a, X: Ranged, Y: Ranged>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    corner: SeriesLabelPosition,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .position(corner)
        .margin(12)
        .legend_area_size(30)
        .border_style(BLACK.mix(0.25))
        .background_style(WHITE.mix(0.88))
        .label_font((FONT_FAMILY, 14))
        .draw()
        .map_err(err)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_legend_goes_where_nothing_is_drawn() {
        let point = |x: f64, y: f64| (x, x, y, y, 1.0);
        assert!(matches!(
            emptiest_corner(&[], (0.3, 0.2)),
            SeriesLabelPosition::UpperRight
        ));
        // Data in both upper corners and the lower left: the lower right is free.
        let data = [point(0.9, 0.9), point(0.1, 0.95), point(0.05, 0.05)];
        assert!(matches!(
            emptiest_corner(&data, (0.3, 0.2)),
            SeriesLabelPosition::LowerRight
        ));
        // A heavily weighted band across the top keeps the legend off it.
        let band = [(0.0, 1.0, 0.85, 0.95, 1000.0), point(0.1, 0.1)];
        assert!(matches!(
            emptiest_corner(&band, (0.3, 0.2)),
            SeriesLabelPosition::LowerRight
        ));
    }
}
