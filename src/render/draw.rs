//! Anti-aliased vector marks in world coordinates, drawn with tiny-skia.
//!
//! # How it works
//! Every helper maps world points through the [`View`] into a tiny-skia path and fills or
//! strokes it with anti-aliasing. Marks of one kind (all dots, all crosses, all trails) go
//! into one path, since tiny-skia's cost is mostly per call. Polylines drop points closer
//! than a quarter pixel to the last one kept, so a long converged trajectory costs what it
//! shows, not what it stores.

use glam::DVec2;
use tiny_skia::{
    Color, FillRule, LineCap, LineJoin, Paint, PathBuilder, Pixmap, Stroke, Transform,
};

use super::view::View;

/// An RGB colour with an alpha in `[0, 1]`.
fn paint(rgb: [u8; 3], alpha: f32) -> Paint<'static> {
    let mut paint = Paint::default();
    paint.set_color(Color::from_rgba8(
        rgb[0],
        rgb[1],
        rgb[2],
        (alpha.clamp(0.0, 1.0) * 255.0).round() as u8,
    ));
    paint.anti_alias = true;
    paint
}

fn stroke(width: f32) -> Stroke {
    Stroke {
        width,
        line_cap: LineCap::Round,
        line_join: LineJoin::Round,
        ..Stroke::default()
    }
}

/// Strokes `path` in `rgb` at `alpha`, `width` pixels wide, round caps and joins.
fn stroke_with(pixmap: &mut Pixmap, path: &tiny_skia::Path, rgb: [u8; 3], alpha: f32, width: f32) {
    pixmap.stroke_path(
        path,
        &paint(rgb, alpha),
        &stroke(width),
        Transform::identity(),
        None,
    );
}

/// Appends the path through `points` (pixel-space decimated) to `pb`, closed when
/// `closed`.
fn push_polyline(pb: &mut PathBuilder, view: &View, points: &[DVec2], closed: bool) {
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

fn polygon_path(view: &View, points: &[DVec2]) -> Option<tiny_skia::Path> {
    let mut pb = PathBuilder::new();
    push_polyline(&mut pb, view, points, true);
    pb.finish()
}

/// Fills the polygon `points` (even-odd).
pub fn fill_polygon(pixmap: &mut Pixmap, view: &View, points: &[DVec2], rgb: [u8; 3], alpha: f32) {
    if let Some(path) = polygon_path(view, points) {
        pixmap.fill_path(
            &path,
            &paint(rgb, alpha),
            FillRule::EvenOdd,
            Transform::identity(),
            None,
        );
    }
}

/// Strokes the outline of polygon `points`, `width` pixels wide.
pub fn stroke_polygon(
    pixmap: &mut Pixmap,
    view: &View,
    points: &[DVec2],
    rgb: [u8; 3],
    width: f32,
) {
    if let Some(path) = polygon_path(view, points) {
        stroke_with(pixmap, &path, rgb, 1.0, width);
    }
}

/// Strokes the open polylines `lines` as one path (where they overlap, a translucent
/// colour does not darken twice).
pub fn polylines(
    pixmap: &mut Pixmap,
    view: &View,
    lines: &[Vec<DVec2>],
    rgb: [u8; 3],
    alpha: f32,
    width: f32,
) {
    let mut pb = PathBuilder::new();
    for line in lines.iter().filter(|l| l.len() >= 2) {
        push_polyline(&mut pb, view, line, false);
    }
    if let Some(path) = pb.finish() {
        stroke_with(pixmap, &path, rgb, alpha, width);
    }
}

fn circles_path(view: &View, centres: &[DVec2], radius: f32) -> Option<tiny_skia::Path> {
    let mut pb = PathBuilder::new();
    for &p in centres {
        let (x, y) = view.to_pixel(p);
        pb.push_circle(x, y, radius);
    }
    pb.finish()
}

/// Filled discs of `radius` pixels at `centres`, each with a ring `ring` pixels wide in
/// `ring_rgb` (none when `ring` is 0). One path for all: the cost is per call, not per disc.
pub fn dots(
    pixmap: &mut Pixmap,
    view: &View,
    centres: &[DVec2],
    radius: f32,
    rgb: [u8; 3],
    ring: f32,
    ring_rgb: [u8; 3],
) {
    if let Some(path) = circles_path(view, centres, radius) {
        pixmap.fill_path(
            &path,
            &paint(rgb, 1.0),
            FillRule::Winding,
            Transform::identity(),
            None,
        );
        if ring > 0.0 {
            stroke_with(pixmap, &path, ring_rgb, 1.0, ring);
        }
    }
}

/// Open circles of `radius` pixels at `centres`.
pub fn circles(
    pixmap: &mut Pixmap,
    view: &View,
    centres: &[DVec2],
    radius: f32,
    rgb: [u8; 3],
    width: f32,
) {
    if let Some(path) = circles_path(view, centres, radius) {
        stroke_with(pixmap, &path, rgb, 1.0, width);
    }
}

/// Crosses with arms `arm` pixels long at `centres`.
pub fn crosses(
    pixmap: &mut Pixmap,
    view: &View,
    centres: &[DVec2],
    arm: f32,
    rgb: [u8; 3],
    width: f32,
) {
    let mut pb = PathBuilder::new();
    for &p in centres {
        let (x, y) = view.to_pixel(p);
        pb.move_to(x - arm, y - arm);
        pb.line_to(x + arm, y + arm);
        pb.move_to(x - arm, y + arm);
        pb.line_to(x + arm, y - arm);
    }
    if let Some(path) = pb.finish() {
        stroke_with(pixmap, &path, rgb, 1.0, width);
    }
}

/// A straight segment between pixel points (for plots).
pub fn segment_px(pixmap: &mut Pixmap, a: (f32, f32), b: (f32, f32), rgb: [u8; 3], width: f32) {
    let mut pb = PathBuilder::new();
    pb.move_to(a.0, a.1);
    pb.line_to(b.0, b.1);
    if let Some(path) = pb.finish() {
        let mut s = stroke(width);
        s.line_cap = LineCap::Butt;
        pixmap.stroke_path(&path, &paint(rgb, 1.0), &s, Transform::identity(), None);
    }
}

/// Strokes the polyline through pixel points `points` (for plots).
pub fn polyline_px(pixmap: &mut Pixmap, points: &[(f32, f32)], rgb: [u8; 3], width: f32) {
    let mut pb = PathBuilder::new();
    for (k, &(x, y)) in points.iter().enumerate() {
        if k == 0 {
            pb.move_to(x, y);
        } else {
            pb.line_to(x, y);
        }
    }
    if let Some(path) = pb.finish() {
        stroke_with(pixmap, &path, rgb, 1.0, width);
    }
}

/// Fills the pixel rectangle `[x0, x1) × [y0, y1)` with `rgb` at `alpha`.
pub fn rect_px(pixmap: &mut Pixmap, x0: f32, y0: f32, x1: f32, y1: f32, rgb: [u8; 3], alpha: f32) {
    if let Some(r) = tiny_skia::Rect::from_ltrb(x0, y0, x1, y1) {
        let mut p = paint(rgb, alpha);
        p.anti_alias = false;
        pixmap.fill_rect(r, &p, Transform::identity(), None);
    }
}
