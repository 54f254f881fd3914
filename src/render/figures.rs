//! The summary figures of a run: `paths`, `initial`, `final`, `cost` and `density`, each
//! as PNG, SVG or PDF (`[output] figures`).
//!
//! # How it works
//! Each figure is one [`Scene`] (a display list), written in every chosen format from that
//! one description ([`encode`]): rasterized for PNG, written out for SVG, converted from
//! the SVG for PDF ([`vector`]). Every figure but the cost plot uses the run's
//! [`Backdrop`](super::Backdrop): its view, its heat map (embedded as an image), its domain
//! and obstacle polygons. `paths` is the seed's Fig. 2 top-left: the domain on white, each
//! trajectory as a polyline, initial positions as small black discs and final ones as
//! larger red discs. `initial` and `final` are the first and last iteration's partition
//! ([`partition`]: exact cell polygons under L2) without trajectories (Fig. 2's bottom
//! row). `density` is the heat map inside the domain with the density's centres circled
//! and a colour bar with ticks ([`colorbar`]), and `cost` is the plot of
//! [`cost_scene`](super::plot::cost_scene) (the cost and the largest step per iteration).
//! The same [`History`] and [`Snapshot`]s give the same bytes, whether they come from a
//! live run or from `covgrid render` reading one back.

use std::path::Path;

use glam::DVec2;

use super::files::{encode_png, write_atomic};
use super::frame::{caption_items, FrameRenderer, Snapshot};
use super::options::{CostScale, FigureFormat};
use super::plot::cost_scene;
use super::scene::{Cap, Coords, Item, Scene};
use super::{colorbar, draw, palette, vector};
use crate::error::Error;
use crate::voronoi;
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

/// The figure names (without extension), in the order they are written.
pub const FIGURES: [&str; 5] = ["paths", "initial", "final", "cost", "density"];

/// The heat map inside the domain, as the figures' backdrop image.
fn heat(renderer: &FrameRenderer) -> Item {
    Item::Image {
        x: 0,
        y: 0,
        image: renderer.backdrop().heat_image(),
    }
}

/// A scene of `renderer`'s view, its items in world coordinates where they are marks.
fn blank(renderer: &FrameRenderer) -> Scene {
    let view = *renderer.view();
    Scene::new(view.width, view.height, Some(view))
}

/// `paths`: the domain on white, each trajectory as a polyline, initial positions as small
/// black discs and final ones as larger red discs.
pub fn paths(renderer: &FrameRenderer, history: &History) -> Scene {
    let view = renderer.view();
    let ui = view.ui();
    let mut scene = blank(renderer);
    scene.items.extend(renderer.backdrop().domain_items());
    scene.push(Item::Stroke {
        coords: Coords::World,
        lines: history
            .trails
            .iter()
            .filter(|t| t.len() >= 2)
            .map(|t| draw::decimate(view, t))
            .collect(),
        closed: false,
        rgb: palette::INK,
        alpha: 0.8,
        width: 1.2 * ui,
        cap: Cap::Round,
    });
    let ends = |pick: fn(&Vec<DVec2>) -> Option<&DVec2>| -> Vec<DVec2> {
        history.trails.iter().filter_map(pick).copied().collect()
    };
    scene.push(Item::Dots {
        coords: Coords::World,
        centres: ends(|t| t.first()),
        radius: 2.5 * ui,
        fill: Some(palette::INK),
        ring: None,
    });
    scene.push(Item::Dots {
        coords: Coords::World,
        centres: ends(|t| t.last()),
        radius: 5.5 * ui,
        fill: Some(palette::FINAL),
        ring: Some((palette::INK, 1.0 * ui)),
    });
    scene
}

/// `initial` and `final`: the Voronoi partition of `state` like a frame without
/// trajectories. Under L2 the cells are the exact polygons of the vehicles' positions
/// clipped to the domain ([`voronoi::cells`]), tinted over the heat map and outlined, with
/// the obstacles drawn over them; under L1 and L∞ the cells are the frame's pixels (an
/// image), since their boundaries are not bisector lines.
pub fn partition(renderer: &FrameRenderer, state: &Snapshot, caption: &str) -> Scene {
    let backdrop = renderer.backdrop();
    let view = renderer.view();
    let mut scene = blank(renderer);
    if backdrop.l2() {
        scene.push(heat(renderer));
        let cells = voronoi::cells(backdrop.boundary(), &state.positions);
        let keep = palette::TINT_WEIGHT as f32 / 256.0;
        for (k, cell) in cells.iter().enumerate().filter(|(_, c)| !c.is_empty()) {
            scene.push(Item::Fill {
                coords: Coords::World,
                parts: vec![cell.clone()],
                rgb: palette::vehicle(k as u32),
                alpha: keep,
                id: Some(format!("cell-{k}")),
            });
        }
        scene.push(Item::Stroke {
            coords: Coords::World,
            lines: cells.into_iter().filter(|c| !c.is_empty()).collect(),
            closed: true,
            rgb: palette::CELL_EDGE,
            alpha: 1.0,
            width: view.ui().round().max(1.0),
            cap: Cap::Round,
        });
    } else {
        scene.push(Item::Image {
            x: 0,
            y: 0,
            image: renderer.cells_image(state),
        });
    }
    scene.items.extend(backdrop.domain_items());
    scene.items.extend(renderer.marks(state));
    if !caption.is_empty() {
        scene.items.extend(caption_items(view, caption));
    }
    scene
}

/// `density`: the heat map inside the domain with the density's centres circled and a
/// colour bar with ticks.
pub fn density(renderer: &FrameRenderer) -> Scene {
    let backdrop = renderer.backdrop();
    let view = renderer.view();
    let mut scene = blank(renderer);
    scene.push(heat(renderer));
    scene.items.extend(backdrop.domain_items());
    scene.push(Item::Dots {
        coords: Coords::World,
        centres: backdrop.markers().to_vec(),
        radius: 11.0 * view.ui(),
        fill: None,
        ring: Some((palette::INK, 2.0 * view.ui())),
    });
    scene.items.extend(colorbar::bar_items(
        view,
        backdrop.heat_scale(),
        colorbar::Corner::TopLeft,
    ));
    scene
}

/// The bytes of `scene` as a file of `format`.
pub fn encode(scene: &Scene, format: FigureFormat) -> Result<Vec<u8>, String> {
    match format {
        FigureFormat::Png => encode_png(&scene.rasterize()).map_err(|e| e.to_string()),
        FigureFormat::Svg => Ok(scene.to_svg().into_bytes()),
        FigureFormat::Pdf => vector::svg_to_pdf(&scene.to_svg()),
    }
}

/// Writes `scene` as `dir/NAME.EXT` for each of `formats`, each file under a temporary
/// name first and renamed into place, so none is ever half-written.
pub fn write_scene(dir: &Path, name: &str, scene: &Scene, formats: &[FigureFormat]) -> Result<()> {
    for &format in formats {
        let path = dir.join(format!("{name}.{}", format.extension()));
        let bytes = encode(scene, format).map_err(|message| Error::Write {
            path: path.clone(),
            source: std::io::Error::other(message),
        })?;
        write_atomic(&path, &bytes)?;
    }
    Ok(())
}

/// Writes the five figures into `dir`, each in every one of `formats`. `renderer` draws φ
/// at t = 0 (paths, initial, density); `last_renderer` draws it at the last iteration's
/// time (final), which differs only for a density that moves. `cost_scale` is `[output]
/// cost_scale`.
#[allow(clippy::too_many_arguments)]
pub fn write_all(
    dir: &Path,
    formats: &[FigureFormat],
    cost_scale: CostScale,
    renderer: &FrameRenderer,
    last_renderer: &FrameRenderer,
    history: &History,
    initial: &Snapshot,
    last: &Snapshot,
) -> Result<()> {
    let size = renderer.view().width.max(renderer.view().height);
    let view = last_renderer.view();
    let scenes = [
        paths(renderer, history),
        partition(
            renderer,
            initial,
            &initial.caption("initial", renderer.view()),
        ),
        partition(last_renderer, last, &last.caption("final", view)),
        cost_scene(&history.costs, &history.max_steps, size, cost_scale),
        density(renderer),
    ];
    for (name, scene) in FIGURES.iter().zip(&scenes) {
        write_scene(dir, name, scene, formats)?;
    }
    Ok(())
}
