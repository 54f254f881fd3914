//! `covgrid._covgrid`: the Python extension module (PyO3 + numpy), a thin layer over the
//! covgrid library. The Python package `covgrid` (python/covgrid/__init__.py) re-exports it.
//!
//! # How it is built
//! - [`Scenario`] wraps `covgrid::scenario::Scenario` (parsed and validated by the library).
//! - [`Simulation`] owns one backend and the current state: lattice positions, their sums
//!   (one evaluation per state, cached), the iteration, and a record of every state for
//!   [`Simulation::save`]. `step` is one iteration of `simulate_until`'s loop (the same
//!   functions in the same order, relaxed Lloyd's ω included), and `run` calls
//!   `simulate_until` itself, so the numbers are the CLI's bit for bit.
//! - Everything that computes runs with the GIL released (`Python::detach`), under the
//!   simulation's own lock and, with `threads=`, in its own rayon pool: two simulations
//!   step in two Python threads at once. The lock is only ever taken with the GIL released,
//!   so a thread waiting for it never holds the GIL.
//! - Library errors become Python exceptions ([`to_py`]): `ScenarioError` (a `ValueError`
//!   with `file`, `field`, `line`, `column`), `NoAdapterError` (a `RuntimeError`), `OSError`
//!   for files that cannot be read or written.
//!
//! # Modules
//! Each depends only on those listed above it:
//! - [`errors`]: library errors as Python exceptions (`ScenarioError`, `NoAdapterError`).
//! - [`options`]: the shared `backend=` and `threads=` arguments, and the rayon pool.
//! - [`scenario`]: the `Scenario` class and the Python ↔ TOML value conversion.
//! - [`results`]: the `Evaluation` and `Run` classes, the run `Recorder` and the signal
//!   `Watch`.
//! - [`simulation`]: the `Simulation` class and its state.
//! - this file: the functions `run`, `sweep`, `bench`, `bench_scenario` and the
//!   `#[pymodule]`.

mod errors;
mod options;
mod results;
mod scenario;
mod simulation;

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use covgrid::backend;

use crate::errors::{to_py, NoAdapterError, ScenarioError};
use crate::options::{backend_choice, in_pool, pool};
use crate::results::{Evaluation, Recorder, Run, Watch};
use crate::scenario::{scenario_arg, Scenario};
use crate::simulation::Simulation;

/// Runs a scenario (a `Scenario`, a path, or None for the built-in seed Fig. 2 scenario)
/// as `covgrid run` does and writes its output folder (default `covgrid-out/<name>`): the
/// same files, frames and animation included, and the same numbers. Returns the run's
/// cost, trajectory and stop reason.
#[pyfunction]
#[pyo3(signature = (scenario = None, out = None, backend = "auto", threads = None))]
fn run(
    py: Python<'_>,
    scenario: Option<&Bound<'_, PyAny>>,
    out: Option<PathBuf>,
    backend: &str,
    threads: Option<usize>,
) -> PyResult<Run> {
    let choice = backend_choice(backend)?;
    let pool = pool(threads)?;
    // An older run's summary must not outlive a new run that fails, even on bad input.
    if let Some(dir) = &out {
        covgrid::output::remove_stale_summary(dir).map_err(to_py)?;
    }
    let s = match scenario {
        Some(v) => scenario_arg(py, v)?,
        None => covgrid::scenario::default_scenario(),
    };
    let dir = out.unwrap_or_else(|| PathBuf::from("covgrid-out").join(&s.file.name));
    let (result, rec) = py.detach(|| -> PyResult<_> {
        in_pool(pool.as_ref(), || -> covgrid::Result<_> {
            let (mut backend, _) = backend::create(choice, &s.problem, s.positions.len())?;
            let mut rec = Recorder::default();
            let interrupt = AtomicBool::new(false);
            // The CLI's own run: the same folder, figures, frames and located errors.
            let outcome = {
                let mut watch = Watch(&mut rec, &interrupt);
                covgrid::run_folder::run_to_folder(
                    &s,
                    &dir,
                    backend.as_mut(),
                    &mut watch,
                    &interrupt,
                )?
            };
            Ok((outcome.result, rec))
        })
        .map_err(to_py)
    })?;
    let (run, signal) = rec.into_run(py, &result, Some(dir.display().to_string()));
    match signal {
        Some(e) => Err(e),
        None => Ok(run),
    }
}

/// Runs a sweep file as `covgrid sweep` does (`--out`, default `covgrid-out/<file stem>`;
/// `jobs`, `threads` and `shard` = "K/N" as the options are), resuming what `out` already
/// holds, and returns a dict: `total`, `selected`, `skipped`, `ran`, `interrupted`, and
/// `results` (the path of `results.csv`, None for one shard of several) with `missing`
/// (ids of runs without a finished folder).
#[pyfunction]
#[pyo3(signature = (sweep, out = None, jobs = None, threads = None, shard = None, backend = "auto"))]
#[pyo3(name = "sweep")]
fn sweep_run<'py>(
    py: Python<'py>,
    sweep: PathBuf,
    out: Option<PathBuf>,
    jobs: Option<usize>,
    threads: Option<usize>,
    shard: Option<&str>,
    backend: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let choice = backend_choice(backend)?;
    let shard = shard
        .map(covgrid::sweep::Shard::parse)
        .transpose()
        .map_err(|e| PyValueError::new_err(format!("shard: {e}")))?;
    if let Some(t) = threads.filter(|t| !(1..=1024).contains(t)) {
        return Err(PyValueError::new_err(format!(
            "threads: must be 1 to 1024, got {t}"
        )));
    }
    let plan = covgrid::sweep::load(&sweep).map_err(to_py)?;
    let stem = sweep
        .file_stem()
        .map_or("sweep".into(), |s| s.to_string_lossy().into_owned());
    let options = covgrid::sweep::SweepOptions {
        out: out.unwrap_or_else(|| PathBuf::from("covgrid-out").join(stem)),
        jobs,
        threads,
        shard,
        backend: choice,
        quiet: true,
    };
    let interrupt = AtomicBool::new(false);
    let report = py
        .detach(|| covgrid::sweep::run(&plan, &options, &interrupt))
        .map_err(to_py)?;
    let d = PyDict::new(py);
    d.set_item("total", report.total)?;
    d.set_item("selected", report.selected)?;
    d.set_item("skipped", report.skipped)?;
    d.set_item("ran", report.ran)?;
    d.set_item("interrupted", report.interrupted)?;
    let (results, missing) = match &report.collected {
        Some(c) => (Some(c.csv.display().to_string()), c.missing.clone()),
        None => (None, Vec::new()),
    };
    d.set_item("results", results)?;
    d.set_item("missing", missing)?;
    Ok(d)
}

/// `covgrid bench`'s measurement (the library's loop, in this build): a dict with
/// `ms_per_iteration_median`, `ms_per_iteration_min`, `adapter`, `resolution`, `vehicles`,
/// `iterations`. For python/benchmarks, which compares stepping from Python with it.
#[pyfunction]
#[pyo3(signature = (resolution = 1024, vehicles = 1000, iterations = 20, warmup = 3, backend = "cpu"))]
#[pyo3(name = "bench")]
fn bench_run<'py>(
    py: Python<'py>,
    resolution: u32,
    vehicles: usize,
    iterations: u32,
    warmup: u32,
    backend: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let choice = backend_choice(backend)?;
    let r = py
        .detach(|| {
            covgrid::bench::run(
                resolution,
                vehicles,
                iterations,
                warmup,
                choice,
                false,
                &mut |_| {},
            )
        })
        .map_err(to_py)?;
    let d = PyDict::new(py);
    d.set_item("resolution", r.resolution)?;
    d.set_item("vehicles", r.vehicles)?;
    d.set_item("iterations", r.iterations)?;
    d.set_item("adapter", r.adapter)?;
    d.set_item("ms_per_iteration_median", r.ms_per_iteration_median)?;
    d.set_item("ms_per_iteration_min", r.ms_per_iteration_min)?;
    Ok(d)
}

/// The scenario `covgrid bench` times: the unit square at `resolution`, a four-component
/// Gaussian mixture, `vehicles` random vehicles (seed 1), Lloyd's law, tolerance 0.
#[pyfunction]
fn bench_scenario(py: Python<'_>, resolution: u32, vehicles: usize) -> PyResult<Scenario> {
    let inner = py
        .detach(|| covgrid::bench::bench_scenario(resolution, vehicles))
        .map_err(to_py)?;
    Ok(Scenario { inner })
}

/// The extension module; `covgrid/__init__.py` re-exports it.
#[pymodule]
fn _covgrid(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add_class::<Scenario>()?;
    m.add_class::<Simulation>()?;
    m.add_class::<Evaluation>()?;
    m.add_class::<Run>()?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_run, m)?)?;
    m.add_function(wrap_pyfunction!(bench_run, m)?)?;
    m.add_function(wrap_pyfunction!(bench_scenario, m)?)?;
    m.add("ScenarioError", py.get_type::<ScenarioError>())?;
    m.add("NoAdapterError", py.get_type::<NoAdapterError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
