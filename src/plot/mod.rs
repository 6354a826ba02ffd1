//! Shared plotting helpers on plotters: the house style every figure shares (one palette, a
//! light grid, ticks without spurious decimals, real log axes, display names instead of
//! identifiers, the legend boxed inside the plot), and small line, scatter and histogram
//! charts, each written atomically as PNG and SVG ([`write_png_svg_atomic`]).
//!
//! - `font`: the shipped font and its registration;
//! - `png_backend`: [`PngBackend`], plotters' bitmap backend with text drawn where each glyph
//!   belongs (plotters 0.3.7 drops a glyph's left side bearing: "n = 1 0");
//! - `axes`: linear and real log axes ([`Scale`]) and their tick labels;
//! - `names`: [`display_name`], how a figure names an identifier;
//! - `legend`: the legend boxed inside the plot, in the corner that covers the least data;
//! - `charts`: line charts (bands, a shaded [`HBand`], log axes), the coloured scatter, and
//!   histograms (outlines where several overlap).
//!
//! This file holds what every chart shares: the palette, the labels, the atomic writers.

mod axes;
mod charts;
mod font;
mod legend;
mod names;
mod png_backend;

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

pub use axes::{Scale, log_tick, styled_mesh, tick};
pub use charts::{
    ChartStyle, HBand, Histograms, Series, bin_counts, colormap, histogram, line_chart_png_svg,
    line_chart_styled, scatter_colored,
};
pub use font::{FONT_FAMILY, ensure_fonts};
pub use names::display_name;
pub use png_backend::PngBackend;

/// Errors of drawing and writing figures.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The plotting backend failed.
    #[error("drawing {path}: {message}")]
    Draw {
        /// The figure's file.
        path: PathBuf,
        /// The backend's message.
        message: String,
    },
    /// Writing the figure failed.
    #[error("writing {path}: {source}")]
    Io {
        /// The figure's file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Data that cannot be drawn (empty, NaN, mismatched lengths).
    #[error("{what}: {reason}")]
    BadData {
        /// Which data.
        what: &'static str,
        /// What is wrong.
        reason: String,
    },
}

/// Draws into a temporary PNG next to `path` and renames it into place, so a reader never sees
/// a half-written file. `draw` receives the root drawing area.
pub fn write_png_atomic<F>(path: &Path, size: (u32, u32), draw: F) -> Result<(), PlotError>
where
    F: FnOnce(&DrawingArea<PngBackend<'_>, Shift>) -> Result<(), String>,
{
    ensure_fonts();
    // plotters picks the image format from the extension, so the temp name keeps `.png`.
    let tmp = tmp_path(path, "png");
    {
        let root = PngBackend::new(&tmp, size).into_drawing_area();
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

/// Titles and axis labels of a chart.
pub struct Labels<'a> {
    /// The chart's title.
    pub title: &'a str,
    /// The x axis label.
    pub x: &'a str,
    /// The y axis label.
    pub y: &'a str,
}

/// The one palette of every qsac figure: Tableau 10 without its red, which is reserved for
/// the deterministic benchmark. All nine, so the paper campaign's eight arms are told apart
/// before a colour repeats.
pub const PALETTE: [RGBColor; 9] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// The deterministic benchmark's colour, in every figure.
pub const BENCHMARK_COLOR: RGBColor = RGBColor(214, 39, 40);

/// The colours of labelled entries in order: the benchmark's own for a label that names it,
/// the palette in turn for the others.
pub fn entry_colors<'a>(labels: impl IntoIterator<Item = &'a str>) -> Vec<RGBColor> {
    let mut k = 0;
    labels
        .into_iter()
        .map(|label| {
            if label.contains("benchmark") {
                BENCHMARK_COLOR
            } else {
                k += 1;
                PALETTE[(k - 1) % PALETTE.len()]
            }
        })
        .collect()
}

/// Draws with `draw_png` into `<stem>.png` and with `draw_svg` into `<stem>.svg`, both
/// atomically.
pub fn write_png_svg_atomic(
    stem: &Path,
    size: (u32, u32),
    draw_png: impl FnOnce(&DrawingArea<PngBackend<'_>, Shift>) -> Result<(), String>,
    draw_svg: impl FnOnce(&DrawingArea<SVGBackend<'_>, Shift>) -> Result<(), String>,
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
