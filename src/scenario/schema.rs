//! The scenario file's schema: its tables, their defaults, and the file written back as
//! TOML ([`to_toml`]). The `[control]` and `[output]` tables are their owners' types
//! (`control::ControlSpec`, `render::options::OutputSpec`).

use serde::{Deserialize, Serialize};
use toml::de::{DeTable, DeValue};

use crate::control::ControlSpec;
use crate::cost::Cost;
use crate::density::Density;
use crate::formation::Formation;
use crate::metric::Norm;
use crate::problem::Quadrature;
use crate::render::options::OutputSpec;

/// A scenario file as written, with defaults filled in.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// Name of the run (default: the file's stem); also the default output folder name.
    #[serde(default)]
    pub name: String,
    pub domain: DomainSpec,
    #[serde(default)]
    pub grid: GridSpec,
    #[serde(default)]
    pub density: Density,
    #[serde(default)]
    pub cost: Cost,
    #[serde(default)]
    pub metric: MetricSpec,
    pub vehicles: VehicleSpec,
    #[serde(default)]
    pub control: ControlSpec,
    /// Formation constraints (a penalty λF added to the descent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub formation: Option<Formation>,
    #[serde(default)]
    pub output: OutputSpec,
}

/// `[metric]`: the norm of the distance, for the assignment, the cost and the gradient.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MetricSpec {
    #[serde(default)]
    pub norm: Norm,
}

/// `[domain]`: the environment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DomainSpec {
    /// Outer boundary: a simple polygon, either orientation, non-convex allowed.
    pub boundary: Vec<[f64; 2]>,
    /// Holes: simple polygons inside the boundary.
    #[serde(default)]
    pub obstacles: Vec<Vec<[f64; 2]>>,
}

/// `[grid]`: the discretization.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridSpec {
    /// Cells along the longer side of the domain's bounding box (1 to 16384).
    #[serde(default = "default_resolution")]
    pub resolution: u32,
    /// Largest grid memory allowed, MiB (10 bytes per cell: the owner grid and, on the CPU
    /// fast path, φ per cell and its block moments).
    #[serde(default = "default_max_memory_mb")]
    pub max_memory_mb: u64,
    /// How a cell's integrals are taken: `"centre"` (the cell counts wholly for the owner
    /// of its centre, in or out by its centre) or `"exact"` (exact cell geometry, L2 only).
    #[serde(default)]
    pub quadrature: Quadrature,
}

fn default_resolution() -> u32 {
    512
}
fn default_max_memory_mb() -> u64 {
    4096
}

impl Default for GridSpec {
    fn default() -> Self {
        GridSpec {
            resolution: default_resolution(),
            max_memory_mb: default_max_memory_mb(),
            quadrature: Quadrature::default(),
        }
    }
}

/// How `count` vehicles are placed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Init {
    /// Uniformly at random over the domain.
    Random,
    /// Uniformly at random in the disc `center`, `radius` (clipped to the domain).
    Cluster,
}

/// `[vehicles]`: either explicit `positions`, or `count` with an `init` rule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleSpec {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub positions: Option<Vec<[f64; 2]>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub count: Option<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init: Option<Init>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub center: Option<[f64; 2]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
    /// Seed of the placement's random stream.
    #[serde(default = "default_seed")]
    pub seed: u64,
}

fn default_seed() -> u64 {
    1
}

/// Scenario as TOML, defaults filled in (for `covgrid check` and a run's `scenario.toml`),
/// laid out as a person writes it: top-level keys, then one `[table]` per section in the
/// schema's order; a point `[x, y]` per line in lists of points, and inline tables for
/// density components and formation pairs.
///
/// The values are written by `toml` (`toml::to_string`, which keeps the schema's order);
/// its output is parsed back and re-laid out here, keys in their written order.
pub fn to_toml(file: &ScenarioFile) -> String {
    let text = match toml::to_string(file) {
        Ok(text) => text,
        Err(e) => return format!("# cannot print: {e}\n"),
    };
    let table = match DeTable::parse(&text) {
        Ok(table) => table.into_inner(),
        Err(e) => return format!("# cannot print: {e}\n"),
    };
    let mut out = String::new();
    let entries = in_written_order(&table);
    for (key, value) in entries
        .iter()
        .filter(|(_, v)| table_of(v.get_ref()).is_none())
    {
        write_entry(&mut out, &text, key, value, 0);
    }
    for (key, value) in &entries {
        if let Some(section) = table_of(value.get_ref()) {
            if !out.is_empty() {
                out.push('\n');
            }
            out.push_str(&format!("[{key}]\n"));
            for (key, value) in in_written_order(section) {
                write_entry(&mut out, &text, key, value, 0);
            }
        }
    }
    out
}

type Entry<'t, 'a> = (&'t str, &'t toml::Spanned<DeValue<'a>>);

/// A table's entries in the order `text` wrote them.
fn in_written_order<'t, 'a>(table: &'t DeTable<'a>) -> Vec<Entry<'t, 'a>> {
    let mut entries: Vec<_> = table.iter().collect();
    entries.sort_by_key(|(k, _)| k.span().start);
    entries
        .into_iter()
        .map(|(k, v)| (k.get_ref().as_ref(), v))
        .collect()
}

/// `key = value` and a newline, at `indent` levels of four spaces.
fn write_entry(
    out: &mut String,
    text: &str,
    key: &str,
    value: &toml::Spanned<DeValue>,
    indent: usize,
) {
    out.push_str(&"    ".repeat(indent));
    out.push_str(&toml_key(key));
    out.push_str(" = ");
    write_value(out, text, value, indent);
    out.push('\n');
}

/// A list of lists or of tables one element per line; anything else inline.
fn write_value(out: &mut String, text: &str, value: &toml::Spanned<DeValue>, indent: usize) {
    match value.get_ref() {
        DeValue::Array(items)
            if !items.is_empty()
                && items
                    .iter()
                    .all(|v| matches!(v.get_ref(), DeValue::Array(_) | DeValue::Table(_))) =>
        {
            out.push_str("[\n");
            for item in items.iter() {
                out.push_str(&"    ".repeat(indent + 1));
                write_value(out, text, item, indent + 1);
                out.push_str(",\n");
            }
            out.push_str(&"    ".repeat(indent));
            out.push(']');
        }
        _ => out.push_str(&inline(text, value)),
    }
}

/// A value on one line: scalars as `toml` wrote them, `[a, b]`, `{ k = v, ... }`.
fn inline(text: &str, value: &toml::Spanned<DeValue>) -> String {
    match value.get_ref() {
        DeValue::Array(items) => {
            let parts: Vec<String> = items.iter().map(|v| inline(text, v)).collect();
            format!("[{}]", parts.join(", "))
        }
        DeValue::Table(t) => {
            let parts: Vec<String> = in_written_order(t)
                .into_iter()
                .map(|(k, v)| format!("{} = {}", toml_key(k), inline(text, v)))
                .collect();
            if parts.is_empty() {
                "{}".into()
            } else {
                format!("{{ {} }}", parts.join(", "))
            }
        }
        _ => text[value.span()].to_string(),
    }
}

/// A key, quoted where it is not a bare key.
fn toml_key(key: &str) -> String {
    if !key.is_empty()
        && key
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    {
        key.to_string()
    } else {
        format!("{:?}", key)
    }
}

/// The table `value` is, if it is one.
pub(super) fn table_of<'a>(value: &'a DeValue<'a>) -> Option<&'a DeTable<'a>> {
    match value {
        DeValue::Table(t) => Some(t),
        _ => None,
    }
}
