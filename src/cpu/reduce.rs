//! Stage 3, reduce: per vehicle, the exact fixed-point sums of mass, first moments, cost
//! and gradient over its cells. Twin of `shaders/reduce.wgsl`.
//!
//! # How it works
//! Each cell's values are computed in `f32` by [`cell_values`] from its offset to its
//! owner (exact lattice difference, then cell units), the packed density and the cost
//! kernel, with the gradient's direction ∂d/∂p of the norm (`metric.rs`). A cell whose
//! density is negative or not finite is noted, and so is a cell with a value outside its
//! quantity's range (`fixed::Scale`), not finite, or a negative cost: the lowest such cell
//! indices are returned, as the shader reports them, and the backend fails (the problem
//! says why, `Problem::check_cell`). Rows are walked in
//! parallel; consecutive cells of one owner are summed in registers (128-bit integers,
//! exact) and flushed to that vehicle's atomic accumulators when the owner changes (the
//! shader does the same per strip, into its tile's table of owners, which it flushes once
//! per owner per tile). Integer sums do not depend on the order of additions, so the
//! result is bit-identical for any thread count and any grouping of the runs.

use std::sync::atomic::{AtomicU32, Ordering};

use rayon::prelude::*;

use crate::density::{density_at, density_is_bad};
use crate::fixed::{fits, to_fixed, AtomicFixed, Quantity, QUANTITY_OF_SUM};
use crate::grid::{Grid, LatticePoint, SUBCELL};
use crate::metric::{self, Norm};
use crate::problem::FixedCellSums;
use crate::problem::Problem;
use crate::shader_data::{Params, OUTSIDE, SUM_COUNT};

/// `(sign dx, sign dy)` scaled so that `w · k · direction` is the cell's gradient term for
/// the L1 (`sign` per component) and L∞ (the larger component; half each on a tie) norms.
/// Twin of `direction` in shaders/reduce.wgsl.
pub fn direction(metric: u32, dx: i32, dy: i32) -> (f32, f32) {
    let (sx, sy) = (dx.signum() as f32, dy.signum() as f32);
    if metric == metric::kind::L1 {
        return (sx, sy);
    }
    let (ax, ay) = (dx.unsigned_abs(), dy.unsigned_abs());
    if ax > ay {
        (sx, 0.0)
    } else if ay > ax {
        (0.0, sy)
    } else {
        (0.5 * sx, 0.5 * sy)
    }
}

/// The summed values of cell `(i, j)` owned by the vehicle at `p`, in the order of
/// `shader_data::sum`. Twin of `cell_values` in shaders/reduce.wgsl.
#[inline]
pub fn cell_values(
    params: &Params,
    problem: &Problem,
    p: LatticePoint,
    i: u32,
    j: u32,
) -> [f32; SUM_COUNT] {
    let w = density_at(params, &problem.density, i, j);
    cell_values_with(params, problem, p, i, j, w)
}

/// [`cell_values`] with the cell's density `w` given (as `density_at` gives it).
#[inline]
pub fn cell_values_with(
    params: &Params,
    problem: &Problem,
    p: LatticePoint,
    i: u32,
    j: u32,
    w: f32,
) -> [f32; SUM_COUNT] {
    let dx = Grid::centre_lattice(i) - p[0];
    let dy = Grid::centre_lattice(j) - p[1];
    let ox = dx as f32 / SUBCELL as f32;
    let oy = dy as f32 / SUBCELL as f32;
    let kernel = |d2: f32| {
        problem
            .cost
            .kernel(params.cost_kind, params.cost_a, params.cost_b, d2)
    };
    if params.metric == metric::kind::L2 {
        let (kf, kg) = kernel(ox * ox + oy * oy);
        let wg = w * kg;
        return [w, w * ox, w * oy, w * kf, wg * ox, wg * oy];
    }
    // L1 and L∞: the exact lattice distance, in cell units; f'(d) = G · k_g · d_c.
    let (ax, ay) = (dx.unsigned_abs(), dy.unsigned_abs());
    let lattice = if params.metric == metric::kind::L1 {
        ax + ay
    } else {
        ax.max(ay)
    };
    let d = lattice as f32 / SUBCELL as f32;
    let (kf, kg) = kernel(d * d);
    let wg = w * (kg * d);
    let (ux, uy) = direction(params.metric, dx, dy);
    [w, w * ox, w * oy, w * kf, wg * ux, wg * uy]
}

/// A run of consecutive cells of one owner, summed exactly.
struct Run {
    owner: u32,
    sums: [u128; SUM_COUNT],
    cells: u32,
}

impl Run {
    fn flush(&mut self, sums: &[[AtomicFixed; SUM_COUNT]], cells: &[AtomicU32]) {
        if self.cells > 0 {
            let target = &sums[self.owner as usize];
            for (acc, &v) in target.iter().zip(&self.sums) {
                acc.add(v);
            }
            cells[self.owner as usize].fetch_add(self.cells, Ordering::Relaxed);
        }
        self.sums = [0; SUM_COUNT];
        self.cells = 0;
    }
}

/// What one reduction gives.
#[derive(Debug, Clone, PartialEq)]
pub struct Reduced {
    pub sums: Vec<FixedCellSums>,
    /// The lowest index (row-major) of a counted cell whose density is negative or not
    /// finite.
    pub first_bad_cell: Option<u32>,
    /// The lowest index of a counted cell with a value that does not fit its quantity's
    /// range ([`values_fit`]).
    pub first_unfit_cell: Option<u32>,
}

/// Below −0 (NaN with the sign bit too), on the bits. Twin of `value_is_negative` in
/// shaders/reduce.wgsl.
pub fn is_negative(v: f32) -> bool {
    v.to_bits() > 0x8000_0000
}

/// Whether a cell's values can be summed: each finite and within its quantity's limit
/// (`Params::limit_bits`), and the cost not negative. Twin of the check in
/// shaders/reduce.wgsl.
pub fn values_fit(params: &Params, values: &[f32; SUM_COUNT]) -> bool {
    !is_negative(values[crate::shader_data::sum::COST])
        && values
            .iter()
            .zip(QUANTITY_OF_SUM)
            .all(|(&v, q)| fits(v, params.limit_bits[q]))
}

/// Per-vehicle sums over the owner grid `owners`.
pub fn reduce(
    params: &Params,
    problem: &Problem,
    owners: &[u32],
    positions: &[LatticePoint],
) -> Reduced {
    let n = positions.len();
    let sums: Vec<[AtomicFixed; SUM_COUNT]> = (0..n).map(|_| Default::default()).collect();
    let cells: Vec<AtomicU32> = (0..n).map(|_| AtomicU32::new(0)).collect();
    let bad = AtomicU32::new(u32::MAX);
    let unfit = AtomicU32::new(u32::MAX);
    let width = params.width as usize;
    owners.par_chunks(width).enumerate().for_each(|(j, row)| {
        let mut run = Run {
            owner: OUTSIDE,
            sums: [0; SUM_COUNT],
            cells: 0,
        };
        for (i, &owner) in row.iter().enumerate() {
            if owner as usize >= n {
                continue;
            }
            if owner != run.owner {
                run.flush(&sums, &cells);
                run.owner = owner;
            }
            let values = cell_values(
                params,
                problem,
                positions[owner as usize],
                i as u32,
                j as u32,
            );
            let index = (j * width + i) as u32;
            if density_is_bad(values[0]) {
                bad.fetch_min(index, Ordering::Relaxed);
            }
            if !values_fit(params, &values) {
                unfit.fetch_min(index, Ordering::Relaxed);
            }
            for ((s, v), q) in run.sums.iter_mut().zip(values).zip(QUANTITY_OF_SUM) {
                *s = s.wrapping_add(to_fixed(v, params.fraction_bits[q]));
            }
            run.cells += 1;
        }
        run.flush(&sums, &cells);
    });
    let lowest = |cell: AtomicU32| Some(cell.into_inner()).filter(|&k| k != u32::MAX);
    Reduced {
        sums: sums
            .iter()
            .zip(&cells)
            .map(|(s, c)| FixedCellSums {
                sums: std::array::from_fn(|k| s[k].get()),
                cells: c.load(Ordering::Relaxed),
            })
            .collect(),
        first_bad_cell: lowest(bad),
        first_unfit_cell: lowest(unfit),
    }
}

/// Why counted cell `k` (row-major) could not be summed for vehicles at `positions` at
/// `time` (a cell the backends reported, `values_fit`): its owner's values, said in
/// the user's terms. A density error when φ itself is to blame, else a cost error.
pub fn unfit_cell(
    problem: &Problem,
    k: u32,
    positions: &[LatticePoint],
    time: f64,
) -> crate::Error {
    use crate::metric::{Linf, L1, L2};
    let width = problem.grid.width;
    let (i, j) = (k % width, k / width);
    let centre = [Grid::centre_lattice(i), Grid::centre_lattice(j)];
    let all: Vec<u32> = (0..positions.len() as u32).collect();
    let owner = match problem.metric {
        Norm::L2 => crate::cpu::assign::nearest::<L2>(&all, positions, centre),
        Norm::L1 => crate::cpu::assign::nearest::<L1>(&all, positions, centre),
        Norm::Linf => crate::cpu::assign::nearest::<Linf>(&all, positions, centre),
    };
    let mut params = problem.params(positions.len() as u32);
    params.time = time as f32;
    let p = positions[owner as usize];
    let values = cell_values(&params, problem, p, i, j);
    let q = problem.grid.cell_centre(i, j);
    let offset = problem.grid.to_world(p) - q;
    let x = problem.metric.length(offset);
    let at = format!(
        "cell ({i}, {j}), centre ({}, {}), vehicle {owner} at distance x = {x}, t = {time}",
        q.x, q.y
    );
    let density = problem.scales[Quantity::Mass as usize];
    if !crate::fixed::fits(values[0], density.limit_bits) {
        return crate::Error::Density(format!(
            "the density reaches {:.6e} at {at}, over 2^{} times the bound it was scaled by ({:e}), which the exact sums cannot hold; rescale the density",
            f64::from(values[0]) * problem.density.bound,
            density.limit_bits,
            problem.density.bound
        ));
    }
    let f = problem.cost.value(x);
    let fp = problem.cost.derivative(x);
    let message = if !(f.is_finite() && fp.is_finite())
        || is_negative(values[crate::shader_data::sum::COST])
    {
        format!("f(x) = {f:e}, f'(x) = {fp:e} at {at}: the cost must be finite and not negative at every distance")
    } else {
        let quantity = (0..values.len())
            .find(|&s| {
                !crate::fixed::fits(values[s], problem.scales[QUANTITY_OF_SUM[s]].limit_bits)
            })
            .map_or(Quantity::Cost, |s| Quantity::ALL[QUANTITY_OF_SUM[s]]);
        let scale = problem.scales[quantity as usize];
        format!(
            "φ·f = {:e}, φ·f' = {:e} (cell units) at {at}: past the 2^{} per cell the exact sums were sized for from φ's and f's bounds over the grid; the density grew past its bound or the cost past its samples",
            values[3], values[4].hypot(values[5]), scale.limit_bits
        )
    };
    crate::Error::Cost(message)
}
