//! The CPU backend: pure-Rust twins of the WGSL stages, parallel with rayon, and a fast
//! path for the common case.
//!
//! Each twin mirrors the shader of the same name in `shaders/` and reads side by side with
//! it: `rasterize.rs` ↔ `rasterize.wgsl`, `assign.rs` ↔ `assign.wgsl`, `reduce.rs` ↔
//! `reduce.wgsl`. `spans.rs` is the fast path for the squared cost over a static density:
//! the same exact owners by row envelopes, and sums per run of cells from prefix sums.
//! Nothing here needs a device.

pub mod assign;
pub mod rasterize;
pub mod reduce;
pub mod spans;

use std::time::Instant;

use crate::backend::{Backend, FixedSums};
use crate::buckets::Buckets;
use crate::cost::Cost;
use crate::grid::LatticePoint;
use crate::problem::Problem;
use crate::shader_data::OUTSIDE;
use crate::Result;

/// How the CPU backend evaluates an iteration.
pub enum Strategy {
    /// The twins of the shaders, cell by cell.
    Twin,
    /// Row envelopes and prefix sums (`spans.rs`); squared cost, static density.
    Spans(spans::Prefix),
}

/// The CPU backend: owns the owner grid (and, on the fast path, the prefix sums).
pub struct CpuBackend {
    problem: Problem,
    owners: Vec<u32>,
    cells_inside: u64,
    strategy: Strategy,
    stage_times: Vec<(&'static str, f64)>,
}

impl CpuBackend {
    /// The fastest exact strategy for `problem` with `vehicles` vehicles. Rasterizes the
    /// domain once; buffers live for the whole run.
    pub fn new(problem: &Problem, vehicles: usize) -> Self {
        let mut backend = Self::twin(problem);
        if problem.cost == Cost::Squared {
            let tile = spans::tile_side(backend.cells_inside, vehicles);
            let params = problem.params(vehicles as u32);
            let prefix = spans::Prefix::new(&params, &problem.density_terms, &backend.owners, tile);
            backend.strategy = Strategy::Spans(prefix);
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
            stage_times: Vec::new(),
        }
    }

    /// Which strategy runs.
    pub fn strategy(&self) -> &Strategy {
        &self.strategy
    }
}

impl Backend for CpuBackend {
    fn name(&self) -> String {
        let how = match self.strategy {
            Strategy::Twin => "twin",
            Strategy::Spans(_) => "spans",
        };
        // No thread count: results, and so summaries, do not depend on it.
        format!("cpu ({how})")
    }

    fn cells_inside(&self) -> u64 {
        self.cells_inside
    }

    fn evaluate(&mut self, positions: &[LatticePoint]) -> Result<Vec<FixedSums>> {
        let start = Instant::now();
        let buckets = Buckets::build(positions);
        let mut params = self.problem.params(positions.len() as u32);
        buckets.apply(&mut params);
        let built = Instant::now();
        let ms = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1e3;
        let sums = match &self.strategy {
            Strategy::Twin => {
                assign::assign(&params, &mut self.owners, positions, &buckets);
                let assigned = Instant::now();
                let sums = reduce::reduce(
                    &params,
                    &self.problem.density_terms,
                    &self.owners,
                    positions,
                );
                self.stage_times = vec![
                    ("buckets", ms(start, built)),
                    ("assign", ms(built, assigned)),
                    ("reduce", ms(assigned, Instant::now())),
                ];
                sums
            }
            Strategy::Spans(prefix) => {
                let sums = spans::assign_reduce_squared(
                    &params,
                    &mut self.owners,
                    positions,
                    &buckets,
                    prefix,
                );
                self.stage_times = vec![
                    ("buckets", ms(start, built)),
                    ("assign+reduce", ms(built, Instant::now())),
                ];
                sums
            }
        };
        Ok(sums)
    }

    fn owners(&mut self) -> Result<Vec<u32>> {
        Ok(self.owners.clone())
    }

    fn stage_times(&self) -> Vec<(&'static str, f64)> {
        self.stage_times.clone()
    }
}
