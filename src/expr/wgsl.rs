//! WGSL for a tape: one `let` per primitive, in tape order, so the GPU evaluates exactly
//! the operations the `f32` evaluator does (`eval.rs`). Constants are written as the
//! shortest decimal that reads back as the same `f32`.

use std::fmt::Write;

use super::program::{Op, Program, Slot};

/// An `f32` constant as a WGSL literal (negative ones parenthesized).
pub fn literal(c: f64) -> String {
    let v = c as f32;
    let s = format!("{v:?}");
    if v.is_sign_negative() {
        format!("({s})")
    } else {
        s
    }
}

impl Program {
    /// `fn name(params[0]: f32, ...) -> f32` (one output) or `-> vec2<f32>` (two).
    /// Needs `expr_pow` from shaders/common.wgsl when the tape has a general power.
    pub fn wgsl(&self, name: &str, params: &[&str]) -> String {
        assert_eq!(
            params.len(),
            self.vars,
            "{name}: one parameter per variable"
        );
        let operand = |s: Slot| -> String {
            match self.ops[s as usize] {
                Op::Const(c) => literal(c),
                Op::Var(k) => params[k].to_string(),
                _ => format!("v{s}"),
            }
        };
        let args = params
            .iter()
            .map(|p| format!("{p}: f32"))
            .collect::<Vec<_>>()
            .join(", ");
        let ret = match self.outputs.len() {
            1 => "f32",
            2 => "vec2<f32>",
            n => panic!("{name}: {n} outputs"),
        };
        let mut out = String::new();
        // Every line break WGSL knows (`\r`, U+2028, ...) is whitespace to the parser and
        // would end the comment: the source is written on one line.
        let comment: String = self
            .source
            .chars()
            .map(|c| {
                if c.is_whitespace() || c.is_control() {
                    ' '
                } else {
                    c
                }
            })
            .collect();
        let _ = writeln!(out, "// {comment}");
        let _ = writeln!(out, "fn {name}({args}) -> {ret} {{");
        for (s, op) in self.ops.iter().enumerate() {
            let a = |k: usize| operand(op.inputs()[k]);
            let value = match *op {
                Op::Const(_) | Op::Var(_) => continue,
                Op::Neg(_) => format!("-{}", a(0)),
                Op::Add(..) => format!("{} + {}", a(0), a(1)),
                Op::Sub(..) => format!("{} - {}", a(0), a(1)),
                Op::Mul(..) => format!("{} * {}", a(0), a(1)),
                Op::Div(..) => format!("{} / {}", a(0), a(1)),
                Op::PowI(_, n) => {
                    let chain = vec![a(0); n.unsigned_abs() as usize].join(" * ");
                    if n < 0 {
                        format!("1.0 / ({chain})")
                    } else {
                        chain
                    }
                }
                Op::Pow(..) => format!("expr_pow({}, {})", a(0), a(1)),
                Op::Exp(_) => format!("exp({})", a(0)),
                Op::Ln(_) => format!("log({})", a(0)),
                Op::Sqrt(_) => format!("sqrt({})", a(0)),
                Op::Abs(_) => format!("abs({})", a(0)),
                Op::Sign(_) => format!("sign({})", a(0)),
                Op::Sin(_) => format!("sin({})", a(0)),
                Op::Cos(_) => format!("cos({})", a(0)),
                Op::Tan(_) => format!("tan({})", a(0)),
                Op::Atan2(..) => format!("atan2({}, {})", a(0), a(1)),
                Op::Min(..) => format!("min({}, {})", a(0), a(1)),
                Op::Max(..) => format!("max({}, {})", a(0), a(1)),
                Op::SelectLe(..) => format!("select({}, {}, {} <= {})", a(3), a(2), a(0), a(1)),
            };
            let _ = writeln!(out, "    let v{s} = {value};");
        }
        let results: Vec<String> = self.outputs.iter().map(|&s| operand(s)).collect();
        match results.as_slice() {
            [one] => {
                let _ = writeln!(out, "    return f32({one});");
            }
            _ => {
                let _ = writeln!(out, "    return vec2<f32>({});", results.join(", "));
            }
        }
        out.push_str("}\n");
        out
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_source_comment_stays_on_one_line() {
        // Each of these is whitespace to the expression and a line break to WGSL.
        let breaks = [
            '\n', '\r', '\u{b}', '\u{c}', '\u{85}', '\u{2028}', '\u{2029}',
        ];
        let source: String = breaks.iter().map(|b| format!("x{b}+")).collect::<String>() + "1";
        let program = super::super::cost(&source).unwrap();
        let wgsl = program.wgsl("f", &["x"]);
        assert!(!wgsl.lines().next().unwrap().contains(breaks), "{wgsl}");
        assert!(wgsl.starts_with("// x +x +x +x +x +x +x +1\n"), "{wgsl}");
    }
}
