//! The stage table: each WGSL stage with its bindings, workgroup size and CPU twin, and
//! the compute pipelines built from it once per run.

use crate::shader_data::Params;

/// How a stage sees one binding.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Binding {
    /// `var<uniform>` holding [`Params`].
    Params,
    /// `var<storage, read>`.
    Read,
    /// `var<storage, read_write>`.
    ReadWrite,
}

/// One compute stage.
#[derive(Debug, Clone, Copy)]
pub struct Stage {
    /// Name, entry point, and label prefix.
    pub name: &'static str,
    /// The stage's own WGSL (common.wgsl is prepended).
    pub source: &'static str,
    /// Bindings of group 0, in binding order.
    pub bindings: &'static [Binding],
    /// Invocations per workgroup along x and y.
    pub workgroup: [u32; 2],
    /// The CPU twin, for readers.
    pub cpu_twin: &'static str,
}

/// Declarations shared by every stage.
pub const COMMON: &str = include_str!("../../shaders/common.wgsl");

use Binding::{Params as P, Read as R, ReadWrite as W};

/// Stage 1: inside/outside per cell (once per run).
pub const RASTERIZE: Stage = Stage {
    name: "rasterize",
    source: include_str!("../../shaders/rasterize.wgsl"),
    // params, edges, polygon_starts, owners
    bindings: &[P, R, R, W],
    workgroup: [8, 8],
    cpu_twin: "src/cpu/rasterize.rs",
};

/// Stage 2: nearest vehicle per cell.
pub const ASSIGN: Stage = Stage {
    name: "assign",
    source: include_str!("../../shaders/assign.wgsl"),
    // params, positions, bucket_starts, bucket_vehicles, owners
    bindings: &[P, R, R, R, W],
    workgroup: [8, 8],
    cpu_twin: "src/cpu/assign.rs",
};

/// Stage 3: per-vehicle sums.
pub const REDUCE: Stage = Stage {
    name: "reduce",
    source: include_str!("../../shaders/reduce.wgsl"),
    // params, positions, density_terms, owners, accumulators
    bindings: &[P, R, R, R, W],
    workgroup: [64, 1],
    cpu_twin: "src/cpu/reduce.rs",
};

/// Every stage, in the order an iteration runs them.
pub const STAGES: [Stage; 3] = [RASTERIZE, ASSIGN, REDUCE];

/// Cells per reduce invocation (keep in sync with `STRIP` in reduce.wgsl).
pub const REDUCE_STRIP: u32 = 16;

impl Stage {
    /// The full WGSL source: common declarations, then the stage.
    pub fn wgsl(&self) -> String {
        format!("{COMMON}\n{}", self.source)
    }
}

/// A stage's pipeline and bind group layout.
pub struct Pipeline {
    pub layout: wgpu::BindGroupLayout,
    pub pipeline: wgpu::ComputePipeline,
}

impl Pipeline {
    /// Compiles `stage` on `device`.
    pub fn new(device: &wgpu::Device, stage: &Stage) -> Pipeline {
        let label = |what: &str| format!("{}::{what}", stage.name);
        let entries: Vec<wgpu::BindGroupLayoutEntry> = stage
            .bindings
            .iter()
            .enumerate()
            .map(|(k, b)| wgpu::BindGroupLayoutEntry {
                binding: k as u32,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: match b {
                    Binding::Params => wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: wgpu::BufferSize::new(
                            std::mem::size_of::<Params>() as u64
                        ),
                    },
                    Binding::Read | Binding::ReadWrite => wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Storage {
                            read_only: *b == Binding::Read,
                        },
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                },
                count: None,
            })
            .collect();
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some(&label("bind_group_layout")),
            entries: &entries,
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some(&label("pipeline_layout")),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(&label("shader")),
            source: wgpu::ShaderSource::Wgsl(stage.wgsl().into()),
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(&label("pipeline")),
            layout: Some(&pipeline_layout),
            module: &module,
            entry_point: Some(stage.name),
            compilation_options: Default::default(),
            cache: None,
        });
        Pipeline { layout, pipeline }
    }

    /// A bind group over `buffers`, in binding order.
    pub fn bind(
        &self,
        device: &wgpu::Device,
        stage: &Stage,
        buffers: &[&wgpu::Buffer],
    ) -> wgpu::BindGroup {
        assert_eq!(
            buffers.len(),
            stage.bindings.len(),
            "{}: binding count",
            stage.name
        );
        let entries: Vec<wgpu::BindGroupEntry> = buffers
            .iter()
            .enumerate()
            .map(|(k, b)| wgpu::BindGroupEntry {
                binding: k as u32,
                resource: b.as_entire_binding(),
            })
            .collect();
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(&format!("{}::bind_group", stage.name)),
            layout: &self.layout,
            entries: &entries,
        })
    }
}
