//! Hostile expressions: a corpus of nasty inputs (`tests/corpus/expressions/`, plus huge and
//! deeply nested ones made here) through the parser and through `covgrid check`, and
//! property tests on random and mutated strings, run on a thread with a small stack so that
//! an unbounded recursion aborts the test instead of passing unnoticed.
//!
//! Every input must give either an `Error::Expression` whose offset and column lie inside
//! the input and whose message is one short line, or a valid program.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use covgrid::expr::{self, Op, Program, MAX_DEPTH, MAX_OPS};
use covgrid::Error;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

/// The stack the property tests and the corpus's parser pass run on.
const SMALL_STACK: usize = 256 * 1024;

/// Longest message (in characters) an expression error may have.
const LONGEST_MESSAGE: usize = 200;

/// Runs `f` on a thread with a [`SMALL_STACK`]; a panic there is a panic here.
fn on_small_stack<T: Send + 'static>(f: impl FnOnce() -> T + Send + 'static) -> T {
    std::thread::Builder::new()
        .stack_size(SMALL_STACK)
        .spawn(f)
        .expect("spawn the small-stack thread")
        .join()
        .unwrap_or_else(|e| std::panic::resume_unwind(e))
}

/// Why `program` is not a valid compiled program of `vars` variables and `outputs`
/// outputs: every operand an earlier slot, every constant finite and within `f32`, at
/// most `MAX_OPS` operations, and evaluation and WGSL generation that do not panic.
fn invalid_program(program: &Program, vars: usize, outputs: usize) -> Option<String> {
    if program.ops.is_empty() || program.ops.len() > MAX_OPS {
        return Some(format!("{} operations", program.ops.len()));
    }
    if program.vars != vars || program.outputs.len() != outputs {
        return Some(format!(
            "{} variables and {} outputs",
            program.vars,
            program.outputs.len()
        ));
    }
    for (s, op) in program.ops.iter().enumerate() {
        if let Some(&late) = op.inputs().iter().find(|&&i| i as usize >= s) {
            return Some(format!("operation {s} ({op:?}) reads slot {late}"));
        }
        match *op {
            Op::Const(c) if !c.is_finite() || (c as f32).is_infinite() => {
                return Some(format!("operation {s} is the constant {c}"));
            }
            Op::Var(k) if k >= vars => return Some(format!("operation {s} reads variable {k}")),
            _ => {}
        }
    }
    if let Some(&s) = program
        .outputs
        .iter()
        .find(|&&s| s as usize >= program.ops.len())
    {
        return Some(format!("output slot {s} beyond the program"));
    }
    let point = [0.25, 0.5, 1.0];
    let _ = program.eval_f64(&point[..vars]);
    let point = [0.25f32, 0.5, 1.0];
    if outputs == 1 {
        let _: [f32; 1] = program.eval_f32(&point[..vars]);
    } else {
        let _: [f32; 2] = program.eval_f32(&point[..vars]);
    }
    let params = ["x", "y", "t"];
    let wgsl = program.wgsl("f", &params[..vars]);
    wgsl_error(&format!("{}\n{wgsl}", expr_pow()))
}

/// `expr_pow` from shaders/common.wgsl, which the generated WGSL calls.
fn expr_pow() -> &'static str {
    let common = include_str!("../shaders/common.wgsl");
    let start = common
        .find("fn expr_pow(")
        .expect("expr_pow in common.wgsl");
    let end = start + common[start..].find("\n}\n").expect("its end") + 3;
    &common[start..end]
}

/// Why naga does not accept `wgsl` as a valid module.
fn wgsl_error(wgsl: &str) -> Option<String> {
    let module = match naga::front::wgsl::parse_str(wgsl) {
        Ok(module) => module,
        Err(e) => return Some(e.emit_to_string(wgsl)),
    };
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::empty(),
    )
    .validate(&module)
    .err()
    .map(|e| format!("{e:?}\n{wgsl}"))
}

/// Why `error` is not a well-formed expression error for `source`.
fn invalid_error(source: &str, error: &Error) -> Option<String> {
    let Error::Expression {
        message,
        offset,
        column,
    } = error
    else {
        return Some(format!("not an expression error: {error:?}"));
    };
    if *offset > source.len() || !source.is_char_boundary(*offset) {
        return Some(format!("offset {offset} is not inside the input"));
    }
    let expected = source[..*offset].chars().count() + 1;
    if *column != expected {
        return Some(format!(
            "column {column}, but offset {offset} is column {expected}"
        ));
    }
    if message.is_empty()
        || message.chars().count() > LONGEST_MESSAGE
        || message.chars().any(char::is_control)
    {
        return Some(format!("message {message:?} is not one short line"));
    }
    None
}

/// Checks `source` as a density and as a cost: a valid program or a well-formed error.
fn check(source: &str) -> Result<(), String> {
    let cases = [
        ("density", expr::density(source, 1.0), 3, 1),
        ("cost", expr::cost(source), 1, 2),
    ];
    for (what, result, vars, outputs) in cases {
        let problem = match &result {
            Ok(program) => invalid_program(program, vars, outputs),
            Err(e) => invalid_error(source, e),
        };
        if let Some(problem) = problem {
            return Err(format!("{what} {:?}: {problem}", excerpt(source)));
        }
    }
    Ok(())
}

/// The first 200 characters of `source`, for a failure message.
fn excerpt(source: &str) -> String {
    source.chars().take(200).collect()
}

// --- the checkers themselves -------------------------------------------------------

#[test]
fn the_checkers_reject_broken_programs_and_errors() {
    let good = expr::cost("x^2 + sin(x)").unwrap();
    assert_eq!(invalid_program(&good, 1, 2), None);
    // An operand that is not computed yet.
    let mut late = good.clone();
    let last = late.ops.len() as u32 - 1;
    late.ops[0] = Op::Neg(last);
    assert!(invalid_program(&late, 1, 2).is_some());
    // A constant beyond f32.
    let mut large = good.clone();
    large.ops[0] = Op::Const(1e39);
    assert!(invalid_program(&large, 1, 2).is_some());
    // An output beyond the program, and the wrong number of outputs.
    let mut output = good.clone();
    output.outputs[1] = 10_000;
    assert!(invalid_program(&output, 1, 2).is_some());
    assert!(invalid_program(&good, 1, 1).is_some());
    // WGSL that naga refuses.
    assert_eq!(
        wgsl_error(&format!("{}\n{}", expr_pow(), good.wgsl("f", &["x"]))),
        None
    );
    assert!(wgsl_error("fn f(x: f32) -> f32 {\n    return x +;\n}\n").is_some());

    let source = "x + é + expp(x)";
    let e = expr::density(source, 1.0).unwrap_err();
    assert_eq!(invalid_error(source, &e), None);
    let shifted = |offset: usize, column: usize, message: &str| Error::Expression {
        message: message.into(),
        offset,
        column,
    };
    // The column of byte 10 is 10 ('é' is two bytes).
    assert_eq!(invalid_error(source, &shifted(10, 10, "m")), None);
    assert!(invalid_error(source, &shifted(10, 11, "m")).is_some());
    assert!(
        invalid_error(source, &shifted(5, 5, "m")).is_some(),
        "inside 'é'"
    );
    assert!(invalid_error(source, &shifted(99, 16, "m")).is_some());
    assert!(invalid_error(source, &shifted(0, 1, "two\nlines")).is_some());
    assert!(invalid_error(source, &shifted(0, 1, &"m".repeat(201))).is_some());
    assert!(invalid_error(source, &Error::Density("d".into())).is_some());
}

/// Not a test of its own: run by `an_unbounded_recursion_on_the_small_stack_aborts`, in a
/// child process, with `COVGRID_SMALL_STACK_PROBE=1`.
#[test]
#[ignore = "aborts by design; run by an_unbounded_recursion_on_the_small_stack_aborts"]
fn small_stack_probe() {
    fn recurse(n: u64) -> u64 {
        let frame = std::hint::black_box([n; 8]);
        if n == 0 {
            0
        } else {
            recurse(n - 1) + frame[3]
        }
    }
    if std::env::var("COVGRID_SMALL_STACK_PROBE").is_ok_and(|v| v == "1") {
        // About 7,000 nested parentheses' worth of frames: far beyond 256 KiB.
        println!(
            "{}",
            on_small_stack(|| recurse(std::hint::black_box(100_000)))
        );
    }
}

#[test]
fn an_unbounded_recursion_on_the_small_stack_aborts() {
    let output = Command::new(std::env::current_exe().expect("the test binary"))
        .args(["--exact", "small_stack_probe", "--ignored", "--nocapture"])
        .env("COVGRID_SMALL_STACK_PROBE", "1")
        .output()
        .expect("run the probe");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success(), "the probe survived:\n{stderr}");
    assert!(stderr.contains("has overflowed its stack"), "{stderr}");
}

// --- the corpus ----------------------------------------------------------------------

/// The stored cases, `(name, expression)`, sorted by name.
fn stored_cases() -> Vec<(String, String)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/corpus/expressions");
    let mut cases: Vec<(String, String)> = std::fs::read_dir(&dir)
        .expect("the corpus folder")
        .map(|entry| entry.expect("a corpus entry").path())
        .filter(|path| path.extension().is_some_and(|e| e == "expr"))
        .map(|path| {
            let name = path.file_stem().unwrap().to_string_lossy().into_owned();
            (name, std::fs::read_to_string(&path).expect("a corpus file"))
        })
        .collect();
    cases.sort();
    assert!(cases.len() >= 30, "{} stored cases", cases.len());
    cases
}

/// The cases too large to store, made here. `cut`: the message quotes part of a token
/// longer than 60 characters, so it must hold an ellipsis.
fn generated_cases() -> Vec<(String, String, bool)> {
    let nest =
        |open: &str, close: &str, n: usize| format!("{}x{}", open.repeat(n), close.repeat(n));
    let digits = |n: usize| format!("1{}", "0".repeat(n));
    vec![
        ("parentheses-7000".into(), nest("(", ")", 7000), false),
        ("abs-10000".into(), nest("abs(", ")", 10_000), false),
        ("minus-50000".into(), nest("-", "", 50_000), false),
        ("plus-50000".into(), nest("+", "", 50_000), false),
        ("sum-50000".into(), vec!["x"; 50_000].join(" + "), false),
        ("product-50000".into(), vec!["2"; 50_000].join("*"), false),
        (
            "power-ones-20000".into(),
            format!("x{}", "^1".repeat(20_000)),
            false,
        ),
        ("max-10000".into(), nest("max(1, ", ")", 10_000), false),
        ("sign-group-10000".into(), nest("-(", ")", 10_000), false),
        (
            "limit-plus-one".into(),
            nest("(", ")", MAX_DEPTH + 1),
            false,
        ),
        (
            "name-1mb".into(),
            format!("x + {}", "a".repeat(1 << 20)),
            true,
        ),
        (
            "function-1mb".into(),
            format!("{}(x)", "f".repeat(1 << 20)),
            true,
        ),
        (
            "number-1mb".into(),
            format!("1.{}.5", "2".repeat(1 << 20)),
            true,
        ),
        (
            "minus-1e308-in-digits".into(),
            format!("x * -{}", digits(308)),
            true,
        ),
        (
            "1e400-in-digits".into(),
            format!("x + {}", digits(400)),
            true,
        ),
        (
            "spaces-1mb-then-dollar".into(),
            format!("x{}$", " ".repeat(1 << 20)),
            false,
        ),
        (
            "constant-slice-4000-characters".into(),
            format!("ln(0 * ({})) + x", vec!["1"; 2000].join("+")),
            true,
        ),
    ]
}

/// The expression error of `source` as a density or a cost, checked for form.
fn parser_error(source: &str, field: &str) -> (usize, String) {
    let owned = source.to_string();
    let cost = field == "cost";
    let result = on_small_stack(move || {
        if cost {
            expr::cost(&owned)
        } else {
            expr::density(&owned, 1.0)
        }
    });
    let e = match result {
        Err(e) => e,
        Ok(_) => panic!("{field} {:?}: accepted", excerpt(source)),
    };
    if let Some(problem) = invalid_error(source, &e) {
        panic!("{field} {:?}: {problem}", excerpt(source));
    }
    match e {
        Error::Expression {
            column, message, ..
        } => (column, message),
        _ => unreachable!("checked above"),
    }
}

/// A scenario with `source` as `[field] expr` on line 7, and the file column of the
/// expression's column `column`: exact where the string holds no backslash, the string's
/// start where it does (an escape, or a backslash in a literal string).
fn scenario_text(field: &str, source: &str, column: usize) -> (String, usize) {
    let literal = !source.contains('\'') && !source.chars().any(char::is_control);
    let value = if literal {
        format!("'{source}'")
    } else {
        let mut escaped = String::from("\"");
        for c in source.chars() {
            match c {
                '"' => escaped.push_str("\\\""),
                '\\' => escaped.push_str("\\\\"),
                c if c.is_control() => escaped.push_str(&format!("\\u{:04X}", c as u32)),
                c => escaped.push(c),
            }
        }
        escaped.push('"');
        escaped
    };
    let file_column = if value.contains('\\') { 8 } else { 8 + column };
    let text = format!(
        "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n\
         [grid]\nresolution = 16\n[{field}]\nkind = \"expression\"\nexpr = {value}\n\
         [vehicles]\ncount = 2\n"
    );
    (text, file_column)
}

/// `covgrid check` on `source` as `[field] expr`: exit 2, one line naming the file, the
/// field, the line and column and the parser's message; no panic; nothing on stdout.
fn check_rejects(dir: &Path, name: &str, field: &str, source: &str, cut: bool) {
    let (column, message) = parser_error(source, field);
    if cut {
        assert!(message.contains('…'), "{name}: {field}: {message}");
    }
    let (text, file_column) = scenario_text(field, source, column);
    let path: PathBuf = dir.join(format!("{name}-{field}.toml"));
    std::fs::write(&path, text).expect("write the scenario");
    let output = Command::new(env!("CARGO_BIN_EXE_covgrid"))
        .arg("check")
        .arg(&path)
        .output()
        .expect("start covgrid");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{name}: {field}: {stderr}");
    assert!(!stderr.contains("panicked"), "{name}: {field}: {stderr}");
    assert!(output.stdout.is_empty(), "{name}: {field}: stdout");
    let expected = format!(
        "error: {}:7:{file_column}: {field}.expr: {message} at column {column}\n",
        path.display()
    );
    assert_eq!(stderr, expected, "{name}: {field}");
}

#[test]
fn the_corpus_is_refused_with_located_errors() {
    let dir = common::scratch("hostile-corpus");
    std::fs::create_dir_all(&dir).expect("the scratch folder");
    let stored = stored_cases().into_iter().map(|(n, s)| (n, s, false));
    for (name, source, cut) in stored.chain(generated_cases()) {
        for field in ["density", "cost"] {
            check_rejects(&dir, &name, field, &source, cut);
        }
    }
}

#[test]
fn the_generated_cases_fail_for_the_reason_they_stand_for() {
    let reason = |source: &str| parser_error(source, "density").1;
    let cases = generated_cases();
    let find = |name: &str| &cases.iter().find(|c| c.0 == name).expect(name).1;
    for name in [
        "parentheses-7000",
        "abs-10000",
        "minus-50000",
        "plus-50000",
        "power-ones-20000",
        "max-10000",
        "sign-group-10000",
        "limit-plus-one",
    ] {
        assert!(
            reason(find(name)).starts_with("the expression nests more than 64 deep"),
            "{name}: {}",
            reason(find(name))
        );
    }
    for name in ["sum-50000", "product-50000"] {
        let (column, message) = parser_error(find(name), "density");
        assert_eq!(
            message,
            "the expression is too long (more than 4096 operations)"
        );
        // Refused where the limit is passed, far before the end.
        assert!(column < find(name).len() / 10, "{name}: column {column}");
    }
    assert!(reason(find("name-1mb")).starts_with("unknown variable 'aaaa"));
    assert!(reason(find("function-1mb")).starts_with("unknown function 'ffff"));
    assert!(reason(find("number-1mb")).starts_with("invalid number '1.22"));
    let m = reason(find("minus-1e308-in-digits"));
    assert!(m.ends_with("…' = -1e308 is too large for f32"), "{m}");
    assert!(reason(find("1e400-in-digits")).ends_with("…' is out of range"));
    assert_eq!(
        reason(find("spaces-1mb-then-dollar")),
        "unexpected character '$'"
    );
    assert!(
        reason(find("constant-slice-4000-characters")).ends_with("…' is -inf, not a finite number")
    );
    // The limit itself parses.
    let deepest = format!("{}x{}", "(".repeat(MAX_DEPTH), ")".repeat(MAX_DEPTH));
    assert!(on_small_stack(move || expr::cost(&deepest)).is_ok());
}

// --- property tests ------------------------------------------------------------------

/// Pieces of expressions, good and bad.
const FRAGMENTS: [&str; 49] = [
    "x", "y", "t", "0", "1", "2", "0.5", "1e38", "3.5e38", "1e308", "1e-300", ".", "e", "pi", "+",
    "-", "*", "/", "^", "(", ")", ",", " ", "exp(", "ln(", "log10(", "sqrt(", "abs(", "sin(",
    "cos(", "tan(", "atan2(", "min(", "max(", "pow(", "clamp(", "expp(", "0^", "é", "$", "\n",
    "\r", "\u{b}", "\u{c}", "\u{85}", "\u{2028}", "\u{202e}", "1.2.3", "--",
];

/// Valid expressions to mutate.
const SEEDS: [&str; 10] = [
    "x^2",
    "exp(-((x - 0.3)^2 + (y - 0.4)^2) / 0.02) * (1 + 0.5 * sin(t))",
    "1 - exp(-x / 0.3)",
    "log10(1 + x^2) + atan2(x, 1 + x)",
    "clamp(x, 0.2, 0.8)^3 + x / (1 + x)",
    "e^x - 2^x + pi * x^-2",
    "min(x, 0.5)^2 + max(x^2, x)",
    "abs(x - 0.5)^3 + pow(x, x)",
    "-x^-2^-x",
    "((((x))))",
];

/// Openers of nesting and the text that closes each.
const OPENERS: [(&str, &str); 8] = [
    ("(", ")"),
    ("abs(", ")"),
    ("-", ""),
    ("+", ""),
    ("x^", ""),
    ("2^-", ""),
    ("min(1, ", ")"),
    ("clamp(x, 0, ", ")"),
];

fn runner(cases: u32) -> TestRunner {
    let config = Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    };
    TestRunner::new_with_rng(config, TestRng::deterministic_rng(RngAlgorithm::ChaCha))
}

/// Runs `strategy`'s cases through [`check`] on a small stack.
fn property<S>(cases: u32, strategy: impl FnOnce() -> S + Send + 'static)
where
    S: Strategy<Value = String>,
{
    on_small_stack(move || {
        runner(cases)
            .run(&strategy(), |source| {
                check(&source).map_err(TestCaseError::fail)
            })
            .unwrap_or_else(|e| panic!("{e}"));
    });
}

#[test]
fn random_fragments_give_a_program_or_a_located_error() {
    property(1000, || {
        let piece = prop_oneof![
            4 => proptest::sample::select(&FRAGMENTS[..]).prop_map(String::from),
            1 => any::<char>().prop_map(String::from),
        ];
        proptest::collection::vec(piece, 0..80).prop_map(|pieces| pieces.concat())
    });
}

/// One edit of a string, by character position.
#[derive(Debug, Clone)]
enum Edit {
    Delete(proptest::sample::Index),
    Insert(proptest::sample::Index, &'static str),
    Replace(proptest::sample::Index, &'static str),
    Duplicate(proptest::sample::Index, proptest::sample::Index),
    Wrap(usize, usize),
}

fn apply(seed: &str, edits: &[Edit]) -> String {
    let mut chars: Vec<char> = seed.chars().collect();
    for edit in edits {
        let len = chars.len();
        match edit {
            Edit::Delete(i) if len > 0 => {
                chars.remove(i.index(len));
            }
            Edit::Insert(i, text) => {
                let at = i.index(len + 1);
                chars.splice(at..at, text.chars());
            }
            Edit::Replace(i, text) if len > 0 => {
                let at = i.index(len);
                chars.splice(at..=at, text.chars());
            }
            Edit::Duplicate(i, j) if len > 0 => {
                let (a, b) = (i.index(len), j.index(len));
                let (a, b) = (a.min(b), a.max(b) + 1);
                let copy: Vec<char> = chars[a..b].to_vec();
                chars.splice(a..a, copy);
            }
            Edit::Wrap(opener, levels) => {
                let (open, close) = OPENERS[*opener];
                let mut wrapped: Vec<char> = open.repeat(*levels).chars().collect();
                wrapped.append(&mut chars);
                wrapped.extend(close.repeat(*levels).chars());
                chars = wrapped;
            }
            _ => {}
        }
    }
    chars.into_iter().collect()
}

#[test]
fn mutated_expressions_give_a_program_or_a_located_error() {
    property(1000, || {
        let fragment = proptest::sample::select(&FRAGMENTS[..]);
        let index = any::<proptest::sample::Index>;
        let edit = prop_oneof![
            index().prop_map(Edit::Delete),
            (index(), fragment.clone()).prop_map(|(i, f)| Edit::Insert(i, f)),
            (index(), fragment).prop_map(|(i, f)| Edit::Replace(i, f)),
            (index(), index()).prop_map(|(i, j)| Edit::Duplicate(i, j)),
            (0..OPENERS.len(), 0..2 * MAX_DEPTH).prop_map(|(o, n)| Edit::Wrap(o, n)),
        ];
        (
            proptest::sample::select(&SEEDS[..]),
            proptest::collection::vec(edit, 1..6),
        )
            .prop_map(|(seed, edits)| apply(seed, &edits))
    });
}

#[test]
fn mixed_nesting_around_the_limit_gives_a_program_or_a_located_error() {
    property(500, || {
        (
            proptest::collection::vec(0..OPENERS.len(), 0..2 * MAX_DEPTH),
            proptest::sample::select(&FRAGMENTS[..]),
        )
            .prop_map(|(openers, core)| {
                let open: String = openers.iter().map(|&k| OPENERS[k].0).collect();
                let close: String = openers.iter().rev().map(|&k| OPENERS[k].1).collect();
                format!("{open}{core}{close}")
            })
    });
}

/// Random well-formed expressions, mostly valid, up to about 20 levels deep.
fn grammar() -> impl Strategy<Value = String> {
    let leaf = proptest::sample::select(&["x", "y", "t", "0", "1", "2.5", "pi", "e", "1e38"][..])
        .prop_map(String::from);
    leaf.prop_recursive(20, 200, 3, |inner| {
        let op = proptest::sample::select(&["+", "-", "*", "/", "^"][..]);
        let f1 = proptest::sample::select(
            &["exp", "ln", "log10", "sqrt", "abs", "sin", "cos", "tan"][..],
        );
        let f2 = proptest::sample::select(&["atan2", "min", "max", "pow"][..]);
        prop_oneof![
            (inner.clone(), op, inner.clone()).prop_map(|(a, o, b)| format!("{a} {o} {b}")),
            inner.clone().prop_map(|a| format!("-{a}")),
            inner.clone().prop_map(|a| format!("({a})")),
            (f1, inner.clone()).prop_map(|(f, a)| format!("{f}({a})")),
            (f2, inner.clone(), inner.clone()).prop_map(|(f, a, b)| format!("{f}({a}, {b})")),
            (inner.clone(), inner.clone(), inner)
                .prop_map(|(a, b, c)| format!("clamp({a}, {b}, {c})")),
        ]
    })
}

#[test]
fn random_grammatical_expressions_give_a_program_or_a_located_error() {
    property(600, grammar);
}
