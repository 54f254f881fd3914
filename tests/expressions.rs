//! The expression language: parser errors with their positions (in the expression and in
//! the scenario file), the derived f' against finite differences, the `f32` twin against
//! `f64`, expressions against the built-in kinds they spell out, and densities that are
//! negative or not finite.

mod common;

use covgrid::expr;
use covgrid::simulation::simulate;
use covgrid::Error;

use common::{on_every_backend, scenario, unit_square};

fn expression_error(result: covgrid::Result<expr::Program>) -> (usize, String) {
    match result {
        Err(Error::Expression {
            column, message, ..
        }) => (column, message),
        other => panic!("expected an expression error, got {other:?}"),
    }
}

#[test]
fn parser_errors_name_their_position() {
    // (expression, column, how the message starts)
    let density_cases: [(&str, usize, &str); 19] = [
        ("1 + expp(x)", 5, "unknown function 'expp'"),
        (
            "x + z",
            5,
            "unknown variable 'z' (this expression knows x, y, t, pi and e)",
        ),
        ("(x + 1", 7, "expected ')' to close the '(' at column 1"),
        ("x +", 4, "expected a number, a variable, a function or '('"),
        ("2 x", 3, "expected an operator, found 'x'"),
        ("sin(x, y)", 1, "'sin' takes 1 argument, got 2"),
        ("2 * atan2(x)", 5, "'atan2' takes 2 arguments, got 1"),
        ("x $ 1", 3, "unexpected character '$'"),
        ("", 1, "the expression is empty"),
        ("1.2.3 + x", 1, "invalid number '1.2.3'"),
        ("exp + 1", 1, "'exp' is a function: write exp(...)"),
        ("x * 1e999", 5, "the number '1e999' is out of range"),
        ("x)", 2, "unmatched ')'"),
        ("y + ln(0) * x", 5, "'ln(0)' is -inf, not a finite number"),
        ("sqrt(-1) + x", 1, "'sqrt(-1)' is NaN, not a finite number"),
        (
            "x * 1e39",
            5,
            "'1e39' = 1000000000000000000000000000000000000000 is too large for f32",
        ),
        ("x + é", 5, "unexpected character 'é'"),
        // A group is quoted with its parentheses.
        ("(-1)^0.5 + x", 1, "'(-1)^0.5' is NaN, not a finite number"),
        (
            "x + 0^x",
            5,
            "'0^x' raises 0 to a variable power: the base of a power whose exponent varies must be above 0",
        ),
    ];
    for (source, column, message) in density_cases {
        let (c, m) = expression_error(expr::density(source, 1.0));
        assert_eq!(c, column, "{source:?}: {m}");
        assert!(m.starts_with(message), "{source:?}: {m}");
        let shown = Error::Expression {
            message: m.clone(),
            offset: 0,
            column: c,
        }
        .to_string();
        assert_eq!(shown, format!("{m} at column {column}"));
    }
    // Nesting deeper than the limit: the error is at the 65th '('.
    let deep = format!("x + {}x{}", "(".repeat(65), ")".repeat(65));
    let (c, m) = expression_error(expr::density(&deep, 1.0));
    assert_eq!(c, 4 + 65, "{m}");
    assert!(
        m.starts_with("the expression nests more than 64 deep"),
        "{m}"
    );
    // A cost knows only x.
    let (c, m) = expression_error(expr::cost("x + t"));
    assert_eq!(c, 5);
    assert!(
        m.starts_with("unknown variable 't' (this expression knows x, pi and e)"),
        "{m}"
    );
}

#[test]
fn scenario_expression_errors_name_file_field_line_and_column() {
    let text = "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n[density]\nkind = \"expression\"\nexpr = \"1 + expp(x)\"\n[vehicles]\ncount = 2\n";
    let e = covgrid::scenario::parse(text, std::path::Path::new("bad.toml")).unwrap_err();
    assert_eq!(e.exit_code(), 2);
    // Line 5, `expr = "` is 8 characters, then column 5 of the expression.
    assert_eq!(
        e.to_string(),
        "bad.toml:5:13: density.expr: unknown function 'expp' at column 5"
    );
    let cost = "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n[cost]\nkind = 'expression'\nexpr = 'x^2 +* 1'\n[vehicles]\ncount = 2\n";
    let e = covgrid::scenario::parse(cost, std::path::Path::new("bad.toml")).unwrap_err();
    assert_eq!(
        e.to_string(),
        "bad.toml:5:14: cost.expr: expected a number, a variable, a function or '(', found '*' at column 6"
    );
    // With an escape in the string the file column is the string's start.
    let escaped = text.replace("\"1 + expp(x)\"", "\"1 + \\u0065xpp(x)\"");
    let e = covgrid::scenario::parse(&escaped, std::path::Path::new("bad.toml")).unwrap_err();
    assert_eq!(
        e.to_string(),
        "bad.toml:5:8: density.expr: unknown function 'expp' at column 5"
    );
}

/// A dozen costs and points away from their kinks.
const COSTS: [&str; 14] = [
    "x^2",
    "sqrt(x)",
    "1 - exp(-x / 0.3)",
    "ln(1 + x) * x",
    "log10(1 + x^2)",
    "sin(x) * cos(2 * x)",
    "tan(x / 3) + x",
    "atan2(x, 1 + x)",
    "x^1.5 + pow(x, x)",
    "abs(x - 0.5)^3 + x",
    "min(x, 0.5)^2 + max(x^2, x)",
    "clamp(x, 0.2, 0.8)^3 + x / (1 + x)",
    "e^x - 2^x + pi * x^-2",
    "exp(-(x - 1)^2) * (1 + x^4) / sqrt(1 + x)",
];
const POINTS: [f64; 4] = [0.3, 0.65, 1.3, 2.2];

#[test]
fn derived_derivatives_match_finite_differences() {
    for source in COSTS {
        let program = expr::cost(source).unwrap_or_else(|e| panic!("{source}: {e}"));
        for x in POINTS {
            let f = |x: f64| program.eval_f64(&[x])[0];
            let eps = 1e-5 * x.max(1.0);
            let fd = (f(x + eps) - f(x - eps)) / (2.0 * eps);
            let derived = program.eval_f64(&[x])[1];
            // Truncation eps²|f'''|/6 and rounding 1e-16|f|/eps: both below 1e-7 here.
            assert!(
                (derived - fd).abs() <= 1e-6 * derived.abs().max(1.0),
                "{source} at {x}: f' = {derived}, finite difference {fd}"
            );
        }
    }
}

#[test]
fn the_f32_twin_follows_f64() {
    for source in COSTS {
        let program = expr::cost(source).unwrap();
        for x in POINTS {
            let exact = program.eval_f64(&[x]);
            let twin: [f32; 2] = program.eval_f32(&[x as f32]);
            for k in 0..2 {
                let e = exact[k];
                assert!(
                    (f64::from(twin[k]) - e).abs() <= 1e-5 * e.abs().max(1.0),
                    "{source} at {x}: output {k}: {} vs {e}",
                    twin[k]
                );
            }
        }
    }
}

#[test]
fn expressions_of_the_built_in_kinds_give_the_same_sums() {
    let positions = [[0.2, 0.3], [0.7, 0.25], [0.55, 0.8], [0.31, 0.62]];
    let pairs = [
        (
            "[density]\nkind = \"gaussian\"\ncomponents = [{ center = [0.6, 0.4], sigma = 0.2, weight = 3.0 }]",
            "[density]\nkind = \"expression\"\nexpr = \"3 * exp(-((x - 0.6)^2 + (y - 0.4)^2) / (2 * 0.2^2))\"",
        ),
        (
            "[density]\nkind = \"exponential\"\ncenter = [0.1, 0.2]\nrate = 3.0",
            "[density]\nkind = \"expression\"\nexpr = \"exp(-3 * sqrt((x - 0.1)^2 + (y - 0.2)^2))\"",
        ),
        (
            "[cost]\nkind = \"squared\"",
            "[cost]\nkind = \"expression\"\nexpr = \"x^2\"",
        ),
        (
            "[cost]\nkind = \"distance\"\n[metric]\nnorm = \"l1\"",
            "[cost]\nkind = \"expression\"\nexpr = \"x\"\n[metric]\nnorm = \"l1\"",
        ),
        (
            "[cost]\nkind = \"exponential\"\nscale = 0.2\n[metric]\nnorm = \"linf\"",
            "[cost]\nkind = \"expression\"\nexpr = \"1 - exp(-x / 0.2)\"\n[metric]\nnorm = \"linf\"",
        ),
        (
            "[cost]\nkind = \"power\"\nexponent = 1.5",
            "[cost]\nkind = \"expression\"\nexpr = \"x^1.5\"",
        ),
    ];
    for (builtin, written) in pairs {
        let a = unit_square(64, &positions, written);
        let b = unit_square(64, &positions, builtin);
        common::assert_same_sums("expressions_of_the_built_in_kinds", &a, &b, 1.0, 1e-5);
    }
}

#[test]
fn a_density_that_is_negative_or_not_finite_is_an_error_naming_a_cell() {
    let text = |expr: &str| {
        format!("[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n[grid]\nresolution = 10\n[density]\nkind = \"expression\"\nexpr = \"{expr}\"\n[vehicles]\ncount = 2\n[control]\nlaw = \"gradient\"\ndt = 0.5\niterations = 4\n")
    };
    let load = |expr: &str| covgrid::scenario::parse(&text(expr), std::path::Path::new("d.toml"));
    // Negative left of x = 0.42: cell (0, 0) is the first counted cell.
    let e = load("x - 0.42").unwrap_err();
    assert_eq!(e.exit_code(), 2);
    assert_eq!(
        e.to_string(),
        "d.toml:7:8: density.expr: the density is negative (-3.6999997e-1) at cell (0, 0), centre (0.05, 0.05), t = 0"
    );
    // Not finite: NaN where x < 0.35, first at cell (0, 0); overflowing f32 from row 1 on.
    let e = load("sqrt(x - 0.35) + 1").unwrap_err();
    assert!(
        e.to_string().contains("not finite (NaN) at cell (0, 0)"),
        "{e}"
    );
    let e = load("exp(1000 * y)").unwrap_err();
    assert!(
        e.to_string().contains("not finite (inf) at cell (0, 1)"),
        "{e}"
    );
    // Fine at t = 0, negative from t = 1 (iteration 2) on: the run stops with the cell.
    let s = scenario(&text("x + 0.5 - t"));
    on_every_backend("a_density_that_turns_negative", &s.problem, 2, |kind, b| {
        let e = simulate(&s, b, &mut ()).unwrap_err();
        assert!(matches!(e, Error::Density(_)), "{kind:?}: {e}");
        assert_eq!(e.exit_code(), 2);
        assert_eq!(
            e.to_string(),
            "the density is negative (-4.5e-1) at cell (0, 0), centre (0.05, 0.05), t = 1",
            "{kind:?}"
        );
    });
}

#[test]
fn a_cost_that_is_not_finite_somewhere_is_an_error() {
    let text = |expr: &str| {
        format!("[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n[grid]\nresolution = 16\n[cost]\nkind = \"expression\"\nexpr = \"{expr}\"\n[vehicles]\ncount = 2\n")
    };
    for (expr, message) in [
        ("ln(x)", "cost.expr: f(x) = -inf at x = 0"),
        ("sqrt(x - 0.5)", "cost.expr: f(x) = NaN at x = 0"),
        ("x^2 + sqrt(x)^3 / x", "cost.expr: f(x) = NaN at x = 0"),
    ] {
        let e = covgrid::scenario::parse(&text(expr), std::path::Path::new("c.toml")).unwrap_err();
        assert!(e.to_string().contains(message), "{expr}: {e}");
        assert_eq!(e.exit_code(), 2);
    }
    // f(0) itself need not vanish: a constant offset is a valid cost.
    assert!(covgrid::scenario::parse(&text("1 + x^2"), std::path::Path::new("c.toml")).is_ok());
}
