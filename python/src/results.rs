//! What runs and evaluations return to Python: the `Evaluation` and `Run` classes, the
//! [`Recorder`] that collects a run's states into a `Run`, and [`Watch`], which ends a run
//! at a pending Python signal.

use std::sync::atomic::{AtomicBool, Ordering};

use glam::DVec2;
use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3};
use pyo3::prelude::*;

use covgrid::backend::{Backend, CellIntegrals};
use covgrid::simulation::{IterationState, Need, Observer, RunResult, Stopped};

fn stopped_name(s: Stopped) -> &'static str {
    match s {
        Stopped::Tolerance => "tolerance",
        Stopped::Iterations => "iterations",
        Stopped::Lattice => "lattice",
        Stopped::Interrupted => "interrupted",
    }
}

/// The per-vehicle results of one state (`Simulation.evaluate()`).
#[pyclass(frozen, module = "covgrid", get_all)]
pub(crate) struct Evaluation {
    /// `(n,)` float64: M_i, the mass of each vehicle's cell.
    mass: Py<PyArray1<f64>>,
    /// `(n, 2)` float64: C_i, each cell's centroid (the vehicle's position when M_i = 0).
    centroid: Py<PyArray2<f64>>,
    /// `(n,)` float64: H_i, each vehicle's share of the cost.
    cost: Py<PyArray1<f64>>,
    /// `(n, 2)` float64: ∇_i H.
    gradient: Py<PyArray2<f64>>,
    /// `(n,)` uint32: cells owned.
    cells: Py<PyArray1<u32>>,
    /// H = Σ H_i, summed in vehicle order as the CLI sums it.
    total_cost: f64,
}

#[pymethods]
impl Evaluation {
    fn __repr__(&self) -> String {
        format!("Evaluation(total_cost={:e})", self.total_cost)
    }
}

pub(crate) fn evaluation(py: Python<'_>, sums: &[CellIntegrals]) -> Evaluation {
    let n = sums.len();
    let pairs = |f: &dyn Fn(&CellIntegrals) -> DVec2| {
        let flat: Vec<f64> = sums.iter().flat_map(|s| f(s).to_array()).collect();
        Array2::from_shape_vec((n, 2), flat)
            .expect("n x 2")
            .into_pyarray(py)
            .unbind()
    };
    Evaluation {
        mass: Array1::from_iter(sums.iter().map(|s| s.mass))
            .into_pyarray(py)
            .unbind(),
        centroid: pairs(&|s| s.centroid),
        cost: Array1::from_iter(sums.iter().map(|s| s.cost))
            .into_pyarray(py)
            .unbind(),
        gradient: pairs(&|s| s.gradient),
        cells: Array1::from_iter(sums.iter().map(|s| s.cells))
            .into_pyarray(py)
            .unbind(),
        total_cost: total(sums),
    }
}

/// The outcome of `Simulation.run()` or `covgrid.run()`.
#[pyclass(frozen, module = "covgrid", get_all)]
pub(crate) struct Run {
    /// `(k+1,)` float64: H at each state of the run, its starting state first.
    cost: Py<PyArray1<f64>>,
    /// `(k+1,)` float64: the largest step that led to each state (0 for the first).
    max_step: Py<PyArray1<f64>>,
    /// `(k+1, n, 2)` float64: the positions at each state.
    trajectory: Py<PyArray3<f64>>,
    /// Iterations performed (k).
    iterations: u32,
    /// Backend evaluations (k + 1, plus over-relaxed steps taken back).
    evaluations: u32,
    /// Whether the run stopped at the tolerance or at the lattice's resolution.
    converged: bool,
    /// Why it ended: "tolerance", "iterations", "lattice" or "interrupted".
    stopped: &'static str,
    /// H at the last state.
    final_cost: f64,
    /// The output folder (`covgrid.run`), else None.
    out: Option<String>,
}

#[pymethods]
impl Run {
    fn __repr__(&self) -> String {
        format!(
            "Run(iterations={}, stopped={:?}, final_cost={:e})",
            self.iterations, self.stopped, self.final_cost
        )
    }
}

/// Records every state a run reports; `signal` is the exception of a Python signal
/// ([`Watch`]) that ended the run.
#[derive(Default)]
pub(crate) struct Recorder {
    pub(crate) costs: Vec<f64>,
    pub(crate) steps: Vec<f64>,
    pub(crate) positions: Vec<Vec<DVec2>>,
    pub(crate) signal: Option<PyErr>,
}

impl Observer for Recorder {
    fn iteration(&mut self, s: &IterationState, _: &mut dyn Backend) -> covgrid::Result<()> {
        self.costs.push(s.cost);
        self.steps.push(s.max_step);
        self.positions.push(s.detail()?.positions.to_vec());
        Ok(())
    }
    /// The recorded trajectory reads every iteration's positions.
    fn need(&self, _: u32) -> Need {
        Need::Sums
    }
}

impl Recorder {
    pub(crate) fn into_run(
        self,
        py: Python<'_>,
        result: &RunResult,
        out: Option<String>,
    ) -> (Run, Option<PyErr>) {
        let k = self.positions.len();
        let n = self.positions.first().map_or(0, Vec::len);
        let flat: Vec<f64> = self
            .positions
            .iter()
            .flatten()
            .flat_map(|p| [p.x, p.y])
            .collect();
        let run = Run {
            cost: Array1::from(self.costs).into_pyarray(py).unbind(),
            max_step: Array1::from(self.steps).into_pyarray(py).unbind(),
            trajectory: Array3::from_shape_vec((k, n, 2), flat)
                .expect("k x n x 2")
                .into_pyarray(py)
                .unbind(),
            iterations: result.iterations,
            evaluations: result.evaluations,
            converged: result.converged,
            stopped: stopped_name(result.stopped),
            final_cost: result.final_cost,
            out,
        };
        (run, self.signal)
    }
}

pub(crate) fn total(sums: &[CellIntegrals]) -> f64 {
    covgrid::backend::status::totals(sums).0
}

/// A recorder that also stops the run at a pending Python signal (Ctrl-C), checked once
/// per iteration with the GIL taken for that moment: the run then ends as interrupted at
/// the end of the iteration, and the signal's exception is raised once the results are in
/// place.
pub(crate) struct Watch<'a>(pub(crate) &'a mut Recorder, pub(crate) &'a AtomicBool);

impl Observer for Watch<'_> {
    fn iteration(&mut self, s: &IterationState, b: &mut dyn Backend) -> covgrid::Result<()> {
        self.0.iteration(s, b)?;
        if self.0.signal.is_none() {
            if let Err(e) = Python::attach(|py| py.check_signals()) {
                self.0.signal = Some(e);
                self.1.store(true, Ordering::Relaxed);
            }
        }
        Ok(())
    }
    fn need(&self, iteration: u32) -> Need {
        self.0.need(iteration)
    }
}
