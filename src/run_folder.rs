//! One run into one folder: what `covgrid run` does between loading the scenario and
//! printing its closing line, shared with `covgrid sweep` (each run of a sweep is this).
//!
//! The folder gets `cost.csv`, `trajectory.csv`, `scenario.toml` (under temporary names
//! until the run ends, [`RunWriter`]), the figures, frames and animation
//! ([`RenderObserver`]), and `summary.json` last.

use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::output::{RunWriter, Summary};
use crate::render::observer::RenderReport;
use crate::render::RenderObserver;
use crate::scenario::Scenario;
use crate::simulation::{simulate_until, IterationState, Observer, RunResult};

/// What a run left in its folder.
pub struct RunOutcome {
    pub result: RunResult,
    pub summary: Summary,
    pub pictures: RenderReport,
}

/// Runs `s` on `backend` into `dir` (made when missing; an older `summary.json` there is
/// removed first), reporting each iteration to `progress` as well, and ending at the end of
/// the iteration after which `interrupt` is set. A density or cost that turns bad while
/// running is reported as the same located error as at load time
/// ([`located_value_error`]).
pub fn run_to_folder(
    s: &Scenario,
    dir: &Path,
    backend: &mut dyn Backend,
    progress: &mut dyn Observer,
    interrupt: &AtomicBool,
) -> Result<RunOutcome> {
    crate::output::remove_stale_summary(dir)?;
    let start = Instant::now();
    let mut writer = RunWriter::create(dir)?;
    writer.write_scenario(s)?;
    let mut render = RenderObserver::start(s, dir)?;
    let result = {
        let mut all = Each(vec![&mut writer, progress, &mut render]);
        simulate_until(s, backend, &mut all, interrupt).map_err(|e| located_value_error(s, e))?
    };
    let seconds = start.elapsed().as_secs_f64();
    let pictures = render.finish(backend)?;
    let summary = writer.finish(s, backend, &result, seconds)?;
    Ok(RunOutcome {
        result,
        summary,
        pictures,
    })
}

/// Observers in turn.
struct Each<'a>(Vec<&'a mut dyn Observer>);

impl Observer for Each<'_> {
    fn iteration(&mut self, state: &IterationState, b: &mut dyn Backend) -> Result<()> {
        self.0.iter_mut().try_for_each(|o| o.iteration(state, b))
    }
}

/// A density or cost value that turns bad while running (negative, not finite, or past the
/// range of the exact sums), as the same error a bad value at load time is: the scenario
/// file, the field (`density.expr` / `cost.expr` for an expression, else the table) and its
/// line and column. A cost error of a built-in cost comes from a density that grew.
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
    // The field's value's position in the file, read again (the built-in scenario has no
    // file; a path that is no longer a regular file is not opened, as it could block).
    let text = s
        .path
        .is_file()
        .then(|| std::fs::read_to_string(&s.path).ok());
    let location = text.flatten().and_then(|text| {
        let table = toml::de::DeTable::parse(&text).ok()?;
        let mut node = toml::de::DeValue::Table(table.into_inner());
        let mut span = None;
        for key in keys {
            let next = node.get(*key)?.clone();
            span = Some(next.span());
            node = next.into_inner();
        }
        span.map(|span| crate::error::Location::from_offset(&text, span.start))
    });
    Error::Invalid {
        path: s.path.clone(),
        field: keys.join("."),
        location,
        message,
    }
}
