//! `covgrid bench`: time full iterations on a synthetic problem or on a scenario file.
//!
//! The synthetic problem is the unit square at `resolution`, a four-component Gaussian
//! mixture, and `vehicles` placed uniformly at random (seed 1), under Lloyd's law. A
//! scenario file brings its own grid, vehicles, density, cost, metric and law; frames are
//! never drawn. After `warmup` iterations, `iterations` iterations are timed one by one
//! (each ends with the per-vehicle sums and the next positions on the CPU, so GPU times
//! include the read-back; the update is the device's where `simulation::update_mode`
//! allows it, as in a run, and the report's `update` says which); iteration k sees
//! t = k·dt, as in a run. Where the device updates with more than one iteration per
//! submission (`iterations_per_submission`: `COVGRID_DEVICE_BATCH`, or `--batch`), the
//! iterations are timed a batch at a time (a batch ends at the end of the warm-up and of
//! the run), and each of its iterations counts as the batch's time over its iterations;
//! the stage times are the batch's means. The batches run as in a run's loop
//! (`simulation::Evaluations`), double-buffered where the backend runs ahead (the GPU):
//! each batch after the first is submitted from where the batch before leaves the
//! vehicles on the device, before that one is collected, so a batch's time is its share
//! of the device's throughput with the CPU's work overlapped. The report gives the median
//! and per-stage medians.
//!
//! With `--backend gpu` a software adapter (lavapipe) is refused unless `allow_software`
//! (`--allow-software`) or `WGPU_ADAPTER_NAME` names it, so that a machine without its GPU
//! driver does not silently benchmark a CPU rasterizer; the report names the adapter, its
//! driver and device type, and what one iteration moves between the CPU and the device
//! (`gpu::Traffic`: round trips, maps, uploads, bytes up and down, batches collected,
//! overlapped and discarded), each batch's counts its submission's and its collection's
//! (a timed batch may be submitted in the step before it), averaged over the timed
//! iterations.

use std::time::Instant;

use serde::Serialize;

use crate::backend::{self, Backend, BackendChoice, Start, Ticket};
use crate::gpu::Traffic;
use crate::problem::Quadrature;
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
    /// The GPU adapter (`--backend gpu` only, else null).
    pub gpu: Option<GpuInfo>,
    /// What one timed iteration moved between the CPU and the device, averaged over the
    /// timed iterations (`--backend gpu` only, else null).
    pub transfers_per_iteration: Option<Transfers>,
    /// Where the vehicles' update ran (`simulation::update_mode`): on the device, or on
    /// the CPU and why.
    pub update: crate::simulation::UpdateMode,
}

/// The adapter a GPU benchmark ran on.
#[derive(Debug, Clone, Serialize)]
pub struct GpuInfo {
    pub name: String,
    /// `Vulkan`, `Metal`, ...
    pub backend: String,
    /// `DiscreteGpu`, `IntegratedGpu`, `VirtualGpu`, `Cpu` (software), `Other`.
    pub device_type: String,
    /// Whether it is a software adapter (device type `Cpu` or `Other`).
    pub software: bool,
    /// The driver's name and version string as the adapter reports them.
    pub driver: String,
    pub driver_info: String,
    pub vendor: u32,
    pub device: u32,
    /// The stages' 64-bit arithmetic: `native` (u64/i64 and 64-bit atomics) or
    /// `emulated` (32-bit words; no adapter support, or `COVGRID_GPU_INT64=0`).
    pub int64: crate::gpu::pipelines::IntPath,
}

/// Per-iteration means of [`crate::gpu::Traffic`] over the timed iterations.
#[derive(Debug, Clone, Serialize)]
pub struct Transfers {
    /// Blocking waits on the device: submissions waited on plus buffers mapped.
    pub round_trips: f64,
    pub submissions_waited: f64,
    pub maps: f64,
    /// Fills of the persistent upload buffer (one per evaluation).
    pub uploads: f64,
    pub bytes_uploaded: f64,
    pub bytes_downloaded: f64,
    /// Batches collected (one map each; 1/k per iteration at k per submission).
    pub batches: f64,
    /// Batches submitted while the batch before was still to be collected (double
    /// buffering: the device ran batch b + 1 while the CPU waited for and replayed b).
    pub overlapped: f64,
    /// Batches discarded uncollected.
    pub discarded: f64,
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
/// `--backend gpu` takes any adapter here, software ones included (as the Python
/// package's `bench` does); `covgrid bench` calls [`run_checked`].
pub fn run(
    resolution: u32,
    vehicles: usize,
    iterations: u32,
    warmup: u32,
    choice: BackendChoice,
    cpu_twin: bool,
    progress: &mut dyn FnMut(u32),
) -> Result<BenchReport> {
    run_checked(
        resolution,
        vehicles,
        iterations,
        warmup,
        choice,
        cpu_twin,
        true,
        Quadrature::Centre,
        None,
        progress,
    )
}

/// [`run`], with `--backend gpu` refusing a software adapter (exit 3) unless
/// `allow_software` or `WGPU_ADAPTER_NAME` names one, the synthetic problem's
/// `[grid] quadrature` set to `quadrature` (`--quadrature`), and the device update's
/// iterations per submission `batch` (`--batch`; `None`: `COVGRID_DEVICE_BATCH` or the
/// default).
#[allow(clippy::too_many_arguments)]
pub fn run_checked(
    resolution: u32,
    vehicles: usize,
    iterations: u32,
    warmup: u32,
    choice: BackendChoice,
    cpu_twin: bool,
    allow_software: bool,
    quadrature: Quadrature,
    batch: Option<u32>,
    progress: &mut dyn FnMut(u32),
) -> Result<BenchReport> {
    let option = |field: &str, message: String| crate::Error::Invalid {
        path: "covgrid bench".into(),
        field: field.into(),
        location: None,
        message,
    };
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
    let mut s = s;
    s.file.grid.quadrature = quadrature;
    s.problem.quadrature = quadrature;
    time_scenario(
        &s,
        iterations,
        warmup,
        choice,
        cpu_twin,
        allow_software,
        batch,
        progress,
    )
}

/// Times `s` (its grid, vehicles, density, cost, metric and law; no frames): `warmup`
/// untimed iterations, then `iterations` timed ones, on `choice` (`cpu_twin`,
/// `allow_software` and `batch` as in [`run_checked`]), calling `progress` after each.
#[allow(clippy::too_many_arguments)]
pub fn time_scenario(
    s: &Scenario,
    iterations: u32,
    warmup: u32,
    choice: BackendChoice,
    cpu_twin: bool,
    allow_software: bool,
    batch: Option<u32>,
    progress: &mut dyn FnMut(u32),
) -> Result<BenchReport> {
    if batch == Some(0) {
        return Err(crate::Error::Invalid {
            path: "covgrid bench".into(),
            field: "--batch".into(),
            location: None,
            message: "must be at least 1".into(),
        });
    }
    if iterations == 0 {
        return Err(crate::Error::Invalid {
            path: "covgrid bench".into(),
            field: "--iterations".into(),
            location: None,
            message: "must be at least 1".into(),
        });
    }
    let vehicles = s.positions.len();
    let grid = s.problem.grid;
    let total = warmup.saturating_add(iterations);
    let mut lp = Loop {
        s,
        warmup,
        total,
        batch,
        positions: s.positions.clone(),
        mode: None,
        times: Vec::new(),
        stages: Vec::new(),
        next: None,
        traffic: Vec::new(),
        progress,
    };
    let (gpu, transfers, name, state) = match choice {
        // The exact stage is the same code after either backend; it is timed on the CPU.
        BackendChoice::Gpu if s.problem.quadrature == Quadrature::Exact => {
            return Err(crate::Error::Invalid {
                path: "covgrid bench".into(),
                field: "--quadrature".into(),
                location: None,
                message: "\"exact\" is timed with --backend cpu only (the stage after the backend is the same code on both)".into(),
            });
        }
        // The GPU backend with its passes timed by timestamp queries where it can.
        BackendChoice::Gpu => {
            let mut gpu = crate::gpu::GpuBackend::new(&s.problem, vehicles, !allow_software)
                .map_err(|e| match e {
                    crate::Error::NoAdapter(why) if !allow_software => crate::Error::NoAdapter(
                        format!("{why} (a software adapter is slower than the CPU backend; --allow-software or WGPU_ADAPTER_NAME=<name> benchmarks it anyway)"),
                    ),
                    e => e,
                })?;
            gpu.enable_timestamps();
            let info = gpu.adapter_info();
            let mut k = 0;
            while k < total {
                k += lp.step(&mut gpu, k)?;
            }
            lp.discard(&mut gpu);
            // The traffic of the timed batches (a batch lies wholly in the warm-up or
            // after it; its submission may be made in the step before).
            let traffic: Vec<crate::gpu::Traffic> = lp
                .traffic
                .iter()
                .filter(|(first, _)| *first >= warmup)
                .map(|(_, t)| *t)
                .collect();
            let mean = |f: fn(&crate::gpu::Traffic) -> u64| {
                traffic.iter().map(|t| f(t) as f64).sum::<f64>() / f64::from(iterations)
            };
            let transfers = Transfers {
                round_trips: mean(crate::gpu::Traffic::round_trips),
                submissions_waited: mean(|t| t.submissions_waited),
                maps: mean(|t| t.maps),
                uploads: mean(|t| t.uploads),
                bytes_uploaded: mean(|t| t.bytes_uploaded),
                bytes_downloaded: mean(|t| t.bytes_downloaded),
                batches: mean(|t| t.batches),
                overlapped: mean(|t| t.overlapped),
                discarded: mean(|t| t.discarded),
            };
            let gpu_info = GpuInfo {
                name: info.name.clone(),
                backend: format!("{:?}", info.backend),
                device_type: format!("{:?}", info.device_type),
                software: !crate::gpu::device::is_hardware(&info),
                driver: info.driver.clone(),
                driver_info: info.driver_info.clone(),
                vendor: info.vendor,
                device: info.device,
                int64: gpu.int_path(),
            };
            let state = gpu.state_bytes(grid.cells(), vehicles);
            (Some(gpu_info), Some(transfers), gpu.name(), state)
        }
        _ => {
            let mut backend: Box<dyn Backend> = match choice {
                // The shaders' CPU twins instead of the CPU backend's fast path.
                BackendChoice::Cpu if cpu_twin => {
                    let twin = Box::new(crate::cpu::CpuBackend::twin(&s.problem));
                    match s.problem.quadrature {
                        Quadrature::Centre => twin,
                        Quadrature::Exact => {
                            Box::new(crate::exact::ExactBackend::new(twin, &s.problem)?)
                        }
                    }
                }
                _ => backend::create(choice, &s.problem, vehicles)?.0,
            };
            let mut k = 0;
            while k < total {
                k += lp.step(backend.as_mut(), k)?;
            }
            lp.discard(backend.as_mut());
            let state = backend.state_bytes(grid.cells(), vehicles);
            (None, None, backend.name(), state)
        }
    };
    let update = lp.mode.clone().expect("at least one iteration ran");
    let (times, stages) = (lp.times, lp.stages);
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
    let med = median(times.clone());
    let (grid_bytes, vehicle_bytes) = state;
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
        gpu,
        transfers_per_iteration: transfers,
        update,
    })
}

/// The timed loop, one iteration or one batch on the device at a time, shared by the GPU
/// backend (whose traffic is counted around each) and the others.
struct Loop<'a> {
    s: &'a Scenario,
    warmup: u32,
    /// Warm-up and timed iterations.
    total: u32,
    /// `--batch`: the device update's iterations per submission.
    batch: Option<u32>,
    positions: Vec<glam::DVec2>,
    /// Where the update runs, chosen at the first iteration (`simulation::update_mode`).
    mode: Option<crate::simulation::UpdateMode>,
    times: Vec<f64>,
    stages: Vec<Vec<(&'static str, f64)>>,
    /// The batch submitted ahead (from where the current one leaves the vehicles): its
    /// ticket, first iteration, iterations and the traffic of its submission.
    next: Option<(Ticket, u32, u32, Traffic)>,
    /// Per batch (or iteration one at a time) done: its first iteration and the traffic of
    /// its submission and collection (`Backend::traffic`; zero on the CPU).
    traffic: Vec<(u32, Traffic)>,
    progress: &'a mut dyn FnMut(u32),
}

impl Loop<'_> {
    /// Iteration `k` (warm-up ones first) at t = k·dt, or under a device update with
    /// batches the iterations from `k` to the end of the batch (which ends at the end of
    /// the warm-up and of the run): evaluate, update, and time them when past the
    /// warm-up. Returns the iterations done. On a backend that runs ahead
    /// (`Backend::runs_ahead`), the batch after this one is submitted from where this one
    /// leaves the vehicles before this one is collected, as in a run
    /// (`simulation::Evaluations`), so a step's time is its share of the device's
    /// throughput with the CPU's work overlapped.
    fn step(&mut self, backend: &mut dyn Backend, k: u32) -> Result<u32> {
        let grid = self.s.problem.grid;
        let lattice: Vec<_> = self.positions.iter().map(|&p| grid.snap(p)).collect();
        if self.mode.is_none() {
            let mode = crate::simulation::update_mode(self.s, backend)?;
            self.mode = Some(match self.batch {
                Some(b) => mode.with_batch(b, self.s.positions.len()),
                None => mode,
            });
        }
        let mode = self.mode.clone().expect("chosen above");
        let meter = |b: &dyn Backend| b.traffic().unwrap_or_default();
        let start = Instant::now();
        let (done, traffic) = match mode {
            crate::simulation::UpdateMode::Device {
                law,
                iterations_per_submission: b,
            } if b > 1 => {
                // Only each slot's status comes back, and the positions the last moved to.
                let plan = |first: u32| {
                    let end = if first < self.warmup {
                        self.warmup
                    } else {
                        self.total
                    };
                    let count = b.min(end - first);
                    let dt = self.s.file.control.dt;
                    let times: Vec<f64> =
                        (first..first + count).map(|j| f64::from(j) * dt).collect();
                    (count, times, vec![false; count as usize])
                };
                let (ticket, count, submitted) = match self.next.take() {
                    Some((ticket, first, count, traffic)) if first == k => (ticket, count, traffic),
                    stale => {
                        if let Some((ticket, ..)) = stale {
                            backend.discard_batch(ticket);
                        }
                        let before = meter(&*backend);
                        let (count, times, full) = plan(k);
                        let ticket =
                            backend.submit_batch(Start::Lattice(&lattice), law, &times, &full)?;
                        (ticket, count, meter(&*backend).since(&before))
                    }
                };
                let after = k + count;
                if backend.runs_ahead() && after < self.total {
                    let before = meter(&*backend);
                    let (c, times, full) = plan(after);
                    let t = backend.submit_batch(Start::After(ticket.id()), law, &times, &full)?;
                    self.next = Some((t, after, c, meter(&*backend).since(&before)));
                }
                let before = meter(&*backend);
                let batch = backend.collect_batch(ticket, &lattice);
                let collected = meter(&*backend).since(&before);
                let batch = crate::backend::integral_slots(&self.s.problem, batch?)?;
                for slot in batch.slots {
                    slot?;
                }
                self.positions = batch.next.iter().map(|&l| grid.to_world(l)).collect();
                (count, submitted + collected)
            }
            _ => {
                let before = meter(&*backend);
                let (sums, moved) =
                    crate::simulation::evaluate_iteration(self.s, backend, &lattice, k, &mode)?;
                self.positions = match moved {
                    Some(m) => m.lattice.iter().map(|&l| grid.to_world(l)).collect(),
                    None => crate::simulation::update(self.s, &self.positions, &sums).0,
                };
                (1, meter(&*backend).since(&before))
            }
        };
        let ms = start.elapsed().as_secs_f64() * 1e3 / f64::from(done);
        self.traffic.push((k, traffic));
        for j in k..k + done {
            if j >= self.warmup {
                self.times.push(ms);
                self.stages.push(backend.stage_times());
            }
            (self.progress)(j + 1);
        }
        Ok(done)
    }

    /// Drops a batch still submitted ahead (none after the last step: the last batch
    /// submits none).
    fn discard(&mut self, backend: &mut dyn Backend) {
        if let Some((ticket, ..)) = self.next.take() {
            backend.discard_batch(ticket);
        }
    }
}
