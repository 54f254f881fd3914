//! The discrete problem both backends compute: grid, domain on the lattice, φ, f and the
//! norm.

use glam::DVec2;
use rayon::prelude::*;

use crate::cost::PackedCost;
use crate::cpu::rasterize;
use crate::density::{density_at, density_is_bad, PackedDensity};
use crate::fixed::{to_f64, Quantity, Scale, QUANTITY_COUNT, QUANTITY_OF_SUM};
use crate::grid::{Grid, LatticePoint};
use crate::metric::Norm;
use crate::shader_data::{sum, Edge, Params, OUTSIDE, SUM_COUNT, TILE};

/// The exact fixed-point sums over one vehicle's cells, as a backend returns them: one per
/// `shader_data::sum` (in that quantity's `Scale`), and the cell count.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FixedCellSums {
    pub sums: [u128; SUM_COUNT],
    pub cells: u32,
}

/// A vehicle's sums as `f64`, each `fixed::to_f64` of its [`FixedCellSums`] sum (bit for
/// bit), and the cell count: what the control law needs (the GPU converts on the device,
/// `shaders/convert.wgsl`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SumValues {
    pub values: [f64; SUM_COUNT],
    pub cells: u32,
}

/// The integrals over one vehicle's cell in world units, from its [`FixedCellSums`]
/// ([`Problem::integrals`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CellIntegrals {
    /// M_i = Σ φ h² over its cells.
    pub mass: f64,
    /// C_i = S_i / M_i, or the vehicle's own position when M_i = 0.
    pub centroid: DVec2,
    /// H_i = Σ f(d) φ h².
    pub cost: f64,
    /// ∇_i H.
    pub gradient: DVec2,
    /// Number of cells owned.
    pub cells: u32,
}

/// Where a point falls relative to the domain (decided on the lattice, as the grid is).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Placement {
    Inside,
    Outside,
    /// Inside obstacle `k` (0-based).
    InObstacle(usize),
}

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
    /// The fixed-point format of each quantity's sums (`fixed::Quantity` order).
    pub scales: [Scale; QUANTITY_COUNT],
    /// How a cell's integrals are taken (`[grid] quadrature`; `Centre` from [`Problem::new`]).
    pub quadrature: Quadrature,
    cells_inside: u64,
}

/// How the integrals over a cell are taken (`[grid] quadrature`).
#[derive(
    Debug,
    Clone,
    Copy,
    Default,
    PartialEq,
    Eq,
    serde::Serialize,
    serde::Deserialize,
    clap::ValueEnum,
)]
#[serde(rename_all = "lowercase")]
pub enum Quadrature {
    /// A cell counts wholly for the vehicle nearest its centre, and wholly in or out of
    /// the domain by its centre: φ, f and f' at the centre times h².
    #[default]
    Centre,
    /// Exact cell geometry (`src/exact/`): the part of each cell inside the domain, split
    /// among the vehicles whose Voronoi cells meet it, each part's exact moments.
    Exact,
}

/// Why a problem's sums cannot be held exactly.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RangeError {
    /// The power cost's kernel spans more than `f32` holds between one cell's distance and
    /// the grid's diameter; the largest exponent this grid allows.
    Exponent { largest: f64, diameter: f64 },
    /// A cell's value of `quantity` can reach `bound`, past `f32`'s range (or not finite).
    Kernel { quantity: Quantity, bound: f64 },
    /// A sum of `quantity` in world units can reach `bound`, past `f64`'s range.
    World { quantity: Quantity, bound: f64 },
}

impl std::fmt::Display for RangeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let what = |q: &Quantity| match q {
            Quantity::Cost => "the cost f",
            Quantity::Gradient => "the cost's derivative f'",
            Quantity::Mass | Quantity::Moment => "the density",
        };
        match self {
            RangeError::Exponent { largest, diameter } => write!(
                f,
                "x^p from one cell to the grid's diameter ({diameter:.0} cells) spans more than f32 holds; at most {largest} at this resolution (or lower the resolution)"
            ),
            RangeError::Kernel { quantity, bound } => write!(
                f,
                "{} reaches {bound:.3e} (per cell, in cell units) over the grid's distances, past f32's range of 3.4e38",
                what(quantity)
            ),
            RangeError::World { quantity, bound } => write!(
                f,
                "{} makes sums of up to {bound:.3e} possible, past f64's range of 1.8e308",
                what(quantity)
            ),
        }
    }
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
    /// The problem, with the fixed-point scales of its sums chosen from bounds of its cells'
    /// values; `Err` when they cannot be held (see [`RangeError`]).
    pub fn new(
        grid: Grid,
        boundary: Vec<DVec2>,
        obstacles: Vec<Vec<DVec2>>,
        density: PackedDensity,
        cost: PackedCost,
        metric: Norm,
    ) -> std::result::Result<Problem, RangeError> {
        let extent = DVec2::new(f64::from(grid.width), f64::from(grid.height));
        // The largest distance, in cell units, from a vehicle in the grid's box to a cell.
        let diameter = metric.length(extent);
        if let Err(largest) = cost.power_range(diameter) {
            return Err(RangeError::Exponent { largest, diameter });
        }
        let cost = cost.for_diameter(diameter);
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
            scales: [Scale::default(); QUANTITY_COUNT],
            quadrature: Quadrature::Centre,
            cells_inside: 0,
        };
        let mask =
            rasterize::rasterize(&problem.params(0), &problem.edges, &problem.polygon_starts);
        problem.cells_inside = mask.iter().filter(|&&o| o != OUTSIDE).count() as u64;
        problem.scales = problem.choose_scales(diameter, extent.length())?;
        Ok(problem)
    }

    /// Each quantity's scale from the bound of its cells' values: the density's bound
    /// (1, or 2^8 for an expression, which is bounded by sampling) times the offset
    /// (`offset`, the grid's diagonal in cells) or the cost kernel's bounds over distances
    /// up to `diameter` cells. The largest sums in world units must be finite in `f64` too.
    fn choose_scales(
        &self,
        diameter: f64,
        offset: f64,
    ) -> std::result::Result<[Scale; QUANTITY_COUNT], RangeError> {
        let h = self.grid.cell_size;
        let density = if self.density.program.is_some() {
            256.0
        } else {
            // Built-in kinds and images are at most 1 once divided by their bound.
            1.0
        };
        let (kf, kg) = self.cost.kernel_bounds(diameter, h);
        let bounds = [density, density * offset, density * kf, density * kg];
        let mut scales = [Scale::default(); QUANTITY_COUNT];
        let (f_scale, g_scale) = self.cost.scales(h);
        let area = h * h * self.density.bound;
        let world = [area, area * h, area * f_scale, area * g_scale];
        for (k, q) in Quantity::ALL.into_iter().enumerate() {
            let scale =
                Scale::for_bound(bounds[k], self.cells_inside).ok_or(RangeError::Kernel {
                    quantity: q,
                    bound: bounds[k],
                })?;
            // The largest sum the scale admits, in world units.
            let largest = 2f64.powi(127 - scale.fraction_bits) * world[k];
            if !largest.is_finite() {
                return Err(RangeError::World {
                    quantity: q,
                    bound: bounds[k] * self.cells_inside as f64 * world[k],
                });
            }
            scales[k] = scale;
        }
        Ok(scales)
    }

    /// Cells whose centre is in the domain.
    pub fn cells_inside(&self) -> u64 {
        self.cells_inside
    }

    /// The iteration constants for `n` vehicles (bucket fields are filled per iteration).
    pub fn params(&self, n: u32) -> Params {
        let (cost_kind, cost_a, cost_b) = self.cost.code(self.grid.cell_size);
        Params {
            width: self.grid.width,
            height: self.grid.height,
            vehicle_count: n,
            tiles_x: self.grid.width.div_ceil(TILE),
            density_kind: self.density.spec.code(),
            term_count: self.density.terms.len() as u32,
            cost_kind,
            cost_a,
            cost_b,
            cell_size: self.grid.cell_size as f32,
            polygon_count: self.obstacles.len() as u32 + 1,
            metric: self.metric.code(),
            origin: [self.grid.origin.x as f32, self.grid.origin.y as f32],
            fraction_bits: self.scales.map(|s| s.fraction_bits),
            limit_bits: self.scales.map(|s| s.limit_bits),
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

    /// The error for vehicle `v`'s sums passing their scales' range on the CPU's fast path
    /// (a static density far above its sampled bound).
    pub fn sums_out_of_range(&self, v: u32) -> crate::Error {
        crate::Error::Density(format!(
            "the sums of vehicle {v} pass the range the exact sums were sized for from the density's bound ({:e}, sampled): the density is far larger between the samples; rescale it",
            self.density.bound
        ))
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

    /// The integrals over the cell of the vehicle at lattice point `p`, in world units, from
    /// its fixed-point sums.
    pub fn integrals(&self, fixed: &FixedCellSums, p: LatticePoint) -> CellIntegrals {
        self.integrals_of(&self.sum_values(fixed), p)
    }

    /// `fixed`'s sums as `f64` in their quantities' scales.
    pub fn sum_values(&self, fixed: &FixedCellSums) -> SumValues {
        SumValues {
            values: std::array::from_fn(|k| {
                to_f64(fixed.sums[k], self.scales[QUANTITY_OF_SUM[k]].fraction_bits)
            }),
            cells: fixed.cells,
        }
    }

    /// [`Problem::integrals`] from sums already converted to `f64`.
    pub fn integrals_of(&self, fixed: &SumValues, p: LatticePoint) -> CellIntegrals {
        let h = self.grid.cell_size;
        let area = h * h * self.density.bound;
        let (f_scale, g_scale) = self.cost.scales(h);
        let s = |k: usize| fixed.values[k];
        let position = self.grid.to_world(p);
        let mass = s(sum::MASS);
        let centroid = if mass > 0.0 {
            position + h * DVec2::new(s(sum::MOMENT_X), s(sum::MOMENT_Y)) / mass
        } else {
            position
        };
        CellIntegrals {
            mass: mass * area,
            centroid,
            cost: s(sum::COST) * f_scale * area,
            gradient: -DVec2::new(s(sum::GRAD_X), s(sum::GRAD_Y)) * (g_scale * area),
            cells: fixed.cells,
        }
    }
}
