//! The discrete problem both backends compute: grid, domain on the lattice, φ and f.

use glam::DVec2;

use crate::backend::{FixedSums, VehicleSums};
use crate::cost::Cost;
use crate::cpu::rasterize;
use crate::density::Density;
use crate::fixed::to_f64;
use crate::grid::{Grid, LatticePoint};
use crate::scenario::Placement;
use crate::shader_data::{sum, DensityTerm, Edge, Params, OUTSIDE};

/// A resolved problem: everything an iteration needs except the vehicles.
#[derive(Debug, Clone)]
pub struct Problem {
    pub grid: Grid,
    /// Boundary in world coordinates.
    pub boundary: Vec<DVec2>,
    /// Obstacles in world coordinates.
    pub obstacles: Vec<Vec<DVec2>>,
    /// All polygons' edges on the lattice, boundary first.
    pub edges: Vec<Edge>,
    /// `polygon_starts[k]..polygon_starts[k + 1]` are polygon k's edges.
    pub polygon_starts: Vec<u32>,
    pub density: Density,
    pub density_terms: Vec<DensityTerm>,
    pub cost: Cost,
    cells_inside: u64,
}

impl Problem {
    pub fn new(
        grid: Grid,
        boundary: Vec<DVec2>,
        obstacles: Vec<Vec<DVec2>>,
        density: Density,
        cost: Cost,
    ) -> Problem {
        let mut edges = Vec::new();
        let mut polygon_starts = vec![0];
        for poly in std::iter::once(&boundary).chain(&obstacles) {
            let n = poly.len();
            for k in 0..n {
                edges.push(Edge {
                    a: grid.snap(poly[k]),
                    b: grid.snap(poly[(k + 1) % n]),
                });
            }
            polygon_starts.push(edges.len() as u32);
        }
        let density_terms = density.pack(&grid);
        let mut problem = Problem {
            grid,
            boundary,
            obstacles,
            edges,
            polygon_starts,
            density,
            density_terms,
            cost,
            cells_inside: 0,
        };
        let mask =
            rasterize::rasterize(&problem.params(0), &problem.edges, &problem.polygon_starts);
        problem.cells_inside = mask.iter().filter(|&&o| o != OUTSIDE).count() as u64;
        problem
    }

    /// Cells whose centre is in the domain.
    pub fn cells_inside(&self) -> u64 {
        self.cells_inside
    }

    /// The iteration constants for `n` vehicles (bucket fields are filled per iteration).
    pub fn params(&self, n: u32) -> Params {
        let (cost_kind, cost_a) = self.cost.code(self.grid.cell_size);
        Params {
            width: self.grid.width,
            height: self.grid.height,
            vehicle_count: n,
            tiles_x: self.grid.width.div_ceil(crate::cpu::assign::TILE),
            density_kind: self.density.code(),
            term_count: self.density_terms.len() as u32,
            cost_kind,
            cost_a,
            cell_size: self.grid.cell_size as f32,
            polygon_count: self.obstacles.len() as u32 + 1,
            ..Params::default()
        }
    }

    /// Where `p` falls, decided for its lattice point with the rasterizer's exact test.
    pub fn locate(&self, p: DVec2) -> Placement {
        let (lo, hi) = (
            self.grid.origin,
            self.grid.to_world(self.grid.lattice_extent()),
        );
        if !(p.x >= lo.x && p.y >= lo.y && p.x <= hi.x && p.y <= hi.y) {
            return Placement::Outside;
        }
        let [x, y] = self.grid.snap(p);
        let polygon = |k: usize| {
            &self.edges[self.polygon_starts[k] as usize..self.polygon_starts[k + 1] as usize]
        };
        if !rasterize::inside(polygon(0), x, y) {
            return Placement::Outside;
        }
        match (1..self.polygon_starts.len() - 1).find(|&k| rasterize::inside(polygon(k), x, y)) {
            Some(k) => Placement::InObstacle(k - 1),
            None => Placement::Inside,
        }
    }

    /// World-unit results of one vehicle at lattice point `p` from its fixed-point sums.
    pub fn vehicle_sums(&self, fixed: &FixedSums, p: LatticePoint) -> VehicleSums {
        let h = self.grid.cell_size;
        let area = h * h * self.density.bound();
        let (f_scale, g_scale) = self.cost.scales(h);
        let s = |k: usize| to_f64(fixed.sums[k]);
        let position = self.grid.to_world(p);
        let mass = s(sum::MASS);
        let centroid = if mass > 0.0 {
            position + h * DVec2::new(s(sum::MOMENT_X), s(sum::MOMENT_Y)) / mass
        } else {
            position
        };
        VehicleSums {
            mass: mass * area,
            centroid,
            cost: s(sum::COST) * f_scale * area,
            gradient: -DVec2::new(s(sum::GRAD_X), s(sum::GRAD_Y)) * (g_scale * area),
            cells: fixed.cells,
        }
    }
}
