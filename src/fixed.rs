//! Exact, order-independent sums: `f32` values added as 128-bit fixed-point integers.
//!
//! # How it works
//! Every per-cell `f32` value is converted to a two's-complement integer with `s` fraction
//! bits ([`to_fixed`], twin of `to_fixed` in `shaders/common.wgsl`). Integer addition is
//! associative, so a per-vehicle sum is the exact sum of its cells' values whatever the
//! order of the additions: the same bits for any number of CPU threads, any GPU
//! scheduling, and on both backends given the same cell values. The GPU has only 32-bit
//! atomics; it adds the four words with explicit carries. The CPU does the same with two
//! 64-bit words ([`AtomicFixed`]).
//!
//! # Range
//! Each kind of value ([`Quantity`]: mass, first moment, cost, gradient) has its own
//! [`Scale`], chosen per problem from an upper bound of its cells' values ([`Scale::for_bound`]):
//! a cell's value must be below `2^limit_bits` in magnitude, and with at most `2^n` cells
//! in a sum, `fraction_bits = min(64, 127 − n − limit_bits)`, so no sum can leave the
//! 128-bit range. Every cell's value is checked against its limit ([`fits`], twin of
//! `value_fits` in `shaders/common.wgsl`): a value that is out of range or not finite is
//! reported, never wrapped or saturated into a sum. Values below `2^-fraction_bits` are
//! truncated toward zero: with a 2^k-cell grid they lie `127 − k` or more bits below the
//! largest value a cell may have, past `f64`'s 53-bit precision of the totals.

use std::sync::atomic::{AtomicU64, Ordering};

/// The most fraction bits a sum has (a scale never takes more).
pub const MAX_FRACTION_BITS: i32 = 64;
/// Largest magnitude (saturated to on overflow), `2^127 − 1`.
const SATURATED: u128 = u128::MAX >> 1;

/// The kinds of summed values, each with its own [`Scale`]: `shader_data::sum` index `k`
/// is of kind [`QUANTITY_OF_SUM`]`[k]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// φ (packed).
    Mass = 0,
    /// φ times an offset, cell units.
    Moment = 1,
    /// φ times the cost kernel.
    Cost = 2,
    /// φ times the kernel's gradient factor and direction.
    Gradient = 3,
}

/// Number of [`Quantity`] kinds.
pub const QUANTITY_COUNT: usize = 4;

impl Quantity {
    /// Every kind, in index order.
    pub const ALL: [Quantity; QUANTITY_COUNT] = [
        Quantity::Mass,
        Quantity::Moment,
        Quantity::Cost,
        Quantity::Gradient,
    ];
}

/// The kind of each sum, in the order of `shader_data::sum` (the WGSL twin is
/// `QUANTITY_OF_SUM` in shaders/reduce.wgsl).
pub const QUANTITY_OF_SUM: [usize; crate::shader_data::SUM_COUNT] = [0, 1, 1, 2, 3, 3];

/// How the values of one [`Quantity`] are held.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Scale {
    /// A sum is an integer times `2^-fraction_bits` (negative: a multiple of a power of
    /// two above 1).
    pub fraction_bits: i32,
    /// A cell's value must be below `2^limit_bits` in magnitude.
    pub limit_bits: i32,
}

impl Scale {
    /// The scale for cell values of magnitude below `bound` summed over at most `cells`
    /// cells: the most fraction bits (up to 64) with which no sum can overflow, and the
    /// largest limit those bits allow (at least `bound`). `None` when `bound` is not
    /// finite or not below `f32`'s range (2^128).
    pub fn for_bound(bound: f64, cells: u64) -> Option<Scale> {
        if !(bound.is_finite() && bound >= 0.0) {
            return None;
        }
        // |sum| < cells · 2^limit ≤ 2^(count_bits + limit); times 2^fraction < 2^127.
        let count_bits = 64 - cells.max(1).leading_zeros() as i32;
        // Bits for magnitudes below `bound`: floor(log2) + 1, at least f32's smallest
        // normal exponent (a bound of 0 has log2 = −∞, which saturates to i32::MIN).
        let needed = (bound.log2().floor() as i32).saturating_add(1).max(-126);
        if needed > 128 {
            return None;
        }
        let fraction_bits = (127 - count_bits - needed).min(MAX_FRACTION_BITS);
        Some(Scale {
            fraction_bits,
            limit_bits: (127 - count_bits - fraction_bits).min(128),
        })
    }
}

/// Whether `v` is finite and below `2^limit_bits` in magnitude, decided on its exponent
/// bits. Twin of `value_fits` in shaders/common.wgsl.
#[inline]
pub fn fits(v: f32, limit_bits: i32) -> bool {
    // |v| < 2^L exactly when the biased exponent is below L + 127 (subnormals have 0);
    // infinities and NaN have 255, beyond every limit (L ≤ 128).
    (((v.to_bits() >> 23) & 0xff) as i32) < limit_bits + 127
}

/// `v · 2^fraction_bits` truncated toward zero, as 128-bit two's complement. Bit-level
/// twin of `to_fixed` in shaders/common.wgsl: zero and subnormals give 0; magnitudes of
/// 2^127 and beyond (and non-finite values) saturate, which [`fits`] rules out for every
/// value that reaches a sum.
#[inline]
pub fn to_fixed(v: f32, fraction_bits: i32) -> u128 {
    let bits = v.to_bits();
    let exponent = ((bits >> 23) & 0xff) as i32;
    if exponent == 0 {
        return 0;
    }
    // v = m · 2^(exponent − 150); times 2^s is m · 2^(exponent − 150 + s).
    let shift = exponent - 150 + fraction_bits;
    let magnitude = if exponent == 255 || shift > 103 {
        SATURATED
    } else {
        let m = u128::from((bits & 0x7f_ffff) | 0x80_0000);
        if shift >= 0 {
            m << shift
        } else {
            m >> (-shift).min(127)
        }
    };
    if bits >> 31 == 1 {
        magnitude.wrapping_neg()
    } else {
        magnitude
    }
}

/// `v · 2^fraction_bits` truncated toward zero, saturated at ±(2^127 − 1): an `f64` value
/// in the same format (exact where its bits fit in 128).
pub fn to_fixed_f64(v: f64, fraction_bits: i32) -> u128 {
    let scaled = v * 2f64.powi(fraction_bits);
    let magnitude = if scaled.is_nan() {
        0
    } else {
        (scaled.abs() as u128).min(SATURATED)
    };
    if scaled < 0.0 {
        magnitude.wrapping_neg()
    } else {
        magnitude
    }
}

/// A fixed-point sum with `fraction_bits` fraction bits as `f64`.
pub fn to_f64(sum: u128, fraction_bits: i32) -> f64 {
    (sum as i128) as f64 * 2f64.powi(-fraction_bits)
}

/// A 128-bit fixed-point accumulator that threads add to concurrently, exactly.
#[derive(Debug, Default)]
pub struct AtomicFixed {
    lo: AtomicU64,
    hi: AtomicU64,
}

impl AtomicFixed {
    /// Adds `v` (mod 2^128). The carry out of the low word is added to the high word, so
    /// the final value is exact whatever the interleaving.
    pub fn add(&self, v: u128) {
        let (lo, hi) = (v as u64, (v >> 64) as u64);
        let old = self.lo.fetch_add(lo, Ordering::Relaxed);
        let carry = u64::from(old.checked_add(lo).is_none());
        let high = hi.wrapping_add(carry);
        if high != 0 {
            self.hi.fetch_add(high, Ordering::Relaxed);
        }
    }

    /// The sum so far (call after all adders have finished).
    pub fn get(&self) -> u128 {
        u128::from(self.lo.load(Ordering::Relaxed))
            | u128::from(self.hi.load(Ordering::Relaxed)) << 64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conversion_is_exact_for_representable_values() {
        for v in [1.0f32, -1.0, 0.5, 3.25, -1234.5678, 1e-10, -7e12, 0.0, -0.0] {
            let expected = (f64::from(v) * 2f64.powi(64)).trunc();
            assert_eq!(to_f64(to_fixed(v, 64), 64) * 2f64.powi(64), expected, "{v}");
        }
        assert_eq!(to_fixed(f32::MIN_POSITIVE / 2.0, 64), 0);
        assert_eq!(to_fixed(1e-30, 64), 0);
        assert_eq!(to_fixed(f32::INFINITY, 64), SATURATED);
        assert_eq!(to_fixed(1e30, 64), SATURATED);
    }

    #[test]
    fn sums_do_not_depend_on_order() {
        let values: Vec<f32> = (0..1000)
            .map(|k| ((k * 7919) % 1013) as f32 * 1e-3 - 0.4)
            .collect();
        let forward = AtomicFixed::default();
        values.iter().for_each(|&v| forward.add(to_fixed(v, 64)));
        let backward = AtomicFixed::default();
        values
            .iter()
            .rev()
            .for_each(|&v| backward.add(to_fixed(v, 64)));
        assert_eq!(forward.get(), backward.get());
        let exact: f64 = values.iter().map(|&v| f64::from(v)).sum();
        assert!((to_f64(forward.get(), 64) - exact).abs() < 1e-12);
    }

    #[test]
    fn carries_cross_the_word_boundary() {
        let acc = AtomicFixed::default();
        acc.add(u64::MAX as u128);
        acc.add(1);
        assert_eq!(acc.get(), 1u128 << 64);
        acc.add(to_fixed(-1.0, 64));
        assert_eq!(acc.get(), 0);
    }

    #[test]
    fn scales_keep_every_sum_in_range() {
        // Squared cost on a 16384² grid: cells below 2^30, 2^28 cells: 64 fraction bits.
        let cells = 1u64 << 28;
        let s = Scale::for_bound(2f64.powi(30) - 1.0, cells).unwrap();
        assert_eq!(s.fraction_bits, 64);
        assert_eq!(s.limit_bits, 127 - 29 - 64);
        // A bound past 2^34 leaves fewer fraction bits, and the limit is the bound's.
        let s = Scale::for_bound(1e20, 1 << 18).unwrap();
        assert_eq!(s.limit_bits, 67);
        assert_eq!(s.fraction_bits, 127 - 19 - 67);
        // The worst case: every cell just below the limit, all in one sum.
        let big = f32::from_bits(((s.limit_bits + 127) as u32) << 23).next_down();
        assert!(fits(big, s.limit_bits) && !fits(big.next_up(), s.limit_bits));
        let total = to_fixed(big, s.fraction_bits) * (1u128 << 18);
        assert!(total <= SATURATED, "2^18 such cells must fit");
        assert_eq!(Scale::for_bound(f64::INFINITY, 4), None);
        assert_eq!(Scale::for_bound(3e38, 4).map(|s| s.limit_bits), Some(128));
        assert_eq!(Scale::for_bound(1e39, 4), None);
        // Nothing to hold: the most fraction bits.
        assert_eq!(Scale::for_bound(0.0, 4).map(|s| s.fraction_bits), Some(64));
    }

    #[test]
    fn values_out_of_range_do_not_fit() {
        assert!(fits(1.0, 1) && fits(-1.99, 1) && !fits(2.0, 1) && !fits(-2.0, 1));
        assert!(fits(0.0, -126) && fits(1e-45, -126));
        assert!(!fits(f32::INFINITY, 128) && !fits(f32::NAN, 128) && fits(f32::MAX, 128));
        assert!(!fits(f32::MAX, 127) && fits(f32::MAX / 2.0, 127));
    }

    #[test]
    fn fraction_bits_scale_the_integer() {
        assert_eq!(to_fixed(3.0, 0), 3);
        // The largest shift that still fits: 2^126 is exact, not saturated.
        assert_eq!(to_fixed(2f32.powi(126), 0), 1u128 << 126);
        assert_eq!(to_fixed(2f32.powi(127), 0), SATURATED);
        assert_eq!(to_fixed(3.0, -1), 1);
        assert_eq!(to_fixed(-6.0, -1), 3u128.wrapping_neg());
        assert_eq!(
            to_f64(to_fixed(1e30, -40), -40),
            (1e30f32 as f64 / 2f64.powi(40)).trunc() * 2f64.powi(40)
        );
        assert_eq!(to_fixed_f64(3.0, -1), 1);
        assert_eq!(to_f64(to_fixed_f64(-2.5, 1), 1), -2.5);
    }
}
