//! The CPU backend's fast path under the L2 metric: exact owners by row envelopes, and
//! sums per run of cells, for any density and cost.
//!
//! # How it works
//! `sweep.rs` gives every row of cells a short list of candidate vehicles that holds all
//! of the row's owners. Along the row at lattice height `Y`, vehicle v's squared distance
//! to the centre `X` is `X² − 2·px_v·X + K_v` with `K_v = px_v² + (Y − py_v)²`: dropping the
//! common `X²`, each vehicle is a line in `X`, and the owners along the row follow the lower
//! envelope of those lines. For two lines with `px_a < px_b`, `b` beats `a` (strictly
//! nearer, or as near with the lower index) on a suffix of the row, from a cell `t_ab`
//! computed exactly; the usual convex-hull stack over these discrete thresholds leaves, in
//! order, the vehicles that own a cell and the cells where ownership passes on. That is
//! exactly the brute-force owner of every cell, ties included, at a cost per row that grows
//! with the Voronoi cells the row crosses.
//!
//! Under L2 the owners depend on the positions alone, so every L2 problem takes the row
//! envelopes; how a run of cells is reduced depends on the density and the cost
//! ([`Reduction`]):
//! - the squared cost over a static density: from the density's moments (below);
//! - the squared cost over a density that changes in time: each row's densities first,
//!   over the row's whole extent (`density::density_row`, at the iteration's time; an
//!   expression in blocks of 64 cells whatever the runs), then one check of the row
//!   ([`row_range`]: finite, not negative, its largest) and each run's moments in four
//!   `f64` lanes ([`run_moments_lanes`]), each run checked by a bound: the row's largest
//!   density times the run's farthest offsets against each quantity's limit; a row or
//!   run that fails it takes the blocks of cells below;
//! - any other cost (over any density): the row's runs' inside cells gathered one after
//!   another, structure of arrays ([`RowCells`]), with the twin's `f32` values per cell
//!   (`cell_values`). The density is read from its values made once per simulation when
//!   static; when it changes in time, each row's densities are evaluated first, at the
//!   iteration's time (`density::density_row`: a Gaussian from per-column and per-row
//!   factors, an expression over blocks with its `y`- and `t`-only operations once per
//!   row). Then the offsets and squared distances per run, the cost kernel and its
//!   derivative over the whole row in blocks of [`LANES`] cells across runs
//!   (`cost::cost_kernels`, one match on the kind per block; an expression cost's
//!   program dispatched once per block), then per run, per block of up to [`LANES`] of
//!   its cells, in one pass ([`block_sums`]) five products summed in `f32` over 8 partial
//!   lanes (each at most 8 cells) and added in `f64`, and the twin's checks
//!   (`density_is_bad`, `values_fit`) as bounds from the block's largest density, kernel
//!   values and offsets. A block those bounds cannot vouch for takes the twin's six
//!   values per cell, their `f64` sums and checks ([`exact_block`]); one that fails them
//!   is checked again cell by cell, so the error names the same lowest cell as the
//!   twin's.
//!
//! [`FastPath::taken`] counts the runs and blocks that took each path, for the tests.
//!
//! For the squared cost each run of cells `[a, b)` of one owner needs `Σw`, `Σw·o` and
//! `Σw·|o|²` (o the cell's offset from the vehicle, cell units). From the run's moments
//! `M0 = Σw`, `M1 = Σw·m`, `M2 = Σw·m²` (w the packed density, evaluated once per
//! simulation; m the column within the run) they follow in a few multiply-adds, since
//! `o = (m + dx, dy)` with `dx`, `dy` constant on the run: no per-cell distance or cost
//! evaluation. The moments themselves come from each row's blocks of [`BLOCK`] columns,
//! whose moments are made once per simulation too, and from the cells before and after the
//! run's whole blocks, one by one ([`run_moments`]): a run of L cells costs about
//! L / 16 + 16 steps.
//!
//! Determinism: rows are taken in bands of [`BAND`] rows, in parallel; each band sums its
//! runs per vehicle in `f64` in row order, and the bands' sums are added in band order, then
//! converted once to the fixed-point format of `fixed.rs`. Neither order depends on the
//! thread count.
//!
//! Owners: an iteration writes the runs' owners into the grid only when asked
//! (`write_owners`); the backend does so when the grid is read, rerunning the iteration.
//!
//! Memory: the owner grid and the density, 4 bytes each, and 24 bytes of block moments per
//! 16 cells: 9.5 bytes per cell (the block moments only for the squared cost, the density
//! only when static); the row candidates (`sweep.rs`) and one `f64` accumulator per vehicle
//! for each thread.

use std::sync::Mutex;

use rayon::prelude::*;

use crate::cost::cost_kernels;
use crate::cpu::sweep::{best_per_px, merge_ranks, Line, RowCandidates, Site};
use crate::density::{density_at, density_is_bad, density_row, gaussian_columns};
use crate::expr::{Lanes, Program, LANES};
use crate::fixed::{to_fixed_f64, QUANTITY_OF_SUM};
use crate::grid::{Grid, LatticePoint, SUBCELL};
use crate::problem::{FixedCellSums, Problem};
use crate::shader_data::{sum, Params, OUTSIDE, SUM_COUNT};

/// Rows per band: the unit of parallel work and of the fixed summation order.
pub const BAND: u32 = 16;

/// Whether the fast path computes `problem`: any density and cost under the L2 metric.
pub fn applies(problem: &Problem) -> bool {
    problem.metric == crate::metric::Norm::L2
}

/// How the fast path reduces a run of cells of one owner.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reduction {
    /// The squared cost over a static density: from the density's block moments.
    Moments,
    /// Any other cost over a static density: in blocks of cells, the density read from its
    /// values made once per simulation.
    StaticCells,
    /// A density that changes in time with the squared cost: each row's density evaluated
    /// at the iteration's time, then each run's sums from its moments, as [`Moments`]
    /// does (a run whose values could leave their range, by a bound from the row's largest
    /// density and the run's farthest cell, in blocks of cells instead).
    ///
    /// [`Moments`]: Reduction::Moments
    TimedMoments,
    /// A density that changes in time, any other cost: in blocks of cells, the density
    /// evaluated at the iteration's time.
    TimedCells,
}

impl Reduction {
    /// The reduction for `problem`.
    pub fn of(problem: &Problem) -> Reduction {
        match (
            problem.density.is_static(),
            problem.cost.spec == crate::cost::Cost::Squared,
        ) {
            (true, true) => Reduction::Moments,
            (true, false) => Reduction::StaticCells,
            (false, true) => Reduction::TimedMoments,
            (false, false) => Reduction::TimedCells,
        }
    }
}

/// Why an iteration's sums could not be made: the lowest counted cell (row-major) whose
/// density is negative or not finite, else the lowest one with a value outside its
/// quantity's range (`values_fit`), else the lowest vehicle whose total passes the 128-bit
/// range of its scale. The twins report the same cells.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unsummable {
    BadDensity(u32),
    Unfit(u32),
    OutOfRange(u32),
}

/// How many runs and blocks took each path in the last iteration (summed over its tasks):
/// for the tests, which check that a problem takes the path its [`Reduction`] names.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Taken {
    /// Runs summed from their moments (`Moments`, `TimedMoments`).
    pub moment_runs: u64,
    /// Runs summed in blocks of cells (`StaticCells`, `TimedCells`, and a `TimedMoments`
    /// run or row that its bound could not vouch for).
    pub cell_runs: u64,
    /// Blocks of cells that the one-pass sums could not vouch for, summed value by value
    /// (`exact_block`).
    pub exact_blocks: u64,
}

impl Taken {
    fn add(self, other: Taken) -> Taken {
        Taken {
            moment_runs: self.moment_runs + other.moment_runs,
            cell_runs: self.cell_runs + other.cell_runs,
            exact_blocks: self.exact_blocks + other.exact_blocks,
        }
    }
}

/// The lowest bad-density and unfit cells a band of rows met (`u32::MAX`: none).
#[derive(Debug, Clone, Copy)]
struct CellFlags {
    bad: u32,
    unfit: u32,
}

impl CellFlags {
    const NONE: CellFlags = CellFlags {
        bad: u32::MAX,
        unfit: u32::MAX,
    };

    fn min(self, other: CellFlags) -> CellFlags {
        CellFlags {
            bad: self.bad.min(other.bad),
            unfit: self.unfit.min(other.unfit),
        }
    }
}

/// The fast path's state for one run: the density per cell, each row's span of inside
/// cells, and buffers kept from one iteration to the next.
pub struct FastPath {
    width: usize,
    reduction: Reduction,
    /// φ per cell (0 outside), when static.
    w: Vec<f32>,
    /// Per row, per block of [`BLOCK`] columns: the moments of `w` over the block
    /// ([`BlockMoments`]); a run sums its whole blocks from these.
    blocks: Vec<BlockMoments>,
    blocks_per_row: usize,
    /// Per row, the columns `[first, last + 1)` from its first to its last inside cell,
    /// and whether every cell between them is inside.
    extents: Vec<(u32, u32, bool)>,
    candidates: RowCandidates,
    /// A time-varying Gaussian's column factors at the iteration's time
    /// (`density::gaussian_columns`), made once per iteration.
    columns: Vec<f32>,
    /// Per-vehicle accumulators, one per task running at a time.
    pool: Mutex<Vec<BandSums>>,
    /// The paths the last iteration's runs took.
    taken: Mutex<Taken>,
    sweep_ms: f64,
}

impl FastPath {
    /// The state for `problem`, whose inside cells are those of `owners` (`OUTSIDE`
    /// elsewhere): φ per inside cell when static, and its block moments for the squared
    /// cost.
    pub fn new(params: &Params, problem: &Problem, owners: &[u32]) -> FastPath {
        let width = params.width as usize;
        let reduction = Reduction::of(problem);
        let mut w = Vec::new();
        if problem.density.is_static() {
            w = vec![0f32; owners.len()];
            w.par_chunks_mut(width).enumerate().for_each(|(j, row)| {
                let inside = &owners[j * width..][..width];
                for (i, (w, &o)) in row.iter_mut().zip(inside).enumerate() {
                    if o != OUTSIDE {
                        *w = density_at(params, &problem.density, i as u32, j as u32);
                    }
                }
            });
        }
        let blocks_per_row = width.div_ceil(BLOCK);
        let blocks = if reduction == Reduction::Moments {
            w.par_chunks(width)
                .flat_map_iter(|row| {
                    row.chunks(BLOCK)
                        .map(|block| add_cells([0.0; 3], block, 0.0))
                })
                .collect()
        } else {
            Vec::new()
        };
        let extents = owners
            .chunks(width)
            .map(|row| {
                let first = row.iter().position(|&o| o != OUTSIDE);
                let last = row.iter().rposition(|&o| o != OUTSIDE);
                match (first, last) {
                    (Some(a), Some(b)) => {
                        let solid = row[a..=b].iter().all(|&o| o != OUTSIDE);
                        (a as u32, b as u32 + 1, solid)
                    }
                    _ => (0, 0, true),
                }
            })
            .collect();
        FastPath {
            width,
            reduction,
            w,
            blocks,
            blocks_per_row,
            extents,
            candidates: RowCandidates::default(),
            columns: Vec::new(),
            pool: Mutex::new(Vec::new()),
            taken: Mutex::new(Taken::default()),
            sweep_ms: 0.0,
        }
    }

    /// Bytes held beside the owner grid, by capacity: the density and the per-row tables
    /// (grid), and the row candidates and per-thread accumulators (vehicles).
    pub fn state_bytes(&self) -> (u64, u64) {
        let grid = self.w.capacity() * 4
            + self.blocks.capacity() * size_of::<BlockMoments>()
            + self.extents.capacity() * 12
            + self.columns.capacity() * 4;
        let pool = self.pool.lock().map_or(0, |pool| {
            pool.iter()
                .map(|b| b.slot.capacity() * 4 + b.sums.capacity() * size_of::<(u32, Partial)>())
                .sum()
        });
        let (rows, vehicles) = self.candidates.state_bytes();
        ((grid + rows) as u64, (vehicles + pool) as u64)
    }

    /// How a run of cells is reduced.
    pub fn reduction(&self) -> Reduction {
        self.reduction
    }

    /// How many runs and blocks took each path in the last iteration.
    pub fn taken(&self) -> Taken {
        self.taken.lock().map_or(Taken::default(), |t| *t)
    }

    /// Milliseconds the last iteration's sweeps took (`sweep.rs`).
    pub fn sweep_ms(&self) -> f64 {
        self.sweep_ms
    }

    /// Adds the sums of row `j`'s runs to `sums`, and writes their owners into `row` when
    /// `write_owners` (otherwise `row` is only read, for which cells are inside).
    #[allow(clippy::too_many_arguments)]
    fn row(
        &self,
        params: &Params,
        problem: &Problem,
        flags: &mut CellFlags,
        j: u32,
        row: &mut [u32],
        write_owners: bool,
        sums: &mut BandSums,
        merged: &mut Vec<u32>,
        hull: &mut Vec<(Line, i64)>,
        runs: &mut Vec<(i64, i64, Line)>,
        scratch: &mut Scratch,
    ) {
        let (i0, i1, solid) = self.extents[j as usize];
        if i0 >= i1 {
            return;
        }
        let (candidates, sites) = (&self.candidates, self.candidates.sites());
        merge_ranks(candidates.below(j), candidates.above(j), merged);
        let y = Grid::centre_lattice(j);
        row_envelope(merged, sites, y, i0.into(), i1.into(), hull, runs);
        let Scratch {
            row_w: timed_w,
            block,
            cells: row_cells,
            density_lanes,
            cost_lanes,
            taken,
        } = scratch;
        let timed = !problem.density.is_static();
        let row_w = if timed {
            timed_w.resize(self.width, 0.0);
            density_row(
                params,
                &problem.density,
                &self.columns,
                density_lanes.as_mut(),
                j,
                i0 as usize,
                i1 as usize,
                timed_w,
            );
            if !solid {
                // 0 outside the domain, as the static densities (for the moments).
                for (w, &o) in timed_w[i0 as usize..i1 as usize]
                    .iter_mut()
                    .zip(&row[i0 as usize..i1 as usize])
                {
                    if o == OUTSIDE {
                        *w = 0.0;
                    }
                }
            }
            &timed_w[..]
        } else {
            &self.w[j as usize * self.width..][..self.width]
        };
        let cost = problem.cost.program.as_ref().zip(cost_lanes.as_mut());
        // The timed moments need the row's densities finite and not negative (outside
        // cells are 0), and its largest for the bound of each run's values.
        let mut largest_w = 0f64;
        let by_moments = match self.reduction {
            Reduction::Moments => true,
            Reduction::TimedMoments => {
                let (fine, largest) = row_range(&row_w[i0 as usize..i1 as usize]);
                largest_w = f64::from(largest);
                fine
            }
            Reduction::StaticCells | Reduction::TimedCells => false,
        };
        if !by_moments {
            if write_owners {
                for &(a, b, line) in runs.iter() {
                    for c in &mut row[a as usize..b as usize] {
                        if *c != OUTSIDE {
                            *c = line.v;
                        }
                    }
                }
            }
            let runs = runs.iter().map(|&(a, b, line)| {
                (a as usize, b as usize, sites[line.rank as usize], line.rank)
            });
            row_cells.gather(row, row_w, solid, j, runs);
            row_cells.kernels(params, cost);
            row_cells.reduce(params, flags, block, j, sums, taken);
            return;
        }
        let row_blocks = (self.reduction == Reduction::Moments)
            .then(|| &self.blocks[j as usize * self.blocks_per_row..][..self.blocks_per_row]);
        let sub = SUBCELL as f64;
        for &(a, b, line) in runs.iter() {
            let (a, b, v) = (a as usize, b as usize, line.v);
            // Count the run's inside cells, writing the owner into them if asked.
            let cells = match (solid, write_owners) {
                (true, true) => {
                    row[a..b].fill(v);
                    (b - a) as u32
                }
                (true, false) => (b - a) as u32,
                (false, true) => {
                    let mut cells = 0u32;
                    for c in &mut row[a..b] {
                        if *c != OUTSIDE {
                            *c = v;
                            cells += 1;
                        }
                    }
                    cells
                }
                (false, false) => row[a..b].iter().filter(|&&c| c != OUTSIDE).count() as u32,
            };
            if cells == 0 {
                continue;
            }
            let p = sites[line.rank as usize];
            // Offsets in cells: o_x = m + dx for column m of the run, o_y = dy.
            let dx = a as f64 + 0.5 - f64::from(p.x) / sub;
            let dy = f64::from(j) + 0.5 - f64::from(p.y) / sub;
            let [m0, m1, m2] = match row_blocks {
                Some(blocks) => run_moments(row_w, blocks, a, b),
                None => {
                    // Every value of the run within its limit, by the bound |w·o| ≤ W·|o|
                    // with the largest offsets at the run's ends (and room for the f32
                    // roundings of the twin's values); otherwise the run in blocks of
                    // cells, which checks each cell.
                    let x = dx.abs().max((dx + (b - a - 1) as f64).abs());
                    let y = dy.abs();
                    let w = largest_w * (1.0 + 1e-6);
                    let bounds = [
                        w,
                        w * x,
                        w * y,
                        w * (x * x + y * y),
                        2.0 * w * x,
                        2.0 * w * y,
                    ];
                    if bounds.iter().zip(&block.limits).any(|(v, l)| v >= l) {
                        let run = [(a, b, p, line.rank)].into_iter();
                        row_cells.gather(row, row_w, solid, j, run);
                        row_cells.kernels(params, None);
                        row_cells.reduce(params, flags, block, j, sums, taken);
                        continue;
                    }
                    run_moments_lanes(&row_w[a..b])
                }
            };
            let mx = m1 + dx * m0;
            let my = dy * m0;
            let cost = m2 + 2.0 * dx * m1 + (dx * dx + dy * dy) * m0;
            // The squared cost's kernel gradient is 2·o (cost.rs), so its sums are twice
            // the moments.
            sums.add(line.rank, [m0, mx, my, cost, 2.0 * mx, 2.0 * my], cells);
            taken.moment_runs += 1;
        }
    }
}

/// Buffers of one task for the reductions in blocks of cells: the row's density when it changes
/// in time, one block of cell values, the row's gathered cells, the expression
/// evaluators, and the counts of the paths taken.
struct Scratch {
    row_w: Vec<f32>,
    block: Block,
    cells: RowCells,
    /// A density expression's evaluator (`y` and `t` uniform along a row).
    density_lanes: Option<Lanes>,
    /// A cost expression's evaluator, its constants set.
    cost_lanes: Option<Lanes>,
    /// The paths the task's runs took.
    taken: Taken,
}

impl Scratch {
    fn new(params: &Params, problem: &Problem) -> Scratch {
        let density_lanes = problem
            .density
            .program
            .as_ref()
            .map(|p| Lanes::new(p, &[false, true, true]));
        let cost_lanes = problem.cost.program.as_ref().map(|p| {
            let mut lanes = Lanes::new(p, &[false]);
            lanes.set_uniform(p, &[0.0]);
            lanes
        });
        Scratch {
            row_w: Vec::new(),
            block: Block::new(params),
            cells: RowCells::default(),
            density_lanes,
            cost_lanes,
            taken: Taken::default(),
        }
    }
}

/// One block of up to [`LANES`] cells of a run, structure of arrays: columns, density,
/// x offsets (cell units), squared distances and the cost kernel `(k_f, k_g)`: the L1 and
/// L∞ reduction's block (`cpu::runs`). The fast path's blocks of cells lie in
/// [`RowCells`] and use only its limits and its values ([`exact_block`]).
pub(crate) struct Block {
    pub(crate) cols: [u32; LANES],
    pub(crate) w: [f32; LANES],
    pub(crate) ox: [f32; LANES],
    pub(crate) d2: [f32; LANES],
    pub(crate) kf: [f32; LANES],
    pub(crate) kg: [f32; LANES],
    /// The six values per cell, in the order of `shader_data::sum`.
    pub(crate) values: [[f32; LANES]; SUM_COUNT],
    /// Each value's limit `2^L` (`Params::limit_bits`): a finite value fits below it.
    pub(crate) limits: [f64; SUM_COUNT],
}

impl Block {
    pub(crate) fn new(params: &Params) -> Block {
        Block {
            limits: std::array::from_fn(|q| 2f64.powi(params.limit_bits[QUANTITY_OF_SUM[q]])),
            cols: [0; LANES],
            w: [0.0; LANES],
            ox: [0.0; LANES],
            d2: [0.0; LANES],
            kf: [0.0; LANES],
            kg: [0.0; LANES],
            values: [[0.0; LANES]; SUM_COUNT],
        }
    }

    /// Adds the sums of the first `n` of each quantity's values to `acc` (the values
    /// padded with zeros to a multiple of the summing lanes) and says whether the block
    /// must be checked cell by cell: a cell with a value that is not finite makes its sum
    /// not finite (no sum of finite f32 values leaves f64), so beside the sums only the
    /// largest magnitudes (against each quantity's 2^L) and the smallest density and cost
    /// (negative?) are needed.
    pub(crate) fn add_sums(&mut self, n: usize, acc: &mut [f64; SUM_COUNT]) -> bool {
        let padded = n.next_multiple_of(SUM_LANES);
        let mut suspect = false;
        for (q, v) in self.values.iter_mut().enumerate() {
            v[n..padded].fill(0.0);
            let (sum, largest, smallest) = sum_f64(&v[..padded]);
            acc[q] += sum;
            suspect |= !(sum.is_finite() && f64::from(largest) < self.limits[q]);
            // A negative density (the mass's values are the weights), or a negative cost.
            if q == sum::MASS || q == sum::COST {
                suspect |= smallest < 0.0;
            }
        }
        suspect
    }
}

/// Lanes of [`row_range`] and [`run_moments_lanes`].
const RANGE_LANES: usize = 8;
const MOMENT_LANES: usize = 4;

/// Whether every value of `v` is finite and not negative (−0 counts as 0, as in
/// `density_is_bad`), and the largest (0 for none), in [`RANGE_LANES`] lanes that
/// vectorize: a running maximum and minimum per lane, and per lane the sum of `x·0`,
/// which stays ±0 unless some `x` is ∞ or NaN.
fn row_range(v: &[f32]) -> (bool, f32) {
    const L: usize = RANGE_LANES;
    let (mut largest, mut smallest, mut zero) = ([0f32; L], [0f32; L], [0f32; L]);
    let chunks = v.chunks_exact(L);
    let tail = chunks.remainder();
    let mut step = |l: usize, x: f32| {
        // Plain comparisons: NaN is told by `zero`.
        largest[l] = if x > largest[l] { x } else { largest[l] };
        smallest[l] = if x < smallest[l] { x } else { smallest[l] };
        zero[l] += x * 0.0;
    };
    for chunk in chunks {
        for (l, &x) in chunk.iter().enumerate() {
            step(l, x);
        }
    }
    for (l, &x) in tail.iter().enumerate() {
        step(l, x);
    }
    let fine = (0..L).all(|l| zero[l] == 0.0 && smallest[l] >= 0.0);
    let top = largest.iter().fold(0f32, |a, &b| if b > a { b } else { a });
    (fine, top)
}

/// The moments `[Σw, Σw·m, Σw·m²]` of `w`, m the index within `w`, in `f64`: in
/// [`MOMENT_LANES`] partial sums of every [`MOMENT_LANES`]-th cell (a loop that
/// vectorizes, where [`add_cells`] is one serial chain), the last few cells added to
/// their lanes one by one, then the lanes added pairwise; an order fixed by the length.
/// Every term is a product of non-negative values when `w` is, so nothing cancels.
fn run_moments_lanes(w: &[f32]) -> BlockMoments {
    const L: usize = MOMENT_LANES;
    let (mut s0, mut s1, mut s2) = ([0f64; L], [0f64; L], [0f64; L]);
    let mut m: [f64; L] = std::array::from_fn(|l| l as f64);
    let chunks = w.chunks_exact(L);
    let tail = chunks.remainder();
    for chunk in chunks {
        for l in 0..L {
            let x = f64::from(chunk[l]);
            let xm = x * m[l];
            s0[l] += x;
            s1[l] += xm;
            s2[l] += xm * m[l];
            m[l] += L as f64;
        }
    }
    for (l, &x) in tail.iter().enumerate() {
        let x = f64::from(x);
        let xm = x * m[l];
        s0[l] += x;
        s1[l] += xm;
        s2[l] += xm * m[l];
    }
    let fold = |s: [f64; L]| (s[0] + s[1]) + (s[2] + s[3]);
    [fold(s0), fold(s1), fold(s2)]
}

/// Partial sums per value in [`sum_f64`].
pub(crate) const SUM_LANES: usize = 4;

/// The sum of `v` (a multiple of [`SUM_LANES`] long) in `f64`, its largest magnitude and
/// its smallest value (both meaningful when the sum is finite): [`SUM_LANES`] partial sums
/// of every [`SUM_LANES`]-th value, then added pairwise, an order fixed by the length.
pub(crate) fn sum_f64(v: &[f32]) -> (f64, f32, f32) {
    let mut lanes = [0f64; SUM_LANES];
    let mut largest = [0f32; SUM_LANES];
    let mut smallest = [0f32; SUM_LANES];
    for chunk in v.chunks_exact(SUM_LANES) {
        for l in 0..SUM_LANES {
            let x = chunk[l];
            lanes[l] += f64::from(x);
            // Plain comparisons (not `f32::max`, which orders NaN): NaN is told by the sum.
            let a = x.abs();
            largest[l] = if a > largest[l] { a } else { largest[l] };
            smallest[l] = if x < smallest[l] { x } else { smallest[l] };
        }
    }
    let sum = (lanes[0] + lanes[1]) + (lanes[2] + lanes[3]);
    let fold = |m: [f32; SUM_LANES], f: fn(f32, f32) -> f32| f(f(m[0], m[1]), f(m[2], m[3]));
    (sum, fold(largest, f32::max), fold(smallest, f32::min))
}

/// The inside cells of a row's runs, structure of arrays, for the reductions in blocks of
/// cells: each run's cells from a multiple of [`PARTIAL_LANES`] on, padded to the next
/// with copies of its last cell of density 0 (which add nothing and raise no bound,
/// [`block_sums`]), so that the runs lie one after another. How it goes:
/// 1. [`RowCells::gather`]: per run its columns, densities, x offsets and squared
///    distances (cell units);
/// 2. [`RowCells::kernels`]: the cost kernel and its derivative over all of the row's cells
///    at once, in blocks of [`LANES`] across runs (`cost::cost_kernels`: an expression's
///    program dispatched once per 64 cells, not once per block of a run);
/// 3. [`RowCells::reduce`]: per run, per block of up to [`LANES`] of its cells, the sums
///    and checks in one pass ([`block_sums`]); a block that pass cannot vouch for takes
///    the exact path ([`exact_block`]).
///
/// A run's blocks are its first 64 inside cells, the next 64 and so on, whichever runs
/// are beside it: its sums do not depend on the rest of the row.
#[derive(Default)]
struct RowCells {
    cols: Vec<u32>,
    w: Vec<f32>,
    ox: Vec<f32>,
    d2: Vec<f32>,
    kf: Vec<f32>,
    kg: Vec<f32>,
    /// The cells in use (padding included).
    len: usize,
    /// Per run with inside cells: its first slot, its inside cells, its y offset (cell
    /// units) and its vehicle's sweep rank.
    runs: Vec<(usize, usize, f32, u32)>,
}

impl RowCells {
    /// Gathers the inside cells of row `j`'s `runs` (`(a, b, site, rank)`: columns
    /// `[a, b)` owned by the vehicle at `site`; `row` its owner grid, read for which cells
    /// are inside unless `solid`; `row_w` its densities).
    fn gather(
        &mut self,
        row: &[u32],
        row_w: &[f32],
        solid: bool,
        j: u32,
        runs: impl ExactSizeIterator<Item = (usize, usize, Site, u32)>,
    ) {
        // At most the row's cells and a padding per run.
        let room = row.len() + runs.len() * PARTIAL_LANES;
        if self.cols.len() < room {
            for v in [
                &mut self.w,
                &mut self.ox,
                &mut self.d2,
                &mut self.kf,
                &mut self.kg,
            ] {
                v.resize(room, 0.0);
            }
            self.cols.resize(room, 0);
        }
        self.runs.clear();
        let mut at = 0;
        for (a, b, p, rank) in runs {
            let n = if solid {
                for (k, c) in self.cols[at..at + (b - a)].iter_mut().enumerate() {
                    *c = (a + k) as u32;
                }
                self.w[at..at + (b - a)].copy_from_slice(&row_w[a..b]);
                b - a
            } else {
                let mut n = 0;
                for (i, &o) in row.iter().enumerate().take(b).skip(a) {
                    if o != OUTSIDE {
                        self.cols[at + n] = i as u32;
                        self.w[at + n] = row_w[i];
                        n += 1;
                    }
                }
                n
            };
            if n == 0 {
                continue;
            }
            let end = at + n;
            let padded = end.next_multiple_of(PARTIAL_LANES);
            for k in end..padded {
                self.cols[k] = self.cols[end - 1];
                self.w[k] = 0.0;
            }
            let oy = (Grid::centre_lattice(j) - p.y) as f32 / SUBCELL as f32;
            // Grid::centre_lattice(c) − p.x in i32 (lattice coordinates are below 2^30),
            // and the division by SUBCELL = 2^16 as an exact multiplication.
            const _: () = assert!(SUBCELL == 1 << 16);
            let from = (1i32 << 15) - p.x;
            let cols = &self.cols[at..padded];
            let (ox, d2) = (&mut self.ox[at..padded], &mut self.d2[at..padded]);
            for ((o, d2), &c) in ox.iter_mut().zip(d2).zip(cols) {
                let x = (((c as i32) << 16) + from) as f32 * (1.0 / 65536.0);
                *o = x;
                *d2 = x * x + oy * oy;
            }
            self.runs.push((at, n, oy, rank));
            at = padded;
        }
        self.len = at;
    }

    /// The cost kernel `(k_f, k_g)` of every gathered cell, in blocks of [`LANES`].
    fn kernels(&mut self, params: &Params, mut expression: Option<(&Program, &mut Lanes)>) {
        let (kind, ca, cb) = (params.cost_kind, params.cost_a, params.cost_b);
        let d2 = self.d2[..self.len].chunks(LANES);
        let kf = self.kf[..self.len].chunks_mut(LANES);
        let kg = self.kg[..self.len].chunks_mut(LANES);
        for ((d2, kf), kg) in d2.zip(kf).zip(kg) {
            let e = expression.as_mut().map(|(p, l)| (*p, &mut **l));
            cost_kernels(kind, ca, cb, e, d2, kf, kg);
        }
    }

    /// Adds each gathered run's sums to `sums` (see [`RowCells`]), noting in `flags` the
    /// lowest failing cells of row `j` and in `taken` the blocks that took the exact path.
    fn reduce(
        &self,
        params: &Params,
        flags: &mut CellFlags,
        blk: &mut Block,
        j: u32,
        sums: &mut BandSums,
        taken: &mut Taken,
    ) {
        let row_start = j * params.width;
        for &(at, n, oy, rank) in &self.runs {
            let mut acc = [0f64; SUM_COUNT];
            for start in (0..n).step_by(LANES) {
                let cells = LANES.min(n - start);
                let (lo, hi) = (
                    at + start,
                    at + start + cells.next_multiple_of(PARTIAL_LANES),
                );
                const _: () = assert!(LANES % PARTIAL_LANES == 0);
                let (w, ox) = (&self.w[lo..hi], &self.ox[lo..hi]);
                let (kf, kg) = (&self.kf[lo..hi], &self.kg[lo..hi]);
                let block = match block_sums(w, ox, kf, kg, oy, &blk.limits) {
                    Some(block) => block,
                    None => {
                        taken.exact_blocks += 1;
                        let cols = &self.cols[lo..lo + cells];
                        exact_block(params, flags, blk, row_start, cols, [w, ox, kf, kg], oy)
                    }
                };
                for (a, s) in acc.iter_mut().zip(block) {
                    *a += s;
                }
            }
            sums.add(rank, acc, n as u32);
            taken.cell_runs += 1;
        }
    }
}

/// The sums of one block of cells (columns `cols`, the first `cols.len()` entries of
/// `[w, ox, kf, kg]`, the y offset `oy`) that [`block_sums`] could not vouch for: the
/// twin's six values per cell (`cpu::reduce::cell_values` under L2), each summed over the
/// block in `f64` ([`sum_f64`]) and checked as the twin checks them, the largest exponent
/// of each value against its quantity's limit and flags for a bad density or a negative
/// cost; a block that fails is checked again cell by cell, to note its lowest failing
/// cells (row-major, from `row_start`) in `flags`.
fn exact_block(
    params: &Params,
    flags: &mut CellFlags,
    blk: &mut Block,
    row_start: u32,
    cols: &[u32],
    [w, ox, kf, kg]: [&[f32]; 4],
    oy: f32,
) -> [f64; SUM_COUNT] {
    let n = cols.len();
    let mut acc = [0f64; SUM_COUNT];
    // The six values per cell (the twin's `cell_values`).
    let [v0, v1, v2, v3, v4, v5] = &mut blk.values;
    let (w, ox, kf, kg) = (&w[..n], &ox[..n], &kf[..n], &kg[..n]);
    let (v0, v1, v2) = (&mut v0[..n], &mut v1[..n], &mut v2[..n]);
    let (v3, v4, v5) = (&mut v3[..n], &mut v4[..n], &mut v5[..n]);
    for k in 0..n {
        let (w, ox) = (w[k], ox[k]);
        let wg = w * kg[k];
        v0[k] = w;
        v1[k] = w * ox;
        v2[k] = w * oy;
        v3[k] = w * kf[k];
        v4[k] = wg * ox;
        v5[k] = wg * oy;
    }
    if blk.add_sums(n, &mut acc) {
        for (k, &c) in cols.iter().enumerate() {
            let values: [f32; SUM_COUNT] = std::array::from_fn(|q| blk.values[q][k]);
            let index = row_start + c;
            if density_is_bad(values[0]) {
                flags.bad = flags.bad.min(index);
            }
            if !crate::cpu::reduce::values_fit(params, &values) {
                flags.unfit = flags.unfit.min(index);
            }
        }
    }
    acc
}

/// Lanes of the partial sums in [`block_sums`].
const PARTIAL_LANES: usize = 8;

/// The six sums of one block of cells (densities `w`, x offsets `ox`, the cost kernel `kf`,
/// `kg`, all as long, a multiple of [`PARTIAL_LANES`]; the y offset `oy` shared), in
/// `f64`, when every cell's six values (`cell_values`) surely fit their `limits`, are
/// finite, the densities not negative and the costs not negative; `None` otherwise, and
/// then the caller sums the block value by value and checks its cells one by one.
///
/// Vectorizable: the products `w`, `w·ox`, `w·k_f`, `w·k_g`, `w·k_g·ox` are summed in `f32`
/// over [`PARTIAL_LANES`] partial sums, each of at most 8 cells of a 64-cell block, whose
/// halves are added in `f32` and the four results in `f64` (within 9 roundings of 2^-24 of
/// the sum of the magnitudes, in an order fixed by the length); the `y` moments are `oy`
/// times the first and fourth. The checks bound each value by the block's largest `w`,
/// `|k_g|`, `k_f` and `|ox|` (the columns ascend, so `|ox|` is largest at an end) with room
/// for the `f32` roundings; sums that are not finite (a value that is not, or `f32` partial
/// sums past their range) and negative smallest `w` or `k_f` send the block to the exact
/// path, which then decides.
#[inline(always)]
fn block_sums(
    w: &[f32],
    ox: &[f32],
    kf: &[f32],
    kg: &[f32],
    oy: f32,
    limits: &[f64; SUM_COUNT],
) -> Option<[f64; SUM_COUNT]> {
    const L: usize = PARTIAL_LANES;
    let n = w.len();
    debug_assert!(n % L == 0 && n > 0);
    let (ox, kf, kg) = (&ox[..n], &kf[..n], &kg[..n]);
    let mut s = [[0f32; L]; 5];
    let (mut w_max, mut w_min, mut kf_max, mut kf_min, mut kg_max) =
        ([0f32; L], [0f32; L], [0f32; L], [0f32; L], [0f32; L]);
    for (((w, ox), kf), kg) in w
        .chunks_exact(L)
        .zip(ox.chunks_exact(L))
        .zip(kf.chunks_exact(L))
        .zip(kg.chunks_exact(L))
    {
        for l in 0..L {
            let (w, ox, kf, kg) = (w[l], ox[l], kf[l], kg[l]);
            let wg = w * kg;
            s[0][l] += w;
            s[1][l] += w * ox;
            s[2][l] += w * kf;
            s[3][l] += wg;
            s[4][l] += wg * ox;
            // Plain comparisons: NaN is told by the sums.
            let g = kg.abs();
            w_max[l] = if w > w_max[l] { w } else { w_max[l] };
            w_min[l] = if w < w_min[l] { w } else { w_min[l] };
            kf_max[l] = if kf > kf_max[l] { kf } else { kf_max[l] };
            kf_min[l] = if kf < kf_min[l] { kf } else { kf_min[l] };
            kg_max[l] = if g > kg_max[l] { g } else { kg_max[l] };
        }
    }
    #[inline(always)]
    fn total(v: &[f32; L]) -> f64 {
        let h: [f32; 4] = std::array::from_fn(|l| v[l] + v[l + 4]);
        (f64::from(h[0]) + f64::from(h[1])) + (f64::from(h[2]) + f64::from(h[3]))
    }
    #[inline(always)]
    fn fold(v: &[f32; L], pick: impl Fn(f32, f32) -> f32) -> f32 {
        let h: [f32; 4] = std::array::from_fn(|l| pick(v[l], v[l + 4]));
        pick(pick(h[0], h[1]), pick(h[2], h[3]))
    }
    let larger = |a: f32, b: f32| if a > b { a } else { b };
    let smaller = |a: f32, b: f32| if a < b { a } else { b };
    let (sw, swg) = (total(&s[0]), total(&s[3]));
    let sums = [
        sw,
        total(&s[1]),
        f64::from(oy) * sw,
        total(&s[2]),
        total(&s[4]),
        f64::from(oy) * swg,
    ];
    let finite = sums.iter().fold(0.0, |a, &v| a + v * 0.0) == 0.0;
    if !finite || fold(&w_min, smaller) < 0.0 || fold(&kf_min, smaller) < 0.0 {
        return None;
    }
    let x = f64::from(ox[0].abs().max(ox[n - 1].abs()));
    let y = f64::from(oy.abs());
    // Two f32 roundings at most per value: (1 + 2^-24)^2 < 1 + 1e-6.
    let w = f64::from(fold(&w_max, larger)) * (1.0 + 1e-6);
    let g = w * f64::from(fold(&kg_max, larger));
    let bounds = [
        w,
        w * x,
        w * y,
        w * f64::from(fold(&kf_max, larger)),
        g * x,
        g * y,
    ];
    let fit = bounds
        .iter()
        .zip(limits)
        .fold(true, |all, (b, l)| all & (b < l));
    fit.then_some(sums)
}

/// Columns per block of precomputed density moments.
pub const BLOCK: usize = 16;

/// `[Σw, Σw·m, Σw·m²]` over some cells, m the column counted from the first.
type BlockMoments = [f64; 3];

/// `acc` plus the moments of `w`, its first cell at column `m0` of the run.
fn add_cells(mut acc: BlockMoments, w: &[f32], m0: f64) -> BlockMoments {
    let mut m = m0;
    for &w in w {
        let w = f64::from(w);
        acc[0] += w;
        acc[1] += w * m;
        acc[2] += w * m * m;
        m += 1.0;
    }
    acc
}

/// The moments `[Σw, Σw·m, Σw·m²]` of the run of columns `[a, b)` of a row (`row_w` its
/// densities, 0 outside the domain; `row_blocks` their [`BLOCK`] moments), m the column
/// within the run, in `f64`: the cells before the first whole block and after the last
/// one by one, each whole block from its moments shifted by its offset `o` in the run
/// (`Σw(m+o) = b1 + o·b0`, `Σw(m+o)² = b2 + 2o·b1 + o²·b0`). Every term is non-negative,
/// so nothing cancels; the order of the additions depends on `a` and `b` alone.
fn run_moments(row_w: &[f32], row_blocks: &[BlockMoments], a: usize, b: usize) -> BlockMoments {
    let (first, last) = (a.div_ceil(BLOCK), b / BLOCK);
    if first >= last {
        return add_cells([0.0; 3], &row_w[a..b], 0.0);
    }
    let mut acc = add_cells([0.0; 3], &row_w[a..first * BLOCK], 0.0);
    for (k, [b0, b1, b2]) in row_blocks[first..last].iter().enumerate() {
        let o = ((first + k) * BLOCK - a) as f64;
        acc[0] += b0;
        acc[1] += b1 + o * b0;
        acc[2] += b2 + 2.0 * o * b1 + o * o * b0;
    }
    add_cells(acc, &row_w[last * BLOCK..b], (last * BLOCK - a) as f64)
}

/// Whether `b` beats `a` (`a.px < b.px`) at column `i`: strictly nearer to its centre, or
/// as near with the lower index.
fn beats_at(a: &Line, b: &Line, i: i64) -> bool {
    // L_b − L_a at X = S·i + S/2; |k| < 2^61 and 2(px_b − px_a)·X < 2^61 (lattice
    // coordinates below 2^30), so it fits in i64.
    let x = i * SUBCELL + SUBCELL / 2;
    let diff = (b.k - a.k) - 2 * (b.px - a.px) * x;
    diff < 0 || (diff == 0 && b.v < a.v)
}

/// The first column `i` (cell centre `X_i = i·S + S/2`) at which `b` beats `a`, for
/// `a.px < b.px`: exact, but clamped to `[i0, i1 + 1]` (every value at or below `i0` acts
/// alike, and so does every value past `i1`).
fn takes_over(a: &Line, b: &Line, i0: i64, i1: i64) -> i64 {
    // L_b − L_a = N − Dn·X with N = k_b − k_a, Dn = 2(px_b − px_a) > 0: b beats a at
    // column i when Dn·(S·i + S/2) > N, i.e. i > r = (N − Dn·S/2) / (Dn·S) (or i = r with
    // b's lower index). r in f64 is within 1e-11 of the true value where it matters
    // (|r| < 2^15; three roundings of 2^-53), so unless it lies within 1e-9 of an integer
    // the answer is floor(r) + 1; otherwise exact steps settle it.
    let dn = 2 * (b.px - a.px);
    let r = ((b.k - a.k) - dn * (SUBCELL / 2)) as f64 / (dn * SUBCELL) as f64;
    if r < (i0 - 1) as f64 {
        return i0;
    }
    if r > (i1 + 1) as f64 {
        return i1 + 1;
    }
    // floor(r), by truncating a positive number.
    let floor = (r + 4.0) as i64 - 4;
    let fraction = r - floor as f64;
    let mut t = floor + 1;
    if !(1e-9..=1.0 - 1e-9).contains(&fraction) {
        while t > i0 && beats_at(a, b, t - 1) {
            t -= 1;
        }
        while t <= i1 && !beats_at(a, b, t) {
            t += 1;
        }
    }
    t.clamp(i0, i1 + 1)
}

/// The owners of columns `[i0, i1)` of the row at lattice height `y`, as runs
/// `(start, end, line)`, from candidates `ranks` (ascending, into `sites`) that hold every
/// owner.
fn row_envelope(
    ranks: &[u32],
    sites: &[Site],
    y: i32,
    i0: i64,
    i1: i64,
    hull: &mut Vec<(Line, i64)>,
    runs: &mut Vec<(i64, i64, Line)>,
) {
    hull.clear();
    best_per_px(ranks, sites, y, |line| {
        // Pop lines that own no column: the top owns from its start until the new line
        // beats it, which is nothing if the new line beats it at its start.
        let mut from = i0;
        while let Some(&(top, top_from)) = hull.last() {
            if beats_at(&top, &line, top_from) {
                hull.pop();
                continue;
            }
            from = takes_over(&top, &line, i0, i1);
            break;
        }
        if from < i1 {
            hull.push((line, from));
        }
    });
    runs.clear();
    for (n, &(line, start)) in hull.iter().enumerate() {
        let end = hull.get(n + 1).map_or(i1, |&(_, s)| s);
        if start < end {
            runs.push((start, end, line));
        }
    }
}

/// One vehicle's sums over some runs, in the order of `shader_data::sum`, in cell units,
/// and its cells.
type Partial = ([f64; SUM_COUNT], u32);

/// One band's partial sums, keyed by sweep rank, in the order first touched.
type BandPartials = Vec<(u32, Partial)>;

/// Per-vehicle partial sums for one band: a slot per vehicle touched, in the order first
/// touched, found through a map from sweep rank to slot (both reused from band to band by
/// one thread; the slots of a band sit together in memory, the map is 4 bytes a vehicle).
struct BandSums {
    slot: Vec<u32>,
    sums: Vec<(u32, Partial)>,
}

impl BandSums {
    const NONE: u32 = u32::MAX;

    fn new(vehicles: usize) -> BandSums {
        BandSums {
            slot: vec![Self::NONE; vehicles],
            sums: Vec::new(),
        }
    }

    fn add(&mut self, rank: u32, add: [f64; SUM_COUNT], cells: u32) {
        let slot = &mut self.slot[rank as usize];
        if *slot == Self::NONE {
            *slot = self.sums.len() as u32;
            self.sums.push((rank, ([0.0; SUM_COUNT], 0)));
        }
        let (s, n) = &mut self.sums[*slot as usize].1;
        for (x, y) in s.iter_mut().zip(add) {
            *x += y;
        }
        *n += cells;
    }

    /// The band's sums, keyed by sweep rank, in the order first touched; then empty again.
    fn take(&mut self) -> Vec<(u32, Partial)> {
        for &(rank, _) in &self.sums {
            self.slot[rank as usize] = Self::NONE;
        }
        std::mem::take(&mut self.sums)
    }
}

/// Reduces the sums of every vehicle at time `params.time` (see the module docs), and
/// writes every inside cell's owner into `owners` when `write_owners`. Unwritten, `owners`
/// keeps what it held (the domain's mask, or older owners): iterations without a frame skip
/// the grid's writes, 4 bytes a cell. An `Err` names the cell or vehicle that could not be
/// summed ([`Unsummable`]); a vehicle's total out of the 128-bit range of its scales
/// (`Params::fraction_bits`) is ruled out by the density's bound unless its sampled bound
/// was far too low.
pub fn assign_reduce(
    params: &Params,
    problem: &Problem,
    owners: &mut [u32],
    positions: &[LatticePoint],
    fast: &mut FastPath,
    write_owners: bool,
) -> Result<Vec<FixedCellSums>, Unsummable> {
    let width = params.width;
    let start = std::time::Instant::now();
    fast.candidates.build(positions, width, params.height);
    fast.sweep_ms = start.elapsed().as_secs_f64() * 1e3;
    if !problem.density.is_static() {
        gaussian_columns(params, &problem.density, &mut fast.columns);
    }
    let fast = &*fast;
    let band_rows = (BAND * width) as usize;
    let bands: Vec<&mut [u32]> = owners.chunks_mut(band_rows).collect();
    // Consecutive bands go to one task, a few tasks per thread; each task borrows a
    // per-vehicle accumulator from the pool (which tasks a thread runs does not matter:
    // every band returns its own sums).
    let per_task = bands
        .len()
        .div_ceil(4 * rayon::current_num_threads())
        .max(1);
    let mut tasks: Vec<(u32, Vec<&mut [u32]>)> = Vec::new();
    for (t, band) in bands.into_iter().enumerate() {
        if t % per_task == 0 {
            tasks.push(((t as u32) * BAND, Vec::new()));
        }
        tasks.last_mut().expect("a task").1.push(band);
    }
    let pool = &fast.pool;
    let done: Vec<(Vec<BandPartials>, CellFlags, Taken)> = tasks
        .into_par_iter()
        .map(|(j0, bands)| {
            let taken = pool.lock().ok().and_then(|mut p| p.pop());
            let mut sums = taken.unwrap_or_else(|| BandSums::new(positions.len()));
            let (mut merged, mut hull, mut runs) = (Vec::new(), Vec::new(), Vec::new());
            let mut scratch = Scratch::new(params, problem);
            let mut out = Vec::with_capacity(bands.len());
            let mut flags = CellFlags::NONE;
            let mut j = j0;
            for rows in bands {
                for row in rows.chunks_mut(width as usize) {
                    fast.row(
                        params,
                        problem,
                        &mut flags,
                        j,
                        row,
                        write_owners,
                        &mut sums,
                        &mut merged,
                        &mut hull,
                        &mut runs,
                        &mut scratch,
                    );
                    j += 1;
                }
                out.push(sums.take());
            }
            if let Ok(mut p) = pool.lock() {
                p.push(sums);
            }
            (out, flags, scratch.taken)
        })
        .collect();
    let flags = done
        .iter()
        .fold(CellFlags::NONE, |all, (_, flags, _)| all.min(*flags));
    if let Ok(mut taken) = fast.taken.lock() {
        *taken = done
            .iter()
            .fold(Taken::default(), |all, (_, _, t)| all.add(*t));
    }
    if flags.bad != u32::MAX {
        return Err(Unsummable::BadDensity(flags.bad));
    }
    if flags.unfit != u32::MAX {
        return Err(Unsummable::Unfit(flags.unfit));
    }
    let bands = done.into_iter().flat_map(|(bands, _, _)| bands);
    // Bands in order, so the f64 additions happen in the same order on every run.
    let mut total: Vec<Partial> = vec![([0.0; SUM_COUNT], 0); positions.len()];
    for (rank, (s, n)) in bands.flatten() {
        let t = &mut total[fast.candidates.sites()[rank as usize].v as usize];
        for (x, y) in t.0.iter_mut().zip(s) {
            *x += y;
        }
        t.1 += n;
    }
    fixed_sums(params, total)
}

/// Each vehicle's `f64` sums (cell units) and cells, converted once to the fixed-point
/// format with the scales of `params`; `Err` names the lowest vehicle whose total passes
/// the 128-bit range of its scale.
pub(crate) fn fixed_sums(
    params: &Params,
    total: Vec<([f64; SUM_COUNT], u32)>,
) -> Result<Vec<FixedCellSums>, Unsummable> {
    total
        .into_par_iter()
        .map(|(sums, cells)| {
            let mut fixed = [0u128; SUM_COUNT];
            for (k, (f, v)) in fixed.iter_mut().zip(sums).enumerate() {
                let bits = params.fraction_bits[QUANTITY_OF_SUM[k]];
                // |v| · 2^bits < 2^127, or the sum would not be exact (NaN neither).
                let in_range = v.abs() < 2f64.powi(127 - bits);
                if !in_range {
                    return None;
                }
                *f = to_fixed_f64(v, bits);
            }
            Some(FixedCellSums { sums: fixed, cells })
        })
        .collect::<Vec<_>>()
        .into_iter()
        .enumerate()
        .map(|(v, sums)| sums.ok_or(Unsummable::OutOfRange(v as u32)))
        .collect()
}

/// Block moments for another reduction (`cpu::runs`): the moments `[Σw, Σw·m, Σw·m²]` of
/// each block of [`BLOCK`] columns of one row of densities `row_w` (m the column within
/// the block), as the fast path makes them once per simulation.
pub(crate) fn row_block_moments(row_w: &[f32]) -> impl Iterator<Item = [f64; 3]> + '_ {
    row_w
        .chunks(BLOCK)
        .map(|block| add_cells([0.0; 3], block, 0.0))
}

/// For another reduction (`cpu::runs`): the moments `[Σw, Σw·m, Σw·m²]` of the columns
/// `[a, b)` of a row (m the column within `[a, b)`), from its densities `row_w` and their
/// block moments `row_blocks` ([`row_block_moments`]), as the fast path sums a run
/// ([`run_moments`]).
pub(crate) fn column_moments(
    row_w: &[f32],
    row_blocks: &[[f64; 3]],
    a: usize,
    b: usize,
) -> [f64; 3] {
    run_moments(row_w, row_blocks, a, b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cpu::assign::nearest;
    use crate::metric::L2;
    use crate::rng::SplitMix64;

    #[test]
    fn run_moments_equal_the_sums_cell_by_cell() {
        let mut rng = SplitMix64::new(11);
        let width = 5 * BLOCK + 3;
        for case in 0..400 {
            // Densities over many magnitudes, zeros (outside cells) included.
            let row_w: Vec<f32> = (0..width)
                .map(|_| match rng.next_u64() % 4 {
                    0 => 0.0,
                    1 => (rng.next_u64() % 1000) as f32 * 1e-6,
                    _ => (rng.next_u64() % 1000) as f32 / 7.0,
                })
                .collect();
            let blocks: Vec<BlockMoments> = row_w
                .chunks(BLOCK)
                .map(|w| add_cells([0.0; 3], w, 0.0))
                .collect();
            let a = (rng.next_u64() % width as u64) as usize;
            let b = a + (rng.next_u64() % (width - a + 1) as u64) as usize;
            let mut expected = [0f64; 3];
            for (m, &w) in row_w[a..b].iter().enumerate() {
                let (w, m) = (f64::from(w), m as f64);
                expected[0] += w;
                expected[1] += w * m;
                expected[2] += w * m * m;
            }
            let got = run_moments(&row_w, &blocks, a, b);
            for (g, e) in got.iter().zip(expected) {
                // Sums of non-negative terms in another order: within a few hundred
                // roundings of 2^-53 of each other.
                assert!(
                    (g - e).abs() <= 1e-13 * e,
                    "case {case}, columns {a}..{b}: {got:?} vs {expected:?}"
                );
            }
        }
    }

    #[test]
    fn lane_moments_equal_the_sums_cell_by_cell() {
        let mut rng = SplitMix64::new(13);
        for case in 0..400 {
            let n = (rng.next_u64() % 70) as usize;
            let w: Vec<f32> = (0..n)
                .map(|_| match rng.next_u64() % 4 {
                    0 => 0.0,
                    1 => (rng.next_u64() % 1000) as f32 * 1e-6,
                    _ => (rng.next_u64() % 1000) as f32 / 7.0,
                })
                .collect();
            let expected = add_cells([0.0; 3], &w, 0.0);
            let got = run_moments_lanes(&w);
            for (g, e) in got.iter().zip(expected) {
                assert!(
                    (g - e).abs() <= 1e-13 * e,
                    "case {case}, {n} cells: {got:?} vs {expected:?}"
                );
            }
            // The comparator sees one cell's weight moved by one column.
            if let Some(k) = (0..n.saturating_sub(1)).find(|&k| w[k] > 1.0) {
                let mut moved = w.clone();
                moved.swap(k, k + 1);
                if moved != w {
                    let m = run_moments_lanes(&moved);
                    assert!((m[1] - expected[1]).abs() > 1e-13 * expected[1]);
                }
            }
        }
    }

    #[test]
    fn row_range_finds_the_largest_and_any_bad_value() {
        for n in [0, 1, 7, 8, 9, 64, 150] {
            let w: Vec<f32> = (0..n).map(|k| (k % 13) as f32 * 0.25).collect();
            let largest = w.iter().fold(0f32, |a, &b| a.max(b));
            assert_eq!(row_range(&w), (true, largest), "{n} cells");
            let mut zeros = w.clone();
            zeros.iter_mut().for_each(|x| *x = -0.0);
            assert_eq!(row_range(&zeros), (true, 0.0), "−0 is fine");
            for bad in [-1e-30, f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
                // At every position, in the lanes and in the tail.
                for k in 0..n {
                    let mut v = w.clone();
                    v[k] = bad;
                    assert!(!row_range(&v).0, "{bad} at {k} of {n}");
                }
            }
        }
    }

    #[test]
    fn a_runs_blocks_of_cells_do_not_depend_on_the_runs_beside_it() {
        let width = 300usize;
        let params = Params {
            width: width as u32,
            cost_kind: crate::cost::kind::DISTANCE,
            cost_b: 1.0,
            limit_bits: [60; 4],
            ..Params::default()
        };
        let row = vec![0u32; width];
        let row_w: Vec<f32> = (0..width).map(|i| 0.5 + (i % 7) as f32 * 0.1).collect();
        let site = |x: f32, v: u32| Site {
            x: (x * SUBCELL as f32) as i32,
            y: 3 * SUBCELL as i32 + 77,
            v,
        };
        let runs = [
            (0, 37, site(12.3, 0), 0),
            (37, 170, site(90.0, 1), 1),
            (170, 300, site(240.7, 2), 2),
        ];
        let mut block = Block::new(&params);
        let reduce = |runs: &[(usize, usize, Site, u32)], block: &mut Block| {
            let mut row_cells = RowCells::default();
            let mut sums = BandSums::new(3);
            let (mut flags, mut taken) = (CellFlags::NONE, Taken::default());
            row_cells.gather(&row, &row_w, true, 5, runs.iter().copied());
            row_cells.kernels(&params, None);
            row_cells.reduce(&params, &mut flags, block, 5, &mut sums, &mut taken);
            assert_eq!(taken.cell_runs, runs.len() as u64);
            assert_eq!(taken.exact_blocks, 0);
            sums.take()
        };
        let all = reduce(&runs, &mut block);
        for (k, run) in runs.iter().enumerate() {
            let alone = reduce(&[*run], &mut block);
            assert_eq!(alone.len(), 1);
            assert_eq!(alone[0], all[k], "run {k}");
            // Against the twin's values cell by cell, in f64: close, not equal.
            let (a, b, p, _) = *run;
            let oy = (Grid::centre_lattice(5) - p.y) as f64 / SUBCELL as f64;
            let mut expected = [0f64; SUM_COUNT];
            for (i, &w) in row_w.iter().enumerate().take(b).skip(a) {
                let ox = (Grid::centre_lattice(i as u32) - p.x) as f64 / SUBCELL as f64;
                let (w, d) = (f64::from(w), ox.hypot(oy));
                for (e, v) in
                    expected
                        .iter_mut()
                        .zip([w, w * ox, w * oy, w * d, w * ox / d, w * oy / d])
                {
                    *e += v;
                }
            }
            let (got, cells) = all[k].1;
            assert_eq!(cells, (b - a) as u32);
            for (q, (g, e)) in got.iter().zip(expected).enumerate() {
                assert!(
                    (g - e).abs() <= 1e-5 * e.abs().max(1.0),
                    "run {k}, sum {q}: {g} vs {e}"
                );
            }
        }
    }

    #[test]
    fn row_envelope_equals_scanning_every_candidate() {
        let mut rng = SplitMix64::new(3);
        let (mut hull, mut runs) = (Vec::new(), Vec::new());
        for case in 0..2000 {
            let n = 1 + (rng.next_u64() % 12) as usize;
            let spread = [1i64 << 16, 1 << 20, 1 << 24][case % 3];
            let mut positions: Vec<LatticePoint> = (0..n)
                .map(|_| {
                    let mut c = || (rng.next_u64() % spread as u64) as i32;
                    let mut p = [c(), c()];
                    // Snap some to cell centres and edges, and repeat some.
                    match rng.next_u64() % 4 {
                        0 => p = [p[0] & !0xffff | 0x8000, p[1] & !0xffff],
                        1 => p = [p[0] & !0xffff, p[1]],
                        _ => {}
                    }
                    p
                })
                .collect();
            if n > 2 && case % 5 == 0 {
                positions[1] = positions[0];
            }
            let all: Vec<u32> = (0..n as u32).collect();
            let mut sites: Vec<Site> = (0..n)
                .map(|v| Site {
                    x: positions[v][0],
                    y: positions[v][1],
                    v: v as u32,
                })
                .collect();
            sites.sort_unstable_by_key(|s| (s.x, s.v));
            // Ranks in order: every site, by px then index.
            let j = (rng.next_u64() % (spread as u64 >> 16).max(1)) as u32;
            let (i0, i1) = (0i64, (spread >> 16).max(8));
            let y = Grid::centre_lattice(j);
            row_envelope(&all, &sites, y, i0, i1, &mut hull, &mut runs);
            let mut i = i0;
            for &(a, b, line) in &runs {
                let v = line.v;
                assert_eq!(a, i, "case {case}: runs must tile the row");
                for c in a..b {
                    let expected =
                        nearest::<L2>(&all, &positions, [Grid::centre_lattice(c as u32), y]);
                    assert_eq!(v, expected, "case {case}: column {c}");
                }
                i = b;
            }
            assert_eq!(i, i1, "case {case}: runs end at the row's end");
        }
    }
}
