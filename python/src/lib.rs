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

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use glam::DVec2;
use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{
    AllowTypeChange, IntoPyArray, PyArray1, PyArray2, PyArray3, PyArrayLike2, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

use covgrid::backend::{self, Backend, BackendChoice, CellIntegrals, FixedCellSums};
use covgrid::grid::LatticePoint;
use covgrid::output::RunWriter;
use covgrid::render::{Backdrop, FrameRenderer, Snapshot};
use covgrid::scenario::{self, Placement};
use covgrid::shader_data::OUTSIDE;
use covgrid::simulation::{self, IterationState, Observer, Relaxation, RunResult, Stopped};

pyo3::create_exception!(
    covgrid,
    ScenarioError,
    PyValueError,
    "A scenario that does not parse or validate; `file`, `field`, `line` and `column` say where (None where unknown)."
);
pyo3::create_exception!(
    covgrid,
    NoAdapterError,
    PyRuntimeError,
    "backend=\"gpu\" found no GPU adapter (or none matched WGPU_ADAPTER_NAME)."
);

/// The path that scenarios given as text or as a dict are named by in messages.
const INLINE_PATH: &str = "inline.toml";

fn scenario_error(
    py: Python<'_>,
    message: String,
    file: Option<&Path>,
    field: Option<&str>,
    location: Option<covgrid::error::Location>,
) -> PyErr {
    let err = ScenarioError::new_err(message);
    let value = err.value(py);
    let set = |name: &str, v: Bound<'_, PyAny>| {
        value
            .setattr(name, v)
            .expect("exception attributes are settable");
    };
    set(
        "file",
        file.map(|p| p.display().to_string())
            .into_pyobject(py)
            .expect("str")
            .into_any(),
    );
    set("field", field.into_pyobject(py).expect("str").into_any());
    set(
        "line",
        location
            .map(|l| l.line)
            .into_pyobject(py)
            .expect("int")
            .into_any(),
    );
    set(
        "column",
        location
            .map(|l| l.column)
            .into_pyobject(py)
            .expect("int")
            .into_any(),
    );
    err
}

/// A library error as a Python exception. `generated`: the scenario text was written by
/// the binding (from a dict or a `replace`), so its lines and columns name nothing the user
/// wrote and are dropped.
fn to_py_in(e: covgrid::Error, generated: bool) -> PyErr {
    use covgrid::Error as E;
    let message = chain(&e);
    Python::attach(|py| match e {
        E::Parse {
            path,
            location,
            message: text,
        } => scenario_error(
            py,
            message,
            Some(&path),
            parse_field(&text),
            location.filter(|_| !generated),
        ),
        E::Invalid {
            path,
            field,
            location,
            ..
        } => scenario_error(
            py,
            message,
            Some(&path),
            Some(&field),
            location.filter(|_| !generated),
        ),
        E::Expression { .. } => scenario_error(py, message, None, None, None),
        E::Density(_) => scenario_error(py, message, None, Some("density"), None),
        E::Cost(_) => scenario_error(py, message, None, Some("cost"), None),
        E::Read { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(message)
        }
        E::Read { .. } | E::Write { .. } => PyOSError::new_err(message),
        E::Corrupt { .. } | E::TooLarge(_) => PyValueError::new_err(message),
        E::NoAdapter(_) => NoAdapterError::new_err(message),
        E::Gpu(_) | E::NotFinite(_) => PyRuntimeError::new_err(message),
    })
}

/// The field a parse message starts with (`domain.boundary: invalid type ...`), if any.
fn parse_field(message: &str) -> Option<&str> {
    let (head, _) = message.split_once(": ")?;
    let plain = |c: char| c.is_ascii_alphanumeric() || "_-.[]".contains(c);
    (!head.is_empty() && head.chars().all(plain) && !head.starts_with(['.', '['])).then_some(head)
}

fn to_py(e: covgrid::Error) -> PyErr {
    to_py_in(e, false)
}

/// The error's message with its sources (`cannot read: No such file or directory`).
fn chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        text.push_str(": ");
        text.push_str(&s.to_string());
        source = s.source();
    }
    text
}

fn backend_choice(name: &str) -> PyResult<BackendChoice> {
    match name {
        "auto" => Ok(BackendChoice::Auto),
        "cpu" => Ok(BackendChoice::Cpu),
        "gpu" => Ok(BackendChoice::Gpu),
        other => Err(PyValueError::new_err(format!(
            "backend: expected \"auto\", \"cpu\" or \"gpu\", got {other:?}"
        ))),
    }
}

fn stopped_name(s: Stopped) -> &'static str {
    match s {
        Stopped::Tolerance => "tolerance",
        Stopped::Iterations => "iterations",
        Stopped::Lattice => "lattice",
        Stopped::Interrupted => "interrupted",
    }
}

/// A rayon pool of `threads` threads (1 to 1024), or none for the global pool.
fn pool(threads: Option<usize>) -> PyResult<Option<rayon::ThreadPool>> {
    match threads {
        None => Ok(None),
        Some(t) if (1..=1024).contains(&t) => rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .map(Some)
            .map_err(|e| PyRuntimeError::new_err(format!("threads: {e}"))),
        Some(t) => Err(PyValueError::new_err(format!(
            "threads: must be 1 to 1024, got {t}"
        ))),
    }
}

fn in_pool<R: Send>(pool: Option<&rayon::ThreadPool>, f: impl FnOnce() -> R + Send) -> R {
    match pool {
        Some(p) => p.install(f),
        None => f(),
    }
}

// ---------------------------------------------------------------------------------------
// Scenario

/// A validated scenario (the TOML schema of docs/SCENARIOS.md).
#[pyclass(frozen, module = "covgrid")]
struct Scenario {
    inner: scenario::Scenario,
}

/// A Python value as a TOML value (dicts, lists and tuples, str, bool, int, float).
fn toml_value(v: &Bound<'_, PyAny>, key: &str) -> PyResult<toml::Value> {
    if v.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        return Ok(toml::Value::Integer(v.extract().map_err(|_| {
            PyValueError::new_err(format!("{key}: integer out of range"))
        })?));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(v.extract()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(v.extract()?));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        return toml_table(d, key).map(toml::Value::Table);
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let items: Vec<toml::Value> = v
            .try_iter()?
            .enumerate()
            .map(|(k, item)| toml_value(&item?, &format!("{key}[{k}]")))
            .collect::<PyResult<_>>()?;
        return Ok(toml::Value::Array(items));
    }
    // numpy arrays and scalars: through their Python equivalents.
    if v.hasattr("tolist")? {
        return toml_value(&v.call_method0("tolist")?, key);
    }
    Err(PyTypeError::new_err(format!(
        "{key}: cannot use a {} in a scenario",
        v.get_type().name()?
    )))
}

fn toml_table(d: &Bound<'_, PyDict>, prefix: &str) -> PyResult<toml::Table> {
    let mut table = toml::Table::new();
    for (k, v) in d.iter() {
        let k: String = k
            .extract()
            .map_err(|_| PyTypeError::new_err(format!("{prefix}: keys must be strings")))?;
        let path = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        table.insert(k, toml_value(&v, &path)?);
    }
    Ok(table)
}

/// A TOML value as a Python value.
fn py_value<'py>(py: Python<'py>, v: &toml::Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        toml::Value::String(s) => s.into_pyobject(py)?.into_any(),
        toml::Value::Integer(i) => i.into_pyobject(py)?.into_any(),
        toml::Value::Float(f) => f.into_pyobject(py)?.into_any(),
        toml::Value::Boolean(b) => b.into_pyobject(py)?.to_owned().into_any(),
        toml::Value::Datetime(d) => d.to_string().into_pyobject(py)?.into_any(),
        toml::Value::Array(a) => {
            let list = PyList::empty(py);
            for item in a {
                list.append(py_value(py, item)?)?;
            }
            list.into_any()
        }
        toml::Value::Table(t) => {
            let dict = PyDict::new(py);
            for (k, item) in t {
                dict.set_item(k, py_value(py, item)?)?;
            }
            dict.into_any()
        }
    })
}

/// Parses generated TOML (from a table) as a scenario named by `path`.
fn parse_table(table: &toml::Table, path: &Path) -> PyResult<scenario::Scenario> {
    let text = toml::to_string(table)
        .map_err(|e| PyValueError::new_err(format!("cannot write the scenario as TOML: {e}")))?;
    scenario::parse(&text, path).map_err(|e| to_py_in(e, true))
}

#[pymethods]
impl Scenario {
    /// A scenario from nested dicts with the TOML file's keys
    /// (`{"domain": {"boundary": [...]}, "vehicles": {"count": 4}}`).
    #[new]
    fn new(table: &Bound<'_, PyDict>) -> PyResult<Self> {
        let table = toml_table(table, "")?;
        let inner = parse_table(&table, Path::new(INLINE_PATH))?;
        Ok(Scenario { inner })
    }

    /// Reads and validates a scenario file.
    #[staticmethod]
    fn from_toml(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let inner = py.detach(|| scenario::load(&path)).map_err(to_py)?;
        Ok(Scenario { inner })
    }

    /// Validates scenario text; `path` names it in messages (and gives the default name, its
    /// stem, and the folder relative image paths are read from).
    #[staticmethod]
    #[pyo3(signature = (text, path = None))]
    fn from_str(py: Python<'_>, text: String, path: Option<PathBuf>) -> PyResult<Self> {
        let path = path.unwrap_or_else(|| PathBuf::from(INLINE_PATH));
        let inner = py.detach(|| scenario::parse(&text, &path)).map_err(to_py)?;
        Ok(Scenario { inner })
    }

    /// The scenario as TOML, defaults filled in (what `covgrid check` prints).
    fn to_toml(&self) -> String {
        scenario::to_toml(&self.inner.file)
    }

    /// The scenario as nested dicts, defaults filled in.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let table: toml::Table = toml::from_str(&self.to_toml())
            .map_err(|e| PyRuntimeError::new_err(format!("cannot read back the TOML: {e}")))?;
        py_value(py, &toml::Value::Table(table))
    }

    /// A new scenario with the values of dotted keys replaced (`{"vehicles.count": 64,
    /// "grid.resolution": 256}`), validated again. Setting `vehicles.count` drops
    /// `vehicles.positions` and setting `vehicles.positions` drops `count`, `init`, `center`
    /// and `radius`, since a scenario takes one or the other.
    fn replace(&self, changes: &Bound<'_, PyDict>) -> PyResult<Self> {
        let mut table: toml::Table = toml::from_str(&self.to_toml())
            .map_err(|e| PyRuntimeError::new_err(format!("cannot read back the TOML: {e}")))?;
        for (key, value) in changes.iter() {
            let key: String = key
                .extract()
                .map_err(|_| PyTypeError::new_err("replace: keys must be dotted strings"))?;
            let value = toml_value(&value, &key)?;
            let parts: Vec<&str> = key.split('.').collect();
            if parts.iter().any(|p| p.is_empty()) {
                return Err(PyValueError::new_err(format!(
                    "replace: {key:?} is not a dotted key"
                )));
            }
            let (last, tables) = parts.split_last().expect("split gives one part");
            let mut node = &mut table;
            for (k, part) in tables.iter().enumerate() {
                let entry = node
                    .entry(part.to_string())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()));
                node = entry.as_table_mut().ok_or_else(|| {
                    PyValueError::new_err(format!(
                        "replace: {} is not a table",
                        parts[..=k].join(".")
                    ))
                })?;
            }
            if tables == ["vehicles"] {
                let drop: &[&str] = match *last {
                    "count" => &["positions"],
                    "positions" => &["count", "init", "center", "radius"],
                    _ => &[],
                };
                for k in drop {
                    node.remove(*k);
                }
            }
            node.insert(last.to_string(), value);
        }
        let inner = parse_table(&table, &self.inner.path)?;
        Ok(Scenario { inner })
    }

    /// The scenario's name (names the output folder).
    #[getter]
    fn name(&self) -> String {
        self.inner.file.name.clone()
    }

    /// The number of vehicles.
    #[getter]
    fn vehicles(&self) -> usize {
        self.inner.positions.len()
    }

    /// The file (or the name given to text) the scenario came from.
    #[getter]
    fn path(&self) -> String {
        self.inner.path.display().to_string()
    }

    /// The start positions, on the lattice, as an `(n, 2)` float64 array.
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        points(py, &self.inner.positions)
    }

    fn __repr__(&self) -> String {
        let g = &self.inner.problem.grid;
        format!(
            "Scenario(name={:?}, vehicles={}, grid={}x{})",
            self.inner.file.name,
            self.inner.positions.len(),
            g.width,
            g.height
        )
    }
}

fn points<'py>(py: Python<'py>, p: &[DVec2]) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = p.iter().flat_map(|q| [q.x, q.y]).collect();
    Array2::from_shape_vec((p.len(), 2), flat)
        .expect("n x 2")
        .into_pyarray(py)
}

/// A scenario given as a `Scenario` or a path.
fn scenario_arg(py: Python<'_>, v: &Bound<'_, PyAny>) -> PyResult<scenario::Scenario> {
    if let Ok(s) = v.cast::<Scenario>() {
        return Ok(s.get().inner.clone());
    }
    let path: PathBuf = v.extract().map_err(|_| {
        PyTypeError::new_err("expected a covgrid.Scenario or a path to a scenario file")
    })?;
    py.detach(|| scenario::load(&path)).map_err(to_py)
}

// ---------------------------------------------------------------------------------------
// Results

/// The per-vehicle results of one state (`Simulation.evaluate()`).
#[pyclass(frozen, module = "covgrid", get_all)]
struct Evaluation {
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

fn evaluation(py: Python<'_>, sums: &[CellIntegrals]) -> Evaluation {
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
struct Run {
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
struct Recorder {
    costs: Vec<f64>,
    steps: Vec<f64>,
    positions: Vec<Vec<DVec2>>,
    signal: Option<PyErr>,
}

impl Observer for Recorder {
    fn iteration(&mut self, s: &IterationState, _: &mut dyn Backend) -> covgrid::Result<()> {
        self.costs.push(s.cost);
        self.steps.push(s.max_step);
        self.positions.push(s.positions.to_vec());
        Ok(())
    }
}

impl Recorder {
    fn into_run(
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

/// Two observers in turn.
struct Both<'a, A: Observer, B: Observer>(&'a mut A, &'a mut B);

impl<A: Observer, B: Observer> Observer for Both<'_, A, B> {
    fn iteration(&mut self, s: &IterationState, b: &mut dyn Backend) -> covgrid::Result<()> {
        self.0.iteration(s, b)?;
        self.1.iteration(s, b)
    }
}

fn total(sums: &[CellIntegrals]) -> f64 {
    sums.iter().map(|s| s.cost).sum::<f64>()
}

// ---------------------------------------------------------------------------------------
// Simulation

/// One recorded state.
struct Record {
    iteration: u32,
    cost: f64,
    max_step: f64,
    positions: Vec<DVec2>,
}

/// A backend whose time is `offset` iterations ahead: `simulate_until` counts time from its
/// own iteration 0, and a simulation that has stepped already continues from its own
/// iteration. t = (k + offset)·dt exactly as the loop computes k·dt.
struct Shifted<'a> {
    inner: &'a mut (dyn Backend + Send),
    offset: u32,
    dt: f64,
}

impl Backend for Shifted<'_> {
    fn name(&self) -> String {
        self.inner.name()
    }
    fn cells_inside(&self) -> u64 {
        self.inner.cells_inside()
    }
    fn set_time(&mut self, time: f64) {
        let t = if self.offset == 0 {
            time
        } else {
            ((time / self.dt).round() + f64::from(self.offset)) * self.dt
        };
        self.inner.set_time(t)
    }
    fn evaluate(&mut self, positions: &[LatticePoint]) -> covgrid::Result<Vec<FixedCellSums>> {
        self.inner.evaluate(positions)
    }
    fn owners(&mut self) -> covgrid::Result<Vec<u32>> {
        self.inner.owners()
    }
    fn stage_times(&self) -> Vec<(&'static str, f64)> {
        self.inner.stage_times()
    }
    fn state_bytes(&self, cells: usize, vehicles: usize) -> (u64, u64) {
        self.inner.state_bytes(cells, vehicles)
    }
}

struct State {
    scenario: scenario::Scenario,
    backend: Box<dyn Backend + Send>,
    pool: Option<rayon::ThreadPool>,
    /// Current positions, on the lattice, and their results.
    positions: Vec<DVec2>,
    sums: Vec<CellIntegrals>,
    iteration: u32,
    evaluations: u32,
    relaxation: Relaxation,
    /// Every state since the start (when recording), for `save` and frames' trails.
    record: bool,
    history: Vec<Record>,
    seconds: f64,
    stopped: Stopped,
}

impl State {
    fn grid(&self) -> &covgrid::grid::Grid {
        &self.scenario.problem.grid
    }

    /// The results of `positions` at iteration `iteration`'s time.
    fn evaluate_at(&mut self, positions: &[DVec2], iteration: u32) -> PyResult<Vec<CellIntegrals>> {
        let grid = self.scenario.problem.grid;
        let lattice: Vec<LatticePoint> = positions.iter().map(|&p| grid.snap(p)).collect();
        let problem = &self.scenario.problem;
        let dt = self.scenario.file.control.dt;
        let backend = self.backend.as_mut();
        in_pool(self.pool.as_ref(), || {
            backend.set_time(f64::from(iteration) * dt);
            backend::cell_integrals(backend, problem, &lattice)
        })
        .map_err(to_py)
    }

    fn push_record(&mut self, max_step: f64) {
        if self.record {
            self.history.push(Record {
                iteration: self.iteration,
                cost: total(&self.sums),
                max_step,
                positions: self.positions.clone(),
            });
        }
    }

    /// One iteration: the control law's step (as `simulate_until` takes it) or, when
    /// given, the positions `next` (validated and snapped). Returns the largest step.
    fn step(&mut self, next: Option<Vec<DVec2>>) -> PyResult<f64> {
        let start = Instant::now();
        let grid = *self.grid();
        let following = self.iteration + 1;
        let largest = |from: &[DVec2], to: &[DVec2]| {
            from.iter()
                .zip(to)
                .map(|(&p, &q)| (q - p).length())
                .fold(0.0f64, f64::max)
        };
        let (next, max_step, sums) = match next {
            Some(next) => {
                let sums = self.evaluate_at(&next, following)?;
                self.evaluations += 1;
                let max_step = largest(&self.positions, &next);
                (next, max_step, sums)
            }
            None => {
                let control = self.scenario.file.control.clone();
                let formation = self.scenario.file.formation.as_ref();
                let targets = covgrid::control::next_positions(
                    &control,
                    formation,
                    &self.positions,
                    &self.sums,
                );
                let positions = self.positions.clone();
                let step = |omega: f64| -> (Vec<DVec2>, f64) {
                    let mut max_step = 0.0f64;
                    let next: Vec<DVec2> = positions
                        .iter()
                        .zip(&targets)
                        .map(|(&p, &t)| {
                            let target = p + omega * (t - p);
                            let limited = covgrid::control::limit_speed(
                                control.max_speed,
                                p,
                                target,
                                grid.unit(),
                            );
                            let q = grid.snapped(limited);
                            max_step = max_step.max((q - p).length());
                            q
                        })
                        .collect();
                    (next, max_step)
                };
                let (mut next, mut max_step) = step(self.relaxation.omega);
                let mut sums = self.evaluate_at(&next, following)?;
                self.evaluations += 1;
                let cost = total(&self.sums);
                let mass = self.sums.iter().map(|s| s.mass).sum::<f64>();
                let slack = simulation::rounding(mass, cost, self.sums.len(), grid.unit());
                if self.relaxation.rejects(total(&sums), cost, slack) {
                    (next, max_step) = step(1.0);
                    sums = self.evaluate_at(&next, following)?;
                    self.evaluations += 1;
                }
                (next, max_step, sums)
            }
        };
        self.positions = next;
        self.sums = sums;
        self.iteration = following;
        self.stopped = Stopped::Iterations;
        self.push_record(max_step);
        self.seconds += start.elapsed().as_secs_f64();
        Ok(max_step)
    }

    /// `simulate_until` from the current state for at most `iterations` iterations,
    /// reported to `observer` (with iterations counted from 0) and recorded.
    fn run(
        &mut self,
        iterations: u32,
        observer: &mut (dyn Observer + Send),
        interrupt: &AtomicBool,
    ) -> PyResult<RunResult> {
        let start = Instant::now();
        let mut scenario = self.scenario.clone();
        scenario.positions = self.positions.clone();
        scenario.file.control.iterations = iterations;
        let mut rec = Recorder::default();
        let offset = self.iteration;
        let dt = scenario.file.control.dt;
        let mut shifted = Shifted {
            inner: self.backend.as_mut(),
            offset,
            dt,
        };
        let result = {
            let mut both = Both(&mut rec, &mut Forward(observer));
            in_pool(self.pool.as_ref(), || {
                simulation::simulate_until(&scenario, &mut shifted, &mut both, interrupt)
            })
        }
        .map_err(to_py)?;
        // The first state reported is the current one, recorded already.
        if self.record {
            for (k, positions) in rec.positions.into_iter().enumerate().skip(1) {
                self.history.push(Record {
                    iteration: offset + k as u32,
                    cost: rec.costs[k],
                    max_step: rec.steps[k],
                    positions,
                });
            }
        }
        self.iteration = offset + result.iterations;
        self.evaluations += result.evaluations - 1;
        self.positions = result.positions.clone();
        self.sums = result.sums.clone();
        self.relaxation = Relaxation::for_law(self.scenario.file.control.law);
        self.stopped = result.stopped;
        self.seconds += start.elapsed().as_secs_f64();
        Ok(result)
    }

    fn owners(&mut self) -> PyResult<Vec<u32>> {
        let backend = self.backend.as_mut();
        in_pool(self.pool.as_ref(), || backend.owners()).map_err(to_py)
    }

    /// The positions as a vehicle list, each inside the closed domain, snapped.
    fn checked(&self, flat: &[f64]) -> PyResult<Vec<DVec2>> {
        let n = self.positions.len();
        if flat.len() != 2 * n {
            return Err(PyValueError::new_err(format!(
                "positions: expected an array of shape ({n}, 2), got {} values",
                flat.len()
            )));
        }
        let problem = &self.scenario.problem;
        flat.chunks_exact(2)
            .enumerate()
            .map(|(k, c)| {
                let p = DVec2::new(c[0], c[1]);
                let at = || {
                    format!(
                        "vehicle {k} at ({}, {})",
                        covgrid::error::number(p.x),
                        covgrid::error::number(p.y)
                    )
                };
                if !p.is_finite() {
                    return Err(PyValueError::new_err(format!(
                        "positions: {} is not finite",
                        at()
                    )));
                }
                match problem.locate(p) {
                    Placement::Inside => Ok(problem.grid.snapped(p)),
                    Placement::Outside => Err(PyValueError::new_err(format!(
                        "positions: {} is outside the domain",
                        at()
                    ))),
                    Placement::InObstacle(o) => Err(PyValueError::new_err(format!(
                        "positions: {} is inside obstacle {o}",
                        at()
                    ))),
                }
            })
            .collect()
    }
}

/// An observer behind a `&mut dyn` (so that `Both` can hold it).
struct Forward<'a>(&'a mut (dyn Observer + Send));

impl Observer for Forward<'_> {
    fn iteration(&mut self, s: &IterationState, b: &mut dyn Backend) -> covgrid::Result<()> {
        self.0.iteration(s, b)
    }
}

/// A simulation of one scenario, stepped from Python.
#[pyclass(frozen, module = "covgrid")]
struct Simulation {
    state: Mutex<State>,
    notice: Option<String>,
    n: usize,
}

impl Simulation {
    /// Runs `f` on the state with the GIL released.
    fn with<R: Send>(&self, py: Python<'_>, f: impl FnOnce(&mut State) -> R + Send) -> R {
        py.detach(|| {
            let mut state = self.state.lock().unwrap_or_else(|p| p.into_inner());
            f(&mut state)
        })
    }
}

fn flat_points(array: &PyArrayLike2<'_, f64, AllowTypeChange>) -> Vec<f64> {
    array.as_array().iter().copied().collect()
}

fn shape_error(got: &[usize], n: usize) -> PyErr {
    PyValueError::new_err(format!(
        "positions: expected an array of shape ({n}, 2), got shape {got:?}"
    ))
}

#[pymethods]
impl Simulation {
    /// `backend`: "auto" (a real GPU when one exists, else the CPU), "cpu" or "gpu";
    /// `threads`: CPU threads for this simulation (default: rayon's global pool, all
    /// cores); `record`: keep every state (16 bytes per vehicle per iteration) for `save`
    /// and the trails of `render_frame`.
    #[new]
    #[pyo3(signature = (scenario, backend = "auto", threads = None, record = true))]
    fn new(
        py: Python<'_>,
        scenario: &Bound<'_, PyAny>,
        backend: &str,
        threads: Option<usize>,
        record: bool,
    ) -> PyResult<Self> {
        let scenario = scenario_arg(py, scenario)?;
        let choice = backend_choice(backend)?;
        let pool = pool(threads)?;
        let n = scenario.positions.len();
        let (state, notice) = py.detach(|| -> PyResult<(State, Option<String>)> {
            let start = Instant::now();
            let (backend, notice) = in_pool(pool.as_ref(), || {
                backend::create(choice, &scenario.problem, n)
            })
            .map_err(to_py)?;
            let relaxation = Relaxation::for_law(scenario.file.control.law);
            let mut state = State {
                positions: scenario.positions.clone(),
                scenario,
                backend,
                pool,
                sums: Vec::new(),
                iteration: 0,
                evaluations: 1,
                relaxation,
                record,
                history: Vec::new(),
                seconds: 0.0,
                stopped: Stopped::Iterations,
            };
            let positions = state.positions.clone();
            state.sums = state.evaluate_at(&positions, 0)?;
            state.push_record(0.0);
            state.seconds = start.elapsed().as_secs_f64();
            Ok((state, notice))
        })?;
        Ok(Simulation {
            state: Mutex::new(state),
            notice,
            n,
        })
    }

    /// Applies the scenario's control law once (or, with `positions`, moves the vehicles
    /// there: an `(n, 2)` array, snapped and checked like the setter) and evaluates the new
    /// state at the next iteration's time. Returns the largest step.
    #[pyo3(signature = (positions = None))]
    fn step(
        &self,
        py: Python<'_>,
        positions: Option<PyArrayLike2<'_, f64, AllowTypeChange>>,
    ) -> PyResult<f64> {
        let flat = match &positions {
            Some(a) if a.shape() != [self.n, 2] => return Err(shape_error(a.shape(), self.n)),
            Some(a) => Some(flat_points(a)),
            None => None,
        };
        drop(positions);
        self.with(py, |s| {
            let next = flat.map(|f| s.checked(&f)).transpose()?;
            s.step(next)
        })
    }

    /// Runs `simulate_until` from the current state for at most `iterations` iterations
    /// (default: the scenario's `control.iterations`), stopping at the tolerance or the
    /// lattice's resolution as `covgrid run` does; from iteration 0 its numbers are the
    /// CLI's bit for bit. Relaxed Lloyd's ω starts again at 1.
    #[pyo3(signature = (iterations = None))]
    fn run(&self, py: Python<'_>, iterations: Option<u32>) -> PyResult<Run> {
        let (result, rec) = self.with(py, |s| -> PyResult<_> {
            let iterations = iterations.unwrap_or(s.scenario.file.control.iterations);
            let mut rec = Recorder::default();
            let interrupt = AtomicBool::new(false);
            let result = {
                let mut watch = Watch(&mut rec, &interrupt);
                s.run(iterations, &mut watch, &interrupt)?
            };
            Ok((result, rec))
        })?;
        let (run, signal) = rec.into_run(py, &result, None);
        match signal {
            Some(e) => Err(e),
            None => Ok(run),
        }
    }

    /// The current state's per-vehicle results (computed when the state was reached; no
    /// grid is evaluated again).
    fn evaluate(&self, py: Python<'_>) -> Evaluation {
        let sums = self.with(py, |s| s.sums.clone());
        evaluation(py, &sums)
    }

    /// The current positions, an `(n, 2)` float64 array (a copy). Setting it moves the
    /// vehicles (same iteration and time): each is snapped to the lattice and must lie in
    /// the closed domain, else ValueError naming the vehicle.
    #[getter]
    fn get_positions<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let p = self.with(py, |s| s.positions.clone());
        points(py, &p)
    }

    #[setter]
    fn set_positions(
        &self,
        py: Python<'_>,
        positions: PyArrayLike2<'_, f64, AllowTypeChange>,
    ) -> PyResult<()> {
        if positions.shape() != [self.n, 2] {
            return Err(shape_error(positions.shape(), self.n));
        }
        let flat = flat_points(&positions);
        drop(positions);
        self.with(py, |s| -> PyResult<()> {
            let start = Instant::now();
            let next = s.checked(&flat)?;
            let sums = s.evaluate_at(&next, s.iteration)?;
            s.evaluations += 1;
            s.positions = next;
            s.sums = sums;
            if s.record {
                let previous = s.history.len().checked_sub(2).map(|k| &s.history[k]);
                let max_step = previous.map_or(0.0, |r| {
                    r.positions
                        .iter()
                        .zip(&s.positions)
                        .map(|(&p, &q)| (q - p).length())
                        .fold(0.0f64, f64::max)
                });
                s.history.pop();
                s.push_record(max_step);
            }
            s.seconds += start.elapsed().as_secs_f64();
            Ok(())
        })
    }

    /// The owner of every cell of the current state: a `(height, width)` int32 array,
    /// row j holding the cells whose centres are at y = origin_y + (j + ½)·cell_size;
    /// −1 outside the domain.
    fn owners<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<i32>>> {
        let (owners, w, h) = self.with(py, |s| -> PyResult<_> {
            let g = *s.grid();
            Ok((s.owners()?, g.width as usize, g.height as usize))
        })?;
        let ints: Vec<i32> = owners
            .iter()
            .map(|&o| if o == OUTSIDE { -1 } else { o as i32 })
            .collect();
        Ok(Array2::from_shape_vec((h, w), ints)
            .expect("height x width")
            .into_pyarray(py))
    }

    /// φ at every cell centre at the current time, as the backends evaluate it (`f32`), in
    /// the density's units: a `(height, width)` float32 array (cells outside the domain
    /// included).
    fn density<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        let (values, w, h) = self.with(py, |s| {
            let problem = &s.scenario.problem;
            let g = problem.grid;
            let mut params = problem.params(s.positions.len() as u32);
            params.time = (f64::from(s.iteration) * s.scenario.file.control.dt) as f32;
            let bound = problem.density.bound as f32;
            let values: Vec<f32> = in_pool(s.pool.as_ref(), || {
                use rayon::prelude::*;
                (0..g.height)
                    .into_par_iter()
                    .flat_map_iter(|j| {
                        let params = &params;
                        (0..g.width).map(move |i| {
                            covgrid::density::density_at(params, &problem.density, i, j) * bound
                        })
                    })
                    .collect()
            });
            (values, g.width as usize, g.height as usize)
        });
        Array2::from_shape_vec((h, w), values)
            .expect("height x width")
            .into_pyarray(py)
    }

    /// Each vehicle's Voronoi neighbours (sorted lists): vehicles whose cells share an
    /// edge with its own, in the current state.
    fn neighbors(&self, py: Python<'_>) -> PyResult<Vec<Vec<u32>>> {
        self.with(py, |s| -> PyResult<_> {
            let owners = s.owners()?;
            let w = s.grid().width as usize;
            Ok(covgrid::neighbors::neighbors(&owners, w, s.positions.len()))
        })
    }

    /// Writes `out_dir` as `covgrid run` does: cost.csv, trajectory.csv, scenario.toml and
    /// summary.json for the states so far (from iteration 0), then the figures (paths,
    /// initial, final, cost, density, as `covgrid render` draws them). Frames are drawn
    /// only by `covgrid.run`. Needs `record=True`.
    fn save(&self, py: Python<'_>, out_dir: PathBuf) -> PyResult<()> {
        self.with(py, |s| -> PyResult<()> {
            if !s.record || s.history.first().map(|r| r.iteration) != Some(0) {
                return Err(PyRuntimeError::new_err(
                    "save needs the states from iteration 0 (Simulation(..., record=True))",
                ));
            }
            covgrid::output::remove_stale_summary(&out_dir).map_err(to_py)?;
            let mut writer = RunWriter::create(&out_dir).map_err(to_py)?;
            writer.write_scenario(&s.scenario).map_err(to_py)?;
            for r in &s.history {
                let state = IterationState {
                    iteration: r.iteration,
                    positions: &r.positions,
                    sums: &[],
                    cost: r.cost,
                    max_step: r.max_step,
                };
                writer
                    .iteration(&state, s.backend.as_mut())
                    .map_err(to_py)?;
            }
            let result = RunResult {
                iterations: s.iteration,
                evaluations: s.evaluations,
                converged: matches!(s.stopped, Stopped::Tolerance | Stopped::Lattice),
                stopped: s.stopped,
                final_cost: total(&s.sums),
                positions: s.positions.clone(),
                sums: s.sums.clone(),
            };
            let (scenario, backend, pool) = (&s.scenario, s.backend.as_mut(), s.pool.as_ref());
            let seconds = s.seconds;
            in_pool(pool, || -> covgrid::Result<()> {
                writer.finish(scenario, backend, &result, seconds)?;
                covgrid::render::redraw(&out_dir)
            })
            .map_err(to_py)
        })
    }

    /// Writes one PNG frame of the current state (heat map, tinted Voronoi cells,
    /// trajectories so far, centroids, caption) as `[output]` frames look; `size`: pixels
    /// on the longer side (default `output.frame_size`).
    #[pyo3(signature = (path, size = None))]
    fn render_frame(&self, py: Python<'_>, path: PathBuf, size: Option<u32>) -> PyResult<()> {
        self.with(py, |s| -> PyResult<()> {
            let size = size.unwrap_or(s.scenario.file.output.frame_size);
            if !scenario::FRAME_SIZE_RANGE.contains(&size) {
                return Err(PyValueError::new_err(format!(
                    "size: must be {} to {}, got {size}",
                    scenario::FRAME_SIZE_RANGE.start(),
                    scenario::FRAME_SIZE_RANGE.end()
                )));
            }
            let owners = s.owners()?;
            let problem = &s.scenario.problem;
            let output = &s.scenario.file.output;
            let time = f64::from(s.iteration) * s.scenario.file.control.dt;
            let renderer = FrameRenderer::new(Backdrop::at_time(
                problem,
                size,
                output.colormap_scale,
                &owners,
                time,
            ));
            let mut trails = vec![Vec::new(); s.positions.len()];
            for r in &s.history {
                for (trail, &p) in trails.iter_mut().zip(&r.positions) {
                    trail.push(p);
                }
            }
            let snapshot = Snapshot {
                iteration: s.iteration,
                cost: total(&s.sums),
                owners,
                positions: s.positions.clone(),
                centroids: s.sums.iter().map(|v| v.centroid).collect(),
            };
            let caption = snapshot.caption("", renderer.view());
            let pixmap = renderer.render(&snapshot, &trails, &caption);
            covgrid::render::write_png(&path, &pixmap).map_err(to_py)
        })
    }

    /// Whether each point of an `(m, 2)` array lies in the closed domain (inside the
    /// boundary, outside every obstacle, edges included), decided on the lattice as
    /// positions are: a `(m,)` bool array. Lets a controller keep moves valid.
    fn inside<'py>(
        &self,
        py: Python<'py>,
        points: PyArrayLike2<'_, f64, AllowTypeChange>,
    ) -> PyResult<Bound<'py, PyArray1<bool>>> {
        if points.shape()[1] != 2 {
            return Err(PyValueError::new_err(format!(
                "points: expected an array of shape (m, 2), got shape {:?}",
                points.shape()
            )));
        }
        let flat = flat_points(&points);
        drop(points);
        let inside = self.with(py, |s| {
            flat.chunks_exact(2)
                .map(|c| {
                    let p = DVec2::new(c[0], c[1]);
                    p.is_finite() && s.scenario.problem.locate(p) == Placement::Inside
                })
                .collect::<Vec<bool>>()
        });
        Ok(Array1::from(inside).into_pyarray(py))
    }

    /// Iterations performed (0 at the start).
    #[getter]
    fn iteration(&self, py: Python<'_>) -> u32 {
        self.with(py, |s| s.iteration)
    }

    /// The current time t = iteration × dt (what a time-varying density sees).
    #[getter]
    fn time(&self, py: Python<'_>) -> f64 {
        self.with(py, |s| f64::from(s.iteration) * s.scenario.file.control.dt)
    }

    /// The number of vehicles.
    fn __len__(&self) -> usize {
        self.n
    }

    /// What runs the work (`cpu (2 threads)`, `gpu: ...`).
    #[getter]
    fn backend(&self, py: Python<'_>) -> String {
        self.with(py, |s| s.backend.name())
    }

    /// What `backend="auto"` chose and why, or None.
    #[getter]
    fn notice(&self) -> Option<String> {
        self.notice.clone()
    }

    /// The scenario simulated.
    #[getter]
    fn scenario(&self, py: Python<'_>) -> Scenario {
        let inner = self.with(py, |s| s.scenario.clone());
        Scenario { inner }
    }

    /// The grid's (height, width) in cells.
    #[getter]
    fn shape(&self, py: Python<'_>) -> (u32, u32) {
        self.with(py, |s| (s.grid().height, s.grid().width))
    }

    /// The side of a cell, h.
    #[getter]
    fn cell_size(&self, py: Python<'_>) -> f64 {
        self.with(py, |s| s.grid().cell_size)
    }

    /// The grid's lower-left corner (x, y).
    #[getter]
    fn origin(&self, py: Python<'_>) -> (f64, f64) {
        self.with(py, |s| (s.grid().origin.x, s.grid().origin.y))
    }

    /// Cells whose centre is in the domain.
    #[getter]
    fn cells_inside(&self, py: Python<'_>) -> u64 {
        self.with(py, |s| s.backend.cells_inside())
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        self.with(py, |s| {
            format!(
                "Simulation(scenario={:?}, vehicles={}, iteration={}, backend={:?})",
                s.scenario.file.name,
                s.positions.len(),
                s.iteration,
                s.backend.name()
            )
        })
    }
}

/// A recorder that also stops the run at a pending Python signal (Ctrl-C), checked once
/// per iteration with the GIL taken for that moment: the run then ends as interrupted at
/// the end of the iteration, and the signal's exception is raised once the results are in
/// place.
struct Watch<'a>(&'a mut Recorder, &'a AtomicBool);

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
}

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
        None => scenario::default_scenario(),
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
