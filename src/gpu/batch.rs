//! Several iterations in one submission: the layout of a batch's read-back buffer and how
//! many iterations a batch may hold.
//!
//! # How it works
//! `GpuBackend::evaluate_and_update_batch` (and `submit_batch`) records k iterations
//! (slots) into one command encoder. The k slots' `Params` (only the time t differs
//! between them) and the starting lattice positions are written into a persistent upload
//! buffer once; before slot j's passes a copy puts its `Params` into the uniform buffer
//! the stages read (wgpu orders copies and dispatches within an encoder). Each slot runs the bucket build, assign,
//! reduce, convert and the update stage, which writes each vehicle's next lattice point
//! over its position as well (`shaders/update.wgsl`), so slot j + 1 evaluates where slot j
//! moved the vehicles without a round trip. After the update the status stage
//! (`shaders/status.wgsl`, twin `backend::status`) writes the slot's status: the totals
//! of cost and mass, the largest step and the hash of the positions moved to (40 bytes).
//! Each slot's status and status words (52 bytes) are copied into the read-back buffer;
//! a slot asked for in full also gets the positions it evaluated (copied before its
//! update, 8 bytes per vehicle) and its values (52 bytes per vehicle); after the last
//! slot, the update's output (16 bytes per vehicle: the positions the next batch starts
//! from, and each step) ([`Layout`]). The timestamps of all slots follow. One map brings
//! the k slots back, and the simulation loop replays them one by one as it would have
//! evaluated them. So a batch whose observers read only each iteration's status (the
//! bench, a run without per-iteration outputs) reads back 52 bytes per iteration and
//! 16 bytes per vehicle per batch.
//!
//! A batch submitted from where the batch before it leaves the vehicles
//! (`backend::Start::After`, while that one may still be in flight) uploads only the k
//! `Params`: the positions are already in the positions buffer. Two read-back buffers
//! of this layout alternate between the batches in flight.
//!
//! A batch holds at most [`MAX_SLOTS`] iterations and at most [`READBACK_LIMIT`] bytes of
//! slots ([`slots_for`]).

use crate::backend::status::STATUS_BYTES;
use crate::shader_data::{Params, STATUS_WORDS, VALUE_WORDS};

use super::update::MOVED_BYTES;

/// The most iterations one submission holds (the upload buffer holds this many `Params`,
/// the timestamp query set six per slot).
pub const MAX_SLOTS: u32 = 64;

/// The most bytes a batch's read-back regions take: k ≤ this / (60 bytes per vehicle, a
/// slot in full).
pub const READBACK_LIMIT: u64 = 256 << 20;

/// Bytes of one slot's `Params` in the upload buffer and in the slots' buffer.
pub const PARAMS_BYTES: u64 = std::mem::size_of::<Params>() as u64;

/// Timestamps per slot (before and after the assign pass, the reduce pass and the bucket
/// grid's build).
pub const TIMESTAMPS_PER_SLOT: u32 = 6;

/// Bytes of a slot's status region: the status stage's output, then the status words.
pub const SLOT_STATUS_BYTES: u64 = STATUS_BYTES + 4 * STATUS_WORDS as u64;

/// Bytes per vehicle of a slot in full: its positions and values.
pub const FULL_BYTES_PER_VEHICLE: u64 = 8 + 4 * VALUE_WORDS as u64;

/// Iterations per submission for `n` vehicles when `wanted` are asked for: at least 1, at
/// most [`MAX_SLOTS`] and as many as [`READBACK_LIMIT`] holds with every slot in full.
pub fn slots_for(n: usize, wanted: u32) -> u32 {
    let per_slot = SLOT_STATUS_BYTES + n.max(1) as u64 * FULL_BYTES_PER_VEHICLE;
    let by_memory = (READBACK_LIMIT / per_slot).min(u64::from(MAX_SLOTS)) as u32;
    wanted.clamp(1, by_memory.max(1))
}

/// Where a batch over `n` vehicles puts each slot's results in its read-back buffer: per
/// slot the status region and, for a slot in full, its positions (but for slot 0's, the
/// batch's own input) and values; then the last slot's update output; then every slot's
/// timestamps.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Layout {
    pub n: usize,
    pub slots: Vec<SlotAt>,
    /// Offset of the last slot's update output.
    pub moved: u64,
}

/// Offsets of one slot's parts in a batch's read-back buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SlotAt {
    pub status: u64,
    /// The positions it evaluated (in full, after slot 0).
    pub positions: Option<u64>,
    /// Its values (in full).
    pub values: Option<u64>,
}

impl Layout {
    /// The layout of a batch with a slot per entry of `full`, in full where it says.
    pub fn new(n: usize, full: &[bool]) -> Self {
        let mut at = 0;
        let mut take = |bytes: u64| {
            let o = at;
            at += bytes;
            o
        };
        let slots = full
            .iter()
            .enumerate()
            .map(|(j, &f)| SlotAt {
                status: take(SLOT_STATUS_BYTES),
                positions: (f && j > 0).then(|| take(n as u64 * 8)),
                values: f.then(|| take((n * VALUE_WORDS * 4) as u64)),
            })
            .collect();
        Layout {
            n,
            slots,
            moved: take(0),
        }
    }

    /// Bytes of `n` vehicles' positions.
    pub fn positions_bytes(&self) -> u64 {
        self.n as u64 * 8
    }

    /// Bytes of `n` vehicles' values.
    pub fn values_bytes(&self) -> u64 {
        (self.n * VALUE_WORDS * 4) as u64
    }

    /// Offset of the timestamps (`TIMESTAMPS_PER_SLOT` u64 per slot).
    pub fn timestamps(&self) -> u64 {
        self.moved + self.n as u64 * MOVED_BYTES
    }

    /// Bytes the read-back maps: every slot, the update's output and the timestamps.
    pub fn bytes(&self) -> u64 {
        self.timestamps() + self.slots.len() as u64 * u64::from(TIMESTAMPS_PER_SLOT) * 8
    }

    /// Slot `j`'s status region and, in full, its positions (after slot 0) and values,
    /// within `bytes`.
    pub fn slot<'a>(&self, bytes: &'a [u8], j: usize) -> SlotBytes<'a> {
        let s = self.slots[j];
        let at = |o: u64, len: u64| &bytes[o as usize..(o + len) as usize];
        (
            at(s.status, SLOT_STATUS_BYTES),
            s.values.map(|v| {
                (
                    s.positions.map(|p| at(p, self.positions_bytes())),
                    at(v, self.values_bytes()),
                )
            }),
        )
    }

    /// The last slot's update output within `bytes`.
    pub fn last_moved<'a>(&self, bytes: &'a [u8]) -> &'a [u8] {
        &bytes[self.moved as usize..self.timestamps() as usize]
    }
}

/// A slot's status region and, in full, its positions (after slot 0) and values.
pub type SlotBytes<'a> = (&'a [u8], Option<(Option<&'a [u8]>, &'a [u8])>);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slots_follow_one_another_without_overlap() {
        let l = Layout::new(3, &[true, true, false, true]);
        let (p, v) = (3 * 8, 3 * 52);
        let at = |status, positions, values| SlotAt {
            status,
            positions,
            values,
        };
        // Slot 0's positions are the batch's input: not copied back.
        let s1 = 52 + v;
        let s2 = s1 + 52 + p + v;
        let s3 = s2 + 52;
        assert_eq!(
            l.slots,
            [
                at(0, None, Some(52)),
                at(s1, Some(s1 + 52), Some(s1 + 52 + p)),
                at(s2, None, None),
                at(s3, Some(s3 + 52), Some(s3 + 52 + p)),
            ]
        );
        assert_eq!(l.moved, s3 + 52 + p + v);
        // Copies need 4-byte offsets.
        assert!(l.slots.iter().all(|s| s.status % 4 == 0
            && s.positions.unwrap_or(0) % 4 == 0
            && s.values.unwrap_or(0) % 4 == 0));
        assert_eq!(l.timestamps(), l.moved + 3 * 16);
        assert_eq!(l.bytes(), l.timestamps() + 4 * 48);
        let bytes: Vec<u8> = (0..l.bytes()).map(|b| b as u8).collect();
        let (status, full_slot) = l.slot(&bytes, 1);
        let (positions, values) = full_slot.expect("slot 1 is in full");
        let positions = positions.expect("after slot 0");
        assert_eq!(
            (status.len(), positions.len(), values.len()),
            (52, 3 * 8, 3 * 52)
        );
        assert_eq!(status[0], s1 as u8);
        assert_eq!(positions[0], (s1 + 52) as u8);
        assert_eq!(values[values.len() - 1], (s2 - 1) as u8);
        assert!(l.slot(&bytes, 2).1.is_none());
        assert!(l.slot(&bytes, 0).1.expect("in full").0.is_none());
        assert_eq!(l.last_moved(&bytes).len(), 3 * 16);
        // A batch whose slots are all status reads back 52 bytes a slot and 16 a vehicle;
        // one slot in full, the values and the moves (68 bytes a vehicle) and its status.
        let bare = Layout::new(1000, &[false; 8]);
        assert_eq!(bare.timestamps(), 8 * 52 + 1000 * 16);
        assert_eq!(Layout::new(1000, &[true]).timestamps(), 52 + 1000 * 68);
    }

    #[test]
    fn the_slots_are_bounded_by_memory_and_the_cap() {
        assert_eq!(slots_for(1000, 8), 8);
        assert_eq!(slots_for(1000, 0), 1);
        assert_eq!(slots_for(1000, 1000), MAX_SLOTS);
        // 1,000,000 vehicles: 60 MB a slot in full, 4 fit in 256 MiB.
        assert_eq!(slots_for(1_000_000, 8), 4);
        // A crowd too large for even one slot within the limit still gets one.
        assert_eq!(slots_for(10_000_000, 8), 1);
    }
}
