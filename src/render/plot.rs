//! `cost.png`: the cost H against the iteration and, on a second panel below sharing the
//! iteration axis, the largest step of each iteration, with labelled axes and numeric ticks.
//!
//! # How it works
//! The plot boxes leave room on the left for the widest tick label and below for the tick
//! labels and the axis title. The cost panel's y-axis is linear or logarithmic
//! ([`cost_axis`]: `[output] cost_scale`, by default log when H spans more than one
//! decade); the step panel's is logarithmic, since steps shrink by orders of magnitude as
//! the vehicles converge. A log axis is ticked at powers of ten ([`log_ticks`]), with their
//! 2 and 5 multiples on a short range. Linear-axis ticks are "nice" numbers (1, 2 or 5 times a power of ten)
//! chosen for about six intervals along a linear axis; their labels carry just enough
//! decimals for the step, or switch to exponent notation for very small or large values.
//! Grid lines, the box and tick marks are drawn crisp on pixel centres; the curve is an
//! anti-aliased polyline. The plot is a [`Scene`] built through a [`Canvas`], which the
//! sweep's plot (`sweep.png`) shares.

use glam::DVec2;
use tiny_skia::Pixmap;

use super::options::CostScale;
use super::scene::{Anchor, Cap, Coords, Item, Scene};
use super::{font, palette};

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

/// The kind of a plot's y-axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    Linear,
    Log,
}

/// The axis of the cost panel for `costs` under `[output] cost_scale`: [`CostScale::Auto`]
/// takes a log axis when every finite cost is positive and the largest is more than
/// [`LOG_SPAN`] times the smallest (more than one decade); [`CostScale::Log`] takes one whenever
/// every finite cost is positive.
pub fn cost_axis(costs: &[(u32, f64)], scale: CostScale) -> Axis {
    let finite = || costs.iter().map(|c| c.1).filter(|c| c.is_finite());
    let positive = finite().next().is_some() && finite().all(|c| c > 0.0);
    let (lo, hi) = finite().fold((f64::INFINITY, 0.0f64), |(lo, hi), c| {
        (lo.min(c), hi.max(c))
    });
    match scale {
        CostScale::Linear => Axis::Linear,
        CostScale::Log if positive => Axis::Log,
        CostScale::Auto if positive && hi > LOG_SPAN * lo => Axis::Log,
        _ => Axis::Linear,
    }
}

/// The ratio of the largest to the smallest cost beyond which [`CostScale::Auto`] takes a
/// log axis: one decade. (paper-fig2's H falls from 11.9 to 0.345, 1.5 decades, and is a
/// flat line on a linear axis after its first ten iterations.)
pub const LOG_SPAN: f64 = 10.0;

/// Log-axis ticks inside `[lo, hi]` (both positive): the powers of ten, and their 2 and 5
/// multiples when the range holds fewer than three powers of ten; each as (value, label).
pub fn log_ticks(lo: f64, hi: f64) -> Vec<(f64, String)> {
    let (a, b) = (lo.log10().floor(), hi.log10().ceil());
    if !(a.is_finite() && b.is_finite() && b - a <= MAX_TICKS) {
        return Vec::new();
    }
    let decades = (a as i32..=b as i32).filter(|&k| {
        let v = 10f64.powi(k);
        v >= lo * (1.0 - 1e-9) && v <= hi * (1.0 + 1e-9)
    });
    let mantissas: &[u32] = if decades.count() >= 3 {
        &[1]
    } else {
        &[1, 2, 5]
    };
    let mut out = Vec::new();
    for k in a as i32..=b as i32 {
        for &m in mantissas {
            let v = f64::from(m) * 10f64.powi(k);
            if v >= lo * (1.0 - 1e-9) && v <= hi * (1.0 + 1e-9) {
                let label = if (-3..=4).contains(&k) {
                    let decimals = (-k).max(0) as usize;
                    format!("{v:.decimals$}")
                } else {
                    format!("{m}e{k}")
                };
                out.push((v, label));
            }
        }
    }
    // Thin a crowded axis to every second or third power of ten.
    let stride = out.len().div_ceil(8).max(1);
    out.into_iter().step_by(stride).collect()
}

/// One panel's y-axis: its kind, range (log10 of the values for a log axis) and ticks.
struct YAxis {
    axis: Axis,
    lo: f64,
    hi: f64,
    ticks: Vec<(f64, String)>,
}

impl YAxis {
    /// The axis over the values `ys` (for a log axis, the positive ones).
    fn new(ys: &[f64], axis: Axis) -> YAxis {
        let (mut lo, mut hi) = ys
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &y| {
                (lo.min(y), hi.max(y))
            });
        if ys.is_empty() {
            (lo, hi) = match axis {
                Axis::Linear => (0.0, 1.0),
                Axis::Log => (0.1, 1.0),
            };
        }
        match axis {
            Axis::Linear => {
                let pad = ((hi - lo) * 0.05).max(hi.abs().max(1e-300) * 1e-3);
                let (lo, hi) = (lo - pad, hi + pad);
                let (values, step) = ticks(lo, hi, 6, 0.0);
                let largest = lo.abs().max(hi.abs());
                let ticks = values
                    .iter()
                    .map(|&v| (v, tick_label(v, step, largest)))
                    .collect();
                YAxis {
                    axis,
                    lo,
                    hi,
                    ticks,
                }
            }
            Axis::Log => {
                let (l, h) = (lo.log10(), hi.log10());
                let pad = ((h - l) * 0.05).max(0.05);
                let (l, h) = (l - pad, h + pad);
                let ticks = log_ticks(10f64.powf(l), 10f64.powf(h))
                    .into_iter()
                    .map(|(v, label)| (v.log10(), label))
                    .collect();
                YAxis {
                    axis,
                    lo: l,
                    hi: h,
                    ticks,
                }
            }
        }
    }

    /// Where value `y` goes on the axis (its log10 on a log axis).
    fn coordinate(&self, y: f64) -> f64 {
        match self.axis {
            Axis::Linear => y,
            Axis::Log => y.log10(),
        }
    }
}

/// A plot under construction: its scene and the sizes every plot shares, in pixels at
/// `width` (text scale, line widths, the gap between marks and labels). `cost.png` and the
/// sweep's `sweep.png` are both drawn through it.
pub struct Canvas {
    pub scene: Scene,
    /// Mark size multiplier: 1 at 800 pixels wide.
    pub ui: f32,
    /// Text scale ([`font`]).
    pub fs: u32,
    /// Height of a line of text.
    pub th: f32,
    /// The gap between a mark and its label.
    pub gap: f32,
    /// Width of grid lines, ticks and boxes: whole pixels.
    pub line: f32,
}

impl Canvas {
    /// An empty plot `width × height` pixels, white.
    pub fn new(width: u32, height: u32) -> Canvas {
        let ui = width as f32 / 800.0;
        let fs = ((width as f32 / 400.0).round() as u32).max(1);
        let mut scene = Scene::new(width, height, None);
        scene.background = [255, 255, 255];
        Canvas {
            scene,
            ui,
            fs,
            th: font::text_height(fs) as f32,
            gap: 6.0 * ui,
            line: ui.max(1.0).round(),
        }
    }

    /// `v` on a pixel centre when lines are an odd number of pixels wide, so they are crisp.
    pub fn crisp(&self, v: f32) -> f32 {
        v.round() + if self.line as i32 % 2 == 1 { 0.5 } else { 0.0 }
    }

    /// A straight segment of width [`Canvas::line`], butt ends.
    pub fn segment(&mut self, a: (f32, f32), b: (f32, f32), rgb: [u8; 3]) {
        let p = |(x, y): (f32, f32)| DVec2::new(f64::from(x), f64::from(y));
        self.scene.push(Item::Stroke {
            coords: Coords::Pixel,
            lines: vec![vec![p(a), p(b)]],
            closed: false,
            rgb,
            alpha: 1.0,
            width: self.line,
            cap: Cap::Butt,
        });
    }

    /// A polyline through pixel points, round caps and joins.
    pub fn polyline(&mut self, points: &[(f32, f32)], rgb: [u8; 3], width: f32) {
        self.scene.push(Item::Stroke {
            coords: Coords::Pixel,
            lines: vec![points
                .iter()
                .map(|&(x, y)| DVec2::new(f64::from(x), f64::from(y)))
                .collect()],
            closed: false,
            rgb,
            alpha: 1.0,
            width,
            cap: Cap::Round,
        });
    }

    /// A filled square of half-side `r` centred on `(x, y)`.
    pub fn square(&mut self, (x, y): (f32, f32), r: f32, rgb: [u8; 3]) {
        self.scene.push(Item::Rect {
            x0: x - r,
            y0: y - r,
            x1: x + r,
            y1: y + r,
            rgb,
            alpha: 1.0,
        });
    }

    /// A line of text with its top at `y`, anchored at `x`.
    pub fn text(&mut self, x: f32, y: f32, anchor: Anchor, text: &str) {
        self.scene.push(Item::Text {
            x,
            y,
            scale: self.fs,
            anchor,
            text: text.to_string(),
            rgb: palette::INK,
        });
    }

    /// Width of `text` in pixels.
    pub fn text_width(&self, text: &str) -> f32 {
        font::text_width(text, self.fs) as f32
    }

    /// Horizontal grid lines from `left` to `right` at each tick's pixel y (made crisp),
    /// with a tick mark left of `left` when `marks`, and the label right-aligned before it.
    pub fn y_ticks(&mut self, left: f32, right: f32, ticks: &[(f32, String)], marks: bool) {
        for (y, label) in ticks {
            let y = self.crisp(*y);
            self.segment((left, y), (right, y), palette::GRID_LINE);
            if marks {
                self.segment((left - self.gap, y), (left, y), palette::INK);
            }
            let x = left - 1.5 * self.gap;
            self.text(x, y - self.th / 2.0, Anchor::End, label);
        }
    }

    /// Vertical grid lines from `top` to `bottom` at each pixel x (made crisp), with a tick
    /// mark below `bottom` when `marks`.
    pub fn x_grid(&mut self, top: f32, bottom: f32, xs: &[f32], marks: bool) {
        for &x in xs {
            let x = self.crisp(x);
            self.segment((x, top), (x, bottom), palette::GRID_LINE);
            if marks {
                self.segment((x, bottom), (x, bottom + self.gap), palette::INK);
            }
        }
    }

    /// Labels centred under pixel xs (made crisp), their tops at `y`.
    pub fn x_labels(&mut self, y: f32, ticks: &[(f32, String)]) {
        for (x, label) in ticks {
            let x = self.crisp(*x);
            self.text(x, y, Anchor::Middle, label);
        }
    }
}

/// The plot of `costs` (iteration, H) and, below it on the same iterations, each
/// iteration's largest step `max_steps` (from iteration 1; log axis), at `size` pixels wide.
/// The cost panel's axis follows [`cost_axis`].
pub fn cost_plot(costs: &[(u32, f64)], max_steps: &[f64], size: u32, scale: CostScale) -> Pixmap {
    cost_scene(costs, max_steps, size, scale).rasterize()
}

/// [`cost_plot`]'s drawing description.
pub fn cost_scene(costs: &[(u32, f64)], max_steps: &[f64], size: u32, scale: CostScale) -> Scene {
    let width = size.clamp(64, 8192);
    let height = (f64::from(width) * 0.82).round() as u32;
    let mut c = Canvas::new(width, height);
    let (ui, th, gap) = (c.ui, c.th, c.gap);
    let axis = cost_axis(costs, scale);
    let points: Vec<(f64, f64)> = costs
        .iter()
        .filter(|(_, c)| c.is_finite() && (axis == Axis::Linear || *c > 0.0))
        .map(|&(k, c)| (f64::from(k), c))
        .collect();
    let steps: Vec<(f64, f64)> = costs
        .iter()
        .zip(max_steps)
        .filter(|(&(k, _), s)| k > 0 && s.is_finite() && **s > 0.0)
        .map(|(&(k, _), &s)| (f64::from(k), s))
        .collect();
    let (x_lo, x_hi) = match (costs.first(), costs.last()) {
        (Some(a), Some(b)) if b.0 > a.0 => (f64::from(a.0).min(0.0), f64::from(b.0)),
        _ => (0.0, 1.0),
    };
    let ys = |p: &[(f64, f64)]| p.iter().map(|q| q.1).collect::<Vec<f64>>();
    let panels = [
        (YAxis::new(&ys(&points), axis), &points, "cost H"),
        (YAxis::new(&ys(&steps), Axis::Log), &steps, "largest step"),
    ];
    let (x_ticks, x_step) = ticks(x_lo, x_hi, 6, 1.0);
    let x_labels: Vec<String> = x_ticks
        .iter()
        .map(|&v| tick_label(v, x_step, x_hi.abs()))
        .collect();

    let widest = panels
        .iter()
        .flat_map(|p| p.0.ticks.iter())
        .map(|(_, l)| c.text_width(l))
        .fold(0.0f32, f32::max);
    let (left, right) = (
        (widest + 3.0 * gap).round(),
        (width as f32 - 4.0 * gap).round(),
    );
    // The cost panel takes 60% of the height between the titles, the step panel the rest.
    let top = (th + 3.0 * gap).round();
    let bottom = (height as f32 - 2.0 * th - 4.0 * gap).round();
    let split = (top + 0.6 * (bottom - top - (th + 4.0 * gap))).round();
    let boxes = [(top, split), ((split + th + 4.0 * gap).round(), bottom)];
    let px = |x: f64| left + ((x - x_lo) / (x_hi - x_lo)) as f32 * (right - left);
    let xs: Vec<f32> = x_ticks.iter().map(|&v| px(v)).collect();

    for ((y_axis, curve_points, title), &(top, bottom)) in panels.iter().zip(&boxes) {
        let py =
            |y: f64| bottom - ((y - y_axis.lo) / (y_axis.hi - y_axis.lo)) as f32 * (bottom - top);
        let y_ticks: Vec<(f32, String)> = y_axis
            .ticks
            .iter()
            .map(|(v, l)| (py(*v), l.clone()))
            .collect();
        c.y_ticks(left, right, &y_ticks, true);
        c.x_grid(top, bottom, &xs, true);
        let (l, r, t, b) = (c.crisp(left), c.crisp(right), c.crisp(top), c.crisp(bottom));
        c.polyline(
            &[(l, t), (r, t), (r, b), (l, b), (l, t)],
            palette::INK,
            c.line,
        );
        let curve: Vec<(f32, f32)> = curve_points
            .iter()
            .map(|&(x, y)| (px(x), py(y_axis.coordinate(y))))
            .collect();
        if curve.len() == 1 {
            c.square(curve[0], 2.0 * ui, palette::CURVE);
        }
        c.polyline(&curve, palette::CURVE, 2.0 * ui);
        let title = match (y_axis.axis, *title) {
            (Axis::Log, "cost H") => "cost H (log scale)",
            (_, t) => t,
        };
        let x = (left - widest - 1.5 * gap).max(gap);
        c.text(x, top - th - 1.5 * gap, Anchor::Start, title);
    }
    let bottom = boxes[1].1;
    let labels: Vec<(f32, String)> = xs.iter().copied().zip(x_labels).collect();
    c.x_labels(bottom + 1.5 * gap, &labels);
    c.text(
        (left + right) / 2.0,
        height as f32 - th - gap,
        Anchor::Middle,
        "iteration",
    );
    c.scene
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
        let plot =
            |costs: &[(u32, f64)], steps: &[f64], size, scale| cost_plot(costs, steps, size, scale);
        assert_eq!(plot(&[], &[], 400, CostScale::Auto).width(), 400);
        for scale in [CostScale::Auto, CostScale::Linear, CostScale::Log] {
            let huge = [(0, -1e308), (1, 1e308), (2, 0.0)];
            assert_eq!(plot(&huge, &[0.0, 1e308, -1.0], 100, scale).width(), 100);
            let tiny = [(0, 1e-300), (1, 1e-300)];
            assert_eq!(plot(&tiny, &[0.0, 1e-300], 100, scale).width(), 100);
            let spread = [(0, 1e300), (1, 1e-300)];
            assert_eq!(plot(&spread, &[0.0, f64::MAX], 100, scale).width(), 100);
            let nan = [(0, f64::NAN), (3, 1.0)];
            assert_eq!(plot(&nan, &[0.0, f64::NAN], 100, scale).height(), 82);
        }
        assert!(ticks(f64::NEG_INFINITY, f64::INFINITY, 6, 0.0).0.is_empty());
        assert!(log_ticks(0.0, f64::INFINITY).is_empty());
    }

    #[test]
    fn the_cost_axis_is_log_beyond_one_decade_or_when_asked() {
        let curve = |hi: f64, lo: f64| -> Vec<(u32, f64)> {
            (0..50)
                .map(|k| (k, lo + (hi - lo) * (-(f64::from(k)) / 5.0).exp()))
                .collect()
        };
        assert_eq!(cost_axis(&curve(12.0, 0.1), CostScale::Auto), Axis::Log);
        assert_eq!(cost_axis(&curve(1.2, 0.1), CostScale::Auto), Axis::Log);
        assert_eq!(cost_axis(&curve(0.9, 0.1), CostScale::Auto), Axis::Linear);
        assert_eq!(cost_axis(&curve(1.0, 1.0), CostScale::Auto), Axis::Linear);
        assert_eq!(
            cost_axis(&curve(12.0, 0.1), CostScale::Linear),
            Axis::Linear
        );
        assert_eq!(cost_axis(&curve(1.0, 1.0), CostScale::Log), Axis::Log);
        // No log axis for a zero or negative cost, whatever is asked; NaN is skipped.
        let mut with_zero = curve(12.0, 0.1);
        with_zero.push((50, 0.0));
        assert_eq!(cost_axis(&with_zero, CostScale::Log), Axis::Linear);
        assert_eq!(cost_axis(&with_zero, CostScale::Auto), Axis::Linear);
        let mut with_nan = curve(12.0, 0.1);
        with_nan.push((50, f64::NAN));
        assert_eq!(cost_axis(&with_nan, CostScale::Auto), Axis::Log);
        assert_eq!(cost_axis(&[], CostScale::Log), Axis::Linear);
    }

    #[test]
    fn log_ticks_are_powers_of_ten_or_their_multiples_on_a_short_range() {
        let labels =
            |lo, hi| -> Vec<String> { log_ticks(lo, hi).into_iter().map(|t| t.1).collect() };
        assert_eq!(labels(0.3, 12.0), ["0.5", "1", "2", "5", "10"]);
        assert_eq!(
            labels(0.9e-6, 0.04),
            ["1e-6", "1e-5", "1e-4", "0.001", "0.01"]
        );
        // 81 powers of ten, every 11th kept.
        let wide = labels(1e-40, 1e40);
        assert_eq!(
            wide,
            ["1e-40", "1e-29", "1e-18", "1e-7", "10000", "1e15", "1e26", "1e37"]
        );
        assert_eq!(labels(2e5, 6e5), ["2e5", "5e5"]);
    }
}
