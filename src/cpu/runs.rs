//! The CPU backend under the L1 and L∞ norms: the twins' exact assignment (`assign.rs`,
//! buckets and tiles, the same owners as `assign.wgsl`), then sums per run of one owner
//! along each row in `f64`, converted to fixed point once per vehicle, as the fast path
//! does (`spans.rs`), instead of a 128-bit conversion per cell and value (`reduce.rs`).
//!
//! Each cell's values are the twin's (`reduce::cell_values_with`), the density read from
//! its values made once per run when it is static, evaluated per cell at the iteration's
//! time otherwise; each is checked as the twin checks it (`density_is_bad`,
//! `values_fit`), and the lowest failing cells are the twin's. Rows are taken in bands of
//! `spans::BAND`, in parallel; each band's runs are kept in row order and the bands are
//! added in band order, so the sums do not depend on the thread count.

use rayon::prelude::*;

use crate::cpu::reduce::{cell_values_with, values_fit};
use crate::cpu::spans::{fixed_sums, Unsummable, BAND};
use crate::density::{density_at, density_is_bad};
use crate::grid::LatticePoint;
use crate::problem::{FixedCellSums, Problem};
use crate::shader_data::{Params, OUTSIDE, SUM_COUNT};

/// The state of the per-run reduction: φ per cell when static.
pub struct Runs {
    /// φ per cell (0 outside), when static; empty otherwise.
    w: Vec<f32>,
}

/// One run's owner, sums (cell units) and cells.
type Run = (u32, [f64; SUM_COUNT], u32);

impl Runs {
    /// The state for `problem`, whose inside cells are those of `owners`.
    pub fn new(params: &Params, problem: &Problem, owners: &[u32]) -> Runs {
        let width = params.width as usize;
        let mut w = Vec::new();
        if problem.density.is_static() {
            w = vec![0f32; owners.len()];
            w.par_chunks_mut(width).enumerate().for_each(|(j, row)| {
                for (i, (w, &o)) in row.iter_mut().zip(&owners[j * width..]).enumerate() {
                    if o != OUTSIDE {
                        *w = density_at(params, &problem.density, i as u32, j as u32);
                    }
                }
            });
        }
        Runs { w }
    }

    /// Bytes held beside the owner grid.
    pub fn state_bytes(&self) -> u64 {
        (self.w.capacity() * 4) as u64
    }

    /// Every vehicle's sums over the owner grid `owners` at time `params.time`; an `Err`
    /// names the cell or vehicle that could not be summed, as the twins would.
    pub fn reduce(
        &self,
        params: &Params,
        problem: &Problem,
        owners: &[u32],
        positions: &[LatticePoint],
    ) -> Result<Vec<FixedCellSums>, Unsummable> {
        let n = positions.len();
        let width = params.width as usize;
        let bands: Vec<(Vec<Run>, u32, u32)> = owners
            .par_chunks(BAND as usize * width)
            .enumerate()
            .map(|(b, band)| {
                let (mut runs, mut bad, mut unfit) = (Vec::<Run>::new(), u32::MAX, u32::MAX);
                for (r, row) in band.chunks(width).enumerate() {
                    let j = b * BAND as usize + r;
                    // A run does not continue onto the next row.
                    let mut current = OUTSIDE;
                    for (i, &owner) in row.iter().enumerate() {
                        if owner as usize >= n {
                            continue;
                        }
                        if owner != current {
                            runs.push((owner, [0.0; SUM_COUNT], 0));
                            current = owner;
                        }
                        let k = j * width + i;
                        let w = match self.w.get(k) {
                            Some(&w) => w,
                            None => density_at(params, &problem.density, i as u32, j as u32),
                        };
                        let values = cell_values_with(
                            params,
                            problem,
                            positions[owner as usize],
                            i as u32,
                            j as u32,
                            w,
                        );
                        if density_is_bad(values[0]) {
                            bad = bad.min(k as u32);
                        }
                        if !values_fit(params, &values) {
                            unfit = unfit.min(k as u32);
                        }
                        let run = runs.last_mut().expect("a run");
                        for (s, v) in run.1.iter_mut().zip(values) {
                            *s += f64::from(v);
                        }
                        run.2 += 1;
                    }
                }
                (runs, bad, unfit)
            })
            .collect();
        let bad = bands.iter().map(|b| b.1).min().unwrap_or(u32::MAX);
        let unfit = bands.iter().map(|b| b.2).min().unwrap_or(u32::MAX);
        if bad != u32::MAX {
            return Err(Unsummable::BadDensity(bad));
        }
        if unfit != u32::MAX {
            return Err(Unsummable::Unfit(unfit));
        }
        let mut total = vec![([0f64; SUM_COUNT], 0u32); n];
        for (runs, _, _) in bands {
            for (owner, sums, cells) in runs {
                let t = &mut total[owner as usize];
                for (x, y) in t.0.iter_mut().zip(sums) {
                    *x += y;
                }
                t.1 += cells;
            }
        }
        fixed_sums(params, total)
    }
}
