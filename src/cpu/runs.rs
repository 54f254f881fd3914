//! The CPU backend under the L1 and L∞ norms: the exact assignment by row walks
//! (`norm_rows.rs`, the same owners as the twin `assign.rs` and `assign.wgsl`), then sums
//! per run of one owner along each row in `f64`, converted to fixed point once per
//! vehicle, as the fast path does (`spans.rs`), instead of a 128-bit conversion per cell
//! and value (`reduce.rs`).
//!
//! # How it works
//! Under the squared cost over a static density ([`Reduction::Moments`]) a run's sums
//! follow from the moments `Σw`, `Σw·m`, `Σw·m²` of φ over its columns (m the column), as
//! on the L2 fast path: whole blocks of `spans::BLOCK` columns from block moments made once
//! per simulation, the cells at the ends one by one (`spans::column_moments`). The run is
//! first cut into *pieces* on which the distance is affine in the column, so that
//! `f = d²` is a quadratic in it (`o = (o_x, o_y)` the cell's offset from the vehicle,
//! cell units; `o_y` constant along the row):
//! - L1: where `o_x < 0`, `= 0` (at most one cell) and `> 0`; on a piece of sign `s`,
//!   `d = s·o_x + |o_y|`, the gradient's direction `(s, sign o_y)` ([`Piece::L1`]);
//! - L∞: where `o_x < −|o_y|` and `> |o_y|` (the arms: `d = |o_x|`, direction
//!   `(sign o_x, 0)`), where `|o_x| < |o_y|` (the flat bottom: `d = |o_y|`, direction
//!   `(0, sign o_y)`), and the cells on the diagonals `|o_x| = |o_y|` (at most two: half of
//!   each direction), as `reduce::direction` says.
//!
//! Each piece adds `Σw·o_x = M1 + c·M0` and `Σw·o_x² = M2 + 2c·M1 + c²·M0` (c the offset
//! of its first cell) into the cost and gradient sums as its distance says
//! ([`piece_sums`]), in `f64`. The twin's checks are bounded per run: the row's largest
//! density (made once, +∞ for a row with a negative or non-finite density) times the
//! run's farthest offsets and distance against each value's limit; a run that bound cannot
//! vouch for takes the blocks of cells below, which check each cell.
//!
//! Any other cost, or a density that changes in time ([`Reduction::Cells`]), is reduced
//! in blocks of up to `LANES` cells (`RunBlock::run`): the lattice distance under the
//! norm, the cost kernel and its derivative per block (`cost::cost_kernels`), the twin's
//! six `f32` values per cell (as `reduce::cell_values_with` computes them), `f64` block
//! sums. The density is read from its values made once per run when it is static,
//! evaluated per cell at the iteration's time otherwise. The twin's checks
//! (`density_is_bad`, `values_fit`) are made per block from the sums, maxima and minima; a
//! block that fails them is checked cell by cell, so the lowest failing cells are the
//! twin's.
//!
//! Rows are taken in bands of `spans::BAND`, in parallel; each band's runs are kept in
//! row order and the bands are added in band order, so the sums do not depend on the
//! thread count.

use rayon::prelude::*;

use crate::buckets::Buckets;
use crate::cost::cost_kernels;
use crate::cpu::norm_rows;
use crate::cpu::reduce::{cell_values_with, direction, values_fit};
use crate::cpu::spans::{fixed_sums, Block, Unsummable, BAND};
use crate::density::{density_at, density_is_bad};
use crate::expr::{Lanes, LANES};
use crate::grid::{Grid, LatticePoint, SUBCELL};
use crate::metric;
use crate::problem::{FixedCellSums, Problem};
use crate::shader_data::{Params, OUTSIDE, SUM_COUNT};

/// How [`Runs`] sums a run of cells of one owner.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reduction {
    /// The squared cost over a static density: from the density's moments over the run's
    /// pieces (a run whose values the bound cannot vouch for in blocks of cells instead).
    Moments,
    /// Any other cost, or a density that changes in time: in blocks of cells.
    Cells,
}

/// The state of the per-run reduction: φ per cell when static, and its moments for the
/// squared cost.
pub struct Runs {
    /// φ per cell (0 outside), when static; empty otherwise.
    w: Vec<f32>,
    /// The density's block moments and per-row bounds, for [`Reduction::Moments`].
    moments: Option<DensityMoments>,
    /// The candidate scans of the last assignment (`norm_rows::assign`).
    scans: u64,
    /// The runs the last reduction summed from moments, and in blocks of cells.
    summed: (u64, u64),
}

/// For [`Reduction::Moments`]: per row, per block of `spans::BLOCK` columns, the moments of
/// φ (`spans::row_block_moments`), and per row the largest density of its inside cells
/// (+∞ where one is negative or not finite, so that the row's runs take the blocks of
/// cells, which name the cell).
struct DensityMoments {
    width: usize,
    blocks: Vec<[f64; 3]>,
    blocks_per_row: usize,
    largest: Vec<f32>,
}

/// One run's owner, sums (cell units) and cells.
type Run = (u32, [f64; SUM_COUNT], u32);

/// One band's runs in row order, its lowest bad-density and unfit cells (`u32::MAX`:
/// none), and its runs summed from moments and in blocks of cells.
type BandRuns = (Vec<Run>, [u32; 2], (u64, u64));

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
        let moments = (Runs::reduction_of(problem) == Reduction::Moments).then(|| {
            let blocks = w
                .par_chunks(width)
                .flat_map_iter(crate::cpu::spans::row_block_moments)
                .collect();
            let largest = w
                .par_chunks(width)
                .map(|row| {
                    row.iter().fold(0f32, |m, &w| {
                        if density_is_bad(w) {
                            f32::INFINITY
                        } else {
                            m.max(w)
                        }
                    })
                })
                .collect();
            DensityMoments {
                width,
                blocks,
                blocks_per_row: width.div_ceil(crate::cpu::spans::BLOCK),
                largest,
            }
        });
        Runs {
            w,
            moments,
            scans: 0,
            summed: (0, 0),
        }
    }

    /// How runs of `problem` are summed.
    pub fn reduction_of(problem: &Problem) -> Reduction {
        if problem.density.is_static() && problem.cost.spec == crate::cost::Cost::Squared {
            Reduction::Moments
        } else {
            Reduction::Cells
        }
    }

    /// How runs are summed.
    pub fn reduction(&self) -> Reduction {
        if self.moments.is_some() {
            Reduction::Moments
        } else {
            Reduction::Cells
        }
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

    /// The runs the last [`Runs::reduce`] summed from the density's moments, and those it
    /// summed in blocks of cells (all of them under [`Reduction::Cells`]; under
    /// [`Reduction::Moments`] the runs the bound could not vouch for).
    pub fn summed(&self) -> (u64, u64) {
        self.summed
    }

    /// Bytes held beside the owner grid.
    pub fn state_bytes(&self) -> u64 {
        let moments = self.moments.as_ref().map_or(0, |m| {
            m.blocks.capacity() * size_of::<[f64; 3]>() + m.largest.capacity() * 4
        });
        (self.w.capacity() * 4 + moments) as u64
    }

    /// Every vehicle's sums over the owner grid `owners` at time `params.time`; an `Err`
    /// names the cell or vehicle that could not be summed, as the twins would.
    pub fn reduce(
        &mut self,
        params: &Params,
        problem: &Problem,
        owners: &[u32],
        positions: &[LatticePoint],
    ) -> Result<Vec<FixedCellSums>, Unsummable> {
        let n = positions.len();
        let width = params.width as usize;
        let (w, moments) = (&self.w, self.moments.as_ref());
        let bands: Vec<BandRuns> = owners
            .par_chunks(BAND as usize * width)
            .enumerate()
            .map(|(b, band)| {
                let mut block = RunBlock::new(params, problem);
                let (mut runs, mut flags) = (Vec::<Run>::new(), [u32::MAX; 2]);
                let mut summed = (0u64, 0u64);
                for (r, row) in band.chunks(width).enumerate() {
                    let j = b * BAND as usize + r;
                    // Runs of one owner along the row (a run does not continue onto the
                    // next row), each from its moments, else in blocks of cells.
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
                        let p = positions[owner as usize];
                        let limits = &block.cells.limits;
                        let by_moments = moments
                            .and_then(|m| m.run(params.metric, limits, w, p, j as u32, start, i));
                        let sums = match by_moments {
                            Some(sums) => {
                                summed.0 += 1;
                                sums
                            }
                            None => {
                                summed.1 += 1;
                                let j = j as u32;
                                block.run(params, problem, w, p, j, start, i, &mut flags)
                            }
                        };
                        runs.push((owner, sums, (i - start) as u32));
                    }
                }
                (runs, flags, summed)
            })
            .collect();
        self.summed = bands
            .iter()
            .fold((0, 0), |(m, c), b| (m + b.2 .0, c + b.2 .1));
        let bad = bands.iter().map(|b| b.1[0]).min().unwrap_or(u32::MAX);
        let unfit = bands.iter().map(|b| b.1[1]).min().unwrap_or(u32::MAX);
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

/// A piece of a run on which the distance to the owner is affine in the column (see the
/// module docs), with the gradient's direction there.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Piece {
    /// L1 where `o_x` has the sign `s` (−1, 0 or 1): `d = s·o_x + |o_y|`, direction
    /// `(s, sign o_y)`.
    L1 { s: f64 },
    /// L∞ where `|o_x| > |o_y|`: `d = |o_x|`, direction `(sign o_x, 0)`.
    Arm,
    /// L∞ where `|o_x| < |o_y|`: `d = |o_y|`, direction `(0, sign o_y)`.
    Flat,
    /// L∞ where `|o_x| = |o_y|`: `d = |o_y|`, half of each direction.
    Tie,
}

/// The pieces of the run of columns `[a, b)` (`a < b`) of a row at lattice offset `dy`
/// from its owner at lattice `x = px`, in column order, as `(start, end, piece)`; some
/// may be empty. Cut where the cell centre's lattice offset `dx = X_i − px` changes sign
/// (L1) or passes `±|dy|` (L∞).
fn pieces(l1: bool, px: i64, dy: i64, a: usize, b: usize) -> [(usize, usize, Piece); 5] {
    // The first column in [a, b] whose centre X_i = i·S + S/2 is at least t.
    let first_at = |t: i64| {
        let u = t - SUBCELL / 2;
        let i = -(-u).div_euclid(SUBCELL); // ⌈u / S⌉
        i.clamp(a as i64, b as i64) as usize
    };
    if l1 {
        let (zero, right) = (first_at(px), first_at(px + 1));
        let empty = (b, b, Piece::L1 { s: 1.0 });
        return [
            (a, zero, Piece::L1 { s: -1.0 }),
            (zero, right, Piece::L1 { s: 0.0 }),
            (right, b, Piece::L1 { s: 1.0 }),
            empty,
            empty,
        ];
    }
    let r = dy.abs();
    let tie_left = first_at(px - r);
    let flat = first_at(px - r + 1);
    // With dy = 0 both diagonals are the column dx = 0, and there is no flat bottom.
    let tie_right = first_at(px + r).max(flat);
    let arm_right = first_at(px + r + 1).max(tie_right);
    [
        (a, tie_left, Piece::Arm),
        (tie_left, flat, Piece::Tie),
        (flat, tie_right, Piece::Flat),
        (tie_right, arm_right, Piece::Tie),
        (arm_right, b, Piece::Arm),
    ]
}

/// Adds to `acc` the six sums (the order of `shader_data::sum`, cell units, the squared
/// cost: `k_f = d²`, `f'(d)/G = 2d`) of a piece whose density moments are `[m0, m1, m2]`
/// (m the column within the piece), `c` the x offset of its first cell and `oy` the
/// row's y offset.
fn piece_sums(acc: &mut [f64; SUM_COUNT], piece: Piece, [m0, m1, m2]: [f64; 3], c: f64, oy: f64) {
    // Σw·o_x and Σw·o_x² over the piece (o_x = c + m).
    let x1 = m1 + c * m0;
    let x2 = m2 + c * (2.0 * m1 + c * m0);
    let (ay, sy) = (oy.abs(), if oy == 0.0 { 0.0 } else { oy.signum() });
    let (cost, gx, gy) = match piece {
        Piece::L1 { s } => {
            // Σw·d = s·Σw·o_x + |o_y|·Σw.
            let wd = s * x1 + ay * m0;
            (
                x2 + 2.0 * ay * s * x1 + ay * ay * m0,
                2.0 * s * wd,
                2.0 * sy * wd,
            )
        }
        Piece::Arm => (x2, 2.0 * x1, 0.0),
        Piece::Flat => (oy * oy * m0, 0.0, 2.0 * oy * m0),
        // 2d · (sign o_x, sign o_y) / 2 = (o_x, o_y).
        Piece::Tie => (oy * oy * m0, x1, oy * m0),
    };
    let add = [m0, x1, oy * m0, cost, gx, gy];
    for (a, v) in acc.iter_mut().zip(add) {
        *a += v;
    }
}

impl DensityMoments {
    /// The sums of the cells `[a, b)` of row `j` (all inside, one owner at `p`; `w` the
    /// density per cell) from the density's moments over the run's pieces, under the norm `metric`; `None` when the
    /// bound (the row's largest density times the run's farthest offsets and distance,
    /// with room for the twin's `f32` roundings) cannot vouch that every cell's values
    /// fit `limits`.
    #[allow(clippy::too_many_arguments)]
    fn run(
        &self,
        metric: u32,
        limits: &[f64; SUM_COUNT],
        w: &[f32],
        p: LatticePoint,
        j: u32,
        a: usize,
        b: usize,
    ) -> Option<[f64; SUM_COUNT]> {
        let sub = SUBCELL as f64;
        let l1 = metric == metric::kind::L1;
        let px = i64::from(p[0]);
        let dy = i64::from(Grid::centre_lattice(j)) - i64::from(p[1]);
        let oy = dy as f64 / sub;
        let ox = |i: usize| (i64::from(Grid::centre_lattice(i as u32)) - px) as f64 / sub;
        let x = ox(a).abs().max(ox(b - 1).abs());
        let y = oy.abs();
        let d = if l1 { x + y } else { x.max(y) };
        let most = f64::from(self.largest[j as usize]) * (1.0 + 1e-6);
        let bounds = [
            most,
            most * x,
            most * y,
            most * d * d,
            2.0 * most * d,
            2.0 * most * d,
        ];
        if !bounds.iter().zip(limits).all(|(v, l)| v < l) {
            return None;
        }
        let row = &w[j as usize * self.width..][..self.width];
        let blocks = &self.blocks[j as usize * self.blocks_per_row..][..self.blocks_per_row];
        let mut acc = [0f64; SUM_COUNT];
        for (lo, hi, piece) in pieces(l1, px, dy, a, b) {
            if lo < hi {
                let m = crate::cpu::spans::column_moments(row, blocks, lo, hi);
                piece_sums(&mut acc, piece, m, ox(lo), oy);
            }
        }
        Some(acc)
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
            if blk.add_sums(n, &mut acc) {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;
    use crate::shader_data::sum;

    /// A `size²` unit square under `norm` with a Gaussian φ and the squared cost, its
    /// parameters for `n` vehicles, and the reduction's state (every cell inside).
    fn setup(norm: &str, size: u32, n: u32) -> (Problem, Params, Runs) {
        let text = format!(
            "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n[grid]\nresolution = {size}\n[density]\nkind = \"gaussian\"\ncomponents = [{{ center = [0.3, 0.6], sigma = 0.2, weight = 1.0 }}]\n[metric]\nnorm = \"{norm}\"\n[vehicles]\ncount = {n}\n"
        );
        let s = crate::scenario::parse(&text, std::path::Path::new("runs-test.toml"))
            .expect("scenario");
        let params = s.problem.params(n);
        let owners = vec![0u32; (size * size) as usize];
        let runs = Runs::new(&params, &s.problem, &owners);
        (s.problem, params, runs)
    }

    /// Whether each of `got` is within `tol` of `expected` relative to `scale`, the sum of
    /// the magnitudes of the cells' values (so that a sum that cancels is held to its
    /// terms): the first that is not, with both values.
    fn compare(
        got: &[f64; SUM_COUNT],
        expected: &[f64; SUM_COUNT],
        scale: &[f64; SUM_COUNT],
        tol: f64,
    ) -> Result<(), String> {
        for q in 0..SUM_COUNT {
            let off = (got[q] - expected[q]).abs();
            if off.is_nan() || off > tol * scale[q] {
                return Err(format!(
                    "sum {q}: {} against {} (scale {})",
                    got[q], expected[q], scale[q]
                ));
            }
        }
        Ok(())
    }

    /// The moment sums of the run `[a, b)` of row `j` for a vehicle at `p`, the same with
    /// its pieces changed by `change`, the twin's blocks of cells, and the sum of the
    /// magnitudes of the twin's cell values.
    #[allow(clippy::type_complexity)]
    fn both(
        (problem, params, runs): &(Problem, Params, Runs),
        p: LatticePoint,
        j: u32,
        a: usize,
        b: usize,
        change: fn(Piece) -> Piece,
    ) -> (
        [f64; SUM_COUNT],
        [f64; SUM_COUNT],
        [f64; SUM_COUNT],
        [f64; SUM_COUNT],
    ) {
        let moments = runs.moments.as_ref().expect("the squared cost's moments");
        let mut block = RunBlock::new(params, problem);
        let limits = block.cells.limits;
        let got = moments
            .run(params.metric, &limits, &runs.w, p, j, a, b)
            .expect("within the bound");
        let mut flags = [u32::MAX; 2];
        let twin = block.run(params, problem, &runs.w, p, j, a, b, &mut flags);
        assert_eq!(flags, [u32::MAX; 2]);
        let mut scale = [0f64; SUM_COUNT];
        for i in a..b {
            let w = runs.w[j as usize * params.width as usize + i];
            let values = cell_values_with(params, problem, p, i as u32, j, w);
            for (s, v) in scale.iter_mut().zip(values) {
                *s += f64::from(v).abs();
            }
        }
        // The same pieces, changed.
        let l1 = params.metric == metric::kind::L1;
        let dy = i64::from(Grid::centre_lattice(j)) - i64::from(p[1]);
        let (sub, width) = (SUBCELL as f64, params.width as usize);
        let row = &runs.w[j as usize * width..][..width];
        let blocks = &moments.blocks[j as usize * moments.blocks_per_row..];
        let mut changed = [0f64; SUM_COUNT];
        for (lo, hi, piece) in pieces(l1, i64::from(p[0]), dy, a, b) {
            if lo < hi {
                let m = crate::cpu::spans::column_moments(row, blocks, lo, hi);
                let c = (i64::from(Grid::centre_lattice(lo as u32)) - i64::from(p[0])) as f64;
                piece_sums(&mut changed, change(piece), m, c / sub, dy as f64 / sub);
            }
        }
        (got, changed, twin, scale)
    }

    /// Vehicles on cell centres, on cell edges, on a row's centre line, on the diagonals
    /// of cell centres, and anywhere; runs that straddle the vehicle's column, that end at
    /// it, and that lie to either side.
    fn cases(rng: &mut SplitMix64, size: u32) -> Vec<(LatticePoint, u32, usize, usize)> {
        let s = SUBCELL as i32;
        let mut out = Vec::new();
        for k in 0..600 {
            let (ci, cj) = (
                (rng.next_u64() % u64::from(size)) as i32,
                (rng.next_u64() % u64::from(size)) as i32,
            );
            let j = (rng.next_u64() % u64::from(size)) as u32;
            let mut any = || (rng.next_u64() % SUBCELL as u64) as i32;
            let (fx, fy) = (any(), any());
            let centre = [ci * s + s / 2, cj * s + s / 2];
            let p = match k % 6 {
                // A cell centre (dx = 0 at one column; under L∞ both diagonals there).
                0 => centre,
                // A cell edge and a row's centre line (dy = 0 on row cj).
                1 => [ci * s, cj * s + s / 2],
                // On the diagonal of a cell centre of row j, off the column grid.
                2 => {
                    let dy = Grid::centre_lattice(j) - (cj * s + fy);
                    [Grid::centre_lattice(ci as u32) - dy, cj * s + fy]
                }
                3 => [ci * s + fx, Grid::centre_lattice(j)],
                _ => [ci * s + fx, cj * s + fy],
            };
            let p = [
                p[0].clamp(0, size as i32 * s),
                p[1].clamp(0, size as i32 * s),
            ];
            let column = (p[0] / s).clamp(0, size as i32 - 1) as usize;
            let n = size as usize;
            let (a, b) = match k % 4 {
                // Straddling the vehicle's column.
                0 | 1 => {
                    let a = column.saturating_sub((rng.next_u64() % 40) as usize);
                    (a, (column + 1 + (rng.next_u64() % 40) as usize).min(n))
                }
                // Ending at it, or starting at it.
                2 => (
                    column.saturating_sub((rng.next_u64() % 30) as usize),
                    column + 1,
                ),
                // Anywhere.
                _ => {
                    let a = (rng.next_u64() % n as u64) as usize;
                    (a, a + 1 + (rng.next_u64() % (n - a) as u64) as usize)
                }
            };
            out.push((p, j, a, b));
        }
        out
    }

    #[test]
    fn moment_runs_equal_the_twins_blocks_of_cells() {
        let mut rng = SplitMix64::new(14);
        for norm in ["l1", "linf"] {
            let setup = setup(norm, 100, 1);
            assert_eq!(setup.2.reduction(), Reduction::Moments);
            // How often each kind of piece was met: each must be.
            let mut met = [0u32; 4];
            for (p, j, a, b) in cases(&mut rng, 100) {
                let (got, same, twin, scale) = both(&setup, p, j, a, b, |p| p);
                assert_eq!(got, same, "the pieces unchanged are the run's sums");
                compare(&got, &twin, &scale, 1e-6)
                    .unwrap_or_else(|e| panic!("{norm}: {p:?}, row {j}, [{a}, {b}): {e}"));
                let dy = i64::from(Grid::centre_lattice(j)) - i64::from(p[1]);
                for (lo, hi, piece) in pieces(norm == "l1", i64::from(p[0]), dy, a, b) {
                    if lo < hi {
                        met[match piece {
                            Piece::L1 { s: 0.0 } => 0,
                            Piece::L1 { .. } | Piece::Arm => 1,
                            Piece::Flat => 2,
                            Piece::Tie => 3,
                        }] += 1;
                    }
                }
            }
            let needed = if norm == "l1" {
                [1, 1, 0, 0]
            } else {
                [0, 1, 1, 1]
            };
            for (m, n) in met.iter().zip(needed) {
                assert!(*m >= 10 * n, "{norm}: pieces met {met:?}");
            }
        }
    }

    #[test]
    fn a_row_the_bound_cannot_vouch_for_takes_the_blocks_of_cells() {
        for norm in ["l1", "linf"] {
            let (problem, params, mut runs) = setup(norm, 60, 5);
            let positions: Vec<LatticePoint> = vec![
                [7 << 16, 9 << 16],
                [50 << 16, 12 << 16],
                [31 << 16, 31 << 16],
                [3 << 16, 55 << 16],
                [44 << 16, 40 << 16],
            ];
            let mut owners = vec![0u32; 60 * 60];
            crate::cpu::assign::assign_brute_force(&params, &mut owners, &positions);
            let all = runs.reduce(&params, &problem, &owners, &positions).unwrap();
            let (moments, cells) = runs.summed();
            assert!(moments > 0 && cells == 0, "{norm}: {moments}, {cells}");
            // Row 31 as if it held a bad density: its runs (through the vehicle at
            // (31, 31)) take the blocks of cells, the others their moments.
            runs.moments.as_mut().unwrap().largest[31] = f32::INFINITY;
            let again = runs.reduce(&params, &problem, &owners, &positions).unwrap();
            let (m, c) = runs.summed();
            assert!(c > 0 && m + c == moments, "{norm}: {m}, {c} of {moments}");
            // Within 1e-6 of each quantity's largest sum (a moment may cancel to 0).
            let value = |v: u128| v as i128 as f64;
            for q in 0..SUM_COUNT {
                let scale = all
                    .iter()
                    .map(|x| value(x.sums[q]).abs())
                    .fold(0.0, f64::max);
                for (x, y) in all.iter().zip(&again) {
                    assert_eq!(x.cells, y.cells);
                    let (a, b) = (value(x.sums[q]), value(y.sums[q]));
                    assert!((a - b).abs() <= 1e-6 * scale, "{norm}, sum {q}: {a} {b}");
                }
            }
        }
    }

    #[test]
    fn the_comparison_fails_on_pieces_summed_wrongly() {
        // Summing the column dx = 0 as if dx > 0 (L1), a diagonal cell as an arm or a flat
        // bottom's cell (L∞): the same cases catch each.
        let mut rng = SplitMix64::new(15);
        type Change = (&'static str, fn(Piece) -> Piece);
        let wrong: [Change; 3] = [
            ("l1", |p| match p {
                Piece::L1 { s: 0.0 } => Piece::L1 { s: 1.0 },
                p => p,
            }),
            ("linf", |p| if p == Piece::Tie { Piece::Arm } else { p }),
            ("linf", |p| if p == Piece::Tie { Piece::Flat } else { p }),
        ];
        for (norm, change) in wrong {
            let setup = setup(norm, 100, 1);
            let caught = cases(&mut rng, 100)
                .into_iter()
                .filter(|&(p, j, a, b)| {
                    let (_, changed, twin, scale) = both(&setup, p, j, a, b, change);
                    compare(&changed, &twin, &scale, 1e-6).is_err()
                })
                .count();
            assert!(caught >= 10, "{norm}: a wrong piece caught {caught} times");
        }
        // And a sum off by 1e-5 of its scale.
        let (a, mut b) = ([1.0; SUM_COUNT], [1.0; SUM_COUNT]);
        assert!(compare(&a, &b, &[1.0; SUM_COUNT], 1e-6).is_ok());
        b[sum::GRAD_X] += 1e-5;
        assert!(compare(&a, &b, &[1.0; SUM_COUNT], 1e-6).is_err());
    }
}
