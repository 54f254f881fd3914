//! The CPU backend under the L1 and L∞ norms: the exact assignment by row walks
//! (`norm_rows.rs`, the same owners as the twin `assign.rs` and `assign.wgsl`), then sums
//! per run of one owner along each row in `f64`, converted to fixed point once per
//! vehicle, as the fast path does (`spans.rs`), instead of a 128-bit conversion per cell
//! and value (`reduce.rs`).
//!
//! Each run is reduced in blocks of up to `LANES` cells (`RunBlock::run`): the lattice
//! distance under the norm, the cost kernel and its derivative per block
//! (`cost::cost_kernels`), the twin's six `f32` values per cell (as
//! `reduce::cell_values_with` computes them), `f64` block sums. The density is read from
//! its values made once per run when it is static, evaluated per cell at the iteration's
//! time otherwise. The twin's checks (`density_is_bad`, `values_fit`) are made per block
//! from the sums, maxima and minima; a block that fails them is checked cell by cell, so
//! the lowest failing cells are the twin's. Rows are taken in bands of
//! `spans::BAND`, in parallel; each band's runs are kept in row order and the bands are
//! added in band order, so the sums do not depend on the thread count.

use rayon::prelude::*;

use crate::buckets::Buckets;
use crate::cost::cost_kernels;
use crate::cpu::norm_rows;
use crate::cpu::reduce::{cell_values_with, direction, values_fit};
use crate::cpu::spans::{fixed_sums, sum_f64, Block, Unsummable, BAND, SUM_LANES};
use crate::density::{density_at, density_is_bad};
use crate::expr::{Lanes, LANES};
use crate::grid::{Grid, LatticePoint, SUBCELL};
use crate::metric;
use crate::problem::{FixedCellSums, Problem};
use crate::shader_data::{Params, OUTSIDE, SUM_COUNT};

/// The state of the per-run reduction: φ per cell when static.
pub struct Runs {
    /// φ per cell (0 outside), when static; empty otherwise.
    w: Vec<f32>,
    /// The candidate scans of the last assignment (`norm_rows::assign`).
    scans: u64,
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
        Runs { w, scans: 0 }
    }

    /// Writes the owner of every inside cell of `owners` (`norm_rows::assign`).
    pub fn assign(
        &mut self,
        params: &Params,
        owners: &mut [u32],
        positions: &[LatticePoint],
        buckets: &Buckets,
    ) {
        self.scans = norm_rows::assign(params, owners, positions, buckets);
    }

    /// The candidate scans the last [`Runs::assign`] made: one per step of its row walks,
    /// 0 before the first (and under L2, where it runs the twin).
    pub fn scans(&self) -> u64 {
        self.scans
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
                let mut block = RunBlock::new(params, problem);
                let (mut runs, mut flags) = (Vec::<Run>::new(), [u32::MAX; 2]);
                for (r, row) in band.chunks(width).enumerate() {
                    let j = b * BAND as usize + r;
                    // Runs of one owner along the row (a run does not continue onto the
                    // next row), each reduced in blocks of cells.
                    let mut i = 0;
                    while i < width {
                        let owner = row[i];
                        if owner as usize >= n {
                            i += 1;
                            continue;
                        }
                        let start = i;
                        while i < width && row[i] == owner {
                            i += 1;
                        }
                        let sums = block.run(
                            params,
                            problem,
                            &self.w,
                            positions[owner as usize],
                            j as u32,
                            start,
                            i,
                            &mut flags,
                        );
                        runs.push((owner, sums, (i - start) as u32));
                    }
                }
                (runs, flags[0], flags[1])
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

/// One block of up to [`LANES`] cells of a run: the fast path's block (`spans::Block`,
/// whose `cols`, `w`, `ox`, `d2`, kernels, values and limits serve as they are), beside it
/// the distance under the norm (which the L2 block does not keep: `d2` serves there), and
/// a cost expression's evaluator.
struct RunBlock {
    cells: Block,
    d: [f32; LANES],
    cost_lanes: Option<Lanes>,
}

impl RunBlock {
    fn new(params: &Params, problem: &Problem) -> RunBlock {
        let cost_lanes = problem.cost.program.as_ref().map(|p| {
            let mut lanes = Lanes::new(p, &[false]);
            lanes.set_uniform(p, &[0.0]);
            lanes
        });
        RunBlock {
            cells: Block::new(params),
            d: [0.0; LANES],
            cost_lanes,
        }
    }

    /// The sums of the cells `[a, b)` of row `j` (all inside, one owner at `p`), in blocks:
    /// the lattice distance under the norm, the cost kernel per block
    /// (`cost::cost_kernels`), the twin's six values (`reduce::cell_values_with`), `f64`
    /// block sums, and the twin's checks per block; a block that fails them is checked
    /// cell by cell, its lowest bad-density and unfit cells noted in `flags`.
    #[allow(clippy::too_many_arguments)]
    #[inline(never)]
    fn run(
        &mut self,
        params: &Params,
        problem: &Problem,
        static_w: &[f32],
        p: LatticePoint,
        j: u32,
        a: usize,
        b: usize,
        flags: &mut [u32; 2],
    ) -> [f64; SUM_COUNT] {
        let width = params.width as usize;
        let dy = Grid::centre_lattice(j) - p[1];
        let oy = dy as f32 / SUBCELL as f32;
        let l1 = params.metric == metric::kind::L1;
        let mut acc = [0f64; SUM_COUNT];
        let blk = &mut self.cells;
        let mut start = a;
        while start < b {
            let n = LANES.min(b - start);
            let row_start = j as usize * width;
            match static_w.get(row_start + start..row_start + start + n) {
                Some(w) => blk.w[..n].copy_from_slice(w),
                None => {
                    for (k, w) in blk.w[..n].iter_mut().enumerate() {
                        *w = density_at(params, &problem.density, (start + k) as u32, j);
                    }
                }
            }
            for k in 0..n {
                let col = (start + k) as u32;
                let dx = Grid::centre_lattice(col) - p[0];
                let (ax, ay) = (dx.unsigned_abs(), dy.unsigned_abs());
                let lattice = if l1 { ax + ay } else { ax.max(ay) };
                let d = lattice as f32 / SUBCELL as f32;
                blk.cols[k] = col;
                blk.ox[k] = dx as f32 / SUBCELL as f32;
                self.d[k] = d;
                blk.d2[k] = d * d;
            }
            let expression = problem.cost.program.as_ref().zip(self.cost_lanes.as_mut());
            let (kind, ca, cb) = (params.cost_kind, params.cost_a, params.cost_b);
            cost_kernels(
                kind,
                ca,
                cb,
                expression,
                &blk.d2[..n],
                &mut blk.kf,
                &mut blk.kg,
            );
            for k in 0..n {
                let (w, ox) = (blk.w[k], blk.ox[k]);
                let dx = Grid::centre_lattice(blk.cols[k]) - p[0];
                let wg = w * (blk.kg[k] * self.d[k]);
                let (ux, uy) = direction(params.metric, dx, dy);
                let v = [w, w * ox, w * oy, w * blk.kf[k], wg * ux, wg * uy];
                for (q, v) in v.into_iter().enumerate() {
                    blk.values[q][k] = v;
                }
            }
            let padded = n.next_multiple_of(SUM_LANES);
            let (mut unfit, mut bad) = (false, false);
            for (q, v) in blk.values.iter_mut().enumerate() {
                v[n..padded].fill(0.0);
                let (sum, largest, smallest) = sum_f64(&v[..padded]);
                acc[q] += sum;
                unfit |= !(sum.is_finite() && f64::from(largest) < blk.limits[q]);
                match q {
                    0 => bad = smallest < 0.0,
                    crate::shader_data::sum::COST => unfit |= smallest < 0.0,
                    _ => {}
                }
            }
            if bad || unfit {
                for k in 0..n {
                    let i = (start + k) as u32;
                    let values = cell_values_with(params, problem, p, i, j, blk.w[k]);
                    let index = j * params.width + i;
                    if density_is_bad(values[0]) {
                        flags[0] = flags[0].min(index);
                    }
                    if !values_fit(params, &values) {
                        flags[1] = flags[1].min(index);
                    }
                }
            }
            start += n;
        }
        acc
    }
}
