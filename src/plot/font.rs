//! The font every qsac chart uses, shipped in the repository (`assets/DejaVuSans.ttf`, its
//! license next to it): plotters is built without system font libraries, so every text draw
//! fails with `FontUnavailable` until [`ensure_fonts`] registered it.

use std::sync::Once;

use plotters::style::FontStyle;

/// The family name the shipped font is registered under; every qsac chart uses it.
pub const FONT_FAMILY: &str = "sans-serif";

pub(super) static FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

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
