//! The control loop: evaluate, update, record, until converged or out of iterations.
//!
//! # How one iteration flows
//! 1. The backend assigns cells and reduces per-vehicle sums for the current lattice
//!    positions at time t = k·dt (`Backend::set_time`, `Backend::evaluate`; on the GPU only
//!    the per-vehicle sums come back).
//! 2. The sums become world-unit masses, centroids, costs and gradients
//!    (`Problem::integrals`), and the total cost H is their sum in a fixed shape
//!    (`backend::status::total`: 256 chunks in index order, then a pairwise tree), the
//!    same bits on every backend and on the device.
//! 3. The observer records iteration k (cost, largest step, positions).
//! 4. Each vehicle moves by the control law (with the formation penalty, `control.rs`),
//!    limited to `max_speed`, then is clamped to the grid's box and snapped to the lattice;
//!    the largest move is the step that decides convergence.
//!
//! # Where the update runs ([`UpdateMode`], [`update_mode`])
//! Where the backend can (the GPU with `f64` and 64-bit integers) and the law allows it
//! (plain Lloyd or the gradient law: no formation, no speed limit, not relaxed-Lloyd's
//! accept test, which compares H on the CPU), step 4 runs on the device in the submission
//! that evaluates the iteration (`backend::cell_integrals_and_moves`): the evaluation of
//! iteration k brings back its sums and the next lattice positions and steps together,
//! what `targets` and `step` give on the CPU (`gpu/update.rs`; bit for bit in
//! `tests/gpu_update.rs` and `tests/gpuresident.rs`), so the loop, its stop rules and its
//! outputs are the same either way. One submission covers up to k iterations
//! ([`UpdateMode::Device`]'s `iterations_per_submission`, [`DEFAULT_BATCH`] unless
//! [`DEVICE_BATCH_VAR`] says otherwise): the device moves the vehicles where the next
//! iteration's passes read them, and one read-back brings every iteration's sums and moves
//! (`gpu/batch.rs`). The loop takes them one at a time (`Evaluations`) and runs its
//! observers and stop rules on each as with one iteration per submission. Each observer
//! says what it reads of an iteration ([`Observer::need`]: [`Need::Status`], the cost and
//! largest step; [`Need::Sums`], also the positions and sums; [`Need::Backend`], also the
//! backend's owner grid, a frame): a batch brings back every slot's status (the totals of
//! cost and mass, the largest step and a hash of the lattice positions, computed on the
//! device, `backend::status`), the positions and sums only of the slots whose observers
//! read them and of the run's last iteration, and the positions the last slot moved to,
//! where the next batch starts; it ends at an iteration that needs the backend and at
//! the last iteration. After a stop inside a batch the rest is dropped; a stop at an
//! iteration whose positions did not come back runs its batch again up to it (the same
//! bits) to have them; the final state is then evaluated once more, so that the backend
//! holds it. On a backend that runs ahead (`Backend::runs_ahead`: the GPU), the batches
//! are double-buffered: batch b + 1 (its length and slots in full planned from
//! [`Observer::need`] of its iterations) is submitted from the positions b leaves on the
//! device before b is collected, so the device runs it while the loop waits for and
//! replays b; not past an iteration that needs the backend nor past the run's last. A
//! stop, an interrupt or an error inside b discards b + 1 unread (its errors included)
//! before the final state's evaluation, which uploads the loop's positions. Elsewhere
//! the CPU updates the vehicles after the evaluation's round trip, and the mode says why.
//!
//! Iteration 0 is the initial state. The final state is evaluated once more, so the
//! summary's masses and centroids belong to the final positions.
//!
//! # When a run stops ([`Stopped`])
//! - `tolerance`: the largest step is below `control.tolerance`. Steps are lengths of
//!   lattice vectors, so a tolerance at or below the pitch u = h/65536 means "no vehicle
//!   moved".
//! - `lattice`: positions stopped changing at the lattice's resolution. A law whose fixed
//!   point lies between lattice points can step back and forth without end: an over-relaxed
//!   step and the snap can make a 2-cycle of two-pitch steps with H equal to the last bit.
//!   The loop keeps a 128-bit hash of each iteration's lattice positions
//!   (`backend::status::lattice_hash`, the same bits on the device) for the last
//!   [`CYCLE_WINDOW`] iterations; a hash equal to one of those closes a cycle, if every
//!   step since was at most [`LATTICE_STEPS`]
//!   pitches. Longer cycles end too: [`CYCLE_WINDOW`] iterations of such small steps must
//!   lower H by more than [`rounding`] (over a whole cycle H returns to its value, so some
//!   window of the cycle does not). A cycle of larger steps is an oscillation, not
//!   convergence, and runs on. The positions themselves are not compared (a batch on the
//!   device does not bring them back): two different position sets hash alike with a
//!   probability of about 2⁻¹²⁸ per comparison (`backend::status`).
//! - `iterations`: `control.iterations` ran out.
//!
//! `tolerance = 0` runs every iteration. A density that moves (φ depends on t) has no
//! `lattice` stop: its positions can repeat while φ does not.
//!
//! [`simulate_until`] also reads an interruption flag once per iteration, after the
//! observer has recorded it: when set, the run ends there ([`Stopped::Interrupted`]).

use std::sync::atomic::{AtomicBool, Ordering};

use glam::DVec2;

use crate::backend::{Backend, DeviceLaw, Moved, Start, Ticket};
use crate::control::Law;
use crate::control::{limit_speed, next_positions};
use crate::grid::LatticePoint;
use crate::problem::CellIntegrals;
use crate::scenario::Scenario;
use crate::Result;

/// What the loop reports after each evaluation.
pub struct IterationState<'a> {
    /// 0 for the initial state.
    pub iteration: u32,
    /// The positions and per-vehicle sums, where the loop has them: always for an
    /// observer that declared [`Need::Sums`] or more at this iteration; `None` where it
    /// declared [`Need::Status`] and a batch on the device did not bring them back.
    pub detail: Option<Detail<'a>>,
    /// Total cost H ([`crate::backend::status::total`] of the vehicles' costs).
    pub cost: f64,
    /// Largest step that led to this state (0 at iteration 0).
    pub max_step: f64,
}

impl<'a> IterationState<'a> {
    /// The positions and sums, or an error for an observer that reads them without
    /// having said so ([`Need::Sums`]).
    pub fn detail(&self) -> Result<Detail<'a>> {
        self.detail.ok_or_else(|| {
            crate::Error::Gpu(format!(
                "iteration {}: its positions and sums were not read back from the device \
                 (an observer that reads them declares Need::Sums)",
                self.iteration
            ))
        })
    }
}

/// An iteration's positions and per-vehicle sums.
#[derive(Clone, Copy)]
pub struct Detail<'a> {
    pub positions: &'a [DVec2],
    pub sums: &'a [CellIntegrals],
}

/// What an observer reads of an iteration ([`Observer::need`]), from the least.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Need {
    /// The iteration, its total cost and largest step ([`IterationState`] without its
    /// detail): what a batch on the device brings back of every slot.
    Status,
    /// Also the positions and per-vehicle sums ([`IterationState::detail`]).
    Sums,
    /// Also the backend in this iteration's state (its owner grid: a frame). A batch on
    /// the device ends at such an iteration.
    Backend,
}

/// Receives every iteration (outputs, progress, frames).
pub trait Observer {
    fn iteration(&mut self, state: &IterationState, backend: &mut dyn Backend) -> Result<()>;
    /// What [`Observer::iteration`] at `iteration` reads. A batch of iterations on the
    /// device brings back the positions and sums only of the iterations that need them
    /// (and of the run's last), and ends at an iteration that needs the backend, so that
    /// the backend then holds its state; elsewhere the device may have run ahead. The
    /// default is the strictest, [`Need::Backend`] at every iteration (one iteration per
    /// submission).
    fn need(&self, _iteration: u32) -> Need {
        Need::Backend
    }
}

/// A no-op observer.
impl Observer for () {
    fn iteration(&mut self, _: &IterationState, _: &mut dyn Backend) -> Result<()> {
        Ok(())
    }
    fn need(&self, _: u32) -> Need {
        Need::Status
    }
}

/// The outcome of a run.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// Iterations performed (updates applied).
    pub iterations: u32,
    /// Backend evaluations the run used (iterations + 1, plus each over-relaxed step
    /// taken back); the iterations a batch on the device ran past the run's end, and
    /// the final state's evaluation again after them, are not counted.
    pub evaluations: u32,
    /// Whether the run stopped at the tolerance or at the lattice's resolution.
    pub converged: bool,
    /// Why the run ended.
    pub stopped: Stopped,
    pub final_cost: f64,
    pub positions: Vec<DVec2>,
    pub sums: Vec<CellIntegrals>,
    /// Where the vehicles' update ran.
    pub update: UpdateMode,
}

/// Where the loop's update of the vehicles runs ([`update_mode`]), as `summary.json` and
/// `covgrid bench --json` name it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(tag = "place", rename_all = "lowercase")]
pub enum UpdateMode {
    /// On the device, recorded in the submission that evaluates each iteration
    /// (`Backend::evaluate_and_update_batch`): up to `iterations_per_submission`
    /// iterations in one submission, their values and next positions back in one
    /// read-back.
    Device {
        #[serde(skip)]
        law: DeviceLaw,
        /// The most iterations one submission evaluates and updates (a batch ends sooner
        /// at an iteration whose observer reads the backend, and at the run's end).
        iterations_per_submission: u32,
    },
    /// On the CPU (`targets`, `step`) after each evaluation's round trip.
    Cpu {
        /// Why not on the device.
        reason: String,
    },
}

impl UpdateMode {
    /// The law the device applies, `None` for the CPU's update.
    pub fn device_law(&self) -> Option<DeviceLaw> {
        match self {
            UpdateMode::Device { law, .. } => Some(*law),
            UpdateMode::Cpu { .. } => None,
        }
    }

    /// A line for the run's log: `update: on the device, ...` or `update: on the CPU (why)`.
    pub fn describe(&self) -> String {
        match self {
            UpdateMode::Device {
                iterations_per_submission,
                ..
            } => format!(
                "update: on the device, {iterations_per_submission} iteration(s) per submission"
            ),
            UpdateMode::Cpu { reason } => {
                format!("update: on the CPU, one round trip per iteration ({reason})")
            }
        }
    }
}

/// The environment variable that keeps the update on the CPU when set to `0`.
pub const DEVICE_UPDATE_VAR: &str = "COVGRID_DEVICE_UPDATE";

/// The environment variable that sets the device update's iterations per submission
/// ([`DEFAULT_BATCH`] when unset).
pub const DEVICE_BATCH_VAR: &str = "COVGRID_DEVICE_BATCH";

/// Iterations per submission of the device update unless [`DEVICE_BATCH_VAR`] or
/// `covgrid bench --batch` says otherwise.
pub const DEFAULT_BATCH: u32 = 8;

/// The iterations per submission [`DEVICE_BATCH_VAR`] asks for ([`DEFAULT_BATCH`] when
/// unset), or an error naming its value when it is not a whole number from 1 up.
pub fn batch_from_env() -> Result<u32> {
    match std::env::var(DEVICE_BATCH_VAR) {
        Err(_) => Ok(DEFAULT_BATCH),
        Ok(v) => v
            .trim()
            .parse::<u32>()
            .ok()
            .filter(|&k| k >= 1)
            .ok_or_else(|| crate::Error::Invalid {
                path: DEVICE_BATCH_VAR.into(),
                field: DEVICE_BATCH_VAR.into(),
                location: None,
                message: format!("must be a whole number of iterations from 1 up, got {v:?}"),
            }),
    }
}

/// Where [`simulate_until`] updates `scenario`'s vehicles on `backend`: on the device when
/// the backend can ([`Backend::device_update`]), the law is plain Lloyd or the gradient
/// law without a formation or a speed limit, the start is on the lattice (the device
/// reads lattice points) and [`DEVICE_UPDATE_VAR`] is not `0`, with the iterations per
/// submission of [`batch_from_env`]; else on the CPU, with the first reason that rules
/// the device out. An error only for a [`DEVICE_BATCH_VAR`] that is not a number.
pub fn update_mode(scenario: &Scenario, backend: &dyn Backend) -> Result<UpdateMode> {
    let wanted = std::env::var(DEVICE_UPDATE_VAR).map_or(true, |v| v != "0");
    let k = batch_from_env()?;
    Ok(update_mode_with(scenario, backend, wanted).with_batch(k, scenario.positions.len()))
}

impl UpdateMode {
    /// This mode with at most `k` iterations per submission on the device, as many as
    /// its batch's read-back holds for `vehicles` vehicles (`gpu::batch::slots_for`);
    /// the CPU's update unchanged.
    pub fn with_batch(self, k: u32, vehicles: usize) -> UpdateMode {
        match self {
            UpdateMode::Device { law, .. } => UpdateMode::Device {
                law,
                iterations_per_submission: crate::gpu::batch::slots_for(vehicles, k),
            },
            cpu => cpu,
        }
    }
}

/// The device's form of `control`'s law, or why it has none (the law needs the CPU).
pub fn device_law(control: &crate::control::ControlSpec) -> Result<DeviceLaw, String> {
    match control.law {
        Law::Lloyd => Ok(DeviceLaw::Lloyd { gain: control.gain }),
        Law::Gradient => Ok(DeviceLaw::Gradient { dt: control.dt }),
        Law::RelaxedLloyd => Err(
            "law relaxed-lloyd: its accept test compares H before and after a step on the CPU"
                .to_string(),
        ),
    }
}

/// [`update_mode`] with the device update `wanted` or not, whatever
/// [`DEVICE_UPDATE_VAR`] says; one iteration per submission (a batch size comes from
/// [`UpdateMode::with_batch`]).
pub fn update_mode_with(scenario: &Scenario, backend: &dyn Backend, wanted: bool) -> UpdateMode {
    let control = &scenario.file.control;
    let grid = &scenario.problem.grid;
    let law = device_law(control);
    let why_not = law.and_then(|law| {
        if scenario.file.formation.is_some() {
            return Err("[formation]: its proximal step runs on the CPU".into());
        }
        if control.max_speed.is_some() {
            return Err("control.max_speed: the speed limit runs on the CPU".into());
        }
        if scenario.positions.iter().any(|&p| grid.snapped(p) != p) {
            return Err("the initial positions are not all lattice points".into());
        }
        backend.device_update()?;
        if !wanted {
            return Err(format!("{DEVICE_UPDATE_VAR}=0"));
        }
        Ok(law)
    });
    match why_not {
        Ok(law) => UpdateMode::Device {
            law,
            iterations_per_submission: 1,
        },
        Err(reason) => UpdateMode::Cpu { reason },
    }
}

/// The evaluations of iterations `first`, `first + 1`, … (`count` of them) on the device
/// under `law`, in one submission where the backend can: each slot's status and, where
/// `full` says, its positions and sums; slot 0 evaluates `lattice` and each later one
/// where the slot before moved the vehicles; the slots end with the first that fails, as
/// its error.
pub fn evaluate_batch(
    scenario: &Scenario,
    backend: &mut dyn Backend,
    lattice: &[LatticePoint],
    (first, count): (u32, u32),
    law: DeviceLaw,
    full: &[bool],
) -> Result<crate::backend::interface::IntegralSlots> {
    let dt = scenario.file.control.dt;
    let times: Vec<f64> = (first..first + count).map(|k| f64::from(k) * dt).collect();
    crate::backend::cell_integrals_and_moves_batch(
        backend,
        &scenario.problem,
        lattice,
        law,
        &times,
        full,
    )
}

/// One evaluation of the loop at iteration `iteration`'s time: the sums of `lattice` and,
/// under a device law, the device's next positions from them.
pub fn evaluate_iteration(
    scenario: &Scenario,
    backend: &mut dyn Backend,
    lattice: &[LatticePoint],
    iteration: u32,
    mode: &UpdateMode,
) -> Result<(Vec<CellIntegrals>, Option<Moved>)> {
    let problem = &scenario.problem;
    backend.set_time(f64::from(iteration) * scenario.file.control.dt);
    match mode.device_law() {
        Some(law) => crate::backend::cell_integrals_and_moves(backend, problem, lattice, law)
            .map(|(sums, moved)| (sums, Some(moved))),
        None => Ok((
            crate::backend::cell_integrals(backend, problem, lattice)?,
            None,
        )),
    }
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
/// up to 1.6. An over-relaxed step (ω > 1) that does not lower H by more than [`rounding`]
/// is taken back and replaced by the plain Lloyd step (ω = 1, which never raises H beyond
/// the discretization), and ω halves its excess over 1: at the lattice's resolution an
/// over-relaxed step and the snap can otherwise step back and forth with H unchanged. A
/// plain step (ω = 1) is never taken back, and plain laws keep ω = 1. The constants were
/// chosen on the examples (docs/PERFORMANCE.md): larger ω makes the fast-decaying modes
/// oscillate, and ω = 1.8 fixed ended in a worse local minimum on paper-fig2.
pub struct Relaxation {
    /// The current factor ω (1 for plain laws).
    pub omega: f64,
    adaptive: bool,
}

impl Relaxation {
    const START: f64 = 1.0;
    const MAX: f64 = 1.6;

    /// ω = 1, adaptive for `law = "relaxed-lloyd"` only.
    pub fn for_law(law: Law) -> Self {
        let adaptive = law == Law::RelaxedLloyd;
        Relaxation {
            omega: if adaptive { Self::START } else { 1.0 },
            adaptive,
        }
    }

    /// Whether a step with the current ω that led from cost `before` to `after` is taken
    /// back (and adapts ω); `slack` is what rounding alone can change H by.
    pub fn rejects(&mut self, after: f64, before: f64, slack: f64) -> bool {
        if !self.adaptive {
            return false;
        }
        if self.omega > 1.0 && after >= before - slack {
            self.omega = (1.0 + (self.omega - 1.0) * 0.5).max(1.0);
            true
        } else {
            self.omega = (self.omega + 0.05).min(Self::MAX);
            false
        }
    }
}

/// Iterations of lattice positions kept to recognise a cycle (module doc).
pub const CYCLE_WINDOW: usize = 8;

/// Steps of at most this many lattice pitches count as the lattice's resolution.
pub const LATTICE_STEPS: f64 = 4.0;

/// What snapping and rounding alone can change H by, for total mass `mass`, cost `cost`
/// and `n` vehicles on a lattice of pitch `unit`: snapping each vehicle moves it at most
/// `unit/√2`, which near its centroid changes the squared cost by at most `M·unit²/2` in
/// all, and adding the `n` vehicles' costs in `f64` rounds by at most `n·2⁻⁵³·H`.
pub fn rounding(mass: f64, cost: f64, n: usize, unit: f64) -> f64 {
    mass * unit * unit / 2.0 + n as f64 * f64::EPSILON / 2.0 * cost.abs()
}

/// One remembered iteration.
struct Seen {
    iteration: usize,
    hash: [u64; 2],
    cost: f64,
    max_step: f64,
}

/// The last [`CYCLE_WINDOW`] iterations, to end a run that cycles on the lattice. It keeps
/// each iteration's 128-bit hash of the lattice positions, not the positions
/// (`backend::status`: a false repeat has a probability below 2⁻⁹³), so a batch on the
/// device need not bring the positions back.
struct CycleWatch {
    /// A ring: entry `k % CYCLE_WINDOW` holds iteration k.
    seen: Vec<Seen>,
    /// Iterations recorded so far.
    recorded: usize,
    /// [`LATTICE_STEPS`] pitches.
    small_step: f64,
}

impl CycleWatch {
    fn new(unit: f64) -> Self {
        CycleWatch {
            seen: Vec::with_capacity(CYCLE_WINDOW),
            recorded: 0,
            small_step: LATTICE_STEPS * unit,
        }
    }

    /// Records an iteration (the hash of its lattice positions) and says whether the run
    /// has stopped changing at the lattice's resolution: its hash equals that of one of
    /// the last [`CYCLE_WINDOW`] iterations and every step since then was small, or that
    /// many iterations of small steps did not lower H by more than `slack`. Steps are
    /// small when at most [`LATTICE_STEPS`] pitches; a cycle of larger steps is an
    /// oscillation and goes on.
    fn record(&mut self, hash: [u64; 2], cost: f64, max_step: f64, slack: f64) -> bool {
        let small = max_step <= self.small_step;
        // The earliest iteration from which every step up to this one was small.
        let calm_since = self
            .seen
            .iter()
            .filter(|s| s.max_step > self.small_step)
            .map(|s| s.iteration)
            .max()
            .unwrap_or(0);
        let repeats = small
            && self
                .seen
                .iter()
                .any(|s| s.iteration >= calm_since && s.hash == hash);
        let slot = self.recorded % CYCLE_WINDOW;
        // Once the ring is full, the slot about to be overwritten holds the iteration
        // CYCLE_WINDOW ago.
        let stalled = small
            && self.recorded >= CYCLE_WINDOW
            && calm_since <= self.seen[slot].iteration
            && cost >= self.seen[slot].cost - slack;
        let seen = Seen {
            iteration: self.recorded,
            hash,
            cost,
            max_step,
        };
        if self.seen.len() < CYCLE_WINDOW {
            self.seen.push(seen);
        } else {
            self.seen[slot] = seen;
        }
        self.recorded += 1;
        repeats || stalled
    }
}

/// The `note:` line that `check` and `run` print for a positive `control.tolerance` at or
/// below the lattice pitch: only a step of zero is shorter, so the tolerance means "stop
/// when positions stop changing".
pub fn tolerance_note(scenario: &Scenario) -> Option<String> {
    let tolerance = scenario.file.control.tolerance;
    let unit = scenario.problem.grid.unit();
    (tolerance > 0.0 && tolerance <= unit).then(|| {
        format!(
            "note: control.tolerance = {tolerance:e} is at or below the lattice pitch h/65536 = {unit:.3e}; \
             steps are multiples of h/65536, so the run stops when positions stop changing \
             (no vehicle moves, or they cycle at the lattice's resolution)"
        )
    })
}

/// The control law's next position of every vehicle from its cell's sums, with the
/// formation's step when the scenario has one: where [`step`] moves the vehicles towards.
pub fn targets(scenario: &Scenario, positions: &[DVec2], sums: &[CellIntegrals]) -> Vec<DVec2> {
    let formation = scenario.file.formation.as_ref();
    next_positions(&scenario.file.control, formation, positions, sums)
}

/// Every vehicle moved `omega` times as far as towards its target (the over-relaxation
/// factor; 1 for the plain laws), speed-limited, clamped to the grid's box and snapped to
/// the lattice: the next positions and the longest step.
pub fn step(
    scenario: &Scenario,
    positions: &[DVec2],
    targets: &[DVec2],
    omega: f64,
) -> (Vec<DVec2>, f64) {
    let grid = &scenario.problem.grid;
    let max_speed = scenario.file.control.max_speed;
    let mut max_step = 0.0f64;
    let next: Vec<DVec2> = positions
        .iter()
        .zip(targets)
        .map(|(&p, &t)| {
            let target = p + omega * (t - p);
            let q = grid.snapped(limit_speed(max_speed, p, target, grid.unit()));
            max_step = max_step.max((q - p).length());
            q
        })
        .collect();
    (next, max_step)
}

/// One plain update of every vehicle, as an iteration of [`simulate`] without
/// over-relaxation makes it: [`step`] towards the [`targets`] with ω = 1.
pub fn update(
    scenario: &Scenario,
    positions: &[DVec2],
    sums: &[CellIntegrals],
) -> (Vec<DVec2>, f64) {
    step(
        scenario,
        positions,
        &targets(scenario, positions, sums),
        1.0,
    )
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
/// [`Stopped::Interrupted`], and the observer has seen every iteration it counts. The
/// update runs where [`update_mode`] says.
pub fn simulate_until(
    scenario: &Scenario,
    backend: &mut dyn Backend,
    observer: &mut dyn Observer,
    interrupt: &AtomicBool,
) -> Result<RunResult> {
    let mode = update_mode(scenario, backend)?;
    simulate_with_mode(scenario, backend, observer, interrupt, mode)
}

/// One evaluated iteration as the loop sees it.
struct Evaluated {
    iteration: u32,
    /// Total cost and mass ([`crate::backend::status::totals`]).
    cost: f64,
    mass: f64,
    /// The lattice positions it evaluated and their sums, where known: always on the
    /// CPU's update and one iteration per submission; in a batch, for the slots asked for.
    full: Option<(Vec<LatticePoint>, Vec<CellIntegrals>)>,
    /// The device's update from it (`None` where the CPU updates).
    moved: Option<DeviceMove>,
}

/// The device's update from an evaluated iteration.
struct DeviceMove {
    /// The positions it moved to, where known (one iteration per submission, and the
    /// last slot of a batch, where the next batch starts).
    lattice: Option<Vec<LatticePoint>>,
    max_step: f64,
    /// [`lattice_hash`] of the positions it moved to.
    hash: [u64; 2],
}

/// The loop's evaluations: one at a time, or under a device mode with more than one
/// iteration per submission, in batches whose later slots wait here until the loop asks
/// for them. A batch runs from the iteration asked for to the first iteration whose
/// observer needs the backend ([`Need::Backend`]), the run's last iteration, or
/// `iterations_per_submission` slots, whichever comes first; it brings back every slot's
/// status, the positions and sums of the slots whose observer needs them ([`Need::Sums`])
/// and of the run's last iteration, and the positions the last slot moved to, where the
/// next batch starts. So the loop, its stops and its outputs run as with one iteration
/// per submission, and slots past the run's end are dropped.
///
/// On a backend that [`Backend::runs_ahead`] (the GPU), batch b + 1 is planned (its
/// length and slots in full from [`Observer::need`], known for later iterations) and
/// submitted from where b leaves the vehicles on the device ([`Start::After`]) before b
/// is collected and replayed, unless b ends at the run's last iteration or at an
/// iteration whose observer reads the backend (b + 1 would change what the backend
/// holds). A stop, an interrupt or an error inside b discards b + 1 uncollected
/// ([`Evaluations::discard`]): nothing of it is read, its errors included, and the final
/// state is evaluated again from the CPU's positions.
struct Evaluations<'a> {
    scenario: &'a Scenario,
    mode: &'a UpdateMode,
    ahead: std::collections::VecDeque<Result<Evaluated>>,
    /// The first iteration of the last batch collected and the positions it started from.
    start: Option<(u32, Vec<LatticePoint>)>,
    /// The batch submitted after the last one collected, before that one's replay.
    next: Option<Submitted>,
    /// Whether a batch was discarded uncollected (the backend has run past the loop).
    discarded: bool,
}

/// A batch submitted and not yet collected.
struct Submitted {
    ticket: Ticket,
    first: u32,
    count: u32,
}

impl Evaluations<'_> {
    /// Iteration `iteration` of positions `lattice` (`None` inside a batch, where the
    /// device holds them).
    fn evaluate(
        &mut self,
        backend: &mut dyn Backend,
        observer: &dyn Observer,
        lattice: Option<&[LatticePoint]>,
        iteration: u32,
    ) -> Result<Evaluated> {
        let (law, k) = match *self.mode {
            UpdateMode::Device {
                law,
                iterations_per_submission: k,
            } if k > 1 => (law, k),
            _ => {
                let lattice = lattice.expect("one at a time, the loop has the positions");
                let (sums, moved) =
                    evaluate_iteration(self.scenario, backend, lattice, iteration, self.mode)?;
                let (cost, mass) = crate::backend::status::totals(&sums);
                return Ok(Evaluated {
                    iteration,
                    cost,
                    mass,
                    full: Some((lattice.to_vec(), sums)),
                    moved: moved.map(|m| DeviceMove {
                        max_step: m.max_step(),
                        hash: lattice_hash(&m.lattice),
                        lattice: Some(m.lattice),
                    }),
                });
            }
        };
        match self.ahead.pop_front() {
            Some(Err(e)) => {
                self.discard(backend);
                return Err(e);
            }
            Some(Ok(e)) if e.iteration == iteration => return Ok(e),
            _ => self.ahead.clear(),
        }
        let lattice = lattice.ok_or_else(|| {
            crate::Error::Gpu(format!(
                "iteration {iteration}: a batch on the device lost its positions"
            ))
        })?;
        // The batch from here: the one submitted ahead, or one from these positions.
        let (ticket, count) = match self.next.take() {
            Some(s) if s.first == iteration => (s.ticket, s.count),
            stale => {
                if let Some(s) = stale {
                    backend.discard_batch(s.ticket);
                    self.discarded = true;
                }
                let full = self.plan(observer, iteration, k);
                let times = self.times(iteration, full.len() as u32);
                let ticket = backend.submit_batch(Start::Lattice(lattice), law, &times, &full)?;
                (ticket, full.len() as u32)
            }
        };
        let last = iteration + count - 1;
        if backend.runs_ahead()
            && last < self.scenario.file.control.iterations
            && observer.need(last) < Need::Backend
        {
            let full = self.plan(observer, last + 1, k);
            let times = self.times(last + 1, full.len() as u32);
            // A batch that cannot be submitted ahead is submitted when the loop gets to
            // it (its error then, if the loop gets there).
            if let Ok(t) = backend.submit_batch(Start::After(ticket.id()), law, &times, &full) {
                self.next = Some(Submitted {
                    ticket: t,
                    first: last + 1,
                    count: full.len() as u32,
                });
            }
        }
        self.start = Some((iteration, lattice.to_vec()));
        let batch = backend
            .collect_batch(ticket, lattice)
            .and_then(|b| crate::backend::integral_slots(&self.scenario.problem, b));
        let batch = match batch {
            Ok(batch) => batch,
            Err(e) => {
                self.discard(backend);
                return Err(e);
            }
        };
        if batch.slots.last().is_none_or(|s| s.is_err()) {
            // The batch ended at an error: the batch after it started from nothing.
            self.discard(backend);
        }
        let slots = batch.slots.len();
        let mut next = Some(batch.next);
        for (j, slot) in batch.slots.into_iter().enumerate() {
            let at = iteration + j as u32;
            self.ahead.push_back(slot.map(|s| Evaluated {
                iteration: at,
                cost: s.status.cost,
                mass: s.status.mass,
                full: s.full,
                moved: Some(DeviceMove {
                    lattice: if j + 1 == slots { next.take() } else { None },
                    max_step: s.status.max_step,
                    hash: s.status.hash,
                }),
            }));
        }
        self.ahead.pop_front().expect("a batch has a slot")
    }

    /// Which slots of the batch from iteration `first` (at most `k`) come back in full:
    /// the batch ends at the first iteration whose observer reads the backend, at the
    /// run's last iteration, or after `k` slots.
    fn plan(&self, observer: &dyn Observer, first: u32, k: u32) -> Vec<bool> {
        let last_iteration = self.scenario.file.control.iterations;
        let mut last = first;
        while last - first + 1 < k && last < last_iteration && observer.need(last) < Need::Backend {
            last += 1;
        }
        (first..=last)
            .map(|j| j == last_iteration || observer.need(j) >= Need::Sums)
            .collect()
    }

    /// The times of iterations `first`, `first + 1`, … (`count` of them).
    fn times(&self, first: u32, count: u32) -> Vec<f64> {
        let dt = self.scenario.file.control.dt;
        (first..first + count).map(|k| f64::from(k) * dt).collect()
    }

    /// Drops the batch submitted ahead, if any, uncollected.
    fn discard(&mut self, backend: &mut dyn Backend) {
        if let Some(s) = self.next.take() {
            backend.discard_batch(s.ticket);
            self.discarded = true;
        }
    }

    /// The lattice positions of iteration `iteration` of the last batch, evaluated again
    /// from the batch's start (the batch did not bring them back).
    fn positions_at(
        &mut self,
        backend: &mut dyn Backend,
        iteration: u32,
    ) -> Result<Vec<LatticePoint>> {
        let (first, lattice) = self.start.clone().ok_or_else(|| {
            crate::Error::Gpu(format!("iteration {iteration}: no batch holds it"))
        })?;
        let law = self.mode.device_law().expect("batches are the device's");
        if iteration == first {
            return Ok(lattice);
        }
        let count = iteration - first;
        let full = vec![false; count as usize];
        let batch = evaluate_batch(self.scenario, backend, &lattice, (first, count), law, &full)?;
        for slot in batch.slots {
            slot?;
        }
        Ok(batch.next)
    }

    /// Whether the backend has evaluated past the loop's last iteration (slots dropped, or
    /// a batch discarded).
    fn ran_ahead(&self) -> bool {
        !self.ahead.is_empty() || self.discarded
    }
}

/// The hash the cycle watch keeps of lattice positions.
fn lattice_hash(lattice: &[LatticePoint]) -> [u64; 2] {
    crate::backend::status::lattice_hash(lattice)
}

/// What the loop ends with: the last evaluation, its world positions where known, why it
/// stopped, the iterations and the evaluations.
type Ended = (Evaluated, Option<Vec<DVec2>>, Stopped, u32, u32);

/// [`simulate_until`] with the update where `mode` says (a device mode needs a backend
/// whose [`Backend::device_update`] is `Ok`, else the first evaluation fails).
pub fn simulate_with_mode(
    scenario: &Scenario,
    backend: &mut dyn Backend,
    observer: &mut dyn Observer,
    interrupt: &AtomicBool,
    mode: UpdateMode,
) -> Result<RunResult> {
    let problem = &scenario.problem;
    let grid = &problem.grid;
    let control = &scenario.file.control;
    let world = |lattice: &[LatticePoint]| -> Vec<DVec2> {
        lattice.iter().map(|&l| grid.to_world(l)).collect()
    };
    let lattice: Vec<LatticePoint> = scenario.positions.iter().map(|&p| grid.snap(p)).collect();
    let mut evaluations_ahead = Evaluations {
        scenario,
        mode: &mode,
        ahead: Default::default(),
        start: None,
        next: None,
        discarded: false,
    };
    let mut evaluate = |backend: &mut dyn Backend,
                        observer: &dyn Observer,
                        lattice: Option<&[LatticePoint]>,
                        iteration: u32| {
        evaluations_ahead.evaluate(backend, observer, lattice, iteration)
    };
    let slack = |e: &Evaluated| rounding(e.mass, e.cost, scenario.positions.len(), grid.unit());
    let report = |observer: &mut dyn Observer,
                  backend: &mut dyn Backend,
                  e: &Evaluated,
                  positions: &Option<Vec<DVec2>>,
                  max_step: f64| {
        let detail = match (positions, &e.full) {
            (Some(positions), Some((_, sums))) => Some(Detail { positions, sums }),
            _ => None,
        };
        observer.iteration(
            &IterationState {
                iteration: e.iteration,
                detail,
                cost: e.cost,
                max_step,
            },
            backend,
        )
    };
    // The loop, up to its stop; then the batch submitted ahead, if any, is discarded
    // (also after an error), before the final state's evaluation.
    let mut run = || -> Result<Ended> {
        let mut current = evaluate(backend, &*observer, Some(&lattice), 0)?;
        // The world positions of `current`, where known: the start's, or the CPU's update's.
        let mut positions = Some(scenario.positions.clone());
        report(observer, backend, &current, &positions, 0.0)?;
        let mut stopped = Stopped::Iterations;
        let mut iterations = 0;
        let mut evaluations = 1;
        let mut relaxation = Relaxation::for_law(control.law);
        let mut cycles = (control.tolerance > 0.0 && problem.density.is_static()).then(|| {
            let mut watch = CycleWatch::new(grid.unit());
            watch.record(lattice_hash(&lattice), current.cost, 0.0, 0.0);
            watch
        });
        loop {
            if interrupt.load(Ordering::Relaxed) {
                stopped = Stopped::Interrupted;
                break;
            }
            if iterations >= control.iterations {
                break;
            }
            // One update with the current over-relaxation factor ω (1 for plain laws): the
            // device's, made with the last evaluation, or the CPU's.
            let (mut next, mut max_step, next_lattice, hash, targets) = match current.moved.take() {
                Some(m) => {
                    let next = m.lattice.as_deref().map(world);
                    (next, m.max_step, m.lattice, m.hash, None)
                }
                None => {
                    let (Some(p), Some((_, sums))) = (&positions, &current.full) else {
                        unreachable!("the CPU's update has every iteration's state")
                    };
                    let targets = targets(scenario, p, sums);
                    let (next, max_step) = step(scenario, p, &targets, relaxation.omega);
                    let next_lattice: Vec<LatticePoint> =
                        next.iter().map(|&p| grid.snap(p)).collect();
                    let hash = lattice_hash(&next_lattice);
                    (
                        Some(next),
                        max_step,
                        Some(next_lattice),
                        hash,
                        Some(targets),
                    )
                }
            };
            let mut evaluated =
                evaluate(backend, &*observer, next_lattice.as_deref(), iterations + 1)?;
            evaluations += 1;
            let mut hash = hash;
            if relaxation.rejects(evaluated.cost, current.cost, slack(&current)) {
                // The over-relaxed step did not lower H: take the plain Lloyd step instead
                // (over-relaxation is the CPU's update only).
                let targets = targets.as_ref().expect("an over-relaxed step is the CPU's");
                let p = positions
                    .as_ref()
                    .expect("the CPU's update has the positions");
                let (plain, plain_step) = step(scenario, p, targets, 1.0);
                max_step = plain_step;
                let plain_lattice: Vec<LatticePoint> =
                    plain.iter().map(|&p| grid.snap(p)).collect();
                hash = lattice_hash(&plain_lattice);
                evaluated = evaluate(backend, &*observer, Some(&plain_lattice), iterations + 1)?;
                next = Some(plain);
                evaluations += 1;
            }
            // The positions: the CPU's update's, or the device's where they came back.
            positions = match &evaluated.full {
                Some((at, _)) if targets.is_none() => Some(world(at)),
                _ => next,
            };
            current = evaluated;
            iterations += 1;
            report(observer, backend, &current, &positions, max_step)?;
            if max_step < control.tolerance {
                stopped = Stopped::Tolerance;
                break;
            }
            if let Some(watch) = &mut cycles {
                if watch.record(hash, current.cost, max_step, slack(&current)) {
                    stopped = Stopped::Lattice;
                    break;
                }
            }
        }
        Ok((current, positions, stopped, iterations, evaluations))
    };
    let outcome = run();
    evaluations_ahead.discard(backend);
    let (current, positions, stopped, iterations, evaluations) = outcome?;
    let (positions, sums) = match (positions, current.full) {
        (Some(positions), Some((lattice, sums))) => {
            if evaluations_ahead.ran_ahead() {
                // A batch ran past the last iteration: evaluate the final state again, so
                // that the backend holds it (its owners for the final frame and the
                // neighbours).
                evaluate_iteration(scenario, backend, &lattice, iterations, &mode)?;
            }
            (positions, sums)
        }
        _ => {
            // The run ended at an iteration a batch did not bring back: its positions
            // from the batch's start again, then the state itself, which the backend then
            // holds.
            let lattice = evaluations_ahead.positions_at(backend, iterations)?;
            let (sums, _) = evaluate_iteration(scenario, backend, &lattice, iterations, &mode)?;
            (world(&lattice), sums)
        }
    };
    Ok(RunResult {
        iterations,
        evaluations,
        converged: matches!(stopped, Stopped::Tolerance | Stopped::Lattice),
        stopped,
        final_cost: current.cost,
        positions,
        sums,
        update: mode,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    mod batches {
        //! The loop's batches on the device, with a stand-in device: the CPU backend's sums
        //! and [`update`]'s moves, which records each batch's length.

        use super::super::*;
        use crate::backend::interface::{one_slot_at_a_time, Slots, ValueSlots};
        use crate::cpu::CpuBackend;
        use crate::problem::{FixedCellSums, SumValues};

        struct StandIn {
            cpu: CpuBackend,
            scenario: Scenario,
            /// Slots of each batch, and each single evaluate_and_update outside one.
            batches: Vec<usize>,
            /// Which slots of each batch were asked for in full.
            fulls: Vec<Vec<bool>>,
            singles: u32,
            in_batch: bool,
            /// Whether it runs ahead ([`Backend::runs_ahead`]): batches from
            /// [`Start::After`], computed at their submission and kept by ticket.
            runs_ahead: bool,
            /// The batches submitted and not collected or discarded, by ticket.
            tickets: Vec<(u64, Result<ValueSlots>)>,
            next_id: u64,
            /// The last batch submitted and where it left the vehicles.
            chain: Option<(u64, Vec<LatticePoint>)>,
            /// Batches submitted while another was in flight; discarded; collected.
            overlapped: u32,
            discarded: u32,
            /// A slot at a time from this on fails (an injected error), and the slots
            /// that failed so.
            fail_from: Option<f64>,
            failed: u32,
            time: f64,
        }

        impl StandIn {
            fn new(s: &Scenario) -> StandIn {
                StandIn {
                    cpu: CpuBackend::new(&s.problem, s.positions.len()),
                    scenario: s.clone(),
                    batches: Vec::new(),
                    fulls: Vec::new(),
                    singles: 0,
                    in_batch: false,
                    runs_ahead: false,
                    tickets: Vec::new(),
                    next_id: 0,
                    chain: None,
                    overlapped: 0,
                    discarded: 0,
                    fail_from: None,
                    failed: 0,
                    time: 0.0,
                }
            }
        }

        impl Backend for StandIn {
            fn name(&self) -> String {
                "stand-in".into()
            }
            fn cells_inside(&self) -> u64 {
                self.cpu.cells_inside()
            }
            fn set_time(&mut self, time: f64) {
                self.time = time;
                self.cpu.set_time(time)
            }
            fn evaluate(&mut self, positions: &[LatticePoint]) -> Result<Vec<FixedCellSums>> {
                self.cpu.evaluate(positions)
            }
            fn device_update(&self) -> std::result::Result<(), String> {
                Ok(())
            }
            fn evaluate_and_update(
                &mut self,
                positions: &[LatticePoint],
                _law: DeviceLaw,
            ) -> Result<(Vec<SumValues>, Moved)> {
                self.singles += u32::from(!self.in_batch);
                if self.fail_from.is_some_and(|t| self.time >= t) {
                    self.failed += 1;
                    return Err(crate::Error::Density(format!(
                        "injected at t = {}",
                        self.time
                    )));
                }
                let problem = &self.scenario.problem;
                let values: Vec<SumValues> = self
                    .cpu
                    .evaluate(positions)?
                    .iter()
                    .map(|f| problem.sum_values(f))
                    .collect();
                let grid = problem.grid;
                let world: Vec<DVec2> = positions.iter().map(|&l| grid.to_world(l)).collect();
                let sums: Vec<CellIntegrals> = values
                    .iter()
                    .zip(positions)
                    .map(|(v, &p)| problem.integrals_of(v, p))
                    .collect();
                let (next, _) = update(&self.scenario, &world, &sums);
                let moved = Moved {
                    lattice: next.iter().map(|&p| grid.snap(p)).collect(),
                    steps: next
                        .iter()
                        .zip(&world)
                        .map(|(q, p)| (*q - *p).length())
                        .collect(),
                };
                Ok((values, moved))
            }
            fn evaluate_and_update_batch(
                &mut self,
                positions: &[LatticePoint],
                law: DeviceLaw,
                times: &[f64],
                full: &[bool],
            ) -> Result<ValueSlots> {
                self.batches.push(times.len());
                self.fulls.push(full.to_vec());
                self.in_batch = true;
                let problem = self.scenario.problem.clone();
                let slots = one_slot_at_a_time(self, &problem, positions, law, times, full);
                self.in_batch = false;
                Ok(slots)
            }
            fn runs_ahead(&self) -> bool {
                self.runs_ahead
            }
            fn submit_batch(
                &mut self,
                start: Start,
                law: DeviceLaw,
                times: &[f64],
                full: &[bool],
            ) -> Result<Ticket> {
                if !self.runs_ahead {
                    let Start::Lattice(p) = start else {
                        panic!("a batch ahead from a stand-in that does not run ahead")
                    };
                    return Ok(Ticket::done(
                        0,
                        self.evaluate_and_update_batch(p, law, times, full),
                    ));
                }
                let from = match start {
                    Start::Lattice(p) => p.to_vec(),
                    Start::After(id) => match &self.chain {
                        Some((at, next)) if *at == id => next.clone(),
                        _ => panic!("batch {id} does not hold the positions"),
                    },
                };
                self.overlapped += u32::from(!self.tickets.is_empty());
                let result = if from.is_empty() {
                    // After a batch that failed: the device would have garbage.
                    Err(crate::Error::Gpu("a batch after a failed one".into()))
                } else {
                    self.evaluate_and_update_batch(&from, law, times, full)
                };
                let id = self.next_id;
                self.next_id += 1;
                let next = result
                    .as_ref()
                    .map_or(Vec::new(), |r: &Slots<_>| r.next.clone());
                self.chain = Some((id, next));
                self.tickets.push((id, result));
                Ok(Ticket::in_flight(id))
            }
            fn collect_batch(
                &mut self,
                ticket: Ticket,
                _start: &[LatticePoint],
            ) -> Result<ValueSlots> {
                if !self.runs_ahead {
                    return ticket.into_done().expect("computed at its submission");
                }
                assert_eq!(
                    self.tickets.first().map(|t| t.0),
                    Some(ticket.id()),
                    "batches are collected in order"
                );
                self.tickets.remove(0).1
            }
            fn discard_batch(&mut self, ticket: Ticket) {
                let at = self.tickets.iter().position(|t| t.0 == ticket.id());
                let _dropped = self.tickets.remove(at.expect("a batch in flight"));
                self.discarded += 1;
            }
            fn owners(&mut self) -> Result<Vec<u32>> {
                self.cpu.owners()
            }
            fn state_bytes(&self, cells: usize, vehicles: usize) -> (u64, u64) {
                self.cpu.state_bytes(cells, vehicles)
            }
        }

        /// Costs, steps and positions of each iteration; reads the backend at `frames`;
        /// with `status_only`, reads only the costs and steps (positions left empty).
        #[derive(Default)]
        struct Rows {
            rows: Vec<(u32, u64, u64, Vec<[u64; 2]>)>,
            frames: Vec<u32>,
            status_only: bool,
            owners: Vec<Vec<u32>>,
            interrupt_at: Option<u32>,
            flag: std::sync::Arc<AtomicBool>,
        }

        impl Observer for Rows {
            fn iteration(&mut self, s: &IterationState, b: &mut dyn Backend) -> Result<()> {
                let positions = if self.status_only {
                    Vec::new()
                } else {
                    s.detail()?
                        .positions
                        .iter()
                        .map(|p| [p.x.to_bits(), p.y.to_bits()])
                        .collect()
                };
                self.rows.push((
                    s.iteration,
                    s.cost.to_bits(),
                    s.max_step.to_bits(),
                    positions,
                ));
                if self.frames.contains(&s.iteration) {
                    self.owners.push(b.owners()?);
                }
                if Some(s.iteration) == self.interrupt_at {
                    self.flag.store(true, Ordering::Relaxed);
                }
                Ok(())
            }
            fn need(&self, iteration: u32) -> Need {
                if self.frames.contains(&iteration) {
                    Need::Backend
                } else if self.status_only {
                    Need::Status
                } else {
                    Need::Sums
                }
            }
        }

        fn scenario(control: &str) -> Scenario {
            let text = format!(
                "name = \"t\"\n[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n[grid]\nresolution = 32\n[control]\n{control}\n[vehicles]\ncount = 7\nseed = 5\n"
            );
            crate::scenario::parse(&text, std::path::Path::new("<test>")).unwrap()
        }

        /// A run with `k` per submission: its rows, result, owner grids read, the batches
        /// and single evaluations the stand-in saw, and its owner grid after the run.
        fn run(s: &Scenario, k: u32, frames: &[u32], interrupt_at: Option<u32>) -> Outcome {
            run_with(s, k, frames, interrupt_at, false)
        }

        /// [`run`] with an observer that reads only each iteration's status when
        /// `status_only`.
        fn run_with(
            s: &Scenario,
            k: u32,
            frames: &[u32],
            interrupt_at: Option<u32>,
            status_only: bool,
        ) -> Outcome {
            let setup = Setup {
                status_only,
                ..Setup::default()
            };
            run_setup(s, k, frames, interrupt_at, setup).unwrap()
        }

        /// How a stand-in run is set up beyond its batch size, frames and interrupt.
        #[derive(Default, Clone, Copy)]
        struct Setup {
            status_only: bool,
            /// The stand-in runs ahead (batch b + 1 submitted before b is collected).
            runs_ahead: bool,
            /// Slots fail from this time on (an injected error).
            fail_from: Option<f64>,
        }

        /// [`run`] as `setup` says; the run's error, if it fails.
        fn run_setup(
            s: &Scenario,
            k: u32,
            frames: &[u32],
            interrupt_at: Option<u32>,
            setup: Setup,
        ) -> Result<Outcome> {
            let mut b = StandIn::new(s);
            b.runs_ahead = setup.runs_ahead;
            b.fail_from = setup.fail_from;
            let mode = update_mode_with(s, &b, true).with_batch(k, s.positions.len());
            let mut rows = Rows {
                frames: frames.to_vec(),
                interrupt_at,
                status_only: setup.status_only,
                ..Rows::default()
            };
            let flag = rows.flag.clone();
            let r = simulate_with_mode(s, &mut b, &mut rows, &flag, mode)?;
            assert!(b.tickets.is_empty(), "a batch left in flight");
            let after = b.owners().unwrap();
            Ok(Outcome {
                rows: rows.rows,
                owners: rows.owners,
                iterations: r.iterations,
                stopped: r.stopped,
                evaluations: r.evaluations,
                last: (
                    r.final_cost.to_bits(),
                    r.positions
                        .iter()
                        .map(|p| [p.x.to_bits(), p.y.to_bits()])
                        .collect(),
                    r.sums.iter().map(|v| v.mass.to_bits()).collect(),
                ),
                batches: b.batches,
                fulls: b.fulls,
                singles: b.singles,
                after,
                overlapped: b.overlapped,
                discarded: b.discarded,
                failed: b.failed,
            })
        }

        #[derive(Debug, PartialEq)]
        struct Outcome {
            rows: Vec<(u32, u64, u64, Vec<[u64; 2]>)>,
            owners: Vec<Vec<u32>>,
            iterations: u32,
            stopped: Stopped,
            evaluations: u32,
            /// The result's final cost, positions and masses.
            last: (u64, Vec<[u64; 2]>, Vec<u64>),
            batches: Vec<usize>,
            fulls: Vec<Vec<bool>>,
            singles: u32,
            after: Vec<u32>,
            /// Batches submitted ahead (while one was in flight), discarded, and slots
            /// that failed by the injected error.
            overlapped: u32,
            discarded: u32,
            failed: u32,
        }

        /// `a` and `b` alike but for how the stand-in was called.
        fn same_run(a: &Outcome, b: &Outcome) -> bool {
            (
                &a.rows,
                &a.owners,
                a.iterations,
                a.stopped,
                a.evaluations,
                &a.last,
                &a.after,
            ) == (
                &b.rows,
                &b.owners,
                b.iterations,
                b.stopped,
                b.evaluations,
                &b.last,
                &b.after,
            )
        }

        #[test]
        fn batches_end_at_frames_and_at_the_last_iteration() {
            let s = scenario("law = \"lloyd\"\niterations = 25\ntolerance = 0.0");
            let one = run(&s, 1, &[0, 5], None);
            let eight = run(&s, 8, &[0, 5], None);
            assert!(same_run(&one, &eight), "{one:?}\n{eight:?}");
            assert_eq!(one.batches, Vec::<usize>::new());
            assert_eq!(one.singles, 26);
            // [0] (a frame), [1..5] (a frame at 5), [6..13], [14..21], [22..25].
            assert_eq!(eight.batches, [1, 5, 8, 8, 4]);
            assert_eq!(eight.singles, 0);
            assert_eq!(run(&s, 8, &[], None).batches, [8, 8, 8, 2]);
            assert_eq!(run(&s, 26, &[], None).batches, [26]);
        }

        #[test]
        fn a_stop_inside_a_batch_drops_the_rest_and_evaluates_the_final_state_again() {
            let s = scenario("law = \"lloyd\"\niterations = 200\ntolerance = 1e-4");
            let one = run(&s, 1, &[], None);
            assert_eq!(one.stopped, Stopped::Tolerance);
            assert_ne!((one.iterations + 1) % 8, 0, "the stop falls inside a batch");
            let eight = run(&s, 8, &[], None);
            assert!(same_run(&one, &eight), "{one:?}\n{eight:?}");
            let batches = (one.iterations as usize + 1).div_ceil(8);
            assert_eq!(eight.batches, vec![8; batches]);
            // The final state again, by itself.
            assert_eq!(eight.singles, 1);
            assert_eq!(eight.evaluations, one.evaluations);
        }

        #[test]
        fn an_interrupt_inside_a_batch_ends_at_the_same_iteration() {
            let s = scenario("law = \"gradient\"\ndt = 2.0\niterations = 40\ntolerance = 0.0");
            let one = run(&s, 1, &[], Some(11));
            let eight = run(&s, 8, &[], Some(11));
            assert!(same_run(&one, &eight));
            assert_eq!(
                (eight.iterations, eight.stopped),
                (11, Stopped::Interrupted)
            );
            assert_eq!(eight.batches, [8, 8]);
            assert_eq!(eight.singles, 1);
        }

        /// Rows without an opinion on what they read: [`Observer::need`]'s default.
        struct Plain(Rows);

        impl Observer for Plain {
            fn iteration(&mut self, s: &IterationState, b: &mut dyn Backend) -> Result<()> {
                self.0.iteration(s, b)
            }
        }

        /// The batches of a run of `s` at `k` per submission seen by `observer`.
        fn batches_with(s: &Scenario, k: u32, observer: &mut dyn Observer) -> Vec<usize> {
            let mut b = StandIn::new(s);
            let mode = update_mode_with(s, &b, true).with_batch(k, s.positions.len());
            simulate_with_mode(s, &mut b, observer, &AtomicBool::new(false), mode).unwrap();
            b.batches
        }

        #[test]
        fn an_observer_that_does_not_say_reads_the_backend_at_every_iteration() {
            let s = scenario("law = \"lloyd\"\niterations = 5\ntolerance = 0.0");
            assert_eq!(batches_with(&s, 8, &mut Plain(Rows::default())), [1; 6]);
            assert_eq!(batches_with(&s, 8, &mut ()), [6]);
        }

        #[test]
        fn each_slot_sees_its_own_time() {
            let s = {
                let text = "name = \"t\"\n[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n[grid]\nresolution = 32\n[density]\nkind = \"expression\"\nexpr = \"1 + 0.9 * sin(6 * x + 4 * t)\"\n[control]\nlaw = \"lloyd\"\ndt = 0.3\niterations = 12\ntolerance = 0.0\n[vehicles]\ncount = 7\nseed = 5\n";
                crate::scenario::parse(text, std::path::Path::new("<test>")).unwrap()
            };
            let one = run(&s, 1, &[], None);
            let eight = run(&s, 8, &[], None);
            assert!(same_run(&one, &eight), "{one:?}\n{eight:?}");
            assert_eq!(eight.batches, [8, 5]);
            // The density moves: a run at t = 0 throughout differs.
            let mut frozen = s.clone();
            frozen.file.control.dt = 0.0;
            assert!(!same_run(&run(&frozen, 8, &[], None), &eight));
        }

        #[test]
        fn the_run_comparison_sees_a_difference() {
            let s = scenario("law = \"lloyd\"\niterations = 6\ntolerance = 0.0");
            let a = run(&s, 8, &[3], None);
            let mut b = run(&s, 8, &[3], None);
            assert!(same_run(&a, &b));
            b.rows[4].1 += 1;
            assert!(!same_run(&a, &b));
            let mut c = run(&s, 8, &[3], None);
            c.owners[0][0] ^= 1;
            assert!(!same_run(&a, &c));
            let mut d = run(&s, 8, &[3], None);
            d.after[1] ^= 1;
            assert!(!same_run(&a, &d));
            let mut e = run(&s, 8, &[3], None);
            e.last.1[2][0] ^= 1;
            assert!(!same_run(&a, &e));
        }

        /// `run` without the positions in its rows: what a status-only observer sees.
        fn statuses(o: &Outcome) -> Outcome {
            Outcome {
                rows: o
                    .rows
                    .iter()
                    .map(|(k, c, m, _)| (*k, *c, *m, Vec::new()))
                    .collect(),
                owners: o.owners.clone(),
                iterations: o.iterations,
                stopped: o.stopped,
                evaluations: o.evaluations,
                last: o.last.clone(),
                batches: Vec::new(),
                fulls: Vec::new(),
                singles: 0,
                after: o.after.clone(),
                overlapped: 0,
                discarded: 0,
                failed: 0,
            }
        }

        #[test]
        fn status_only_batches_give_the_same_run_and_bring_back_only_the_last_iteration() {
            // By iterations, by tolerance inside a batch, by an interrupt inside a batch.
            let by_iterations = scenario("law = \"lloyd\"\niterations = 25\ntolerance = 0.0");
            let one = run(&by_iterations, 1, &[], None);
            let eight = run_with(&by_iterations, 8, &[], None, true);
            assert!(same_run(&statuses(&one), &eight), "{one:?}\n{eight:?}");
            assert_eq!(eight.batches, [8, 8, 8, 2]);
            // Only the run's last iteration (25, the last slot of the last batch) in full.
            let mut expected = vec![vec![false; 8]; 3];
            expected.push(vec![false, true]);
            assert_eq!(eight.fulls, expected);
            // Observers that read the sums get every slot in full.
            let sums = run_with(&by_iterations, 8, &[], None, false);
            assert!(sums.fulls.iter().flatten().all(|&f| f));

            let by_tolerance = scenario("law = \"lloyd\"\niterations = 200\ntolerance = 1e-4");
            let one = run(&by_tolerance, 1, &[], None);
            assert_eq!(one.stopped, Stopped::Tolerance);
            let stop = one.iterations as usize;
            assert_ne!((stop + 1) % 8, 0, "the stop falls inside a batch");
            let eight = run_with(&by_tolerance, 8, &[], None, true);
            assert!(same_run(&statuses(&one), &eight), "{one:?}\n{eight:?}");
            // The batches, then the stop's batch again up to its iteration (its positions),
            // then the final state by itself.
            let batches = (stop + 1).div_ceil(8);
            let mut expected = vec![8; batches];
            if stop % 8 != 0 {
                expected.push(stop % 8);
            }
            assert_eq!(eight.batches, expected);
            assert!(eight.fulls.iter().flatten().all(|&f| !f));
            assert_eq!(eight.singles, 1);

            let gradient =
                scenario("law = \"gradient\"\ndt = 2.0\niterations = 40\ntolerance = 0.0");
            let one = run(&gradient, 1, &[], Some(11));
            let eight = run_with(&gradient, 8, &[], Some(11), true);
            assert!(same_run(&statuses(&one), &eight));
            assert_eq!(
                (eight.iterations, eight.stopped),
                (11, Stopped::Interrupted)
            );
            // 11 is slot 3 of the second batch: that batch again for 3 slots.
            assert_eq!(eight.batches, [8, 8, 3]);
        }

        #[test]
        fn frames_end_status_only_batches_and_come_back_in_full() {
            let s = scenario("law = \"lloyd\"\niterations = 25\ntolerance = 0.0");
            let one = run(&s, 1, &[0, 5], None);
            let eight = run_with(&s, 8, &[0, 5], None, true);
            assert!(same_run(&statuses(&one), &eight), "{one:?}\n{eight:?}");
            assert_eq!(eight.batches, [1, 5, 8, 8, 4]);
            assert_eq!(eight.fulls[0], [true]);
            assert_eq!(eight.fulls[1], [false, false, false, false, true]);
        }

        /// [`run_setup`] running ahead, with `fail_from` and as `status_only` says.
        fn ahead(
            s: &Scenario,
            k: u32,
            frames: &[u32],
            interrupt_at: Option<u32>,
            status_only: bool,
            fail_from: Option<f64>,
        ) -> Outcome {
            let setup = Setup {
                status_only,
                runs_ahead: true,
                fail_from,
            };
            run_setup(s, k, frames, interrupt_at, setup).unwrap()
        }

        #[test]
        fn batches_run_ahead_give_the_same_run() {
            let s = scenario("law = \"lloyd\"\niterations = 25\ntolerance = 0.0");
            for status_only in [false, true] {
                let one = run(&s, 1, &[], None);
                let eight = ahead(&s, 8, &[], None, status_only, None);
                let want = if status_only { statuses(&one) } else { one };
                assert!(same_run(&want, &eight), "{want:?}\n{eight:?}");
                // [0..7], then [8..15], [16..23] and [24, 25] each submitted before the
                // one before was collected.
                assert_eq!(eight.batches, [8, 8, 8, 2]);
                assert_eq!((eight.overlapped, eight.discarded), (3, 0));
                assert_eq!(eight.singles, 0);
            }
            // A batch that ends at a frame is not run past: the frame reads the backend.
            let one = run(&s, 1, &[0, 5, 13], None);
            let eight = ahead(&s, 8, &[0, 5, 13], None, true, None);
            assert!(same_run(&statuses(&one), &eight), "{one:?}\n{eight:?}");
            // [0], [1..5], [6..13] end at frames; [14..21] then [22..25] ahead of it.
            assert_eq!(eight.batches, [1, 5, 8, 8, 4]);
            assert_eq!(eight.overlapped, 1);
        }

        /// The smallest k from 2 up with `ok(k)`.
        fn smallest_k(ok: impl Fn(u32) -> bool) -> u32 {
            (2..).find(|&k| ok(k)).unwrap()
        }

        #[test]
        fn a_stop_in_the_last_or_first_slot_discards_the_batch_ahead_and_its_error() {
            let s = scenario("law = \"lloyd\"\niterations = 200\ntolerance = 1e-4\ndt = 0.1");
            let one = run(&s, 1, &[], None);
            assert_eq!(one.stopped, Stopped::Tolerance);
            let stop = one.iterations;
            // The stop in the last slot of b (k divides stop + 1), and in its first (k
            // divides stop); b + 1 fails from its first slot, an error the run never
            // reaches one at a time.
            let last = smallest_k(|k| (stop + 1) % k == 0);
            let first = smallest_k(|k| stop % k == 0);
            for (k, next) in [(last, stop + 1), (first, stop + first)] {
                let fail_from = Some((f64::from(next) - 0.5) * 0.1);
                let one = run_setup(
                    &s,
                    1,
                    &[],
                    None,
                    Setup {
                        fail_from,
                        ..Setup::default()
                    },
                )
                .unwrap();
                assert_eq!(one.failed, 0);
                for status_only in [false, true] {
                    let got = ahead(&s, k, &[], None, status_only, fail_from);
                    let want = if status_only {
                        statuses(&one)
                    } else {
                        run(&s, 1, &[], None)
                    };
                    assert!(same_run(&want, &got), "k = {k}: {want:?}\n{got:?}");
                    assert!(got.failed > 0, "k = {k}: b + 1 ran and failed");
                    assert_eq!(got.discarded, 1, "k = {k}");
                    assert!(got.overlapped >= 1, "k = {k}");
                    // The final state again, by itself.
                    assert_eq!(got.singles, 1, "k = {k}");
                }
            }
        }

        #[test]
        fn an_interrupt_or_an_error_inside_a_batch_discards_the_batch_ahead() {
            let s = scenario("law = \"gradient\"\ndt = 2.0\niterations = 40\ntolerance = 0.0");
            // Interrupted at 11 (slot 3 of [8..15]); [16..23] in flight fails.
            let fail_from = Some(31.0);
            let one = run(&s, 1, &[], Some(11));
            let eight = ahead(&s, 8, &[], Some(11), false, fail_from);
            assert!(same_run(&one, &eight), "{one:?}\n{eight:?}");
            assert_eq!(
                (eight.iterations, eight.stopped),
                (11, Stopped::Interrupted)
            );
            assert_eq!((eight.discarded, eight.singles), (1, 1));
            assert!(eight.failed > 0);
            // An error inside b (iteration 10, t = 20): the same error as one at a time,
            // and b + 1, submitted from where b failed, discarded.
            let setup = |runs_ahead| Setup {
                runs_ahead,
                fail_from: Some(19.0),
                ..Setup::default()
            };
            let one = run_setup(&s, 1, &[], None, setup(false)).err().unwrap();
            let eight = run_setup(&s, 8, &[], None, setup(true)).err().unwrap();
            assert_eq!(eight.to_string(), one.to_string());
            assert!(one.to_string().contains("t = 20"), "{one}");
        }
    }

    /// Feeds a walk of one vehicle on a lattice of pitch 1 (steps are the distances between
    /// successive points) and returns the index of the first point that ends the run.
    fn first_stop(points: &[[i32; 2]], costs: &[f64]) -> Option<usize> {
        let mut watch = CycleWatch::new(1.0);
        let mut last = points[0];
        (0..points.len()).find(|&k| {
            let p = points[k];
            let step = f64::from(p[0] - last[0]).hypot(f64::from(p[1] - last[1]));
            last = p;
            watch.record(lattice_hash(&[p]), costs[k], step, 1e-12)
        })
    }

    #[test]
    fn a_short_cycle_of_small_steps_stops_at_its_first_repeat() {
        let points = [[0, 0], [2, 0], [0, 0], [2, 0]];
        assert_eq!(first_stop(&points, &[1.0; 4]), Some(2));
    }

    #[test]
    fn a_cycle_longer_than_the_window_stops_within_one_period_after_it() {
        // 12 points round a square of side 3, one pitch apart, H periodic with them.
        let ring: Vec<[i32; 2]> = (0..3)
            .map(|i| [i, 0])
            .chain((0..3).map(|i| [3, i]))
            .chain((0..3).map(|i| [3 - i, 3]))
            .chain((0..3).map(|i| [0, 3 - i]))
            .collect();
        let points: Vec<[i32; 2]> = ring.iter().cycle().take(60).copied().collect();
        let costs: Vec<f64> = (0..60)
            .map(|k| 1.0 + 1e-3 * ((k % 12) as f64 - 6.0).abs())
            .collect();
        let stop = first_stop(&points, &costs).expect("the cycle ends the run");
        assert!(stop <= ring.len() + CYCLE_WINDOW, "stopped at {stop}");
    }

    #[test]
    fn small_steps_that_lower_h_go_on() {
        let points: Vec<[i32; 2]> = (0..100).map(|i| [i, 0]).collect();
        let costs: Vec<f64> = (0..100).map(|k| 1.0 - 1e-6 * k as f64).collect();
        assert_eq!(first_stop(&points, &costs), None);
    }

    #[test]
    fn an_oscillation_of_large_steps_goes_on() {
        let points: Vec<[i32; 2]> = (0..100).map(|i| [10 * (i % 2), 0]).collect();
        assert_eq!(first_stop(&points, &[1.0; 100]), None);
    }

    #[test]
    fn a_repeat_reached_through_a_large_step_is_no_lattice_cycle() {
        // 0 → 6 (a step of 6 pitches) → 3 → 0: back at the start, but not by small steps.
        let points = [[0, 0], [6, 0], [3, 0], [0, 0]];
        let costs = [1.0, 0.9, 0.8, 0.7];
        assert_eq!(first_stop(&points, &costs), None);
        // One more small step back to 3 closes a cycle of small steps (3 → 0 → 3).
        let points = [[0, 0], [6, 0], [3, 0], [0, 0], [3, 0]];
        assert_eq!(first_stop(&points, &[1.0, 0.9, 0.8, 0.7, 0.6]), Some(4));
        // The same walk by small steps ends at the repeat.
        let points = [[0, 0], [3, 0], [6, 0], [3, 0]];
        assert_eq!(first_stop(&points, &costs), Some(3));
    }
}
