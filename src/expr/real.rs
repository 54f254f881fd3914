//! The arithmetic of the evaluators, for `f32` (the twin of the generated WGSL) and `f64`:
//! the [`Real`] trait and the functions whose WGSL builtins differ from Rust's
//! (`pow` for a ≤ 0, `sign`, small integer powers).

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
    ($t:ty) => {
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
                <$t>::exp(self)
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
                <$t>::sin(self)
            }
            fn cos(self) -> Self {
                <$t>::cos(self)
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
real!(f32);
real!(f64);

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
