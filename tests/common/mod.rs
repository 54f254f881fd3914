//! Test harness shared by the integration tests: every case is written once and run on
//! each backend. The CPU backend always runs. The GPU backend runs when wgpu finds an
//! adapter (lavapipe counts); without one the case prints `SKIPPED <test>: <reason>` on
//! the real stderr (past the test harness's capture, so it shows in `cargo test` output),
//! and with `COVGRID_REQUIRE_GPU=1` it fails instead.

#![allow(dead_code)]

use std::io::Write;
use std::path::Path;

use covgrid::backend::Backend;
use covgrid::cpu::CpuBackend;
use covgrid::gpu::{choose_adapter, Gpu, GpuBackend};
use covgrid::problem::Problem;
use covgrid::scenario::{self, Scenario};

/// Which backend a case runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Cpu,
    Gpu,
}

/// Whether CI demands the GPU tests run.
pub fn gpu_required() -> bool {
    std::env::var("COVGRID_REQUIRE_GPU").is_ok_and(|v| v == "1")
}

/// Prints a visible skip line, or fails when the GPU is required.
pub fn skip(test: &str, reason: &str) {
    if gpu_required() {
        panic!("{test}: COVGRID_REQUIRE_GPU=1 but the GPU backend is unavailable: {reason}");
    }
    // Written to the process's stderr directly: libtest captures only print!/eprint!.
    let _ = writeln!(std::io::stderr(), "SKIPPED {test}: {reason}");
}

/// A GPU backend for `problem`, or `None` after reporting the skip.
pub fn gpu_backend(test: &str, problem: &Problem, vehicles: usize) -> Option<GpuBackend> {
    let gpu = match choose_adapter(false).and_then(Gpu::open) {
        Ok(gpu) => gpu,
        Err(e) => {
            skip(test, &e.to_string());
            return None;
        }
    };
    match GpuBackend::with_gpu(gpu, problem, vehicles) {
        Ok(b) => Some(b),
        Err(e) => panic!("{test}: the GPU backend failed to start: {e}"),
    }
}

/// The backends to run `test` on: the CPU, and the GPU when available.
pub fn backends(test: &str, problem: &Problem, vehicles: usize) -> Vec<(Kind, Box<dyn Backend>)> {
    let mut list: Vec<(Kind, Box<dyn Backend>)> = vec![(Kind::Cpu, Box::new(CpuBackend::new(problem)))];
    if let Some(gpu) = gpu_backend(test, problem, vehicles) {
        list.push((Kind::Gpu, Box::new(gpu)));
    }
    list
}

/// Runs `case` on every backend.
pub fn on_every_backend(test: &str, problem: &Problem, vehicles: usize, mut case: impl FnMut(Kind, &mut dyn Backend)) {
    for (kind, mut backend) in backends(test, problem, vehicles) {
        case(kind, backend.as_mut());
    }
}

/// A scenario from TOML text (panics with the error: test inputs are meant to be valid).
pub fn scenario(text: &str) -> Scenario {
    scenario::parse(text, Path::new("test.toml")).unwrap_or_else(|e| panic!("{e}\n{text}"))
}

/// The unit square at `resolution` with these vehicle positions and extra TOML sections.
pub fn unit_square(resolution: u32, positions: &[[f64; 2]], extra: &str) -> Scenario {
    let list: Vec<String> = positions.iter().map(|p| format!("[{:?}, {:?}]", p[0], p[1])).collect();
    scenario(&format!(
        "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n[grid]\nresolution = {resolution}\n[vehicles]\npositions = [{}]\n{extra}\n",
        list.join(", ")
    ))
}
