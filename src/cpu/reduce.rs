//! Stage 3, reduce: per vehicle, the exact fixed-point sums of mass, first moments, cost
//! and gradient over its cells. Twin of `shaders/reduce.wgsl`.
//!
//! # How it works
//! Each cell's values are computed in `f32` by [`cell_values`] from its offset to its
//! owner (exact lattice difference, then cell units), the packed density and the cost
//! kernel. Rows are walked in parallel; consecutive cells of one owner are summed in
//! registers (128-bit integers, exact) and flushed to that vehicle's atomic accumulators
//! when the owner changes, as the shader does per strip. Integer sums do not depend on
//! the order of additions, so the result is bit-identical for any thread count.

use std::sync::atomic::{AtomicU32, Ordering};

use rayon::prelude::*;

use crate::backend::FixedSums;
use crate::cost::cost_kernel;
use crate::density::density_at;
use crate::fixed::{to_fixed, AtomicFixed};
use crate::grid::{Grid, LatticePoint, SUBCELL};
use crate::shader_data::{DensityTerm, Params, OUTSIDE, SUM_COUNT};

/// The summed values of cell `(i, j)` owned by the vehicle at `p`, in the order of
/// `shader_data::sum`. Twin of `cell_values` in shaders/reduce.wgsl.
pub fn cell_values(
    params: &Params,
    terms: &[DensityTerm],
    p: LatticePoint,
    i: u32,
    j: u32,
) -> [f32; SUM_COUNT] {
    let dx = Grid::centre_lattice(i) - p[0];
    let dy = Grid::centre_lattice(j) - p[1];
    let ox = dx as f32 / SUBCELL as f32;
    let oy = dy as f32 / SUBCELL as f32;
    let w = density_at(params.density_kind, terms, params.cell_size, i, j);
    let (kf, kg) = cost_kernel(params.cost_kind, params.cost_a, ox * ox + oy * oy);
    let wg = w * kg;
    [w, w * ox, w * oy, w * kf, wg * ox, wg * oy]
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

/// Per-vehicle sums over the owner grid `owners`.
pub fn reduce(
    params: &Params,
    terms: &[DensityTerm],
    owners: &[u32],
    positions: &[LatticePoint],
) -> Vec<FixedSums> {
    let n = positions.len();
    let sums: Vec<[AtomicFixed; SUM_COUNT]> = (0..n).map(|_| Default::default()).collect();
    let cells: Vec<AtomicU32> = (0..n).map(|_| AtomicU32::new(0)).collect();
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
            let values = cell_values(params, terms, positions[owner as usize], i as u32, j as u32);
            for (s, v) in run.sums.iter_mut().zip(values) {
                *s = s.wrapping_add(to_fixed(v));
            }
            run.cells += 1;
        }
        run.flush(&sums, &cells);
    });
    sums.iter()
        .zip(&cells)
        .map(|(s, c)| FixedSums {
            sums: std::array::from_fn(|k| s[k].get()),
            cells: c.load(Ordering::Relaxed),
        })
        .collect()
}
