//! The GPU backend: the four WGSL stages run through wgpu.
//!
//! # How it works
//! At creation (once per run) the backend checks the problem against the adapter's limits,
//! allocates every buffer (an image density's texels included), builds the four pipelines
//! with the problem's generated code (`pipelines::ShaderConfig`: expressions become WGSL;
//! native or emulated 64-bit arithmetic, `pipelines::IntPath`, chosen by
//! [`Gpu::int_path`] or [`GpuBackend::with_gpu_path`]) and their bind groups, and runs
//! `rasterize` to mark inside cells in the owner buffer. Each iteration then:
//!
//! 1. writes the per-iteration constants (the time t among them: a time-varying density
//!    is re-evaluated from it, nothing else is uploaded) and the lattice positions into
//!    one of the two persistent upload buffers, mapped between iterations (`upload.rs`),
//!    and records their copies to the stages' buffers at the head of the iteration's one
//!    command encoder: one upload per iteration, no staging buffer made per call
//!    ([`Traffic::uploads`]);
//! 2. builds the bucket grid from the positions on the device (`buckets.rs`: its shape,
//!    starts and lists, which `assign` reads; nothing of it is made on the CPU), clears
//!    the accumulators, dispatches `assign` (one workgroup per 8×8 tile) and
//!    `reduce` (one invocation per 8-cell strip, one workgroup per 64×8 tile, which sums
//!    its owners in workgroup memory and flushes each once), and copies the accumulators
//!    (100 bytes per vehicle, and three status words: the first cell with a bad density,
//!    the first with a value out of its sum's range, and the runs the reduce added past a
//!    full table, [`GpuBackend::runs_past_table`]) to a mapped read-back buffer.
//!    [`Backend::evaluate_values`], what the simulation's `backend::cell_integrals` calls,
//!    first dispatches `convert` (one invocation per vehicle), which turns each sum into
//!    the `f64` bits of `fixed::to_f64`, and copies those instead (52 bytes per vehicle)
//!    with the status words; [`Backend::evaluate`] copies the exact fixed-point sums. That
//!    copy is the only data that comes back;
//! 3. maps the read-back buffer, which waits for the submission (with a timeout, so a
//!    hung device is an error, not a hang), and checks the device's error sink: one
//!    round trip per iteration ([`Traffic::round_trips`]; the submission is not waited on
//!    by itself).
//!
//! The owner grid is copied back only when [`Backend::owners`] asks (frames, neighbours).
//! [`Backend::evaluate_and_update_batch`], what the simulation loop calls where
//! `simulation::update_mode` allows, records for each of up to [`batch::MAX_SLOTS`]
//! iterations the stages above and the update stage (`update.rs`: the plain Lloyd or
//! gradient law's next lattice positions and steps, bit for bit the CPU's
//! `simulation::update`, where the device has `f64`) after `convert`, which leaves the
//! next positions where the next iteration reads them, then the status stage (the
//! iteration's total cost and mass, largest step and lattice hash); each iteration's
//! status (52 bytes), and for the iterations asked for in full its positions and values
//! (60 bytes per vehicle), go to one read-back buffer with the last iteration's update
//! output (16 bytes per vehicle) (`batch.rs`): k iterations are one upload, one
//! submission and one map ([`Backend::evaluate_and_update`] is a batch of one, in full). After an
//! `evaluate_values`, [`GpuBackend::update_on_device`] runs the stage by itself (its test).
//!
//! A batch is submitted ([`Backend::submit_batch`], a [`Ticket`]) and collected
//! ([`Backend::collect_batch`]) apart, so that batch b + 1 can be submitted before
//! batch b is read back (double buffering, [`Backend::runs_ahead`]): b + 1 starts from
//! [`Start::After`] b, the positions b's last update wrote into the positions buffer, so
//! it uploads only its `Params` (96 bytes per slot), through the upload buffer that b's
//! copies do not read; it copies into the other of two batch read-back buffers; and b's
//! map waits for b's own submission only, while the device runs b + 1. A batch that the
//! caller drops ([`Backend::discard_batch`], after a stop inside b) is never mapped: its
//! read-back buffer is simply reused. The queue runs submissions in order, so b + 1's
//! copies into the uniform, positions and timestamp buffers follow b's passes and b's
//! copies out of them. [`Traffic::overlapped`] counts the batches submitted while
//! another was in flight, [`Traffic::batches`] those collected (one map each).
//! With [`GpuBackend::enable_timestamps`] (as `covgrid bench` does), the assign and reduce
//! passes and the bucket grid's build are timed with timestamp queries, resolved into the tail of the same read-back
//! buffer: an iteration maps one buffer, and the sums are parsed straight from the
//! mapped range. The upload buffers' maps for the next iteration are asked for before that
//! map and complete in the same wait (each once the submissions that copy from it are done).

pub mod batch;
pub mod buckets;
pub mod device;
pub mod pipelines;
pub mod update;
pub mod upload;

use std::time::Duration;

use wgpu::util::DeviceExt;

use crate::backend::interface::{Backend, Slot, Slots, Start, Status, Ticket, ValueSlots};
use crate::grid::LatticePoint;
use crate::problem::Problem;
use crate::problem::{FixedCellSums, SumValues};
use crate::shader_data::{Accumulator, Params, OUTSIDE, STATUS_WORDS, SUM_COUNT, VALUE_WORDS};
use crate::{Error, Result};

use buckets::GpuBuckets;
pub use device::{adapter_report, choose_adapter, Gpu};
use pipelines::{IntPath, Pipeline, ShaderConfig, ASSIGN, CONVERT, RASTERIZE, REDUCE};
use update::{DeviceLaw, DeviceUpdate, Moved};
use upload::Upload;

/// Bytes the GPU backend holds per vehicle across iterations: the lattice position (8),
/// again in each of the two upload buffers (16), the bucket grid's build
/// ([`buckets::BYTES_PER_VEHICLE`]), the accumulator (100) and its values as `f64` (52).
pub const BYTES_PER_VEHICLE: usize =
    3 * 8 + buckets::BYTES_PER_VEHICLE + std::mem::size_of::<Accumulator>() + 4 * VALUE_WORDS;

/// Bytes per vehicle the update on the device adds: its output (16), and its batches'
/// read-back buffer (`batch::Layout`).
pub const UPDATE_BYTES_PER_VEHICLE: usize = update::MOVED_BYTES as usize;

/// Bytes per vehicle of a batch of one slot in full: its positions, values and update
/// output (76).
pub const SLOT_BYTES_PER_VEHICLE: usize =
    batch::FULL_BYTES_PER_VEHICLE as usize + update::MOVED_BYTES as usize;

/// What the backend has moved between the CPU and the device since it was made: blocking
/// waits on the device (a submission waited on, a buffer mapped), uploads, and bytes
/// written to the device and read back. `covgrid bench` reports the difference per
/// iteration.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Traffic {
    /// Submissions waited on by themselves (`device.poll` until a submission is done: the
    /// backend's creation). A submission whose results are read back is waited on by
    /// that map instead, and counted there.
    pub submissions_waited: u64,
    /// Buffers mapped and waited on: read-backs, and the upload buffer when a fill finds
    /// its map not yet done by an earlier wait (`upload::Fill::waited`).
    pub maps: u64,
    /// Fills of the persistent upload buffer, each copied to the stages' buffers by the
    /// command encoder of the submission it belongs to: one per evaluation, or per batch
    /// of evaluations (`batch.rs`).
    pub uploads: u64,
    /// Bytes written into the upload buffer.
    pub bytes_uploaded: u64,
    /// Bytes of mapped buffers read back.
    pub bytes_downloaded: u64,
    /// Batches collected (`Backend::collect_batch`, each one map).
    pub batches: u64,
    /// Batches submitted while an earlier batch was still to be collected: the device had
    /// batch b + 1 queued while the CPU waited for and replayed batch b.
    pub overlapped: u64,
    /// Batches discarded uncollected (the run stopped before them).
    pub discarded: u64,
}

impl std::ops::Add for Traffic {
    type Output = Traffic;

    /// Counter by counter.
    fn add(self, o: Traffic) -> Traffic {
        Traffic {
            submissions_waited: self.submissions_waited + o.submissions_waited,
            maps: self.maps + o.maps,
            uploads: self.uploads + o.uploads,
            bytes_uploaded: self.bytes_uploaded + o.bytes_uploaded,
            bytes_downloaded: self.bytes_downloaded + o.bytes_downloaded,
            batches: self.batches + o.batches,
            overlapped: self.overlapped + o.overlapped,
            discarded: self.discarded + o.discarded,
        }
    }
}

impl Traffic {
    /// Blocking waits on the device: submissions waited on plus maps.
    pub fn round_trips(&self) -> u64 {
        self.submissions_waited + self.maps
    }

    /// `self − earlier`, counter by counter.
    pub fn since(&self, earlier: &Traffic) -> Traffic {
        Traffic {
            submissions_waited: self.submissions_waited - earlier.submissions_waited,
            maps: self.maps - earlier.maps,
            uploads: self.uploads - earlier.uploads,
            bytes_uploaded: self.bytes_uploaded - earlier.bytes_uploaded,
            bytes_downloaded: self.bytes_downloaded - earlier.bytes_downloaded,
            batches: self.batches - earlier.batches,
            overlapped: self.overlapped - earlier.overlapped,
            discarded: self.discarded - earlier.discarded,
        }
    }
}

/// The timestamps (u64) at the tail of the read-back buffers: before and after the
/// assign pass, the reduce pass and the bucket grid's build (per slot of a batch).
const TIMESTAMPS: u32 = batch::TIMESTAMPS_PER_SLOT;
const TIMESTAMP_BYTES: u64 = TIMESTAMPS as u64 * 8;

/// How long one submission may take before the device counts as hung.
const SUBMISSION_TIMEOUT: Duration = Duration::from_secs(300);

/// The GPU backend for one run.
pub struct GpuBackend {
    gpu: Gpu,
    params: Params,
    /// Time of the next evaluation (`Params::time`).
    time: f64,
    /// For naming a bad density cell.
    problem: Problem,
    n: usize,
    cells: usize,
    cells_inside: u64,
    buffers: Buffers,
    /// The persistent upload buffers every iteration's constants and positions go through:
    /// a fill takes one that is mapped, so that a batch submitted while the one before is
    /// in flight does not wait for that one's copies.
    uploads: [Upload; 2],
    /// The batches submitted and not yet collected or discarded, oldest first (at most
    /// two: each holds one of the two batch read-back buffers).
    in_flight: Vec<InFlight>,
    /// The number the next batch gets ([`Ticket::id`]).
    next_batch: u64,
    /// The batch whose last update's output the positions buffer holds (a batch from
    /// [`Start::After`] it uploads no positions); `None` after anything else wrote them.
    chain: Option<u64>,
    /// The bucket grid's build on the device, which `assign` reads.
    buckets: GpuBuckets,
    assign: (Pipeline, wgpu::BindGroup),
    reduce: (Pipeline, wgpu::BindGroup),
    convert: (Pipeline, wgpu::BindGroup),
    timestamps: Option<Timestamps>,
    stage_times: Vec<(&'static str, f64)>,
    /// Counted by `submit`, `read` and `iterate` (a `Cell`: `read` takes `&self`).
    traffic: std::cell::Cell<Traffic>,
    /// The stages' 64-bit arithmetic.
    int_path: IntPath,
    /// Runs the last evaluation's reduce added past a full table (the third status word).
    runs_past_table: u32,
    /// Whether the positions and values buffers hold the last `evaluate_values`' lattice
    /// and sums, which the device update reads.
    values_current: bool,
    /// The update stage, made on the first [`GpuBackend::update_on_device`].
    device_update: Option<DeviceUpdate>,
}

/// A batch submitted and not yet read back.
struct InFlight {
    id: u64,
    /// Which of the two batch read-back buffers it copies into.
    readback: usize,
    layout: batch::Layout,
    times: Vec<f64>,
    law: DeviceLaw,
    /// Its submission, which its read-back waits for (and not for a later batch's).
    submission: wgpu::SubmissionIndex,
}

/// GPU timestamps around the bucket build, assign and reduce passes (when the adapter has them and
/// [`GpuBackend::enable_timestamps`] asked for them).
struct Timestamps {
    set: wgpu::QuerySet,
    /// Resolved here, then copied into the tail of the accumulators' read-back buffer, so
    /// that one map brings back both.
    resolve: wgpu::Buffer,
    /// Nanoseconds per timestamp tick.
    period: f64,
}

/// Every buffer of a run, made once.
struct Buffers {
    params: wgpu::Buffer,
    positions: wgpu::Buffer,
    owners: wgpu::Buffer,
    accumulators: wgpu::Buffer,
    accumulators_readback: wgpu::Buffer,
    /// The convert stage's output: [`VALUE_WORDS`] words per vehicle.
    values: wgpu::Buffer,
    /// The values, the status words, then the timestamps: what an iteration of
    /// [`Backend::evaluate_values`] reads back.
    values_readback: wgpu::Buffer,
    /// Every slot's `Params` of a batch ([`batch::MAX_SLOTS`]), copied one at a time into
    /// `params` before the slot's passes.
    params_slots: wgpu::Buffer,
    /// The two batch read-back buffers ([`batch::Layout`]) and their bytes, one per batch
    /// in flight: each made by the first batch that takes it, made again larger only when
    /// a batch needs more.
    batch_readback: [Option<(u64, wgpu::Buffer)>; 2],
    owners_readback: Option<wgpu::Buffer>,
}

fn storage(
    device: &wgpu::Device,
    label: &str,
    size: u64,
    extra: wgpu::BufferUsages,
) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: size.max(16),
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | extra,
        mapped_at_creation: false,
    })
}

fn readback(device: &wgpu::Device, label: &str, size: u64) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

impl GpuBackend {
    /// A backend on the adapter `device::choose_adapter` picks (any adapter, software
    /// included, when `--backend gpu` asks; only real GPUs for `auto`).
    pub fn new(problem: &Problem, vehicles: usize, hardware_only: bool) -> Result<Self> {
        let adapter = choose_adapter(hardware_only)?;
        Self::with_gpu(Gpu::open(adapter)?, problem, vehicles)
    }

    /// A backend on an already opened device (tests and benchmarks inject one), with the
    /// arithmetic [`Gpu::int_path`] picks.
    pub fn with_gpu(gpu: Gpu, problem: &Problem, vehicles: usize) -> Result<Self> {
        let path = gpu.int_path()?;
        Self::with_gpu_path(gpu, problem, vehicles, path)
    }

    /// A backend on an already opened device with the stages' arithmetic `int_path`
    /// ([`IntPath::Native`] needs a device opened with `pipelines::INT64_FEATURES`).
    pub fn with_gpu_path(
        gpu: Gpu,
        problem: &Problem,
        vehicles: usize,
        int_path: IntPath,
    ) -> Result<Self> {
        if int_path == IntPath::Native && !gpu.has_int64() {
            return Err(Error::Gpu(format!(
                "{} was opened without 64-bit integers and atomics",
                gpu.describe()
            )));
        }
        let cells = problem.grid.cells();
        let n = vehicles.max(1);
        let limits = gpu.device.limits();
        let owner_bytes = cells as u64 * 4;
        // The accumulators, then the status words (the lowest bad density cell, the lowest
        // cell with a value out of range, the runs added past a full table).
        let accumulator_bytes = (n * std::mem::size_of::<Accumulator>() + 4 * STATUS_WORDS) as u64;
        let sample_bytes = std::mem::size_of_val(problem.density.samples()) as u64;
        let largest = owner_bytes.max(accumulator_bytes).max(sample_bytes);
        let binding_limit = limits
            .max_storage_buffer_binding_size
            .min(limits.max_buffer_size);
        if largest > binding_limit {
            return Err(Error::TooLarge(format!(
                "the {}×{} grid needs a {} MiB owner buffer, {} vehicles a {} MiB accumulator buffer and the density image {} MiB; {} binds at most {} MiB per buffer (use a lower resolution or the CPU backend)",
                problem.grid.width,
                problem.grid.height,
                owner_bytes >> 20,
                n,
                accumulator_bytes >> 20,
                sample_bytes >> 20,
                gpu.describe(),
                binding_limit >> 20
            )));
        }
        let max_groups = limits.max_compute_workgroups_per_dimension;
        let (width, height) = (problem.grid.width, problem.grid.height);
        if pipelines::STAGES
            .iter()
            .filter(|s| s.name != CONVERT.name)
            .any(|s| s.groups(width, height).iter().any(|&g| g > max_groups))
            || CONVERT.groups(n as u32, 1)[0] > max_groups
        {
            return Err(Error::TooLarge(format!(
                "the {}×{} grid needs more than {max_groups} workgroups along one dimension on {}",
                problem.grid.width,
                problem.grid.height,
                gpu.describe()
            )));
        }

        let device = &gpu.device;
        let params = problem.params(n as u32);
        let buffers = Buffers {
            params: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("params"),
                contents: bytemuck::bytes_of(&params),
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            }),
            positions: storage(
                device,
                "positions",
                (n * 8) as u64,
                // Copied into a batch's read-back for its slots in full.
                wgpu::BufferUsages::COPY_SRC,
            ),
            owners: storage(device, "owners", owner_bytes, wgpu::BufferUsages::COPY_SRC),
            accumulators: storage(
                device,
                "accumulators",
                accumulator_bytes,
                wgpu::BufferUsages::COPY_SRC,
            ),
            // The accumulators, then the four timestamps (`TIMESTAMP_BYTES`).
            accumulators_readback: readback(
                device,
                "accumulators_readback",
                accumulator_bytes + TIMESTAMP_BYTES,
            ),
            values: storage(
                device,
                "values",
                (n * VALUE_WORDS * 4) as u64,
                wgpu::BufferUsages::COPY_SRC,
            ),
            values_readback: readback(
                device,
                "values_readback",
                (n * VALUE_WORDS * 4 + 4 * STATUS_WORDS) as u64 + TIMESTAMP_BYTES,
            ),
            params_slots: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("params_slots"),
                size: u64::from(batch::MAX_SLOTS) * batch::PARAMS_BYTES,
                usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            }),
            batch_readback: [None, None],
            owners_readback: None,
        };
        let edges = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("edges"),
            contents: bytemuck::cast_slice(&problem.edges),
            usage: wgpu::BufferUsages::STORAGE,
        });
        let polygon_starts = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("polygon_starts"),
            contents: bytemuck::cast_slice(&problem.polygon_starts),
            usage: wgpu::BufferUsages::STORAGE,
        });
        let density_terms = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("density_terms"),
            contents: bytemuck::cast_slice(&problem.density.terms),
            usage: wgpu::BufferUsages::STORAGE,
        });
        let density_samples = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("density_samples"),
            contents: bytemuck::cast_slice(problem.density.samples()),
            usage: wgpu::BufferUsages::STORAGE,
        });

        let buckets = GpuBuckets::new(device, n, &buffers.positions)?;
        let config = ShaderConfig::for_problem(problem).with_int_path(int_path)?;
        let rasterize = Pipeline::build(device, &RASTERIZE, &config)?;
        let assign = Pipeline::build(device, &ASSIGN, &config)?;
        let reduce = Pipeline::build(device, &REDUCE, &config)?;
        let convert = Pipeline::build(device, &CONVERT, &config)?;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let rasterize_group = rasterize.bind(
            device,
            &RASTERIZE,
            &[&buffers.params, &edges, &polygon_starts, &buffers.owners],
        );
        let assign_group = assign.bind(
            device,
            &ASSIGN,
            &[
                &buffers.params,
                &buffers.positions,
                buckets.starts(),
                buckets.vehicles(),
                &buffers.owners,
                buckets.grid(),
            ],
        );
        let reduce_group = reduce.bind(
            device,
            &REDUCE,
            &[
                &buffers.params,
                &buffers.positions,
                &density_terms,
                &buffers.owners,
                &buffers.accumulators,
                &density_samples,
            ],
        );
        let convert_group = convert.bind(
            device,
            &CONVERT,
            &[&buffers.params, &buffers.accumulators, &buffers.values],
        );
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!("binding the buffers: {e}")));
        }

        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("rasterize::encoder"),
        });
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("rasterize::pass"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&rasterize.pipeline);
            pass.set_bind_group(0, &rasterize_group, &[]);
            let [x, y, z] = RASTERIZE.groups(problem.grid.width, problem.grid.height);
            pass.dispatch_workgroups(x, y, z);
        }
        // The constants (of every slot of a batch) and the positions.
        let upload_bytes = u64::from(batch::MAX_SLOTS) * batch::PARAMS_BYTES + (n * 8) as u64;
        let uploads = [0; 2].map(|_| Upload::new(device, upload_bytes, SUBMISSION_TIMEOUT));
        let mut backend = GpuBackend {
            timestamps: None,
            uploads,
            in_flight: Vec::new(),
            next_batch: 0,
            chain: None,
            buckets,
            stage_times: Vec::new(),
            traffic: std::cell::Cell::new(Traffic::default()),
            params,
            time: 0.0,
            problem: problem.clone(),
            n,
            cells,
            cells_inside: 0,
            buffers,
            assign: (assign, assign_group),
            reduce: (reduce, reduce_group),
            convert: (convert, convert_group),
            gpu,
            int_path,
            runs_past_table: 0,
            values_current: false,
            device_update: None,
        };
        backend.submit(encoder)?;
        backend.cells_inside = backend.owners()?.iter().filter(|&&o| o != OUTSIDE).count() as u64;
        Ok(backend)
    }

    /// Measures the bucket build, assign and reduce passes with GPU timestamps from now on (reported by
    /// `Backend::stage_times`). Returns false when the adapter has no timestamp queries.
    pub fn enable_timestamps(&mut self) -> bool {
        let device = &self.gpu.device;
        if !device.features().contains(wgpu::Features::TIMESTAMP_QUERY) {
            return false;
        }
        // Six per slot of the largest batch.
        let count = TIMESTAMPS * batch::MAX_SLOTS;
        let buffer = |label: &str, usage: wgpu::BufferUsages| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: u64::from(count) * 8,
                usage,
                mapped_at_creation: false,
            })
        };
        self.timestamps = Some(Timestamps {
            set: device.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("timestamps::query_set"),
                ty: wgpu::QueryType::Timestamp,
                count,
            }),
            resolve: buffer(
                "timestamps::resolve",
                wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            ),
            period: f64::from(self.gpu.queue.get_timestamp_period()),
        });
        true
    }

    /// The stages' 64-bit arithmetic (native or emulated).
    pub fn int_path(&self) -> IntPath {
        self.int_path
    }

    /// The runs the last evaluation's reduce stage added straight to the global
    /// accumulators because its tile's table of owners was full (0 when every tile's
    /// owners fit).
    pub fn runs_past_table(&self) -> u32 {
        self.runs_past_table
    }

    /// What the backend has moved so far (see [`Traffic`]).
    pub fn traffic(&self) -> Traffic {
        self.traffic.get()
    }

    /// The adapter this backend runs on (name, driver, device type).
    pub fn adapter_info(&self) -> wgpu::AdapterInfo {
        self.gpu.adapter.get_info()
    }

    fn count(&self, f: impl FnOnce(&mut Traffic)) {
        let mut t = self.traffic.get();
        f(&mut t);
        self.traffic.set(t);
    }

    /// Submits `encoder` and waits for it, turning device errors and hangs into errors.
    fn submit(&self, encoder: wgpu::CommandEncoder) -> Result<()> {
        self.count(|t| t.submissions_waited += 1);
        let index = self.gpu.queue.submit(Some(encoder.finish()));
        self.gpu
            .device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(index),
                timeout: Some(SUBMISSION_TIMEOUT),
            })
            .map_err(|e| self.device_error("waiting for the device", e))?;
        self.gpu.errors.check()
    }

    /// The error of a failed wait or map: what the device reported (a lost device, a
    /// validation error) when it reported something, since that is the cause; else `e`.
    fn reported_or(&self, e: Error) -> Error {
        self.gpu.errors.check().err().unwrap_or(e)
    }

    /// [`GpuBackend::reported_or`] of `what: e`.
    fn device_error(&self, what: &str, e: impl std::fmt::Display) -> Error {
        self.reported_or(Error::Gpu(format!("{what}: {e}")))
    }

    /// Submits `encoder` without waiting for it: the map of the buffer it copies into
    /// ([`GpuBackend::read_with`]) waits for it, within the same limit, and checks the
    /// device's errors, so a submission and its read-back are one round trip.
    fn submit_for_read(&self, encoder: wgpu::CommandEncoder) {
        self.gpu.queue.submit(Some(encoder.finish()));
    }

    /// Maps `buffer`, copies its bytes out, unmaps it.
    fn read(&self, buffer: &wgpu::Buffer) -> Result<Vec<u8>> {
        self.read_with(buffer, buffer.size(), <[u8]>::to_vec)
    }

    /// Maps the first `bytes` of `buffer` (a multiple of 4), passes them to `parse` straight
    /// from the mapped range, unmaps it; waits for every submission so far.
    fn read_with<R>(
        &self,
        buffer: &wgpu::Buffer,
        bytes: u64,
        parse: impl FnOnce(&[u8]) -> R,
    ) -> Result<R> {
        self.read_after(buffer, bytes, None, parse)
    }

    /// [`GpuBackend::read_with`], waiting only for `submission` where given (a batch's
    /// read-back, while the batch after it may still run).
    fn read_after<R>(
        &self,
        buffer: &wgpu::Buffer,
        bytes: u64,
        submission: Option<wgpu::SubmissionIndex>,
        parse: impl FnOnce(&[u8]) -> R,
    ) -> Result<R> {
        self.count(|t| {
            t.maps += 1;
            t.bytes_downloaded += bytes;
        });
        let slice = buffer.slice(..bytes);
        let (sender, receiver) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = sender.send(r);
        });
        self.gpu
            .device
            .poll(wgpu::PollType::Wait {
                submission_index: submission,
                timeout: Some(SUBMISSION_TIMEOUT),
            })
            .map_err(|e| self.device_error("waiting for a read-back", e))?;
        // On a device shared by several backends another thread's poll may be the one that
        // runs this callback, after this poll has returned: wait for it, within the limit.
        match receiver.recv_timeout(SUBMISSION_TIMEOUT) {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(self.device_error("mapping a read-back buffer", e)),
            Err(_) => return Err(Error::Gpu("a read-back never completed".into())),
        }
        let parsed = {
            let range = slice
                .get_mapped_range()
                .map_err(|e| Error::Gpu(format!("reading a mapped buffer: {e}")))?;
            parse(&range)
        };
        buffer.unmap();
        self.gpu.errors.check()?;
        Ok(parsed)
    }
}

impl GpuBackend {
    /// Uploads `positions`, runs assign and reduce (and convert, for `values`), copies the
    /// results (the accumulators, or the values and the status words) and the timestamps
    /// into one read-back buffer and submits; returns the bytes of the results before the
    /// status words.
    fn iterate(&mut self, positions: &[LatticePoint], values: bool) -> Result<usize> {
        assert_eq!(
            positions.len(),
            self.n,
            "the vehicle count is fixed per run"
        );
        self.values_current = false;
        self.chain = None;
        let mut params = self.params;
        params.time = self.time as f32;
        let b = &self.buffers;
        let device = &self.gpu.device;
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("iteration::encoder"),
        });
        // One upload: the parts written into a mapped upload buffer, copied to their
        // buffers at the head of this submission.
        let fill = fill_either(
            &mut self.uploads,
            device,
            &mut encoder,
            &[
                (&b.params, bytemuck::bytes_of(&params)),
                (&b.positions, bytemuck::cast_slice(positions)),
            ],
        )
        .map_err(|e| self.reported_or(e))?;
        self.count_fill(fill);
        self.encode_passes(&mut encoder, 0, values);
        // The results, then the status words, then the timestamps.
        let status_bytes = 4 * STATUS_WORDS as u64;
        let (target, results, result_bytes) = if values {
            let bytes = (self.n * VALUE_WORDS * 4) as u64;
            (&b.values_readback, &b.values, bytes)
        } else {
            let bytes = (self.n * std::mem::size_of::<Accumulator>()) as u64;
            (&b.accumulators_readback, &b.accumulators, bytes)
        };
        encoder.copy_buffer_to_buffer(results, 0, target, 0, Some(result_bytes));
        self.copy_status(&mut encoder, target, result_bytes);
        if let Some(t) = &self.timestamps {
            encoder.resolve_query_set(&t.set, 0..TIMESTAMPS, &t.resolve, 0);
            encoder.copy_buffer_to_buffer(
                &t.resolve,
                0,
                target,
                result_bytes + status_bytes,
                Some(TIMESTAMP_BYTES),
            );
        }
        self.submit_for_read(encoder);
        self.values_current = values;
        Ok(result_bytes as usize)
    }

    /// Asks for both upload buffers' maps (each completes once the submissions that copy
    /// from it are done), so that the next wait completes them.
    fn request_upload_maps(&mut self) {
        for u in &mut self.uploads {
            u.request_map();
        }
    }

    fn count_fill(&self, fill: upload::Fill) {
        self.count(|t| {
            t.uploads += 1;
            t.bytes_uploaded += fill.bytes;
            t.maps += u64::from(fill.waited);
        });
    }

    /// Records one iteration's passes over the positions and `Params` in their buffers:
    /// the bucket grid's build, the cleared accumulators, assign, reduce, and convert for
    /// `values`; timestamps (where enabled) at `first_query` and the five after it.
    fn encode_passes(&self, encoder: &mut wgpu::CommandEncoder, first_query: u32, values: bool) {
        let b = &self.buffers;
        let writes = |begin: u32| {
            self.timestamps
                .as_ref()
                .map(|t| wgpu::ComputePassTimestampWrites {
                    query_set: &t.set,
                    beginning_of_pass_write_index: Some(first_query + begin),
                    end_of_pass_write_index: Some(first_query + begin + 1),
                })
        };
        let (width, height) = (self.params.width, self.params.height);
        self.buckets.encode(encoder, writes(4));
        encoder.clear_buffer(&b.accumulators, 0, None);
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("assign::pass"),
                timestamp_writes: writes(0),
            });
            pass.set_pipeline(&self.assign.0.pipeline);
            pass.set_bind_group(0, &self.assign.1, &[]);
            let [x, y, z] = ASSIGN.groups(width, height);
            pass.dispatch_workgroups(x, y, z);
        }
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("reduce::pass"),
                timestamp_writes: writes(2),
            });
            pass.set_pipeline(&self.reduce.0.pipeline);
            pass.set_bind_group(0, &self.reduce.1, &[]);
            let [x, y, z] = REDUCE.groups(width, height);
            pass.dispatch_workgroups(x, y, z);
        }
        if values {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("convert::pass"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&self.convert.0.pipeline);
            pass.set_bind_group(0, &self.convert.1, &[]);
            let [x, y, z] = CONVERT.groups(self.n as u32, 1);
            pass.dispatch_workgroups(x, y, z);
        }
    }

    /// Records the copy of the status words (the accumulators' tail) to `target` at `at`.
    fn copy_status(&self, encoder: &mut wgpu::CommandEncoder, target: &wgpu::Buffer, at: u64) {
        let a = &self.buffers.accumulators;
        let status_bytes = 4 * STATUS_WORDS as u64;
        encoder.copy_buffer_to_buffer(a, a.size() - status_bytes, target, at, Some(status_bytes));
    }

    /// Uploads one `Params` per time of `times` and, from [`Start::Lattice`], the
    /// positions (from [`Start::After`] a batch whose last update's output the positions
    /// buffer still holds, nothing more), records per time (slot) the passes, convert,
    /// `law`'s update (which moves the positions on the device for the next slot) and the
    /// status stage, and copies each slot's status region (and, where `full` says, the
    /// positions it evaluated and its values) into a batch read-back buffer that no batch
    /// in flight holds, then the last slot's update output and every slot's timestamps
    /// (`batch.rs`); submits. Returns the batch to read back.
    fn iterate_batch(
        &mut self,
        start: Start,
        law: DeviceLaw,
        times: &[f64],
        full: &[bool],
    ) -> Result<InFlight> {
        let positions = match start {
            Start::Lattice(positions) => {
                assert_eq!(
                    positions.len(),
                    self.n,
                    "the vehicle count is fixed per run"
                );
                Some(positions)
            }
            Start::After(id) if self.chain == Some(id) => None,
            Start::After(id) => {
                return Err(Error::Gpu(format!(
                    "batch {id} no longer holds the vehicles' positions on the device"
                )))
            }
        };
        let slots = times.len();
        assert!(
            (1..=batch::MAX_SLOTS as usize).contains(&slots) && full.len() == slots,
            "a batch holds 1 to {} iterations",
            batch::MAX_SLOTS
        );
        self.values_current = false;
        self.prepare_update(law)?;
        let layout = batch::Layout::new(self.n, full);
        let readback_at = (0..2)
            .find(|&r| self.in_flight.iter().all(|f| f.readback != r))
            .ok_or_else(|| Error::Gpu("two batches are in flight already".into()))?;
        if self.buffers.batch_readback[readback_at]
            .as_ref()
            .is_none_or(|(held, _)| *held < layout.bytes())
        {
            self.gpu.errors.check()?;
            let buffer = readback(&self.gpu.device, "batch_readback", layout.bytes());
            self.buffers.batch_readback[readback_at] = Some((layout.bytes(), buffer));
        }
        let params: Vec<Params> = times
            .iter()
            .map(|&t| Params {
                time: t as f32,
                ..self.params
            })
            .collect();
        let b = &self.buffers;
        let device = &self.gpu.device;
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("batch::encoder"),
        });
        let mut parts: Vec<(&wgpu::Buffer, &[u8])> =
            vec![(&b.params_slots, bytemuck::cast_slice(&params))];
        if let Some(positions) = positions {
            parts.push((&b.positions, bytemuck::cast_slice(positions)));
        }
        let fill = fill_either(&mut self.uploads, device, &mut encoder, &parts)
            .map_err(|e| self.reported_or(e))?;
        self.count_fill(fill);
        let (_, target) = b.batch_readback[readback_at].as_ref().expect("made above");
        let u = self.device_update.as_ref().expect("prepared above");
        for (j, at_slot) in layout.slots.iter().enumerate() {
            let at = j as u64 * batch::PARAMS_BYTES;
            encoder.copy_buffer_to_buffer(
                &b.params_slots,
                at,
                &b.params,
                0,
                Some(batch::PARAMS_BYTES),
            );
            self.encode_passes(&mut encoder, TIMESTAMPS * j as u32, true);
            if let Some(p) = at_slot.positions {
                // The positions this slot evaluated, before its update moves them.
                let bytes = layout.positions_bytes();
                encoder.copy_buffer_to_buffer(&b.positions, 0, target, p, Some(bytes));
            }
            if let Some(v) = at_slot.values {
                let bytes = layout.values_bytes();
                encoder.copy_buffer_to_buffer(&b.values, 0, target, v, Some(bytes));
            }
            u.encode(&mut encoder, self.n);
            u.encode_status(&mut encoder);
            let status = crate::backend::status::STATUS_BYTES;
            let at = at_slot.status;
            encoder.copy_buffer_to_buffer(u.status(), 0, target, at, Some(status));
            self.copy_status(&mut encoder, target, at + status);
        }
        let moved_bytes = self.n as u64 * update::MOVED_BYTES;
        encoder.copy_buffer_to_buffer(u.moved(), 0, target, layout.moved, Some(moved_bytes));
        if let Some(t) = &self.timestamps {
            let queries = TIMESTAMPS * slots as u32;
            encoder.resolve_query_set(&t.set, 0..queries, &t.resolve, 0);
            encoder.copy_buffer_to_buffer(
                &t.resolve,
                0,
                target,
                layout.timestamps(),
                Some(u64::from(queries) * 8),
            );
        }
        let submission = self.gpu.queue.submit(Some(encoder.finish()));
        let id = self.next_batch;
        self.next_batch += 1;
        // The last update wrote its output over the positions: where the next batch
        // from this one starts.
        self.chain = Some(id);
        Ok(InFlight {
            id,
            readback: readback_at,
            layout,
            times: times.to_vec(),
            law,
            submission,
        })
    }

    /// Maps a batch's read-back buffer (one map for every slot, waiting for the batch's
    /// own submission only), records the timestamps (each stage's mean over the slots) and
    /// parses each slot: its status and, in full, its positions and values, or the error
    /// its status words name (at its time, for the positions it evaluated); and the last
    /// slot's update output. The slots end with the first error; the update output is
    /// `None` after one. An error in a slot whose positions did not come back is named
    /// from the positions of the same batch run again with that slot in full
    /// (`positions`: slot 0's).
    fn finish_batch(
        &mut self,
        positions: &[LatticePoint],
        batch: InFlight,
    ) -> Result<(ValueSlots, Option<Moved>)> {
        let InFlight {
            readback: readback_at,
            layout,
            times,
            law,
            submission,
            ..
        } = batch;
        let times = &times[..];
        self.request_upload_maps();
        let n = self.n;
        let (_, target) = self.buffers.batch_readback[readback_at]
            .as_ref()
            .expect("made by the batch");
        type Parsed = (
            Status,
            Option<(Vec<LatticePoint>, Vec<SumValues>)>,
            [u32; 3],
        );
        self.count(|t| t.batches += 1);
        let (slots, moved, ticks) =
            self.read_after(target, layout.bytes(), Some(submission), |bytes| {
                let slots: Vec<Parsed> = (0..layout.slots.len())
                    .map(|j| {
                        let (status, full) = layout.slot(bytes, j);
                        let words: Vec<u32> = status
                            .chunks_exact(4)
                            .map(bytemuck::pod_read_unaligned::<u32>)
                            .collect();
                        let s = crate::backend::status::STATUS_BYTES as usize / 4;
                        let full = full.map(|(p, v)| {
                            // Slot 0's positions are the batch's own.
                            let lattice = p.map_or_else(|| positions.to_vec(), parse_lattice);
                            (lattice, parse_values(v))
                        });
                        (
                            Status::from_words(&words[..s]),
                            full,
                            [words[s], words[s + 1], words[s + 2]],
                        )
                    })
                    .collect();
                let moved = DeviceUpdate::parse(layout.last_moved(bytes), n);
                let at = layout.timestamps() as usize;
                let ticks: Vec<u64> = bytes[at..layout.bytes() as usize]
                    .chunks_exact(8)
                    .map(bytemuck::pod_read_unaligned::<u64>)
                    .collect();
                (slots, moved, ticks)
            })?;
        if let Some(t) = &self.timestamps {
            let k = layout.slots.len() as f64;
            let ms = |a: usize, b: usize| {
                ticks
                    .chunks_exact(TIMESTAMPS as usize)
                    .map(|s| s[b].saturating_sub(s[a]) as f64 * t.period * 1e-6)
                    .sum::<f64>()
                    / k
            };
            self.stage_times = vec![
                ("buckets", ms(4, 5)),
                ("assign", ms(0, 1)),
                ("reduce", ms(2, 3)),
            ];
        }
        let mut out = Vec::with_capacity(slots.len());
        for (j, ((status, full, [bad, unfit, past_table]), &time)) in
            slots.into_iter().zip(times).enumerate()
        {
            self.runs_past_table = past_table;
            if bad != 0 || unfit != 0 {
                let evaluated = match &full {
                    Some((lattice, _)) => lattice.clone(),
                    None => self.positions_of_slot(positions, law, times, j)?,
                };
                if let Err(e) = self.status_error(bad, unfit, &evaluated, time) {
                    out.push(Err(e));
                    return Ok((
                        Slots {
                            slots: out,
                            next: Vec::new(),
                        },
                        None,
                    ));
                }
            }
            out.push(Ok(Slot { status, full }));
        }
        Ok((
            Slots {
                slots: out,
                next: moved.lattice.clone(),
            },
            Some(moved),
        ))
    }

    /// The positions slot `j` of a batch from `positions` evaluates: the batch's first
    /// `j + 1` slots run again, slot `j` in full.
    fn positions_of_slot(
        &mut self,
        positions: &[LatticePoint],
        law: DeviceLaw,
        times: &[f64],
        j: usize,
    ) -> Result<Vec<LatticePoint>> {
        if j == 0 {
            return Ok(positions.to_vec());
        }
        let mut full = vec![false; j + 1];
        full[j] = true;
        let times = &times[..=j];
        let batch = self.iterate_batch(Start::Lattice(positions), law, times, &full)?;
        self.request_upload_maps();
        let (_, target) = self.buffers.batch_readback[batch.readback]
            .as_ref()
            .expect("made by the batch");
        let layout = &batch.layout;
        self.read_after(target, layout.bytes(), Some(batch.submission), |bytes| {
            let (_, full) = layout.slot(bytes, j);
            let (p, _) = full.expect("asked for in full");
            parse_lattice(p.expect("after slot 0"))
        })
    }
}

impl GpuBackend {
    /// The error the status words `status` (a bad density cell) and `unfit` (a value out
    /// of its range) name for an evaluation of `positions` at `time`, if any.
    fn status_error(
        &self,
        status: u32,
        unfit: u32,
        positions: &[LatticePoint],
        time: f64,
    ) -> Result<()> {
        if status != 0 {
            let k = self.cells as u32 - status;
            return Err(Error::Density(self.problem.bad_cell(k, time).to_string()));
        }
        if unfit != 0 {
            let k = self.cells as u32 - unfit;
            return Err(crate::cpu::reduce::unfit_cell(
                &self.problem,
                k,
                positions,
                time,
            ));
        }
        Ok(())
    }

    /// Makes the update stage for `law` unless it is made already.
    fn prepare_update(&mut self, law: DeviceLaw) -> Result<()> {
        if self.device_update.as_ref().is_none_or(|u| u.law() != law) {
            // A device that was lost says so before anything is made on it (a poll lets
            // its lost callback run).
            let _ = self.gpu.device.poll(wgpu::PollType::Poll);
            self.gpu.errors.check()?;
            let b = &self.buffers;
            self.device_update = Some(DeviceUpdate::new(
                &self.gpu.device,
                &self.gpu.queue,
                &self.problem,
                law,
                self.n,
                [&b.params, &b.positions, &b.values],
            )?);
        }
        Ok(())
    }

    /// Maps the read-back buffer of an [`GpuBackend::iterate`] that wrote `result_bytes`,
    /// parses the results from the mapped range with `parse`, and records the status words
    /// and the timestamps: an error for a bad density or a value out of range.
    fn finish<R>(
        &mut self,
        positions: &[LatticePoint],
        values: bool,
        result_bytes: usize,
        parse: impl FnOnce(&[u8]) -> R,
    ) -> Result<R> {
        // The upload buffers' maps, asked for now, complete in the read-back's wait.
        self.request_upload_maps();
        let target = if values {
            &self.buffers.values_readback
        } else {
            &self.buffers.accumulators_readback
        };
        // One map: the results and status words, then the timestamps.
        let at = 4 * STATUS_WORDS;
        let end = at + TIMESTAMP_BYTES as usize;
        let bytes = (result_bytes + end) as u64;
        let (parsed, status, unfit, past_table, ticks) =
            self.read_with(target, bytes, |bytes| {
                let (results, tail) = bytes.split_at(result_bytes);
                let word = |k: usize| bytemuck::pod_read_unaligned::<u32>(&tail[4 * k..4 * k + 4]);
                let ticks: [u64; TIMESTAMPS as usize] =
                    bytemuck::pod_read_unaligned(&tail[at..end]);
                (parse(results), word(0), word(1), word(2), ticks)
            })?;
        self.runs_past_table = past_table;
        if let Some(t) = &self.timestamps {
            let ms = |a: u64, b: u64| b.saturating_sub(a) as f64 * t.period * 1e-6;
            self.stage_times = vec![
                ("buckets", ms(ticks[4], ticks[5])),
                ("assign", ms(ticks[0], ticks[1])),
                ("reduce", ms(ticks[2], ticks[3])),
            ];
        }
        self.status_error(status, unfit, positions, self.time)?;
        Ok(parsed)
    }
}

impl GpuBackend {
    /// The next lattice position and step of every vehicle under `law`, computed on the
    /// device from the positions and values of the last [`Backend::evaluate_values`]
    /// (`update.rs`): one round trip, a map of 16 bytes per vehicle. `None` when the
    /// device lacks `f64` or 64-bit integers; an error when the last evaluation was not
    /// `evaluate_values` or an update ran after it (it moves the positions on the device).
    pub fn update_on_device(&mut self, law: DeviceLaw) -> Result<Option<Moved>> {
        if !self.gpu.has_update() {
            return Ok(None);
        }
        if !self.values_current {
            return Err(Error::Gpu(
                "the device update needs the values of an evaluate_values first".into(),
            ));
        }
        self.prepare_update(law)?;
        let u = self.device_update.as_ref().expect("just made");
        let mut encoder = self
            .gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("update::encoder"),
            });
        u.encode_for_readback(&mut encoder, self.n);
        self.submit_for_read(encoder);
        self.chain = None;
        // The stage moved the positions on the device: the values are no longer theirs.
        self.values_current = false;
        let n = self.n;
        let u = self.device_update.as_ref().expect("just made");
        let bytes = n as u64 * update::MOVED_BYTES;
        Ok(Some(self.read_with(u.readback(), bytes, |bytes| {
            DeviceUpdate::parse(bytes, n)
        })?))
    }
}

/// Fills the first of `uploads` that is mapped now ([`Upload::ready`]), or the first
/// (which then waits for its map, [`upload::Fill::waited`]) when neither is.
fn fill_either(
    uploads: &mut [Upload; 2],
    device: &wgpu::Device,
    encoder: &mut wgpu::CommandEncoder,
    parts: &[(&wgpu::Buffer, &[u8])],
) -> Result<upload::Fill> {
    let mut at = 0;
    for (k, u) in uploads.iter_mut().enumerate() {
        if u.ready()? {
            at = k;
            break;
        }
    }
    uploads[at].fill(device, encoder, parts)
}

/// Lattice points from their words (two `i32` each).
fn parse_lattice(bytes: &[u8]) -> Vec<LatticePoint> {
    bytes
        .chunks_exact(8)
        .map(|c| {
            let [x, y]: [i32; 2] = bytemuck::pod_read_unaligned(c);
            [x, y]
        })
        .collect()
}

/// Each vehicle's [`SumValues`] from the convert stage's words ([`VALUE_WORDS`] each).
fn parse_values(results: &[u8]) -> Vec<SumValues> {
    results
        .chunks_exact(VALUE_WORDS * 4)
        .map(|w| {
            let word = |k: usize| bytemuck::pod_read_unaligned::<u32>(&w[4 * k..4 * k + 4]);
            SumValues {
                values: std::array::from_fn(|s| {
                    f64::from_bits(u64::from(word(2 * s)) | u64::from(word(2 * s + 1)) << 32)
                }),
                cells: word(2 * SUM_COUNT),
            }
        })
        .collect()
}

impl Backend for GpuBackend {
    fn name(&self) -> String {
        format!(
            "gpu: {}, {} 64-bit arithmetic",
            self.gpu.describe(),
            self.int_path.name()
        )
    }

    fn cells_inside(&self) -> u64 {
        self.cells_inside
    }

    fn set_time(&mut self, time: f64) {
        self.time = time;
    }

    fn evaluate(&mut self, positions: &[LatticePoint]) -> Result<Vec<FixedCellSums>> {
        let bytes = self.iterate(positions, false)?;
        self.finish(positions, false, bytes, |results| {
            let size = std::mem::size_of::<Accumulator>();
            results
                .chunks_exact(size)
                .map(|w| {
                    let a: Accumulator = bytemuck::pod_read_unaligned(w);
                    FixedCellSums {
                        sums: std::array::from_fn(|k| a.sum(k)),
                        cells: a.cells,
                    }
                })
                .collect()
        })
    }

    /// The sums converted on the device (shaders/convert.wgsl): 52 bytes per vehicle come
    /// back instead of 100.
    fn evaluate_values(&mut self, positions: &[LatticePoint]) -> Result<Option<Vec<SumValues>>> {
        let bytes = self.iterate(positions, true)?;
        let values = self.finish(positions, true, bytes, parse_values)?;
        Ok(Some(values))
    }

    fn device_update(&self) -> std::result::Result<(), String> {
        if self.gpu.has_update() {
            Ok(())
        } else {
            Err(format!(
                "{} lacks f64 arithmetic or 64-bit integers (SHADER_F64, SHADER_INT64)",
                self.gpu.describe()
            ))
        }
    }

    /// The values and the update's output (16 bytes per vehicle) come back in one map: a
    /// batch of one slot, in full.
    fn evaluate_and_update(
        &mut self,
        positions: &[LatticePoint],
        law: DeviceLaw,
    ) -> Result<(Vec<SumValues>, Moved)> {
        let time = self.time;
        self.device_update().map_err(Error::Gpu)?;
        let batch = self.iterate_batch(Start::Lattice(positions), law, &[time], &[true])?;
        let (mut slots, moved) = self.finish_batch(positions, batch)?;
        let slot = slots.slots.pop().expect("a batch of one slot gives one")?;
        let (_, values) = slot.full.expect("asked for in full");
        Ok((values, moved.expect("the slot did not fail")))
    }

    /// One submission and one map for every slot (`batch.rs`); at most
    /// [`batch::MAX_SLOTS`] times: [`Backend::submit_batch`], then
    /// [`Backend::collect_batch`].
    fn evaluate_and_update_batch(
        &mut self,
        positions: &[LatticePoint],
        law: DeviceLaw,
        times: &[f64],
        full: &[bool],
    ) -> Result<ValueSlots> {
        let ticket = self.submit_batch(Start::Lattice(positions), law, times, full)?;
        self.collect_batch(ticket, positions)
    }

    fn runs_ahead(&self) -> bool {
        self.gpu.has_update()
    }

    /// Records and submits the batch (one upload: its `Params`, and the positions from
    /// [`Start::Lattice`]) into a read-back buffer of its own, without waiting; a batch
    /// submitted while another is in flight counts as overlapped ([`Traffic::overlapped`]).
    fn submit_batch(
        &mut self,
        start: Start,
        law: DeviceLaw,
        times: &[f64],
        full: &[bool],
    ) -> Result<Ticket> {
        self.device_update().map_err(Error::Gpu)?;
        let overlapped = !self.in_flight.is_empty();
        let batch = self.iterate_batch(start, law, times, full)?;
        self.count(|t| t.overlapped += u64::from(overlapped));
        let id = batch.id;
        self.in_flight.push(batch);
        Ok(Ticket::in_flight(id))
    }

    /// One map, which waits for this batch's submission and not for a later one.
    fn collect_batch(&mut self, ticket: Ticket, start: &[LatticePoint]) -> Result<ValueSlots> {
        let id = ticket.id();
        let at = self
            .in_flight
            .iter()
            .position(|f| f.id == id)
            .ok_or_else(|| Error::Gpu(format!("batch {id} is not in flight")))?;
        let batch = self.in_flight.remove(at);
        Ok(self.finish_batch(start, batch)?.0)
    }

    /// Frees its read-back buffer for a later batch; nothing is mapped or waited for.
    fn discard_batch(&mut self, ticket: Ticket) {
        let id = ticket.id();
        if let Some(at) = self.in_flight.iter().position(|f| f.id == id) {
            self.in_flight.remove(at);
            self.count(|t| t.discarded += 1);
        }
    }

    fn traffic(&self) -> Option<Traffic> {
        Some(self.traffic.get())
    }

    fn stage_times(&self) -> Vec<(&'static str, f64)> {
        self.stage_times.clone()
    }

    /// The owner grid (4 bytes per cell) and [`BYTES_PER_VEHICLE`] per vehicle, and
    /// where the device can update the vehicles [`UPDATE_BYTES_PER_VEHICLE`] more and the
    /// two batch read-back buffers (each as large as the largest batch that used it;
    /// [`SLOT_BYTES_PER_VEHICLE`] before any batch).
    fn state_bytes(&self, cells: usize, vehicles: usize) -> (u64, u64) {
        let held: u64 = self
            .buffers
            .batch_readback
            .iter()
            .flatten()
            .map(|(b, _)| *b)
            .sum();
        // The read-back per vehicle: the batches', else one slot in full.
        let readback = if held == 0 {
            SLOT_BYTES_PER_VEHICLE as u64
        } else {
            held / self.n.max(1) as u64
        };
        let update = if self.gpu.has_update() {
            UPDATE_BYTES_PER_VEHICLE as u64 + readback
        } else {
            0
        };
        (
            cells as u64 * 4,
            vehicles as u64 * (BYTES_PER_VEHICLE as u64 + update),
        )
    }

    fn owners(&mut self) -> Result<Vec<u32>> {
        let size = (self.cells * 4) as u64;
        if self.buffers.owners_readback.is_none() {
            self.buffers.owners_readback =
                Some(readback(&self.gpu.device, "owners_readback", size.max(16)));
        }
        let target = self.buffers.owners_readback.as_ref().expect("just made");
        let mut encoder = self
            .gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("owners::encoder"),
            });
        encoder.copy_buffer_to_buffer(&self.buffers.owners, 0, target, 0, Some(size));
        self.submit_for_read(encoder);
        let target = self.buffers.owners_readback.as_ref().expect("just made");
        let bytes = self.read(target)?;
        Ok(bytemuck::cast_slice::<u8, u32>(&bytes)[..self.cells].to_vec())
    }
}
