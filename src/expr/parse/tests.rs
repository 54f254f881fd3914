//! Unit tests of the parser.

use super::*;

const VARS: [&str; 1] = ["x"];

fn message(source: &str) -> (usize, String) {
    match parse(source, &VARS) {
        Err(Error::Expression {
            column, message, ..
        }) => (column, message),
        other => panic!("expected an expression error, got {other:?}"),
    }
}

/// `levels` copies of `open`, then `x`, then `levels` copies of `close`.
fn nest(open: &str, close: &str, levels: usize) -> String {
    format!("{}x{}", open.repeat(levels), close.repeat(levels))
}

/// Every construct that nests, on its own and mixed.
const NESTINGS: [(&str, &str); 7] = [
    ("(", ")"),
    ("abs(", ")"),
    ("-", ""),
    ("+", ""),
    ("x^", ""),
    ("max(1, ", ")"),
    ("-(x * 2 + ", ")"),
];

#[test]
fn nesting_up_to_the_limit_parses_and_one_more_is_an_error() {
    for (open, close) in NESTINGS {
        // `-(x * 2 + ` nests two levels per copy.
        let per = if open.starts_with("-(") { 2 } else { 1 };
        let deepest = nest(open, close, MAX_DEPTH / per);
        let node = parse(&deepest, &VARS).unwrap_or_else(|e| panic!("{open}: {e}"));
        assert!(
            height(&node) <= MAX_HEIGHT,
            "{open}: height {}",
            height(&node)
        );
        let (column, m) = message(&nest(open, close, MAX_DEPTH / per + 1));
        assert!(
            m.starts_with("the expression nests more than 64 deep"),
            "{m}"
        );
        // The error names the construct that goes one level too deep.
        let at = open.len() * (MAX_DEPTH / per) + if per == 2 { 1 } else { 0 };
        assert!(column <= at + open.len(), "{open}: column {column}");
        assert!(column > at - open.len(), "{open}: column {column}");
    }
}

#[test]
fn the_tallest_trees_stay_within_the_height_bound() {
    // Per level: a sum, a product, a power and a call, then the next level.
    let mut tallest = "x".to_string();
    for _ in 0..MAX_DEPTH / 2 {
        tallest = format!("x + x * abs(x + x * ({tallest})^x)^x");
    }
    let node = parse(&tallest, &VARS).unwrap();
    let h = height(&node);
    assert!(h <= MAX_HEIGHT, "height {h}");
    assert!(h > 3 * MAX_DEPTH, "height {h}: not the tallest shape");
}

#[test]
fn a_long_flat_sum_is_refused_while_it_is_read() {
    let sum = vec!["1"; 50_000].join("+");
    let (column, m) = message(&sum);
    assert_eq!(m, "the expression is too long (more than 4096 operations)");
    // 4096 operations are 2048 numbers and 2048 '+' signs, one character each: the
    // error is at the next number, long before the end.
    assert_eq!(column, MAX_OPS + 1);
    // A flat sum within the limit is a single chain node, whatever its length.
    let node = parse(&vec!["x"; 2048].join("-"), &VARS).unwrap();
    assert_eq!(height(&node), 2);
}

#[test]
fn reading_stops_at_the_first_error() {
    // The '$' after the error is never read.
    assert_eq!(message("2 x $").1, "expected an operator, found 'x'");
    assert_eq!(message("x $ 1").1, "unexpected character '$'");
}

#[test]
fn a_group_quotes_with_its_parentheses() {
    let node = parse("(-1)^0.5", &VARS).unwrap();
    assert_eq!(node.span, 0..8);
    let NodeKind::Pow(base, _) = &node.kind else {
        panic!("{node:?}")
    };
    assert_eq!(base.span, 0..4);
}

#[test]
fn long_tokens_are_cut_in_messages() {
    let name = "a".repeat(1_000_000);
    let (column, m) = message(&format!("x + {name}"));
    assert_eq!(column, 5);
    let quoted = format!("'{}…'", "a".repeat(MAX_QUOTE - 1));
    assert!(
        m.starts_with(&format!("unknown variable {quoted} (")),
        "{m}"
    );
    let digits = format!("1.{}", "2".repeat(500));
    let m = message(&format!("{digits}.5")).1;
    assert_eq!(m, format!("invalid number '1.{}…'", "2".repeat(57)));
    let huge = format!("1{}", "0".repeat(400));
    let m = message(&huge).1;
    assert_eq!(
        m,
        format!("the number '1{}…' is out of range", "0".repeat(58))
    );
}

#[test]
fn excerpt_and_number_keep_to_sixty_characters() {
    assert_eq!(excerpt("short"), "short");
    let exactly = "é".repeat(MAX_QUOTE);
    assert_eq!(excerpt(&exactly), exactly);
    let longer = "é".repeat(MAX_QUOTE + 1);
    let cut = excerpt(&longer);
    assert_eq!(cut.chars().count(), MAX_QUOTE);
    assert_eq!(cut, format!("{}…", "é".repeat(MAX_QUOTE - 1)));
    assert_eq!(excerpt("a\tb\nc"), "a\\tb\\nc");
    assert_eq!(excerpt("\u{202e}'\\"), "\\u{202e}'\\");
    assert_eq!(number(1e39), "1000000000000000000000000000000000000000");
    assert_eq!(number(-1e308), "-1e308");
    assert_eq!(number(1e-300), "1e-300");
    assert_eq!(number(0.5), "0.5");
}
