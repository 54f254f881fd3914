//! `covgrid bench`: time full iterations on a synthetic problem or on a scenario file.
//!
//! The synthetic problem is the unit square at `resolution`, a four-component Gaussian
//! mixture, and `vehicles` placed uniformly at random (seed 1), under Lloyd's law. A
//! scenario file brings its own grid, vehicles, density, cost, metric and law; frames are
//! never drawn. After `warmup` iterations, `iterations` iterations are timed one by one
//! (each ends with the per-vehicle sums on the CPU, so GPU times include the read-back);
//! iteration k sees t = k·dt, as in a run. The report gives the median and per-stage
//! medians.

use std::time::Instant;

use serde::Serialize;

use crate::backend::{self, BackendChoice};
use crate::scenario::{self, Scenario};
use crate::Result;

/// What `covgrid bench --json` prints.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    /// The scenario's name (`bench` for the synthetic problem).
    pub scenario: String,
    /// Cells along the grid's longer side, and the grid's width and height in cells.
    pub resolution: u32,
    pub width: u32,
    pub height: u32,
    pub vehicles: usize,
    pub iterations: u32,
    pub backend: String,
    pub adapter: String,
    pub cells: usize,
    pub ms_per_iteration_median: f64,
    pub ms_per_iteration_min: f64,
    pub ns_per_cell: f64,
    /// Median milliseconds per stage, where the backend reports stages.
    pub stages_ms_median: Vec<(String, f64)>,
    /// Peak resident memory of this process, MiB (Linux), and the bytes the backend holds
    /// from one iteration to the next per cell and per vehicle (`Backend::state_bytes`).
    pub peak_rss_mib: Option<f64>,
    pub bytes_per_cell: f64,
    pub bytes_per_vehicle: f64,
}

/// The benchmark scenario.
pub fn bench_scenario(resolution: u32, vehicles: usize) -> Result<Scenario> {
    let text = format!(
        r#"name = "bench"
[domain]
boundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
[grid]
resolution = {resolution}
max_memory_mb = 65536
[density]
kind = "gaussian"
components = [
  {{ center = [0.25, 0.3], sigma = 0.12, weight = 1.0 }},
  {{ center = [0.7, 0.25], sigma = 0.2, weight = 0.6 }},
  {{ center = [0.6, 0.75], sigma = 0.15, weight = 0.8 }},
  {{ center = [0.2, 0.8], sigma = 0.3, weight = 0.4 }},
]
[vehicles]
count = {vehicles}
seed = 1
[control]
tolerance = 0.0
"#
    );
    scenario::parse(&text, std::path::Path::new("<bench>"))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    v[v.len() / 2]
}

/// Peak resident set size of this process in MiB (Linux `VmHWM`).
pub fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// Runs the benchmark (`cpu_twin`: the CPU backend runs its shader twins, not its fast path),
/// calling `progress` with the number of iterations done, warm-up included, after each.
pub fn run(
    resolution: u32,
    vehicles: usize,
    iterations: u32,
    warmup: u32,
    choice: BackendChoice,
    cpu_twin: bool,
    progress: &mut dyn FnMut(u32),
) -> Result<BenchReport> {
    let option = |field: &str, message: String| crate::Error::Invalid {
        path: "covgrid bench".into(),
        field: field.into(),
        location: None,
        message,
    };
    if iterations == 0 {
        return Err(option("--iterations", "must be at least 1".into()));
    }
    if u32::try_from(vehicles).is_err() {
        return Err(option(
            "--vehicles",
            format!("must be at most {}, got {vehicles}", u32::MAX),
        ));
    }
    // The scenario's checks, reported against the options that set the fields.
    let s = bench_scenario(resolution, vehicles).map_err(|e| match e {
        crate::Error::Invalid { field, message, .. } if field == "grid.resolution" => {
            option("--resolution", message)
        }
        crate::Error::Invalid { field, message, .. } if field == "vehicles.count" => option(
            "--vehicles",
            message.replace("grid.resolution", "--resolution"),
        ),
        e => e,
    })?;
    time_scenario(&s, iterations, warmup, choice, cpu_twin, progress)
}

/// Times `s` (its grid, vehicles, density, cost, metric and law; no frames): `warmup`
/// untimed iterations, then `iterations` timed ones, on `choice` (`cpu_twin` as in
/// [`run`]), calling `progress` after each.
pub fn time_scenario(
    s: &Scenario,
    iterations: u32,
    warmup: u32,
    choice: BackendChoice,
    cpu_twin: bool,
    progress: &mut dyn FnMut(u32),
) -> Result<BenchReport> {
    if iterations == 0 {
        return Err(crate::Error::Invalid {
            path: "covgrid bench".into(),
            field: "--iterations".into(),
            location: None,
            message: "must be at least 1".into(),
        });
    }
    let vehicles = s.positions.len();
    let dt = s.file.control.dt;
    let grid = s.problem.grid;
    let mut backend: Box<dyn crate::backend::Backend> = match choice {
        // The GPU backend with its passes timed by timestamp queries where it can.
        BackendChoice::Gpu => {
            let mut gpu = crate::gpu::GpuBackend::new(&s.problem, vehicles, false)?;
            gpu.enable_timestamps();
            Box::new(gpu)
        }
        // The shaders' CPU twins instead of the CPU backend's fast path.
        BackendChoice::Cpu if cpu_twin => Box::new(crate::cpu::CpuBackend::twin(&s.problem)),
        _ => backend::create(choice, &s.problem, vehicles)?.0,
    };
    let mut positions = s.positions.clone();
    let mut times = Vec::new();
    let mut stages: Vec<Vec<(&'static str, f64)>> = Vec::new();
    for k in 0..warmup.saturating_add(iterations) {
        let lattice: Vec<_> = positions.iter().map(|&p| grid.snap(p)).collect();
        let start = Instant::now();
        backend.set_time(f64::from(k) * dt);
        let sums = backend::cell_integrals(backend.as_mut(), &s.problem, &lattice)?;
        positions = crate::simulation::update(s, &positions, &sums).0;
        let ms = start.elapsed().as_secs_f64() * 1e3;
        if k >= warmup {
            times.push(ms);
            stages.push(backend.stage_times());
        }
        progress(k + 1);
    }
    let names: Vec<&'static str> = stages
        .first()
        .map(|s| s.iter().map(|(n, _)| *n).collect())
        .unwrap_or_default();
    let stages_ms_median = names
        .iter()
        .enumerate()
        .map(|(k, n)| {
            (
                n.to_string(),
                median(stages.iter().map(|s| s[k].1).collect()),
            )
        })
        .collect();
    let name = backend.name();
    let med = median(times.clone());
    let (grid_bytes, vehicle_bytes) = backend.state_bytes(grid.cells(), vehicles);
    Ok(BenchReport {
        scenario: s.file.name.clone(),
        resolution: grid.width.max(grid.height),
        width: grid.width,
        height: grid.height,
        vehicles,
        iterations,
        backend: if name.starts_with("gpu") {
            "gpu".into()
        } else {
            "cpu".into()
        },
        adapter: name,
        cells: grid.cells(),
        ms_per_iteration_median: med,
        ms_per_iteration_min: times.iter().copied().fold(f64::INFINITY, f64::min),
        ns_per_cell: med * 1e6 / grid.cells() as f64,
        stages_ms_median,
        peak_rss_mib: peak_rss_mib(),
        bytes_per_cell: grid_bytes as f64 / grid.cells() as f64,
        bytes_per_vehicle: vehicle_bytes as f64 / vehicles.max(1) as f64,
    })
}
