//! The CPU backend: pure-Rust twins of the WGSL stages, parallel with rayon.
//!
//! Each file here mirrors the shader of the same name in `shaders/` and reads side by side
//! with it: `rasterize.rs` ↔ `rasterize.wgsl`, `assign.rs` ↔ `assign.wgsl`, `reduce.rs` ↔
//! `reduce.wgsl`. Nothing here needs a device.

pub mod assign;
pub mod rasterize;
pub mod reduce;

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

    fn evaluate(&mut self, positions: &[LatticePoint]) -> Result<Vec<FixedSums>> {
        let buckets = Buckets::build(positions);
        let mut params = self.problem.params(positions.len() as u32);
        params.bucket_origin = buckets.origin;
        params.bucket_size = buckets.size;
        params.bucket_cols = buckets.cols;
        params.bucket_rows = buckets.rows;
        assign::assign(&params, &mut self.owners, positions, &buckets);
        Ok(reduce::reduce(
            &params,
            &self.problem.density_terms,
            &self.owners,
            positions,
        ))
    }

    fn owners(&mut self) -> Result<Vec<u32>> {
        Ok(self.owners.clone())
    }
}
