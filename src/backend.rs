//! The interface every backend implements, and backend selection.
//!
//! A backend owns the grid state for one run (buffers made once), and per iteration takes
//! the vehicles' lattice positions and returns each vehicle's exact fixed-point sums. The
//! owner grid is fetched only when asked for (frames, Voronoi neighbours at the end).

use glam::DVec2;
use rayon::prelude::*;

use crate::cpu::CpuBackend;
use crate::grid::LatticePoint;
use crate::problem::Problem;
use crate::shader_data::SUM_COUNT;
use crate::Result;

/// One vehicle's exact sums, as a backend returns them (see `shader_data::sum`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FixedSums {
    pub sums: [u128; SUM_COUNT],
    pub cells: u32,
}

/// One vehicle's results in world units.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct VehicleSums {
    /// M_i = Σ φ h² over its cells.
    pub mass: f64,
    /// C_i = S_i / M_i, or the vehicle's own position when M_i = 0.
    pub centroid: DVec2,
    /// H_i = Σ f(d) φ h².
    pub cost: f64,
    /// ∇_i H.
    pub gradient: DVec2,
    /// Number of cells owned.
    pub cells: u32,
}

/// A way to evaluate iterations.
pub trait Backend {
    /// What runs the work, e.g. `cpu (2 threads)` or `gpu: llvmpipe (Vulkan)`.
    fn name(&self) -> String;
    /// Cells whose centre is in the domain.
    fn cells_inside(&self) -> u64;
    /// Sets the time t of later evaluations (for a time-varying density; 0 until set).
    fn set_time(&mut self, time: f64);
    /// Assign every inside cell to its nearest vehicle and reduce the per-vehicle sums.
    /// Fails with [`crate::Error::Density`] when the density is negative or not finite on a
    /// counted cell.
    fn evaluate(&mut self, positions: &[LatticePoint]) -> Result<Vec<FixedSums>>;
    /// The owner grid of the last `evaluate` (row-major, `OUTSIDE` outside the domain).
    fn owners(&mut self) -> Result<Vec<u32>>;
    /// Milliseconds each stage took in the last `evaluate`, where the backend can tell
    /// (the GPU needs timestamp queries).
    fn stage_times(&self) -> Vec<(&'static str, f64)> {
        Vec::new()
    }
    /// Bytes the backend holds from one iteration to the next for `cells` cells and
    /// `vehicles` vehicles: the part that grows with the grid, and the part that grows
    /// with the vehicles. By default the budget both backends are sized within
    /// ([`crate::cpu::BYTES_PER_CELL`], [`BYTES_PER_VEHICLE`]).
    fn state_bytes(&self, cells: usize, vehicles: usize) -> (u64, u64) {
        (
            cells as u64 * crate::cpu::BYTES_PER_CELL,
            (vehicles * BYTES_PER_VEHICLE) as u64,
        )
    }
}

/// Evaluates `lattice` on `backend`: each vehicle's results in world units. They are
/// finite by construction (`Problem::scales`); a result that is not is an error, never a
/// reported number.
pub fn evaluate(
    backend: &mut dyn Backend,
    problem: &Problem,
    lattice: &[LatticePoint],
) -> Result<Vec<VehicleSums>> {
    let fixed = backend.evaluate(lattice)?;
    // Each vehicle on its own: in parallel, and the same whatever the thread count.
    let sums: Vec<VehicleSums> = fixed
        .par_iter()
        .zip(lattice)
        .map(|(f, &p)| problem.vehicle_sums(f, p))
        .collect();
    let finite = |s: &VehicleSums| {
        s.mass.is_finite() && s.cost.is_finite() && s.centroid.is_finite() && s.gradient.is_finite()
    };
    match sums.iter().position(|s| !finite(s)) {
        None => Ok(sums),
        Some(v) => Err(crate::Error::NotFinite(format!(
            "vehicle {v}: {:?}",
            sums[v]
        ))),
    }
}

/// Bytes the GPU backend holds per vehicle across iterations: the lattice position (8),
/// the bucket list entry and start (8), and the accumulator (100).
pub const BYTES_PER_VEHICLE: usize = 8 + 8 + std::mem::size_of::<crate::shader_data::Accumulator>();

/// Which backend to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BackendChoice {
    /// The GPU when an adapter exists, else the CPU.
    Auto,
    /// The pure-Rust CPU backend.
    Cpu,
    /// The WGSL compute backend (error if there is no adapter).
    Gpu,
}

/// A backend for `problem` with `vehicles` vehicles, and a notice for the user when
/// `auto` had to choose.
pub fn create(
    choice: BackendChoice,
    problem: &Problem,
    vehicles: usize,
) -> Result<(Box<dyn Backend>, Option<String>)> {
    match choice {
        BackendChoice::Cpu => Ok((Box::new(CpuBackend::new(problem, vehicles)), None)),
        BackendChoice::Gpu => Ok((
            Box::new(crate::gpu::GpuBackend::new(problem, vehicles, false)?),
            None,
        )),
        BackendChoice::Auto => match crate::gpu::GpuBackend::new(problem, vehicles, true) {
            Ok(gpu) => {
                let notice = format!("backend auto: using {}", gpu.name());
                Ok((Box::new(gpu), Some(notice)))
            }
            Err(crate::Error::NoAdapter(why)) => {
                let cpu = CpuBackend::new(problem, vehicles);
                let notice = format!("backend auto: no GPU adapter ({why}); using {}", cpu.name());
                Ok((Box::new(cpu), Some(notice)))
            }
            Err(e) => Err(e),
        },
    }
}
