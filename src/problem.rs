//! The discrete problem both backends compute: grid, domain on the lattice, φ, f and the
//! norm.

use glam::DVec2;
use rayon::prelude::*;

use crate::backend::{FixedSums, VehicleSums};
use crate::cost::PackedCost;
use crate::cpu::rasterize;
use crate::density::{density_at, density_is_bad, PackedDensity};
use crate::fixed::to_f64;
use crate::grid::{Grid, LatticePoint};
use crate::metric::Norm;
use crate::scenario::Placement;
use crate::shader_data::{sum, Edge, Params, OUTSIDE};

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
    /// φ, packed for the backends.
    pub density: PackedDensity,
    /// f, with an expression's tape.
    pub cost: PackedCost,
    /// The norm of the distance.
    pub metric: Norm,
    cells_inside: u64,
}

/// A counted cell where the density is negative or not finite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BadCell {
    pub i: u32,
    pub j: u32,
    /// World coordinates of its centre.
    pub centre: DVec2,
    /// The density there (unnormalised).
    pub value: f64,
    pub time: f64,
}

impl std::fmt::Display for BadCell {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // The value as the backends computed it, in f32.
        let value = self.value as f32;
        let what = if value.is_finite() {
            format!("negative ({value:e})")
        } else {
            format!("not finite ({value})")
        };
        write!(
            f,
            "the density is {what} at cell ({}, {}), centre ({}, {}), t = {}",
            self.i, self.j, self.centre.x, self.centre.y, self.time
        )
    }
}

impl Problem {
    pub fn new(
        grid: Grid,
        boundary: Vec<DVec2>,
        obstacles: Vec<Vec<DVec2>>,
        density: PackedDensity,
        cost: PackedCost,
        metric: Norm,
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
        let mut problem = Problem {
            grid,
            boundary,
            obstacles,
            edges,
            polygon_starts,
            density,
            cost,
            metric,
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
            density_kind: self.density.spec.code(),
            term_count: self.density.terms.len() as u32,
            cost_kind,
            cost_a,
            cell_size: self.grid.cell_size as f32,
            polygon_count: self.obstacles.len() as u32 + 1,
            metric: self.metric.code(),
            origin: [self.grid.origin.x as f32, self.grid.origin.y as f32],
            ..Params::default()
        }
    }

    /// The counted cell of lowest index (row-major) where the packed density at `time` is
    /// negative or not finite: the same cell the backends report while running.
    pub fn first_bad_density_cell(&self, time: f64) -> Option<BadCell> {
        let mut params = self.params(0);
        params.time = time as f32;
        let mask = rasterize::rasterize(&params, &self.edges, &self.polygon_starts);
        let width = self.grid.width as usize;
        let k = mask.par_iter().enumerate().position_first(|(k, &o)| {
            o != OUTSIDE
                && density_is_bad(density_at(
                    &params,
                    &self.density,
                    (k % width) as u32,
                    (k / width) as u32,
                ))
        })?;
        Some(self.bad_cell(k as u32, time))
    }

    /// The report of cell `k` (row-major) as a bad density cell at `time`.
    pub fn bad_cell(&self, k: u32, time: f64) -> BadCell {
        let width = self.grid.width;
        let (i, j) = (k % width, k / width);
        let mut params = self.params(0);
        params.time = time as f32;
        BadCell {
            i,
            j,
            centre: self.grid.cell_centre(i, j),
            value: f64::from(density_at(&params, &self.density, i, j)) * self.density.bound,
            time,
        }
    }

    /// Where `p` falls, decided for its lattice point with the rasterizer's exact test; the
    /// domain is closed (a point on an edge is inside).
    pub fn locate(&self, p: DVec2) -> Placement {
        let (lo, hi) = (
            self.grid.origin,
            self.grid.to_world(self.grid.lattice_extent()),
        );
        if !(p.x >= lo.x && p.y >= lo.y && p.x <= hi.x && p.y <= hi.y) {
            return Placement::Outside;
        }
        let [x, y] = self.grid.snap(p);
        // The domain is closed: a point on any edge (the boundary's or an obstacle's) is in it.
        if self
            .edges
            .iter()
            .any(|e| crate::geometry::on_lattice_segment(e.a, e.b, [x, y]))
        {
            return Placement::Inside;
        }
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
        let area = h * h * self.density.bound;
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
