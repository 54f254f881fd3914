//! `cost.png`: the cost H against the iteration, with labelled axes and numeric ticks.
//!
//! # How it works
//! The plot box leaves room on the left for the widest tick label and below for the tick
//! labels and the axis title. Ticks are "nice" numbers (1, 2 or 5 times a power of ten)
//! chosen for about six intervals along each axis; their labels carry just enough
//! decimals for the step, or switch to exponent notation for very small or large values.
//! Grid lines, the box and tick marks are drawn crisp on pixel centres; the curve is an
//! anti-aliased tiny-skia polyline.

use tiny_skia::Pixmap;

use super::{draw, font, palette};

/// Tick values `k · step` inside `[lo, hi]`, with `step` a nice number near
/// `(hi − lo) / target`, and the step.
pub fn ticks(lo: f64, hi: f64, target: u32, min_step: f64) -> (Vec<f64>, f64) {
    let raw = ((hi - lo) / f64::from(target.max(1)))
        .max(min_step)
        .max(f64::MIN_POSITIVE);
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|&s| s >= raw * (1.0 - 1e-9))
        .unwrap_or(10.0 * mag);
    let (first, last) = ((lo / step - 1e-9).ceil(), (hi / step + 1e-9).floor());
    if !(first.is_finite() && last.is_finite() && last - first <= MAX_TICKS) {
        // Only a range beyond f64 (from corrupt input) gets here: draw no ticks.
        return (Vec::new(), step);
    }
    (
        (first as i64..=last as i64)
            .map(|k| k as f64 * step)
            .collect(),
        step,
    )
}

/// Most ticks an axis gets.
const MAX_TICKS: f64 = 100.0;

/// The label of tick `v` on an axis whose ticks are `step` apart.
pub fn tick_label(v: f64, step: f64, largest: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    if !(1e-3..1e6).contains(&largest) {
        let digits = ((largest / step).log10().ceil().max(0.0) as usize).min(6);
        return format!("{v:.digits$e}");
    }
    let decimals = (-step.log10().floor()).clamp(0.0, 9.0) as usize;
    format!("{v:.decimals$}")
}

/// The plot of `costs` (iteration, H) at `size` pixels wide.
pub fn cost_plot(costs: &[(u32, f64)], size: u32) -> Pixmap {
    let width = size.clamp(64, 8192);
    let height = (f64::from(width) * 0.62).round() as u32;
    let ui = width as f32 / 800.0;
    let fs = ((width as f32 / 400.0).round() as u32).max(1);
    let mut pixmap = Pixmap::new(width, height).expect("plot sizes are 64 to 8192 pixels");
    pixmap.fill(tiny_skia::Color::WHITE);
    let points: Vec<(f64, f64)> = costs
        .iter()
        .filter(|(_, c)| c.is_finite())
        .map(|&(k, c)| (f64::from(k), c))
        .collect();
    let (x_lo, x_hi) = match (points.first(), points.last()) {
        (Some(a), Some(b)) if b.0 > a.0 => (a.0.min(0.0), b.0),
        _ => (0.0, 1.0),
    };
    let (mut y_lo, mut y_hi) = points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.1), hi.max(p.1))
        });
    if points.is_empty() {
        (y_lo, y_hi) = (0.0, 1.0);
    }
    let pad = ((y_hi - y_lo) * 0.05).max(y_hi.abs().max(1e-300) * 1e-3);
    (y_lo, y_hi) = (y_lo - pad, y_hi + pad);
    let (y_ticks, y_step) = ticks(y_lo, y_hi, 6, 0.0);
    let (x_ticks, x_step) = ticks(x_lo, x_hi, 6, 1.0);
    let y_largest = y_lo.abs().max(y_hi.abs());
    let y_labels: Vec<String> = y_ticks
        .iter()
        .map(|&v| tick_label(v, y_step, y_largest))
        .collect();
    let x_labels: Vec<String> = x_ticks
        .iter()
        .map(|&v| tick_label(v, x_step, x_hi.abs()))
        .collect();

    let th = font::text_height(fs) as f32;
    let gap = 6.0 * ui;
    let widest = y_labels
        .iter()
        .map(|l| font::text_width(l, fs))
        .max()
        .unwrap_or(0) as f32;
    let (left, right) = (
        (widest + 3.0 * gap).round(),
        (width as f32 - 4.0 * gap).round(),
    );
    let (top, bottom) = (
        (th + 3.0 * gap).round(),
        (height as f32 - 2.0 * th - 4.0 * gap).round(),
    );
    let px = |x: f64| left + ((x - x_lo) / (x_hi - x_lo)) as f32 * (right - left);
    let py = |y: f64| bottom - ((y - y_lo) / (y_hi - y_lo)) as f32 * (bottom - top);
    let line = ui.max(1.0).round();
    let crisp = |v: f32| v.round() + if line as i32 % 2 == 1 { 0.5 } else { 0.0 };

    for (&v, label) in y_ticks.iter().zip(&y_labels) {
        let y = crisp(py(v));
        draw::segment_px(&mut pixmap, (left, y), (right, y), palette::GRID_LINE, line);
        draw::segment_px(&mut pixmap, (left - gap, y), (left, y), palette::INK, line);
        let tw = font::text_width(label, fs) as f32;
        font::draw_text(
            &mut pixmap,
            (left - 1.5 * gap - tw) as i32,
            (y - th / 2.0) as i32,
            fs,
            label,
            palette::INK,
        );
    }
    for (&v, label) in x_ticks.iter().zip(&x_labels) {
        let x = crisp(px(v));
        draw::segment_px(&mut pixmap, (x, top), (x, bottom), palette::GRID_LINE, line);
        draw::segment_px(
            &mut pixmap,
            (x, bottom),
            (x, bottom + gap),
            palette::INK,
            line,
        );
        let tw = font::text_width(label, fs) as f32;
        font::draw_text(
            &mut pixmap,
            (x - tw / 2.0) as i32,
            (bottom + 1.5 * gap) as i32,
            fs,
            label,
            palette::INK,
        );
    }
    let (l, r, t, b) = (crisp(left), crisp(right), crisp(top), crisp(bottom));
    draw::polyline_px(
        &mut pixmap,
        &[(l, t), (r, t), (r, b), (l, b), (l, t)],
        palette::INK,
        line,
    );

    let curve: Vec<(f32, f32)> = points.iter().map(|&(x, y)| (px(x), py(y))).collect();
    if curve.len() == 1 {
        draw::rect_px(
            &mut pixmap,
            curve[0].0 - 2.0 * ui,
            curve[0].1 - 2.0 * ui,
            curve[0].0 + 2.0 * ui,
            curve[0].1 + 2.0 * ui,
            palette::CURVE,
            1.0,
        );
    }
    draw::polyline_px(&mut pixmap, &curve, palette::CURVE, 2.0 * ui);

    let title = "iteration";
    let tw = font::text_width(title, fs) as f32;
    font::draw_text(
        &mut pixmap,
        ((left + right - tw) / 2.0) as i32,
        (height as f32 - th - gap) as i32,
        fs,
        title,
        palette::INK,
    );
    font::draw_text(
        &mut pixmap,
        (left - widest - 1.5 * gap).max(gap) as i32,
        gap as i32,
        fs,
        "cost H",
        palette::INK,
    );
    pixmap
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nice_ticks_and_labels() {
        let (t, step) = ticks(0.0, 200.0, 6, 1.0);
        assert_eq!(step, 50.0);
        assert_eq!(t, vec![0.0, 50.0, 100.0, 150.0, 200.0]);
        let (t, step) = ticks(0.013, 0.31, 6, 0.0);
        assert_eq!(step, 0.05);
        assert_eq!(t.len(), 6);
        assert_eq!(tick_label(t[1], step, 0.31), "0.10");
        let (t, step) = ticks(0.0, 3.0, 6, 1.0);
        assert_eq!((t.len(), step), (4, 1.0));
        assert_eq!(tick_label(2.5e-5, 5e-6, 3e-5), "2.5e-5");
        assert_eq!(tick_label(0.0, 5e-6, 3e-5), "0");
    }

    #[test]
    fn a_plot_of_nothing_or_one_point_or_huge_values_draws() {
        assert_eq!(cost_plot(&[], 400).width(), 400);
        assert_eq!(
            cost_plot(&[(0, -1e308), (1, 1e308), (2, 0.0)], 100).width(),
            100
        );
        assert_eq!(cost_plot(&[(0, 1e-300), (1, 1e-300)], 100).width(), 100);
        assert!(ticks(f64::NEG_INFINITY, f64::INFINITY, 6, 0.0).0.is_empty());
        assert_eq!(cost_plot(&[(0, f64::NAN), (3, 1.0)], 100).height(), 62);
    }
}
