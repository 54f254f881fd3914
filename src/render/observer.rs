//! Frames and figures during a run, drawn off the solver's thread.
//!
//! # How it works
//! [`RenderObserver`] is an [`Observer`]: every iteration it notes the positions, centroids
//! and cost (a few numbers per vehicle). At iteration 0, at every `frames_every`-th
//! iteration, and once more at the end of the run, it fetches the owner grid from the
//! backend (the only costly step on the GPU, so only then) and sends it, with the
//! iterations noted since the last message, through a bounded channel to a worker thread.
//! The worker keeps the run's [`History`], builds the [`FrameRenderer`] from iteration 0's
//! owner grid (which also gives the domain mask), draws and writes each frame, and at the
//! end writes a frame of the last iteration (unless it already has one), the summary
//! figures and the animation. If the worker fails, the next send finds the channel closed
//! and the run stops with the worker's error.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, SyncSender};
use std::thread::JoinHandle;

use glam::DVec2;

use super::animation;
use super::backdrop::Backdrop;
use super::colorbar;
use super::figures::{self, History};
use super::files::{frame_path, write_png};
use super::frame::{FrameRenderer, Snapshot};
use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::problem::Problem;
use crate::render::options::OutputSpec;
use crate::scenario::Scenario;
use crate::simulation::{IterationState, Need, Observer};

/// Messages the worker can hold before the solver waits.
const QUEUE: usize = 2;

/// One observed iteration, without the owner grid.
struct Step {
    iteration: u32,
    cost: f64,
    max_step: f64,
    positions: Vec<DVec2>,
    centroids: Vec<DVec2>,
}

/// What the worker is asked to do with an owner grid of the latest step.
enum Job {
    /// Iteration 0: build the renderer, keep the initial state, draw frame 0 if `frame`.
    Start { owners: Vec<u32>, frame: bool },
    /// Draw a frame.
    Frame { owners: Vec<u32> },
    /// The run is over: write the figures and the animation.
    Finish { owners: Vec<u32> },
}

struct Message {
    /// Iterations observed since the last message, oldest first.
    steps: Vec<Step>,
    job: Job,
}

/// What the pictures of a run came to.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RenderReport {
    /// Frame files written, in order.
    pub frames: Vec<PathBuf>,
    /// The animation written, if any.
    pub animation: Option<PathBuf>,
}

/// Writes frames, figures and the animation of a run into its output folder.
pub struct RenderObserver {
    dir: PathBuf,
    every: u32,
    steps: Vec<Step>,
    sender: Option<SyncSender<Message>>,
    worker: Option<JoinHandle<Result<RenderReport>>>,
}

impl RenderObserver {
    /// Starts the worker for `scenario`'s run into `dir` (which must exist), and removes
    /// the frames and animations an earlier run left there.
    pub fn start(scenario: &Scenario, dir: &Path) -> Result<Self> {
        let output = scenario.file.output.clone();
        clear_old_outputs(dir, output.frames_every > 0)?;
        let (sender, receiver) = sync_channel::<Message>(QUEUE);
        let mut worker = Worker {
            dir: dir.to_path_buf(),
            problem: scenario.problem.clone(),
            output: output.clone(),
            dt: scenario.file.control.dt,
            renderer: None,
            history: History::default(),
            initial: None,
            latest: None,
            report: RenderReport::default(),
        };
        let handle = std::thread::Builder::new()
            .name("covgrid-render".into())
            .spawn(move || {
                for message in receiver {
                    if worker.handle(message)? {
                        break;
                    }
                }
                Ok(worker.report)
            })
            .map_err(|source| Error::Write {
                path: dir.to_path_buf(),
                source,
            })?;
        Ok(RenderObserver {
            dir: dir.to_path_buf(),
            every: output.frames_every,
            steps: Vec::new(),
            sender: Some(sender),
            worker: Some(handle),
        })
    }

    /// Sends the final owner grid, waits for the figures and the animation, and reports.
    pub fn finish(mut self, backend: &mut dyn Backend) -> Result<RenderReport> {
        let owners = backend.owners()?;
        self.send(Job::Finish { owners })?;
        self.join()
    }

    fn send(&mut self, job: Job) -> Result<()> {
        let steps = std::mem::take(&mut self.steps);
        let sent = self
            .sender
            .as_ref()
            .is_some_and(|s| s.send(Message { steps, job }).is_ok());
        if sent {
            return Ok(());
        }
        // The worker has stopped, which it does early only on an error: report that.
        self.join()?;
        Err(Error::Write {
            path: self.dir.clone(),
            source: std::io::Error::other("the frame worker stopped early"),
        })
    }

    fn join(&mut self) -> Result<RenderReport> {
        drop(self.sender.take());
        match self.worker.take() {
            Some(handle) => handle
                .join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic)),
            None => Ok(RenderReport::default()),
        }
    }
}

impl Observer for RenderObserver {
    fn iteration(&mut self, s: &IterationState, backend: &mut dyn Backend) -> Result<()> {
        let detail = s.detail()?;
        self.steps.push(Step {
            iteration: s.iteration,
            cost: s.cost,
            max_step: s.max_step,
            positions: detail.positions.to_vec(),
            centroids: detail.sums.iter().map(|v| v.centroid).collect(),
        });
        let frame = self.frame_at(s.iteration);
        if s.iteration == 0 {
            let owners = backend.owners()?;
            self.send(Job::Start { owners, frame })?;
        } else if frame {
            let owners = backend.owners()?;
            self.send(Job::Frame { owners })?;
        }
        Ok(())
    }

    /// The first iteration and each frame read the owner grid; every iteration's
    /// positions and centroids make the trails.
    fn need(&self, iteration: u32) -> Need {
        if iteration == 0 || self.frame_at(iteration) {
            Need::Backend
        } else {
            Need::Sums
        }
    }
}

impl RenderObserver {
    /// Whether iteration `iteration` draws a frame (`[output] frames_every`).
    fn frame_at(&self, iteration: u32) -> bool {
        self.every > 0 && iteration % self.every == 0
    }
}

/// Removes `dir/frames/frame_*.png` and the animations of an earlier run; creates
/// `dir/frames` when `frames`.
fn clear_old_outputs(dir: &Path, frames: bool) -> Result<()> {
    let remove = |path: &Path| -> Result<()> {
        match std::fs::remove_file(path) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(Error::Write {
                path: path.to_path_buf(),
                source: e,
            }),
            _ => Ok(()),
        }
    };
    for kind in [
        crate::render::options::Animation::Gif,
        crate::render::options::Animation::Apng,
    ] {
        if let Some(path) = animation::path(dir, kind) {
            remove(&path)?;
        }
    }
    let folder = dir.join("frames");
    if let Ok(entries) = std::fs::read_dir(&folder) {
        for entry in entries.flatten() {
            let name = entry.file_name();
            let name = name.to_string_lossy();
            if name.starts_with("frame_") && name.ends_with(".png") {
                remove(&entry.path())?;
            }
        }
    }
    if frames {
        std::fs::create_dir_all(&folder).map_err(|source| Error::Write {
            path: folder,
            source,
        })?;
    }
    Ok(())
}

/// The worker thread's state.
struct Worker {
    dir: PathBuf,
    problem: Problem,
    output: OutputSpec,
    /// Time step: a frame of a time-varying density shows φ at t = iteration × dt.
    dt: f64,
    renderer: Option<FrameRenderer>,
    history: History,
    initial: Option<Snapshot>,
    latest: Option<Step>,
    report: RenderReport,
}

impl Worker {
    /// Handles one message; true when the run is over.
    fn handle(&mut self, message: Message) -> Result<bool> {
        for step in message.steps {
            self.history
                .push(step.iteration, step.cost, step.max_step, &step.positions);
            self.latest = Some(step);
        }
        match message.job {
            Job::Start { owners, frame } => {
                let backdrop = Backdrop::new(
                    &self.problem,
                    self.output.frame_size,
                    self.output.colormap_scale,
                    &owners,
                );
                self.renderer = Some(FrameRenderer::new(backdrop));
                let snapshot = self.snapshot(owners);
                if frame {
                    self.frame(&snapshot)?;
                }
                self.initial = Some(snapshot);
                Ok(false)
            }
            Job::Frame { owners } => {
                let snapshot = self.snapshot(owners);
                self.frame(&snapshot)?;
                Ok(false)
            }
            Job::Finish { owners } => {
                let last = self.snapshot(owners);
                // The last iteration gets a frame of its own unless it already has one.
                let every = self.output.frames_every;
                if every > 0 && last.iteration % every != 0 {
                    self.frame(&last)?;
                }
                let (Some(renderer), Some(initial)) = (&self.renderer, &self.initial) else {
                    return Ok(true);
                };
                let moved = self.moved(&last);
                let at_end = moved.as_ref().unwrap_or(renderer);
                figures::write_all(
                    &self.dir,
                    &self.output.figures,
                    self.output.cost_scale,
                    renderer,
                    at_end,
                    &self.history,
                    initial,
                    &last,
                )?;
                self.report.animation =
                    animation::write(&self.dir, self.output.animation, &self.report.frames)?;
                Ok(true)
            }
        }
    }

    /// The latest step with `owners`.
    fn snapshot(&self, owners: Vec<u32>) -> Snapshot {
        let (iteration, cost, positions, centroids) = match &self.latest {
            Some(s) => (
                s.iteration,
                s.cost,
                s.positions.clone(),
                s.centroids.clone(),
            ),
            None => (0, f64::NAN, Vec::new(), Vec::new()),
        };
        Snapshot {
            iteration,
            cost,
            owners,
            positions,
            centroids,
        }
    }

    /// For a density that moves, a renderer whose heat map is redrawn for `snapshot`'s time
    /// (the once-per-run backdrop's cost, ~50 ms at 800 px); `None` when the run's own
    /// renderer serves.
    fn moved(&self, snapshot: &Snapshot) -> Option<FrameRenderer> {
        (!self.problem.density.is_static()).then(|| {
            FrameRenderer::new(Backdrop::at_time(
                &self.problem,
                self.output.frame_size,
                self.output.colormap_scale,
                &snapshot.owners,
                f64::from(snapshot.iteration) * self.dt,
            ))
        })
    }

    fn frame(&mut self, snapshot: &Snapshot) -> Result<()> {
        let Some(renderer) = &self.renderer else {
            return Ok(());
        };
        let moved = self.moved(snapshot);
        let renderer = moved.as_ref().unwrap_or(renderer);
        let mut pixmap = renderer.render(
            snapshot,
            &self.history.trails,
            &snapshot.caption("", renderer.view()),
        );
        if self.output.colorbar {
            colorbar::draw_bar(
                &mut pixmap,
                renderer.view(),
                renderer.backdrop().heat_scale(),
                colorbar::Corner::TopRight,
            );
        }
        let path = frame_path(&self.dir, snapshot.iteration);
        write_png(&path, &pixmap)?;
        self.report.frames.push(path);
        Ok(())
    }
}
