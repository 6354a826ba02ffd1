//! [`PngBackend`]: plotters' bitmap backend with its own text drawing. plotters 0.3.7 puts
//! every glyph at the left edge of its advance (it drops the glyph's left side bearing), so a
//! narrow digit leaves a gap after it ("n = 1 0", "1 000"); here each glyph is drawn at its
//! pen position plus its bearing, with plotters' layout box, anchor and rotation otherwise.
//! Every other primitive is the bitmap backend's. SVG text is text, and needs no fix.

use std::path::Path;
use std::sync::OnceLock;

use ab_glyph::{Font, FontRef, ScaleFont, point};
use plotters::prelude::*;
use plotters_backend::text_anchor::{HPos, VPos};
use plotters_backend::{
    BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingErrorKind,
};

use super::font::FONT_BYTES;

/// The shipped font as `ab_glyph` reads it, for [`PngBackend`]'s text.
fn glyph_font() -> &'static FontRef<'static> {
    static FONT: OnceLock<FontRef<'static>> = OnceLock::new();
    FONT.get_or_init(|| {
        FontRef::try_from_slice(FONT_BYTES)
            .unwrap_or_else(|_| panic!("assets/DejaVuSans.ttf is not a valid font"))
    })
}

/// plotters' bitmap backend with text drawn at each glyph's own left edge (see the module
/// doc).
pub struct PngBackend<'a>(BitMapBackend<'a>);

impl<'a> PngBackend<'a> {
    /// A PNG (or any format plotters infers from the extension) of `size` pixels at `path`.
    pub fn new(path: &'a Path, size: (u32, u32)) -> Self {
        PngBackend(BitMapBackend::new(path, size))
    }
}

type BackendResult<E> = Result<(), DrawingErrorKind<E>>;

impl<'a> DrawingBackend for PngBackend<'a> {
    type ErrorType = <BitMapBackend<'a> as DrawingBackend>::ErrorType;

    fn get_size(&self) -> (u32, u32) {
        self.0.get_size()
    }

    fn ensure_prepared(&mut self) -> BackendResult<Self::ErrorType> {
        self.0.ensure_prepared()
    }

    fn present(&mut self) -> BackendResult<Self::ErrorType> {
        self.0.present()
    }

    fn draw_pixel(
        &mut self,
        at: BackendCoord,
        color: BackendColor,
    ) -> BackendResult<Self::ErrorType> {
        self.0.draw_pixel(at, color)
    }

    fn draw_line<S: BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> BackendResult<Self::ErrorType> {
        self.0.draw_line(from, to, style)
    }

    fn draw_rect<S: BackendStyle>(
        &mut self,
        upper_left: BackendCoord,
        bottom_right: BackendCoord,
        style: &S,
        fill: bool,
    ) -> BackendResult<Self::ErrorType> {
        self.0.draw_rect(upper_left, bottom_right, style, fill)
    }

    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> BackendResult<Self::ErrorType> {
        self.0.draw_path(path, style)
    }

    fn draw_circle<S: BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> BackendResult<Self::ErrorType> {
        self.0.draw_circle(center, radius, style, fill)
    }

    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> BackendResult<Self::ErrorType> {
        self.0.fill_polygon(vert, style)
    }

    fn blit_bitmap(
        &mut self,
        pos: BackendCoord,
        size: (u32, u32),
        src: &[u8],
    ) -> BackendResult<Self::ErrorType> {
        self.0.blit_bitmap(pos, size, src)
    }

    /// plotters' default text drawing (the same layout box, anchor and rotation), with each
    /// glyph placed at its pen position plus its left side bearing.
    fn draw_text<S: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &S,
        pos: BackendCoord,
    ) -> BackendResult<Self::ErrorType> {
        let color = style.color();
        if color.alpha == 0.0 {
            return Ok(());
        }
        let ((min_x, min_y), (max_x, max_y)) = style
            .layout_box(text)
            .map_err(|e| DrawingErrorKind::FontError(Box::new(e)))?;
        let (width, height) = (max_x - min_x, max_y - min_y);
        let dx = match style.anchor().h_pos {
            HPos::Left => 0,
            HPos::Right => -width,
            HPos::Center => -width / 2,
        };
        let dy = match style.anchor().v_pos {
            VPos::Top => 0,
            VPos::Center => -height / 2,
            VPos::Bottom => -height,
        };
        let turn = style.transform();
        let (w, h) = self.get_size();
        let size = style.size() as f32;
        let font = glyph_font().as_scaled(size);
        let mut pen = 0f32;
        let mut prev = None;
        for c in text.chars() {
            let id = font.glyph_id(c);
            if let Some(p) = prev {
                pen += font.kern(p, id);
            }
            prev = Some(id);
            let mut glyph = font.scaled_glyph(c);
            glyph.position = point(pen, 0.0);
            pen += font.h_advance(id);
            let Some(outline) = font.outline_glyph(glyph) else {
                continue;
            };
            let bounds = outline.px_bounds();
            // The vertical placement is plotters' own, so text sits where its layout says.
            let (x0, y0) = (bounds.min.x as i32, (size / 2.0 + bounds.min.y) as i32);
            let mut pixels = Vec::new();
            outline.draw(|x, y, coverage| pixels.push((x0 + x as i32, y0 + y as i32, coverage)));
            for (x, y, coverage) in pixels {
                let (x, y) = turn.transform(x + dx - min_x, y + dy - min_y);
                let (x, y) = (pos.0 + x, pos.1 + y);
                if x >= 0 && x < w as i32 && y >= 0 && y < h as i32 {
                    self.0.draw_pixel((x, y), color.mix(coverage as f64))?;
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
impl<'a> PngBackend<'a> {
    /// Draws into `buf` (RGB, row-major), for tests that read the pixels.
    fn with_buffer(buf: &'a mut [u8], size: (u32, u32)) -> Self {
        PngBackend(BitMapBackend::with_buffer(buf, size))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plot::{FONT_FAMILY, ensure_fonts};

    #[test]
    fn png_glyphs_start_at_their_left_side_bearing() {
        // plotters' own bitmap text starts every glyph's ink at the pen (the "n = 1 0" gap
        // after a narrow digit); PngBackend starts it at the pen plus the bearing.
        ensure_fonts();
        let (w, h) = (120u32, 60u32);
        let mut rgb = vec![255u8; (w * h * 3) as usize];
        {
            let root = PngBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
            let font = (FONT_FAMILY, 40).into_font().color(&BLACK);
            root.draw(&Text::new("1", (0, 0), font)).unwrap();
            root.present().unwrap();
        }
        let first_ink = (0..w as usize)
            .find(|&x| (0..h as usize).any(|y| rgb[(y * w as usize + x) * 3] < 128))
            .expect("the digit is drawn");
        let font = glyph_font().as_scaled(40.0);
        let bearing = font.h_side_bearing(font.glyph_id('1'));
        // DejaVu Sans's "1" sits well inside its advance: about 0.11 em from the pen.
        assert!(bearing > 3.0, "bearing {bearing}");
        assert!(
            (first_ink as f32 - bearing).abs() <= 1.5,
            "ink from column {first_ink}, bearing {bearing}"
        );
    }
}
