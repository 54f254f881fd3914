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

use std::ops::Range;

use crate::{Error, Result};

/// Byte range of a node in the source.
pub type Span = Range<usize>;

/// Binary operators.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BinOp {
    Add,
    Sub,
    Mul,
    Div,
    Pow,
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
    Binary(BinOp, Box<Node>, Box<Node>),
    Call(Func, Vec<Node>),
}

#[derive(Debug, Clone, PartialEq)]
enum Token {
    Number(f64),
    Name(String),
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

fn tokenize(source: &str) -> Result<Vec<(Token, Span)>> {
    let mut tokens = Vec::new();
    let bytes = source.as_bytes();
    let mut k = 0;
    while k < source.len() {
        let c = source[k..].chars().next().expect("k is on a char boundary");
        let start = k;
        if c.is_whitespace() {
            k += c.len_utf8();
        } else if c.is_ascii_digit() || c == '.' {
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
                .map_err(|_| error(source, start, format!("invalid number '{text}'")))?;
            if !value.is_finite() {
                return Err(error(
                    source,
                    start,
                    format!("the number '{text}' is out of range"),
                ));
            }
            tokens.push((Token::Number(value), start..k));
        } else if c.is_ascii_alphabetic() || c == '_' {
            while k < bytes.len() && (bytes[k].is_ascii_alphanumeric() || bytes[k] == b'_') {
                k += 1;
            }
            tokens.push((Token::Name(source[start..k].to_string()), start..k));
        } else if "+-*/^(),".contains(c) {
            k += 1;
            tokens.push((Token::Symbol(c), start..k));
        } else {
            return Err(error(source, start, format!("unexpected character '{c}'")));
        }
    }
    tokens.push((Token::End, source.len()..source.len()));
    Ok(tokens)
}

struct Parser<'a> {
    source: &'a str,
    vars: &'a [&'a str],
    tokens: Vec<(Token, Span)>,
    at: usize,
}

fn describe(token: &Token, source: &str, span: &Span) -> String {
    match token {
        Token::End => "the end of the expression".into(),
        _ => format!("'{}'", &source[span.clone()]),
    }
}

impl Parser<'_> {
    fn peek(&self) -> &(Token, Span) {
        &self.tokens[self.at]
    }

    fn next(&mut self) -> (Token, Span) {
        let t = self.tokens[self.at].clone();
        if t.0 != Token::End {
            self.at += 1;
        }
        t
    }

    fn symbol(&self) -> Option<char> {
        match self.peek().0 {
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

    fn sum(&mut self) -> Result<Node> {
        let mut left = self.product()?;
        while let Some(op @ ('+' | '-')) = self.symbol() {
            self.next();
            let right = self.product()?;
            let op = if op == '+' { BinOp::Add } else { BinOp::Sub };
            left = binary(op, left, right);
        }
        Ok(left)
    }

    fn product(&mut self) -> Result<Node> {
        let mut left = self.unary()?;
        while let Some(op @ ('*' | '/')) = self.symbol() {
            self.next();
            let right = self.unary()?;
            let op = if op == '*' { BinOp::Mul } else { BinOp::Div };
            left = binary(op, left, right);
        }
        Ok(left)
    }

    fn unary(&mut self) -> Result<Node> {
        match self.symbol() {
            Some(sign @ ('+' | '-')) => {
                let start = self.next().1.start;
                let operand = self.unary()?;
                let span = start..operand.span.end;
                Ok(if sign == '+' {
                    Node {
                        kind: operand.kind,
                        span,
                    }
                } else {
                    Node {
                        kind: NodeKind::Neg(Box::new(operand)),
                        span,
                    }
                })
            }
            _ => self.power(),
        }
    }

    fn power(&mut self) -> Result<Node> {
        let base = self.atom()?;
        if self.symbol() == Some('^') {
            self.next();
            let exponent = self.unary()?;
            return Ok(binary(BinOp::Pow, base, exponent));
        }
        Ok(base)
    }

    fn atom(&mut self) -> Result<Node> {
        let (token, span) = self.peek().clone();
        match token {
            Token::Number(v) => {
                self.next();
                Ok(Node {
                    kind: NodeKind::Number(v),
                    span,
                })
            }
            Token::Symbol('(') => {
                self.next();
                let inner = self.sum()?;
                self.close(span.start)?;
                Ok(inner)
            }
            Token::Name(name) => {
                self.next();
                if self.symbol() == Some('(') {
                    return self.call(&name, span);
                }
                if let Some(k) = self.vars.iter().position(|v| *v == name) {
                    return Ok(Node {
                        kind: NodeKind::Var(k),
                        span,
                    });
                }
                let constant = match name.as_str() {
                    "pi" => Some(std::f64::consts::PI),
                    "e" => Some(std::f64::consts::E),
                    _ => None,
                };
                if let Some(v) = constant {
                    return Ok(Node {
                        kind: NodeKind::Number(v),
                        span,
                    });
                }
                if Func::named(&name).is_some() {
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
                        "unknown variable '{name}' (this expression knows {}, pi and e)",
                        self.vars.join(", ")
                    ),
                ))
            }
            _ => Err(self.unexpected("a number, a variable, a function or '('")),
        }
    }

    fn close(&mut self, open: usize) -> Result<Span> {
        if self.symbol() == Some(')') {
            return Ok(self.next().1);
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

    fn call(&mut self, name: &str, name_span: Span) -> Result<Node> {
        let Some(func) = Func::named(name) else {
            return Err(error(
                self.source,
                name_span.start,
                format!("unknown function '{name}'"),
            ));
        };
        let open = self.next().1.start;
        let mut args = vec![self.sum()?];
        while self.symbol() == Some(',') {
            self.next();
            args.push(self.sum()?);
        }
        let end = self.close(open)?.end;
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
        Ok(Node {
            kind: NodeKind::Call(func, args),
            span: name_span.start..end,
        })
    }
}

fn binary(op: BinOp, left: Node, right: Node) -> Node {
    let span = left.span.start..right.span.end;
    Node {
        kind: NodeKind::Binary(op, Box::new(left), Box::new(right)),
        span,
    }
}

/// Parses `source`, whose variables are `vars` (in that order).
pub fn parse(source: &str, vars: &[&str]) -> Result<Node> {
    let tokens = tokenize(source)?;
    if tokens.len() == 1 {
        return Err(error(source, 0, "the expression is empty"));
    }
    let mut parser = Parser {
        source,
        vars,
        tokens,
        at: 0,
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
