//! Tokenizer and recursive-descent parser: expression text to an AST with byte spans.
//!
//! Grammar (lowest precedence first; `^` is right-associative and binds tighter than a
//! unary sign, so `-x^2 = -(x^2)` and `2^-x = 2^(-x)`):
//!
//! ```text
//! sum     := product (('+' | '-') product)*
//! product := unary (('*' | '/') unary)*
//! unary   := ('+' | '-') unary | power
//! power   := atom ('^' unary)?
//! atom    := number | name | name '(' sum (',' sum)* ')' | '(' sum ')'
//! ```
//!
//! Hostile input is refused before it can exhaust the stack or the memory:
//!
//! - Tokens are read one at a time as the parser asks for them, so an error stops the
//!   reading where it is found.
//! - The recursion nests at most [`MAX_DEPTH`] deep: each parenthesized group, function
//!   call, unary sign and exponent is one level. A flat sum or product is a loop, and its
//!   node ([`NodeKind::Chain`]) holds its terms in a list, so the tree's height is at most
//!   [`MAX_HEIGHT`] and every recursion over it (lowering in `lower.rs`, and the derived
//!   `Drop`, `Clone`, `PartialEq` and `Debug`) is bounded by the same limit.
//! - Every number, name, operator and call counts as one operation as it is parsed, and
//!   more than [`MAX_OPS`] is an error there, before the rest is read.
//! - Messages quote at most [`MAX_QUOTE`] characters of the input ([`excerpt`]).

use std::ops::Range;

use crate::{Error, Result};

/// Most operations a program may hold (values and derivative together); the parser counts
/// them as it reads, so a longer expression is refused before it is compiled.
pub const MAX_OPS: usize = 4096;

/// Byte range of a node in the source.
pub type Span = Range<usize>;

/// Deepest nesting of parenthesized groups, function calls, unary signs and exponents.
pub const MAX_DEPTH: usize = 64;

/// Greatest height of a parsed tree: each level of nesting adds at most a sum, a product,
/// a power and a call or sign node.
pub const MAX_HEIGHT: usize = 4 * (MAX_DEPTH + 1);

/// Most characters of the input (or of a number) that a message quotes.
pub const MAX_QUOTE: usize = 60;

/// `c` as a message shows it: control and other unprintable characters escaped
/// (`\n`, `\u{202e}`), so a message stays one plain line.
fn shown(c: char) -> String {
    match c {
        '\'' | '"' | '\\' => c.to_string(),
        _ => c.escape_debug().to_string(),
    }
}

/// `text` as a message quotes it: unprintable characters escaped, and cut to at most
/// [`MAX_QUOTE`] characters, the last of them an ellipsis, when it is longer.
pub fn excerpt(text: &str) -> String {
    let mut out: Vec<char> = Vec::with_capacity(MAX_QUOTE + 8);
    for c in text.chars() {
        out.extend(shown(c).chars());
        if out.len() > MAX_QUOTE {
            out.truncate(MAX_QUOTE - 1);
            out.push('…');
            break;
        }
    }
    out.into_iter().collect()
}

/// `v` for a message: its shortest decimal form, or its exponent form when the decimal
/// one is longer than [`MAX_QUOTE`] characters (`1e308`, not 309 digits).
pub fn number(v: f64) -> String {
    let plain = v.to_string();
    if plain.len() <= MAX_QUOTE {
        plain
    } else {
        format!("{v:e}")
    }
}

/// The operators of a chain: `+ -` in a sum, `* /` in a product.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BinOp {
    Add,
    Sub,
    Mul,
    Div,
}

/// Built-in functions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Func {
    Exp,
    Ln,
    Log10,
    Sqrt,
    Abs,
    Sin,
    Cos,
    Tan,
    Atan2,
    Min,
    Max,
    Pow,
    Clamp,
}

impl Func {
    /// Every function, with its name.
    pub const ALL: [(&'static str, Func); 13] = [
        ("exp", Func::Exp),
        ("ln", Func::Ln),
        ("log10", Func::Log10),
        ("sqrt", Func::Sqrt),
        ("abs", Func::Abs),
        ("sin", Func::Sin),
        ("cos", Func::Cos),
        ("tan", Func::Tan),
        ("atan2", Func::Atan2),
        ("min", Func::Min),
        ("max", Func::Max),
        ("pow", Func::Pow),
        ("clamp", Func::Clamp),
    ];

    fn named(name: &str) -> Option<Func> {
        Func::ALL.iter().find(|(n, _)| *n == name).map(|&(_, f)| f)
    }

    /// Number of arguments.
    pub fn arity(self) -> usize {
        match self {
            Func::Atan2 | Func::Min | Func::Max | Func::Pow => 2,
            Func::Clamp => 3,
            _ => 1,
        }
    }
}

/// An expression tree node.
#[derive(Debug, Clone, PartialEq)]
pub struct Node {
    pub kind: NodeKind,
    pub span: Span,
}

#[derive(Debug, Clone, PartialEq)]
pub enum NodeKind {
    /// A literal, or `pi` / `e`.
    Number(f64),
    /// Variable `k` of the list the expression was parsed with.
    Var(usize),
    Neg(Box<Node>),
    /// `first op₁ term₁ op₂ term₂ …`, evaluated left to right: a sum (`+ -`) or a
    /// product (`* /`) of at least two terms.
    Chain(Box<Node>, Vec<(BinOp, Node)>),
    /// `base ^ exponent`.
    Pow(Box<Node>, Box<Node>),
    Call(Func, Vec<Node>),
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Token {
    Number(f64),
    /// A name; its text is the token's span.
    Name,
    Symbol(char),
    End,
}

/// An `Error::Expression` at byte `offset` of `source`.
pub fn error(source: &str, offset: usize, message: impl Into<String>) -> Error {
    let offset = offset.min(source.len());
    Error::Expression {
        message: message.into(),
        offset,
        column: source[..offset].chars().count() + 1,
    }
}

/// The token that starts at or after byte `k` of `source` (after whitespace).
fn token(source: &str, mut k: usize) -> Result<(Token, Span)> {
    let bytes = source.as_bytes();
    while let Some(c) = source[k..].chars().next().filter(|c| c.is_whitespace()) {
        k += c.len_utf8();
    }
    let start = k;
    let Some(c) = source[k..].chars().next() else {
        return Ok((Token::End, k..k));
    };
    if c.is_ascii_digit() || c == '.' {
        while k < bytes.len() && (bytes[k].is_ascii_digit() || bytes[k] == b'.') {
            k += 1;
        }
        // An exponent only when digits follow `e` (so `2e` is `2` then the name `e`).
        if k < bytes.len() && (bytes[k] == b'e' || bytes[k] == b'E') {
            let mut m = k + 1;
            if m < bytes.len() && (bytes[m] == b'+' || bytes[m] == b'-') {
                m += 1;
            }
            if m < bytes.len() && bytes[m].is_ascii_digit() {
                while m < bytes.len() && bytes[m].is_ascii_digit() {
                    m += 1;
                }
                k = m;
            }
        }
        let text = &source[start..k];
        let value: f64 = text
            .parse()
            .map_err(|_| error(source, start, format!("invalid number '{}'", excerpt(text))))?;
        if !value.is_finite() {
            return Err(error(
                source,
                start,
                format!("the number '{}' is out of range", excerpt(text)),
            ));
        }
        Ok((Token::Number(value), start..k))
    } else if c.is_ascii_alphabetic() || c == '_' {
        while k < bytes.len() && (bytes[k].is_ascii_alphanumeric() || bytes[k] == b'_') {
            k += 1;
        }
        Ok((Token::Name, start..k))
    } else if "+-*/^(),".contains(c) {
        Ok((Token::Symbol(c), start..k + 1))
    } else {
        Err(error(
            source,
            start,
            format!("unexpected character '{}'", shown(c)),
        ))
    }
}

struct Parser<'a> {
    source: &'a str,
    vars: &'a [&'a str],
    /// The next token, read ahead.
    current: (Token, Span),
    /// Levels of nesting entered and not left.
    depth: usize,
    /// Operations read so far: nodes, and each operator of a chain.
    nodes: usize,
}

fn describe(token: &Token, source: &str, span: &Span) -> String {
    match token {
        Token::End => "the end of the expression".into(),
        _ => format!("'{}'", excerpt(&source[span.clone()])),
    }
}

impl Parser<'_> {
    fn peek(&self) -> &(Token, Span) {
        &self.current
    }

    /// The current token; reads the one after it.
    fn next(&mut self) -> Result<(Token, Span)> {
        let t = self.current.clone();
        if t.0 != Token::End {
            self.current = token(self.source, t.1.end)?;
        }
        Ok(t)
    }

    fn symbol(&self) -> Option<char> {
        match self.current.0 {
            Token::Symbol(c) => Some(c),
            _ => None,
        }
    }

    fn unexpected(&self, expected: &str) -> Error {
        let (token, span) = self.peek();
        error(
            self.source,
            span.start,
            format!(
                "expected {expected}, found {}",
                describe(token, self.source, span)
            ),
        )
    }

    /// Counts one more operation, the one at byte `at`, against [`MAX_OPS`].
    fn count(&mut self, at: usize) -> Result<()> {
        self.nodes += 1;
        if self.nodes > MAX_OPS {
            return Err(error(
                self.source,
                at,
                format!("the expression is too long (more than {MAX_OPS} operations)"),
            ));
        }
        Ok(())
    }

    /// A new node, counted.
    fn node(&mut self, kind: NodeKind, span: Span) -> Result<Node> {
        self.count(span.start)?;
        Ok(Node { kind, span })
    }

    /// `inner` one level of nesting deeper, the level starting at byte `at`.
    fn nested<T>(&mut self, at: usize, inner: impl FnOnce(&mut Self) -> Result<T>) -> Result<T> {
        if self.depth >= MAX_DEPTH {
            return Err(error(
                self.source,
                at,
                format!(
                    "the expression nests more than {MAX_DEPTH} deep (parentheses, \
                     function calls, signs and exponents); write it with less nesting"
                ),
            ));
        }
        self.depth += 1;
        let result = inner(self);
        self.depth -= 1;
        result
    }

    /// `first` followed by the terms `term` reads while the next symbol is one of `ops`.
    fn chain(
        &mut self,
        first: Node,
        ops: [(char, BinOp); 2],
        term: fn(&mut Self) -> Result<Node>,
    ) -> Result<Node> {
        let mut rest = Vec::new();
        while let Some(op) = self
            .symbol()
            .and_then(|c| ops.iter().find(|(s, _)| *s == c).map(|&(_, op)| op))
        {
            let at = self.next()?.1.start;
            self.count(at)?;
            rest.push((op, term(self)?));
        }
        if rest.is_empty() {
            return Ok(first);
        }
        let span = first.span.start..rest.last().expect("a term").1.span.end;
        Ok(Node {
            kind: NodeKind::Chain(Box::new(first), rest),
            span,
        })
    }

    fn sum(&mut self) -> Result<Node> {
        let first = self.product()?;
        self.chain(first, [('+', BinOp::Add), ('-', BinOp::Sub)], Self::product)
    }

    fn product(&mut self) -> Result<Node> {
        let first = self.unary()?;
        self.chain(first, [('*', BinOp::Mul), ('/', BinOp::Div)], Self::unary)
    }

    fn unary(&mut self) -> Result<Node> {
        match self.symbol() {
            Some(sign @ ('+' | '-')) => {
                let start = self.next()?.1.start;
                let operand = self.nested(start, Self::unary)?;
                let span = start..operand.span.end;
                if sign == '+' {
                    Ok(Node {
                        kind: operand.kind,
                        span,
                    })
                } else {
                    self.node(NodeKind::Neg(Box::new(operand)), span)
                }
            }
            _ => self.power(),
        }
    }

    fn power(&mut self) -> Result<Node> {
        let base = self.atom()?;
        if self.symbol() == Some('^') {
            let at = self.next()?.1.start;
            let exponent = self.nested(at, Self::unary)?;
            let span = base.span.start..exponent.span.end;
            return self.node(NodeKind::Pow(Box::new(base), Box::new(exponent)), span);
        }
        Ok(base)
    }

    fn atom(&mut self) -> Result<Node> {
        let (token, span) = self.peek().clone();
        match token {
            Token::Number(v) => {
                self.next()?;
                self.node(NodeKind::Number(v), span)
            }
            Token::Symbol('(') => {
                self.next()?;
                self.nested(span.start, |p| {
                    let inner = p.sum()?;
                    let close = p.close(span.start)?;
                    // The group's span holds its parentheses: `(-1)^0.5` quotes as written.
                    Ok(Node {
                        kind: inner.kind,
                        span: span.start..close.end,
                    })
                })
            }
            Token::Name => {
                self.next()?;
                let name = &self.source[span.clone()];
                if self.symbol() == Some('(') {
                    return self.call(span);
                }
                if let Some(k) = self.vars.iter().position(|v| *v == name) {
                    return self.node(NodeKind::Var(k), span);
                }
                let constant = match name {
                    "pi" => Some(std::f64::consts::PI),
                    "e" => Some(std::f64::consts::E),
                    _ => None,
                };
                if let Some(v) = constant {
                    return self.node(NodeKind::Number(v), span);
                }
                if Func::named(name).is_some() {
                    return Err(error(
                        self.source,
                        span.start,
                        format!("'{name}' is a function: write {name}(...)"),
                    ));
                }
                Err(error(
                    self.source,
                    span.start,
                    format!(
                        "unknown variable '{}' (this expression knows {}, pi and e)",
                        excerpt(name),
                        self.vars.join(", ")
                    ),
                ))
            }
            _ => Err(self.unexpected("a number, a variable, a function or '('")),
        }
    }

    fn close(&mut self, open: usize) -> Result<Span> {
        if self.symbol() == Some(')') {
            return Ok(self.next()?.1);
        }
        let (token, span) = self.peek();
        Err(error(
            self.source,
            span.start,
            format!(
                "expected ')' to close the '(' at column {}, found {}",
                self.source[..open].chars().count() + 1,
                describe(token, self.source, span)
            ),
        ))
    }

    fn call(&mut self, name_span: Span) -> Result<Node> {
        let name = &self.source[name_span.clone()];
        let Some(func) = Func::named(name) else {
            return Err(error(
                self.source,
                name_span.start,
                format!("unknown function '{}'", excerpt(name)),
            ));
        };
        let open = self.next()?.1.start;
        let (args, end) = self.nested(name_span.start, |p| {
            let mut args = vec![p.sum()?];
            while p.symbol() == Some(',') {
                p.next()?;
                args.push(p.sum()?);
            }
            Ok((args, p.close(open)?.end))
        })?;
        if args.len() != func.arity() {
            let plural = if func.arity() == 1 { "" } else { "s" };
            return Err(error(
                self.source,
                name_span.start,
                format!(
                    "'{name}' takes {} argument{plural}, got {}",
                    func.arity(),
                    args.len()
                ),
            ));
        }
        self.node(NodeKind::Call(func, args), name_span.start..end)
    }
}

/// Parses `source`, whose variables are `vars` (in that order).
pub fn parse(source: &str, vars: &[&str]) -> Result<Node> {
    let first = token(source, 0)?;
    if first.0 == Token::End {
        return Err(error(source, 0, "the expression is empty"));
    }
    let mut parser = Parser {
        source,
        vars,
        current: first,
        depth: 0,
        nodes: 0,
    };
    let node = parser.sum()?;
    if parser.peek().0 != Token::End {
        let message = if parser.symbol() == Some(')') {
            "unmatched ')'".to_string()
        } else {
            let (token, span) = parser.peek();
            format!(
                "expected an operator, found {}",
                describe(token, source, span)
            )
        };
        return Err(error(source, parser.peek().1.start, message));
    }
    Ok(node)
}

/// The height of `node`'s tree (a leaf is 1).
#[cfg(test)]
pub fn height(node: &Node) -> usize {
    1 + match &node.kind {
        NodeKind::Number(_) | NodeKind::Var(_) => 0,
        NodeKind::Neg(a) => height(a),
        NodeKind::Chain(first, rest) => rest
            .iter()
            .map(|(_, n)| height(n))
            .fold(height(first), usize::max),
        NodeKind::Pow(a, b) => height(a).max(height(b)),
        NodeKind::Call(_, args) => args.iter().map(height).max().unwrap_or(0),
    }
}

#[cfg(test)]
mod tests;
