//! Run outputs: `cost.csv` and `trajectory.csv` streamed as the run goes, `summary.json`
//! written last and atomically (a temporary file renamed into place), so a failed or
//! interrupted run never leaves a summary that looks complete. An old summary in the
//! folder is removed before the run starts. `scenario.toml`, the resolved scenario, is
//! written at the start (for `covgrid render`).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::neighbors::neighbors;
use crate::scenario::{to_toml, Scenario, ScenarioFile};
use crate::simulation::{IterationState, Observer, RunResult};

/// `summary.json`.
#[derive(Debug, Serialize)]
pub struct Summary {
    pub scenario: String,
    pub backend: String,
    pub grid: GridSummary,
    pub law: crate::scenario::Law,
    pub iterations: u32,
    /// Backend evaluations: iterations + 1, plus over-relaxed steps taken back.
    pub evaluations: u32,
    pub converged: bool,
    /// Why the run ended: `"tolerance"`, `"lattice"`, `"iterations"` or `"interrupted"`.
    pub stopped: crate::simulation::Stopped,
    pub final_cost: f64,
    pub vehicles: Vec<VehicleSummary>,
    pub seconds: f64,
}

#[derive(Debug, Serialize)]
pub struct GridSummary {
    pub width: u32,
    pub height: u32,
    pub cell_size: f64,
    pub cells_inside: u64,
}

#[derive(Debug, Serialize)]
pub struct VehicleSummary {
    pub position: [f64; 2],
    pub mass: f64,
    pub centroid: [f64; 2],
    pub cost: f64,
    pub neighbors: Vec<u32>,
}

/// Removes `dir/summary.json` if an earlier run left one (nothing else is touched).
pub fn remove_stale_summary(dir: &Path) -> Result<()> {
    let summary = dir.join("summary.json");
    match std::fs::remove_file(&summary) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(write_error(&summary)(e)),
        _ => Ok(()),
    }
}

/// Writes a run's outputs into one folder.
pub struct RunWriter {
    dir: PathBuf,
    cost: BufWriter<File>,
    trajectory: BufWriter<File>,
}

fn write_error(path: &Path) -> impl Fn(std::io::Error) -> Error + '_ {
    move |source| Error::Write {
        path: path.to_path_buf(),
        source,
    }
}

fn create(path: &Path) -> Result<BufWriter<File>> {
    Ok(BufWriter::new(
        File::create(path).map_err(write_error(path))?,
    ))
}

impl RunWriter {
    /// Creates `dir` and the CSV files with their headers (removing an older summary).
    pub fn create(dir: &Path) -> Result<Self> {
        std::fs::create_dir_all(dir).map_err(write_error(dir))?;
        remove_stale_summary(dir)?;
        let mut w = RunWriter {
            dir: dir.to_path_buf(),
            cost: create(&dir.join("cost.csv"))?,
            trajectory: create(&dir.join("trajectory.csv"))?,
        };
        let (c, t) = (dir.join("cost.csv"), dir.join("trajectory.csv"));
        writeln!(w.cost, "iteration,cost,max_step").map_err(write_error(&c))?;
        writeln!(w.trajectory, "iteration,vehicle,x,y").map_err(write_error(&t))?;
        Ok(w)
    }

    /// Writes `scenario.toml`: the resolved scenario, defaults filled in, so that
    /// `covgrid render` can rebuild the domain and density of this run later.
    pub fn write_scenario(&self, file: &ScenarioFile) -> Result<()> {
        let path = self.dir.join("scenario.toml");
        std::fs::write(&path, to_toml(file)).map_err(write_error(&path))
    }

    /// Flushes the CSVs and writes `summary.json`.
    pub fn finish(
        mut self,
        scenario: &Scenario,
        backend: &mut dyn Backend,
        result: &RunResult,
        seconds: f64,
    ) -> Result<Summary> {
        self.cost
            .flush()
            .map_err(write_error(&self.dir.join("cost.csv")))?;
        self.trajectory
            .flush()
            .map_err(write_error(&self.dir.join("trajectory.csv")))?;
        let summary = summarize(scenario, backend, result, seconds)?;
        let path = self.dir.join("summary.json");
        let tmp = self.dir.join(".summary.json.partial");
        let mut text = serde_json::to_string_pretty(&summary).expect("summary serializes");
        text.push('\n');
        std::fs::write(&tmp, text).map_err(write_error(&tmp))?;
        std::fs::rename(&tmp, &path).map_err(write_error(&path))?;
        Ok(summary)
    }
}

impl Observer for RunWriter {
    fn iteration(&mut self, s: &IterationState, _: &mut dyn Backend) -> Result<()> {
        let c = self.dir.join("cost.csv");
        writeln!(self.cost, "{},{},{}", s.iteration, s.cost, s.max_step)
            .map_err(write_error(&c))?;
        let t = self.dir.join("trajectory.csv");
        for (k, p) in s.positions.iter().enumerate() {
            writeln!(self.trajectory, "{},{},{},{}", s.iteration, k, p.x, p.y)
                .map_err(write_error(&t))?;
        }
        Ok(())
    }
}

/// The summary of a finished run (reads the final owner grid for the neighbours).
pub fn summarize(
    scenario: &Scenario,
    backend: &mut dyn Backend,
    result: &RunResult,
    seconds: f64,
) -> Result<Summary> {
    let grid = &scenario.problem.grid;
    let owners = backend.owners()?;
    let lists = neighbors(&owners, grid.width as usize, result.positions.len());
    Ok(Summary {
        scenario: scenario.file.name.clone(),
        backend: backend.name(),
        grid: GridSummary {
            width: grid.width,
            height: grid.height,
            cell_size: grid.cell_size,
            cells_inside: backend.cells_inside(),
        },
        law: scenario.file.control.law,
        iterations: result.iterations,
        evaluations: result.evaluations,
        converged: result.converged,
        stopped: result.stopped,
        final_cost: result.final_cost,
        vehicles: result
            .positions
            .iter()
            .zip(&result.sums)
            .zip(lists)
            .map(|((p, s), neighbors)| VehicleSummary {
                position: [p.x, p.y],
                mass: s.mass,
                centroid: [s.centroid.x, s.centroid.y],
                cost: s.cost,
                neighbors,
            })
            .collect(),
        seconds,
    })
}
