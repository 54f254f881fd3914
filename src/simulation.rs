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

use glam::DVec2;

use crate::backend::{Backend, VehicleSums};
use crate::control::{limit_speed, next_positions};
use crate::grid::LatticePoint;
use crate::scenario::Scenario;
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
    /// Whether the largest step fell below the tolerance.
    pub converged: bool,
    pub final_cost: f64,
    pub positions: Vec<DVec2>,
    pub sums: Vec<VehicleSums>,
}

/// Runs `scenario` on `backend`, reporting each iteration to `observer`.
pub fn simulate(
    scenario: &Scenario,
    backend: &mut dyn Backend,
    observer: &mut dyn Observer,
) -> Result<RunResult> {
    let problem = &scenario.problem;
    let grid = &problem.grid;
    let control = &scenario.file.control;
    let mut positions = scenario.positions.clone();
    let mut lattice: Vec<LatticePoint> = positions.iter().map(|&p| grid.snap(p)).collect();
    let evaluate = |backend: &mut dyn Backend,
                    lattice: &[LatticePoint],
                    iteration: u32|
     -> Result<Vec<VehicleSums>> {
        backend.set_time(f64::from(iteration) * control.dt);
        let fixed = backend.evaluate(lattice)?;
        Ok(fixed
            .iter()
            .zip(lattice)
            .map(|(f, &p)| problem.vehicle_sums(f, p))
            .collect())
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
    let mut iterations = 0;
    while iterations < control.iterations {
        let mut max_step = 0.0f64;
        let formation = scenario.file.formation.as_ref();
        let targets = next_positions(control, formation, &positions, &sums);
        for (k, p) in positions.iter_mut().enumerate() {
            let target = limit_speed(control.max_speed, *p, targets[k], grid.unit());
            let next = grid.snapped(target);
            max_step = max_step.max((next - *p).length());
            *p = next;
            lattice[k] = grid.snap(next);
        }
        iterations += 1;
        sums = evaluate(backend, &lattice, iterations)?;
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
            break;
        }
    }
    Ok(RunResult {
        iterations,
        converged,
        final_cost: cost,
        positions,
        sums,
    })
}
