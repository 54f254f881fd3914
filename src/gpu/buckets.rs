//! The bucket grid built on the device (`shaders/buckets.wgsl`), word for word the CPU's
//! [`Buckets::build`], from the positions buffer, so that nothing about the vehicles'
//! grid is made or uploaded by the CPU.
//!
//! # How it works
//! [`GpuBuckets::new`] makes, once per run, the grid's buffers (its shape, a
//! [`BucketGrid`]; the bucket starts; the bucket lists), the scratch the build needs (the
//! bounding box, a hash table of the vehicles' lattice points with at least two slots per
//! vehicle, two sets of keys and values, the radix passes' digit counts and their block
//! totals), one pipeline per entry point of buckets.wgsl and their bind groups.
//! [`GpuBuckets::encode`] records one build into a command encoder: two clears (the
//! bounding box and the hash table), then one compute pass that dispatches, in order, the
//! bounding box, the shape, the marking of each point's lowest index, the keys (each
//! vehicle's bucket, or past the last bucket for a vehicle a lower index shadows), one
//! stable radix pass per 8 bits of the largest key (count, scan, scan of the totals,
//! scatter: [`GpuBuckets::radix_passes`], fixed per run by the vehicle count), and the
//! bucket starts. The last radix pass writes the sorted values into the bucket lists,
//! which [`GpuBuckets::vehicles`] names; the assign stage binds [`GpuBuckets::grid`],
//! [`GpuBuckets::starts`] and [`GpuBuckets::vehicles`]. Each entry point's loops are
//! bounded by a block of 256, a bisection or a few probes of the hash table, whatever the
//! crowd at one point or in one bucket (the shader's header says how).
//!
//! The buffers past what the CPU's grid holds (the starts after bucket `cols · rows`, the
//! lists after the listed vehicles: the shadowed ones, by index) are not read by the assign
//! stage. [`GpuBuckets::read`] brings the grid back as a [`Buckets`] (tests compare it with
//! the twin's).

use wgpu::util::DeviceExt;

use crate::buckets::Buckets;
use crate::shader_data::{BucketConfig, BucketGrid};
use crate::{Error, Result};

use super::device::Gpu;
use super::pipelines::{ShaderConfig, BUCKETS};

/// Vehicles per block of the radix passes (the shader's `BLOCK`, its workgroup size).
const BLOCK: u32 = 256;
/// Bits of a radix pass's digit (the shader's `RADIX` is `1 << DIGIT_BITS`).
const DIGIT_BITS: u32 = 8;

/// Bytes the build holds per vehicle, at most, besides the positions: the bucket lists
/// and their second buffer (8), two key buffers (8), the hash table (at most 16), the
/// digit counts (4, a block of 256 vehicles at least) and the bucket starts (2), plus a
/// few KiB for the smallest runs.
pub const BYTES_PER_VEHICLE: usize = 38;

/// One entry point of buckets.wgsl and the bindings it uses.
struct Step {
    name: &'static str,
    bindings: &'static [u32],
}

const BOUNDS: Step = Step {
    name: "bucket_bounds",
    bindings: &[0, 1, 2],
};
const SHAPE: Step = Step {
    name: "bucket_shape",
    bindings: &[0, 2, 3],
};
const MARK: Step = Step {
    name: "bucket_mark",
    bindings: &[0, 1, 4],
};
const KEYS: Step = Step {
    name: "bucket_keys",
    bindings: &[0, 1, 3, 4, 7, 8],
};
const COUNT: Step = Step {
    name: "bucket_count",
    bindings: &[0, 5, 9],
};
const SCAN: Step = Step {
    name: "bucket_scan",
    bindings: &[9, 10],
};
const SCAN_TOTALS: Step = Step {
    name: "bucket_scan_totals",
    bindings: &[0, 10],
};
const SCATTER: Step = Step {
    name: "bucket_scatter",
    bindings: &[0, 5, 6, 7, 8, 9, 10],
};
const STARTS: Step = Step {
    name: "bucket_starts",
    bindings: &[0, 3, 5, 11],
};

/// The entry points in the order [`GpuBuckets::encode`] first dispatches them.
const STEPS: [&Step; 9] = [
    &BOUNDS,
    &SHAPE,
    &MARK,
    &KEYS,
    &COUNT,
    &SCAN,
    &SCAN_TOTALS,
    &SCATTER,
    &STARTS,
];

/// The bucket grid's build on the device, for one run's vehicle count.
pub struct GpuBuckets {
    n: usize,
    grid: wgpu::Buffer,
    starts: wgpu::Buffer,
    /// The sorted values of the last radix pass: the bucket lists.
    vehicles: wgpu::Buffer,
    bounds: wgpu::Buffer,
    table: wgpu::Buffer,
    /// Each dispatch of a build: the pipeline, its bind group, its workgroups.
    dispatches: Vec<(usize, wgpu::BindGroup, u32)>,
    pipelines: Vec<wgpu::ComputePipeline>,
}

fn storage(
    device: &wgpu::Device,
    label: &str,
    bytes: u64,
    extra: wgpu::BufferUsages,
) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: bytes.max(16).next_multiple_of(4),
        usage: wgpu::BufferUsages::STORAGE | extra,
        mapped_at_creation: false,
    })
}

impl GpuBuckets {
    /// Radix passes for `n` vehicles: enough 8-bit digits for the largest key,
    /// [`Buckets::capacity`] (the key past the last bucket of the largest grid).
    pub fn radix_passes(n: usize) -> u32 {
        let bits = u32::BITS - (Buckets::capacity(n) as u32).leading_zeros();
        bits.div_ceil(DIGIT_BITS)
    }

    /// The build for `n` vehicles (at least 1) whose lattice positions the device holds in
    /// `positions` (`vec2<i32>` each).
    pub fn new(device: &wgpu::Device, n: usize, positions: &wgpu::Buffer) -> Result<GpuBuckets> {
        assert!(n > 0, "a bucket grid needs at least one vehicle");
        let blocks = (n as u32).div_ceil(BLOCK);
        let bucket_words = Buckets::capacity(n) as u64 + 1;
        let table_slots = (2 * n as u64).next_power_of_two();
        let limits = device.limits();
        let max_groups = limits.max_compute_workgroups_per_dimension;
        let start_groups = (bucket_words as u32).div_ceil(BLOCK);
        if blocks > max_groups || start_groups > max_groups {
            return Err(Error::TooLarge(format!(
                "{n} vehicles need {blocks} workgroups for the bucket grid; the device allows {max_groups}"
            )));
        }
        let binding_limit = limits
            .max_storage_buffer_binding_size
            .min(limits.max_buffer_size);
        if table_slots * 4 > binding_limit {
            return Err(Error::TooLarge(format!(
                "{n} vehicles need a {} MiB hash table for the bucket grid; the device binds at most {} MiB per buffer",
                (table_slots * 4) >> 20,
                binding_limit >> 20
            )));
        }
        let passes = Self::radix_passes(n);
        let words = |count: u64| 4 * count;
        let none = wgpu::BufferUsages::empty();
        let copy = wgpu::BufferUsages::COPY_SRC;
        let grid = storage(
            device,
            "buckets::grid",
            std::mem::size_of::<BucketGrid>() as u64,
            copy,
        );
        let starts = storage(device, "buckets::starts", words(bucket_words), copy);
        let vehicles = storage(device, "buckets::vehicles", words(n as u64), copy);
        let values_b = storage(device, "buckets::values_b", words(n as u64), none);
        let keys = [
            storage(device, "buckets::keys_a", words(n as u64), none),
            storage(device, "buckets::keys_b", words(n as u64), none),
        ];
        let values = [&vehicles, &values_b];
        let clear = wgpu::BufferUsages::COPY_DST;
        let bounds = storage(device, "buckets::bounds", 16, clear);
        let table = storage(device, "buckets::table", words(table_slots), clear);
        let hist = storage(
            device,
            "buckets::hist",
            words(u64::from(blocks) << DIGIT_BITS),
            none,
        );
        let totals = storage(device, "buckets::totals", words(u64::from(blocks)), none);
        let configs: Vec<wgpu::Buffer> = (0..passes)
            .map(|pass| {
                let config = BucketConfig {
                    vehicles: n as u32,
                    blocks,
                    shift: pass * DIGIT_BITS,
                    table_mask: (table_slots - 1) as u32,
                };
                device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("buckets::config"),
                    contents: bytemuck::bytes_of(&config),
                    usage: wgpu::BufferUsages::STORAGE,
                })
            })
            .collect();

        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let source = BUCKETS.wgsl(&ShaderConfig::default())?;
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("buckets::shader"),
            source: wgpu::ShaderSource::Wgsl(source.into()),
        });
        let pipelines: Vec<wgpu::ComputePipeline> = STEPS
            .iter()
            .map(|step| {
                device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some(&format!("buckets::{}", step.name)),
                    layout: None,
                    module: &module,
                    entry_point: Some(step.name),
                    compilation_options: Default::default(),
                    cache: None,
                })
            })
            .collect();
        // The keys and values a radix pass reads (`read`) and writes (`1 − read`); the
        // keys pass writes the set the first radix pass reads, chosen so that the last
        // one writes the bucket lists.
        let first = (passes % 2) as usize;
        let mut dispatches = Vec::new();
        let mut dispatch = |step: &Step, pass: usize, read: usize, groups: u32| {
            let index = STEPS
                .iter()
                .position(|s| s.name == step.name)
                .expect("every step is in STEPS");
            let buffer = |binding: u32| match binding {
                0 => &configs[pass],
                1 => positions,
                2 => &bounds,
                3 => &grid,
                4 => &table,
                5 => &keys[read],
                6 => values[read],
                7 => &keys[1 - read],
                8 => values[1 - read],
                9 => &hist,
                10 => &totals,
                11 => &starts,
                _ => unreachable!("buckets.wgsl has 12 bindings"),
            };
            let entries: Vec<wgpu::BindGroupEntry> = step
                .bindings
                .iter()
                .map(|&binding| wgpu::BindGroupEntry {
                    binding,
                    resource: buffer(binding).as_entire_binding(),
                })
                .collect();
            let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(&format!("buckets::{}::bind_group", step.name)),
                layout: &pipelines[index].get_bind_group_layout(0),
                entries: &entries,
            });
            dispatches.push((index, group, groups));
        };
        dispatch(&BOUNDS, 0, 0, blocks);
        dispatch(&SHAPE, 0, 0, 1);
        dispatch(&MARK, 0, 0, blocks);
        // The keys pass writes set `first` (its "read" is the other one).
        dispatch(&KEYS, 0, 1 - first, blocks);
        let mut read = first;
        for pass in 0..passes as usize {
            dispatch(&COUNT, pass, read, blocks);
            dispatch(&SCAN, pass, read, blocks);
            dispatch(&SCAN_TOTALS, pass, read, 1);
            dispatch(&SCATTER, pass, read, blocks);
            read = 1 - read;
        }
        debug_assert_eq!(read, 0, "the last radix pass writes the bucket lists");
        dispatch(&STARTS, 0, read, start_groups);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!("building the bucket grid's stage: {e}")));
        }
        Ok(GpuBuckets {
            n,
            grid,
            starts,
            vehicles,
            bounds,
            table,
            dispatches,
            pipelines,
        })
    }

    /// Records one build of the grid from the positions buffer: the clears, then one
    /// compute pass of every dispatch (timed by `timestamps` when given).
    pub fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        timestamps: Option<wgpu::ComputePassTimestampWrites<'_>>,
    ) {
        encoder.clear_buffer(&self.bounds, 0, None);
        encoder.clear_buffer(&self.table, 0, None);
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("buckets::pass"),
            timestamp_writes: timestamps,
        });
        for (pipeline, group, groups) in &self.dispatches {
            pass.set_pipeline(&self.pipelines[*pipeline]);
            pass.set_bind_group(0, group, &[]);
            pass.dispatch_workgroups(*groups, 1, 1);
        }
    }

    /// The grid's shape ([`BucketGrid`]), for the assign stage.
    pub fn grid(&self) -> &wgpu::Buffer {
        &self.grid
    }

    /// The bucket starts (`Buckets::starts`), for the assign stage.
    pub fn starts(&self) -> &wgpu::Buffer {
        &self.starts
    }

    /// The bucket lists (`Buckets::vehicles`), for the assign stage.
    pub fn vehicles(&self) -> &wgpu::Buffer {
        &self.vehicles
    }

    /// The largest buffer's bytes (the backend checks it against the binding limit).
    pub fn largest_buffer(&self) -> u64 {
        self.table.size()
    }

    /// The grid of the last build, read back (one submission and one map): what the assign
    /// stage reads, as a [`Buckets`].
    pub fn read(&self, gpu: &Gpu) -> Result<Buckets> {
        let device = &gpu.device;
        let parts = [&self.grid, &self.starts, &self.vehicles];
        let size: u64 = parts.iter().map(|b| b.size()).sum();
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("buckets::readback"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("buckets::read"),
        });
        let mut at = 0;
        for part in parts {
            encoder.copy_buffer_to_buffer(part, 0, &readback, at, Some(part.size()));
            at += part.size();
        }
        gpu.queue.submit(Some(encoder.finish()));
        let slice = readback.slice(..);
        let (sender, receiver) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = sender.send(r);
        });
        device
            .poll(wgpu::PollType::Wait {
                submission_index: None,
                timeout: Some(std::time::Duration::from_secs(300)),
            })
            .map_err(|e| Error::Gpu(format!("reading the bucket grid back: {e}")))?;
        match receiver.recv_timeout(std::time::Duration::from_secs(300)) {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(Error::Gpu(format!("mapping the bucket grid: {e}"))),
            Err(_) => {
                return Err(Error::Gpu(
                    "the bucket grid's read-back never completed".into(),
                ))
            }
        }
        let words: Vec<u32> = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| Error::Gpu(format!("reading a mapped buffer: {e}")))?;
            bytemuck::pod_collect_to_vec(&view)
        };
        readback.unmap();
        gpu.errors.check()?;
        let grid_words = (self.grid.size() / 4) as usize;
        let start_words = (self.starts.size() / 4) as usize;
        let shape: BucketGrid = bytemuck::pod_read_unaligned(bytemuck::cast_slice(
            &words[..std::mem::size_of::<BucketGrid>() / 4],
        ));
        let count = (shape.cols as usize).saturating_mul(shape.rows as usize);
        if count >= start_words || shape.size < 1 {
            return Err(Error::Gpu(format!(
                "the device's bucket grid is {}×{} buckets of side {}, more than its {} starts hold",
                shape.cols, shape.rows, shape.size, start_words
            )));
        }
        let starts = words[grid_words..grid_words + count + 1].to_vec();
        let listed = starts[count] as usize;
        if listed > self.n {
            return Err(Error::Gpu(format!(
                "the device's bucket grid lists {listed} of {} vehicles",
                self.n
            )));
        }
        let first = grid_words + start_words;
        Ok(Buckets {
            origin: shape.origin,
            size: shape.size,
            cols: shape.cols,
            rows: shape.rows,
            starts,
            vehicles: words[first..first + listed].to_vec(),
        })
    }
}
