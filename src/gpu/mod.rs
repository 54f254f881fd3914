//! The GPU backend (WGSL compute through wgpu).

use crate::backend::{Backend, FixedSums};
use crate::grid::LatticePoint;
use crate::problem::Problem;
use crate::{Error, Result};

pub struct GpuBackend {}

impl GpuBackend {
    pub fn new(_problem: &Problem, _vehicles: usize) -> Result<Self> {
        Err(Error::NoAdapter("the GPU backend is not built yet".into()))
    }
}

impl Backend for GpuBackend {
    fn name(&self) -> String {
        "gpu".into()
    }
    fn cells_inside(&self) -> u64 {
        0
    }
    fn evaluate(&mut self, _positions: &[LatticePoint]) -> Result<Vec<FixedSums>> {
        unreachable!()
    }
    fn owners(&mut self) -> Result<Vec<u32>> {
        unreachable!()
    }
}
