//! The `Simulation` class: one backend and the current state ([`State`]), stepped or run
//! from Python with the GIL released, and the adapters its runs use ([`Shifted`] time,
//! [`Both`] observers in turn, [`Forward`]).

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::Mutex;
use std::time::Instant;

use glam::DVec2;
use numpy::ndarray::{Array1, Array2};
use numpy::{
    AllowTypeChange, IntoPyArray, PyArray1, PyArray2, PyArrayLike2, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

use covgrid::backend::interface::{Start, Ticket, ValueSlots};
use covgrid::backend::{self, Backend, CellIntegrals, DeviceLaw, FixedCellSums, Moved};
use covgrid::grid::LatticePoint;
use covgrid::output::RunWriter;
use covgrid::problem::SumValues;
use covgrid::render::{Backdrop, FrameRenderer, Snapshot};
use covgrid::scenario::{self, Placement};
use covgrid::shader_data::OUTSIDE;
use covgrid::simulation::{
    self, Detail, IterationState, Need, Observer, Relaxation, RunResult, Stopped,
};

use crate::errors::to_py;
use crate::options::{backend_choice, in_pool, pool};
use crate::results::{evaluation, total, Evaluation, Recorder, Run, Watch};
use crate::scenario::{points, scenario_arg, Scenario};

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
        let t = self.shifted(time);
        self.inner.set_time(t)
    }
    fn evaluate(&mut self, positions: &[LatticePoint]) -> covgrid::Result<Vec<FixedCellSums>> {
        self.inner.evaluate(positions)
    }
    fn evaluate_values(
        &mut self,
        positions: &[LatticePoint],
    ) -> covgrid::Result<Option<Vec<SumValues>>> {
        self.inner.evaluate_values(positions)
    }
    fn device_update(&self) -> Result<(), String> {
        self.inner.device_update()
    }
    fn evaluate_and_update(
        &mut self,
        positions: &[LatticePoint],
        law: DeviceLaw,
    ) -> covgrid::Result<(Vec<SumValues>, Moved)> {
        self.inner.evaluate_and_update(positions, law)
    }
    fn evaluate_and_update_batch(
        &mut self,
        positions: &[LatticePoint],
        law: DeviceLaw,
        times: &[f64],
        full: &[bool],
    ) -> covgrid::Result<ValueSlots> {
        let times: Vec<f64> = times.iter().map(|&t| self.shifted(t)).collect();
        self.inner
            .evaluate_and_update_batch(positions, law, &times, full)
    }
    fn runs_ahead(&self) -> bool {
        self.inner.runs_ahead()
    }
    fn submit_batch(
        &mut self,
        start: Start,
        law: DeviceLaw,
        times: &[f64],
        full: &[bool],
    ) -> covgrid::Result<Ticket> {
        let times: Vec<f64> = times.iter().map(|&t| self.shifted(t)).collect();
        self.inner.submit_batch(start, law, &times, full)
    }
    fn collect_batch(
        &mut self,
        ticket: Ticket,
        start: &[LatticePoint],
    ) -> covgrid::Result<ValueSlots> {
        self.inner.collect_batch(ticket, start)
    }
    fn discard_batch(&mut self, ticket: Ticket) {
        self.inner.discard_batch(ticket)
    }
    fn traffic(&self) -> Option<covgrid::gpu::Traffic> {
        self.inner.traffic()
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

impl Shifted<'_> {
    /// The inner backend's time for the loop's `time`.
    fn shifted(&self, time: f64) -> f64 {
        if self.offset == 0 {
            time
        } else {
            ((time / self.dt).round() + f64::from(self.offset)) * self.dt
        }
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
                let mass = covgrid::backend::status::totals(&self.sums).1;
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
    fn need(&self, iteration: u32) -> Need {
        self.0.need(iteration)
    }
}

/// A simulation of one scenario, stepped from Python.
#[pyclass(frozen, module = "covgrid")]
pub(crate) struct Simulation {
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
                    detail: Some(Detail {
                        positions: &r.positions,
                        sums: &[],
                    }),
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
                update: simulation::update_mode(&s.scenario, s.backend.as_ref()).map_err(to_py)?,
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

/// Two observers in turn.
struct Both<'a, A: Observer, B: Observer>(&'a mut A, &'a mut B);

impl<A: Observer, B: Observer> Observer for Both<'_, A, B> {
    fn iteration(&mut self, s: &IterationState, b: &mut dyn Backend) -> covgrid::Result<()> {
        self.0.iteration(s, b)?;
        self.1.iteration(s, b)
    }
    fn need(&self, iteration: u32) -> Need {
        self.0.need(iteration).max(self.1.need(iteration))
    }
}
