//! Evaluating a tape on the CPU, in `f32` (the twin of the generated WGSL, one primitive
//! for one primitive, in the same order) or in `f64` (for reference values and tests).

use super::program::{apply, Op, Program};
use super::real::Real;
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
