//! The control law on the device (`shaders/update.wgsl`): each vehicle's next lattice
//! position and step length from the values `convert` left on the device, the same bits
//! as the CPU's `simulation::update` for the plain Lloyd and gradient laws.
//!
//! # How it works
//! `GpuBackend::update_on_device` runs after an [`Backend::evaluate_values`]: the
//! positions buffer still holds that evaluation's lattice positions and the values buffer
//! its sums as `f64`. The update stage reads both, with the law's constants (made on the
//! CPU in `f64`, once per law: [`constants`]), and writes each vehicle's lattice point and
//! step (16 bytes), which one submission copies to a read-back buffer and one map brings
//! back. The laws it covers are [`DeviceLaw`]'s: Lloyd's (not over-relaxed, whose accept
//! test needs the cost on the CPU) and the gradient law, without a formation or a speed
//! limit. It needs `f64` and 64-bit integers on the device (`pipelines::UPDATE_FEATURES`);
//! elsewhere it answers `None` and the CPU updates.
//!
//! The simulation loop uses it through [`Backend::evaluate_and_update`]: the update pass
//! is recorded after `convert` in the iteration's own submission, and its output copied
//! into the same read-back buffer as the values and status words, so that an iteration
//! with its update is still one map ([`DeviceUpdate::encode`], then a copy of
//! [`DeviceUpdate::moved`]). The stage also writes each vehicle's new lattice point over
//! its position, where the next iteration of a batch reads it (`batch.rs`).
//!
//! [`Backend::evaluate_values`]: crate::backend::Backend::evaluate_values
//! [`Backend::evaluate_and_update`]: crate::backend::Backend::evaluate_and_update

pub use crate::backend::interface::{DeviceLaw, Moved};
use crate::backend::status::STATUS_BYTES;
use crate::problem::Problem;
use crate::{Error, Result};

use super::pipelines::{Pipeline, ShaderConfig, STATUS, UPDATE};

/// The update stage's `f64` constants as (lo, hi) words, in the order `update.wgsl` names
/// them (origin x, y, lattice unit, cell side, gain, dt, the gradient's scale, the
/// lattice's extent x, y, the law: 0 Lloyd, 1 gradient), then zero words: the first of
/// them is the shader's contraction barrier, which must read 0.
pub fn constants(problem: &Problem, law: DeviceLaw) -> Vec<u32> {
    let grid = &problem.grid;
    let h = grid.cell_size;
    // As Problem::integrals_of scales the gradient: g_scale · (h · h · bound).
    let area = h * h * problem.density.bound;
    let (_, g_scale) = problem.cost.scales(h);
    let [ex, ey] = grid.lattice_extent();
    let (gain, dt, code) = match law {
        DeviceLaw::Lloyd { gain } => (gain, 0.0, 0.0),
        DeviceLaw::Gradient { dt } => (0.0, dt, 1.0),
    };
    let values = [
        grid.origin.x,
        grid.origin.y,
        grid.unit(),
        h,
        gain,
        dt,
        g_scale * area,
        f64::from(ex),
        f64::from(ey),
        code,
    ];
    constant_words(&values)
}

/// The status stage's `f64` constants as (lo, hi) words, in the order `status.wgsl` names
/// them (the cost's scale and the cell's weight, as `Problem::integrals_of` multiplies a
/// vehicle's cost and mass by them), then zero words: the first of them is the shader's
/// contraction barrier, which must read 0.
pub fn status_constants(problem: &Problem) -> Vec<u32> {
    let h = problem.grid.cell_size;
    let area = h * h * problem.density.bound;
    let (f_scale, _) = problem.cost.scales(h);
    constant_words(&[f_scale, area])
}

/// `values` as (lo, hi) word pairs, then four zero words: the first of them is the
/// contraction barrier (`BARRIER_WORD` in `f64_words.wgsl`), which must read 0.
fn constant_words(values: &[f64]) -> Vec<u32> {
    let mut words: Vec<u32> = values
        .iter()
        .flat_map(|v| {
            let b = v.to_bits();
            [b as u32, (b >> 32) as u32]
        })
        .collect();
    words.resize(words.len() + 4, 0);
    words
}

/// The update stage's pipeline and buffers, made on the first call for a law, with the
/// status stage that follows it in a batch (`shaders/status.wgsl`).
pub struct DeviceUpdate {
    law: DeviceLaw,
    pipeline: Pipeline,
    group: wgpu::BindGroup,
    moved: wgpu::Buffer,
    readback: wgpu::Buffer,
    status_pipeline: Pipeline,
    status_group: wgpu::BindGroup,
    status: wgpu::Buffer,
}

/// Bytes the update stage writes per vehicle.
pub const MOVED_BYTES: u64 = 16;

impl DeviceUpdate {
    /// The stage for `law` over `n` vehicles, bound to the backend's constants (`params`),
    /// lattice positions and values.
    pub fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        problem: &Problem,
        law: DeviceLaw,
        n: usize,
        [params, positions, values]: [&wgpu::Buffer; 3],
    ) -> Result<DeviceUpdate> {
        let pipeline = Pipeline::build(device, &UPDATE, &ShaderConfig::default())?;
        // Written through the queue, not mapped at creation: on a lost device a mapped
        // buffer's range cannot be had (wgpu panics), while a write is an error the
        // device reports.
        let words = constants(problem, law);
        let constants = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("update::constants"),
            size: (4 * words.len()).max(16) as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        queue.write_buffer(&constants, 0, bytemuck::cast_slice(&words));
        let size = (n as u64 * MOVED_BYTES).max(16);
        let moved = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("update::moved"),
            size,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("update::readback"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let status_pipeline = Pipeline::build(device, &STATUS, &ShaderConfig::default())?;
        let words = status_constants(problem);
        let status_constants = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("status::constants"),
            size: (4 * words.len()) as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        queue.write_buffer(&status_constants, 0, bytemuck::cast_slice(&words));
        let status = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("status::out"),
            size: STATUS_BYTES,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let group = pipeline.bind(
            device,
            &UPDATE,
            &[params, &constants, positions, values, &moved],
        );
        let status_group = status_pipeline.bind(
            device,
            &STATUS,
            &[
                params,
                &status_constants,
                positions,
                values,
                &moved,
                &status,
            ],
        );
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!("binding the update stage: {e}")));
        }
        Ok(DeviceUpdate {
            law,
            pipeline,
            group,
            moved,
            readback,
            status_pipeline,
            status_group,
            status,
        })
    }

    /// The law it computes.
    pub fn law(&self) -> DeviceLaw {
        self.law
    }

    /// Records the stage over `n` vehicles; its output is in [`DeviceUpdate::moved`].
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder, n: usize) {
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("update::pass"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&self.pipeline.pipeline);
            pass.set_bind_group(0, &self.group, &[]);
            let [x, y, z] = UPDATE.groups(n as u32, 1);
            pass.dispatch_workgroups(x, y, z);
        }
    }

    /// Records the status stage after [`DeviceUpdate::encode`]: its [`STATUS_BYTES`] are
    /// in [`DeviceUpdate::status`].
    pub fn encode_status(&self, encoder: &mut wgpu::CommandEncoder) {
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("status::pass"),
            timestamp_writes: None,
        });
        pass.set_pipeline(&self.status_pipeline.pipeline);
        pass.set_bind_group(0, &self.status_group, &[]);
        let [x, y, z] = STATUS.groups(1, 1);
        pass.dispatch_workgroups(x, y, z);
    }

    /// The status stage's output.
    pub fn status(&self) -> &wgpu::Buffer {
        &self.status
    }

    /// [`DeviceUpdate::encode`] and the copy of its output to [`DeviceUpdate::readback`].
    pub fn encode_for_readback(&self, encoder: &mut wgpu::CommandEncoder, n: usize) {
        self.encode(encoder, n);
        let bytes = n as u64 * MOVED_BYTES;
        encoder.copy_buffer_to_buffer(&self.moved, 0, &self.readback, 0, Some(bytes));
    }

    /// The stage's output: [`MOVED_BYTES`] per vehicle.
    pub fn moved(&self) -> &wgpu::Buffer {
        &self.moved
    }

    /// The buffer [`DeviceUpdate::encode_for_readback`] copies the output to.
    pub fn readback(&self) -> &wgpu::Buffer {
        &self.readback
    }

    /// `n` vehicles' output from the read-back buffer's bytes.
    pub fn parse(bytes: &[u8], n: usize) -> Moved {
        let word = |k: usize| bytemuck::pod_read_unaligned::<u32>(&bytes[4 * k..4 * k + 4]);
        Moved {
            lattice: (0..n)
                .map(|v| [word(4 * v) as i32, word(4 * v + 1) as i32])
                .collect(),
            steps: (0..n)
                .map(|v| {
                    f64::from_bits(u64::from(word(4 * v + 2)) | u64::from(word(4 * v + 3)) << 32)
                })
                .collect(),
        }
    }
}
