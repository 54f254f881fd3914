//! Scenario files: read, validate, and resolve into the [`Problem`] both backends compute.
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
//!
//! The parts, in the order [`parse`] uses them:
//! - `schema.rs`: the file's types and defaults, and [`to_toml`] (the file written back);
//! - `locate.rs`: the field path, line and column of an error (the TOML span locator);
//! - `validate.rs`: the checks of single fields and tables;
//! - `build.rs`: the polygons, the grid, φ and f resolved into the [`Problem`];
//! - `placement.rs`: the vehicles' start positions;
//! - `path.rs` (not used by [`parse`]): field paths as keys, set in a scenario's TOML table
//!   (sweep axes, the Python binding's `Scenario.replace`).

mod build;
mod locate;
pub mod path;
mod placement;
mod schema;
mod validate;

use std::path::{Path, PathBuf};

use glam::DVec2;
use toml::de::{DeTable, DeValue};

use crate::error::{Error, Location, Result};
use crate::problem::Problem;

pub use crate::control::{ControlSpec, Law};
pub use crate::cpu::BYTES_PER_CELL;
pub use crate::problem::Placement;
pub use crate::render::options::{Animation, ColormapScale, OutputSpec, FRAME_SIZE_RANGE};
pub use schema::{to_toml, DomainSpec, GridSpec, Init, MetricSpec, ScenarioFile, VehicleSpec};
pub use validate::{DT_MIN, RATE_LIMIT, SCALE_RATIO, SIGMA_MIN, TIME_LIMIT, WORLD_LIMIT};

use locate::{check_enum_tables, check_finite, field_error, toml_error, Validator};

/// The built-in default scenario (seed Fig. 2), also `examples/paper-fig2.toml`.
pub const DEFAULT_SCENARIO: &str = include_str!("../../examples/paper-fig2.toml");
/// The name the default scenario is loaded under in messages.
pub const DEFAULT_SCENARIO_PATH: &str = "<built-in paper-fig2>";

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
    check_enum_tables(text, path, &tree)?;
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
    v.no_keys_beside_a_plain_kind(&file.density, &file.cost)?;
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

/// A runtime density or cost error (`Error::Density`, `Error::Cost`: φ or f went bad at some
/// cell and time mid-run) as the same `Invalid` error a load-time check gives: the field
/// (`density.expr`, `cost.expr`, or `density` for a built-in φ) and its line and column in
/// the scenario file, which is read again for it. The built-in scenario has no file, and a
/// path that is no longer a regular file is not opened (it could block): no location then.
/// A cost error of a built-in cost comes from a density that grew, so it names the density.
/// Other errors are returned unchanged.
pub fn located_value_error(s: &Scenario, e: Error) -> Error {
    let density: &[&str] = match s.file.density {
        crate::density::Density::Expression { .. } => &["density", "expr"],
        _ => &["density"],
    };
    let (keys, message) = match e {
        Error::Density(message) => (density, message),
        Error::Cost(message) => match s.file.cost {
            crate::cost::Cost::Expression { .. } => (&["cost", "expr"][..], message),
            _ => (density, message),
        },
        other => return other,
    };
    let text = s
        .path
        .is_file()
        .then(|| std::fs::read_to_string(&s.path).ok());
    let location = text.flatten().and_then(|text| {
        let table = DeTable::parse(&text).ok()?;
        let mut node = DeValue::Table(table.into_inner());
        let mut span = None;
        for key in keys {
            let next = node.get(*key)?.clone();
            span = Some(next.span());
            node = next.into_inner();
        }
        span.map(|span| Location::from_offset(&text, span.start))
    });
    Error::Invalid {
        path: s.path.clone(),
        field: keys.join("."),
        location,
        message,
    }
}
