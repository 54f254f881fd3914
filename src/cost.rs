//! The cost f(d) of covering a point at distance d, and its derivative.
//!
//! # How it works
//! Backends evaluate f in *cell units* (`d_c = d / h`) in `f32`, through
//! [`cost_kernel`] (twin of `cost_kernel` in `shaders/common.wgsl`). It returns
//! `(k_f, k_g)` with
//!
//! - `f(d) = F · k_f(d_c)` and
//! - `f'(d) / d = G · k_g(d_c) / h`, i.e. `f'(d) · (p − q) / d = G · k_g(d_c) · (p − q)_c`
//!   for the Euclidean norm, and `f'(d) = G · k_g · d_c` for the others (`cpu/reduce.rs`),
//!
//! where the scales `F` and `G` ([`PackedCost::scales`]) absorb the powers of `h` for the
//! homogeneous costs (x², x, x^p). Summing the unscaled kernels and applying `F`, `G` once
//! in `f64` keeps per-cell values small integers when the geometry allows, which is what
//! lets the closed-form tests of REFERENCE.md hold to 1e-9 on an `f32` GPU.
//!
//! The power kernel measures distance in units of `L = 2^length_bits` cells, the smallest
//! power of two with which `(D / L)^p` stays below 2^100 for the grid's diameter `D`
//! (`L = 1`, cell units, unless `D^p` would pass that): `k_f = (d_c² / L²)^(p/2)`, exact
//! scaling by a power of two, and `F = (h L)^p`. So `f32` never overflows, and the
//! kernel's values from one cell to `D` stay within `f32`'s range, or the problem is
//! refused ([`PackedCost::power_range`]).
//!
//! [`PackedCost::kernel_bounds`] bounds the kernel's values over the grid, from which the
//! fixed-point format of the cost and gradient sums is chosen (`fixed::Scale`).
//!
//! An expression cost is evaluated at the world distance `x = d_c · h` (`a = h`), with
//! `F = G = 1`, `k_f = f(x)` and `k_g = f'(x) / d_c`; f' comes from the expression's tape
//! (forward-mode differentiation, `expr`), and the shader calls the generated `cost_expr`.
//! At d = 0 the kernel gives `(f(0), 0)`: ∂d/∂p is 0 there (REFERENCE.md).

use serde::{Deserialize, Serialize};

use crate::expr::{self, Program};
use crate::Result;

/// The cost f, as a scenario writes it.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Cost {
    /// f(x) = x² (Lloyd's cost; the gradient is 2M(p − C)).
    #[default]
    Squared,
    /// f(x) = x.
    Distance,
    /// f(x) = 1 − exp(−x / scale).
    Exponential { scale: f64 },
    /// f(x) = x^exponent.
    Power { exponent: f64 },
    /// f(x) written in the expression language (`expr`), x the distance; f' is derived.
    Expression { expr: String },
}

/// Kind codes, shared with `shaders/common.wgsl` (keep in sync).
pub mod kind {
    pub const SQUARED: u32 = 0;
    pub const DISTANCE: u32 = 1;
    pub const EXPONENTIAL: u32 = 2;
    pub const POWER: u32 = 3;
    pub const EXPRESSION: u32 = 4;
}

/// A cost resolved for a run: the spec and, for an expression, its tape (outputs f, f').
#[derive(Debug, Clone, PartialEq)]
pub struct PackedCost {
    pub spec: Cost,
    pub program: Option<Program>,
    /// The power kernel's distance unit is `2^length_bits` cells ([`PackedCost::for_diameter`]).
    pub length_bits: i32,
}

/// The largest value the power kernel may reach on the grid, `2^POWER_KERNEL_BITS`: room
/// below `f32`'s 2^128 for the density and the gradient's factor p.
const POWER_KERNEL_BITS: f64 = 100.0;
/// The power kernel at one cell's distance must stay above `2^-POWER_FLOOR_BITS`, well
/// inside `f32`'s normal range (2^-126), so that near cells are not lost.
const POWER_FLOOR_BITS: f64 = 100.0;
/// Expression costs are bounded by sampling: their bounds get this much room (2^8).
const SAMPLED_HEADROOM: f64 = 256.0;

impl PackedCost {
    /// Compiles an expression cost (errors name the column).
    pub fn new(spec: &Cost) -> Result<PackedCost> {
        let program = match spec {
            Cost::Expression { expr: source } => Some(expr::cost(source)?),
            _ => None,
        };
        Ok(PackedCost {
            spec: spec.clone(),
            program,
            length_bits: 0,
        })
    }

    /// The cost for a grid whose largest cell-to-vehicle distance is `diameter` cells:
    /// the power kernel's distance unit ([`POWER_KERNEL_BITS`]).
    pub fn for_diameter(mut self, diameter: f64) -> PackedCost {
        if let Cost::Power { exponent } = self.spec {
            let excess = diameter.max(1.0).log2() - POWER_KERNEL_BITS / exponent;
            self.length_bits = (excess.ceil() as i32).max(0);
        }
        self
    }

    /// For the power cost: `Err` with the largest exponent this grid allows when the
    /// kernel from one cell's distance to `diameter` spans more than `f32` holds.
    pub fn power_range(&self, diameter: f64) -> std::result::Result<(), f64> {
        let Cost::Power { exponent } = self.spec else {
            return Ok(());
        };
        let fits = |p: f64| {
            let c = PackedCost {
                spec: Cost::Power { exponent: p },
                program: None,
                length_bits: 0,
            }
            .for_diameter(diameter);
            p * f64::from(c.length_bits) <= POWER_FLOOR_BITS
        };
        if fits(exponent) {
            return Ok(());
        }
        // The largest exponent that fits, to one decimal.
        let mut p = exponent.min(1e4).floor();
        while p > 1.0 && !fits(p) {
            p = (p * 0.9).floor();
        }
        while fits(p + 0.1) {
            p += 0.1;
        }
        Err((p * 10.0).floor() / 10.0)
    }

    /// The kind code and the kernel's parameters `a`, `b` for cell size `h`.
    pub fn code(&self, h: f64) -> (u32, f32, f32) {
        match self.spec {
            Cost::Squared => (kind::SQUARED, 0.0, 1.0),
            Cost::Distance => (kind::DISTANCE, 0.0, 1.0),
            Cost::Exponential { scale } => (kind::EXPONENTIAL, (h / scale) as f32, 1.0),
            Cost::Power { exponent } => (
                kind::POWER,
                exponent as f32,
                2f32.powi(-2 * self.length_bits),
            ),
            Cost::Expression { .. } => (kind::EXPRESSION, h as f32, 1.0),
        }
    }

    /// The scales `(F, G)` that turn kernel sums into world units, for cell size `h`.
    pub fn scales(&self, h: f64) -> (f64, f64) {
        match self.spec {
            Cost::Squared => (h * h, h),
            Cost::Distance => (h, 1.0),
            Cost::Exponential { .. } => (1.0, 1.0 / h),
            Cost::Power { exponent } => {
                let unit = h * 2f64.powi(self.length_bits);
                (unit.powf(exponent), unit.powf(exponent) / h)
            }
            Cost::Expression { .. } => (1.0, 1.0),
        }
    }

    /// Upper bounds of `|k_f|` and of the gradient's factor (`|k_g|·|o|` under L2,
    /// `|k_g|·d` under L1 and L∞) over cell-unit distances up to `diameter`, for cell size
    /// `h`. Exact suprema for the built-in costs (at least one lattice pitch from the
    /// vehicle, where the power kernel's factor for p < 1 is largest); for an expression,
    /// the largest of 4097 samples of the `f32` kernel times 2^8. Not finite when a sample
    /// is not.
    pub fn kernel_bounds(&self, diameter: f64, h: f64) -> (f64, f64) {
        let d = diameter.max(1.0);
        let (_, a, b) = self.code(h);
        let (a, b) = (f64::from(a), f64::from(b));
        match self.spec {
            Cost::Squared => (d * d, 2.0 * d),
            Cost::Distance => (d, 1.0),
            Cost::Exponential { .. } => (1.0, a),
            Cost::Power { exponent: p } => {
                // k_f = u^p, factor p·u^(p−1)·√b with u = d_c·√b: both monotone in d_c.
                let u = |dc: f64| dc * b.sqrt();
                let pitch = 1.0 / crate::grid::SUBCELL as f64;
                let factor = |dc: f64| p * u(dc).powf(p - 1.0) * b.sqrt();
                (
                    u(d).powf(p).max(u(pitch).powf(p)),
                    factor(d).max(factor(pitch)),
                )
            }
            Cost::Expression { .. } => {
                const SAMPLES: u32 = 4096;
                let (mut f, mut g) = (0.0f64, 0.0f64);
                for k in 0..=SAMPLES {
                    let dc = d * f64::from(k) / f64::from(SAMPLES);
                    let (kf, kg) = self.kernel(kind::EXPRESSION, a as f32, 1.0, (dc * dc) as f32);
                    f = f.max(f64::from(kf).abs());
                    g = g.max((f64::from(kg) * dc).abs());
                    if !(kf.is_finite() && kg.is_finite()) {
                        return (f64::INFINITY, f64::INFINITY);
                    }
                }
                (f * SAMPLED_HEADROOM, g * SAMPLED_HEADROOM)
            }
        }
    }

    /// f(d), exactly (an expression in `f64`).
    pub fn value(&self, d: f64) -> f64 {
        match self.spec {
            Cost::Squared => d * d,
            Cost::Distance => d,
            Cost::Exponential { scale } => -(-d / scale).exp_m1(),
            Cost::Power { exponent } => d.powf(exponent),
            Cost::Expression { .. } => self.program.as_ref().expect("compiled").eval_f64(&[d])[0],
        }
    }

    /// f'(d), exactly (0 at d = 0 for the costs with a kink there; an expression's derived
    /// tape in `f64`).
    pub fn derivative(&self, d: f64) -> f64 {
        match self.spec {
            Cost::Squared => 2.0 * d,
            Cost::Distance => 1.0,
            Cost::Exponential { scale } => (-d / scale).exp() / scale,
            Cost::Power { exponent } => exponent * d.powf(exponent - 1.0),
            Cost::Expression { .. } => self.program.as_ref().expect("compiled").eval_f64(&[d])[1],
        }
    }

    /// The `f32` kernel both backends evaluate (see [`cost_kernel`]).
    pub fn kernel(&self, kind: u32, a: f32, b: f32, d2: f32) -> (f32, f32) {
        cost_kernel(kind, a, b, self.program.as_ref(), d2)
    }
}

/// `1 − exp(−x)` without cancellation for small x. Twin of `one_minus_exp_neg` in
/// `shaders/common.wgsl`.
pub fn one_minus_exp_neg(x: f32) -> f32 {
    if x < 0.5 {
        // Taylor series to x^9 (truncation below 1e-9 relative), nested for accuracy.
        let mut t = 1.0f32;
        for k in (2..=9).rev() {
            t = 1.0 - x / k as f32 * t;
        }
        x * t
    } else {
        1.0 - (-x).exp()
    }
}

/// `(k_f, k_g)` for squared distance `d2` in cell units². Twin of `cost_kernel` in
/// `shaders/common.wgsl`; `b` scales `d2` for the power kernel (a power of two);
/// `program` is the expression's tape (kind `EXPRESSION`), whose
/// WGSL twin is the generated `cost_expr`. At `d2 = 0`, `k_g = 0` (REFERENCE.md: ∂d/∂p = 0
/// at d = 0) and `k_f = f(0)`.
pub fn cost_kernel(kind: u32, a: f32, b: f32, program: Option<&Program>, d2: f32) -> (f32, f32) {
    let cost_expr = |x: f32| program.expect("an expression cost").eval_f32::<2>(&[x]);
    if d2 <= 0.0 {
        if kind == kind::EXPRESSION {
            return (cost_expr(0.0)[0], 0.0);
        }
        return (0.0, 0.0);
    }
    match kind {
        kind::DISTANCE => {
            let d = d2.sqrt();
            (d, 1.0 / d)
        }
        kind::EXPONENTIAL => {
            let d = d2.sqrt();
            (one_minus_exp_neg(a * d), a * (-a * d).exp() / d)
        }
        kind::POWER => {
            let u2 = d2 * b;
            (u2.powf(0.5 * a), a * u2.powf(0.5 * a - 1.0) * b)
        }
        kind::EXPRESSION => {
            let d = d2.sqrt();
            let [f, fp] = cost_expr(d * a);
            (f, fp / d)
        }
        _ => (d2, 2.0),
    }
}

/// [`cost_kernel`] over a block of squared distances `d2`, into `kf` and `kg` (as long
/// as `d2`): one match on the kind for the block, then one loop per kind, each lane
/// bit-identical to [`cost_kernel`]. An expression cost is evaluated by `lanes`
/// (`Lanes::new(program, &[false])` with its constants set, at most [`expr::LANES`]
/// distances per block).
pub fn cost_kernels(
    kind: u32,
    a: f32,
    b: f32,
    expression: Option<(&Program, &mut expr::Lanes)>,
    d2: &[f32],
    kf: &mut [f32],
    kg: &mut [f32],
) {
    let (kf, kg) = (&mut kf[..d2.len()], &mut kg[..d2.len()]);
    let lanes = kf.iter_mut().zip(kg.iter_mut()).zip(d2);
    match kind {
        kind::DISTANCE => {
            for ((f, g), &d2) in lanes {
                let d = d2.sqrt();
                (*f, *g) = if d2 <= 0.0 { (0.0, 0.0) } else { (d, 1.0 / d) };
            }
        }
        kind::EXPONENTIAL => {
            for ((f, g), &d2) in lanes {
                let d = d2.sqrt();
                (*f, *g) = if d2 <= 0.0 {
                    (0.0, 0.0)
                } else {
                    (one_minus_exp_neg(a * d), a * (-a * d).exp() / d)
                };
            }
        }
        kind::POWER => {
            for ((f, g), &d2) in lanes {
                let u2 = d2 * b;
                (*f, *g) = if d2 <= 0.0 {
                    (0.0, 0.0)
                } else {
                    (u2.powf(0.5 * a), a * u2.powf(0.5 * a - 1.0) * b)
                };
            }
        }
        kind::EXPRESSION => {
            let (program, lanes_of) = expression.expect("an expression cost");
            let mut x = [0f32; expr::LANES];
            for (x, &d2) in x.iter_mut().zip(d2) {
                // At d2 = 0 this is x = 0, the twin's f(0).
                *x = d2.sqrt() * a;
            }
            lanes_of.eval(program, d2.len(), |_| &x);
            let (fs, fps) = (lanes_of.output(program, 0), lanes_of.output(program, 1));
            for ((((f, g), &d2), &fv), &fp) in lanes.zip(fs).zip(fps) {
                (*f, *g) = if d2 <= 0.0 {
                    (fv, 0.0)
                } else {
                    (fv, fp / d2.sqrt())
                };
            }
        }
        _ => {
            for ((f, g), &d2) in lanes {
                (*f, *g) = if d2 <= 0.0 { (0.0, 0.0) } else { (d2, 2.0) };
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every kind of cost, the power on both sides of 1, and an expression with `exp`
    /// (the CPU evaluators' own kernel), a square root and a kink.
    fn every_cost() -> [Cost; 6] {
        [
            Cost::Squared,
            Cost::Distance,
            Cost::Exponential { scale: 0.3 },
            Cost::Power { exponent: 1.5 },
            Cost::Power { exponent: 0.5 },
            Cost::Expression {
                expr: "x^2 + sqrt(x + 0.01) + abs(x - 0.2) * 3 + exp(-x / 0.3)".into(),
            },
        ]
    }

    #[test]
    fn kernels_times_scales_give_f_and_its_derivative() {
        let h = 0.01;
        for c in every_cost() {
            let c = PackedCost::new(&c).unwrap().for_diameter(300.0);
            let (k, a, b) = c.code(h);
            let (fs, gs) = c.scales(h);
            for dc in [0.25f64, 3.0, 40.0] {
                let (kf, kg) = c.kernel(k, a, b, (dc * dc) as f32);
                let d = dc * h;
                let eps = 1e-6 * d;
                let fprime = (c.value(d + eps) - c.value(d - eps)) / (2.0 * eps);
                assert!(
                    (fs * f64::from(kf) - c.value(d)).abs() <= 1e-6 * c.value(d),
                    "{c:?} f"
                );
                // f'(d)·(p−q)/d = G·k_g·(p−q)/h, so f'(d) = G·k_g·d_c.
                let g = gs * f64::from(kg) * dc;
                assert!(
                    (g - fprime).abs() <= 1e-5 * fprime.abs(),
                    "{c:?} g: {g} vs {fprime}"
                );
            }
            assert_eq!(c.kernel(k, a, b, 0.0), (c.value(0.0) as f32, 0.0));
        }
    }

    #[test]
    fn block_kernels_equal_the_kernel_lane_by_lane() {
        let h = 0.01;
        // Zero, lattice-pitch and cell-scale squared distances, a full block and a short one.
        let d2: Vec<f32> = (0..expr::LANES)
            .map(|k| match k % 4 {
                0 => 0.0,
                1 => (k as f32 / 65536.0).powi(2),
                _ => 0.37 * k as f32 * k as f32,
            })
            .collect();
        for c in every_cost() {
            let c = PackedCost::new(&c).unwrap().for_diameter(300.0);
            let (k, a, b) = c.code(h);
            let mut lanes = c.program.as_ref().map(|p| {
                let mut l = expr::Lanes::new(p, &[false]);
                l.set_uniform(p, &[0.0]);
                l
            });
            for n in [expr::LANES, 5] {
                let (mut kf, mut kg) = (vec![0f32; n], vec![0f32; n]);
                let expression = c.program.as_ref().zip(lanes.as_mut());
                cost_kernels(k, a, b, expression, &d2[..n], &mut kf, &mut kg);
                for (l, &d2) in d2[..n].iter().enumerate() {
                    let one = c.kernel(k, a, b, d2);
                    assert_eq!(
                        (kf[l].to_bits(), kg[l].to_bits()),
                        (one.0.to_bits(), one.1.to_bits()),
                        "{c:?} at d2 = {d2}"
                    );
                }
            }
        }
    }

    #[test]
    fn small_argument_exponential_keeps_relative_precision() {
        let x = 1e-6f32;
        assert!((one_minus_exp_neg(x) / x - 1.0).abs() < 1e-6);
    }
}
