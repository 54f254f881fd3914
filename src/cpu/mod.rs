//! The CPU backend: pure-Rust twins of the WGSL stages, parallel with rayon.
//!
//! Each file here mirrors the shader of the same name in `shaders/` and reads side by side
//! with it: `rasterize.rs` ↔ `rasterize.wgsl`, `assign.rs` ↔ `assign.wgsl`, `reduce.rs` ↔
//! `reduce.wgsl`. Nothing here needs a device.

pub mod assign;
pub mod rasterize;
pub mod reduce;

use std::time::Instant;

use crate::backend::{Backend, FixedSums};
use crate::buckets::Buckets;
use crate::grid::LatticePoint;
use crate::problem::Problem;
use crate::Result;

/// The CPU backend: owns the owner grid and evaluates iterations with the twins.
pub struct CpuBackend {
    problem: Problem,
    owners: Vec<u32>,
    cells_inside: u64,
    time: f64,
    stage_times: [(&'static str, f64); 3],
}

impl CpuBackend {
    /// Rasterizes the domain once; buffers live for the whole run.
    pub fn new(problem: &Problem) -> Self {
        let owners =
            rasterize::rasterize(&problem.params(0), &problem.edges, &problem.polygon_starts);
        let cells_inside = owners
            .iter()
            .filter(|&&o| o != crate::shader_data::OUTSIDE)
            .count() as u64;
        CpuBackend {
            problem: problem.clone(),
            owners,
            cells_inside,
            time: 0.0,
            stage_times: [("buckets", 0.0), ("assign", 0.0), ("reduce", 0.0)],
        }
    }
}

impl Backend for CpuBackend {
    fn name(&self) -> String {
        format!("cpu ({} threads)", rayon::current_num_threads())
    }

    fn cells_inside(&self) -> u64 {
        self.cells_inside
    }

    fn set_time(&mut self, time: f64) {
        self.time = time;
    }

    fn evaluate(&mut self, positions: &[LatticePoint]) -> Result<Vec<FixedSums>> {
        let start = Instant::now();
        let buckets = Buckets::build(positions);
        let mut params = self.problem.params(positions.len() as u32);
        params.time = self.time as f32;
        buckets.apply(&mut params);
        let built = Instant::now();
        assign::assign(&params, &mut self.owners, positions, &buckets);
        let assigned = Instant::now();
        let reduced = reduce::reduce(&params, &self.problem, &self.owners, positions);
        let ms = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1e3;
        self.stage_times = [
            ("buckets", ms(start, built)),
            ("assign", ms(built, assigned)),
            ("reduce", ms(assigned, Instant::now())),
        ];
        match reduced.first_bad_cell {
            Some(k) => Err(crate::Error::Density(
                self.problem.bad_cell(k, self.time).to_string(),
            )),
            None => Ok(reduced.sums),
        }
    }

    fn stage_times(&self) -> Vec<(&'static str, f64)> {
        self.stage_times.to_vec()
    }

    fn owners(&mut self) -> Result<Vec<u32>> {
        Ok(self.owners.clone())
    }
}
