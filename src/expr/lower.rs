//! Lowering a parsed expression to a [`Program`].
//!
//! Lowering folds constant subtrees in `f64` (so `2*pi` is one constant on both backends),
//! shares identical operations, turns small integer powers into multiplications, and
//! rewrites `log10` and `clamp` into primitives. Forward-mode differentiation walks the
//! tape once and emits, for every operation that depends on the variable, the operations
//! of its derivative (`d(a·b) = da·b + a·db`, ...), skipping terms that are structurally
//! zero. Unused operations are dropped at the end.

use std::collections::HashMap;

use super::parse::{error, excerpt, number, BinOp, Func, Node, NodeKind, Span};
use super::program::{apply, Op, Program, Slot, LOG10_E, MAX_INTEGER_POWER, MAX_OPS};
use crate::Result;

/// Builds a tape with folding and sharing.
struct Builder<'a> {
    source: &'a str,
    vars: usize,
    ops: Vec<Op>,
    spans: Vec<Span>,
    index: HashMap<(u8, [u64; 4]), Slot>,
    /// The operations from this index on belong to the derivative (for messages).
    derivative_from: usize,
}

impl Builder<'_> {
    fn constant_of(&self, s: Slot) -> Option<f64> {
        match self.ops[s as usize] {
            Op::Const(c) => Some(c),
            _ => None,
        }
    }

    fn is(&self, s: Slot, value: f64) -> bool {
        self.constant_of(s) == Some(value)
    }

    /// Appends `op` (or finds it), folding it when all operands are constants.
    fn push(&mut self, op: Op, span: &Span) -> Result<Slot> {
        let ins = op.inputs();
        let op = if !ins.is_empty() && ins.iter().all(|&s| self.constant_of(s).is_some()) {
            let v = apply(&op, |s| self.constant_of(s).unwrap_or(0.0));
            if !v.is_finite() {
                let quoted = excerpt(&self.source[span.clone()]);
                let message = if self.ops.len() >= self.derivative_from {
                    format!("the derivative of '{quoted}' has a constant part that is {v}")
                } else {
                    format!("'{quoted}' is {v}, not a finite number")
                };
                return Err(error(self.source, span.start, message));
            }
            Op::Const(v)
        } else {
            op
        };
        let key = op.key();
        if let Some(&s) = self.index.get(&key) {
            return Ok(s);
        }
        if self.ops.len() >= MAX_OPS {
            return Err(error(
                self.source,
                span.start,
                format!("the expression is too long (more than {MAX_OPS} operations)"),
            ));
        }
        let s = self.ops.len() as Slot;
        self.ops.push(op);
        self.spans.push(span.clone());
        self.index.insert(key, s);
        Ok(s)
    }

    fn constant(&mut self, v: f64, span: &Span) -> Result<Slot> {
        self.push(Op::Const(v), span)
    }

    /// `a^b`: multiplications for a small integer constant `b`. A constant base with a
    /// variable exponent must be above 0: `0^b` is a step (1 at b = 0, 0 above) and a
    /// negative base gives NaN, for a density and a cost alike.
    fn power(&mut self, a: Slot, b: Slot, span: &Span) -> Result<Slot> {
        match (self.constant_of(a), self.constant_of(b)) {
            (_, Some(e)) if e.fract() == 0.0 && e.abs() <= f64::from(MAX_INTEGER_POWER) => {
                return match e as i32 {
                    0 => self.constant(1.0, span),
                    1 => Ok(a),
                    n => self.push(Op::PowI(a, n), span),
                };
            }
            (Some(base), None) if base <= 0.0 => {
                return Err(error(
                    self.source,
                    span.start,
                    format!(
                        "'{}' raises {} to a variable power: the base of a power \
                         whose exponent varies must be above 0",
                        excerpt(&self.source[span.clone()]),
                        number(base)
                    ),
                ));
            }
            _ => {}
        }
        self.push(Op::Pow(a, b), span)
    }

    /// `a / b`; a constant `b` of 0 is an error (a density and a cost alike).
    fn divide(&mut self, a: Slot, b: Slot, span: &Span) -> Result<Slot> {
        if self.is(b, 0.0) {
            return Err(error(
                self.source,
                span.start,
                format!("'{}' divides by 0", excerpt(&self.source[span.clone()])),
            ));
        }
        self.push(Op::Div(a, b), span)
    }

    fn lower(&mut self, node: &Node) -> Result<Slot> {
        let span = &node.span;
        match &node.kind {
            NodeKind::Number(v) => self.constant(*v, span),
            NodeKind::Var(k) => self.push(Op::Var(*k), span),
            NodeKind::Neg(a) => {
                let a = self.lower(a)?;
                self.push(Op::Neg(a), span)
            }
            NodeKind::Chain(first, rest) => {
                let mut left = self.lower(first)?;
                for (op, term) in rest {
                    let right = self.lower(term)?;
                    // The span of the chain so far, as a left-nested tree would have it.
                    let span = &(span.start..term.span.end);
                    left = match op {
                        BinOp::Add => self.push(Op::Add(left, right), span)?,
                        BinOp::Sub => self.push(Op::Sub(left, right), span)?,
                        BinOp::Mul => self.push(Op::Mul(left, right), span)?,
                        BinOp::Div => self.divide(left, right, span)?,
                    };
                }
                Ok(left)
            }
            NodeKind::Pow(a, b) => {
                let (a, b) = (self.lower(a)?, self.lower(b)?);
                self.power(a, b, span)
            }
            NodeKind::Call(func, args) => {
                let a: Vec<Slot> = args.iter().map(|n| self.lower(n)).collect::<Result<_>>()?;
                match func {
                    Func::Exp => self.push(Op::Exp(a[0]), span),
                    Func::Ln => self.push(Op::Ln(a[0]), span),
                    Func::Log10 => {
                        let ln = self.push(Op::Ln(a[0]), span)?;
                        let k = self.constant(LOG10_E, span)?;
                        self.push(Op::Mul(ln, k), span)
                    }
                    Func::Sqrt => self.push(Op::Sqrt(a[0]), span),
                    Func::Abs => self.push(Op::Abs(a[0]), span),
                    Func::Sin => self.push(Op::Sin(a[0]), span),
                    Func::Cos => self.push(Op::Cos(a[0]), span),
                    Func::Tan => self.push(Op::Tan(a[0]), span),
                    Func::Atan2 => self.push(Op::Atan2(a[0], a[1]), span),
                    Func::Min => self.push(Op::Min(a[0], a[1]), span),
                    Func::Max => self.push(Op::Max(a[0], a[1]), span),
                    Func::Pow => self.power(a[0], a[1], span),
                    Func::Clamp => {
                        let low = self.push(Op::Max(a[0], a[1]), span)?;
                        self.push(Op::Min(low, a[2]), span)
                    }
                }
            }
        }
    }

    // Arithmetic on optional derivatives (None: structurally zero), simplifying 0 and 1.

    fn add(&mut self, a: Option<Slot>, b: Option<Slot>, span: &Span) -> Result<Option<Slot>> {
        Ok(match (a, b) {
            (None, x) | (x, None) => x,
            (Some(a), Some(b)) => Some(self.push(Op::Add(a, b), span)?),
        })
    }

    fn sub(&mut self, a: Option<Slot>, b: Option<Slot>, span: &Span) -> Result<Option<Slot>> {
        Ok(match (a, b) {
            (x, None) => x,
            (None, Some(b)) => Some(self.push(Op::Neg(b), span)?),
            (Some(a), Some(b)) => Some(self.push(Op::Sub(a, b), span)?),
        })
    }

    fn mul(&mut self, a: Slot, b: Option<Slot>, span: &Span) -> Result<Option<Slot>> {
        let Some(b) = b else { return Ok(None) };
        if self.is(a, 1.0) {
            return Ok(Some(b));
        }
        if self.is(b, 1.0) {
            return Ok(Some(a));
        }
        Ok(Some(self.push(Op::Mul(a, b), span)?))
    }

    fn div(&mut self, a: Option<Slot>, b: Slot, span: &Span) -> Result<Option<Slot>> {
        let Some(a) = a else { return Ok(None) };
        Ok(Some(self.push(Op::Div(a, b), span)?))
    }

    /// Forward mode: the derivative of every slot below `len` with respect to `var`.
    fn derivative(&mut self, var: usize, len: usize) -> Result<Vec<Option<Slot>>> {
        let mut d: Vec<Option<Slot>> = Vec::with_capacity(len);
        for s in 0..len {
            let span = self.spans[s].clone();
            let span = &span;
            let v = s as Slot;
            let op = self.ops[s];
            let dv = |k: Slot| d[k as usize];
            let ds = match op {
                Op::Const(_) => None,
                Op::Var(k) => (k == var).then(|| self.constant(1.0, span)).transpose()?,
                Op::Neg(a) => match dv(a) {
                    None => None,
                    Some(da) => Some(self.push(Op::Neg(da), span)?),
                },
                Op::Add(a, b) => self.add(dv(a), dv(b), span)?,
                Op::Sub(a, b) => self.sub(dv(a), dv(b), span)?,
                Op::Mul(a, b) => {
                    let (da, db) = (dv(a), dv(b));
                    let left = self.mul(b, da, span)?;
                    let right = self.mul(a, db, span)?;
                    self.add(left, right, span)?
                }
                Op::Div(a, b) => match dv(b) {
                    // (da − (a/b)·db) / b
                    None => self.div(dv(a), b, span)?,
                    Some(db) => {
                        let q_db = self.mul(v, Some(db), span)?;
                        let num = self.sub(dv(a), q_db, span)?;
                        self.div(num, b, span)?
                    }
                },
                Op::PowI(a, n) => match dv(a) {
                    None => None,
                    Some(da) => {
                        // n · a^(n−1) · da
                        let lower = match n - 1 {
                            0 => self.constant(1.0, span)?,
                            1 => a,
                            m => self.push(Op::PowI(a, m), span)?,
                        };
                        let n = self.constant(f64::from(n), span)?;
                        let scaled = self.mul(n, Some(lower), span)?.expect("some");
                        self.mul(scaled, Some(da), span)?
                    }
                },
                Op::Pow(a, b) => match (dv(a), dv(b)) {
                    (None, None) => None,
                    // b · a^(b−1) · da: finite at a = 0 for b ≥ 1, unlike the general form.
                    (Some(da), None) => {
                        let one = self.constant(1.0, span)?;
                        let b1 = self.push(Op::Sub(b, one), span)?;
                        let lower = self.power(a, b1, span)?;
                        let scaled = self.mul(b, Some(lower), span)?.expect("some");
                        self.mul(scaled, Some(da), span)?
                    }
                    // a^b · (db · ln a + b · da / a)
                    (da, db) => {
                        let ln = self.push(Op::Ln(a), span)?;
                        let left = self.mul(ln, db, span)?;
                        let b_da = self.mul(b, da, span)?;
                        let right = self.div(b_da, a, span)?;
                        let sum = self.add(left, right, span)?;
                        self.mul(v, sum, span)?
                    }
                },
                Op::Exp(a) => self.mul(v, dv(a), span)?,
                Op::Ln(a) => self.div(dv(a), a, span)?,
                Op::Sqrt(a) => match dv(a) {
                    None => None,
                    Some(da) => {
                        let two = self.constant(2.0, span)?;
                        let twice = self.push(Op::Mul(two, v), span)?;
                        self.div(Some(da), twice, span)?
                    }
                },
                Op::Abs(a) => match dv(a) {
                    None => None,
                    Some(da) => {
                        let sign = self.push(Op::Sign(a), span)?;
                        self.mul(sign, Some(da), span)?
                    }
                },
                Op::Sign(_) => None,
                Op::Sin(a) => match dv(a) {
                    None => None,
                    Some(da) => {
                        let cos = self.push(Op::Cos(a), span)?;
                        self.mul(cos, Some(da), span)?
                    }
                },
                Op::Cos(a) => match dv(a) {
                    None => None,
                    Some(da) => {
                        let sin = self.push(Op::Sin(a), span)?;
                        let prod = self.mul(sin, Some(da), span)?;
                        self.sub(None, prod, span)?
                    }
                },
                Op::Tan(a) => match dv(a) {
                    None => None,
                    Some(da) => {
                        // (1 + tan²) · da
                        let one = self.constant(1.0, span)?;
                        let sq = self.push(Op::Mul(v, v), span)?;
                        let sec2 = self.push(Op::Add(one, sq), span)?;
                        self.mul(sec2, Some(da), span)?
                    }
                },
                Op::Atan2(a, b) => match (dv(a), dv(b)) {
                    (None, None) => None,
                    // (b·da − a·db) / (a² + b²)
                    (da, db) => {
                        let left = self.mul(b, da, span)?;
                        let right = self.mul(a, db, span)?;
                        let num = self.sub(left, right, span)?;
                        let a2 = self.push(Op::Mul(a, a), span)?;
                        let b2 = self.push(Op::Mul(b, b), span)?;
                        let den = self.push(Op::Add(a2, b2), span)?;
                        self.div(num, den, span)?
                    }
                },
                Op::Min(a, b) => self.select(a, b, dv(a), dv(b), span)?,
                Op::Max(a, b) => self.select(b, a, dv(a), dv(b), span)?,
                Op::SelectLe(a, b, t, f) => {
                    if dv(t).is_none() && dv(f).is_none() {
                        None
                    } else {
                        let zero = self.constant(0.0, span)?;
                        let (dt, df) = (dv(t).unwrap_or(zero), dv(f).unwrap_or(zero));
                        Some(self.push(Op::SelectLe(a, b, dt, df), span)?)
                    }
                }
            };
            d.push(ds);
        }
        Ok(d)
    }

    /// `if a <= b { da } else { db }` (the derivative of min(a, b), and of max with the
    /// operands swapped).
    fn select(
        &mut self,
        a: Slot,
        b: Slot,
        then: Option<Slot>,
        other: Option<Slot>,
        span: &Span,
    ) -> Result<Option<Slot>> {
        if then.is_none() && other.is_none() {
            return Ok(None);
        }
        let zero = self.constant(0.0, span)?;
        let (t, f) = (then.unwrap_or(zero), other.unwrap_or(zero));
        Ok(Some(self.push(Op::SelectLe(a, b, t, f), span)?))
    }

    /// The program of `outputs`, without unused operations; every constant must fit `f32`.
    fn finish(self, outputs: Vec<Slot>) -> Result<Program> {
        let mut live = vec![false; self.ops.len()];
        for &s in &outputs {
            live[s as usize] = true;
        }
        for s in (0..self.ops.len()).rev() {
            if live[s] {
                for i in self.ops[s].inputs() {
                    live[i as usize] = true;
                }
            }
        }
        let mut remap = vec![0 as Slot; self.ops.len()];
        let mut ops = Vec::new();
        let mut depends = vec![false; self.vars];
        for (s, op) in self.ops.iter().enumerate() {
            if !live[s] {
                continue;
            }
            match *op {
                Op::Const(c) if (c as f32).is_infinite() => {
                    let quoted = excerpt(&self.source[self.spans[s].clone()]);
                    let message = if s >= self.derivative_from {
                        format!(
                            "the derivative of '{quoted}' has the constant {}, too large for f32",
                            number(c)
                        )
                    } else {
                        format!("'{quoted}' = {} is too large for f32", number(c))
                    };
                    return Err(error(self.source, self.spans[s].start, message));
                }
                Op::Var(k) => depends[k] = true,
                _ => {}
            }
            remap[s] = ops.len() as Slot;
            ops.push(op.map(|i| remap[i as usize]));
        }
        Ok(Program {
            source: self.source.to_string(),
            vars: self.vars,
            ops,
            outputs: outputs.iter().map(|&s| remap[s as usize]).collect(),
            depends,
        })
    }
}

impl Program {
    /// The program of `node` (parsed from `source` with `vars` variables) returning its
    /// value, its value times `scale`, and, with `derivative = Some(k)`, its derivative
    /// with respect to variable `k` (times `scale`) as a second output.
    pub fn compile(
        source: &str,
        node: &Node,
        vars: usize,
        scale: f64,
        derivative: Option<usize>,
    ) -> Result<Program> {
        let mut b = Builder {
            source,
            vars,
            ops: Vec::new(),
            spans: Vec::new(),
            index: HashMap::new(),
            derivative_from: usize::MAX,
        };
        let value = b.lower(node)?;
        let whole = node.span.clone();
        let scaled = |b: &mut Builder, s: Slot| -> Result<Slot> {
            if scale == 1.0 {
                return Ok(s);
            }
            let k = b.constant(scale, &whole)?;
            b.push(Op::Mul(s, k), &whole)
        };
        let mut outputs = vec![scaled(&mut b, value)?];
        if let Some(var) = derivative {
            let len = b.ops.len();
            b.derivative_from = len;
            let d = b.derivative(var, len)?;
            let dv = match d[value as usize] {
                Some(s) => s,
                None => b.constant(0.0, &whole)?,
            };
            outputs.push(scaled(&mut b, dv)?);
        }
        b.finish(outputs)
    }
}
