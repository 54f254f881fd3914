//! Plain-old-data structs shared by the CPU twins and the WGSL shaders.
//!
//! Every struct here is `#[repr(C)]`, explicitly padded, and mirrored field for field in
//! `shaders/common.wgsl`. Keep the two in sync: the naga test (`tests/shader_validation.rs`)
//! checks the sizes of `Params`, `Edge` and `DensityTerm` against naga's layout of the WGSL
//! declarations.

use bytemuck::{Pod, Zeroable};

/// Cell value of a cell whose centre lies outside the domain (in the owner buffer).
pub const OUTSIDE: u32 = u32::MAX;
/// Owner of an inside cell before assignment.
pub const UNASSIGNED: u32 = u32::MAX - 1;

/// Tile side of the assign stage, in cells (the GPU's workgroup is `TILE × TILE`).
pub const TILE: u32 = 8;
/// Cells per reduce invocation: the GPU's reduce walks a strip of `STRIP` cells of a row.
pub const STRIP: u32 = 8;
/// log2 of [`TABLE_CAPACITY`].
pub const TABLE_BITS: u32 = 7;
/// Slots of the reduce stage's per-workgroup table of the tile's owners (workgroup memory:
/// 27 words a slot, 13.5 KiB of the 16 KiB every adapter has). A run whose owner finds the
/// table full is added to the global accumulators directly.
pub const TABLE_CAPACITY: u32 = 1 << TABLE_BITS;
/// `u32` status words after the accumulators: the lowest cell with a bad density and the
/// lowest with a value out of range (each as `cells − index`, 0 for none), and the runs
/// the reduce stage added past its full table.
pub const STATUS_WORDS: usize = 3;

/// Number of fixed-point sums kept per vehicle (see [`Accumulator`]).
pub const SUM_COUNT: usize = 6;
/// Index of each sum in [`Accumulator::sums`].
pub mod sum {
    /// Σ w (packed density).
    pub const MASS: usize = 0;
    /// Σ w · (q − p)_x, cell units.
    pub const MOMENT_X: usize = 1;
    /// Σ w · (q − p)_y.
    pub const MOMENT_Y: usize = 2;
    /// Σ w · k_f.
    pub const COST: usize = 3;
    /// Σ w · k_g · (q − p)_x (the gradient is minus this, scaled).
    pub const GRAD_X: usize = 4;
    /// Σ w · k_g · (q − p)_y.
    pub const GRAD_Y: usize = 5;
}

/// Constants of one iteration. Keep in sync with `struct Params` in shaders/common.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable)]
pub struct Params {
    /// Grid cells along x.
    pub width: u32,
    /// Grid cells along y.
    pub height: u32,
    /// Number of vehicles.
    pub vehicle_count: u32,
    /// Assignment tiles along x (`ceil(width / TILE)`).
    pub tiles_x: u32,
    /// `density::kind` code.
    pub density_kind: u32,
    /// Number of packed density terms.
    pub term_count: u32,
    /// `cost::kind` code.
    pub cost_kind: u32,
    /// The cost kernel's parameter.
    pub cost_a: f32,
    /// Cell side in world units (f32 for density evaluation).
    pub cell_size: f32,
    /// Number of polygons (the boundary first, then the obstacles).
    pub polygon_count: u32,
    /// Time t = iteration × dt, for time-varying densities.
    pub time: f32,
    /// `metric::kind` code of the norm.
    pub metric: u32,
    /// The cost kernel's second parameter (the power kernel's distance scale, a power of
    /// two).
    pub cost_b: f32,
    /// Padding: `origin` is 8-byte aligned in WGSL.
    pub _pad: u32,
    /// World coordinates of the grid's lower-left corner (f32, for density expressions).
    pub origin: [f32; 2],
    /// Fraction bits of each `fixed::Quantity`'s sums (`fixed::Scale`).
    pub fraction_bits: [i32; 4],
    /// A cell's value of each `fixed::Quantity` must be below `2^limit_bits`.
    pub limit_bits: [i32; 4],
}

/// The bucket grid's shape, written on the device by `shaders/buckets.wgsl` and read by
/// `shaders/assign.wgsl` (the CPU's is [`crate::buckets::Buckets`]). Keep in sync with
/// `struct BucketGrid` in shaders/common.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct BucketGrid {
    /// Lattice coordinates of the lower-left corner of bucket (0, 0).
    pub origin: [i32; 2],
    /// Bucket side, lattice units.
    pub size: i32,
    /// Buckets along x.
    pub cols: u32,
    /// Buckets along y.
    pub rows: u32,
    /// Padding to the struct's 8-byte alignment in WGSL.
    pub _pad: u32,
}

/// The bucket grid build's constants, one per radix pass (`gpu::buckets`, made once per
/// run). Keep in sync with `struct BucketConfig` in shaders/buckets.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct BucketConfig {
    /// Vehicles.
    pub vehicles: u32,
    /// Blocks of 256 vehicles.
    pub blocks: u32,
    /// Bit offset of the radix pass's digit.
    pub shift: u32,
    /// Slots of the hash table of lattice points minus one (a power of two minus one).
    pub table_mask: u32,
}

/// One packed density term. Keep in sync with `struct DensityTerm` in shaders/common.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable)]
pub struct DensityTerm {
    /// Grid origin minus the term's centre, world units.
    pub offset: [f32; 2],
    /// `1 / (2σ²)` for a Gaussian, the rate for an exponential.
    pub shape: f32,
    /// Weight, already divided by the density's bound.
    pub weight: f32,
    /// Velocity of the term's centre, world units per unit of time (Gaussians).
    pub velocity: [f32; 2],
    /// Padding to a multiple of 16 bytes.
    pub _pad: [f32; 2],
}

/// One polygon edge on the lattice. Keep in sync with `struct Edge` in shaders/common.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct Edge {
    pub a: [i32; 2],
    pub b: [i32; 2],
}

/// Fixed-point sums of one vehicle: each sum is a 128-bit two's-complement integer with its
/// quantity's fraction bits (`Params::fraction_bits`), as four little-endian `u32` words, so that adding in any order gives the
/// same bits. Keep in sync with the accumulator layout in shaders/reduce.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct Accumulator {
    pub sums: [[u32; 4]; SUM_COUNT],
    /// Number of cells owned.
    pub cells: u32,
}

/// `u32` words per vehicle in the accumulator buffer.
pub const ACCUMULATOR_WORDS: usize = std::mem::size_of::<Accumulator>() / 4;

/// `u32` words per vehicle the convert stage writes: [`SUM_COUNT`] `f64` bit patterns as
/// (lo, hi) pairs, then the cell count (52 bytes).
pub const VALUE_WORDS: usize = 2 * SUM_COUNT + 1;

impl Accumulator {
    /// Sum `k` as a 128-bit integer.
    pub fn sum(&self, k: usize) -> u128 {
        let w = self.sums[k];
        u128::from(w[0]) | u128::from(w[1]) << 32 | u128::from(w[2]) << 64 | u128::from(w[3]) << 96
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_are_multiples_of_sixteen_where_wgsl_needs_it() {
        assert_eq!(std::mem::size_of::<Params>(), 96);
        // Storage structs: BucketGrid as WGSL rounds it to its 8-byte alignment.
        assert_eq!(std::mem::size_of::<BucketGrid>(), 24);
        assert_eq!(std::mem::size_of::<BucketConfig>(), 16);
        assert_eq!(std::mem::size_of::<DensityTerm>(), 32);
        assert_eq!(std::mem::size_of::<Edge>(), 16);
        assert_eq!(ACCUMULATOR_WORDS, 25);
    }

    #[test]
    fn words_assemble_little_endian() {
        let mut a = Accumulator::default();
        a.sums[2] = [1, 2, 3, 4];
        assert_eq!(a.sum(2), 1 | 2 << 32 | 3 << 64 | 4 << 96);
    }
}
