//! The summary figures of a run: `paths.png`, `initial.png`, `final.png`, `cost.png` and
//! `density.png`.
//!
//! # How it works
//! Every figure but the cost plot starts from the run's [`Backdrop`]. `paths.png` is the
//! seed's Fig. 2 top-left: the domain on white, each trajectory as a polyline, initial
//! positions as small black discs and final ones as larger red discs. `initial.png` and
//! `final.png` are frames of the first and last iteration without trajectories (Fig. 2's
//! bottom row). `density.png` is the heat map inside the domain with the density's centres
//! circled and a colour bar with ticks ([`colorbar`]), and `cost.png` is [`cost_plot`] (the cost and the largest step per iteration). The same
//! [`History`] and [`Snapshot`]s give the same bytes, whether they come from a live run or
//! from `covgrid render` reading one back.

use std::path::Path;

use glam::DVec2;
use tiny_skia::Pixmap;

use super::files::write_png;
use super::frame::{FrameRenderer, Snapshot};
use super::plot::cost_plot;
use super::{colorbar, draw, palette};
use crate::render::options::CostScale;
use crate::Result;

/// What a run did: each vehicle's trajectory and the cost per iteration.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct History {
    /// Per vehicle, its position at every iteration so far.
    pub trails: Vec<Vec<DVec2>>,
    /// (iteration, H) for every iteration so far.
    pub costs: Vec<(u32, f64)>,
    /// The largest step that led to each iteration (0 at iteration 0).
    pub max_steps: Vec<f64>,
}

impl History {
    /// Appends one iteration.
    pub fn push(&mut self, iteration: u32, cost: f64, max_step: f64, positions: &[DVec2]) {
        if self.trails.len() < positions.len() {
            self.trails.resize(positions.len(), Vec::new());
        }
        for (trail, &p) in self.trails.iter_mut().zip(positions) {
            trail.push(p);
        }
        self.costs.push((iteration, cost));
        self.max_steps.push(max_step);
    }
}

/// The figure names, in the order they are written.
pub const FIGURES: [&str; 5] = [
    "paths.png",
    "initial.png",
    "final.png",
    "cost.png",
    "density.png",
];

/// `paths.png`.
pub fn paths(renderer: &FrameRenderer, history: &History) -> Pixmap {
    let backdrop = renderer.backdrop();
    let view = renderer.view();
    let ui = view.ui();
    let mut pixmap = backdrop.blank();
    backdrop.paint_overlay(&mut pixmap);
    draw::polylines(
        &mut pixmap,
        view,
        &history.trails,
        palette::INK,
        0.8,
        1.2 * ui,
    );
    let ends = |pick: fn(&Vec<DVec2>) -> Option<&DVec2>| -> Vec<DVec2> {
        history.trails.iter().filter_map(pick).copied().collect()
    };
    draw::dots(
        &mut pixmap,
        view,
        &ends(|t| t.first()),
        2.5 * ui,
        palette::INK,
        0.0,
        palette::INK,
    );
    draw::dots(
        &mut pixmap,
        view,
        &ends(|t| t.last()),
        5.5 * ui,
        palette::FINAL,
        1.0 * ui,
        palette::INK,
    );
    pixmap
}

/// `density.png`.
pub fn density(renderer: &FrameRenderer) -> Pixmap {
    let backdrop = renderer.backdrop();
    let view = renderer.view();
    let mut pixmap = backdrop.blank();
    backdrop.paint_heat(&mut pixmap);
    backdrop.paint_overlay(&mut pixmap);
    draw::circles(
        &mut pixmap,
        view,
        backdrop.markers(),
        11.0 * view.ui(),
        palette::INK,
        2.0 * view.ui(),
    );
    colorbar::draw_bar(
        &mut pixmap,
        view,
        backdrop.heat_scale(),
        colorbar::Corner::TopLeft,
    );
    pixmap
}

/// Writes the five figures into `dir`. `renderer` draws φ at t = 0 (paths, initial,
/// density); `last_renderer` draws it at the last iteration's time (final), which differs
/// only for a density that moves. `cost_scale` is `[output] cost_scale`.
pub fn write_all(
    dir: &Path,
    cost_scale: CostScale,
    renderer: &FrameRenderer,
    last_renderer: &FrameRenderer,
    history: &History,
    initial: &Snapshot,
    last: &Snapshot,
) -> Result<()> {
    let size = renderer.view().width.max(renderer.view().height);
    let view = last_renderer.view();
    let figures = [
        paths(renderer, history),
        renderer.render(initial, &[], &initial.caption("initial", renderer.view())),
        last_renderer.render(last, &[], &last.caption("final", view)),
        cost_plot(&history.costs, &history.max_steps, size, cost_scale),
        density(renderer),
    ];
    for (name, pixmap) in FIGURES.iter().zip(&figures) {
        write_png(&dir.join(name), pixmap)?;
    }
    Ok(())
}
