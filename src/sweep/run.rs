//! Running a sweep's unfinished runs on local worker threads.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;

use super::plan::{Run, Sweep};
use super::results::{self, Collected, Plan};
use super::shard::Shard;
use crate::backend::{self, BackendChoice};
use crate::error::{Error, Result};
use crate::simulation::Stopped;

/// How to run a sweep.
#[derive(Debug, Clone)]
pub struct SweepOptions {
    pub out: PathBuf,
    /// Runs at once (default: enough to keep every core busy, at most one per run).
    pub jobs: Option<usize>,
    /// Threads per run (default: the cores divided among the jobs, at least 1).
    pub threads: Option<usize>,
    pub shard: Option<Shard>,
    pub backend: BackendChoice,
    /// Print nothing but errors.
    pub quiet: bool,
}

/// What a sweep did.
#[derive(Debug, Clone)]
pub struct SweepReport {
    /// Runs in the sweep.
    pub total: usize,
    /// Runs this shard takes (all of them without `--shard`).
    pub selected: usize,
    /// Of those, already finished in `OUT` and skipped.
    pub skipped: usize,
    /// Finished by this call.
    pub ran: usize,
    /// Whether a signal ended the sweep early (finished runs stay; the rest run on resume).
    pub interrupted: bool,
    pub jobs: usize,
    pub threads: usize,
    /// The rebuilt results table, unless this was one shard of several.
    pub collected: Option<Collected>,
}

/// The cores this process may use.
pub fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Runs `jobs` and threads per run for `pending` runs on `cores` cores: by default as many
/// jobs as cores (at most one per run), and the cores divided among them.
pub fn layout(
    jobs: Option<usize>,
    threads: Option<usize>,
    pending: usize,
    cores: usize,
) -> (usize, usize) {
    let jobs = jobs.unwrap_or(cores).clamp(1, pending.max(1));
    let threads = threads.unwrap_or((cores / jobs).max(1));
    (jobs, threads)
}

/// One finished run, as the workers report it.
struct Done {
    index: usize,
    outcome: Result<(u32, Stopped, f64, f64)>,
}

/// Runs the runs of `sweep` (this shard's) that `opts.out` does not hold finished yet,
/// then, unless sharded, rebuilds `results.csv` and `sweep.png`. A set `interrupt` ends
/// the runs in flight at the end of their iteration (marked interrupted, run again on
/// resume) and starts no more. The first run that fails stops the sweep the same way, and
/// its error is returned once the runs in flight have ended.
pub fn run(sweep: &Sweep, opts: &SweepOptions, interrupt: &AtomicBool) -> Result<SweepReport> {
    let out = &opts.out;
    std::fs::create_dir_all(out.join("runs")).map_err(|source| Error::Write {
        path: out.join("runs"),
        source,
    })?;
    results::write_plan(out, &Plan::of(sweep))?;
    let selected: Vec<&Run> = sweep
        .runs
        .iter()
        .filter(|r| opts.shard.is_none_or(|s| s.takes(r.index)))
        .collect();
    let mut pending = Vec::new();
    for r in &selected {
        let done = results::finished(out, &r.id, &r.hash)?;
        let complete = done
            .as_ref()
            .is_some_and(|s| s.get("stopped").and_then(|v| v.as_str()) != Some("interrupted"));
        if !complete {
            pending.push(*r);
        }
    }
    let (jobs, threads) = layout(opts.jobs, opts.threads, pending.len(), cores());
    let skipped = selected.len() - pending.len();
    let mut progress = Progress::new(pending.len(), opts.quiet);
    if !opts.quiet && skipped > 0 {
        progress.note(&format!(
            "{skipped} of {} runs already finished in {}",
            selected.len(),
            out.display()
        ));
    }
    let next = AtomicUsize::new(0);
    let stop = AtomicBool::new(false);
    let notice = std::sync::Mutex::new(false);
    let (sender, receiver) = mpsc::channel::<Done>();
    let mut ran = 0;
    let mut first_error: Option<Error> = None;
    std::thread::scope(|scope| {
        for _ in 0..jobs {
            let sender = sender.clone();
            let (pending, next, stop, notice) = (&pending, &next, &stop, &notice);
            scope.spawn(move || {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build();
                loop {
                    if stop.load(Ordering::SeqCst) || interrupt.load(Ordering::SeqCst) {
                        break;
                    }
                    let k = next.fetch_add(1, Ordering::SeqCst);
                    let Some(run) = pending.get(k) else { break };
                    let outcome = match &pool {
                        Ok(pool) => pool.install(|| one(run, out, opts, interrupt, notice)),
                        Err(e) => Err(Error::Write {
                            path: out.clone(),
                            source: std::io::Error::other(format!("no thread pool: {e}")),
                        }),
                    };
                    if outcome.is_err() {
                        stop.store(true, Ordering::SeqCst);
                    }
                    let _ = sender.send(Done {
                        index: run.index,
                        outcome,
                    });
                }
            });
        }
        drop(sender);
        for done in receiver {
            let run = &sweep.runs[done.index];
            match done.outcome {
                Ok(o) => {
                    if o.1 != Stopped::Interrupted {
                        ran += 1;
                    }
                    progress.finished(sweep, run, o);
                }
                Err(e) => {
                    progress.failed(run);
                    first_error.get_or_insert(e);
                }
            }
        }
    });
    progress.done();
    let interrupted = interrupt.load(Ordering::SeqCst);
    let collected = match opts.shard {
        Some(s) if s.n > 1 => None,
        _ => Some(results::collect(out)?),
    };
    if let Some(e) = first_error {
        return Err(e);
    }
    Ok(SweepReport {
        total: sweep.runs.len(),
        selected: selected.len(),
        skipped,
        ran,
        interrupted,
        jobs,
        threads,
        collected,
    })
}

/// Runs `run` into its folder: (iterations, why it stopped, final cost, seconds).
fn one(
    run: &Run,
    out: &Path,
    opts: &SweepOptions,
    interrupt: &AtomicBool,
    notice: &std::sync::Mutex<bool>,
) -> Result<(u32, Stopped, f64, f64)> {
    let s = &run.scenario;
    let (mut backend, note) = backend::create(opts.backend, &s.problem, s.positions.len())?;
    if let Some(n) = note {
        let mut shown = notice.lock().unwrap_or_else(|e| e.into_inner());
        if !*shown && !opts.quiet {
            eprintln!("{n}");
        }
        *shown = true;
    }
    let dir = results::run_dir(out, &run.id);
    let o = crate::run_folder::run_to_folder(s, &dir, backend.as_mut(), &mut (), interrupt)?;
    Ok((
        o.summary.iterations,
        o.summary.stopped,
        o.summary.final_cost,
        o.summary.seconds,
    ))
}

/// A bar over the runs on a terminal (done/total, ETA), a line per finished run otherwise.
struct Progress {
    bar: Option<indicatif::ProgressBar>,
    total: usize,
    done: usize,
    quiet: bool,
}

impl Progress {
    fn new(total: usize, quiet: bool) -> Self {
        let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
            let bar = indicatif::ProgressBar::new(total as u64);
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "{bar:30} {pos}/{len} runs  {msg}  [{elapsed}, ETA {eta}]",
                )
                .expect("valid template"),
            );
            bar
        });
        Progress {
            bar,
            total,
            done: 0,
            quiet,
        }
    }

    fn note(&self, text: &str) {
        match &self.bar {
            Some(bar) => bar.println(text),
            None => eprintln!("{text}"),
        }
    }

    fn finished(&mut self, sweep: &Sweep, run: &Run, o: (u32, Stopped, f64, f64)) {
        self.done += 1;
        let (iterations, stopped, cost, seconds) = o;
        let values: Vec<String> = sweep
            .axes
            .iter()
            .zip(&run.values)
            .map(|(a, v)| format!("{}={v}", a.key))
            .collect();
        let how = match stopped {
            Stopped::Tolerance => "converged",
            Stopped::Iterations => "not converged",
            Stopped::Lattice => "stopped on a lattice cycle",
            Stopped::Interrupted => "interrupted",
        };
        let line = format!(
            "[{}/{}] {} {}: {iterations} iterations ({how}), final cost {cost:.6e}, {seconds:.2} s",
            self.done,
            self.total,
            run.id,
            values.join(" ")
        );
        match &self.bar {
            Some(bar) => {
                bar.set_position(self.done as u64);
                bar.set_message(run.id.clone());
            }
            None if !self.quiet => eprintln!("{line}"),
            None => {}
        }
    }

    fn failed(&mut self, run: &Run) {
        self.done += 1;
        if let Some(bar) = &self.bar {
            bar.set_position(self.done as u64);
        }
        if !self.quiet {
            self.note(&format!("run {} failed", run.id));
        }
    }

    fn done(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::layout;

    #[test]
    fn jobs_and_threads_fit_the_cores() {
        assert_eq!(layout(None, None, 10, 8), (8, 1));
        assert_eq!(layout(None, None, 2, 8), (2, 4));
        assert_eq!(layout(Some(1), None, 10, 8), (1, 8));
        assert_eq!(layout(Some(3), None, 10, 8), (3, 2));
        assert_eq!(layout(Some(16), None, 10, 8), (10, 1));
        assert_eq!(layout(None, None, 0, 8), (1, 8));
        assert_eq!(layout(Some(2), Some(3), 10, 8), (2, 3));
    }
}
