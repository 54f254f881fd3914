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
use crate::error::Result;
use crate::output::{RunWriter, Summary};
use crate::render::observer::RenderReport;
use crate::render::RenderObserver;
use crate::scenario::Scenario;
use crate::simulation::{simulate_until, IterationState, Need, Observer, RunResult};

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
/// ([`located_value_error`](crate::scenario::located_value_error)).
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
        simulate_until(s, backend, &mut all, interrupt)
            .map_err(|e| crate::scenario::located_value_error(s, e))?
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

    fn need(&self, iteration: u32) -> Need {
        self.0
            .iter()
            .map(|o| o.need(iteration))
            .max()
            .unwrap_or(Need::Status)
    }
}
