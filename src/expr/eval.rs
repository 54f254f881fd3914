//! Evaluating a tape on the CPU, in `f32` (the twin of the generated WGSL, one primitive
//! for one primitive, in the same order) or in `f64` (for reference values and tests).

use std::cell::RefCell;
use std::ops::{Add, Div, Mul, Neg, Sub};

use super::program::{Op, Program, Slot};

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

/// The result of `op`, given its operands' values through `v` (variables are not
/// operations with operands: the caller supplies them).
pub fn apply<R: Real>(op: &Op, v: impl Fn(Slot) -> R) -> R {
    match *op {
        Op::Const(c) => R::of(c),
        Op::Var(_) => unreachable!("variables are supplied by the caller"),
        Op::Neg(a) => -v(a),
        Op::Add(a, b) => v(a) + v(b),
        Op::Sub(a, b) => v(a) - v(b),
        Op::Mul(a, b) => v(a) * v(b),
        Op::Div(a, b) => v(a) / v(b),
        Op::PowI(a, n) => powi(v(a), n),
        Op::Pow(a, b) => pow(v(a), v(b)),
        Op::Exp(a) => v(a).exp(),
        Op::Ln(a) => v(a).ln(),
        Op::Sqrt(a) => v(a).sqrt(),
        Op::Abs(a) => v(a).abs(),
        Op::Sign(a) => sign(v(a)),
        Op::Sin(a) => v(a).sin(),
        Op::Cos(a) => v(a).cos(),
        Op::Tan(a) => v(a).tan(),
        Op::Atan2(a, b) => v(a).atan2(v(b)),
        Op::Min(a, b) => v(a).min(v(b)),
        Op::Max(a, b) => v(a).max(v(b)),
        Op::SelectLe(a, b, t, f) => {
            if v(a) <= v(b) {
                v(t)
            } else {
                v(f)
            }
        }
    }
}

thread_local! {
    static SCRATCH: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
}

impl Program {
    /// Evaluates every operation with variables `vars`, writing the outputs to `out`.
    pub fn eval_into<R: Real>(&self, vars: &[R], slots: &mut Vec<R>, out: &mut [R]) {
        slots.clear();
        for op in &self.ops {
            let value = match *op {
                Op::Var(k) => vars[k],
                _ => apply(op, |s| slots[s as usize]),
            };
            slots.push(value);
        }
        for (o, &s) in out.iter_mut().zip(&self.outputs) {
            *o = slots[s as usize];
        }
    }

    /// The outputs in `f64`.
    pub fn eval_f64(&self, vars: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; self.outputs.len()];
        self.eval_into(vars, &mut Vec::with_capacity(self.ops.len()), &mut out);
        out
    }

    /// The outputs in `f32`, as the generated WGSL computes them (a per-thread scratch
    /// buffer, so per-cell calls allocate nothing).
    pub fn eval_f32<const N: usize>(&self, vars: &[f32]) -> [f32; N] {
        let mut out = [0.0; N];
        SCRATCH.with(|s| self.eval_into(vars, &mut s.borrow_mut(), &mut out));
        out
    }
}
