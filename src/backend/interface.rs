//! The interface every backend implements, and the evaluation of one iteration's results
//! in world units from it.
//!
//! A backend owns the grid state for one run (buffers made once), and per iteration takes
//! the vehicles' lattice positions and returns each vehicle's exact fixed-point sums (or,
//! from a backend that converts them itself, their `f64` values, bit for bit what the
//! caller's conversion gives). The owner grid is fetched only when asked for (frames,
//! Voronoi neighbours at the end). A backend that can apply a plain control law on the
//! device ([`DeviceLaw`]; the GPU where it has `f64`) also evaluates an iteration and
//! computes the vehicles' next lattice positions in one go
//! ([`Backend::evaluate_and_update`], [`cell_integrals_and_moves`]), and several
//! iterations in a row as one batch ([`Backend::evaluate_and_update_batch`]), which a
//! backend that [`Backend::runs_ahead`] (the GPU) splits into a submission and a
//! collection, so that batch b + 1 runs on the device from where batch b left the
//! vehicles while the caller replays b ([`Backend::submit_batch`], [`Start::After`]).

use rayon::prelude::*;

use crate::grid::LatticePoint;
use crate::problem::{CellIntegrals, FixedCellSums, Problem, SumValues};
use crate::Result;

pub use super::status::Status;

/// A control law a backend can apply on the device: plain Lloyd or the gradient law, with
/// no formation, no speed limit and no over-relaxation (`simulation::update_mode` decides).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DeviceLaw {
    /// `p + gain (C − p)`.
    Lloyd { gain: f64 },
    /// `p − dt ∇H`.
    Gradient { dt: f64 },
}

/// The device's update of every vehicle: its next lattice point and the length of its
/// step (world units), as `simulation::step` measures it.
#[derive(Debug, Clone, PartialEq)]
pub struct Moved {
    pub lattice: Vec<LatticePoint>,
    pub steps: Vec<f64>,
}

impl Moved {
    /// The largest step (0 without vehicles).
    pub fn max_step(&self) -> f64 {
        self.steps.iter().fold(0.0f64, |m, &s| m.max(s))
    }
}

/// One slot of a batch ([`Backend::evaluate_and_update_batch`]): its [`Status`] (the
/// state's total cost and mass, the largest step and the hash of the positions its update
/// moved to) and, where the batch asked for it, the state itself.
#[derive(Debug, Clone, PartialEq)]
pub struct Slot<S> {
    pub status: Status,
    /// The lattice positions the slot evaluated and their sums (values or integrals), for
    /// the slots asked for in full.
    pub full: Option<(Vec<LatticePoint>, Vec<S>)>,
}

/// The slots of a batch, ending with the first slot that failed, as its error; and the
/// positions the last slot moved to, where the loop goes on from (empty after an error).
#[derive(Debug)]
pub struct Slots<S> {
    pub slots: Vec<Result<Slot<S>>>,
    pub next: Vec<LatticePoint>,
}

/// A batch's slots with their values, as a backend returns them.
pub type ValueSlots = Slots<SumValues>;

/// [`ValueSlots`] in world units ([`cell_integrals_and_moves_batch`]).
pub type IntegralSlots = Slots<CellIntegrals>;

/// Where a batch starts ([`Backend::submit_batch`]).
#[derive(Debug, Clone, Copy)]
pub enum Start<'a> {
    /// These lattice positions, uploaded with the batch.
    Lattice(&'a [LatticePoint]),
    /// Where the batch of this [`Ticket::id`] (submitted, not necessarily collected) moved
    /// the vehicles: its last update's output, already on the device; nothing uploaded.
    After(u64),
}

/// A submitted batch ([`Backend::submit_batch`]): collected once
/// ([`Backend::collect_batch`]) or discarded ([`Backend::discard_batch`]).
#[derive(Debug)]
#[must_use = "a batch is collected or discarded"]
pub struct Ticket {
    id: u64,
    /// The batch's result, where the backend computed it at the submission.
    done: Option<Result<ValueSlots>>,
}

impl Ticket {
    /// A batch computed at its submission, with its result.
    pub fn done(id: u64, result: Result<ValueSlots>) -> Ticket {
        Ticket {
            id,
            done: Some(result),
        }
    }

    /// A batch in flight on the device, which the backend knows by `id`.
    pub fn in_flight(id: u64) -> Ticket {
        Ticket { id, done: None }
    }

    /// The backend's number for this batch ([`Start::After`]).
    pub fn id(&self) -> u64 {
        self.id
    }

    /// The result of a batch computed at its submission (`None` for one in flight).
    pub fn into_done(self) -> Option<Result<ValueSlots>> {
        self.done
    }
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
    fn evaluate(&mut self, positions: &[LatticePoint]) -> Result<Vec<FixedCellSums>>;
    /// [`Backend::evaluate`] with the sums converted to `f64` (`Problem::sum_values`, bit
    /// for bit), where the backend converts them itself (the GPU, on the device, to read
    /// back less); `None` where it does not, and the caller converts. A wrapper that
    /// changes a backend's sums after `evaluate` keeps this default, so that its callers
    /// get its own sums.
    fn evaluate_values(&mut self, _positions: &[LatticePoint]) -> Result<Option<Vec<SumValues>>> {
        Ok(None)
    }
    /// Whether this backend can apply a [`DeviceLaw`] on the device
    /// ([`Backend::evaluate_and_update`]), or why not. A wrapper that changes a backend's
    /// sums keeps this default: the device would move the vehicles by the unchanged sums.
    fn device_update(&self) -> std::result::Result<(), String> {
        Err(format!("{} updates the vehicles on the CPU", self.name()))
    }
    /// [`Backend::evaluate_values`] and, in the same submission, `law`'s next lattice
    /// position and step of every vehicle from those values, bit for bit
    /// `simulation::update`'s. Only where [`Backend::device_update`] is `Ok`.
    fn evaluate_and_update(
        &mut self,
        _positions: &[LatticePoint],
        _law: DeviceLaw,
    ) -> Result<(Vec<SumValues>, Moved)> {
        Err(crate::Error::Gpu(format!(
            "{} has no update on the device",
            self.name()
        )))
    }
    /// [`Backend::evaluate_and_update`] for several iterations in a row (slots), as one
    /// submission where the backend can (the GPU: `gpu/batch.rs`): slot j evaluates at
    /// time `times[j]` the positions slot j − 1 moved the vehicles to (slot 0: `positions`)
    /// and moves them on. Each slot's status is [`Status::of`] its sums (in world units,
    /// `Problem::integrals_of`) and its update, bit for bit, and where `full[j]` the slot
    /// also holds the positions it evaluated and their values, what `set_time(times[j])`
    /// and `evaluate_and_update` give; the slots end with the first that fails (a bad
    /// density, a value out of range), whose error is the last entry. The outer error is
    /// the backend's own (a lost device). [`one_slot_at_a_time`] makes it from
    /// [`Backend::evaluate_and_update`]; without an update on the device, an error.
    fn evaluate_and_update_batch(
        &mut self,
        _positions: &[LatticePoint],
        _law: DeviceLaw,
        _times: &[f64],
        _full: &[bool],
    ) -> Result<ValueSlots> {
        Err(crate::Error::Gpu(format!(
            "{} has no update on the device",
            self.name()
        )))
    }
    /// Whether [`Backend::submit_batch`] takes [`Start::After`]: a batch submitted from
    /// where an earlier batch, not yet collected, leaves the vehicles on the device, so
    /// that the device runs batch b + 1 while the caller replays batch b. The default
    /// (every batch computed at its submission) does not.
    fn runs_ahead(&self) -> bool {
        false
    }
    /// Starts [`Backend::evaluate_and_update_batch`] from `start` and returns without its
    /// results: [`Backend::collect_batch`] waits for them. Batches run in the order they
    /// are submitted. The default computes the batch now (from [`Start::Lattice`] only)
    /// and keeps its result in the ticket.
    fn submit_batch(
        &mut self,
        start: Start,
        law: DeviceLaw,
        times: &[f64],
        full: &[bool],
    ) -> Result<Ticket> {
        match start {
            Start::Lattice(positions) => Ok(Ticket::done(
                0,
                self.evaluate_and_update_batch(positions, law, times, full),
            )),
            Start::After(_) => Err(crate::Error::Gpu(format!(
                "{} starts a batch only from positions it is given",
                self.name()
            ))),
        }
    }
    /// The slots of a submitted batch, as [`Backend::evaluate_and_update_batch`] gives
    /// them; `start` is the positions its slot 0 evaluated (for [`Start::After`], what the
    /// batch before moved the vehicles to: the caller has them once it collected that
    /// one). Batches are collected in the order they were submitted.
    fn collect_batch(&mut self, ticket: Ticket, _start: &[LatticePoint]) -> Result<ValueSlots> {
        ticket.into_done().unwrap_or_else(|| {
            Err(crate::Error::Gpu(format!(
                "{} holds no batch in flight",
                self.name()
            )))
        })
    }
    /// Drops a submitted batch uncollected (the run stopped before it): nothing of it is
    /// read, an error in it included; the device state it leaves is overwritten by the
    /// next evaluation, which uploads its positions.
    fn discard_batch(&mut self, ticket: Ticket) {
        drop(ticket);
    }
    /// What the backend has moved between the CPU and a device so far
    /// ([`crate::gpu::Traffic`]; `None` where nothing is counted: the CPU).
    fn traffic(&self) -> Option<crate::gpu::Traffic> {
        None
    }
    /// The owner grid of the last `evaluate` (row-major, `OUTSIDE` outside the domain).
    fn owners(&mut self) -> Result<Vec<u32>>;
    /// Milliseconds each stage took in the last `evaluate`, where the backend can tell
    /// (the GPU needs timestamp queries).
    fn stage_times(&self) -> Vec<(&'static str, f64)> {
        Vec::new()
    }
    /// Bytes the backend holds from one iteration to the next for `cells` cells and
    /// `vehicles` vehicles: the part that grows with the grid, and the part that grows
    /// with the vehicles.
    fn state_bytes(&self, cells: usize, vehicles: usize) -> (u64, u64);
}

/// [`Backend::evaluate_and_update_batch`] as its definition says: `set_time` and
/// `evaluate_and_update` per slot, each from the positions the last one moved to, with
/// the status made on the CPU ([`Status::of`]).
pub fn one_slot_at_a_time<B: Backend + ?Sized>(
    backend: &mut B,
    problem: &Problem,
    positions: &[LatticePoint],
    law: DeviceLaw,
    times: &[f64],
    full: &[bool],
) -> ValueSlots {
    let mut slots = Vec::with_capacity(times.len());
    let mut at = positions.to_vec();
    for (j, &time) in times.iter().enumerate() {
        backend.set_time(time);
        let slot = backend
            .evaluate_and_update(&at, law)
            .and_then(|(values, moved)| {
                let sums = integrals_of_values(problem, &values, &at)?;
                let status = Status::of(&sums, &moved.lattice, moved.max_step());
                let evaluated = std::mem::replace(&mut at, moved.lattice);
                Ok(Slot {
                    status,
                    full: full[j].then_some((evaluated, values)),
                })
            });
        let failed = slot.is_err();
        slots.push(slot);
        if failed {
            return Slots {
                slots,
                next: Vec::new(),
            };
        }
    }
    Slots { slots, next: at }
}

/// Evaluates `lattice` on `backend`: the integrals over each vehicle's cell in world units. They are
/// finite by construction (`Problem::scales`); a result that is not is an error, never a
/// reported number.
pub fn cell_integrals(
    backend: &mut dyn Backend,
    problem: &Problem,
    lattice: &[LatticePoint],
) -> Result<Vec<CellIntegrals>> {
    // Each vehicle on its own: in parallel, and the same whatever the thread count.
    match backend.evaluate_values(lattice)? {
        Some(values) => integrals_of_values(problem, &values, lattice),
        None => finite(
            backend
                .evaluate(lattice)?
                .par_iter()
                .zip(lattice)
                .map(|(f, &p)| problem.integrals(f, p))
                .collect(),
        ),
    }
}

/// [`cell_integrals`] and the device's update of every vehicle under `law`
/// ([`Backend::evaluate_and_update`]): one submission, one read-back.
pub fn cell_integrals_and_moves(
    backend: &mut dyn Backend,
    problem: &Problem,
    lattice: &[LatticePoint],
    law: DeviceLaw,
) -> Result<(Vec<CellIntegrals>, Moved)> {
    let (values, moved) = backend.evaluate_and_update(lattice, law)?;
    Ok((integrals_of_values(problem, &values, lattice)?, moved))
}

/// [`cell_integrals_and_moves`] for the slots of [`Backend::evaluate_and_update_batch`]:
/// each slot's status and, for the slots asked for in `full`, the positions it evaluated
/// and their integrals; ending with the first slot that fails (a value that is not finite
/// included), whose error is the last entry.
pub fn cell_integrals_and_moves_batch(
    backend: &mut dyn Backend,
    problem: &Problem,
    lattice: &[LatticePoint],
    law: DeviceLaw,
    times: &[f64],
    full: &[bool],
) -> Result<IntegralSlots> {
    let batch = backend.evaluate_and_update_batch(lattice, law, times, full)?;
    integral_slots(problem, batch)
}

/// A batch's slots in world units, as [`cell_integrals_and_moves_batch`] gives them.
pub fn integral_slots(problem: &Problem, batch: ValueSlots) -> Result<IntegralSlots> {
    let mut slots = Vec::with_capacity(batch.slots.len());
    for slot in batch.slots {
        let slot = slot.and_then(|Slot { status, full }| {
            if !(status.cost.is_finite() && status.mass.is_finite()) {
                return Err(crate::Error::NotFinite(format!("the totals {status:?}")));
            }
            let full = match full {
                Some((at, values)) => {
                    let sums = integrals_of_values(problem, &values, &at)?;
                    Some((at, sums))
                }
                None => None,
            };
            Ok(Slot { status, full })
        });
        let failed = slot.is_err();
        slots.push(slot);
        if failed {
            return Ok(Slots {
                slots,
                next: Vec::new(),
            });
        }
    }
    Ok(Slots {
        slots,
        next: batch.next,
    })
}

/// The world-unit integrals of converted sums, checked finite.
fn integrals_of_values(
    problem: &Problem,
    values: &[SumValues],
    lattice: &[LatticePoint],
) -> Result<Vec<CellIntegrals>> {
    finite(
        values
            .par_iter()
            .zip(lattice)
            .map(|(v, &p)| problem.integrals_of(v, p))
            .collect(),
    )
}

/// `sums`, or an error naming the first vehicle with a value that is not finite.
fn finite(sums: Vec<CellIntegrals>) -> Result<Vec<CellIntegrals>> {
    let finite = |s: &CellIntegrals| {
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
