//! Text in DejaVu Sans, an open-licence sans-serif (Bitstream Vera licence; the TTF and its
//! licence are in `assets/fonts/`), embedded in the binary and rasterized with `ab_glyph`.
//!
//! # How it works
//! The font file is compiled in (`include_bytes!`) and parsed once. Sizes are whole
//! multiples of a base: at `scale` s ab_glyph's pixel scale (the font's ascent plus
//! descent) is [`EM_PER_SCALE`]·s pixels, so the em is [`em_pixels`] (0.86 of it for
//! DejaVu Sans) and a line is [`text_height`] pixels tall (that rounded up); callers lay
//! text out with the same integer scale as before. [`draw_text`] places each glyph on the baseline at its
//! advance, kerned, and blends its anti-aliased coverage into the pixmap in `colour`; what
//! falls outside is clipped. Glyph outlines are rasterized on every call (a caption costs
//! tens of microseconds); the font has Latin, Greek and the usual symbols, and draws a
//! missing character as its `.notdef` box.

use std::sync::OnceLock;

use ab_glyph::{point, Font, FontRef, PxScale, ScaleFont};
use tiny_skia::Pixmap;

/// DejaVu Sans (Book), version 2.37.
pub const DEJAVU_SANS: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// ab_glyph's pixel scale (ascent plus descent, in pixels) at scale 1.
pub const EM_PER_SCALE: f32 = 10.0;

/// The parsed font.
fn font() -> &'static FontRef<'static> {
    static FONT: OnceLock<FontRef<'static>> = OnceLock::new();
    FONT.get_or_init(|| FontRef::try_from_slice(DEJAVU_SANS).expect("the embedded font parses"))
}

fn px(scale: u32) -> PxScale {
    PxScale::from(EM_PER_SCALE * scale.max(1) as f32)
}

/// Width of `text` in pixels at `scale` (the sum of its kerned advances, rounded up).
pub fn text_width(text: &str, scale: u32) -> u32 {
    let f = font().as_scaled(px(scale));
    let mut width = 0.0f32;
    let mut last = None;
    for c in text.chars() {
        let id = f.glyph_id(c);
        if let Some(prev) = last {
            width += f.kern(prev, id);
        }
        width += f.h_advance(id);
        last = Some(id);
    }
    width.ceil().max(0.0) as u32
}

/// Height of a line of text in pixels at `scale`: the font's ascent plus its descent.
pub fn text_height(scale: u32) -> u32 {
    let f = font().as_scaled(px(scale));
    (f.ascent() - f.descent()).ceil() as u32
}

/// The font's em in pixels at `scale` (the CSS font size of the same text: ab_glyph's
/// `PxScale` is the height of a line, ascent plus descent, which is more than an em).
pub fn em_pixels(scale: u32) -> f32 {
    let f = font().as_scaled(px(scale));
    font().units_per_em().unwrap_or(2048.0) * f.h_scale_factor()
}

/// The font's ascent in pixels at `scale`: how far below a line's top its baseline lies.
pub fn ascent(scale: u32) -> f32 {
    font().as_scaled(px(scale)).ascent()
}

/// Draws `text` with its line's top-left corner at pixel `(x, y)` in `colour`,
/// anti-aliased; what falls outside the pixmap is clipped.
pub fn draw_text(pixmap: &mut Pixmap, x: i32, y: i32, scale: u32, text: &str, colour: [u8; 3]) {
    let f = font().as_scaled(px(scale));
    let (w, h) = (i64::from(pixmap.width()), i64::from(pixmap.height()));
    let data = pixmap.data_mut();
    let baseline = y as f32 + f.ascent();
    let mut caret = x as f32;
    let mut last = None;
    for c in text.chars() {
        let id = f.glyph_id(c);
        if let Some(prev) = last {
            caret += f.kern(prev, id);
        }
        let glyph = id.with_scale_and_position(px(scale), point(caret, baseline));
        caret += f.h_advance(id);
        last = Some(id);
        let Some(outline) = font().outline_glyph(glyph) else {
            continue;
        };
        let bounds = outline.px_bounds();
        let (left, top) = (bounds.min.x as i64, bounds.min.y as i64);
        outline.draw(|gx, gy, coverage| {
            let (px, py) = (left + i64::from(gx), top + i64::from(gy));
            if px < 0 || py < 0 || px >= w || py >= h {
                return;
            }
            let a = coverage.clamp(0.0, 1.0);
            if a <= 0.0 {
                return;
            }
            let k = ((py * w + px) * 4) as usize;
            // Source over, premultiplied: d = a·colour + (1 − a)·d.
            for ch in 0..3 {
                let d = f32::from(data[k + ch]);
                data[k + ch] = (a * f32::from(colour[ch]) + (1.0 - a) * d).round() as u8;
            }
            let d = f32::from(data[k + 3]);
            data[k + 3] = (a * 255.0 + (1.0 - a) * d).round() as u8;
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ink(p: &Pixmap, x0: u32, x1: u32) -> u32 {
        let mut n = 0;
        for y in 0..p.height() {
            for x in x0..x1.min(p.width()) {
                n += u32::from(p.pixel(x, y).unwrap().alpha() > 0);
            }
        }
        n
    }

    #[test]
    fn text_lands_where_measured_and_is_mixed_case() {
        let mut p = Pixmap::new(120, 40).unwrap();
        draw_text(&mut p, 2, 3, 2, "Hg", [255, 0, 0]);
        let (tw, th) = (text_width("Hg", 2), text_height(2));
        assert!(tw > 10 && th >= 18, "{tw} x {th}");
        // Ink only inside the measured box (anti-aliasing may touch one pixel past it).
        for y in 0..p.height() {
            for x in 0..p.width() {
                let inside = (1..=3 + tw).contains(&x) && (3..=3 + th).contains(&y);
                assert!(
                    inside || p.pixel(x, y).unwrap().alpha() == 0,
                    "ink at {x},{y}"
                );
            }
        }
        assert!(ink(&p, 0, 120) > 40);
        // Lower case differs from upper case; a wider text measures wider.
        let draw = |t: &str| {
            let mut q = Pixmap::new(120, 40).unwrap();
            draw_text(&mut q, 0, 0, 2, t, [0, 0, 0]);
            q.data().to_vec()
        };
        assert_ne!(draw("cost"), draw("COST"));
        assert!(text_width("iteration", 1) > text_width("it", 1));
        assert_eq!(text_width("", 3), 0);
        // Larger scales draw larger text.
        assert!(text_height(4) > text_height(2));
        // Clipped, not a panic; a character the font lacks draws its box.
        draw_text(&mut p, -7, 35, 3, "W\u{10ffff}W", [0, 0, 0]);
    }
}
