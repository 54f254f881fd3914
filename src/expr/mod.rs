//! The expression language of `[density] kind = "expression"` (φ(x, y, t)) and
//! `[cost] kind = "expression"` (f(x)).
//!
//! # How it works
//! 1. `parse.rs` tokenizes and parses the text into an AST whose nodes carry byte spans,
//!    so every error names its column (`unknown function 'expp' at column 5`).
//! 2. `lower.rs` lowers the AST to a *tape* (`program.rs`): straight-line primitive operations with
//!    constants folded in `f64` and shared subexpressions computed once. For a cost, the
//!    derivative f' is appended by forward-mode differentiation, as more primitives; the
//!    user never writes it.
//! 3. `eval.rs` runs the tape on the CPU in `f32` (the backends' twin) or `f64` (reference
//!    values), point by point, or in `f32` over blocks of points with the operations that
//!    depend only on uniform variables (`t`, or `y` along a row) computed once ([`Lanes`]), and `wgsl.rs` writes the same tape as a WGSL function, one `let` per
//!    primitive in the same order, which `gpu::pipelines` splices into the shaders. CPU and
//!    GPU therefore evaluate the same operations on the same `f32` constants; they differ
//!    only by the accuracy of the built-in functions (`exp`, `sin`, ...) on each.
//!
//! # The language
//! Numbers (`2`, `0.5`, `1e-3`), the constants `pi` and `e`, the variables of the context
//! (`x`, `y`, `t` for a density; `x`, the distance, for a cost), `+ - * / ^` with the
//! usual precedence (`^` right-associative, above unary minus: `-x^2 = -(x^2)`),
//! parentheses, and `exp ln log10 sqrt abs sin cos tan atan2 min max pow clamp`
//! (`atan2(y, x)`, `clamp(v, lo, hi) = min(max(v, lo), hi)`). `a^n` for an integer
//! constant |n| ≤ 16 is repeated multiplication (defined for a < 0); any other power is
//! `exp(b ln a)` for a > 0, 0 or 1 or ∞ at a = 0, and NaN for a < 0. A constant
//! subexpression that is not finite (`ln(0)`) is an error, and so are a division by a
//! constant 0 and a variable power of a constant base that is not above 0 (`0^x`).
//!
//! # Limits
//! Nesting (parentheses, calls, signs, exponents) is at most [`MAX_DEPTH`] deep and an
//! expression at most [`MAX_OPS`] operations long, both checked while parsing, so no
//! input can overflow the stack: the parser and the lowering recurse at most that deep,
//! and the derivative, the evaluators and the WGSL generator walk the flat tape in loops.
//! Messages quote at most [`parse::MAX_QUOTE`] characters of the input.

mod eval;
mod lower;
pub mod parse;
mod program;
mod real;
mod wgsl;

pub use eval::{Lanes, LANES};
pub use parse::{parse, Func, MAX_DEPTH};
pub use program::{Op, Program, Slot, LOG10_E, MAX_INTEGER_POWER, MAX_OPS};
pub use real::{cos_f32, exp_f32, pow, powi, sign, sin_f32, Real, SIN_COS_FAST_LIMIT};
pub use wgsl::literal;

use crate::Result;

/// The variables of a density expression, in the order the evaluators take them.
pub const DENSITY_VARS: [&str; 3] = ["x", "y", "t"];
/// The variable of a cost expression: the distance.
pub const COST_VARS: [&str; 1] = ["x"];
/// Index of `t` in [`DENSITY_VARS`].
pub const TIME: usize = 2;

/// A density φ(x, y, t): one output, φ times `scale`.
pub fn density(source: &str, scale: f64) -> Result<Program> {
    let node = parse(source, &DENSITY_VARS)?;
    Program::compile(source, &node, DENSITY_VARS.len(), scale, None)
}

/// A cost f(x): two outputs, f and f'.
pub fn cost(source: &str) -> Result<Program> {
    let node = parse(source, &COST_VARS)?;
    Program::compile(source, &node, COST_VARS.len(), 1.0, Some(0))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn column(source: &str) -> (usize, String) {
        match cost(source) {
            Err(crate::Error::Expression {
                column, message, ..
            }) => (column, message),
            other => panic!("{source}: expected an expression error, got {other:?}"),
        }
    }

    #[test]
    fn precedence_and_associativity() {
        let f = |s: &str, x: f64| density(s, 1.0).unwrap().eval_f64(&[x, 0.0, 0.0])[0];
        assert_eq!(f("-x^2", 3.0), -9.0);
        assert_eq!(f("2^3^2", 0.0), 512.0);
        assert_eq!(f("2^-1", 0.0), 0.5);
        assert_eq!(f("1 - 2 - 3", 0.0), -4.0);
        assert_eq!(f("8 / 4 / 2", 0.0), 1.0);
        assert_eq!(f("2 * (x + 1)", 2.0), 6.0);
        assert_eq!(f("clamp(x, 0, 1)", 2.5), 1.0);
        assert!((f("log10(1000)", 0.0) - 3.0).abs() < 1e-15);
        assert_eq!(f("(-2)^3", 0.0), -8.0);
        assert_eq!(f("x^0", 0.0), 1.0);
        assert!(f("x^0.5", -1.0).is_nan());
        assert_eq!(f("x^0.5", 0.0), 0.0);
    }

    #[test]
    fn constants_fold_and_shared_subexpressions_are_computed_once() {
        let p = density("2 * pi * x + sin(x) * sin(x)", 1.0).unwrap();
        // x, 2π, 2π·x, sin x, sin² x, sum.
        assert_eq!(p.ops.len(), 6, "{:?}", p.ops);
        assert!(!p.depends_on(TIME));
        assert!(density("x * t", 1.0).unwrap().depends_on(TIME));
    }

    #[test]
    fn lanes_equal_the_f32_evaluator_bit_for_bit() {
        let sources = [
            "1 + 0.5 * sin(t + 3 * x) * cos(2 * y)",
            "2 + sin(4 * x + t) * cos(3 * y - 2 * t) + 0.3 * abs(x - 0.5) ^ 1.5",
            "exp(-((x - 0.3)^2 + (y - 0.4)^2) / 0.05) + sqrt(abs(x * y)) + ln(2 + t)",
            "clamp(x - y, -0.5, 0.5)^3 + atan2(y, x - t) + tan(x) / (1 + y^2) + pow(2, t) * x^-2",
            "max(x, y) - min(x, t) + log10(1 + x^2) + (x - y)^0.7",
            "t * 3 + 1",
        ];
        for source in sources {
            let p = density(source, 0.25).unwrap();
            // x varies; y and t are uniform.
            let mut lanes = Lanes::new(&p, &[false, true, true]);
            for (y, t) in [(0.3f32, 0.0f32), (-1.7, 2.5), (0.0, -0.25)] {
                lanes.set_uniform(&p, &[0.0, y, t]);
                for n in [1, 7, LANES] {
                    let xs: Vec<f32> = (0..n).map(|k| -1.3 + 0.071 * k as f32).collect();
                    lanes.eval(&p, n, |_| &xs);
                    for (k, &x) in xs.iter().enumerate() {
                        let one = p.eval_f32::<1>(&[x, y, t])[0];
                        let got = lanes.output(&p, 0)[k];
                        assert!(
                            got.to_bits() == one.to_bits() || (got.is_nan() && one.is_nan()),
                            "{source} at ({x}, {y}, {t}): {got} vs {one}"
                        );
                    }
                }
            }
        }
        // A cost and its derivative, nothing uniform but the constants.
        let p = cost("1 - exp(-x / 0.3) + 0.1 * sqrt(x + 0.01) + x^3").unwrap();
        let mut lanes = Lanes::new(&p, &[false]);
        lanes.set_uniform(&p, &[0.0]);
        let xs: Vec<f32> = (0..LANES).map(|k| 0.013 * k as f32).collect();
        lanes.eval(&p, LANES, |_| &xs);
        for (k, &x) in xs.iter().enumerate() {
            let one = p.eval_f32::<2>(&[x]);
            assert_eq!(
                [lanes.output(&p, 0)[k], lanes.output(&p, 1)[k]],
                one,
                "at {x}"
            );
        }
    }

    #[test]
    fn errors_name_their_column() {
        assert_eq!(column("1 + expp(x)").0, 5);
        assert_eq!(column("1 + expp(x)").1, "unknown function 'expp'");
        assert_eq!(column("x + y").0, 5);
        assert_eq!(column("ln(0) + x").0, 1);
    }

    fn density_error(source: &str) -> (usize, String) {
        match density(source, 1.0) {
            Err(crate::Error::Expression {
                column, message, ..
            }) => (column, message),
            other => panic!("{source}: expected an expression error, got {other:?}"),
        }
    }

    #[test]
    fn a_density_and_a_cost_treat_powers_and_divisions_alike() {
        for (source, col, message) in [
            (
                "1 + 0^x",
                5,
                "'0^x' raises 0 to a variable power: the base of a power whose exponent \
                 varies must be above 0",
            ),
            (
                "pow(1 - 3, x) + 1",
                1,
                "'pow(1 - 3, x)' raises -2 to a variable power: the base of a power whose \
                 exponent varies must be above 0",
            ),
            ("x + 2 * x / (1 - 1)", 5, "'2 * x / (1 - 1)' divides by 0"),
        ] {
            assert_eq!(column(source), (col, message.to_string()), "{source}");
            assert_eq!(
                density_error(source),
                (col, message.to_string()),
                "{source}"
            );
        }
        // A base above 0, and a variable base of any sign, are fine in both.
        for source in ["0.5^x", "2^(x + 1)", "x^x", "(x - 1)^0.5 * 0", "x / 2"] {
            cost(source).unwrap_or_else(|e| panic!("{source}: {e}"));
            density(source, 1.0).unwrap_or_else(|e| panic!("{source}: {e}"));
        }
    }

    #[test]
    fn a_derivative_that_is_not_finite_says_so() {
        // f is finite, but f' = 1e38^9 = 1e342 overflows f64 (at the ninth factor).
        let nine = format!("{}x{}", "1e38 * (".repeat(9), ")".repeat(9));
        let (col, message) = column(&format!("x + {nine}"));
        assert_eq!(col, 5);
        assert!(
            message.starts_with("the derivative of '1e38 * (1e38 * (")
                && message.ends_with("has a constant part that is inf"),
            "{message}"
        );
        // f' holds the constant 3e38 · 3e38 / 1e38 = 9e38, beyond f32.
        let (col, message) = column("3e38 * (3e38 * x) / 1e38");
        assert_eq!(col, 1);
        assert!(
            message.starts_with("the derivative of '3e38 * (3e38 * x) / 1e38' has the constant"),
            "{message}"
        );
        assert!(message.ends_with("too large for f32"), "{message}");
    }
}
