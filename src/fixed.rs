//! Exact, order-independent sums: `f32` values added as 128-bit fixed-point integers.
//!
//! # How it works
//! Every per-cell `f32` value is converted to a two's-complement integer with 64 fraction
//! bits ([`to_fixed`], twin of `to_fixed` in `shaders/common.wgsl`). Any `f32` in
//! `[2^-64, 2^63)` converts exactly (smaller magnitudes are truncated toward zero), and
//! integer addition is associative, so a per-vehicle sum is the exact sum of its cells'
//! values whatever the order of the additions: the same bits for any number of CPU
//! threads, any GPU scheduling, and on both backends given the same cell values. The GPU
//! has only 32-bit atomics; it adds the four words with explicit carries. The CPU does the
//! same with two 64-bit words ([`AtomicFixed`]).

use std::sync::atomic::{AtomicU64, Ordering};

/// Fraction bits of the fixed-point format.
pub const FRACTION_BITS: i32 = 64;
/// Largest magnitude (saturated to on overflow), `2^127 − 1`.
const SATURATED: u128 = u128::MAX >> 1;

/// `v · 2^64` truncated toward zero, as 128-bit two's complement. Bit-level twin of
/// `to_fixed` in shaders/common.wgsl: zero and subnormals give 0, magnitudes of 2^63 and
/// beyond (and non-finite values) saturate.
pub fn to_fixed(v: f32) -> u128 {
    let bits = v.to_bits();
    let exponent = ((bits >> 23) & 0xff) as i32;
    if exponent == 0 {
        return 0;
    }
    // v = m · 2^(exponent − 150); times 2^64 is m · 2^(exponent − 86).
    let shift = exponent - 86;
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

/// A fixed-point sum as `f64`.
pub fn to_f64(sum: u128) -> f64 {
    (sum as i128) as f64 / 2f64.powi(FRACTION_BITS)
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
            assert_eq!(to_f64(to_fixed(v)) * 2f64.powi(64), expected, "{v}");
        }
        assert_eq!(to_fixed(f32::MIN_POSITIVE / 2.0), 0);
        assert_eq!(to_fixed(1e-30), 0);
        assert_eq!(to_fixed(f32::INFINITY), SATURATED);
        assert_eq!(to_fixed(1e30), SATURATED);
    }

    #[test]
    fn sums_do_not_depend_on_order() {
        let values: Vec<f32> = (0..1000)
            .map(|k| ((k * 7919) % 1013) as f32 * 1e-3 - 0.4)
            .collect();
        let forward = AtomicFixed::default();
        values.iter().for_each(|&v| forward.add(to_fixed(v)));
        let backward = AtomicFixed::default();
        values.iter().rev().for_each(|&v| backward.add(to_fixed(v)));
        assert_eq!(forward.get(), backward.get());
        let exact: f64 = values.iter().map(|&v| f64::from(v)).sum();
        assert!((to_f64(forward.get()) - exact).abs() < 1e-12);
    }

    #[test]
    fn carries_cross_the_word_boundary() {
        let acc = AtomicFixed::default();
        acc.add(u64::MAX as u128);
        acc.add(1);
        assert_eq!(acc.get(), 1u128 << 64);
        acc.add(to_fixed(-1.0));
        assert_eq!(acc.get(), 0);
    }
}
