//! The tape: an expression as straight-line primitive operations (SSA), the derivative
//! appended as more operations of the same kind (built by `lower.rs`), and what each
//! operation computes ([`apply`]). Both evaluators (`eval.rs`) and the WGSL generator
//! (`wgsl.rs`) walk the same list, one primitive at a time.

pub use super::parse::MAX_OPS;
use super::real::{pow, powi, sign, Real};

/// Index of an operation's result.
pub type Slot = u32;

/// Largest integer exponent turned into multiplications.
pub const MAX_INTEGER_POWER: i32 = 16;

/// `log10(e)`, the factor that turns `ln` into `log10`.
pub const LOG10_E: f64 = std::f64::consts::LOG10_E;

/// One primitive operation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Op {
    Const(f64),
    /// Variable `k`.
    Var(usize),
    Neg(Slot),
    Add(Slot, Slot),
    Sub(Slot, Slot),
    Mul(Slot, Slot),
    Div(Slot, Slot),
    /// `a^n` by `|n| − 1` multiplications, left to right (then `1 / ·` for n < 0).
    PowI(Slot, i32),
    /// `a^b`; see `real::pow` for a ≤ 0.
    Pow(Slot, Slot),
    Exp(Slot),
    Ln(Slot),
    Sqrt(Slot),
    Abs(Slot),
    /// −1, 0 or 1.
    Sign(Slot),
    Sin(Slot),
    Cos(Slot),
    Tan(Slot),
    /// `atan2(y, x)`.
    Atan2(Slot, Slot),
    Min(Slot, Slot),
    Max(Slot, Slot),
    /// `if a <= b { t } else { f }`.
    SelectLe(Slot, Slot, Slot, Slot),
}

impl Op {
    /// The operands, in order.
    pub fn inputs(&self) -> Vec<Slot> {
        match *self {
            Op::Const(_) | Op::Var(_) => vec![],
            Op::Neg(a)
            | Op::PowI(a, _)
            | Op::Exp(a)
            | Op::Ln(a)
            | Op::Sqrt(a)
            | Op::Abs(a)
            | Op::Sign(a)
            | Op::Sin(a)
            | Op::Cos(a)
            | Op::Tan(a) => vec![a],
            Op::Add(a, b)
            | Op::Sub(a, b)
            | Op::Mul(a, b)
            | Op::Div(a, b)
            | Op::Pow(a, b)
            | Op::Atan2(a, b)
            | Op::Min(a, b)
            | Op::Max(a, b) => vec![a, b],
            Op::SelectLe(a, b, t, f) => vec![a, b, t, f],
        }
    }

    pub(super) fn map(&self, f: impl Fn(Slot) -> Slot) -> Op {
        match *self {
            Op::Const(c) => Op::Const(c),
            Op::Var(k) => Op::Var(k),
            Op::Neg(a) => Op::Neg(f(a)),
            Op::Add(a, b) => Op::Add(f(a), f(b)),
            Op::Sub(a, b) => Op::Sub(f(a), f(b)),
            Op::Mul(a, b) => Op::Mul(f(a), f(b)),
            Op::Div(a, b) => Op::Div(f(a), f(b)),
            Op::PowI(a, n) => Op::PowI(f(a), n),
            Op::Pow(a, b) => Op::Pow(f(a), f(b)),
            Op::Exp(a) => Op::Exp(f(a)),
            Op::Ln(a) => Op::Ln(f(a)),
            Op::Sqrt(a) => Op::Sqrt(f(a)),
            Op::Abs(a) => Op::Abs(f(a)),
            Op::Sign(a) => Op::Sign(f(a)),
            Op::Sin(a) => Op::Sin(f(a)),
            Op::Cos(a) => Op::Cos(f(a)),
            Op::Tan(a) => Op::Tan(f(a)),
            Op::Atan2(a, b) => Op::Atan2(f(a), f(b)),
            Op::Min(a, b) => Op::Min(f(a), f(b)),
            Op::Max(a, b) => Op::Max(f(a), f(b)),
            Op::SelectLe(a, b, t, e) => Op::SelectLe(f(a), f(b), f(t), f(e)),
        }
    }

    /// A hashable identity (constants by their bits).
    pub(super) fn key(&self) -> (u8, [u64; 4]) {
        let ins = self.inputs();
        let slot = |k: usize| ins.get(k).map_or(0, |&s| u64::from(s));
        let tag = match self {
            Op::Const(c) => return (0, [c.to_bits(), 0, 0, 0]),
            Op::Var(k) => return (1, [*k as u64, 0, 0, 0]),
            Op::PowI(a, n) => return (2, [u64::from(*a), *n as u64, 0, 0]),
            Op::Neg(_) => 3,
            Op::Add(..) => 4,
            Op::Sub(..) => 5,
            Op::Mul(..) => 6,
            Op::Div(..) => 7,
            Op::Pow(..) => 8,
            Op::Exp(_) => 9,
            Op::Ln(_) => 10,
            Op::Sqrt(_) => 11,
            Op::Abs(_) => 12,
            Op::Sign(_) => 13,
            Op::Sin(_) => 14,
            Op::Cos(_) => 15,
            Op::Tan(_) => 16,
            Op::Atan2(..) => 17,
            Op::Min(..) => 18,
            Op::Max(..) => 19,
            Op::SelectLe(..) => 20,
        };
        (tag, [slot(0), slot(1), slot(2), slot(3)])
    }
}

/// A compiled expression: operations in evaluation order and the slots it returns.
#[derive(Debug, Clone, PartialEq)]
pub struct Program {
    /// The source text (for messages and `covgrid check`).
    pub source: String,
    /// Number of variables (the evaluators take that many values).
    pub vars: usize,
    pub ops: Vec<Op>,
    /// The results, e.g. `[f]` or `[f, f']`.
    pub outputs: Vec<Slot>,
    /// Which variables some output depends on.
    pub(super) depends: Vec<bool>,
}

impl Program {
    /// Whether some output depends on variable `k`.
    pub fn depends_on(&self, k: usize) -> bool {
        self.depends.get(k).copied().unwrap_or(false)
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
