//! Scenario files: the TOML schema, its defaults, and validation.
//!
//! # How it works
//! [`load`] reads the file, rejects non-finite numbers anywhere (walking the spanned TOML
//! tree, so the error has a line and column), deserializes into [`ScenarioFile`] (unknown
//! keys are errors), then validates every field that can be wrong after parsing:
//! polygons, grid size and memory, density and cost parameters, control settings, and
//! each vehicle's start. Validation errors name the field (`vehicles.positions[3]`) and,
//! where the TOML tree has the field, its line and column (for an expression, the column of
//! the offending character in the file). Expressions are compiled, a density image is read
//! (relative to the scenario file), and an expression density is checked on every counted
//! cell at t = 0. The result is a [`Scenario`]:
//! the file with defaults filled in, the [`Problem`] both backends compute, and the
//! initial positions on the lattice.

use std::path::{Path, PathBuf};

use glam::DVec2;
use serde::{Deserialize, Serialize};
use toml::de::{DeTable, DeValue};

use crate::cost::{Cost, PackedCost};
use crate::density::{Density, DensityImage, PackedDensity};
use crate::error::{self, number, Error, Location, Result};
use crate::formation::Formation;
use crate::geometry;
use crate::grid::{Grid, MAX_RESOLUTION};
use crate::metric::Norm;
use crate::problem::Problem;
use crate::rng::SplitMix64;

/// The built-in default scenario (seed Fig. 2), also `examples/paper-fig2.toml`.
pub const DEFAULT_SCENARIO: &str = include_str!("../examples/paper-fig2.toml");
/// The name the default scenario is loaded under in messages.
pub const DEFAULT_SCENARIO_PATH: &str = "<built-in paper-fig2>";

/// Bytes of grid state per cell, the larger of the backends, rounded up: the owner grid
/// (`u32`) and, on the CPU fast path, φ per cell (`f32`) and its moments per 16 cells
/// (1.5 bytes a cell); the GPU keeps only the owner grid.
pub const BYTES_PER_CELL: u64 = 10;

/// Largest world coordinate, centre, distance or displacement accepted: the backends
/// square world lengths in `f32` (up to about 3.4e38), so lengths stay below 1e18.
pub const WORLD_LIMIT: f64 = 1e18;
/// Largest `dt` and `dt × iterations`: t = iteration · dt is an `f32` in the shaders.
pub const TIME_LIMIT: f64 = 1e30;
/// Smallest `dt`: the formation step weighs vehicles by 1/(2 dt).
pub const DT_MIN: f64 = 1e-30;
/// Largest exponential `rate`: it is an `f32` in the shaders.
pub const RATE_LIMIT: f64 = 1e38;
/// Smallest Gaussian `sigma`: 1/(2 sigma²) is an `f32` in the shaders.
pub const SIGMA_MIN: f64 = 1e-19;
/// Range of cell size / `scale` of the exponential cost: an `f32` factor of the kernels.
pub const SCALE_RATIO: (f64, f64) = (1e-30, 1e30);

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

/// The control law.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Law {
    /// `p ← p + gain · (C − p)`.
    Lloyd,
    /// `p ← p − dt · ∇H` (explicit Euler of the gradient flow).
    Gradient,
    /// Lloyd with adaptive over-relaxation: `p ← p + ω · gain · (C − p)`, ω in [1, 1.6]
    /// (see `simulation::Relaxation`); fewer iterations to the same fixed points.
    #[serde(rename = "relaxed-lloyd")]
    RelaxedLloyd,
}

/// `[control]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlSpec {
    #[serde(default = "default_law")]
    pub law: Law,
    /// Lloyd gain, in (0, 2); 1 jumps to the centroid.
    #[serde(default = "default_gain")]
    pub gain: f64,
    /// Gradient step, > 0.
    #[serde(default = "default_dt")]
    pub dt: f64,
    /// Most iterations to run.
    #[serde(default = "default_iterations")]
    pub iterations: u32,
    /// Stop when the largest step is below this (world units); 0 never stops early.
    #[serde(default = "default_tolerance")]
    pub tolerance: f64,
    /// Longest step a vehicle may take per iteration (world units); none by default.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_speed: Option<f64>,
}

fn default_law() -> Law {
    Law::Lloyd
}
fn default_gain() -> f64 {
    1.0
}
fn default_dt() -> f64 {
    0.1
}
fn default_iterations() -> u32 {
    200
}
fn default_tolerance() -> f64 {
    1e-6
}

impl Default for ControlSpec {
    fn default() -> Self {
        ControlSpec {
            law: default_law(),
            gain: default_gain(),
            dt: default_dt(),
            iterations: default_iterations(),
            tolerance: default_tolerance(),
            max_speed: None,
        }
    }
}

/// `[output]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSpec {
    /// Write a PNG frame every this many iterations; 0 writes none.
    #[serde(default)]
    pub frames_every: u32,
    /// Pixels along the longer side of frames and figures (16 to 8192); the shorter side
    /// follows the domain's aspect.
    #[serde(default = "default_frame_size")]
    pub frame_size: u32,
    /// How the density maps to the heat map's colours.
    #[serde(default)]
    pub colormap_scale: ColormapScale,
    /// An animation of the frames, written when the run ends.
    #[serde(default)]
    pub animation: Animation,
}

/// Smallest and largest `[output] frame_size`.
pub const FRAME_SIZE_RANGE: std::ops::RangeInclusive<u32> = 16..=8192;

fn default_frame_size() -> u32 {
    800
}

impl Default for OutputSpec {
    fn default() -> Self {
        OutputSpec {
            frames_every: 0,
            frame_size: default_frame_size(),
            colormap_scale: ColormapScale::default(),
            animation: Animation::default(),
        }
    }
}

/// `[output] colormap_scale`: how φ maps to a colour.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ColormapScale {
    /// Colour position `φ / max φ`.
    #[default]
    Linear,
    /// Colour position linear in `log φ` between the smallest and largest φ in the domain
    /// (for peaked densities).
    Log,
}

/// `[output] animation`: the animation written from the frames.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Animation {
    /// None.
    #[default]
    None,
    /// `animation.gif`.
    Gif,
    /// `animation.png` (animated PNG).
    Apng,
}

/// A validated scenario, ready to run.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// The file, defaults filled in.
    pub file: ScenarioFile,
    /// Where it came from (for messages).
    pub path: PathBuf,
    /// The discrete problem.
    pub problem: Problem,
    /// Start positions, on the lattice.
    pub positions: Vec<DVec2>,
}

/// Reads and validates a scenario file. Anything but a regular file (a folder, a FIFO, a
/// device) is refused before it is opened, since reading it could block forever.
pub fn load(path: &Path) -> Result<Scenario> {
    let read_error = |source| Error::Read {
        path: path.to_path_buf(),
        source,
    };
    crate::density::regular_file(path).map_err(read_error)?;
    let bytes = std::fs::read(path).map_err(read_error)?;
    let text = String::from_utf8(bytes).map_err(|e| {
        let bytes = e.as_bytes();
        let bad = e.utf8_error().valid_up_to();
        let valid = std::str::from_utf8(&bytes[..bad]).unwrap_or_default();
        Error::Parse {
            path: path.to_path_buf(),
            location: Some(Location::from_offset(valid, bad)),
            message: format!(
                "invalid UTF-8 (byte 0x{:02x} at byte offset {bad})",
                bytes[bad]
            ),
        }
    })?;
    parse(&text, path)
}

/// Validates scenario `text`, naming `path` in errors.
pub fn parse(text: &str, path: &Path) -> Result<Scenario> {
    let table = DeTable::parse(text).map_err(|e| toml_error(text, path, &e))?;
    let tree = DeValue::Table(table.into_inner());
    check_finite(text, path, &tree, &mut String::new(), 0)?;
    let mut file: ScenarioFile =
        toml::from_str(text).map_err(|e| field_error(text, path, &tree, &e))?;
    let v = Validator {
        text,
        path,
        tree: &tree,
    };
    if file.name.is_empty() && tree.get("name").is_none() {
        file.name = path
            .file_stem()
            .map_or("scenario".into(), |s| s.to_string_lossy().into_owned());
    }
    v.name(&file.name)?;
    v.points()?;
    v.control(&file.control)?;
    let problem = v.problem(&file)?;
    v.output(&file.output)?;
    let positions = v.vehicles(&file.vehicles, &problem)?;
    if let Some(f) = &file.formation {
        v.formation(f, positions.len())?;
    }
    Ok(Scenario {
        file,
        path: path.to_path_buf(),
        problem,
        positions,
    })
}

/// The built-in default scenario.
pub fn default_scenario() -> Scenario {
    parse(DEFAULT_SCENARIO, Path::new(DEFAULT_SCENARIO_PATH))
        .expect("the built-in scenario is valid (tested)")
}

fn toml_error(text: &str, path: &Path, e: &toml::de::Error) -> Error {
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
fn field_error(text: &str, path: &Path, tree: &DeValue, e: &toml::de::Error) -> Error {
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

fn table_of<'a>(value: &'a DeValue<'a>) -> Option<&'a DeTable<'a>> {
    match value {
        DeValue::Table(t) => Some(t),
        _ => None,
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

fn check_finite(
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
enum Step<'a> {
    Key(&'a str),
    Index(usize),
}

/// Fields that hold points (`*`: every element). serde fills a `[f64; 2]` from the first
/// two items of a longer array without complaint, so their lengths are checked on the tree.
const POINT_FIELDS: &[&[&str]] = &[
    &["domain", "boundary", "*"],
    &["domain", "obstacles", "*", "*"],
    &["vehicles", "positions", "*"],
    &["vehicles", "center"],
    &["density", "center"],
    &["density", "components", "*", "center"],
    &["density", "components", "*", "velocity"],
];

struct Validator<'a> {
    text: &'a str,
    path: &'a Path,
    tree: &'a DeValue<'a>,
}

impl Validator<'_> {
    /// An `Invalid` error for the field at `steps`, located at the deepest part of it that
    /// the file spells out.
    fn invalid(&self, steps: &[Step], message: impl Into<String>) -> Error {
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
    fn invalid_expression(&self, steps: &[Step], e: Error) -> Error {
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
    fn lookup(&self, steps: &[Step]) -> (String, Option<std::ops::Range<usize>>) {
        let mut field = String::new();
        let mut node = Some(self.tree);
        let mut location = None;
        for step in steps {
            let next = match *step {
                Step::Key(k) => {
                    if !field.is_empty() {
                        field.push('.');
                    }
                    field.push_str(k);
                    node.and_then(|n| n.get(k))
                }
                Step::Index(i) => {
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

    /// Every point has exactly two coordinates.
    fn points(&self) -> Result<()> {
        for pattern in POINT_FIELDS {
            self.points_at(self.tree, pattern, &mut Vec::new())?;
        }
        Ok(())
    }

    fn points_at<'s>(
        &self,
        node: &DeValue,
        pattern: &[&'s str],
        steps: &mut Vec<Step<'s>>,
    ) -> Result<()> {
        match pattern.split_first() {
            None => match node {
                DeValue::Array(items) if items.len() != 2 => Err(self.invalid(
                    steps,
                    format!("a point has 2 coordinates, got {}", items.len()),
                )),
                _ => Ok(()),
            },
            Some((&"*", rest)) => {
                if let DeValue::Array(items) = node {
                    for (k, item) in items.iter().enumerate() {
                        steps.push(Step::Index(k));
                        self.points_at(item.get_ref(), rest, steps)?;
                        steps.pop();
                    }
                }
                Ok(())
            }
            Some((key, rest)) => {
                if let Some(child) = node.get(*key) {
                    steps.push(Step::Key(key));
                    self.points_at(child.get_ref(), rest, steps)?;
                    steps.pop();
                }
                Ok(())
            }
        }
    }

    fn polygon(&self, points: &[[f64; 2]], steps: &[Step]) -> Result<Vec<DVec2>> {
        if points.len() < 3 {
            return Err(self.invalid(
                steps,
                format!("a polygon needs at least 3 points, got {}", points.len()),
            ));
        }
        let poly: Vec<DVec2> = points.iter().map(|&p| DVec2::from(p)).collect();
        if let Some(k) = poly
            .iter()
            .position(|p| p.abs().max_element() > WORLD_LIMIT)
        {
            return Err(self.invalid(
                steps,
                format!(
                    "the coordinates are too large: point {k} is farther than {WORLD_LIMIT:e} from the origin, and the backends square world lengths in f32; scale the domain down"
                ),
            ));
        }
        let (area, bbox) = (geometry::signed_area(&poly).abs(), bbox_area(&poly));
        if !area.is_finite() || !bbox.is_finite() {
            return Err(self.invalid(
                steps,
                "the coordinates are too large: the polygon's area overflows",
            ));
        }
        // Collinear points first: they also fold back onto themselves, but "zero area" is
        // what is wrong. A self-intersecting polygon (a symmetric bow tie) can have zero
        // signed area too, so the area test comes after the simplicity test.
        if collinear(&poly) {
            return Err(self.invalid(steps, "the polygon has zero area"));
        }
        // Before the general test, which would report the edges next to the repeat.
        let n = poly.len();
        if let Some(k) = (0..n).find(|&k| poly[k] == poly[(k + 1) % n]) {
            let message = if k == n - 1 {
                format!("the last point repeats the first (point {k}): polygons close by themselves, leave it out")
            } else {
                format!("point {k} repeats the next one")
            };
            return Err(self.invalid(steps, message));
        }
        if let Some((k, m)) = geometry::self_intersection(&poly) {
            let message = if k == m {
                format!("point {k} repeats the next one")
            } else {
                format!("the polygon intersects itself: edges {k} and {m} meet")
            };
            return Err(self.invalid(steps, message));
        }
        if area <= 1e-12 * bbox.max(f64::MIN_POSITIVE) {
            return Err(self.invalid(steps, "the polygon has zero area"));
        }
        Ok(poly)
    }

    fn problem(&self, file: &ScenarioFile) -> Result<Problem> {
        let d = &file.domain;
        let boundary = self.polygon(&d.boundary, &[Step::Key("domain"), Step::Key("boundary")])?;
        let mut obstacles = Vec::new();
        for (k, o) in d.obstacles.iter().enumerate() {
            let steps = [Step::Key("domain"), Step::Key("obstacles"), Step::Index(k)];
            let poly = self.polygon(o, &steps)?;
            if !geometry::polygon_inside(&poly, &boundary) {
                return Err(self.invalid(&steps, "the obstacle is not inside the boundary"));
            }
            obstacles.push(poly);
        }
        let g = &file.grid;
        let res = [Step::Key("grid"), Step::Key("resolution")];
        if g.resolution == 0 || g.resolution > MAX_RESOLUTION {
            return Err(self.invalid(
                &res,
                format!(
                    "must be between 1 and {MAX_RESOLUTION}, got {}",
                    g.resolution
                ),
            ));
        }
        let (lo, hi) = geometry::bounding_box(&boundary);
        let grid = Grid::covering(lo, hi, g.resolution);
        let bytes = grid.cells() as u64 * BYTES_PER_CELL;
        if bytes > g.max_memory_mb.saturating_mul(1 << 20) {
            return Err(self.invalid(
                &res,
                format!(
                    "a {}×{} grid needs {}, over the limit grid.max_memory_mb = {} MiB",
                    grid.width,
                    grid.height,
                    error::bytes(bytes),
                    g.max_memory_mb
                ),
            ));
        }
        self.lattice_precision(&boundary, &grid, &file.density)?;
        let horizon = file.control.dt * f64::from(file.control.iterations);
        self.density(&file.density, horizon)?;
        self.cost(&file.cost, grid.cell_size)?;
        let at = |table: &'static str, field: &'static str| [Step::Key(table), Step::Key(field)];
        let image = match &file.density {
            Density::Image {
                path,
                invert,
                gamma,
            } => {
                let resolved = self
                    .path
                    .parent()
                    .map_or_else(|| path.clone(), |dir| dir.join(path));
                Some(
                    DensityImage::load(&resolved, *invert, *gamma)
                        .map_err(|m| self.invalid(&at("density", "path"), m))?,
                )
            }
            _ => None,
        };
        let density = PackedDensity::new(&file.density, &grid, lo, hi, image)
            .map_err(|e| self.invalid_expression(&at("density", "expr"), e))?;
        let cost = PackedCost::new(&file.cost)
            .map_err(|e| self.invalid_expression(&at("cost", "expr"), e))?;
        if cost.program.is_some() {
            self.cost_values(&grid, file.metric.norm, &cost)?;
        }
        let problem = Problem::new(grid, boundary, obstacles, density, cost, file.metric.norm)
            .map_err(|e| self.invalid(&cost_field(&file.cost), e.to_string()))?;
        if problem.cells_inside() == 0 {
            let e = hi - lo;
            let (long, short) = (e.x.max(e.y), e.x.min(e.y));
            let message = if short * f64::from(MAX_RESOLUTION) < long {
                format!(
                    "no cell centre lies inside the domain: its bounding box is {} by {} (aspect ratio {}:1), and even at the largest resolution, {MAX_RESOLUTION}, a cell ({}) is wider than the short side; make the domain less elongated",
                    number(e.x),
                    number(e.y),
                    number((long / short.max(f64::MIN_POSITIVE)).round()),
                    number(long / f64::from(MAX_RESOLUTION))
                )
            } else {
                format!(
                    "no cell centre lies inside the domain: cells of {} miss it; raise the resolution (at most {MAX_RESOLUTION})",
                    number(grid.cell_size)
                )
            };
            return Err(self.invalid(&res, message));
        }
        if problem.density.program.is_some() {
            if let Some(bad) = problem.first_bad_density_cell(0.0) {
                return Err(self.invalid(&at("density", "expr"), bad.to_string()));
            }
        }
        Ok(problem)
    }

    /// An expression cost must give finite f and f', and f not negative, at every distance a
    /// cell can be from a vehicle: checked with the backends' `f32` kernel at 4097 distances from 0 to the
    /// grid box's diameter in the scenario's norm.
    fn cost_values(&self, g: &Grid, metric: Norm, cost: &PackedCost) -> Result<()> {
        let extent = DVec2::new(f64::from(g.width), f64::from(g.height));
        let diameter = metric.length(extent);
        let (kind, a, b) = cost.code(g.cell_size);
        const SAMPLES: u32 = 4096;
        for k in 0..=SAMPLES {
            let dc = diameter * f64::from(k) / f64::from(SAMPLES);
            let (kf, kg) = cost.kernel(kind, a, b, (dc * dc) as f32);
            let x = dc * g.cell_size;
            let bad = if !kf.is_finite() {
                Some(format!("f(x) = {kf}"))
            } else if kf < 0.0 {
                Some(format!("f(x) = {kf:e} is negative"))
            } else if !kg.is_finite() {
                Some("f'(x) is not finite".to_string())
            } else {
                None
            };
            if let Some(what) = bad {
                return Err(self.invalid(
                    &[Step::Key("cost"), Step::Key("expr")],
                    format!(
                        "{what} at x = {x}: the cost must be finite and not negative at every distance from 0 to {}",
                        diameter * g.cell_size
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Lattice points must be distinct in `f64` world coordinates, and an expression
    /// density, which sees world coordinates in `f32`, must tell neighbouring cells apart.
    fn lattice_precision(&self, boundary: &[DVec2], grid: &Grid, density: &Density) -> Result<()> {
        let at = [Step::Key("domain"), Step::Key("boundary")];
        let far = boundary
            .iter()
            .map(|p| p.abs().max_element())
            .fold(0.0, f64::max);
        let step64 = far * f64::EPSILON;
        if grid.unit() < step64 {
            return Err(self.invalid(
                &at,
                format!(
                    "the domain is too small for its distance from the origin: its lattice pitch ({}) is below the f64 precision of coordinates near {} ({}); move the domain nearer the origin or lower grid.resolution",
                    number(grid.unit()),
                    number(far),
                    number(step64)
                ),
            ));
        }
        let step32 = far * f64::from(f32::EPSILON);
        if matches!(density, Density::Expression { .. }) && grid.cell_size < step32 {
            return Err(self.invalid(
                &at,
                format!(
                    "density.expr sees world coordinates in f32, which near {} step by {}, too coarse for cells of {}; move the domain nearer the origin or lower grid.resolution",
                    number(far),
                    number(step32),
                    number(grid.cell_size)
                ),
            ));
        }
        Ok(())
    }

    /// A world point (a density centre) within [`WORLD_LIMIT`].
    fn world_point(&self, steps: &[Step], p: [f64; 2]) -> Result<()> {
        if p[0].abs().max(p[1].abs()) > WORLD_LIMIT {
            return Err(self.invalid(
                steps,
                format!("must lie within {WORLD_LIMIT:e} of the origin: the backends square world lengths in f32"),
            ));
        }
        Ok(())
    }

    /// φ's parameters; `horizon` is the last time, dt × iterations.
    fn density(&self, density: &Density, horizon: f64) -> Result<()> {
        let at = |field: &'static str| [Step::Key("density"), Step::Key(field)];
        match density {
            Density::Uniform => {}
            Density::Gaussian { components } => {
                if components.is_empty() {
                    return Err(self.invalid(&at("components"), "needs at least one component"));
                }
                let mut total = 0.0f64;
                for (k, c) in components.iter().enumerate() {
                    let at = |field| {
                        [
                            Step::Key("density"),
                            Step::Key("components"),
                            Step::Index(k),
                            Step::Key(field),
                        ]
                    };
                    if c.sigma <= 0.0 {
                        return Err(self.invalid(
                            &at("sigma"),
                            format!("must be positive, got {}", number(c.sigma)),
                        ));
                    }
                    if c.sigma < SIGMA_MIN {
                        return Err(self.invalid(
                            &at("sigma"),
                            format!(
                                "must be at least {SIGMA_MIN:e} (1/(2 sigma²) is an f32), got {}",
                                number(c.sigma)
                            ),
                        ));
                    }
                    if c.weight < 0.0 {
                        return Err(self.invalid(
                            &at("weight"),
                            format!("must not be negative, got {}", number(c.weight)),
                        ));
                    }
                    total += c.weight;
                    if !total.is_finite() {
                        return Err(self.invalid(
                            &at("weight"),
                            "the weights add up to more than an f64 holds; only their ratios matter, so scale them down",
                        ));
                    }
                    self.world_point(&at("center"), c.center)?;
                    let speed = c.velocity[0].abs().max(c.velocity[1].abs());
                    if speed * horizon.max(1.0) > WORLD_LIMIT {
                        return Err(self.invalid(
                            &at("velocity"),
                            format!(
                                "moves the centre farther than {WORLD_LIMIT:e} by t = dt × iterations = {}; lower it",
                                number(horizon)
                            ),
                        ));
                    }
                }
                if components.iter().all(|c| c.weight == 0.0) {
                    return Err(self.invalid(
                        &at("components"),
                        "all weights are zero: the density vanishes",
                    ));
                }
            }
            Density::Exponential { rate, center } => {
                if *rate < 0.0 {
                    return Err(self.invalid(
                        &at("rate"),
                        format!("must not be negative, got {}", number(*rate)),
                    ));
                }
                if *rate > RATE_LIMIT {
                    return Err(self.invalid(
                        &at("rate"),
                        format!(
                            "must be at most {RATE_LIMIT:e} (it is an f32 in the shaders), got {}",
                            number(*rate)
                        ),
                    ));
                }
                self.world_point(&at("center"), *center)?;
            }
            Density::Expression { .. } => {}
            Density::Image { gamma, .. } => {
                if *gamma <= 0.0 {
                    return Err(self.invalid(
                        &at("gamma"),
                        format!("must be positive, got {}", number(*gamma)),
                    ));
                }
            }
        }
        Ok(())
    }

    fn formation(&self, f: &Formation, vehicles: usize) -> Result<()> {
        let top = |field: &'static str| [Step::Key("formation"), Step::Key(field)];
        if f.lambda < 0.0 {
            return Err(self.invalid(
                &top("lambda"),
                format!("must not be negative, got {}", number(f.lambda)),
            ));
        }
        if f.pairs.is_empty() {
            return Err(self.invalid(&top("pairs"), "needs at least one pair"));
        }
        let mut seen = std::collections::HashMap::new();
        for (k, p) in f.pairs.iter().enumerate() {
            let at = |field: &'static str| {
                [
                    Step::Key("formation"),
                    Step::Key("pairs"),
                    Step::Index(k),
                    Step::Key(field),
                ]
            };
            for (field, v) in [("i", p.i), ("j", p.j)] {
                if v as usize >= vehicles {
                    return Err(self.invalid(
                        &at(field),
                        format!(
                            "vehicle {v} does not exist: there {} {}",
                            if vehicles == 1 { "is" } else { "are" },
                            error::count(vehicles as u64, "vehicle", "vehicles")
                        ),
                    ));
                }
            }
            if p.i == p.j {
                return Err(self.invalid(&at("j"), "a pair needs two different vehicles"));
            }
            if let Some(first) = seen.insert((p.i.min(p.j), p.i.max(p.j)), k) {
                return Err(self.invalid(
                    &at("j"),
                    format!(
                        "vehicles {} and {} are already paired in formation.pairs[{first}]",
                        p.i, p.j
                    ),
                ));
            }
            if p.distance < 0.0 {
                return Err(self.invalid(
                    &at("distance"),
                    format!("must not be negative, got {}", number(p.distance)),
                ));
            }
            if p.distance > WORLD_LIMIT {
                return Err(self.invalid(
                    &at("distance"),
                    format!(
                        "must be at most {WORLD_LIMIT:e} (the backends square world lengths in f32), got {}",
                        number(p.distance)
                    ),
                ));
            }
            if p.weight < 0.0 {
                return Err(self.invalid(
                    &at("weight"),
                    format!("must not be negative, got {}", number(p.weight)),
                ));
            }
        }
        Ok(())
    }

    /// f's parameters for cell size `h`.
    fn cost(&self, cost: &Cost, h: f64) -> Result<()> {
        match *cost {
            Cost::Exponential { scale } if scale <= 0.0 => Err(self.invalid(
                &[Step::Key("cost"), Step::Key("scale")],
                format!("must be positive, got {}", number(scale)),
            )),
            Cost::Exponential { scale } if !(SCALE_RATIO.0..=SCALE_RATIO.1).contains(&(h / scale)) => {
                Err(self.invalid(
                    &[Step::Key("cost"), Step::Key("scale")],
                    format!(
                        "must be between {} and {} for cells of {} (cell size / scale is an f32 factor of the cost), got {}",
                        number(h / SCALE_RATIO.1),
                        number(h / SCALE_RATIO.0),
                        number(h),
                        number(scale)
                    ),
                ))
            }
            Cost::Power { exponent } if exponent <= 0.0 => Err(self.invalid(
                &[Step::Key("cost"), Step::Key("exponent")],
                format!("must be positive, got {exponent}"),
            )),
            _ => Ok(()),
        }
    }

    fn control(&self, c: &ControlSpec) -> Result<()> {
        let at = |field: &'static str| [Step::Key("control"), Step::Key(field)];
        if !(c.gain > 0.0 && c.gain < 2.0) {
            return Err(self.invalid(
                &at("gain"),
                format!("must be in (0, 2), got {}", number(c.gain)),
            ));
        }
        if c.dt <= 0.0 {
            return Err(self.invalid(&at("dt"), format!("must be positive, got {}", number(c.dt))));
        }
        if !(DT_MIN..=TIME_LIMIT).contains(&c.dt) {
            return Err(self.invalid(
                &at("dt"),
                format!(
                    "must be between {DT_MIN:e} and {TIME_LIMIT:e} (t = iteration × dt is an f32 in the shaders), got {}",
                    number(c.dt)
                ),
            ));
        }
        let horizon = c.dt * f64::from(c.iterations);
        if horizon > TIME_LIMIT {
            return Err(self.invalid(
                &at("dt"),
                format!(
                    "dt × iterations = {} exceeds {TIME_LIMIT:e}: t = iteration × dt is an f32 in the shaders; lower dt or iterations",
                    number(horizon)
                ),
            ));
        }
        if c.tolerance < 0.0 {
            return Err(self.invalid(
                &at("tolerance"),
                format!("must not be negative, got {}", number(c.tolerance)),
            ));
        }
        if let Some(v) = c.max_speed {
            if v <= 0.0 {
                return Err(self.invalid(
                    &at("max_speed"),
                    format!("must be positive, got {}", number(v)),
                ));
            }
        }
        Ok(())
    }

    /// `name` names the output folder `covgrid-out/<name>`: a plain file name (letters,
    /// digits, '-', '_', '.'; not empty, not "." or ".."), so that it stays inside.
    fn name(&self, name: &str) -> Result<()> {
        let plain = |c: char| c.is_alphanumeric() || matches!(c, '-' | '_' | '.');
        if name.is_empty() || name == "." || name == ".." || !name.chars().all(plain) {
            let whose = if self.tree.get("name").is_some() {
                ""
            } else {
                " (the file's stem; set `name`)"
            };
            return Err(self.invalid(
                &[Step::Key("name")],
                format!(
                    "{name:?}{whose} is not a plain file name: letters, digits, '-', '_' and '.', not empty, \".\" or \"..\""
                ),
            ));
        }
        Ok(())
    }

    fn output(&self, o: &OutputSpec) -> Result<()> {
        if !FRAME_SIZE_RANGE.contains(&o.frame_size) {
            return Err(self.invalid(
                &[Step::Key("output"), Step::Key("frame_size")],
                format!(
                    "must be between {} and {} pixels, got {}",
                    FRAME_SIZE_RANGE.start(),
                    FRAME_SIZE_RANGE.end(),
                    o.frame_size
                ),
            ));
        }
        Ok(())
    }

    fn vehicles(&self, spec: &VehicleSpec, problem: &Problem) -> Result<Vec<DVec2>> {
        let at = |field: &'static str| [Step::Key("vehicles"), Step::Key(field)];
        let grid = &problem.grid;
        match (&spec.positions, spec.count) {
            (Some(_), Some(_)) => {
                Err(self.invalid(&at("count"), "give either positions or count, not both"))
            }
            (None, None) => Err(self.invalid(
                &[Step::Key("vehicles")],
                "missing key: give positions or count",
            )),
            (Some(list), None) => {
                if list.is_empty() {
                    return Err(self.invalid(&at("positions"), "needs at least one vehicle"));
                }
                if spec.init.is_some() || spec.center.is_some() || spec.radius.is_some() {
                    return Err(self.invalid(
                        &at("positions"),
                        "init, center and radius go with count, not positions",
                    ));
                }
                list.iter()
                    .enumerate()
                    .map(|(k, &p)| {
                        let steps = [
                            Step::Key("vehicles"),
                            Step::Key("positions"),
                            Step::Index(k),
                        ];
                        let p = DVec2::from(p);
                        match problem.locate(p) {
                            Placement::Inside => Ok(grid.snapped(p)),
                            Placement::Outside => Err(self.invalid(
                                &steps,
                                format!(
                                    "vehicle {k} at ({}, {}) is outside the domain",
                                    number(p.x),
                                    number(p.y)
                                ),
                            )),
                            Placement::InObstacle(o) => Err(self.invalid(
                                &steps,
                                format!(
                                    "vehicle {k} at ({}, {}) is inside obstacle {o}",
                                    number(p.x),
                                    number(p.y)
                                ),
                            )),
                        }
                    })
                    .collect()
            }
            (None, Some(count)) => {
                if count == 0 {
                    return Err(self.invalid(&at("count"), "must be at least 1"));
                }
                // More vehicles than cells leaves some owning nothing, and an unbounded count
                // would try to allocate (and place) billions of vehicles.
                if u64::from(count) > problem.cells_inside() {
                    return Err(self.invalid(
                        &at("count"),
                        format!(
                            "{count} vehicles but only {} inside the domain; lower it or raise grid.resolution",
                            error::count(problem.cells_inside(), "cell", "cells")
                        ),
                    ));
                }
                let mut rng = SplitMix64::new(spec.seed);
                let (lo, hi) = geometry::bounding_box(&problem.boundary);
                let (centre, radius) = match spec.init.unwrap_or(Init::Random) {
                    Init::Random => {
                        if spec.center.is_some() || spec.radius.is_some() {
                            return Err(self.invalid(
                                &at("init"),
                                "center and radius need init = \"cluster\"",
                            ));
                        }
                        (None, 0.0)
                    }
                    Init::Cluster => {
                        let centre = DVec2::from(spec.center.ok_or_else(|| {
                            self.invalid(
                                &at("center"),
                                "missing key: init = \"cluster\" needs center",
                            )
                        })?);
                        let radius = spec.radius.ok_or_else(|| {
                            self.invalid(
                                &at("radius"),
                                "missing key: init = \"cluster\" needs radius",
                            )
                        })?;
                        if radius <= 0.0 {
                            return Err(self.invalid(
                                &at("radius"),
                                format!("must be positive, got {}", number(radius)),
                            ));
                        }
                        if problem.locate(centre) != Placement::Inside {
                            return Err(self.invalid(
                                &at("center"),
                                "the cluster's center is not in the domain",
                            ));
                        }
                        (Some(centre), radius)
                    }
                };
                let tries = 10_000u64.max(u64::from(count) * 1000);
                let mut positions = Vec::with_capacity(count as usize);
                for _ in 0..tries {
                    if positions.len() == count as usize {
                        break;
                    }
                    let p = match centre {
                        None => lo + (hi - lo) * DVec2::new(rng.next_f64(), rng.next_f64()),
                        Some(c) => {
                            let angle = std::f64::consts::TAU * rng.next_f64();
                            let r = radius * rng.next_f64().sqrt();
                            c + r * DVec2::new(angle.cos(), angle.sin())
                        }
                    };
                    if problem.locate(p) == Placement::Inside {
                        positions.push(grid.snapped(p));
                    }
                }
                if positions.len() < count as usize {
                    return Err(self.invalid(
                        &at("count"),
                        "could not place the vehicles inside the domain",
                    ));
                }
                Ok(positions)
            }
        }
    }
}

/// Whether all of `poly`'s points lie on one line (to a relative 1e-12).
/// The field a range error of the cost names: the parameter that sets its size.
fn cost_field(cost: &Cost) -> [Step<'static>; 2] {
    let field = match cost {
        Cost::Power { .. } => "exponent",
        Cost::Exponential { .. } => "scale",
        Cost::Expression { .. } => "expr",
        Cost::Squared | Cost::Distance => "kind",
    };
    [Step::Key("cost"), Step::Key(field)]
}

fn collinear(poly: &[DVec2]) -> bool {
    let a = poly[0];
    let far = poly
        .iter()
        .copied()
        .max_by(|p, q| {
            (*p - a)
                .length_squared()
                .total_cmp(&(*q - a).length_squared())
        })
        .unwrap_or(a);
    let d = far - a;
    poly.iter()
        .all(|&p| (p - a).perp_dot(d).abs() <= 1e-12 * d.length_squared())
}

fn bbox_area(poly: &[DVec2]) -> f64 {
    let (lo, hi) = geometry::bounding_box(poly);
    let e = hi - lo;
    e.x * e.y
}

/// Where a point falls relative to the domain (decided on the lattice, as the grid is).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Placement {
    Inside,
    Outside,
    /// Inside obstacle `k` (0-based).
    InObstacle(usize),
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
