//! What the simulation loop's stop rules read of one iteration, without the vehicles'
//! positions and sums: the total cost and mass of the evaluated state, the largest step
//! of the update from it, and a hash of the lattice positions it moved to. The CPU
//! definitions here are the twin of `shaders/status.wgsl`, which computes the same bits
//! on the device after each slot of a batch (`gpu/batch.rs`), so that a batch need not
//! bring the positions and sums of every iteration back.
//!
//! # How it works
//! - **Totals** ([`total`]): a sum of `n` `f64` values in a fixed shape, whatever the
//!   thread count or the device: [`LANES`] lanes each add a contiguous chunk of
//!   `ceil(n / LANES)` values in index order (from 0), then the lanes' partial sums are
//!   added pairwise in a tree (lane l takes lane l + w for w = 128, 64, …, 1). The device
//!   runs it as one workgroup of [`LANES`] invocations; `f64` addition is correctly
//!   rounded on both, and each value is made by the same unfused products
//!   (`Problem::integrals_of`: `(cost · f_scale) · area`, `mass · area`), so the totals are
//!   the same bits. Its rounding error is at most `(ceil(n/256) + 8)·2⁻⁵³·H`, within the
//!   `n·2⁻⁵³·H` that `simulation::rounding` allows.
//! - **The largest step**: the maximum of the vehicles' step lengths, an order-free
//!   operation (steps are finite and not negative, so their bit patterns order as their
//!   values and the device takes the maximum of the bits).
//! - **The hash** ([`lattice_hash`]): 128 bits, two wrapping sums over the vehicles of a
//!   64-bit mix (SplitMix64's finalizer, `rng::finalize`) of the vehicle's index and
//!   lattice point, each with its own key: order-free (any split into lanes gives the
//!   same sums), and a vehicle moved or two vehicles swapped change it. The cycle watch
//!   compares hashes alone; for two
//!   different position sets, the chance that both sums agree is about 2⁻¹²⁸ if the mix
//!   behaves as a random function, so over at most 8 comparisons per iteration and 2³²
//!   iterations a false cycle has a probability below 2⁻⁹³.

use crate::grid::LatticePoint;
use crate::problem::CellIntegrals;
use crate::rng::finalize as mix;

/// Lanes of the fixed-shape sum ([`total`]) and of the device's status pass: one
/// workgroup of this many invocations.
pub const LANES: usize = 256;

/// The stop rules' view of one evaluated iteration and its update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Status {
    /// Total cost H of the evaluated state ([`total`] of the vehicles' costs).
    pub cost: f64,
    /// Total mass of the evaluated state ([`total`] of the vehicles' masses).
    pub mass: f64,
    /// The largest step of the update from the state (0 where nothing moved).
    pub max_step: f64,
    /// [`lattice_hash`] of the positions the update moved to.
    pub hash: [u64; 2],
}

impl Status {
    /// The status of a state with `sums` whose update moved to `next` with largest step
    /// `max_step`.
    pub fn of(sums: &[CellIntegrals], next: &[LatticePoint], max_step: f64) -> Status {
        let (cost, mass) = totals(sums);
        Status {
            cost,
            mass,
            max_step,
            hash: lattice_hash(next),
        }
    }

    /// The bits as the device writes them ([`STATUS_BYTES`]): cost, mass, largest step,
    /// then the hash's two words.
    pub fn from_words(w: &[u32]) -> Status {
        let u = |k: usize| u64::from(w[2 * k]) | u64::from(w[2 * k + 1]) << 32;
        Status {
            cost: f64::from_bits(u(0)),
            mass: f64::from_bits(u(1)),
            max_step: f64::from_bits(u(2)),
            hash: [u(3), u(4)],
        }
    }

    /// Whether every value is the same bits as `other`'s.
    pub fn same_bits(&self, other: &Status) -> bool {
        self.cost.to_bits() == other.cost.to_bits()
            && self.mass.to_bits() == other.mass.to_bits()
            && self.max_step.to_bits() == other.max_step.to_bits()
            && self.hash == other.hash
    }
}

/// Bytes of a [`Status`] on the device: five `u64` words.
pub const STATUS_BYTES: u64 = 40;

/// The total cost and total mass of `sums` ([`total`]).
pub fn totals(sums: &[CellIntegrals]) -> (f64, f64) {
    (
        total(sums.len(), |v| sums[v].cost),
        total(sums.len(), |v| sums[v].mass),
    )
}

/// The fixed-shape sum of `value(0)`, …, `value(n − 1)` (module doc).
pub fn total(n: usize, value: impl Fn(usize) -> f64) -> f64 {
    let chunk = n.div_ceil(LANES).max(1);
    let mut lanes = [0.0f64; LANES];
    for (l, lane) in lanes.iter_mut().enumerate() {
        let mut acc = 0.0f64;
        for v in (l * chunk).min(n)..((l + 1) * chunk).min(n) {
            acc += value(v);
        }
        *lane = acc;
    }
    let mut width = LANES / 2;
    while width >= 1 {
        for l in 0..width {
            lanes[l] += lanes[l + width];
        }
        width /= 2;
    }
    lanes[0]
}

/// The keys of the hash's two words.
const KEYS: [u64; 2] = [0x243f_6a88_85a3_08d3, 0x1319_8a2e_0370_7344];

/// One vehicle's terms of the hash: for key `K`, `mix(mix(index ^ K) ^ point)`, the point
/// as `x | y << 32` (two's complement words).
pub fn vehicle_terms(index: usize, p: LatticePoint) -> [u64; 2] {
    let point = u64::from(p[0] as u32) | u64::from(p[1] as u32) << 32;
    KEYS.map(|k| mix(mix(index as u64 ^ k) ^ point))
}

/// A 128-bit, order-free hash of lattice positions (module doc).
pub fn lattice_hash(lattice: &[LatticePoint]) -> [u64; 2] {
    lattice.iter().enumerate().fold([0, 0], |[a, b], (v, &p)| {
        let [x, y] = vehicle_terms(v, p);
        [a.wrapping_add(x), b.wrapping_add(y)]
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hash_is_its_definition() {
        // Two vehicles, written out: Σ mix(mix(index ^ key) ^ (x | y << 32)), wrapping.
        let points = [[5, -3], [-1_000_000, 7]];
        let word = |[x, y]: LatticePoint| u64::from(x as u32) | u64::from(y as u32) << 32;
        let term = |v: u64, key: u64, p| mix(mix(v ^ key) ^ word(p));
        let want = KEYS.map(|k| term(0, k, points[0]).wrapping_add(term(1, k, points[1])));
        assert_eq!(lattice_hash(&points), want);
        assert_eq!(lattice_hash(&[]), [0, 0]);
        // The mix is SplitMix64's (its first output for seed 0, `rng`'s reference value).
        assert_eq!(mix(0x9e37_79b9_7f4a_7c15), 0xe220_a839_7b1d_cdaf);
    }

    #[test]
    fn the_hash_is_order_free_and_sees_every_coordinate_and_index() {
        let points: Vec<LatticePoint> = (0..50).map(|i| [3 * i - 7, 11 - i * i]).collect();
        let h = lattice_hash(&points);
        // The same terms summed in another order (reversed, and in lanes).
        let reversed = (0..points.len())
            .rev()
            .map(|v| vehicle_terms(v, points[v]))
            .fold([0u64, 0], |[a, b], [x, y]| {
                [a.wrapping_add(x), b.wrapping_add(y)]
            });
        assert_eq!(h, reversed);
        let lanes = points
            .chunks(7)
            .enumerate()
            .map(|(c, chunk)| {
                chunk.iter().enumerate().fold([0u64, 0], |[a, b], (j, &p)| {
                    let [x, y] = vehicle_terms(7 * c + j, p);
                    [a.wrapping_add(x), b.wrapping_add(y)]
                })
            })
            .fold([0u64, 0], |[a, b], [x, y]| {
                [a.wrapping_add(x), b.wrapping_add(y)]
            });
        assert_eq!(h, lanes);
        // Two vehicles swapped, one coordinate moved by one pitch, x and y exchanged.
        let mut swapped = points.clone();
        swapped.swap(3, 40);
        assert_ne!(lattice_hash(&swapped), h);
        let mut moved = points.clone();
        moved[17][1] += 1;
        assert_ne!(lattice_hash(&moved), h);
        assert_ne!(lattice_hash(&[[1, 2]]), lattice_hash(&[[2, 1]]));
        // Each word on its own sees a swap.
        let s = lattice_hash(&swapped);
        assert!(s[0] != h[0] && s[1] != h[1]);
    }

    #[test]
    fn the_total_has_its_fixed_shape() {
        // Fewer values than lanes: each lane holds one, then the tree.
        let values = [1.0, 1e-16, 1e-16, 1e-16];
        let expected = {
            let lanes = [values[0], values[1], values[2], values[3]];
            // Width 128 … 4 add zeros; width 2: lane 0 += lane 2, lane 1 += lane 3; width 1.
            (lanes[0] + lanes[2]) + (lanes[1] + lanes[3])
        };
        assert_eq!(total(4, |v| values[v]).to_bits(), expected.to_bits());
        // Not the left-to-right sum, which rounds each 1e-16 away.
        assert_ne!(expected, values.iter().sum::<f64>());
        // More values than lanes: chunks of ceil(n / 256) in order.
        let n: usize = 1000;
        let value = |v: usize| 1.0 / (v as f64 + 1.0);
        let chunk = n.div_ceil(LANES);
        let mut lanes: Vec<f64> = (0..LANES)
            .map(|l| ((l * chunk).min(n)..((l + 1) * chunk).min(n)).fold(0.0, |a, v| a + value(v)))
            .collect();
        let mut w = LANES / 2;
        while w >= 1 {
            for l in 0..w {
                lanes[l] += lanes[l + w];
            }
            w /= 2;
        }
        assert_eq!(total(n, value).to_bits(), lanes[0].to_bits());
        // It differs from the sum in index order for these values (the shape matters).
        let in_order = (0..n).fold(0.0, |a, v| a + value(v));
        assert_ne!(total(n, value).to_bits(), in_order.to_bits());
        assert!((total(n, value) - in_order).abs() < 1e-12);
        assert_eq!(total(0, value), 0.0);
    }

    #[test]
    fn a_status_holds_the_totals_the_step_and_the_next_positions_hash() {
        let vehicle = |mass: f64, cost: f64| CellIntegrals {
            mass,
            centroid: glam::DVec2::ZERO,
            cost,
            gradient: glam::DVec2::ZERO,
            cells: 1,
        };
        let sums = [vehicle(2.0, 0.5), vehicle(3.0, 0.25), vehicle(4.0, 0.125)];
        assert_eq!(totals(&sums), (0.875, 9.0));
        let next = [[1, 2], [3, 4], [5, 6]];
        let s = Status::of(&sums, &next, 0.75);
        let want = Status {
            cost: 0.875,
            mass: 9.0,
            max_step: 0.75,
            hash: lattice_hash(&next),
        };
        assert!(s.same_bits(&want), "{s:?}");
        assert_ne!(s.hash, lattice_hash(&[[1, 2], [3, 4], [5, 7]]));
    }

    #[test]
    fn words_round_trip_and_a_changed_bit_is_seen() {
        let s = Status {
            cost: 0.125,
            mass: 3.5,
            max_step: 1e-3,
            hash: [7, u64::MAX],
        };
        let words: Vec<u32> = [
            s.cost.to_bits(),
            s.mass.to_bits(),
            s.max_step.to_bits(),
            s.hash[0],
            s.hash[1],
        ]
        .iter()
        .flat_map(|&b| [b as u32, (b >> 32) as u32])
        .collect();
        assert_eq!(words.len() as u64 * 4, STATUS_BYTES);
        let back = Status::from_words(&words);
        assert!(back.same_bits(&s));
        for k in 0..words.len() {
            let mut w = words.clone();
            w[k] ^= 1 << (k % 32);
            assert!(!Status::from_words(&w).same_bits(&s), "word {k}");
        }
    }
}
