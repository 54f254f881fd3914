//! The control loop: evaluate, update, record, until converged or out of iterations.
//!
//! # How one iteration flows
//! 1. The backend assigns cells and reduces per-vehicle sums for the current lattice
//!    positions at time t = k·dt (`Backend::set_time`, `Backend::evaluate`; on the GPU only
//!    the per-vehicle sums come back).
//! 2. The sums become world-unit masses, centroids, costs and gradients
//!    (`Problem::vehicle_sums`), and the total cost H is their sum.
//! 3. The observer records iteration k (cost, largest step, positions).
//! 4. Each vehicle moves by the control law (with the formation penalty, `control.rs`),
//!    limited to `max_speed`, then is clamped to the grid's box and snapped to the lattice;
//!    the largest move is the step that decides convergence.
//!
//! Iteration 0 is the initial state. The final state is evaluated once more, so the
//! summary's masses and centroids belong to the final positions.
//!
//! [`simulate_until`] also reads an interruption flag once per iteration, after the
//! observer has recorded it: when set, the run ends there ([`Stopped::Interrupted`]).

use std::sync::atomic::{AtomicBool, Ordering};

use glam::DVec2;

use crate::backend::{Backend, VehicleSums};
use crate::control::{limit_speed, next_positions};
use crate::grid::LatticePoint;
use crate::scenario::{Law, Scenario};
use crate::Result;

/// What the loop reports after each evaluation.
pub struct IterationState<'a> {
    /// 0 for the initial state.
    pub iteration: u32,
    pub positions: &'a [DVec2],
    pub sums: &'a [VehicleSums],
    /// Total cost H.
    pub cost: f64,
    /// Largest step that led to this state (0 at iteration 0).
    pub max_step: f64,
}

/// Receives every iteration (outputs, progress, frames).
pub trait Observer {
    fn iteration(&mut self, state: &IterationState, backend: &mut dyn Backend) -> Result<()>;
}

/// A no-op observer.
impl Observer for () {
    fn iteration(&mut self, _: &IterationState, _: &mut dyn Backend) -> Result<()> {
        Ok(())
    }
}

/// The outcome of a run.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// Iterations performed (updates applied).
    pub iterations: u32,
    /// Backend evaluations (iterations + 1, plus each over-relaxed step taken back).
    pub evaluations: u32,
    /// Whether the largest step fell below the tolerance.
    pub converged: bool,
    /// Why the run ended.
    pub stopped: Stopped,
    pub final_cost: f64,
    pub positions: Vec<DVec2>,
    pub sums: Vec<VehicleSums>,
}

/// Why a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Stopped {
    /// The largest step fell below `control.tolerance`.
    Tolerance,
    /// `control.iterations` ran out.
    Iterations,
    /// Positions stopped changing at the lattice's resolution (a cycle).
    Lattice,
    /// SIGINT or SIGTERM.
    Interrupted,
}

/// Adaptive over-relaxation of Lloyd's step (`law = "relaxed-lloyd"`).
///
/// Each step moves `p + ω·gain·(C − p)`. ω starts at 1 and grows by 0.05 per accepted step
/// up to 1.6; a step that raises H is taken back and replaced by the plain Lloyd step
/// (ω = 1, which never raises H beyond the discretization), and ω halves its excess over 1.
/// Plain laws keep ω = 1 and never reject. The constants were chosen on the examples
/// (docs/PERFORMANCE.md): larger ω makes the fast-decaying modes oscillate, and ω = 1.8
/// fixed ended in a worse local minimum on paper-fig2.
struct Relaxation {
    omega: f64,
    adaptive: bool,
}

impl Relaxation {
    const START: f64 = 1.0;
    const MAX: f64 = 1.6;

    fn for_law(law: Law) -> Self {
        let adaptive = law == Law::RelaxedLloyd;
        Relaxation {
            omega: if adaptive { Self::START } else { 1.0 },
            adaptive,
        }
    }

    /// Whether a step that led from cost `before` to `after` is taken back (and adapts ω).
    fn rejects(&mut self, after: f64, before: f64) -> bool {
        if !self.adaptive {
            return false;
        }
        if after <= before {
            self.omega = (self.omega + 0.05).min(Self::MAX);
            false
        } else {
            self.omega = (1.0 + (self.omega - 1.0) * 0.5).max(1.0);
            true
        }
    }
}

/// Runs `scenario` on `backend`, reporting each iteration to `observer`.
pub fn simulate(
    scenario: &Scenario,
    backend: &mut dyn Backend,
    observer: &mut dyn Observer,
) -> Result<RunResult> {
    simulate_until(scenario, backend, observer, &AtomicBool::new(false))
}

/// [`simulate`], ending early at the end of the first iteration (the initial state
/// included) after which `interrupt` is set: the result then has `converged` false and
/// [`Stopped::Interrupted`], and the observer has seen every iteration it counts.
pub fn simulate_until(
    scenario: &Scenario,
    backend: &mut dyn Backend,
    observer: &mut dyn Observer,
    interrupt: &AtomicBool,
) -> Result<RunResult> {
    let problem = &scenario.problem;
    let grid = &problem.grid;
    let control = &scenario.file.control;
    let mut positions = scenario.positions.clone();
    let lattice: Vec<LatticePoint> = positions.iter().map(|&p| grid.snap(p)).collect();
    let evaluate = |backend: &mut dyn Backend,
                    lattice: &[LatticePoint],
                    iteration: u32|
     -> Result<Vec<VehicleSums>> {
        backend.set_time(f64::from(iteration) * control.dt);
        crate::backend::evaluate(backend, problem, lattice)
    };
    let total = |sums: &[VehicleSums]| sums.iter().map(|s| s.cost).sum::<f64>();
    let mut sums = evaluate(backend, &lattice, 0)?;
    let mut cost = total(&sums);
    observer.iteration(
        &IterationState {
            iteration: 0,
            positions: &positions,
            sums: &sums,
            cost,
            max_step: 0.0,
        },
        backend,
    )?;
    let mut converged = false;
    let mut stopped = Stopped::Iterations;
    let mut iterations = 0;
    let mut evaluations = 1;
    let mut relaxation = Relaxation::for_law(control.law);
    loop {
        if interrupt.load(Ordering::Relaxed) {
            stopped = Stopped::Interrupted;
            break;
        }
        if iterations >= control.iterations {
            break;
        }
        // One update with the current over-relaxation factor ω (1 for plain laws): the
        // law's targets (with the formation step), moved ω times as far, speed-limited.
        let formation = scenario.file.formation.as_ref();
        let targets = next_positions(control, formation, &positions, &sums);
        let step = |omega: f64| -> (Vec<DVec2>, f64) {
            let mut max_step = 0.0f64;
            let next: Vec<DVec2> = positions
                .iter()
                .zip(&targets)
                .map(|(&p, &t)| {
                    let target = p + omega * (t - p);
                    let q = grid.snapped(limit_speed(control.max_speed, p, target, grid.unit()));
                    max_step = max_step.max((q - p).length());
                    q
                })
                .collect();
            (next, max_step)
        };
        let (mut next, mut max_step) = step(relaxation.omega);
        let mut next_lattice: Vec<LatticePoint> = next.iter().map(|&p| grid.snap(p)).collect();
        let mut next_sums = evaluate(backend, &next_lattice, iterations + 1)?;
        evaluations += 1;
        if relaxation.rejects(total(&next_sums), cost) {
            // The over-relaxed step raised H: take the plain Lloyd step instead.
            (next, max_step) = step(1.0);
            next_lattice = next.iter().map(|&p| grid.snap(p)).collect();
            next_sums = evaluate(backend, &next_lattice, iterations + 1)?;
            evaluations += 1;
        }
        (positions, sums) = (next, next_sums);
        iterations += 1;
        cost = total(&sums);
        observer.iteration(
            &IterationState {
                iteration: iterations,
                positions: &positions,
                sums: &sums,
                cost,
                max_step,
            },
            backend,
        )?;
        if max_step < control.tolerance {
            converged = true;
            stopped = Stopped::Tolerance;
            break;
        }
    }
    Ok(RunResult {
        iterations,
        evaluations,
        converged,
        stopped,
        final_cost: cost,
        positions,
        sums,
    })
}
