//! A sweep's own files in `OUT`: the plan (`sweep.json`), the results table
//! (`results.csv`, rebuilt from the run folders) and its plot (`sweep.png`).

use std::path::{Path, PathBuf};

use glam::DVec2;
use serde::{Deserialize, Serialize};

use super::plan::{number, scenario_hash, Sweep};
use crate::error::{Error, Result};
use crate::render::figures;
use crate::render::options::FigureFormat;
use crate::render::palette;
use crate::render::plot::{self, Canvas};
use crate::render::scene::{Anchor, Coords, Item, Scene};

/// `OUT/sweep.json`: what `covgrid collect` needs to rebuild the table without the sweep
/// file.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Plan {
    /// The sweep file, as given.
    pub sweep: PathBuf,
    pub axes: Vec<PlanAxis>,
    pub runs: Vec<PlanRun>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct PlanAxis {
    pub key: String,
    pub numeric: bool,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct PlanRun {
    pub id: String,
    pub hash: String,
    /// The run's values as `results.csv` writes them.
    pub values: Vec<String>,
    /// The same values as numbers, where they are.
    pub numbers: Vec<Option<f64>>,
}

impl Plan {
    pub fn of(sweep: &Sweep) -> Plan {
        Plan {
            sweep: sweep.path.clone(),
            axes: sweep
                .axes
                .iter()
                .map(|a| PlanAxis {
                    key: a.key.clone(),
                    numeric: a.numeric(),
                })
                .collect(),
            runs: sweep
                .runs
                .iter()
                .map(|r| {
                    let combo = r.values.clone();
                    PlanRun {
                        id: r.id.clone(),
                        hash: r.hash.clone(),
                        values: combo,
                        numbers: sweep
                            .axes
                            .iter()
                            .zip(&r.values)
                            .map(|(a, v)| {
                                a.values
                                    .iter()
                                    .find(|x| super::plan::cell_text(x) == *v)
                                    .and_then(number)
                            })
                            .collect(),
                    }
                })
                .collect(),
        }
    }
}

fn write_error(path: &Path) -> impl Fn(std::io::Error) -> Error + '_ {
    move |source| Error::Write {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes `bytes` to `path` through a temporary name unique to this process, renamed into
/// place: readers (and other shards writing the same file) never see half a file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let name = path
        .file_name()
        .map_or("out".into(), |n| n.to_string_lossy());
    let tmp = path.with_file_name(format!(".{name}.{}.partial", std::process::id()));
    std::fs::write(&tmp, bytes).map_err(write_error(&tmp))?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        write_error(path)(e)
    })
}

/// Writes `OUT/sweep.json`.
pub fn write_plan(out: &Path, plan: &Plan) -> Result<()> {
    let mut text = serde_json::to_string_pretty(plan).expect("plan serializes");
    text.push('\n');
    write_atomic(&out.join("sweep.json"), text.as_bytes())
}

/// Reads `OUT/sweep.json`.
pub fn read_plan(out: &Path) -> Result<Plan> {
    let path = out.join("sweep.json");
    let text = std::fs::read_to_string(&path).map_err(|source| Error::Read {
        path: path.clone(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|e| Error::Corrupt {
        path,
        line: Some(e.line()),
        message: e.to_string(),
    })
}

/// The folder of run `id`.
pub fn run_dir(out: &Path, id: &str) -> PathBuf {
    out.join("runs").join(id)
}

/// The summary of run `id` when its folder holds a finished run of the scenario with hash
/// `hash` (`summary.json` present, `scenario.toml` hashing to `hash`); `None` otherwise.
pub fn finished(out: &Path, id: &str, hash: &str) -> Result<Option<serde_json::Value>> {
    let dir = run_dir(out, id);
    let summary = dir.join("summary.json");
    let Ok(text) = std::fs::read_to_string(&summary) else {
        return Ok(None);
    };
    match std::fs::read_to_string(dir.join("scenario.toml")) {
        Ok(s) if scenario_hash(&s) == hash => {}
        _ => return Ok(None),
    }
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|e| Error::Corrupt {
            path: summary,
            line: Some(e.line()),
            message: e.to_string(),
        })
}

/// A CSV field, quoted when it holds a comma, a quote, a line break or edge spaces.
fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) || s.trim() != s {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// What [`collect`] found.
#[derive(Debug, Clone)]
pub struct Collected {
    pub total: usize,
    /// Runs with a row in `results.csv`.
    pub rows: usize,
    /// Ids of the runs without a finished folder, in run order.
    pub missing: Vec<String>,
    /// Ids of the runs that ended interrupted (they have rows, and are run again on resume).
    pub interrupted: Vec<String>,
    pub csv: PathBuf,
    /// The plot (`sweep.png`, or the first of the runs' `[output] figures` formats), when
    /// a row was there to draw.
    pub plot: Option<PathBuf>,
}

/// One finished run's row.
struct Row {
    run: usize,
    final_cost: f64,
}

/// Rebuilds `OUT/results.csv` and `OUT/sweep.png` from `OUT/sweep.json` and the run
/// folders: a row per finished run, in run order. The plot is written in the formats of
/// the first finished run's `[output] figures` (`sweep.svg`, `sweep.pdf` too, or instead).
pub fn collect(out: &Path) -> Result<Collected> {
    let plan = read_plan(out)?;
    let mut rows = Vec::new();
    let mut missing = Vec::new();
    let mut interrupted = Vec::new();
    let mut lines = Vec::new();
    for (i, run) in plan.runs.iter().enumerate() {
        let Some(summary) = finished(out, &run.id, &run.hash)? else {
            missing.push(run.id.clone());
            continue;
        };
        let path = run_dir(out, &run.id).join("summary.json");
        let field = |key: &str| {
            summary.get(key).cloned().ok_or_else(|| Error::Corrupt {
                path: path.clone(),
                line: None,
                message: format!("no `{key}`"),
            })
        };
        let text = |v: serde_json::Value| match v {
            serde_json::Value::String(s) => s,
            other => other.to_string(),
        };
        let final_cost = field("final_cost")?;
        let stopped = text(field("stopped")?);
        if stopped == "interrupted" {
            interrupted.push(run.id.clone());
        }
        let mut cells = vec![run.id.clone()];
        cells.extend(run.values.iter().cloned());
        cells.push(text(field("iterations")?));
        cells.push(text(field("converged")?));
        cells.push(text(final_cost.clone()));
        cells.push(text(field("seconds")?));
        cells.push(text(field("backend")?));
        lines.push((cells, stopped));
        rows.push(Row {
            run: i,
            final_cost: final_cost.as_f64().unwrap_or(f64::NAN),
        });
    }
    let with_stopped = !interrupted.is_empty();
    let mut header = vec!["run".to_string()];
    header.extend(plan.axes.iter().map(|a| a.key.clone()));
    header.extend(
        [
            "iterations",
            "converged",
            "final_cost",
            "seconds",
            "backend",
        ]
        .map(String::from),
    );
    if with_stopped {
        header.push("stopped".into());
    }
    let mut csv = String::new();
    let mut line = |cells: &[String]| {
        let fields: Vec<String> = cells.iter().map(|c| csv_field(c)).collect();
        csv.push_str(&fields.join(","));
        csv.push('\n');
    };
    line(&header);
    for (mut cells, stopped) in lines {
        if with_stopped {
            cells.push(stopped);
        }
        line(&cells);
    }
    let csv_path = out.join("results.csv");
    write_atomic(&csv_path, csv.as_bytes())?;
    let formats = match rows.first() {
        Some(row) => figure_formats(&run_dir(out, &plan.runs[row.run].id)),
        None => vec![FigureFormat::Png],
    };
    let plot_path = |f: FigureFormat| out.join(format!("sweep.{}", f.extension()));
    let plot = if rows.is_empty() {
        for f in FigureFormat::ALL {
            let _ = std::fs::remove_file(plot_path(f));
        }
        None
    } else {
        let scene = sweep_plot(&plan, &rows, 800);
        for &f in &formats {
            let path = plot_path(f);
            let bytes = figures::encode(&scene, f).map_err(|message| Error::Write {
                path: path.clone(),
                source: std::io::Error::other(message),
            })?;
            write_atomic(&path, &bytes)?;
        }
        formats.first().map(|&f| plot_path(f))
    };
    Ok(Collected {
        total: plan.runs.len(),
        rows: rows.len(),
        missing,
        interrupted,
        csv: csv_path,
        plot,
    })
}

/// The `[output] figures` formats of the run in `dir`, read from its `scenario.toml`
/// (PNG when the file or the key is missing or unreadable: the table is what matters).
fn figure_formats(dir: &Path) -> Vec<FigureFormat> {
    #[derive(Deserialize)]
    struct File {
        output: Option<Output>,
    }
    #[derive(Deserialize)]
    struct Output {
        figures: Option<Vec<FigureFormat>>,
    }
    std::fs::read_to_string(dir.join("scenario.toml"))
        .ok()
        .and_then(|t| toml::from_str::<File>(&t).ok())
        .and_then(|f| f.output?.figures)
        .unwrap_or_else(|| vec![FigureFormat::Png])
}

/// Whether axis `key` is a seed (its last part is `seed`).
fn is_seed(key: &str) -> bool {
    key.rsplit('.').next() == Some("seed")
}

/// Which axes `sweep.png` uses: (x, series), as axis indices.
fn plot_axes(plan: &Plan) -> (Option<usize>, Option<usize>) {
    let axes = &plan.axes;
    let x = axes
        .iter()
        .position(|a| a.numeric && !is_seed(&a.key))
        .or_else(|| axes.iter().position(|a| a.numeric))
        .or(if axes.is_empty() { None } else { Some(0) });
    let series = axes
        .iter()
        .enumerate()
        .position(|(i, a)| Some(i) != x && !is_seed(&a.key));
    (x, series)
}

/// `sweep.png`: final cost against the x axis, a line per value of the series axis, the
/// mean of the runs at each point and their min–max band (over the seeds and the axes not
/// drawn).
fn sweep_plot(plan: &Plan, rows: &[Row], width: u32) -> Scene {
    let height = (f64::from(width) * 0.62).round() as u32;
    let mut c = Canvas::new(width, height);
    let (x_axis, series_axis) = plot_axes(plan);
    // A run's x: its number on a numeric axis, else the position of its value.
    let categories: Vec<String> = match x_axis {
        Some(i) if !plan.axes[i].numeric => {
            let mut seen: Vec<String> = Vec::new();
            for r in &plan.runs {
                if !seen.contains(&r.values[i]) {
                    seen.push(r.values[i].clone());
                }
            }
            seen
        }
        _ => Vec::new(),
    };
    let x_of = |run: usize| -> f64 {
        let r = &plan.runs[run];
        match x_axis {
            None => run as f64,
            Some(i) if plan.axes[i].numeric => r.numbers[i].unwrap_or(f64::NAN),
            Some(i) => categories
                .iter()
                .position(|c| *c == r.values[i])
                .unwrap_or(0) as f64,
        }
    };
    let mut series: Vec<String> = Vec::new();
    if let Some(s) = series_axis {
        for r in &plan.runs {
            if !series.contains(&r.values[s]) {
                series.push(r.values[s].clone());
            }
        }
    } else {
        series.push(String::new());
    }
    // (series, x) -> costs
    let mut groups: Vec<Vec<(f64, Vec<f64>)>> = vec![Vec::new(); series.len()];
    for row in rows.iter().filter(|r| r.final_cost.is_finite()) {
        let s = series_axis.map_or(0, |s| {
            series
                .iter()
                .position(|v| *v == plan.runs[row.run].values[s])
                .unwrap_or(0)
        });
        let x = x_of(row.run);
        match groups[s].iter_mut().find(|(gx, _)| *gx == x) {
            Some((_, costs)) => costs.push(row.final_cost),
            None => groups[s].push((x, vec![row.final_cost])),
        }
    }
    for g in &mut groups {
        g.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    let all = groups.iter().flatten();
    let (mut x_lo, mut x_hi, mut y_lo, mut y_hi) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (x, costs) in all {
        x_lo = x_lo.min(*x);
        x_hi = x_hi.max(*x);
        for &c in costs {
            y_lo = y_lo.min(c);
            y_hi = y_hi.max(c);
        }
    }
    if !(x_lo.is_finite() && x_hi.is_finite()) {
        (x_lo, x_hi) = (0.0, 1.0);
    }
    if !(y_lo.is_finite() && y_hi.is_finite()) {
        (y_lo, y_hi) = (0.0, 1.0);
    }
    let xpad = ((x_hi - x_lo) * 0.05).max(0.5 * (x_hi - x_lo == 0.0) as u8 as f64);
    (x_lo, x_hi) = (x_lo - xpad, x_hi + xpad);
    let pad = ((y_hi - y_lo) * 0.08).max(y_hi.abs().max(1e-300) * 1e-3);
    (y_lo, y_hi) = (y_lo - pad, y_hi + pad);
    let (y_ticks, y_step) = plot::ticks(y_lo, y_hi, 6, 0.0);
    let (x_ticks, x_step) = if categories.is_empty() {
        plot::ticks(x_lo, x_hi, 6, 0.0)
    } else {
        ((0..categories.len()).map(|k| k as f64).collect(), 1.0)
    };
    let y_largest = y_lo.abs().max(y_hi.abs());
    let y_labels: Vec<String> = y_ticks
        .iter()
        .map(|&v| plot::tick_label(v, y_step, y_largest))
        .collect();
    let x_labels: Vec<String> = if categories.is_empty() {
        x_ticks
            .iter()
            .map(|&v| plot::tick_label(v, x_step, x_lo.abs().max(x_hi.abs())))
            .collect()
    } else {
        categories.clone()
    };
    let (th, gap) = (c.th, c.gap);
    let widest = y_labels
        .iter()
        .map(|l| c.text_width(l))
        .fold(0.0f32, f32::max);
    let (left, right) = (
        (widest + 3.0 * gap).round(),
        (width as f32 - 4.0 * gap).round(),
    );
    let (top, bottom) = (
        (th + 3.0 * gap).round(),
        (height as f32 - 2.0 * th - 4.0 * gap).round(),
    );
    let px = |x: f64| left + ((x - x_lo) / (x_hi - x_lo)) as f32 * (right - left);
    let py = |y: f64| bottom - ((y - y_lo) / (y_hi - y_lo)) as f32 * (bottom - top);
    let y_marks: Vec<(f32, String)> = y_ticks.iter().map(|&v| py(v)).zip(y_labels).collect();
    c.y_ticks(left, right, &y_marks, false);
    let xs: Vec<f32> = x_ticks.iter().map(|&v| px(v)).collect();
    c.x_grid(top, bottom, &xs, false);
    c.x_labels(
        bottom + gap,
        &xs.iter().copied().zip(x_labels).collect::<Vec<_>>(),
    );
    for (s, g) in groups.iter().enumerate() {
        let colour = palette::VEHICLE[s % palette::VEHICLE.len()];
        let stats: Vec<(f64, f64, f64, f64)> = g
            .iter()
            .map(|(x, c)| {
                let mean = c.iter().sum::<f64>() / c.len() as f64;
                let lo = c.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = c.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                (*x, mean, lo, hi)
            })
            .collect();
        if stats.iter().any(|&(_, _, lo, hi)| hi > lo) {
            let point = |x: f64, y: f64| DVec2::new(f64::from(px(x)), f64::from(py(y)));
            let band: Vec<DVec2> = stats
                .iter()
                .map(|&(x, _, _, hi)| point(x, hi))
                .chain(stats.iter().rev().map(|&(x, _, lo, _)| point(x, lo)))
                .collect();
            c.scene.push(Item::Fill {
                coords: Coords::Pixel,
                parts: vec![band],
                rgb: colour,
                alpha: 56.0 / 255.0,
                id: None,
            });
        }
        let points: Vec<(f32, f32)> = stats.iter().map(|&(x, m, _, _)| (px(x), py(m))).collect();
        c.polyline(&points, colour, 2.0 * c.line);
        for &p in &points {
            c.square(p, 3.0 * c.ui, colour);
        }
        if let Some(a) = series_axis {
            let text = format!("{} = {}", plan.axes[a].key, series[s]);
            let y = top + gap + (th + gap) * s as f32;
            c.scene.push(Item::Rect {
                x0: left + 2.0 * gap,
                y0: y,
                x1: left + 2.0 * gap + th,
                y1: y + th,
                rgb: colour,
                alpha: 1.0,
            });
            c.text(left + 3.0 * gap + th, y, Anchor::Start, &text);
        }
    }
    c.segment((left, bottom), (right, bottom), palette::INK);
    c.segment((left, top), (left, bottom), palette::INK);
    let x_title = match x_axis {
        Some(i) => plan.axes[i].key.clone(),
        None => "run".into(),
    };
    let seed = plan.axes.iter().find(|a| is_seed(&a.key));
    let title = match seed {
        Some(a) => format!("final cost (mean, min-max over {})", a.key),
        None => "final cost".into(),
    };
    c.text(left, gap, Anchor::Start, &title);
    c.text(
        (left + right) / 2.0,
        height as f32 - th - gap,
        Anchor::Middle,
        &x_title,
    );
    c.scene
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_quoting() {
        assert_eq!(csv_field("lloyd"), "lloyd");
        assert_eq!(csv_field("[0.1, 0.2]"), "\"[0.1, 0.2]\"");
        assert_eq!(csv_field("a\"b"), "\"a\"\"b\"");
        assert_eq!(csv_field("cpu (spans)"), "cpu (spans)");
    }
}
