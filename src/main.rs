//! The `covgrid` command line.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;

use anyhow::Context;
use clap::{Parser, Subcommand};

use covgrid::backend::{self, Backend, BackendChoice};
use covgrid::scenario::{self, Scenario};
use covgrid::simulation::{IterationState, Need, Observer, Stopped};

/// `print!` to stdout that ends the program quietly when stdout is closed (as in
/// `covgrid bench | head -1`) instead of panicking.
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write;
        if let Err(e) = write!(std::io::stdout(), $($arg)*) {
            if e.kind() == std::io::ErrorKind::BrokenPipe {
                std::process::exit(0);
            }
            return Err(e.into());
        }
    }};
}

/// `println!` likewise.
macro_rules! outln {
    ($($arg:tt)*) => {{
        out!($($arg)*);
        out!("\n");
    }};
}

/// Coverage control for mobile sensing networks on a density grid (GPU or CPU).
#[derive(Parser)]
#[command(version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario (the built-in seed Fig. 2 scenario when none is given).
    Run {
        /// Scenario file (TOML).
        scenario: Option<PathBuf>,
        /// Output folder (default: covgrid-out/<name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Which backend computes the iterations.
        #[arg(long, value_enum, default_value = "auto")]
        backend: BackendChoice,
        /// CPU threads, 1 to 1024 (default: all cores); results do not depend on it.
        #[arg(long, value_parser = threads_parser())]
        threads: Option<usize>,
        /// Print nothing but errors.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Redraw the summary figures (paths, initial, final, cost, density) of a finished run
    /// from its output folder, without running it again.
    Render {
        /// The run's output folder (it holds scenario.toml, summary.json, cost.csv and
        /// trajectory.csv).
        dir: PathBuf,
        /// The figures' formats, comma-separated: png, svg, pdf (default: the scenario's
        /// `[output] figures`).
        #[arg(long, value_delimiter = ',', value_parser = figure_format)]
        format: Vec<covgrid::render::options::FigureFormat>,
    },
    /// Validate a scenario and print it with defaults filled in.
    Check {
        /// Scenario file (TOML).
        scenario: PathBuf,
    },
    /// Time iterations on a scenario file (frames off), or on a synthetic problem (unit
    /// square, Gaussian mixture, random vehicles) without one.
    Bench {
        /// Scenario file (TOML): its grid, vehicles, density, cost, metric and law.
        scenario: Option<PathBuf>,
        /// Cells along each side (synthetic problem).
        #[arg(long, default_value_t = 1024, conflicts_with = "scenario")]
        resolution: u32,
        /// Number of vehicles (synthetic problem).
        #[arg(long, default_value_t = 1000, conflicts_with = "scenario")]
        vehicles: usize,
        /// Timed iterations (after the warm-up), at least 1.
        #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u32).range(1..))]
        iterations: u32,
        /// Untimed iterations first.
        #[arg(long, default_value_t = 3)]
        warmup: u32,
        #[arg(long, value_enum, default_value = "auto")]
        backend: BackendChoice,
        /// CPU threads, 1 to 1024 (default: all cores).
        #[arg(long, value_parser = threads_parser())]
        threads: Option<usize>,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
        /// With --backend cpu: run the shaders' CPU twins instead of the fast path.
        #[arg(long)]
        cpu_twin: bool,
        /// With --backend gpu: accept a software adapter such as lavapipe (otherwise only a
        /// real GPU, or the adapter WGPU_ADAPTER_NAME names).
        #[arg(long)]
        allow_software: bool,
        /// `[grid] quadrature` for the run (default: the scenario's; "centre" for the
        /// synthetic problem).
        #[arg(long, value_enum)]
        quadrature: Option<covgrid::problem::Quadrature>,
        /// Iterations per GPU submission where the device updates the vehicles, 1 to 64
        /// (default: COVGRID_DEVICE_BATCH, else 8; fewer where the read-back would pass
        /// 256 MiB).
        #[arg(long, value_parser = clap::value_parser!(u32).range(1..=64))]
        batch: Option<u32>,
    },
    /// Run a sweep file's runs (axes of scenario keys over a base scenario) into
    /// OUT/runs/<id>/ and gather them in OUT/results.csv; finished runs are skipped.
    Sweep {
        /// Sweep file (TOML).
        sweep: PathBuf,
        /// Output folder (default: covgrid-out/<sweep file stem>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Runs at once (default: enough to keep every core busy).
        #[arg(long, value_parser = threads_parser())]
        jobs: Option<usize>,
        /// CPU threads per run (default: the cores divided among the jobs).
        #[arg(long, value_parser = threads_parser())]
        threads: Option<usize>,
        /// Run only the runs i with i % N == K.
        #[arg(long, value_name = "K/N", value_parser = covgrid::sweep::Shard::parse)]
        shard: Option<covgrid::sweep::Shard>,
        /// Print the runs (id and axis values) and exit.
        #[arg(long)]
        dry_run: bool,
        #[arg(long, value_enum, default_value = "auto")]
        backend: BackendChoice,
        /// Write OUT/sweep.sbatch (a SLURM array job) and OUT/collect.sbatch instead of running.
        #[arg(long)]
        slurm: bool,
        /// With --slurm: submit both with sbatch and print the job ids.
        #[arg(long, requires = "slurm")]
        submit: bool,
        #[arg(long, requires = "slurm")]
        partition: Option<String>,
        /// With --slurm: the time limit of each task (sbatch --time).
        #[arg(long, requires = "slurm")]
        time: Option<String>,
        #[arg(long, requires = "slurm", value_parser = clap::value_parser!(u32).range(1..=4096))]
        cpus_per_task: Option<u32>,
        #[arg(long, requires = "slurm", value_parser = clap::value_parser!(u32).range(1..=64))]
        gpus: Option<u32>,
        /// With --slurm: the most array tasks at once.
        #[arg(long, requires = "slurm", value_parser = clap::value_parser!(u32).range(1..))]
        max_parallel: Option<u32>,
        /// Print nothing but errors.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Rebuild OUT/results.csv and OUT/sweep.png of a sweep from its run folders (after
    /// shards finished elsewhere) and name the runs that are missing.
    Collect {
        /// The sweep's output folder.
        out: PathBuf,
    },
    /// List the GPU adapters wgpu can see (honours WGPU_BACKEND) and their limits.
    Info,
}

/// The most `--threads` accepted.
const MAX_THREADS: u64 = 1024;

fn threads_parser() -> clap::builder::RangedU64ValueParser<usize> {
    clap::builder::RangedU64ValueParser::new().range(1..=MAX_THREADS)
}

fn main() -> ExitCode {
    quiet_display_probe();
    match run(Cli::parse()) {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            eprintln!("error: {e:#}");
            let code = e
                .downcast_ref::<covgrid::Error>()
                .map_or(1, |e| e.exit_code());
            ExitCode::from(code as u8)
        }
    }
}

/// When wgpu starts, Mesa's drivers probe for a Wayland display, and libwayland prints
/// "error: XDG_RUNTIME_DIR is invalid or not set in the environment" wherever that variable
/// is unset, as on any headless machine. The message is not covgrid's error, but it reads
/// like one, so the variable is pointed at the temporary folder when unset. Nothing in
/// covgrid reads it, and this runs before any thread starts.
fn quiet_display_probe() {
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
}

fn load(path: Option<&PathBuf>) -> covgrid::Result<Scenario> {
    match path {
        Some(p) => scenario::load(p),
        None => Ok(scenario::default_scenario()),
    }
}

/// Runs a command; its exit status on success (0, or 128 + the signal that interrupted a
/// run).
fn run(cli: Cli) -> anyhow::Result<u8> {
    match cli.command {
        Command::Bench {
            scenario,
            resolution,
            vehicles,
            iterations,
            warmup,
            backend,
            threads,
            json,
            cpu_twin,
            allow_software,
            quadrature,
            batch,
        } => {
            set_threads(threads)?;
            let mut progress = BenchProgress::new(warmup.saturating_add(iterations));
            let r = match &scenario {
                Some(path) => scenario::load(path).and_then(|mut s| {
                    if let Some(q) = quadrature {
                        s.file.grid.quadrature = q;
                        s.problem.quadrature = q;
                    }
                    covgrid::bench::time_scenario(
                        &s,
                        iterations,
                        warmup,
                        backend,
                        cpu_twin,
                        allow_software,
                        batch,
                        &mut |done| progress.update(done),
                    )
                }),
                None => covgrid::bench::run_checked(
                    resolution,
                    vehicles,
                    iterations,
                    warmup,
                    backend,
                    cpu_twin,
                    allow_software,
                    quadrature.unwrap_or_default(),
                    batch,
                    &mut |done| progress.update(done),
                ),
            };
            progress.done();
            let r = r?;
            if json {
                outln!("{}", serde_json::to_string(&r).expect("report serializes"));
            } else {
                outln!(
                    "{}: {}x{} cells, {} vehicles, {}: median {:.3} ms per iteration (min {:.3}), {:.2} ns per cell",
                    r.scenario, r.width, r.height, r.vehicles, r.adapter, r.ms_per_iteration_median, r.ms_per_iteration_min, r.ns_per_cell
                );
                for (stage, ms) in &r.stages_ms_median {
                    outln!("  {stage:>8}: {ms:.3} ms");
                }
                if let Some(g) = &r.gpu {
                    outln!("  driver: {} {}", g.driver, g.driver_info);
                }
                if let Some(t) = &r.transfers_per_iteration {
                    outln!(
                        "  per iteration: {} round trips ({} submissions waited on, {} maps), {} bytes up, {} bytes down",
                        t.round_trips, t.submissions_waited, t.maps, t.bytes_uploaded, t.bytes_downloaded
                    );
                }
                outln!("  {}", r.update.describe());
                if let Some(m) = r.peak_rss_mib {
                    outln!("  peak memory: {m:.1} MiB resident");
                }
            }
            Ok(0)
        }
        Command::Info => {
            out!("{}", covgrid::gpu::adapter_report());
            match covgrid::gpu::choose_adapter(false) {
                Ok(a) => outln!(
                    "--backend gpu would use: {}",
                    covgrid::gpu::device::describe(&a.get_info())
                ),
                Err(e) => outln!("--backend gpu: {e}"),
            }
            match covgrid::gpu::choose_adapter(true) {
                Ok(a) => outln!(
                    "--backend auto would use: {}",
                    covgrid::gpu::device::describe(&a.get_info())
                ),
                Err(e) => outln!("--backend auto: the CPU ({e})"),
            }
            Ok(0)
        }
        Command::Check { scenario } => {
            let s = scenario::load(&scenario)?;
            if let Some(note) = covgrid::simulation::tolerance_note(&s) {
                eprintln!("{note}");
            }
            out!("{}", scenario::to_toml(&s.file));
            let g = &s.problem.grid;
            outln!(
                "# resolved: grid {}x{}, cell size {}, {} cells inside, {} vehicles",
                g.width,
                g.height,
                g.cell_size,
                s.problem.cells_inside(),
                s.positions.len()
            );
            Ok(0)
        }
        Command::Render { dir, format } => {
            let formats = (!format.is_empty()).then_some(format.as_slice());
            covgrid::render::rundir::redraw_as(&dir, formats)?;
            outln!("figures redrawn in {}", dir.display());
            Ok(0)
        }
        Command::Sweep {
            sweep,
            out,
            jobs,
            threads,
            shard,
            dry_run,
            backend,
            slurm,
            submit,
            partition,
            time,
            cpus_per_task,
            gpus,
            max_parallel,
            quiet,
        } => {
            let signals = Signals::install()?;
            let plan = covgrid::sweep::load(&sweep)?;
            if dry_run {
                for r in &plan.runs {
                    let values: Vec<String> = plan
                        .axes
                        .iter()
                        .zip(&r.values)
                        .map(|(a, v)| format!("{}={v}", a.key))
                        .collect();
                    outln!("{} {}", r.id, values.join(" "));
                }
                return Ok(0);
            }
            let stem = sweep
                .file_stem()
                .map_or("sweep".into(), |s| s.to_string_lossy());
            let out = out.unwrap_or_else(|| PathBuf::from("covgrid-out").join(&*stem));
            if slurm {
                let options = covgrid::sweep::slurm::SlurmOptions {
                    partition,
                    time,
                    cpus_per_task,
                    gpus,
                    max_parallel,
                };
                let scripts = covgrid::sweep::slurm::write_scripts(
                    &sweep,
                    &out,
                    plan.runs.len(),
                    backend,
                    &options,
                )?;
                outln!(
                    "{} ({} array tasks)",
                    scripts.sweep.display(),
                    scripts.tasks
                );
                outln!("{}", scripts.collect.display());
                if submit {
                    let (array, collect) = covgrid::sweep::slurm::submit(&scripts)?;
                    outln!("submitted array job {array} and collect job {collect}");
                }
                return Ok(0);
            }
            let options = covgrid::sweep::SweepOptions {
                out: out.clone(),
                jobs,
                threads,
                shard,
                backend,
                quiet,
            };
            let report = covgrid::sweep::run(&plan, &options, &signals.interrupted)?;
            if !quiet {
                eprintln!(
                    "{} of {} runs finished here, {} already done ({} at once, {} threads each)",
                    report.ran, report.selected, report.skipped, report.jobs, report.threads
                );
                match &report.collected {
                    Some(c) => report_collected(c),
                    None => eprintln!(
                        "shard done; `covgrid collect {}` builds results.csv once all shards are",
                        out.display()
                    ),
                }
            }
            Ok(if report.interrupted {
                signals.exit_status()
            } else {
                0
            })
        }
        Command::Collect { out } => {
            let c = covgrid::sweep::collect(&out)?;
            report_collected(&c);
            Ok(if c.missing.is_empty() { 0 } else { 1 })
        }
        Command::Run {
            scenario,
            out,
            backend,
            threads,
            quiet,
        } => {
            let signals = Signals::install()?;
            // An older run's summary must not outlive a new run that fails, even on bad input.
            if let Some(dir) = &out {
                covgrid::output::remove_stale_summary(dir)?;
            }
            set_threads(threads)?;
            let s = load(scenario.as_ref())?;
            if let (Some(note), false) = (covgrid::simulation::tolerance_note(&s), quiet) {
                eprintln!("{note}");
            }
            let dir = out.unwrap_or_else(|| PathBuf::from("covgrid-out").join(&s.file.name));
            covgrid::output::remove_stale_summary(&dir)?;
            let (mut backend, notice) = backend::create(backend, &s.problem, s.positions.len())?;
            if let (Some(n), false) = (notice, quiet) {
                eprintln!("{n}");
            }
            if !quiet {
                eprintln!(
                    "{}",
                    covgrid::simulation::update_mode(&s, backend.as_ref())?.describe()
                );
            }
            let mut progress = Progress::new(s.file.control.iterations, quiet);
            let outcome = covgrid::run_folder::run_to_folder(
                &s,
                &dir,
                backend.as_mut(),
                &mut progress,
                &signals.interrupted,
            );
            progress.done();
            let covgrid::run_folder::RunOutcome {
                result,
                summary,
                pictures,
            } = outcome?;
            if !quiet {
                eprintln!(
                    "{}: {} iterations ({}), final cost {:.6e}, {:.2} s on {} ({} threads); outputs in {}",
                    summary.scenario,
                    summary.iterations,
                    match summary.stopped {
                        Stopped::Tolerance => "converged",
                        Stopped::Iterations => "not converged",
                        Stopped::Lattice => "stopped on a lattice cycle",
                        Stopped::Interrupted => "interrupted",
                    },
                    summary.final_cost,
                    summary.seconds,
                    summary.backend,
                    rayon::current_num_threads(),
                    dir.display()
                );
                if !pictures.frames.is_empty() {
                    let frames = dir.join("frames");
                    eprintln!("{} frames in {}", pictures.frames.len(), frames.display());
                }
                if let Some(animation) = &pictures.animation {
                    eprintln!("animation: {}", animation.display());
                }
            }
            Ok(match result.stopped {
                Stopped::Interrupted => signals.exit_status(),
                _ => 0,
            })
        }
    }
}

/// The closing lines of a sweep or `collect`: the table, the plot and what is missing.
fn report_collected(c: &covgrid::sweep::Collected) {
    eprintln!("{}: {} of {} runs", c.csv.display(), c.rows, c.total);
    if let Some(plot) = &c.plot {
        eprintln!("plot: {}", plot.display());
    }
    if !c.interrupted.is_empty() {
        eprintln!(
            "interrupted (run again on resume): {}",
            c.interrupted.join(" ")
        );
    }
    if !c.missing.is_empty() {
        eprintln!("missing {} runs: {}", c.missing.len(), c.missing.join(" "));
    }
}

/// SIGINT and SIGTERM during `covgrid run` and `covgrid sweep`: the first sets `interrupted`, which the
/// simulation reads at the end of each iteration, and the run ends there with all its
/// outputs; a second one ends the process at once, with status 128 + its number.
struct Signals {
    interrupted: Arc<AtomicBool>,
    /// The signal that set `interrupted`.
    which: Arc<AtomicUsize>,
}

impl Signals {
    fn install() -> anyhow::Result<Self> {
        use signal_hook::consts::{SIGINT, SIGTERM};
        use signal_hook::flag;
        let signals = Signals {
            interrupted: Arc::new(AtomicBool::new(false)),
            which: Arc::new(AtomicUsize::new(0)),
        };
        for signal in [SIGINT, SIGTERM] {
            // In this order: the shutdown, armed only once `interrupted` is set, comes first.
            flag::register_conditional_shutdown(signal, 128 + signal, signals.interrupted.clone())
                .and_then(|_| flag::register_usize(signal, signals.which.clone(), signal as usize))
                .and_then(|_| flag::register(signal, signals.interrupted.clone()))
                .context("installing the signal handlers")?;
        }
        Ok(signals)
    }

    /// 128 + the number of the signal that interrupted the run (130 for SIGINT, 143 for
    /// SIGTERM).
    fn exit_status(&self) -> u8 {
        (128 + self.which.load(Ordering::SeqCst)).min(255) as u8
    }
}

fn set_threads(threads: Option<usize>) -> anyhow::Result<()> {
    if let Some(t) = threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build_global()
            .context("setting the thread count")?;
    }
    Ok(())
}

/// A progress bar over `total` iterations drawn by `template` (indicatif's syntax).
fn terminal_bar(total: u32, template: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(u64::from(total));
    bar.set_style(indicatif::ProgressStyle::with_template(template).expect("valid template"));
    bar
}

/// The benchmark's progress on stderr: a bar on a terminal; otherwise a line at most every
/// 10 seconds, so that short benchmarks print nothing but their result.
struct BenchProgress {
    bar: Option<indicatif::ProgressBar>,
    total: u32,
    last_line: std::time::Instant,
}

impl BenchProgress {
    fn new(total: u32) -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            terminal_bar(
                total,
                "{bar:30} {pos}/{len} iterations (warm-up included)  [{elapsed}]",
            )
        });
        BenchProgress {
            bar,
            total,
            last_line: std::time::Instant::now(),
        }
    }

    fn update(&mut self, done: u32) {
        match &self.bar {
            Some(bar) => bar.set_position(u64::from(done)),
            None if self.last_line.elapsed().as_secs() >= 10 => {
                eprintln!("bench: {done}/{} iterations (warm-up included)", self.total);
                self.last_line = std::time::Instant::now();
            }
            None => {}
        }
    }

    fn done(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

/// A progress bar on a terminal, plain lines otherwise.
struct Progress {
    bar: Option<indicatif::ProgressBar>,
    total: u32,
    quiet: bool,
}

impl Progress {
    fn new(total: u32, quiet: bool) -> Self {
        let bar = (!quiet && std::io::stderr().is_terminal())
            .then(|| terminal_bar(total, "{bar:30} {pos}/{len} iterations  {msg}  [{elapsed}]"));
        Progress { bar, total, quiet }
    }

    fn done(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

impl Observer for Progress {
    fn iteration(&mut self, s: &IterationState, _: &mut dyn Backend) -> covgrid::Result<()> {
        let msg = format!("cost {:.6e}  largest step {:.3e}", s.cost, s.max_step);
        match &self.bar {
            Some(bar) => {
                bar.set_position(u64::from(s.iteration));
                bar.set_message(msg);
            }
            None if !self.quiet => {
                let every = (self.total / 10).max(1);
                if s.iteration % every == 0 {
                    eprintln!("iteration {}/{}: {msg}", s.iteration, self.total);
                }
            }
            None => {}
        }
        Ok(())
    }

    /// The line shows the cost and the largest step only.
    fn need(&self, _: u32) -> Need {
        Need::Status
    }
}

/// `--format`'s values: png, svg or pdf.
fn figure_format(name: &str) -> Result<covgrid::render::options::FigureFormat, String> {
    covgrid::render::options::FigureFormat::parse(name)
        .ok_or_else(|| format!("unknown figure format '{name}' (expected png, svg or pdf)"))
}
