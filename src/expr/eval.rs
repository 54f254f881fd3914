//! Evaluating a tape on the CPU, in `f32` (the twin of the generated WGSL, one primitive
//! for one primitive, in the same order) or in `f64` (for reference values and tests),
//! one point at a time, or in `f32` over blocks of points ([`Lanes`], the CPU fast path's
//! evaluator: the same primitives, operation by operation over the block).

use super::program::{apply, Op, Program, Slot};
use super::real::{
    cos_f32, cos_reduced, exp_f32, pow, powi, sign, sin_cos_fast, sin_f32, sin_reduced, Real,
};
use std::cell::RefCell;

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

/// Cells per block of [`Lanes`]: each operation runs over this many values at once.
pub const LANES: usize = 64;

/// A tape evaluated over blocks of up to [`LANES`] points at once (structure of arrays),
/// in `f32`: every operation runs as one loop over the block, with the same primitive per
/// lane as [`Program::eval_f32`] (so each lane's result is bit-identical to it).
/// Operations that depend only on the *uniform* variables (constants, and variables that
/// are the same for every point of a block, such as `t`, or `y` along a row) are computed
/// once in [`Lanes::set_uniform`], not per block.
#[derive(Debug, Clone)]
pub struct Lanes {
    /// Per operation: whether it depends on the uniform variables alone.
    uniform: Vec<bool>,
    /// Which variables are uniform.
    uniform_vars: Vec<bool>,
    /// `LANES` values per operation, operation by operation.
    values: Vec<f32>,
    /// The points of the last [`Lanes::eval`].
    n: usize,
}

impl Lanes {
    /// The evaluator of `program`, variables `k` with `uniform_vars[k]` taken as uniform.
    /// Its uniform operations are unset until [`Lanes::set_uniform`].
    pub fn new(program: &Program, uniform_vars: &[bool]) -> Lanes {
        let mut uniform = Vec::with_capacity(program.ops.len());
        for op in &program.ops {
            let u = match *op {
                Op::Const(_) => true,
                Op::Var(k) => uniform_vars.get(k).copied().unwrap_or(false),
                _ => op.inputs().iter().all(|&s| uniform[s as usize]),
            };
            uniform.push(u);
        }
        Lanes {
            uniform,
            uniform_vars: uniform_vars.to_vec(),
            values: vec![0.0; program.ops.len() * LANES],
            n: 0,
        }
    }

    /// Computes the uniform operations from `vars` (only the uniform variables' entries
    /// are read), each once, and spreads them over the lanes.
    pub fn set_uniform(&mut self, program: &Program, vars: &[f32]) {
        for (s, op) in program.ops.iter().enumerate() {
            if !self.uniform[s] {
                continue;
            }
            let (before, rest) = self.values.split_at_mut(s * LANES);
            let value = match *op {
                Op::Var(k) => vars[k],
                _ => apply(op, |a| before[a as usize * LANES]),
            };
            rest[..LANES].fill(value);
        }
    }

    /// Evaluates the varying operations over `n ≤ LANES` points, variable `k` (not
    /// uniform) taking `varying(k)[..n]`. The outputs are then [`Lanes::output`].
    pub fn eval<'a>(&mut self, program: &Program, n: usize, varying: impl Fn(usize) -> &'a [f32]) {
        assert!(n <= LANES, "at most {LANES} points per block");
        self.n = n;
        for (s, op) in program.ops.iter().enumerate() {
            if self.uniform[s] {
                continue;
            }
            let (before, rest) = self.values.split_at_mut(s * LANES);
            let out = &mut rest[..n];
            let v = |a: Slot| &before[a as usize * LANES..][..n];
            match *op {
                Op::Const(_) => unreachable!("constants are uniform"),
                Op::Var(k) => {
                    debug_assert!(!self.uniform_vars[k]);
                    out.copy_from_slice(&varying(k)[..n]);
                }
                Op::Neg(a) => map1(out, v(a), |x| -x),
                Op::Add(a, b) => map2(out, v(a), v(b), |x, y| x + y),
                Op::Sub(a, b) => map2(out, v(a), v(b), |x, y| x - y),
                Op::Mul(a, b) => map2(out, v(a), v(b), |x, y| x * y),
                Op::Div(a, b) => map2(out, v(a), v(b), |x, y| x / y),
                Op::PowI(a, p) => map1(out, v(a), |x| powi(x, p)),
                Op::Pow(a, b) => map2(out, v(a), v(b), pow),
                Op::Exp(a) => map1(out, v(a), exp_f32),
                Op::Ln(a) => map1(out, v(a), Real::ln),
                Op::Sqrt(a) => map1(out, v(a), Real::sqrt),
                Op::Abs(a) => map1(out, v(a), Real::abs),
                Op::Sign(a) => map1(out, v(a), sign),
                Op::Sin(a) => sin_cos_lanes(out, v(a), sin_reduced, sin_f32),
                Op::Cos(a) => sin_cos_lanes(out, v(a), cos_reduced, cos_f32),
                Op::Tan(a) => map1(out, v(a), Real::tan),
                Op::Atan2(a, b) => map2(out, v(a), v(b), Real::atan2),
                Op::Min(a, b) => map2(out, v(a), v(b), Real::min),
                Op::Max(a, b) => map2(out, v(a), v(b), Real::max),
                Op::SelectLe(a, b, t, f) => {
                    let (a, b, t, f) = (v(a), v(b), v(t), v(f));
                    for (k, o) in out.iter_mut().enumerate() {
                        *o = if a[k] <= b[k] { t[k] } else { f[k] };
                    }
                }
            }
        }
    }

    /// Output `k` of the last [`Lanes::eval`], one value per point.
    pub fn output(&self, program: &Program, k: usize) -> &[f32] {
        &self.values[program.outputs[k] as usize * LANES..][..self.n]
    }
}

fn map1(out: &mut [f32], a: &[f32], f: impl Fn(f32) -> f32) {
    for (o, &a) in out.iter_mut().zip(a) {
        *o = f(a);
    }
}

/// `sin` or `cos` over the lanes: the branch-free `fast` on every lane (a loop that
/// vectorizes), then `full` again on the lanes outside its range (`sin_cos_fast`), which
/// gives each lane exactly `full`'s value.
fn sin_cos_lanes(out: &mut [f32], a: &[f32], fast: impl Fn(f32) -> f32, full: fn(f32) -> f32) {
    let mut slow = false;
    for (o, &a) in out.iter_mut().zip(a) {
        *o = fast(a);
        slow |= !sin_cos_fast(a);
    }
    if slow {
        for (o, &a) in out.iter_mut().zip(a) {
            if !sin_cos_fast(a) {
                *o = full(a);
            }
        }
    }
}

fn map2(out: &mut [f32], a: &[f32], b: &[f32], f: impl Fn(f32, f32) -> f32) {
    for ((o, &a), &b) in out.iter_mut().zip(a).zip(b) {
        *o = f(a, b);
    }
}
