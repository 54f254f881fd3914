//! The stage table: each WGSL stage with its bindings, workgroup size and CPU twin, and
//! the compute pipelines built from it once per run.
//!
//! A stage's source is `common.wgsl` followed by the stage's file, with each
//! `// generated(NAME)` … `// end generated(NAME)` block replaced by the problem's code for
//! it ([`ShaderConfig`]): an expression density's or cost's tape as WGSL (`expr::wgsl`),
//! an image's shape as constants. Without a replacement a block keeps its stand-in, so
//! every stage also validates on its own.

use crate::expr::{self, literal};
use crate::problem::Problem;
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
    // params, positions, density_terms, owners, accumulators, density_samples
    bindings: &[P, R, R, R, W, R],
    workgroup: [64, 1],
    cpu_twin: "src/cpu/reduce.rs",
};

/// Every stage, in the order an iteration runs them.
pub const STAGES: [Stage; 3] = [RASTERIZE, ASSIGN, REDUCE];

/// The problem-specific code spliced into the stages: `(block name, WGSL)`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ShaderConfig {
    pub blocks: Vec<(&'static str, String)>,
}

impl ShaderConfig {
    /// The blocks `problem` needs: its density expression, cost expression, image shape.
    pub fn for_problem(problem: &Problem) -> ShaderConfig {
        let mut blocks = Vec::new();
        if let Some(program) = &problem.density.program {
            blocks.push((
                "density_expr",
                program.wgsl("density_expr", &expr::DENSITY_VARS),
            ));
        }
        if let Some(program) = &problem.cost.program {
            blocks.push(("cost_expr", program.wgsl("cost_expr", &expr::COST_VARS)));
        }
        if let Some(image) = &problem.density.image {
            blocks.push((
                "density_image_shape",
                format!(
                    "const IMAGE_COLS: u32 = {}u;\nconst IMAGE_ROWS: u32 = {}u;\nconst IMAGE_SCALE: vec2<f32> = vec2<f32>({}, {});\n",
                    image.cols,
                    image.rows,
                    literal(f64::from(image.scale[0])),
                    literal(f64::from(image.scale[1]))
                ),
            ));
        }
        ShaderConfig { blocks }
    }
}

/// `source` with the body of every `generated(NAME)` block that `config` names replaced.
fn splice(source: &str, config: &ShaderConfig) -> String {
    let mut out = source.to_string();
    for (name, code) in &config.blocks {
        let begin = format!("// generated({name})\n");
        let end = format!("// end generated({name})");
        if let (Some(b), Some(e)) = (out.find(&begin), out.find(&end)) {
            let body = b + begin.len();
            assert!(body <= e, "generated({name}): end before begin");
            out.replace_range(body..e, code);
        }
    }
    out
}

impl Stage {
    /// The full WGSL source: common declarations, then the stage, with `config`'s blocks.
    pub fn wgsl(&self, config: &ShaderConfig) -> String {
        splice(&format!("{COMMON}\n{}", self.source), config)
    }
}

/// A stage's pipeline and bind group layout.
pub struct Pipeline {
    pub layout: wgpu::BindGroupLayout,
    pub pipeline: wgpu::ComputePipeline,
}

impl Pipeline {
    /// Compiles `stage` on `device`, with `config`'s generated code.
    pub fn new(device: &wgpu::Device, stage: &Stage, config: &ShaderConfig) -> Pipeline {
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
            source: wgpu::ShaderSource::Wgsl(stage.wgsl(config).into()),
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

    /// Compiles `stage` like [`Pipeline::new`], turning a shader or validation error into
    /// an error that names the stage instead of a panic or a silently broken pipeline.
    pub fn build(
        device: &wgpu::Device,
        stage: &Stage,
        config: &ShaderConfig,
    ) -> crate::Result<Pipeline> {
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let pipeline = Pipeline::new(device, stage, config);
        match pollster::block_on(scope.pop()) {
            Some(e) => Err(crate::Error::Gpu(format!(
                "building the {} stage: {e}",
                stage.name
            ))),
            None => Ok(pipeline),
        }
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
