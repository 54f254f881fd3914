//! Several iterations in one submission: the layout of a batch's read-back buffer and how
//! many iterations a batch may hold.
//!
//! # How it works
//! `GpuBackend::evaluate_and_update_batch` records k iterations (slots) into one command
//! encoder. The k slots' `Params` (only the time t differs between them) and the starting
//! lattice positions are written into the persistent upload buffer once; before slot j's
//! passes a copy puts its `Params` into the uniform buffer the stages read (wgpu orders
//! copies and dispatches within an encoder). Each slot runs the bucket build, assign,
//! reduce, convert and the update stage, which writes each vehicle's next lattice point
//! over its position as well (`shaders/update.wgsl`), so slot j + 1 evaluates where slot j
//! moved the vehicles without a round trip. After each slot its values (52 bytes per
//! vehicle), its status words and the update's output (16 bytes per vehicle) are copied
//! into the slot's own region of one read-back buffer ([`Layout`]); the timestamps of all
//! slots follow the last region. One map brings the k slots back, and the simulation loop
//! replays them one by one as it would have evaluated them.
//!
//! A batch holds at most [`MAX_SLOTS`] iterations and at most [`READBACK_LIMIT`] bytes of
//! slots ([`slots_for`]).

use crate::shader_data::{Params, STATUS_WORDS, VALUE_WORDS};

use super::update::MOVED_BYTES;

/// The most iterations one submission holds (the upload buffer holds this many `Params`,
/// the timestamp query set six per slot).
pub const MAX_SLOTS: u32 = 64;

/// The most bytes a batch's read-back regions take: k ≤ this / (68 bytes per vehicle).
pub const READBACK_LIMIT: u64 = 256 << 20;

/// Bytes of one slot's `Params` in the upload buffer and in the slots' buffer.
pub const PARAMS_BYTES: u64 = std::mem::size_of::<Params>() as u64;

/// Timestamps per slot (before and after the assign pass, the reduce pass and the bucket
/// grid's build).
pub const TIMESTAMPS_PER_SLOT: u32 = 6;

/// Iterations per submission for `n` vehicles when `wanted` are asked for: at least 1, at
/// most [`MAX_SLOTS`] and as many as [`READBACK_LIMIT`] holds.
pub fn slots_for(n: usize, wanted: u32) -> u32 {
    let per_slot = Layout::new(n.max(1), 1).stride;
    let by_memory = (READBACK_LIMIT / per_slot).min(u64::from(MAX_SLOTS)) as u32;
    wanted.clamp(1, by_memory.max(1))
}

/// Where a batch of `slots` iterations over `n` vehicles puts each slot's results in its
/// read-back buffer: per slot the values, the status words, the update's output; then
/// every slot's timestamps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    pub n: usize,
    pub slots: usize,
    /// Bytes from one slot's region to the next.
    pub stride: u64,
}

impl Layout {
    pub fn new(n: usize, slots: usize) -> Self {
        let stride = Self::values_bytes(n) + 4 * STATUS_WORDS as u64 + n as u64 * MOVED_BYTES;
        Layout { n, slots, stride }
    }

    fn values_bytes(n: usize) -> u64 {
        (n * VALUE_WORDS * 4) as u64
    }

    /// Offset of slot `j`'s values.
    pub fn values(&self, j: usize) -> u64 {
        j as u64 * self.stride
    }

    /// Offset of slot `j`'s status words.
    pub fn status(&self, j: usize) -> u64 {
        self.values(j) + Self::values_bytes(self.n)
    }

    /// Offset of slot `j`'s update output.
    pub fn moved(&self, j: usize) -> u64 {
        self.status(j) + 4 * STATUS_WORDS as u64
    }

    /// Offset of the timestamps (`TIMESTAMPS_PER_SLOT` u64 per slot).
    pub fn timestamps(&self) -> u64 {
        self.slots as u64 * self.stride
    }

    /// Bytes the read-back maps: every slot and the timestamps.
    pub fn bytes(&self) -> u64 {
        self.timestamps() + self.slots as u64 * u64::from(TIMESTAMPS_PER_SLOT) * 8
    }

    /// Slot `j`'s values, status words and update output within the mapped `bytes`.
    pub fn slot<'a>(&self, bytes: &'a [u8], j: usize) -> (&'a [u8], &'a [u8], &'a [u8]) {
        let at = |o: u64| o as usize;
        (
            &bytes[at(self.values(j))..at(self.status(j))],
            &bytes[at(self.status(j))..at(self.moved(j))],
            &bytes[at(self.moved(j))..at(self.values(j) + self.stride)],
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slots_follow_one_another_without_overlap() {
        let l = Layout::new(3, 4);
        assert_eq!(l.stride, 3 * 52 + 12 + 3 * 16);
        for j in 0..4 {
            assert!(l.values(j) < l.status(j) && l.status(j) < l.moved(j));
            assert_eq!(l.moved(j) + 3 * 16, l.values(j + 1));
            // Copies need 4-byte offsets.
            assert_eq!(l.values(j) % 4, 0);
        }
        assert_eq!(l.timestamps(), 4 * l.stride);
        assert_eq!(l.bytes(), 4 * l.stride + 4 * 48);
        let bytes: Vec<u8> = (0..l.bytes()).map(|b| b as u8).collect();
        let (values, status, moved) = l.slot(&bytes, 2);
        assert_eq!(
            (values.len(), status.len(), moved.len()),
            (3 * 52, 12, 3 * 16)
        );
        assert_eq!(values[0], (2 * l.stride) as u8);
        assert_eq!(moved[moved.len() - 1], (3 * l.stride - 1) as u8);
    }

    #[test]
    fn the_slots_are_bounded_by_memory_and_the_cap() {
        assert_eq!(slots_for(1000, 8), 8);
        assert_eq!(slots_for(1000, 0), 1);
        assert_eq!(slots_for(1000, 1000), MAX_SLOTS);
        // 1,000,000 vehicles: 68 MB a slot, 3 fit in 256 MiB.
        assert_eq!(slots_for(1_000_000, 8), 3);
        // A crowd too large for even one slot within the limit still gets one.
        assert_eq!(slots_for(10_000_000, 8), 1);
    }
}
