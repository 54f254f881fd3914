//! What every picture of one run shares, computed once: the pixel→cell map (the domain mask
//! at picture resolution), the density heat map, and the static vector layer.
//!
//! # How it works
//! For each pixel the backdrop looks up the grid cell under the pixel's centre and keeps
//! its index when the cell is in the domain (an owner grid marks the others `OUTSIDE`; any
//! owner grid of the run will do, since the domain does not move). The heat map evaluates
//! φ at every inside pixel's centre in `f64` and colours it through the run's
//! [`HeatScale`]. The static layer (obstacles filled grey, obstacle and boundary outlines)
//! is drawn once with tiny-skia into a transparent pixmap, and only its non-transparent
//! pixels are kept, as premultiplied colours to composite with source-over. A frame then
//! costs one pass over the pixels plus the few vector marks that move.

use glam::DVec2;
use tiny_skia::Pixmap;

use std::sync::Arc;

use super::colormap::HeatScale;
use super::palette;
use super::scene::{self, Cap, Coords, Image, Item};
use super::view::View;
use crate::density::Density;
use crate::metric::Norm;
use crate::problem::Problem;
use crate::render::options::ColormapScale;
use crate::shader_data::OUTSIDE;

/// Pixel of no inside cell.
pub const NO_CELL: u32 = u32::MAX;

/// The per-run pixel data shared by frames and figures.
#[derive(Debug, Clone)]
pub struct Backdrop {
    view: View,
    /// Per pixel (row-major from the top): the inside cell under its centre, or [`NO_CELL`].
    cells: Vec<u32>,
    /// Per pixel: the heat map's colour (meaningful where `cells` has a cell).
    heat: Vec<[u8; 3]>,
    heat_scale: HeatScale,
    /// The static vector layer's visible pixels: index and premultiplied RGBA.
    overlay: Vec<(u32, [u8; 4])>,
    /// Centres of the density's bumps at time `time` (marked as large circles, as in the
    /// seed's Fig. 3).
    markers: Vec<DVec2>,
    boundary: Vec<DVec2>,
    obstacles: Vec<Vec<DVec2>>,
    /// Whether the metric is L2, whose Voronoi cells are polygons of bisectors.
    l2: bool,
}

impl Backdrop {
    /// The backdrop of `problem` at `size` pixels on the longer side. `mask` is an owner
    /// grid of the run (`OUTSIDE` outside the domain).
    pub fn new(problem: &Problem, size: u32, scale: ColormapScale, mask: &[u32]) -> Backdrop {
        Self::at_time(problem, size, scale, mask, 0.0)
    }

    /// The backdrop with the density's heat map at time `time` (for densities that move).
    pub fn at_time(
        problem: &Problem,
        size: u32,
        scale: ColormapScale,
        mask: &[u32],
        time: f64,
    ) -> Backdrop {
        let grid = &problem.grid;
        let view = View::new(grid, size);
        let mut cells = Vec::with_capacity(view.pixels());
        for y in 0..view.height {
            for x in 0..view.width {
                let cell = grid
                    .cell_of(view.pixel_centre(x, y))
                    .map_or(NO_CELL, |(i, j)| {
                        let k = j as usize * grid.width as usize + i as usize;
                        match mask.get(k) {
                            Some(&o) if o != OUTSIDE => k as u32,
                            _ => NO_CELL,
                        }
                    });
                cells.push(cell);
            }
        }
        let width = view.width as usize;
        let phi: Vec<f64> = cells
            .iter()
            .enumerate()
            .map(|(p, &c)| {
                if c == NO_CELL {
                    0.0
                } else {
                    problem.density.value(
                        &problem.grid,
                        view.pixel_centre((p % width) as u32, (p / width) as u32),
                        time,
                    )
                }
            })
            .collect();
        let heat_scale = HeatScale::fit(
            scale,
            cells
                .iter()
                .zip(&phi)
                .filter(|(&c, _)| c != NO_CELL)
                .map(|(_, &v)| v),
        );
        let heat = phi.iter().map(|&v| heat_scale.colour(v)).collect();
        let mut backdrop = Backdrop {
            view,
            cells,
            heat,
            heat_scale,
            overlay: Vec::new(),
            markers: markers(&problem.density.spec, time),
            boundary: problem.boundary.clone(),
            obstacles: problem.obstacles.clone(),
            l2: problem.metric == Norm::L2,
        };
        backdrop.overlay = overlay(&view, &backdrop.domain_items());
        backdrop
    }

    /// The world→pixel transform.
    pub fn view(&self) -> &View {
        &self.view
    }

    /// The inside cell under pixel `p`'s centre (row-major index), or [`NO_CELL`].
    pub fn cells(&self) -> &[u32] {
        &self.cells
    }

    /// The heat map's colour per pixel.
    pub fn heat(&self) -> &[[u8; 3]] {
        &self.heat
    }

    /// How density values were mapped to colours.
    pub fn heat_scale(&self) -> &HeatScale {
        &self.heat_scale
    }

    /// Where the density's bumps are centred.
    pub fn markers(&self) -> &[DVec2] {
        &self.markers
    }

    /// The domain's boundary polygon.
    pub fn boundary(&self) -> &[DVec2] {
        &self.boundary
    }

    /// Whether the run's metric is L2 (its Voronoi cells are polygons of bisectors).
    pub fn l2(&self) -> bool {
        self.l2
    }

    /// The heat map as an image, transparent outside the domain.
    pub fn heat_image(&self) -> Image {
        let mut rgba = vec![0u8; self.cells.len() * 4];
        for (p, (&c, rgb)) in self.cells.iter().zip(&self.heat).enumerate() {
            if c != NO_CELL {
                rgba[p * 4..p * 4 + 4].copy_from_slice(&[rgb[0], rgb[1], rgb[2], 255]);
            }
        }
        Image {
            width: self.view.width,
            height: self.view.height,
            rgba: Arc::new(rgba),
        }
    }

    /// The static layer as scene items: obstacles filled grey with dark outlines, then the
    /// domain's outline.
    pub fn domain_items(&self) -> Vec<Item> {
        let width = 1.6 * self.view.ui();
        let outline = |poly: &Vec<DVec2>| Item::Stroke {
            coords: Coords::World,
            lines: vec![poly.clone()],
            closed: true,
            rgb: palette::OUTLINE,
            alpha: 1.0,
            width,
            cap: Cap::Round,
        };
        let mut items = Vec::new();
        for obstacle in &self.obstacles {
            items.push(Item::Fill {
                coords: Coords::World,
                parts: vec![obstacle.clone()],
                rgb: palette::OBSTACLE,
                alpha: 1.0,
                id: None,
            });
            items.push(outline(obstacle));
        }
        items.push(outline(&self.boundary));
        items
    }

    /// A blank picture of the view's size filled with the background colour.
    pub fn blank(&self) -> Pixmap {
        let mut pixmap = Pixmap::new(self.view.width, self.view.height)
            .expect("view sizes are 3 to 8192 pixels");
        let [r, g, b] = palette::BACKGROUND;
        pixmap.fill(tiny_skia::Color::from_rgba8(r, g, b, 255));
        pixmap
    }

    /// Paints the heat map inside the domain (the background stays outside).
    pub fn paint_heat(&self, pixmap: &mut Pixmap) {
        let data = pixmap.data_mut();
        for (p, (&c, rgb)) in self.cells.iter().zip(&self.heat).enumerate() {
            if c != NO_CELL {
                data[p * 4..p * 4 + 3].copy_from_slice(rgb);
            }
        }
    }

    /// Composites the static layer (obstacles, outlines) over `pixmap`.
    pub fn paint_overlay(&self, pixmap: &mut Pixmap) {
        let data = pixmap.data_mut();
        for &(p, src) in &self.overlay {
            let k = p as usize * 4;
            let keep = 255 - u32::from(src[3]);
            for c in 0..4 {
                let dst = u32::from(data[k + c]);
                data[k + c] = (u32::from(src[c]) + (dst * keep + 127) / 255).min(255) as u8;
            }
        }
    }
}

/// The static layer's visible pixels: `items` drawn on a transparent layer.
fn overlay(view: &View, items: &[Item]) -> Vec<(u32, [u8; 4])> {
    let Some(mut layer) = Pixmap::new(view.width, view.height) else {
        return Vec::new();
    };
    scene::paint(&mut layer, Some(view), items);
    layer
        .pixels()
        .iter()
        .enumerate()
        .filter(|(_, c)| c.alpha() > 0)
        .map(|(p, c)| (p as u32, [c.red(), c.green(), c.blue(), c.alpha()]))
        .collect()
}

/// Centres of the density's bumps at time `time`.
fn markers(density: &Density, time: f64) -> Vec<DVec2> {
    match density {
        Density::Uniform => Vec::new(),
        Density::Gaussian { components } => components
            .iter()
            .map(|c| DVec2::from(c.center) + DVec2::from(c.velocity) * time)
            .collect(),
        Density::Exponential { center, .. } => vec![DVec2::from(*center)],
        Density::Expression { .. } | Density::Image { .. } => Vec::new(),
    }
}
