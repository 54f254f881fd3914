//! Where in the file an error is: a TOML span turned into a field path
//! (`vehicles.positions[3]`) and a line and column, for serde's errors ([`field_error`])
//! and for the validation's ([`Validator::invalid`]).

use std::path::Path;

use serde::Deserialize;
use toml::de::DeValue;

use crate::error::{self, Error, Location, Result};

use super::schema::{table_of, ScenarioFile};

pub(super) fn toml_error(text: &str, path: &Path, e: &toml::de::Error) -> Error {
    Error::Parse {
        path: path.to_path_buf(),
        location: e.span().map(|s| Location::from_offset(text, s.start)),
        message: e.message().trim().to_string(),
    }
}

/// A deserialization error (unknown, missing or mistyped key) with the field it is about,
/// found from the error's span in the spanned tree: `grid.resolution: invalid type: ...`.
///
/// Inside internally tagged tables (`[density]`, `[cost]`) serde loses the spans and the
/// error points at the table; the field is then found by deserializing modified copies of
/// the tree ([`probe`]): the key whose removal changes the error is the one it is about. A
/// missing key is reported on the deepest table that accepts it.
pub(super) fn field_error(text: &str, path: &Path, tree: &DeValue, e: &toml::de::Error) -> Error {
    let message = e.message().trim();
    let named = |prefix: &str| {
        message
            .strip_prefix(prefix)
            .and_then(|rest| rest.split('`').next())
            .map(str::to_string)
    };
    let span = e.span().filter(|s| !(s.start == 0 && s.end == 0));
    let (mut steps, mut at) = match &span {
        Some(span) => {
            let mut best = None;
            path_at(tree, span, &mut Vec::new(), &mut best);
            (best.unwrap_or_default(), Some(span.start))
        }
        // An empty span at the start: the document itself (e.g. a missing top-level table).
        None => (Vec::new(), None),
    };
    let mut message = plain_types(message);
    if let Some(key) = named("missing field `") {
        if let Some(owner) = missing_key_owner(tree, &steps, &key) {
            steps = owner;
            at = node_at(tree, &steps).and_then(|(_, s)| s).map(|s| s.start);
        }
        steps.push(PathKey::Name(key));
        message = "missing key".into();
    } else if let Some(key) = named("unknown field `") {
        // Errors inside internally tagged tables (`[density]`, `[cost]`) point at the table;
        // point at the unknown key itself (other errors already point at the key).
        let on_key = matches!(steps.last(), Some(PathKey::Name(k)) if *k == key);
        if let Some((k, _)) = node_at(tree, &steps)
            .filter(|_| !on_key)
            .and_then(|(n, _)| table_of(n))
            .and_then(|t| t.get_key_value(key.as_str()))
        {
            at = Some(k.span().start);
            steps.push(PathKey::Name(key));
        }
    } else if node_at(tree, &steps).is_some_and(|(n, _)| table_of(n).is_some()) {
        // A value error reported on a whole table: find the key it is about.
        if let Some(base) = probe(tree) {
            let before = steps.len();
            narrow(tree, &mut steps, &base);
            if steps.len() > before {
                at = node_at(tree, &steps).and_then(|(_, s)| s).map(|s| s.start);
            }
        }
    }
    if TOML_ENUM_WORDS.iter().any(|w| message.contains(w)) {
        // A value that is not a string at an enum field: the field and the values it takes.
        if let Some((len, accepted)) = enum_of_wrong_type(tree, &steps) {
            steps.truncate(len);
            if let Some((node, span)) = node_at(tree, &steps) {
                at = span.as_ref().map(|s| s.start);
                message = format!(
                    "invalid type: {}, expected {accepted}",
                    found(text, node, span)
                );
            }
        }
    }
    let field = field_name(&steps);
    Error::Parse {
        path: path.to_path_buf(),
        location: at.map(|offset| Location::from_offset(text, offset)),
        message: if field.is_empty() {
            message
        } else {
            format!("{}: {message}", error::clip(&field))
        },
    }
}

/// toml's words for a value of the wrong type at an enum field: a number, boolean, date or
/// array (`wanted string or table`), a table (`wanted exactly 1 element`, or `expected
/// table, found` for the value of its one key), an internally tagged enum's tag (`expected
/// variant identifier`).
const TOML_ENUM_WORDS: [&str; 4] = [
    "wanted string or table",
    "wanted exactly 1 element",
    "expected table, found",
    "expected variant identifier",
];

/// The enum field on `steps` (the length of its path, the deepest first) whose value is
/// not a string, and serde's list of the values it accepts (``one of `lloyd`, `gradient`,
/// `relaxed-lloyd` ``), read from the error of the tree with that value replaced by a
/// string that names no variant. The schema's enums have unit variants only (and tags), so
/// any value but a string at one is an error.
fn enum_of_wrong_type(tree: &DeValue, steps: &[PathKey]) -> Option<(usize, String)> {
    (1..=steps.len()).rev().find_map(|len| {
        let (node, _) = node_at(tree, &steps[..len])?;
        if matches!(node, DeValue::String(_)) {
            return None;
        }
        accepted_values(tree, &steps[..len]).map(|accepted| (len, accepted))
    })
}

/// The values the enum field at `steps` accepts, as serde lists them, or `None` when the
/// field is no enum: the error of the tree with the field set to a string that names no
/// variant.
fn accepted_values(tree: &DeValue, steps: &[PathKey]) -> Option<String> {
    const NO_VARIANT: &str = "\u{0}";
    let unknown = format!("unknown variant `{NO_VARIANT}`, expected ");
    let mut copy = tree.clone();
    *node_at_mut(&mut copy, steps)? = DeValue::String(std::borrow::Cow::Borrowed(NO_VARIANT));
    Some(probe(&copy)?.strip_prefix(&unknown)?.to_string())
}

/// Refuses an enum field written as a table of its variant, `law = { lloyd = {} }` (or a
/// `[control.law.lloyd]` header), which toml reads as that unit variant: any value but a
/// string at an enum field is an error, as [`field_error`] reports the others.
pub(super) fn check_enum_tables(text: &str, path: &Path, tree: &DeValue) -> Result<()> {
    let mut tables = Vec::new();
    sub_tables(tree, &mut Vec::new(), &mut tables);
    let one_empty_entry = |steps: &[PathKey]| {
        node_at(tree, steps)
            .and_then(|(n, _)| table_of(n))
            .is_some_and(|t| {
                t.len() == 1
                    && t.iter()
                        .all(|(_, v)| table_of(v.get_ref()).is_some_and(|t| t.is_empty()))
            })
    };
    for steps in tables.iter().filter(|s| one_empty_entry(s)) {
        if let Some(accepted) = accepted_values(tree, steps) {
            let span = node_at(tree, steps).and_then(|(_, s)| s);
            return Err(Error::Parse {
                path: path.to_path_buf(),
                location: span.map(|s| Location::from_offset(text, s.start)),
                message: format!(
                    "{}: invalid type: table, expected {accepted}",
                    error::clip(&field_name(steps))
                ),
            });
        }
    }
    Ok(())
}

/// A value's type as serde's messages name it, with the value as written for scalars:
/// ``integer `3` ``, `array`.
fn found(text: &str, node: &DeValue, span: Option<std::ops::Range<usize>>) -> String {
    let kind = match node {
        DeValue::String(_) => "string",
        DeValue::Integer(_) => "integer",
        DeValue::Float(_) => "float",
        DeValue::Boolean(_) => "boolean",
        DeValue::Datetime(_) => "datetime",
        DeValue::Array(_) => return "array".into(),
        DeValue::Table(_) => return "table".into(),
    };
    match span.and_then(|s| text.get(s)) {
        Some(written) => format!("{kind} `{}`", error::clip(written.trim())),
        None => kind.into(),
    }
}

/// serde's names of the schema's Rust types replaced by what a file writes:
/// `expected struct DomainSpec` reads `expected a table`.
fn plain_types(message: &str) -> String {
    let mut out = message.to_string();
    for (rust, plain) in [
        ("internally tagged enum ", "a table"),
        ("struct ", "a table"),
        ("enum ", "a string"),
    ] {
        while let Some(start) = out.find(&format!("expected {rust}")) {
            let name_start = start + "expected ".len() + rust.len();
            let name_end = out[name_start..]
                .find(|c: char| !c.is_alphanumeric() && c != '_')
                .map_or(out.len(), |k| name_start + k);
            if name_end == name_start {
                break;
            }
            out.replace_range(start..name_end, &format!("expected {plain}"));
        }
    }
    out
}

/// One step of an owned field path.
#[derive(Debug, Clone, PartialEq)]
enum PathKey {
    Name(String),
    At(usize),
}

fn field_name(steps: &[PathKey]) -> String {
    let mut field = String::new();
    for step in steps {
        match step {
            PathKey::Name(k) => {
                if !field.is_empty() {
                    field.push('.');
                }
                field.push_str(k);
            }
            PathKey::At(i) => field.push_str(&format!("[{i}]")),
        }
    }
    field
}

/// The node at `steps` and its span (none for the document itself).
fn node_at<'t, 'a>(
    tree: &'t DeValue<'a>,
    steps: &[PathKey],
) -> Option<(&'t DeValue<'a>, Option<std::ops::Range<usize>>)> {
    let mut node = tree;
    let mut span = None;
    for step in steps {
        let child = match step {
            PathKey::Name(k) => node.get(k.as_str()),
            PathKey::At(i) => node.get(*i),
        }?;
        span = Some(child.span());
        node = child.get_ref();
    }
    Some((node, span))
}

fn node_at_mut<'t, 'a>(
    tree: &'t mut DeValue<'a>,
    steps: &[PathKey],
) -> Option<&'t mut DeValue<'a>> {
    let mut node = tree;
    for step in steps {
        node = match (node, step) {
            (DeValue::Table(t), PathKey::Name(k)) => t.get_mut(k.as_str())?.get_mut(),
            (DeValue::Array(a), PathKey::At(i)) => a.get_mut(*i)?.get_mut(),
            _ => return None,
        };
    }
    Some(node)
}

/// The message of the error deserializing a scenario from `tree`, if any.
fn probe(tree: &DeValue) -> Option<String> {
    let value = toml::Spanned::new(0..0, tree.clone());
    ScenarioFile::deserialize(toml::de::ValueDeserializer::from(value))
        .err()
        .map(|e| e.message().trim().to_string())
}

/// Extends `steps` (a table) by the key, and on through nested tables and arrays of
/// tables, that the error `base` is about: in a table the key whose removal changes the
/// error; in an array of tables or arrays the element that alone gives the same error.
fn narrow(tree: &DeValue, steps: &mut Vec<PathKey>, base: &str) {
    loop {
        let Some((node, _)) = node_at(tree, steps) else {
            return;
        };
        let found = match node {
            DeValue::Table(t) => t
                .iter()
                .map(|(k, _)| k.get_ref().to_string())
                // The tag is read first: removing it always changes the error.
                .filter(|k| k != "kind")
                .find(|k| {
                    let mut copy = tree.clone();
                    if let Some(DeValue::Table(t)) = node_at_mut(&mut copy, steps) {
                        t.remove(k.as_str());
                    }
                    probe(&copy).as_deref() != Some(base)
                })
                .map(PathKey::Name),
            DeValue::Array(items) if items.len() > 1 => (0..items.len())
                .filter(|&k| matches!(items[k].get_ref(), DeValue::Table(_) | DeValue::Array(_)))
                .find(|&k| {
                    let mut copy = tree.clone();
                    if let Some(DeValue::Array(a)) = node_at_mut(&mut copy, steps) {
                        let mut alone = toml::de::DeArray::new();
                        alone.push(a[k].clone());
                        *a = alone;
                    }
                    probe(&copy).as_deref() == Some(base)
                })
                .map(PathKey::At),
            DeValue::Array(items)
                if items.len() == 1 && matches!(items[0].get_ref(), DeValue::Table(_)) =>
            {
                Some(PathKey::At(0))
            }
            _ => None,
        };
        let Some(next) = found else {
            return;
        };
        steps.push(next);
        // Stop at a value that is not a container of tables or arrays: its own error
        // (`[0.5]` has the wrong length) is about all of it.
        let descend = node_at(tree, steps).is_some_and(|(n, _)| match n {
            DeValue::Table(_) => true,
            DeValue::Array(a) => a
                .iter()
                .any(|v| matches!(v.get_ref(), DeValue::Table(_) | DeValue::Array(_))),
            _ => false,
        });
        if !descend {
            return;
        }
    }
}

/// Of the tables along `steps` (the document first), the deepest that accepts `key`: the
/// length of its path. A table accepts the key when giving it one makes the error
/// neither "missing" nor "unknown" for that key.
fn missing_key_owner(tree: &DeValue, steps: &[PathKey], key: &str) -> Option<Vec<PathKey>> {
    let missing = format!("missing field `{key}`");
    let unknown = format!("unknown field `{key}`");
    let accepts = |path: &[PathKey]| {
        let mut copy = tree.clone();
        let Some(DeValue::Table(t)) = node_at_mut(&mut copy, path) else {
            return false;
        };
        if t.contains_key(key) {
            return false;
        }
        t.insert(
            toml::Spanned::new(0..0, std::borrow::Cow::Owned(key.to_string())),
            toml::Spanned::new(0..0, DeValue::Boolean(false)),
        );
        probe(&copy).is_none_or(|m| !m.starts_with(&missing) && !m.starts_with(&unknown))
    };
    // Tables below the error's table first (an internally tagged table's error points at
    // the table, not at the element of its array that lacks the key), deepest first,
    // then the tables along the path.
    let mut below = Vec::new();
    if let Some((node, _)) = node_at(tree, steps) {
        sub_tables(node, &mut steps.to_vec(), &mut below);
    }
    below.sort_by_key(|path| std::cmp::Reverse(path.len()));
    below.into_iter().find(|path| accepts(path)).or_else(|| {
        (0..=steps.len())
            .rev()
            .find(|&len| accepts(&steps[..len]))
            .map(|len| steps[..len].to_vec())
    })
}

/// The paths of the tables strictly inside `node` (at `path`), in document order, through
/// nested tables and arrays.
fn sub_tables(node: &DeValue, path: &mut Vec<PathKey>, out: &mut Vec<Vec<PathKey>>) {
    let mut visit = |step: PathKey, child: &DeValue, out: &mut Vec<Vec<PathKey>>| {
        path.push(step);
        if matches!(child, DeValue::Table(_)) {
            out.push(path.clone());
        }
        sub_tables(child, path, out);
        path.pop();
    };
    match node {
        DeValue::Table(t) => {
            for (k, v) in t.iter() {
                visit(PathKey::Name(k.get_ref().to_string()), v.get_ref(), out);
            }
        }
        DeValue::Array(a) => {
            for (i, v) in a.iter().enumerate() {
                visit(PathKey::At(i), v.get_ref(), out);
            }
        }
        _ => {}
    }
}

/// The path of the deepest key or array element whose key or value span holds `span`.
/// Descends everywhere, since a `[table]`'s span is only its header.
fn path_at(
    value: &DeValue,
    span: &std::ops::Range<usize>,
    steps: &mut Vec<PathKey>,
    best: &mut Option<Vec<PathKey>>,
) {
    let holds = |s: std::ops::Range<usize>| s.start <= span.start && span.end <= s.end;
    let mut visit =
        |step: PathKey, key_span: Option<std::ops::Range<usize>>, item: &toml::Spanned<DeValue>| {
            steps.push(step);
            if (key_span.is_some_and(holds) || holds(item.span()))
                && best.as_ref().is_none_or(|b| b.len() < steps.len())
            {
                *best = Some(steps.clone());
            }
            path_at(item.get_ref(), span, steps, best);
            steps.pop();
        };
    match value {
        DeValue::Table(table) => {
            for (key, item) in table.iter() {
                visit(
                    PathKey::Name(key.get_ref().to_string()),
                    Some(key.span()),
                    item,
                );
            }
        }
        DeValue::Array(items) => {
            for (k, item) in items.iter().enumerate() {
                visit(PathKey::At(k), None, item);
            }
        }
        _ => {}
    }
}

/// A visitor of one child of a table or array: its field path, its key's span (tables
/// only), and the child.
type ChildVisitor<'v, 'a> = dyn FnMut(&mut String, Option<std::ops::Range<usize>>, &'a toml::Spanned<DeValue<'a>>) -> Result<()>
    + 'v;

/// Calls `visit` on each child of a table or array, with `field` extended by the child's
/// key (`grid.resolution`) or index (`boundary[3]`) for the call, and the key's span.
fn for_each_child<'a>(
    value: &'a DeValue<'a>,
    field: &mut String,
    visit: &mut ChildVisitor<'_, 'a>,
) -> Result<()> {
    let mut step = |field: &mut String, name: &str, key_span, item| {
        let len = field.len();
        field.push_str(name);
        let result = visit(field, key_span, item);
        field.truncate(len);
        result
    };
    match value {
        DeValue::Table(table) => {
            for (key, item) in table.iter() {
                let dot = if field.is_empty() { "" } else { "." };
                step(
                    field,
                    &format!("{dot}{}", key.get_ref()),
                    Some(key.span()),
                    item,
                )?;
            }
        }
        DeValue::Array(items) => {
            for (k, item) in items.iter().enumerate() {
                step(field, &format!("[{k}]"), None, item)?;
            }
        }
        _ => {}
    }
    Ok(())
}

pub(super) fn check_finite(
    text: &str,
    path: &Path,
    value: &DeValue,
    field: &mut String,
    at: usize,
) -> Result<()> {
    match value {
        DeValue::Float(f) => {
            let parsed: f64 = f.as_str().replace('_', "").parse().unwrap_or(f64::NAN);
            if !parsed.is_finite() {
                return Err(Error::Invalid {
                    path: path.to_path_buf(),
                    field: field.clone(),
                    location: Some(Location::from_offset(text, at)),
                    message: format!("'{}' is not a finite number", f.as_str()),
                });
            }
        }
        _ => for_each_child(value, field, &mut |field, _, item| {
            check_finite(text, path, item.get_ref(), field, item.span().start)
        })?,
    }
    Ok(())
}

/// One step of a field path: a table key or an array index.
#[derive(Clone, Copy)]
pub(super) enum FieldStep<'a> {
    Key(&'a str),
    Index(usize),
}

/// The scenario text being validated, its path and its spanned tree: what an error needs
/// to name its field and position.
pub(super) struct Validator<'a> {
    pub(super) text: &'a str,
    pub(super) path: &'a Path,
    pub(super) tree: &'a DeValue<'a>,
}

impl Validator<'_> {
    /// An `Invalid` error for the field at `steps`, located at the deepest part of it that
    /// the file spells out.
    pub(super) fn invalid(&self, steps: &[FieldStep], message: impl Into<String>) -> Error {
        let (field, span) = self.lookup(steps);
        Error::Invalid {
            path: self.path.to_path_buf(),
            field,
            location: span.map(|s| Location::from_offset(self.text, s.start)),
            message: message.into(),
        }
    }

    /// An `Invalid` error for an expression error `e` in the string at `steps`, located at
    /// the offending character when the string is written without escapes.
    pub(super) fn invalid_expression(&self, steps: &[FieldStep], e: Error) -> Error {
        let (field, span) = self.lookup(steps);
        let Error::Expression { offset, .. } = e else {
            return self.invalid(steps, e.to_string());
        };
        let location = span.map(|s| {
            let raw = &self.text[s.clone()];
            let plain = raw.len() >= 2
                && (raw.starts_with('"') || raw.starts_with('\''))
                && !raw.starts_with("\"\"\"")
                && !raw.starts_with("\'\'\'")
                && !raw.contains('\\');
            Location::from_offset(
                self.text,
                if plain { s.start + 1 + offset } else { s.start },
            )
        });
        Error::Invalid {
            path: self.path.to_path_buf(),
            field,
            location,
            message: e.to_string(),
        }
    }

    /// The field path of `steps` and the span of the deepest part of it the file spells out.
    pub(super) fn lookup(&self, steps: &[FieldStep]) -> (String, Option<std::ops::Range<usize>>) {
        let mut field = String::new();
        let mut node = Some(self.tree);
        let mut location = None;
        for step in steps {
            let next = match *step {
                FieldStep::Key(k) => {
                    if !field.is_empty() {
                        field.push('.');
                    }
                    field.push_str(k);
                    node.and_then(|n| n.get(k))
                }
                FieldStep::Index(i) => {
                    field.push_str(&format!("[{i}]"));
                    node.and_then(|n| n.get(i))
                }
            };
            if let Some(n) = next {
                location = Some(n.span());
            }
            node = next.map(|n| n.get_ref());
        }
        (field, location)
    }
}
