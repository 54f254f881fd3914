//! Backend selection: the CPU or the GPU backend for a problem (`create`), behind the
//! [`Backend`] interface (`interface.rs`).

pub mod interface;
pub mod status;

pub use crate::problem::{CellIntegrals, FixedCellSums};
pub use interface::{
    cell_integrals, cell_integrals_and_moves, cell_integrals_and_moves_batch, integral_slots,
    Backend, DeviceLaw, Moved, Start, Ticket,
};

use crate::cpu::CpuBackend;
use crate::exact::ExactBackend;
use crate::problem::{Problem, Quadrature};
use crate::Result;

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
/// `auto` had to choose; under `[grid] quadrature = "exact"` wrapped in the exact-geometry
/// stage ([`ExactBackend`], `src/exact/`). The backend is `Send`, so a caller may step it on any thread (the
/// Python binding releases the GIL while it runs).
pub fn create(
    choice: BackendChoice,
    problem: &Problem,
    vehicles: usize,
) -> Result<(Box<dyn Backend + Send>, Option<String>)> {
    let (backend, notice) = create_centre(choice, problem, vehicles)?;
    match problem.quadrature {
        Quadrature::Centre => Ok((backend, notice)),
        Quadrature::Exact => Ok((Box::new(ExactBackend::new(backend, problem)?), notice)),
    }
}

/// The backend itself, with the centre rule (`create` wraps it for exact cells).
fn create_centre(
    choice: BackendChoice,
    problem: &Problem,
    vehicles: usize,
) -> Result<(Box<dyn Backend + Send>, Option<String>)> {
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
