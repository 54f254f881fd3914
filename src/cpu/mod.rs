//! The CPU backend: pure-Rust twins of the WGSL stages, parallel with rayon, and a fast
//! path for the common case.
//!
//! Each twin mirrors the shader of the same name in `shaders/` and reads side by side with
//! it: `rasterize.rs` ↔ `rasterize.wgsl`, `assign.rs` ↔ `assign.wgsl`, `reduce.rs` ↔
//! `reduce.wgsl`. `sweep.rs` and `spans.rs` are the fast path for every problem under the
//! L2 metric: each row's candidates from two carried envelopes, the same exact owners by
//! row envelopes over them, and sums per run of cells (from the density's moments for the
//! squared cost over a static density, in blocks of cells otherwise). Under L1 and L∞,
//! `norm_rows.rs` finds the same owners as the twin by walking each row from owner to
//! owner, and `runs.rs` sums them per run of cells in `f64`. Nothing here needs a device.

pub mod assign;
pub mod norm_rows;
pub mod rasterize;
pub mod reduce;
pub mod runs;
pub mod spans;
pub mod sweep;

use std::time::Instant;

use crate::backend::interface::Backend;
use crate::buckets::Buckets;
use crate::grid::LatticePoint;
use crate::problem::FixedCellSums;
use crate::problem::Problem;
use crate::shader_data::OUTSIDE;
use crate::Result;

/// Bytes of grid state per cell, the larger of the backends, rounded up: the owner grid
/// (`u32`) and, on the CPU fast path, φ per cell (`f32`) and its moments per 16 cells
/// (1.5 bytes a cell); the GPU keeps only the owner grid. `[grid] max_memory_mb` is
/// checked against it.
pub const BYTES_PER_CELL: u64 = 10;

/// How the CPU backend evaluates an iteration.
pub enum Strategy {
    /// The twins of the shaders, cell by cell.
    Twin,
    /// Row envelopes and per-run sums (`spans.rs`, `sweep.rs`): the L2 metric, any
    /// density and cost.
    FastPath(Box<spans::FastPath>),
    /// Row walks over bucket-searched candidates (`norm_rows.rs`) and per-run `f64` sums
    /// (`runs.rs`): the L1 and L∞ norms.
    Runs(Box<runs::Runs>),
}

/// The CPU backend: owns the owner grid (and, on the fast path, the density per cell).
pub struct CpuBackend {
    problem: Problem,
    owners: Vec<u32>,
    cells_inside: u64,
    strategy: Strategy,
    /// The bucket grid of the twins and the row walks, rebuilt in place each iteration.
    buckets: Buckets,
    /// The positions of the last evaluation, and whether `owners` still lacks their owners
    /// (the fast path writes them only when asked for).
    last_positions: Vec<LatticePoint>,
    last_time: f64,
    owners_stale: bool,
    time: f64,
    stage_times: Vec<(&'static str, f64)>,
}

impl CpuBackend {
    /// The fastest exact strategy for `problem` with `vehicles` vehicles. Rasterizes the
    /// domain once; buffers live for the whole run.
    pub fn new(problem: &Problem, vehicles: usize) -> Self {
        let mut backend = Self::twin(problem);
        if spans::applies(problem) {
            let params = problem.params(vehicles as u32);
            let fast = spans::FastPath::new(&params, problem, &backend.owners);
            backend.strategy = Strategy::FastPath(Box::new(fast));
        } else {
            let params = problem.params(vehicles as u32);
            let runs = runs::Runs::new(&params, problem, &backend.owners);
            backend.strategy = Strategy::Runs(Box::new(runs));
        }
        backend
    }

    /// The backend that runs the shaders' twins, cell by cell.
    pub fn twin(problem: &Problem) -> Self {
        let owners =
            rasterize::rasterize(&problem.params(0), &problem.edges, &problem.polygon_starts);
        let cells_inside = owners.iter().filter(|&&o| o != OUTSIDE).count() as u64;
        CpuBackend {
            problem: problem.clone(),
            owners,
            cells_inside,
            strategy: Strategy::Twin,
            buckets: Buckets::default(),
            last_positions: Vec::new(),
            last_time: 0.0,
            owners_stale: false,
            time: 0.0,
            stage_times: Vec::new(),
        }
    }

    /// Which strategy runs.
    pub fn strategy(&self) -> &Strategy {
        &self.strategy
    }

    /// The error for a cell or vehicle the fast path could not sum, at `time`: the twins'
    /// errors for the same cells.
    fn unsummable(
        &self,
        why: spans::Unsummable,
        positions: &[LatticePoint],
        time: f64,
    ) -> crate::Error {
        match why {
            spans::Unsummable::BadDensity(k) => {
                crate::Error::Density(self.problem.bad_cell(k, time).to_string())
            }
            spans::Unsummable::Unfit(k) => reduce::unfit_cell(&self.problem, k, positions, time),
            spans::Unsummable::OutOfRange(v) => self.problem.sums_out_of_range(v),
        }
    }
}

impl Backend for CpuBackend {
    fn name(&self) -> String {
        let how = match self.strategy {
            Strategy::Twin => "twin",
            Strategy::FastPath(_) => "spans",
            Strategy::Runs(_) => "runs",
        };
        // No thread count: results, and so summaries, do not depend on it.
        format!("cpu ({how})")
    }

    fn cells_inside(&self) -> u64 {
        self.cells_inside
    }

    fn set_time(&mut self, time: f64) {
        self.time = time;
    }

    fn evaluate(&mut self, positions: &[LatticePoint]) -> Result<Vec<FixedCellSums>> {
        let start = Instant::now();
        let mut params = self.problem.params(positions.len() as u32);
        params.time = self.time as f32;
        let ms = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1e3;
        match &mut self.strategy {
            Strategy::Twin => {
                self.buckets.build_into(positions);
                let built = Instant::now();
                assign::assign(&params, &mut self.owners, positions, &self.buckets);
                let assigned = Instant::now();
                let reduced = reduce::reduce(&params, &self.problem, &self.owners, positions);
                self.stage_times = vec![
                    ("buckets", ms(start, built)),
                    ("assign", ms(built, assigned)),
                    ("reduce", ms(assigned, Instant::now())),
                ];
                let why = match (reduced.first_bad_cell, reduced.first_unfit_cell) {
                    (Some(k), _) => spans::Unsummable::BadDensity(k),
                    (None, Some(k)) => spans::Unsummable::Unfit(k),
                    (None, None) => return Ok(reduced.sums),
                };
                Err(self.unsummable(why, positions, self.time))
            }
            Strategy::Runs(runs) => {
                self.buckets.build_into(positions);
                let built = Instant::now();
                runs.assign(&params, &mut self.owners, positions, &self.buckets);
                let assigned = Instant::now();
                let reduced = runs.reduce(&params, &self.problem, &self.owners, positions);
                self.stage_times = vec![
                    ("buckets", ms(start, built)),
                    ("assign", ms(built, assigned)),
                    ("reduce", ms(assigned, Instant::now())),
                ];
                reduced.map_err(|why| self.unsummable(why, positions, self.time))
            }
            Strategy::FastPath(fast) => {
                let done = spans::assign_reduce(
                    &params,
                    &self.problem,
                    &mut self.owners,
                    positions,
                    fast,
                    false,
                );
                let sweep = fast.sweep_ms();
                let sums = done.map_err(|why| self.unsummable(why, positions, self.time))?;
                self.stage_times = vec![
                    ("sweep", sweep),
                    ("assign+reduce", ms(start, Instant::now()) - sweep),
                ];
                self.last_positions.clear();
                self.last_positions.extend_from_slice(positions);
                self.last_time = self.time;
                self.owners_stale = true;
                Ok(sums)
            }
        }
    }

    fn owners(&mut self) -> Result<Vec<u32>> {
        if let (Strategy::FastPath(fast), true) = (&mut self.strategy, self.owners_stale) {
            // The last iteration again, now writing the owners (its sums are the same).
            let positions = &self.last_positions;
            let mut params = self.problem.params(positions.len() as u32);
            params.time = self.last_time as f32;
            let done = spans::assign_reduce(
                &params,
                &self.problem,
                &mut self.owners,
                positions,
                fast,
                true,
            );
            if let Err(why) = done {
                let positions = self.last_positions.clone();
                return Err(self.unsummable(why, &positions, self.last_time));
            }
            self.owners_stale = false;
        }
        Ok(self.owners.clone())
    }

    fn stage_times(&self) -> Vec<(&'static str, f64)> {
        self.stage_times.clone()
    }

    fn state_bytes(&self, _cells: usize, _vehicles: usize) -> (u64, u64) {
        let owners = (self.owners.capacity() * 4) as u64;
        let buckets =
            ((self.buckets.starts.capacity() + self.buckets.vehicles.capacity()) * 4) as u64;
        match &self.strategy {
            // The twins keep their bucket grid and make their sums each iteration.
            Strategy::Twin => (owners, buckets),
            Strategy::Runs(runs) => (owners + runs.state_bytes(), buckets),
            Strategy::FastPath(fast) => {
                let (grid, vehicles) = fast.state_bytes();
                let positions = (self.last_positions.capacity() * size_of::<LatticePoint>()) as u64;
                (owners + grid, vehicles + positions)
            }
        }
    }
}
