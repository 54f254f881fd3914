//! The arithmetic of the evaluators, for `f32` (the twin of the generated WGSL) and `f64`:
//! the [`Real`] trait and the functions whose WGSL builtins differ from Rust's
//! (`pow` for a ≤ 0, `sign`, small integer powers), and the `f32` `exp`, `sin` and `cos`
//! of the CPU evaluators ([`exp_f32`], [`sin_f32`], [`cos_f32`]): branch-free plain
//! arithmetic instead of libm's scalar calls, so that a loop over a block of cells
//! vectorizes ([`super::Lanes`]), with the same bits on every machine (`sin` and `cos`
//! beyond 2^20 in magnitude aside: libm's `f64` ones, rounded).

use std::ops::{Add, Div, Mul, Neg, Sub};

/// The arithmetic the evaluator needs, for `f32` and `f64`.
pub trait Real:
    Copy
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    fn of(v: f64) -> Self;
    fn to_f64(self) -> f64;
    fn floor(self) -> Self;
    fn exp(self) -> Self;
    fn ln(self) -> Self;
    fn sqrt(self) -> Self;
    fn abs(self) -> Self;
    fn sin(self) -> Self;
    fn cos(self) -> Self;
    fn tan(self) -> Self;
    fn atan2(self, x: Self) -> Self;
    fn powf(self, b: Self) -> Self;
    fn min(self, b: Self) -> Self;
    fn max(self, b: Self) -> Self;
}

macro_rules! real {
    ($t:ty, $exp:expr, $sin:expr, $cos:expr) => {
        impl Real for $t {
            fn of(v: f64) -> Self {
                v as $t
            }
            fn to_f64(self) -> f64 {
                self as f64
            }
            fn floor(self) -> Self {
                <$t>::floor(self)
            }
            fn exp(self) -> Self {
                $exp(self)
            }
            fn ln(self) -> Self {
                <$t>::ln(self)
            }
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            fn abs(self) -> Self {
                <$t>::abs(self)
            }
            fn sin(self) -> Self {
                $sin(self)
            }
            fn cos(self) -> Self {
                $cos(self)
            }
            fn tan(self) -> Self {
                <$t>::tan(self)
            }
            fn atan2(self, x: Self) -> Self {
                <$t>::atan2(self, x)
            }
            fn powf(self, b: Self) -> Self {
                <$t>::powf(self, b)
            }
            fn min(self, b: Self) -> Self {
                <$t>::min(self, b)
            }
            fn max(self, b: Self) -> Self {
                <$t>::max(self, b)
            }
        }
    };
}
// `f32` (the backends' CPU evaluators) takes the branch-free kernels below; `f64` (the
// reference values) libm's.
real!(f32, exp_f32, sin_f32, cos_f32);
real!(f64, f64::exp, f64::sin, f64::cos);

/// `a^b` as the language defines it. Twin of `expr_pow` in shaders/common.wgsl: `pow` for
/// a > 0; for a = 0, 0 (b > 0), 1 (b = 0) or 1/a (b < 0, infinite); NaN (as `sqrt(a)`)
/// for a < 0, where only small integer exponents (multiplications) are defined.
pub fn pow<R: Real>(a: R, b: R) -> R {
    let zero = R::of(0.0);
    if a > zero {
        a.powf(b)
    } else if a == zero {
        if b > zero {
            zero
        } else if b == zero {
            R::of(1.0)
        } else {
            R::of(1.0) / a
        }
    } else {
        a.sqrt()
    }
}

/// −1, 0 or 1 (0 at ±0, unlike `f32::signum`). Twin of WGSL `sign`.
pub fn sign<R: Real>(a: R) -> R {
    let zero = R::of(0.0);
    if a > zero {
        R::of(1.0)
    } else if a < zero {
        R::of(-1.0)
    } else {
        zero
    }
}

/// `a^n` by multiplications left to right, as the generated WGSL writes it.
pub fn powi<R: Real>(a: R, n: i32) -> R {
    let mut r = a;
    for _ in 1..n.unsigned_abs() {
        r = r * a;
    }
    if n < 0 {
        R::of(1.0) / r
    } else {
        r
    }
}

/// `e^x` in `f32`, branch-free and in plain arithmetic (no FMA, no libm call), so that a
/// loop over lanes of it vectorizes and every machine gives the same bits: `x = k·ln 2 + r`
/// with `k` the nearest integer to `x·log2 e` and `r` by a two-part (Cody–Waite) `ln 2`,
/// `e^r` by Cephes' degree-7 polynomial on `|r| ≤ ½ ln 2`, then `· 2^k` as two exact
/// powers of two (so a subnormal result is rounded once). Within 1 ulp of `e^x`
/// (0.96 measured, against `f64` over every 61st `f32` of `[−104, 89]`, `real::tests`); above
/// 88.72284 it is `+∞`, below −103.98 `0`, NaN for NaN, as `f32::exp`.
#[inline(always)]
pub fn exp_f32(x: f32) -> f32 {
    // Beyond these every result is ∞ or 0 already; clamping keeps `k` in i32 and the two
    // powers of two normal. NaN stays NaN.
    let x = x.clamp(-104.0, 89.0);
    // Round to nearest by adding and subtracting 1.5·2^23 (|x·log2 e| < 2^22).
    const ROUND: f32 = 12_582_912.0;
    let kf = (x * std::f32::consts::LOG2_E + ROUND) - ROUND;
    let r = (x - kf * 0.693_359_4) - kf * -2.121_944_4e-4;
    let z = r * r;
    let p = ((((((1.987_569_1e-4 * r + 1.398_2e-3) * r + 8.333_452e-3) * r + 4.166_579_6e-2) * r
        + 1.666_666_5e-1)
        * r
        + 0.5)
        * z
        + r)
        + 1.0;
    // k in [−150, 128] (NaN: 0): 2^k as 2^(k − k/2) · 2^(k/2), each a normal f32.
    let k = kf as i32;
    let k1 = k >> 1;
    let k2 = k - k1;
    let s1 = f32::from_bits(((k1 + 127) << 23) as u32);
    let s2 = f32::from_bits(((k2 + 127) << 23) as u32);
    (p * s1) * s2
}

/// Below this magnitude [`sin_f32`] and [`cos_f32`] take their branch-free lanes
/// ([`sin_reduced`], [`cos_reduced`]); above it (and for ∞, NaN) `f64`'s libm, rounded to `f32`.
pub const SIN_COS_FAST_LIMIT: f32 = 1_048_576.0;

/// `sin(x)` (`shift` 0) or `−cos(x)` (`shift` ½) for `|x| ≤` [`SIN_COS_FAST_LIMIT`], in
/// branch-free arithmetic (no FMA, no libm call): `x = (k + shift)·π + r` in `f64`, `k` the
/// nearest integer to `x/π − shift` and `r = (x − m·P1) − m·P2` with `m = k + shift` and
/// `π = P1 + P2`, `P1` of 32 significant bits (so `m·P1` is exact for `|m| < 2^20`); then
/// `sin r` on `|r| ≤ π/2` by its Taylor polynomial to `r^13` in `f32` (truncation below
/// 7e-10), signed by `(−1)^k`. Outside that range the result is meaningless: [`sin_f32`]
/// and [`cos_f32`] take the slow path there.
#[inline(always)]
fn sin_shifted(x: f32, shift: f64) -> f32 {
    // Round to nearest by adding and subtracting 1.5·2^52.
    const ROUND: f64 = 6_755_399_441_055_744.0;
    const P1: f64 = 3.141_592_653_468_251_2;
    const P2: f64 = 1.215_420_101_301_238_4e-10;
    let xd = f64::from(x);
    let kd = ((xd * std::f64::consts::FRAC_1_PI - shift) + ROUND) - ROUND;
    let m = kd + shift;
    let r = ((xd - m * P1) - m * P2) as f32;
    let z = r * r;
    let p = (((((1.605_904_4e-10 * z - 2.505_210_8e-8) * z + 2.755_731_9e-6) * z - 1.984_127e-4)
        * z
        + 8.333_333e-3)
        * z
        - 0.166_666_67)
        * z
        * r
        + r;
    // sin(±0) = ±0 (the sum above gives +0 for −0).
    let p = if r == 0.0 { r } else { p };
    let odd = ((kd as i32) & 1) as u32;
    f32::from_bits(p.to_bits() ^ (odd << 31))
}

/// `sin x` for `|x| ≤` [`SIN_COS_FAST_LIMIT`] ([`sin_shifted`]).
#[inline(always)]
pub fn sin_reduced(x: f32) -> f32 {
    sin_shifted(x, 0.0)
}

/// Below this magnitude `cos x` rounds to 1 in `f32`: `1 − x²/2 + x⁴/24 − …` lies above
/// the midpoint `1 − 2^-25` between 1 and the `f32` below it for `|x| < 2^-12`.
const COS_IS_ONE: f32 = 1.0 / 4096.0;

/// `cos x = −(−1)^k sin r` for `x = (k + ½)π + r`, `|x| ≤` [`SIN_COS_FAST_LIMIT`]
/// ([`sin_shifted`]); exactly 1 for `|x| <` [`COS_IS_ONE`], where the polynomial at
/// `r ≈ −π/2` gives `1 − 2^-24` (one compare and select per lane).
#[inline(always)]
pub fn cos_reduced(x: f32) -> f32 {
    let c = -sin_shifted(x, 0.5);
    if x.abs() < COS_IS_ONE {
        1.0
    } else {
        c
    }
}

/// Whether [`sin_reduced`] and [`cos_reduced`] hold for `x` (false for NaN and ±∞).
#[inline(always)]
pub fn sin_cos_fast(x: f32) -> bool {
    x.abs() <= SIN_COS_FAST_LIMIT
}

/// `sin x` in `f32`: [`sin_reduced`] where [`sin_cos_fast`], else `f64`'s `sin`
/// rounded. Within 2.5 ulp of `sin x` (2.24 measured, against `f64` over every 113th `f32`
/// of `[−2^20, 2^20]`, `real::tests`).
pub fn sin_f32(x: f32) -> f32 {
    if sin_cos_fast(x) {
        sin_reduced(x)
    } else {
        f64::from(x).sin() as f32
    }
}

/// `cos x` in `f32`, as [`sin_f32`].
pub fn cos_f32(x: f32) -> f32 {
    if sin_cos_fast(x) {
        cos_reduced(x)
    } else {
        f64::from(x).cos() as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The spacing of `f32` values at `v` (the subnormal spacing below the normal range).
    fn ulp(v: f64) -> f64 {
        let a = v.abs().max(f64::from(f32::MIN_POSITIVE));
        2f64.powi(a.log2().floor() as i32 - 23)
    }

    /// Every `stride`-th `f32` from `lo` to `hi` (both finite, same sign or zero).
    fn every(lo: f32, hi: f32, stride: u32) -> impl Iterator<Item = f32> {
        let (a, b) = (lo.abs().to_bits(), hi.abs().to_bits());
        let (from, to, sign) = if lo >= 0.0 { (a, b, 1.0) } else { (b, a, -1.0) };
        (from..=to)
            .step_by(stride as usize)
            .map(move |bits| sign * f32::from_bits(bits))
    }

    #[test]
    fn exp_is_within_one_ulp_of_f64_over_its_range() {
        let mut worst = (0f64, 0f32);
        for x in every(-104.0, 0.0, 61).chain(every(0.0, 89.0, 61)) {
            let exact = f64::from(x).exp();
            let got = exp_f32(x);
            if exact > f64::from(f32::MAX) * (1.0 + 2f64.powi(-25)) {
                assert_eq!(got, f32::INFINITY, "exp({x})");
                continue;
            }
            let err = (f64::from(got) - exact).abs() / ulp(exact);
            if err > worst.0 {
                worst = (err, x);
            }
        }
        // Measured: 0.96 ulp (at −28.067587).
        assert!(worst.0 <= 1.0, "exp: {} ulp at {}", worst.0, worst.1);
        // A wrong kernel fails the same comparison: e^x without the polynomial's last term.
        let wrong = |x: f32| exp_f32(x) * (1.0 + 2e-7);
        let err = (f64::from(wrong(0.3)) - 0.3f64.exp()).abs() / ulp(0.3f64.exp());
        assert!(err > 1.0, "the comparator must see a 2e-7 error: {err}");
    }

    #[test]
    fn exp_special_values_are_libms() {
        for x in [
            f32::INFINITY,
            f32::NEG_INFINITY,
            0.0,
            -0.0,
            1.0,
            88.72283,
            88.722_84,
            88.7229,
            89.0,
            1e30,
            -87.33655,
            -100.0,
            -103.97,
            -103.973,
            -103.98,
            -104.0,
            -1e30,
            f32::MAX,
            f32::MIN,
            f32::MIN_POSITIVE,
        ] {
            let (got, libm) = (exp_f32(x), x.exp());
            // The same class: ∞, 0, subnormal or normal, and at 0 exactly 1.
            assert_eq!(got.classify(), libm.classify(), "exp({x}): {got} vs {libm}");
            assert!(
                (f64::from(got) - f64::from(libm)).abs() <= ulp(f64::from(libm)) || got == libm,
                "exp({x}): {got} vs {libm}"
            );
        }
        assert_eq!(exp_f32(0.0), 1.0);
        assert!(exp_f32(f32::NAN).is_nan());
        // Where the result turns infinite and where it turns 0: at libm's thresholds.
        for x in every(88.72, 88.73, 1) {
            assert_eq!(exp_f32(x).is_infinite(), x.exp().is_infinite(), "exp({x})");
        }
        for x in every(-103.99, -103.96, 1) {
            assert_eq!(exp_f32(x) == 0.0, x.exp() == 0.0, "exp({x})");
        }
    }

    #[test]
    fn sin_and_cos_are_within_two_and_a_half_ulp_of_f64() {
        let (mut worst_sin, mut worst_cos) = ((0f64, 0f32), (0f64, 0f32));
        let limit = SIN_COS_FAST_LIMIT;
        let slow = [1_048_577.0f32, -3.0e6, 1e20, -3.4e38];
        for x in every(-limit, 0.0, 113)
            .chain(every(0.0, limit, 113))
            .chain(slow)
        {
            let xd = f64::from(x);
            for (got, exact, worst) in [
                (sin_f32(x), xd.sin(), &mut worst_sin),
                (cos_f32(x), xd.cos(), &mut worst_cos),
            ] {
                let err = (f64::from(got) - exact).abs() / ulp(exact);
                if err > worst.0 {
                    *worst = (err, x);
                }
            }
        }
        // Measured: sin 2.24 ulp (at −55202.65), cos 2.18 ulp (at −97379.87).
        assert!(
            worst_sin.0 <= 2.5,
            "sin: {} ulp at {}",
            worst_sin.0,
            worst_sin.1
        );
        assert!(
            worst_cos.0 <= 2.5,
            "cos: {} ulp at {}",
            worst_cos.0,
            worst_cos.1
        );
        // The comparator sees a relative error of 4e-7 (6 ulp at sin 0.5).
        let wrong = f64::from(sin_f32(0.5) * (1.0 + 4e-7));
        assert!((wrong - 0.5f64.sin()).abs() / ulp(0.5f64.sin()) > 2.5);
        for x in [f32::INFINITY, f32::NEG_INFINITY, f32::NAN] {
            assert!(sin_f32(x).is_nan() && cos_f32(x).is_nan(), "{x}");
        }
        assert_eq!(sin_f32(0.0), 0.0);
        assert_eq!(cos_f32(0.0), 1.0);
        assert_eq!(sin_f32(-0.0).to_bits(), (-0.0f32).to_bits());
        assert_eq!(sin_f32(1e-30), 1e-30);
    }

    #[test]
    fn cos_is_exactly_one_where_it_rounds_to_one() {
        // Every f32 below 2^-12 in magnitude: libm's f64 cos rounded to f32 is 1, and so
        // is cos_f32 (the polynomial alone gives 1 − 2^-24 at 0: the select is needed).
        for x in every(0.0, COS_IS_ONE, 1 << 10).chain([0.0, 1e-30, f32::MIN_POSITIVE]) {
            for x in [x, -x] {
                if x.abs() >= COS_IS_ONE {
                    continue;
                }
                assert_eq!(f64::from(x).cos() as f32, 1.0, "libm at {x}");
                assert_eq!(cos_f32(x), 1.0, "cos({x})");
            }
        }
        assert_eq!(-sin_shifted(0.0, 0.5), 1.0 - 2f32.powi(-24));
        // At and just past the threshold the polynomial takes over, within its 2.5 ulp.
        for x in every(COS_IS_ONE, 2.0 * COS_IS_ONE, 1 << 12) {
            let exact = f64::from(x).cos();
            let err = (f64::from(cos_f32(x)) - exact).abs() / ulp(exact);
            assert!(err <= 2.5, "cos({x}): {err} ulp");
        }
    }
}
