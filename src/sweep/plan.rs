//! Sweep files: reading, expanding the axes into runs, and resolving every run's scenario.

use std::path::{Path, PathBuf};

use toml::de::{DeTable, DeValue};

use crate::error::{Error, Location, Result};
use crate::scenario::{self, path, Scenario};

/// How the axes combine into runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Combine {
    /// Every combination; the first axis varies slowest.
    Product,
    /// The k-th values of all axes together (all axes the same length).
    Zip,
}

/// One axis: a scenario key by its dotted path and the values it takes.
#[derive(Debug, Clone)]
pub struct Axis {
    pub key: String,
    pub values: Vec<toml::Value>,
}

impl Axis {
    /// Whether every value is a number (the axis can be an x axis of `sweep.png`).
    pub fn numeric(&self) -> bool {
        self.values.iter().all(|v| number(v).is_some())
    }
}

/// A value as a number, when it is one.
pub fn number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Integer(i) => Some(*i as f64),
        toml::Value::Float(f) => Some(*f),
        _ => None,
    }
}

/// A value as it appears in `results.csv` and in messages: strings without quotes, other
/// values as TOML writes them inline.
pub fn cell_text(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// One run of a sweep.
#[derive(Debug, Clone)]
pub struct Run {
    /// Position in run order, from 0.
    pub index: usize,
    /// `<index>-<hash>`: the name of its folder under `OUT/runs/`.
    pub id: String,
    /// [`scenario_hash`] of its resolved scenario.
    pub hash: String,
    /// Its value on each axis (as [`cell_text`]), in axis order.
    pub values: Vec<String>,
    pub scenario: Scenario,
}

/// A read sweep file with every run resolved and validated.
#[derive(Debug, Clone)]
pub struct Sweep {
    /// The sweep file.
    pub path: PathBuf,
    pub combine: Combine,
    pub axes: Vec<Axis>,
    pub runs: Vec<Run>,
}

/// A short, stable hash of a resolved scenario (64-bit FNV-1a of its printed TOML, the
/// text `covgrid check` prints and a run writes to `scenario.toml`), as 12 hex digits.
pub fn scenario_hash(printed: &str) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in printed.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{:012x}", h >> 16)
}

/// The id of run `index` out of `total` with hash `hash`: the index padded to the width of
/// the largest one (at least 3 digits).
pub fn run_id(index: usize, total: usize, hash: &str) -> String {
    let width = total.saturating_sub(1).to_string().len().max(3);
    format!("{index:0width$}-{hash}")
}

fn parse_error(path: &Path, text: &str, offset: Option<usize>, message: String) -> Error {
    Error::Parse {
        path: path.to_path_buf(),
        location: offset.map(|o| Location::from_offset(text, o)),
        message,
    }
}

/// Reads a text file, refusing anything but a regular file (a FIFO could block forever).
fn read_text(path: &Path) -> Result<String> {
    let read_error = |source| Error::Read {
        path: path.to_path_buf(),
        source,
    };
    let meta = std::fs::metadata(path).map_err(read_error)?;
    if !meta.is_file() {
        return Err(read_error(std::io::Error::other("not a regular file")));
    }
    let bytes = std::fs::read(path).map_err(read_error)?;
    String::from_utf8(bytes).map_err(|e| {
        let valid = e.utf8_error().valid_up_to();
        let text = String::from_utf8_lossy(&e.as_bytes()[..valid]).into_owned();
        parse_error(path, &text, Some(valid), "invalid UTF-8".into())
    })
}

/// Reads and resolves the sweep file at `path`: every run's scenario is built and validated
/// before this returns, so that a bad key path or value is found before any run starts.
pub fn load(path: &Path) -> Result<Sweep> {
    let text = read_text(path)?;
    parse(&text, path)
}

/// [`load`] on `text`, naming `path` in errors (and resolving `base` relative to it).
pub fn parse(text: &str, path: &Path) -> Result<Sweep> {
    let spanned = DeTable::parse(text).map_err(|e| {
        parse_error(
            path,
            text,
            e.span().map(|s| s.start),
            e.message().trim().into(),
        )
    })?;
    let tree = spanned.into_inner();
    let table: toml::Table = toml::from_str(text)
        .map_err(|e| parse_error(path, text, e.span().map(|s| s.start), e.message().into()))?;
    let key_at = |key: &str| {
        tree.get_key_value(key)
            .map(|(k, _)| k.span().start)
            .or(Some(0))
    };
    let value_at = |key: &str| tree.get(key).map(|v| v.span().start);
    for key in table.keys() {
        if !["base", "combine", "axes"].contains(&key.as_str()) {
            return Err(parse_error(
                path,
                text,
                key_at(key),
                format!("unknown key `{key}`, expected one of `base`, `combine`, `axes`"),
            ));
        }
    }
    let invalid = |field: &str, offset: Option<usize>, message: String| Error::Invalid {
        path: path.to_path_buf(),
        field: field.into(),
        location: offset.map(|o| Location::from_offset(text, o)),
        message,
    };
    let combine = match table.get("combine") {
        None => Combine::Product,
        Some(toml::Value::String(s)) if s == "product" => Combine::Product,
        Some(toml::Value::String(s)) if s == "zip" => Combine::Zip,
        Some(other) => {
            return Err(invalid(
                "combine",
                value_at("combine"),
                format!(
                    "expected \"product\" or \"zip\", found {}",
                    crate::error::clip(&other.to_string())
                ),
            ))
        }
    };
    // The base scenario's table, and the path runs are parsed under (relative paths in it,
    // such as an image density's, are relative to that file).
    let (base, base_path) = match table.get("base") {
        Some(toml::Value::String(name)) => {
            let base_path = path.parent().unwrap_or(Path::new("")).join(name);
            match std::fs::metadata(&base_path) {
                Ok(m) if m.is_file() => {}
                Ok(_) => {
                    return Err(invalid(
                        "base",
                        value_at("base"),
                        format!("{} is not a regular file", base_path.display()),
                    ))
                }
                Err(e) => {
                    return Err(invalid(
                        "base",
                        value_at("base"),
                        format!("cannot read {}: {e}", base_path.display()),
                    ))
                }
            }
            // The base's own errors, as the scenario loader reports them.
            scenario::load(&base_path)?;
            let base_text = read_text(&base_path)?;
            let base: toml::Table = toml::from_str(&base_text)
                .map_err(|e| parse_error(&base_path, &base_text, None, e.message().into()))?;
            (base, base_path)
        }
        Some(toml::Value::Table(t)) => (t.clone(), path.to_path_buf()),
        Some(_) => {
            return Err(invalid(
                "base",
                value_at("base"),
                "expected a scenario file name or a [base] table".into(),
            ))
        }
        None => return Err(invalid("base", None, "missing key".into())),
    };
    let axes_tree = match tree.get("axes").map(|v| v.get_ref()) {
        None => None,
        Some(DeValue::Table(t)) => Some(t),
        Some(_) => {
            return Err(invalid(
                "axes",
                value_at("axes"),
                "expected a table of arrays".into(),
            ))
        }
    };
    let mut axes = Vec::new();
    // Each axis's value spans, for messages.
    let mut spans: Vec<(usize, Vec<usize>)> = Vec::new();
    if let (Some(toml::Value::Table(t)), Some(at)) = (table.get("axes"), axes_tree) {
        for (key, value) in t {
            let (k, v) = at.get_key_value(key.as_str()).expect("same document");
            let field = axis_field(key);
            let values = match value {
                toml::Value::Array(values) if !values.is_empty() => values.clone(),
                _ => {
                    return Err(invalid(
                        &field,
                        Some(v.span().start),
                        "expected a non-empty array of values".into(),
                    ))
                }
            };
            if path::steps(key).is_none() {
                return Err(invalid(
                    &field,
                    Some(k.span().start),
                    "expected a dotted scenario key such as \"vehicles.count\" or \"density.components[0].sigma\"".into(),
                ));
            }
            let offsets = match v.get_ref() {
                DeValue::Array(a) => a.iter().map(|e| e.span().start).collect(),
                _ => Vec::new(),
            };
            spans.push((k.span().start, offsets));
            axes.push(Axis {
                key: key.clone(),
                values,
            });
        }
    }
    // toml::Table keeps keys sorted; axes go in the order the file writes them.
    let mut order: Vec<usize> = (0..axes.len()).collect();
    order.sort_by_key(|&i| spans[i].0);
    let axes: Vec<Axis> = order.iter().map(|&i| axes[i].clone()).collect();
    let key_spans: Vec<usize> = order.iter().map(|&i| spans[i].0).collect();
    let spans: Vec<Vec<usize>> = order.iter().map(|&i| spans[i].1.clone()).collect();

    if let Combine::Product = combine {
        let total = axes
            .iter()
            .try_fold(1usize, |n, a| n.checked_mul(a.values.len()))
            .filter(|&n| n <= MAX_RUNS);
        if total.is_none() {
            let count = axes.iter().map(|a| a.values.len() as f64).product::<f64>();
            return Err(invalid(
                "axes",
                None,
                format!(
                    "the product of the axes has {count:.0} runs, more than {MAX_RUNS}: split the sweep into several files"
                ),
            ));
        }
    }
    let combos: Vec<Vec<usize>> = match combine {
        Combine::Product => {
            let mut combos = vec![Vec::new()];
            for axis in &axes {
                combos = combos
                    .into_iter()
                    .flat_map(|c| {
                        (0..axis.values.len()).map(move |k| {
                            let mut c = c.clone();
                            c.push(k);
                            c
                        })
                    })
                    .collect();
            }
            combos
        }
        Combine::Zip => {
            let len = axes.first().map_or(1, |a| a.values.len());
            if let Some((i, a)) = axes.iter().enumerate().find(|(_, a)| a.values.len() != len) {
                return Err(invalid(
                    &axis_field(&a.key),
                    spans[i].first().copied(),
                    format!(
                        "combine = \"zip\" needs axes of one length: this one has {}, `{}` has {len}",
                        a.values.len(),
                        axes[0].key
                    ),
                ));
            }
            (0..len).map(|k| vec![k; axes.len()]).collect()
        }
    };
    let total = combos.len();
    if total > MAX_RUNS {
        return Err(invalid(
            "axes",
            None,
            format!(
                "the sweep has {total} runs, more than {MAX_RUNS}: split it into several files"
            ),
        ));
    }
    let mut runs = Vec::with_capacity(total);
    for (index, combo) in combos.iter().enumerate() {
        let describe = || {
            axes.iter()
                .zip(combo)
                .map(|(a, &k)| format!("{} = {}", a.key, cell_text(&a.values[k])))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let mut table = base.clone();
        for (a, &k) in axes.iter().zip(combo) {
            let steps = path::steps(&a.key).expect("axis keys are checked when read");
            if let Err(message) =
                path::set(&mut table, &steps, a.values[k].clone(), "the base scenario")
            {
                // About the key's path in the base, not the value: located at the key.
                let i = axes.iter().position(|b| b.key == a.key).unwrap_or(0);
                return Err(invalid(
                    &axis_field(&a.key),
                    Some(key_spans[i]),
                    format!("run {index} ({}): {message}", describe()),
                ));
            }
        }
        let printed = toml::to_string(&table).expect("a TOML table prints");
        let s = scenario::parse(&printed, &base_path).map_err(|e| {
            let (field, message) = match &e {
                Error::Invalid { field, message, .. } => (Some(field.clone()), message.clone()),
                Error::Parse { message, .. } => (None, message.clone()),
                other => (None, other.to_string()),
            };
            // The axis the error is about: the one whose key the field starts with, else
            // the first axis (a combination of values can be what is wrong).
            let i = field
                .as_deref()
                .and_then(|f| {
                    axes.iter().position(|a| {
                        f == a.key
                            || f.starts_with(&format!("{}.", a.key))
                            || f.starts_with(&format!("{}[", a.key))
                    })
                })
                .or_else(|| {
                    axes.iter()
                        .position(|a| message.starts_with(&format!("{}:", a.key)))
                })
                .unwrap_or(0);
            let what = match &field {
                Some(f) => format!("{f}: {message}"),
                None => message,
            };
            match axes.get(i) {
                Some(a) => invalid(
                    &axis_field(&a.key),
                    spans[i].get(combo[i]).copied(),
                    format!(
                        "value {}, run {index} ({}): {what}",
                        cell_text(&a.values[combo[i]]),
                        describe()
                    ),
                ),
                None => invalid("base", value_at("base"), what),
            }
        })?;
        let hash = scenario_hash(&scenario::to_toml(&s.file));
        runs.push(Run {
            index,
            id: run_id(index, total, &hash),
            hash,
            values: axes
                .iter()
                .zip(combo)
                .map(|(a, &k)| cell_text(&a.values[k]))
                .collect(),
            scenario: s,
        });
    }
    Ok(Sweep {
        path: path.to_path_buf(),
        combine,
        axes,
        runs,
    })
}

/// The most runs a sweep may have: each is resolved and validated before any starts, and
/// each gets a folder.
pub const MAX_RUNS: usize = 100_000;

/// The field path of axis `key` in messages: `axes."vehicles.count"`.
fn axis_field(key: &str) -> String {
    format!("axes.\"{key}\"")
}
