//! The colour bar of the density heat map: a title, the colormap as a horizontal bar, and
//! tick marks with their φ values below it, on a light box in a corner of the picture.
//!
//! # How it works
//! [`bar_ticks`] places ticks on the bar from the run's [`HeatScale`]: a linear scale gets
//! "nice" values from 0 to max φ ([`plot::ticks`]), a log scale powers of ten (and their
//! 2 and 5 multiples on a short range, [`plot::log_ticks`]) between the smallest and the
//! largest φ. Each tick sits at its value's colormap position, so the bar's colour under a
//! tick is the colour of that φ in the heat map. Labels that would overlap the one before
//! are left out; their tick marks stay.

use std::sync::Arc;

use tiny_skia::Pixmap;

use super::colormap::{self, HeatScale};
use super::options::ColormapScale;
use super::scene::{self, Anchor, Image, Item};
use super::view::View;
use super::{font, palette, plot};

/// A tick of the bar: its colormap position in `[0, 1]`, its φ and its label.
#[derive(Debug, Clone, PartialEq)]
pub struct Tick {
    pub position: f64,
    pub value: f64,
    pub label: String,
}

/// The ticks of `scale`'s bar, in increasing order.
pub fn bar_ticks(scale: &HeatScale) -> Vec<Tick> {
    let (lo, hi) = scale.range();
    if !(hi > 0.0 && hi.is_finite()) {
        return Vec::new();
    }
    let values: Vec<(f64, String)> = match scale.kind() {
        ColormapScale::Linear => {
            let (values, step) = plot::ticks(0.0, hi, 6, 0.0);
            values
                .into_iter()
                .map(|v| (v, plot::tick_label(v, step, hi)))
                .collect()
        }
        ColormapScale::Log => plot::log_ticks(lo, hi),
    };
    values
        .into_iter()
        .filter(|(v, _)| *v >= lo && *v <= hi * (1.0 + 1e-9))
        .map(|(value, label)| Tick {
            position: scale.position(value).clamp(0.0, 1.0),
            value,
            label,
        })
        .collect()
}

/// Where a colour bar goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Corner {
    TopLeft,
    TopRight,
}

/// The bar's pixel geometry in a picture of `view`: `(x, y, width, height)` of the
/// coloured strip.
pub fn bar_rect(view: &View, corner: Corner) -> (u32, u32, u32, u32) {
    let s = view.font_scale();
    let (pad, th) = (3 * s, font::text_height(s));
    let bar = bar_width(view);
    let x = match corner {
        Corner::TopLeft => view.margin as u32 + pad,
        Corner::TopRight => {
            (view.width as i64 - view.margin as i64 - (pad + bar) as i64).max(0) as u32
        }
    };
    let y = view.margin as u32 + pad + th + pad;
    (x, y, bar, th)
}

/// The bar's length: 60 glyph widths at the font's scale, at most half the picture.
fn bar_width(view: &View) -> u32 {
    let s = view.font_scale();
    (font::text_width("0", s) * 30).min(view.width / 2).max(2)
}

/// Draws the colour bar of `scale` (titled "density", or "density (log scale)") into
/// `pixmap` at `corner` of `view`.
pub fn draw_bar(pixmap: &mut Pixmap, view: &View, scale: &HeatScale, corner: Corner) {
    scene::paint(pixmap, Some(view), &bar_items(view, scale, corner));
}

/// The colour bar of `scale` at `corner` of `view` as scene items: the box, the title,
/// the strip (an image), the tick marks and their labels.
pub fn bar_items(view: &View, scale: &HeatScale, corner: Corner) -> Vec<Item> {
    let s = view.font_scale();
    let (pad, th) = (3 * s, font::text_height(s));
    let title = match scale.kind() {
        ColormapScale::Linear => "density",
        ColormapScale::Log => "density (log scale)",
    };
    let (x, y, bar, h) = bar_rect(view, corner);
    let ticks = bar_ticks(scale);
    let tick_len = 2 * s;
    // Labels centred under their ticks, kept when clear of the last kept one.
    let mut labels: Vec<(i64, &str)> = Vec::new();
    let mut end = i64::MIN;
    for t in &ticks {
        let cx = i64::from(x) + (t.position * f64::from(bar - 1)).round() as i64;
        let w = i64::from(font::text_width(&t.label, s));
        let left = cx - w / 2;
        if left > end {
            labels.push((left, &t.label));
            end = left + w + i64::from(2 * s);
        }
    }
    let text_left = labels
        .first()
        .map_or(i64::from(x), |l| l.0.min(i64::from(x)));
    let text_right = labels
        .iter()
        .map(|(l, t)| l + i64::from(font::text_width(t, s)))
        .max()
        .unwrap_or(0)
        .max(i64::from(x + bar))
        .max(i64::from(x + font::text_width(title, s)));
    let bottom = y + h + tick_len + pad + th;
    let text = |x: i64, y: u32, text: &str| Item::Text {
        x: x as f32,
        y: y as f32,
        scale: s,
        anchor: Anchor::Start,
        text: text.to_string(),
        rgb: palette::INK,
    };
    let mut items = vec![
        Item::Rect {
            x0: (text_left - i64::from(pad)) as f32,
            y0: (y - th - 2 * pad) as f32,
            x1: (text_right + i64::from(pad)) as f32,
            y1: (bottom + pad) as f32,
            rgb: palette::BACKGROUND,
            alpha: 0.85,
        },
        text(i64::from(x), y - th - pad, title),
    ];
    let mut strip = Vec::with_capacity((bar * h) as usize * 4);
    for _ in 0..h {
        for c in 0..bar {
            let rgb = colormap::sample(f64::from(c) / f64::from(bar - 1));
            strip.extend_from_slice(&[rgb[0], rgb[1], rgb[2], 255]);
        }
    }
    items.push(Item::Image {
        x: x as i32,
        y: y as i32,
        image: Image {
            width: bar,
            height: h,
            rgba: Arc::new(strip),
        },
    });
    for t in &ticks {
        let cx = x + (t.position * f64::from(bar - 1)).round() as u32;
        items.push(Item::Rect {
            x0: cx as f32,
            y0: (y + h) as f32,
            x1: (cx + s.div_ceil(2)) as f32,
            y1: (y + h + tick_len) as f32,
            rgb: palette::INK,
            alpha: 1.0,
        });
    }
    for (left, label) in labels {
        items.push(text(left, y + h + tick_len + pad / 2, label));
    }
    items
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Grid;
    use glam::DVec2;

    #[test]
    fn ticks_sit_at_their_values_colour() {
        let lin = HeatScale::fit(ColormapScale::Linear, [0.1, 2.0]);
        let t = bar_ticks(&lin);
        let labels: Vec<&str> = t.iter().map(|t| t.label.as_str()).collect();
        assert_eq!(labels, ["0", "0.5", "1.0", "1.5", "2.0"]);
        for tick in &t {
            assert!((tick.position - tick.value / 2.0).abs() < 1e-12, "{tick:?}");
        }
        let log = HeatScale::fit(ColormapScale::Log, [1e-4, 0.5, 1.0]);
        let t = bar_ticks(&log);
        let labels: Vec<&str> = t.iter().map(|t| t.label.as_str()).collect();
        assert_eq!(labels, ["1e-4", "0.001", "0.01", "0.1", "1"]);
        for (k, tick) in t.iter().enumerate() {
            assert!((tick.position - k as f64 / 4.0).abs() < 1e-12, "{tick:?}");
        }
        assert!(bar_ticks(&HeatScale::fit(ColormapScale::Linear, [])).is_empty());
    }

    #[test]
    fn the_bar_shows_the_colormap_and_its_ticks() {
        let grid = Grid::covering(DVec2::ZERO, DVec2::new(1.0, 1.0), 64);
        let view = View::new(&grid, 400);
        let scale = HeatScale::fit(ColormapScale::Linear, [0.25, 2.0]);
        for corner in [Corner::TopLeft, Corner::TopRight] {
            let mut p = Pixmap::new(view.width, view.height).unwrap();
            p.fill(tiny_skia::Color::WHITE);
            draw_bar(&mut p, &view, &scale, corner);
            let (x, y, w, h) = bar_rect(&view, corner);
            assert!(x + w <= view.width && y + h <= view.height);
            for tick in bar_ticks(&scale) {
                let cx = x + (tick.position * f64::from(w - 1)).round() as u32;
                let bar = p.pixel(cx, y + h / 2).unwrap();
                let want = scale.colour(tick.value);
                let got = [bar.red(), bar.green(), bar.blue()];
                // The column is the tick's position rounded to a pixel.
                let near = (0..3).all(|c| got[c].abs_diff(want[c]) <= 3);
                assert!(near, "{tick:?}: {got:?}, want {want:?}");
                let mark = p.pixel(cx, y + h).unwrap();
                assert_eq!([mark.red(), mark.green(), mark.blue()], palette::INK);
            }
            // Between two ticks the strip below the bar is the box, not a mark.
            let between = x + w / 8;
            let gap = p.pixel(between, y + h).unwrap();
            assert_ne!([gap.red(), gap.green(), gap.blue()], palette::INK);
        }
    }
}
