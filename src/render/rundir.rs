//! `covgrid render DIR`: the summary figures of a finished run, redrawn from its files.
//!
//! # How it works
//! A run folder holds `scenario.toml` (the resolved scenario, written when the run
//! started), `summary.json` (written last, so its presence means the run finished),
//! `cost.csv` and `trajectory.csv`. [`redraw`] loads the scenario to rebuild the domain and
//! density, reads the costs and every vehicle's trajectory (checking them against the
//! summary), recomputes the initial and final owner grids and centroids on the CPU from the
//! recorded positions (exact lattice arithmetic, so they match what any backend computed),
//! and writes the same figures the run wrote. Every malformed or missing file is an error
//! that names it.

use std::path::Path;

use glam::DVec2;
use serde::Deserialize;

use super::backdrop::Backdrop;
use super::figures::{self, History};
use super::frame::{FrameRenderer, Snapshot};
use super::options::FigureFormat;
use crate::backend::Backend;
use crate::cpu::CpuBackend;
use crate::error::{Error, Result};
use crate::grid::LatticePoint;
use crate::scenario::{self, Scenario};

/// The part of `summary.json` that `render` checks the other files against.
#[derive(Debug, Deserialize)]
struct SummaryIn {
    iterations: u32,
    vehicles: Vec<serde::de::IgnoredAny>,
}

fn corrupt(path: &Path, line: Option<usize>, message: impl Into<String>) -> Error {
    Error::Corrupt {
        path: path.to_path_buf(),
        line,
        message: message.into(),
    }
}

fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|source| Error::Read {
        path: path.to_path_buf(),
        source,
    })
}

/// The rows of a CSV file with header `header`, each split into `header`'s column count,
/// with their line numbers.
fn csv_rows<'a>(path: &'a Path, text: &'a str, header: &str) -> Result<Vec<(usize, Vec<&'a str>)>> {
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, h)) if h.trim() == header => {}
        _ => {
            return Err(corrupt(
                path,
                Some(1),
                format!("expected the header '{header}'"),
            ))
        }
    }
    let columns = header.split(',').count();
    lines
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(k, l)| {
            let fields: Vec<&str> = l.split(',').map(str::trim).collect();
            if fields.len() == columns {
                Ok((k + 1, fields))
            } else {
                Err(corrupt(
                    path,
                    Some(k + 1),
                    format!("expected {columns} fields, found {}", fields.len()),
                ))
            }
        })
        .collect()
}

fn field<T: std::str::FromStr>(path: &Path, line: usize, name: &str, text: &str) -> Result<T> {
    text.parse().map_err(|_| {
        corrupt(
            path,
            Some(line),
            format!("{name} '{text}' is not a valid number"),
        )
    })
}

/// `cost.csv` as (iteration, H, largest step), checked to count up from 0.
fn read_costs(path: &Path) -> Result<Vec<(u32, f64, f64)>> {
    let text = read_text(path)?;
    let mut costs = Vec::new();
    for (line, f) in csv_rows(path, &text, "iteration,cost,max_step")? {
        let iteration: u32 = field(path, line, "iteration", f[0])?;
        let cost: f64 = field(path, line, "cost", f[1])?;
        let max_step: f64 = field(path, line, "max_step", f[2])?;
        if iteration as usize != costs.len() {
            return Err(corrupt(
                path,
                Some(line),
                format!("expected iteration {}, found {iteration}", costs.len()),
            ));
        }
        costs.push((iteration, cost, max_step));
    }
    Ok(costs)
}

/// `trajectory.csv` as each iteration's positions, checked to hold `n` vehicles (in
/// order) per iteration, iterations counting up from 0.
fn read_trajectory(path: &Path, n: usize) -> Result<Vec<Vec<DVec2>>> {
    let text = read_text(path)?;
    let mut iterations: Vec<Vec<DVec2>> = Vec::new();
    for (line, f) in csv_rows(path, &text, "iteration,vehicle,x,y")? {
        let iteration: usize = field(path, line, "iteration", f[0])?;
        let vehicle: usize = field(path, line, "vehicle", f[1])?;
        let p = DVec2::new(field(path, line, "x", f[2])?, field(path, line, "y", f[3])?);
        if !p.is_finite() {
            return Err(corrupt(path, Some(line), "the position is not finite"));
        }
        // The row that comes next: the following vehicle, or vehicle 0 of a new iteration.
        let expected = match iterations.last() {
            Some(last) if last.len() < n => (iterations.len() - 1, last.len()),
            _ => (iterations.len(), 0),
        };
        if (iteration, vehicle) != expected {
            return Err(corrupt(
                path,
                Some(line),
                format!(
                    "expected iteration {}, vehicle {} of {n}",
                    expected.0, expected.1
                ),
            ));
        }
        if vehicle == 0 {
            iterations.push(Vec::with_capacity(n));
        }
        if let Some(last) = iterations.last_mut() {
            last.push(p);
        }
    }
    if let Some(last) = iterations.last().filter(|l| l.len() != n) {
        return Err(corrupt(
            path,
            None,
            format!("the last iteration has {} of {n} vehicles", last.len()),
        ));
    }
    Ok(iterations)
}

/// The state at `positions` as the CPU backend evaluates it.
fn snapshot(
    scenario: &Scenario,
    backend: &mut CpuBackend,
    iteration: u32,
    cost: f64,
    positions: &[DVec2],
) -> Result<Snapshot> {
    let problem = &scenario.problem;
    let lattice: Vec<LatticePoint> = positions.iter().map(|&p| problem.grid.snap(p)).collect();
    let centroids = crate::backend::cell_integrals(backend, problem, &lattice)?
        .iter()
        .map(|v| v.centroid)
        .collect();
    Ok(Snapshot {
        iteration,
        cost,
        owners: backend.owners()?,
        positions: positions.to_vec(),
        centroids,
    })
}

/// Redraws the summary figures of the finished run in `dir` (see the module docs), in the
/// formats of its scenario's `[output] figures`.
pub fn redraw(dir: &Path) -> Result<()> {
    redraw_as(dir, None)
}

/// Redraws the summary figures of the finished run in `dir` in `formats`, or in its
/// scenario's `[output] figures` when `None`.
pub fn redraw_as(dir: &Path, formats: Option<&[FigureFormat]>) -> Result<()> {
    if !dir.is_dir() {
        return Err(Error::Read {
            path: dir.to_path_buf(),
            source: std::io::Error::new(std::io::ErrorKind::NotFound, "no such run folder"),
        });
    }
    let scenario = scenario::load(&dir.join("scenario.toml"))?;
    let summary_path = dir.join("summary.json");
    let summary: SummaryIn = serde_json::from_str(&read_text(&summary_path)?)
        .map_err(|e| corrupt(&summary_path, Some(e.line()), e.to_string()))?;
    let n = summary.vehicles.len();
    if n == 0 {
        return Err(corrupt(
            &summary_path,
            None,
            "the summary lists no vehicles",
        ));
    }
    let cost_path = dir.join("cost.csv");
    let costs = read_costs(&cost_path)?;
    let trajectory_path = dir.join("trajectory.csv");
    let iterations = read_trajectory(&trajectory_path, n)?;
    let expected = summary.iterations as usize + 1;
    if costs.len() != expected {
        return Err(corrupt(
            &cost_path,
            None,
            format!("{} iterations, the summary says {expected}", costs.len()),
        ));
    }
    if iterations.len() != expected {
        return Err(corrupt(
            &trajectory_path,
            None,
            format!(
                "{} iterations, the summary says {expected}",
                iterations.len()
            ),
        ));
    }
    let mut history = History::default();
    for (&(k, cost, max_step), positions) in costs.iter().zip(&iterations) {
        history.push(k, cost, max_step, positions);
    }
    let mut backend = CpuBackend::new(&scenario.problem, scenario.positions.len());
    let (first, last) = (costs[0], costs[costs.len() - 1]);
    let initial = snapshot(&scenario, &mut backend, first.0, first.1, &iterations[0])?;
    // The last state, as the run saw it: φ at t = iteration × dt.
    let dt = scenario.file.control.dt;
    backend.set_time(f64::from(last.0) * dt);
    let last = snapshot(
        &scenario,
        &mut backend,
        last.0,
        last.1,
        &iterations[iterations.len() - 1],
    )?;
    let output = &scenario.file.output;
    let renderer_at = |owners: &[u32], time: f64| {
        FrameRenderer::new(Backdrop::at_time(
            &scenario.problem,
            output.frame_size,
            output.colormap_scale,
            owners,
            time,
        ))
    };
    let renderer = renderer_at(&initial.owners, 0.0);
    let at_end = (!scenario.problem.density.is_static())
        .then(|| renderer_at(&last.owners, f64::from(last.iteration) * dt));
    figures::write_all(
        dir,
        formats.unwrap_or(&output.figures),
        output.cost_scale,
        &renderer,
        at_end.as_ref().unwrap_or(&renderer),
        &history,
        &initial,
        &last,
    )
}
