//! Run outputs. `cost.csv`, `trajectory.csv` and `scenario.toml` (the resolved scenario,
//! for `covgrid render`, with a copy of an image density beside it) are written under temporary names (`.cost.csv.partial`, ...) as
//! the run goes and renamed into place when it ends, finished or interrupted; then
//! `summary.json` is written, atomically (a temporary file renamed into place). A run that
//! fails removes its temporary files, so its folder never holds a result of a run that did
//! not end, and an older `summary.json` is removed before the run starts: a folder without
//! `summary.json` holds no finished run.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::backend::Backend;
use crate::density::Density;
use crate::error::{Error, Result};
use crate::neighbors::neighbors;
use crate::scenario::{to_toml, Scenario, ScenarioFile};
use crate::simulation::{IterationState, Need, Observer, RunResult, Stopped};

/// The file name (before its extension) of an image density's copy in a run folder.
pub const DENSITY_IMAGE: &str = "density-image";

/// `summary.json`.
#[derive(Debug, Serialize)]
pub struct Summary {
    pub scenario: String,
    pub backend: String,
    pub grid: GridSummary,
    pub law: crate::control::Law,
    pub iterations: u32,
    /// Backend evaluations: iterations + 1, plus over-relaxed steps taken back.
    pub evaluations: u32,
    pub converged: bool,
    /// Why the run ended: "tolerance", "iterations", "lattice" or "interrupted".
    pub stopped: Stopped,
    pub final_cost: f64,
    /// Where the vehicles' update ran: `{"place": "device", "iterations_per_submission": k}`
    /// or `{"place": "cpu", "reason": ...}`.
    pub update: crate::simulation::UpdateMode,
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

/// Removes `dir/summary.json` if an earlier run left one (nothing else is touched; a `dir`
/// that does not exist, or is not a folder, holds none).
pub fn remove_stale_summary(dir: &Path) -> Result<()> {
    use std::io::ErrorKind::{NotADirectory, NotFound};
    let summary = dir.join("summary.json");
    match std::fs::remove_file(&summary) {
        Err(e) if !matches!(e.kind(), NotFound | NotADirectory) => Err(write_error(&summary)(e)),
        _ => Ok(()),
    }
}

/// The temporary name `dir/.NAME.partial` under which `dir/NAME` is written.
fn partial(dir: &Path, name: &str) -> PathBuf {
    dir.join(format!(".{name}.partial"))
}

/// Writes a run's outputs into one folder. Dropped without [`RunWriter::finish`] (a failed
/// run), it removes the temporary files it wrote.
pub struct RunWriter {
    dir: PathBuf,
    cost: BufWriter<File>,
    trajectory: BufWriter<File>,
    /// The files written under temporary names, with their final names.
    pending: Vec<(PathBuf, PathBuf)>,
    /// Whether `dir` was made for this run (a failed run removes it again when empty).
    made_dir: bool,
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
    /// Creates `dir` and the CSV files, under their temporary names, with their headers
    /// (removing an older summary).
    pub fn create(dir: &Path) -> Result<Self> {
        let made_dir = !dir.exists();
        std::fs::create_dir_all(dir).map_err(write_error(dir))?;
        remove_stale_summary(dir)?;
        let (c, t) = (partial(dir, "cost.csv"), partial(dir, "trajectory.csv"));
        let cost = create(&c)?;
        let trajectory = create(&t).inspect_err(|_| {
            let _ = std::fs::remove_file(&c);
            if made_dir {
                let _ = std::fs::remove_dir(dir);
            }
        })?;
        // From here on a failure drops `w`, which removes both files.
        let mut w = RunWriter {
            dir: dir.to_path_buf(),
            cost,
            trajectory,
            pending: vec![
                (c.clone(), dir.join("cost.csv")),
                (t.clone(), dir.join("trajectory.csv")),
            ],
            made_dir,
        };
        writeln!(w.cost, "iteration,cost,max_step").map_err(write_error(&c))?;
        writeln!(w.trajectory, "iteration,vehicle,x,y").map_err(write_error(&t))?;
        Ok(w)
    }

    /// Writes `scenario.toml` (under its temporary name until the run ends): the resolved
    /// scenario, defaults filled in, so that `covgrid render` can rebuild the domain and
    /// density of this run later. An image density's file is copied beside it
    /// ([`DENSITY_IMAGE`], with the image's extension) and `scenario.toml` names the copy,
    /// so the folder renders wherever it is moved.
    pub fn write_scenario(&mut self, scenario: &Scenario) -> Result<()> {
        let mut file: ScenarioFile = scenario.file.clone();
        if let Density::Image { path, .. } = &mut file.density {
            let source = match scenario.path.parent() {
                Some(dir) => dir.join(&*path),
                None => path.clone(),
            };
            let name = match source.extension().and_then(|e| e.to_str()) {
                Some(ext) => format!("{DENSITY_IMAGE}.{}", ext.to_ascii_lowercase()),
                None => DENSITY_IMAGE.to_string(),
            };
            let copy = partial(&self.dir, &name);
            self.pending.push((copy.clone(), self.dir.join(&name)));
            std::fs::copy(&source, &copy).map_err(write_error(&copy))?;
            *path = PathBuf::from(name);
        }
        let path = partial(&self.dir, "scenario.toml");
        self.pending
            .push((path.clone(), self.dir.join("scenario.toml")));
        std::fs::write(&path, to_toml(&file)).map_err(write_error(&path))
    }

    /// Flushes the CSVs, renames the files into place and writes `summary.json`.
    pub fn finish(
        mut self,
        scenario: &Scenario,
        backend: &mut dyn Backend,
        result: &RunResult,
        seconds: f64,
    ) -> Result<Summary> {
        self.cost
            .flush()
            .map_err(write_error(&partial(&self.dir, "cost.csv")))?;
        self.trajectory
            .flush()
            .map_err(write_error(&partial(&self.dir, "trajectory.csv")))?;
        let summary = summarize(scenario, backend, result, seconds)?;
        let path = self.dir.join("summary.json");
        let tmp = partial(&self.dir, "summary.json");
        let mut text = serde_json::to_string_pretty(&summary).expect("summary serializes");
        text.push('\n');
        self.pending.push((tmp.clone(), path.clone()));
        std::fs::write(&tmp, text).map_err(write_error(&tmp))?;
        // summary.json last, so that its presence means every other file is in place.
        while !self.pending.is_empty() {
            let (from, to) = &self.pending[0];
            std::fs::rename(from, to).map_err(write_error(to))?;
            self.pending.remove(0);
        }
        self.made_dir = false;
        Ok(summary)
    }
}

impl Drop for RunWriter {
    fn drop(&mut self) {
        // Best effort: the run has already failed with an error that says why.
        for (path, _) in &self.pending {
            let _ = std::fs::remove_file(path);
        }
        if self.made_dir {
            // Only when empty: the folder `frames/` (with what a failed run drew) stays.
            let _ = std::fs::remove_dir(&self.dir);
        }
    }
}

impl Observer for RunWriter {
    fn iteration(&mut self, s: &IterationState, _: &mut dyn Backend) -> Result<()> {
        let c = partial(&self.dir, "cost.csv");
        writeln!(self.cost, "{},{},{}", s.iteration, s.cost, s.max_step)
            .map_err(write_error(&c))?;
        let t = partial(&self.dir, "trajectory.csv");
        for (k, p) in s.detail()?.positions.iter().enumerate() {
            writeln!(self.trajectory, "{},{},{},{}", s.iteration, k, p.x, p.y)
                .map_err(write_error(&t))?;
        }
        Ok(())
    }

    /// The CSV rows need the iteration's positions (trajectory.csv), not the backend.
    fn need(&self, _: u32) -> Need {
        Need::Sums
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
        update: result.update.clone(),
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
