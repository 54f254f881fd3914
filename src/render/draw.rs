//! The raster backend's helpers: world polylines mapped to tiny-skia paths, strokes and
//! crisp rectangles ([`super::scene`] draws every item through them).
//!
//! # How it works
//! World points go through the [`View`] into a tiny-skia path. Marks of one kind (all
//! dots, all crosses, all trails) go into one path, since tiny-skia's cost is mostly per
//! call. Polylines drop points closer than a quarter pixel to the last one kept
//! ([`decimate`], [`push_polyline`]), so a long converged trajectory costs what it shows,
//! not what it stores.

use glam::DVec2;
use tiny_skia::{Color, LineCap, LineJoin, Paint, PathBuilder, Pixmap, Stroke, Transform};

use super::view::View;

/// A stroke `width` pixels wide with round caps and joins.
pub fn round_stroke(width: f32) -> Stroke {
    Stroke {
        width,
        line_cap: LineCap::Round,
        line_join: LineJoin::Round,
        ..Stroke::default()
    }
}

/// Appends the path through `points` (pixel-space decimated) to `pb`, closed when
/// `closed`.
pub fn push_polyline(pb: &mut PathBuilder, view: &View, points: &[DVec2], closed: bool) {
    let mut last: Option<(f32, f32)> = None;
    for &p in points {
        let (x, y) = view.to_pixel(p);
        match last {
            None => pb.move_to(x, y),
            Some((lx, ly)) if (x - lx).powi(2) + (y - ly).powi(2) < 1.0 / 16.0 => continue,
            Some(_) => pb.line_to(x, y),
        }
        last = Some((x, y));
    }
    if closed && last.is_some() {
        pb.close();
    }
}

/// The points of `points` that [`push_polyline`] keeps: each at least a quarter pixel from
/// the last one kept (so a scene holds what it shows, not what a run stored).
pub fn decimate(view: &View, points: &[DVec2]) -> Vec<DVec2> {
    let mut out = Vec::new();
    let mut last: Option<(f32, f32)> = None;
    for &p in points {
        let (x, y) = view.to_pixel(p);
        if let Some((lx, ly)) = last {
            if (x - lx).powi(2) + (y - ly).powi(2) < 1.0 / 16.0 {
                continue;
            }
        }
        out.push(p);
        last = Some((x, y));
    }
    out
}

/// A paint of one colour, `alpha` clamped to [0, 1] and rounded to 8 bits.
pub fn solid(rgb: [u8; 3], alpha: f32, anti_alias: bool) -> Paint<'static> {
    let mut paint = Paint::default();
    paint.set_color(Color::from_rgba8(
        rgb[0],
        rgb[1],
        rgb[2],
        (alpha.clamp(0.0, 1.0) * 255.0).round() as u8,
    ));
    paint.anti_alias = anti_alias;
    paint
}

/// Fills the pixel rectangle `[x0, x1) × [y0, y1)` with `rgb` at `alpha`, not
/// anti-aliased.
pub fn rect_px(pixmap: &mut Pixmap, x0: f32, y0: f32, x1: f32, y1: f32, rgb: [u8; 3], alpha: f32) {
    if let Some(r) = tiny_skia::Rect::from_ltrb(x0, y0, x1, y1) {
        let paint = solid(rgb, alpha, false);
        pixmap.fill_rect(r, &paint, Transform::identity(), None);
    }
}
