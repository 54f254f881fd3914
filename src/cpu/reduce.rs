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
//! exact) and flushed to that vehicle's atomic accumulators when the owner changes, as the
//! shader does per strip. Integer sums do not depend on
//! the order of additions, so the result is bit-identical for any thread count.

use std::sync::atomic::{AtomicU32, Ordering};

use rayon::prelude::*;

use crate::backend::FixedSums;
use crate::density::{density_at, density_is_bad};
use crate::fixed::{fits, to_fixed, AtomicFixed, QUANTITY_OF_SUM};
use crate::grid::{Grid, LatticePoint, SUBCELL};
use crate::metric;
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
    let dx = Grid::centre_lattice(i) - p[0];
    let dy = Grid::centre_lattice(j) - p[1];
    let ox = dx as f32 / SUBCELL as f32;
    let oy = dy as f32 / SUBCELL as f32;
    let w = density_at(params, &problem.density, i, j);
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
    pub sums: Vec<FixedSums>,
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
            .map(|(s, c)| FixedSums {
                sums: std::array::from_fn(|k| s[k].get()),
                cells: c.load(Ordering::Relaxed),
            })
            .collect(),
        first_bad_cell: lowest(bad),
        first_unfit_cell: lowest(unfit),
    }
}
