//! The stage table: each WGSL stage with its bindings, workgroup size, dispatch size and
//! generated blocks, and the compute pipelines built from it once per run.
//!
//! A stage's source is `common.wgsl` followed by the stage's file, with each
//! `// generated(NAME)` … `// end generated(NAME)` block replaced: `prelude` (in
//! `common.wgsl`) by the constants WGSL shares with Rust, written from their Rust values
//! ([`prelude`]), and the stage's other blocks by the problem's code for them
//! ([`ShaderConfig`]): an expression density's or cost's tape as WGSL (`expr::wgsl`), an
//! image's shape as constants. A block the config does not name keeps its stand-in, so
//! every stage also validates without a problem; a block a stage declares but its source
//! lacks, or a config block no stage declares, is an error.

use crate::expr::{self, literal};
use crate::problem::Problem;
use crate::shader_data::{
    Params, ACCUMULATOR_WORDS, OUTSIDE, STRIP, SUM_COUNT, TABLE_BITS, TABLE_CAPACITY, TILE,
    UNASSIGNED, VALUE_WORDS,
};
use crate::{Error, Result};

/// How a stage sees one binding.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Binding {
    /// `var<uniform>` holding [`Params`].
    Params,
    /// `var<storage, read>`: an array of elements of this many bytes, or one struct of
    /// this many bytes.
    Read(u32),
    /// `var<storage, read_write>`: an array of elements of this many bytes, or one struct
    /// of this many bytes.
    ReadWrite(u32),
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
    /// Invocations per workgroup along x and y (`WORKGROUP_X`, `WORKGROUP_Y` in the
    /// stage's prelude).
    pub workgroup: [u32; 2],
    /// Cells one invocation covers along x and y.
    pub cells_per_invocation: [u32; 2],
    /// The `generated(NAME)` blocks of the stage's source and common.wgsl, besides `prelude`.
    pub blocks: &'static [&'static str],
    /// Shared sources placed between common.wgsl and the stage's own (e.g. [`F64_WORDS`]).
    pub includes: &'static [&'static str],
}

/// Declarations shared by every stage.
pub const COMMON: &str = include_str!("../../shaders/common.wgsl");

/// `f64` values read from pairs of `u32` words, and products kept out of fused multiply-adds:
/// the helpers of the stages that compute in `f64` (update, status).
pub const F64_WORDS: &str = include_str!("../../shaders/f64_words.wgsl");

use Binding::{Params as P, Read as R, ReadWrite as W};

/// Bytes of one owner, one `atomic<u32>` accumulator word, one `f32` texel.
const WORD: u32 = 4;
/// Bytes of a lattice position (`vec2<i32>`).
const POINT: u32 = 8;
const EDGE: u32 = std::mem::size_of::<crate::shader_data::Edge>() as u32;
const TERM: u32 = std::mem::size_of::<crate::shader_data::DensityTerm>() as u32;
const GRID: u32 = std::mem::size_of::<crate::shader_data::BucketGrid>() as u32;
const BUCKET_CONFIG: u32 = std::mem::size_of::<crate::shader_data::BucketConfig>() as u32;

/// Stage 1: inside/outside per cell (once per run).
pub const RASTERIZE: Stage = Stage {
    name: "rasterize",
    source: include_str!("../../shaders/rasterize.wgsl"),
    // params, edges, polygon_starts, owners
    bindings: &[P, R(EDGE), R(WORD), W(WORD)],
    workgroup: [8, 8],
    cells_per_invocation: [1, 1],
    blocks: &["wide_int", "cost_expr"],
    includes: &[],
};

/// Stage 2: nearest vehicle per cell, one workgroup per `TILE × TILE` tile.
pub const ASSIGN: Stage = Stage {
    name: "assign",
    source: include_str!("../../shaders/assign.wgsl"),
    // params, positions, bucket_starts, bucket_vehicles, owners, bucket_grid
    bindings: &[P, R(POINT), R(WORD), R(WORD), W(WORD), R(GRID)],
    workgroup: [TILE, TILE],
    cells_per_invocation: [1, 1],
    blocks: &["wide_int", "cost_expr"],
    includes: &[],
};

/// Stage 3: per-vehicle sums, one invocation per strip of `STRIP` cells of a row, one
/// workgroup per tile of `8·STRIP × 8` cells (its owners summed in workgroup memory).
pub const REDUCE: Stage = Stage {
    name: "reduce",
    source: include_str!("../../shaders/reduce.wgsl"),
    // params, positions, density_terms, owners, accumulators, density_samples
    bindings: &[P, R(POINT), R(TERM), R(WORD), W(WORD), R(WORD)],
    workgroup: [8, 8],
    cells_per_invocation: [STRIP, 1],
    blocks: &[
        "wide_int",
        "reduce_table",
        "cost_expr",
        "density_expr",
        "density_image_shape",
    ],
    includes: &[],
};

/// Stage 4: each vehicle's sums as `f64` bit patterns, one invocation per vehicle (sized
/// by `groups(vehicles, 1)`).
pub const CONVERT: Stage = Stage {
    name: "convert",
    source: include_str!("../../shaders/convert.wgsl"),
    // params, accumulators, values
    bindings: &[P, R(WORD), W(WORD)],
    workgroup: [64, 1],
    cells_per_invocation: [1, 1],
    blocks: &["wide_int", "cost_expr"],
    includes: &[],
};

/// The bucket grid built on the device (`gpu::buckets`), before `assign` each iteration:
/// one source of several entry points (`bucket_bounds`, …, `bucket_starts`), each built
/// with the layout of the bindings it uses. Not among [`STAGES`]: its dispatches are
/// sized by the vehicle count, not the grid.
pub const BUCKETS: Stage = Stage {
    name: "buckets",
    source: include_str!("../../shaders/buckets.wgsl"),
    // config, positions, bounds, grid, table, keys_in, values_in, keys_out, values_out,
    // hist, totals, starts
    bindings: &[
        R(BUCKET_CONFIG),
        R(POINT),
        W(WORD),
        W(GRID),
        W(WORD),
        R(WORD),
        R(WORD),
        W(WORD),
        W(WORD),
        W(WORD),
        W(WORD),
        W(WORD),
    ],
    workgroup: [256, 1],
    cells_per_invocation: [1, 1],
    blocks: &[],
    includes: &[],
};

/// Every stage, in the order an iteration runs them.
pub const STAGES: [Stage; 4] = [RASTERIZE, ASSIGN, REDUCE, CONVERT];

/// The control law's update on the device, one invocation per vehicle (sized by
/// `groups(vehicles, 1)`), after `convert`. Not among [`STAGES`]: it computes in `f64` and
/// needs [`UPDATE_FEATURES`], so it is built only on a device that has them
/// (`GpuBackend::update_on_device`) and validated with naga's `FLOAT64` capability
/// (`tests/gpu_update.rs`).
pub const UPDATE: Stage = Stage {
    name: "update",
    source: include_str!("../../shaders/update.wgsl"),
    // params, constants, positions (updated in place), values, moved
    bindings: &[P, R(WORD), W(POINT), R(WORD), W(WORD)],
    workgroup: [64, 1],
    cells_per_invocation: [1, 1],
    blocks: &[],
    includes: &[F64_WORDS],
};

/// The slot's status after the update (`shaders/status.wgsl`, twin `backend::status`): one
/// workgroup of `backend::status::LANES` invocations (dispatched as `groups(1, 1)`). Not
/// among [`STAGES`], for the update stage's reasons (it computes in `f64`).
pub const STATUS: Stage = Stage {
    name: "status",
    source: include_str!("../../shaders/status.wgsl"),
    // params, constants, positions (moved), values, moved, status
    bindings: &[P, R(WORD), R(POINT), R(WORD), R(WORD), W(WORD)],
    workgroup: [crate::backend::status::LANES as u32, 1],
    cells_per_invocation: [1, 1],
    blocks: &[],
    includes: &[F64_WORDS],
};

/// What the update stage needs: `f64` arithmetic, and 64-bit integers to assemble `f64`
/// values from 32-bit words.
pub const UPDATE_FEATURES: wgpu::Features =
    wgpu::Features::SHADER_F64.union(wgpu::Features::SHADER_INT64);

impl Stage {
    /// Workgroups to dispatch over a `width × height` grid.
    pub fn groups(&self, width: u32, height: u32) -> [u32; 3] {
        let along = |cells: u32, k: usize| {
            cells
                .div_ceil(self.cells_per_invocation[k])
                .div_ceil(self.workgroup[k])
        };
        [along(width, 0), along(height, 1), 1]
    }
}

/// The constants WGSL shares with Rust, from their Rust values: the cell markers, the
/// lattice, the stages' tiles and strips, the accumulator's layout, the kind codes, and
/// `stage`'s workgroup size.
pub fn prelude(stage: &Stage) -> String {
    let quantities: Vec<String> = crate::fixed::QUANTITY_OF_SUM
        .iter()
        .map(|q| format!("{q}u"))
        .collect();
    let mut out = String::new();
    let mut constant = |name: &str, ty: &str, value: String| {
        out.push_str(&format!("const {name}: {ty} = {value};\n"));
    };
    let u = |v: u32| format!("{v}u");
    constant("OUTSIDE", "u32", u(OUTSIDE));
    constant("UNASSIGNED", "u32", u(UNASSIGNED));
    constant("SUBCELL", "i32", crate::grid::SUBCELL.to_string());
    constant("TILE", "u32", u(TILE));
    constant("STRIP", "u32", u(STRIP));
    constant("TABLE_BITS", "u32", u(TABLE_BITS));
    constant("TABLE_CAPACITY", "u32", u(TABLE_CAPACITY));
    constant("SUM_COUNT", "u32", u(SUM_COUNT as u32));
    constant("ACCUMULATOR_WORDS", "u32", u(ACCUMULATOR_WORDS as u32));
    constant("VALUE_WORDS", "u32", u(VALUE_WORDS as u32));
    constant(
        "QUANTITY_OF_SUM",
        &format!("array<u32, {SUM_COUNT}>"),
        format!("array<u32, {SUM_COUNT}>({})", quantities.join(", ")),
    );
    {
        use crate::metric::kind;
        constant("METRIC_L2", "u32", u(kind::L2));
        constant("METRIC_L1", "u32", u(kind::L1));
        constant("METRIC_LINF", "u32", u(kind::LINF));
    }
    {
        use crate::density::kind;
        constant("DENSITY_UNIFORM", "u32", u(kind::UNIFORM));
        constant("DENSITY_GAUSSIAN", "u32", u(kind::GAUSSIAN));
        constant("DENSITY_EXPONENTIAL", "u32", u(kind::EXPONENTIAL));
        constant("DENSITY_EXPRESSION", "u32", u(kind::EXPRESSION));
        constant("DENSITY_IMAGE", "u32", u(kind::IMAGE));
    }
    {
        use crate::cost::kind;
        constant("COST_SQUARED", "u32", u(kind::SQUARED));
        constant("COST_DISTANCE", "u32", u(kind::DISTANCE));
        constant("COST_EXPONENTIAL", "u32", u(kind::EXPONENTIAL));
        constant("COST_POWER", "u32", u(kind::POWER));
        constant("COST_EXPRESSION", "u32", u(kind::EXPRESSION));
    }
    constant("WORKGROUP_X", "u32", u(stage.workgroup[0]));
    constant("WORKGROUP_Y", "u32", u(stage.workgroup[1]));
    out
}

/// The native 64-bit variants of the `wide_int` and `reduce_table` blocks.
pub const NATIVE64: &str = include_str!("../../shaders/native64.wgsl");

/// The blocks [`NATIVE64`] replaces.
pub const NATIVE64_BLOCKS: [&str; 2] = ["wide_int", "reduce_table"];

/// The body of block `name` in [`NATIVE64`].
fn native_block(name: &str) -> Result<String> {
    let begin = format!("// generated({name})\n");
    let end = format!("// end generated({name})");
    match (NATIVE64.find(&begin), NATIVE64.find(&end)) {
        (Some(b), Some(e)) if b + begin.len() <= e => Ok(NATIVE64[b + begin.len()..e].into()),
        _ => Err(Error::Gpu(format!(
            "shaders/native64.wgsl has no generated({name}) block"
        ))),
    }
}

/// How the stages do 64-bit and 128-bit integer arithmetic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum IntPath {
    /// `vec2<u32>` / `vec4<u32>` words with explicit carries: any adapter.
    Emulated,
    /// WGSL `u64`/`i64` and 64-bit atomics in workgroup memory: needs
    /// [`INT64_FEATURES`].
    Native,
}

impl IntPath {
    /// `"native"` or `"emulated"`.
    pub fn name(self) -> &'static str {
        match self {
            IntPath::Emulated => "emulated",
            IntPath::Native => "native",
        }
    }
}

/// The device features the [`IntPath::Native`] stages need.
pub const INT64_FEATURES: wgpu::Features =
    wgpu::Features::SHADER_INT64.union(wgpu::Features::SHADER_INT64_ATOMIC_ALL_OPS);

/// The problem-specific code spliced into the stages: `(block name, WGSL)`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ShaderConfig {
    pub blocks: Vec<(&'static str, String)>,
}

impl ShaderConfig {
    /// `self` with `path`'s arithmetic: for [`IntPath::Native`], the blocks of
    /// shaders/native64.wgsl; the emulated code is the stages' own.
    pub fn with_int_path(mut self, path: IntPath) -> Result<ShaderConfig> {
        if path == IntPath::Native {
            for name in NATIVE64_BLOCKS {
                self.blocks.push((name, native_block(name)?));
            }
        }
        Ok(self)
    }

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

/// `source` with the body of each of `blocks` replaced by its code (`None`: the stand-in
/// stays); a block whose markers are missing is an error.
fn splice(stage: &str, source: &str, blocks: &[(&str, Option<&str>)]) -> Result<String> {
    let mut out = source.to_string();
    for (name, code) in blocks {
        let begin = format!("// generated({name})\n");
        let end = format!("// end generated({name})");
        let (Some(b), Some(e)) = (out.find(&begin), out.find(&end)) else {
            return Err(Error::Gpu(format!(
                "the {stage} stage has no generated({name}) block"
            )));
        };
        let body = b + begin.len();
        if body > e {
            return Err(Error::Gpu(format!(
                "the {stage} stage's generated({name}) block ends before it begins"
            )));
        }
        if let Some(code) = code {
            out.replace_range(body..e, code);
        }
    }
    Ok(out)
}

impl Stage {
    /// The full WGSL source: common declarations, the stage's includes, then the stage,
    /// with the prelude and `config`'s blocks spliced in.
    pub fn wgsl(&self, config: &ShaderConfig) -> Result<String> {
        if let Some((name, _)) = config
            .blocks
            .iter()
            .find(|(name, _)| !STAGES.iter().any(|s| s.blocks.contains(name)))
        {
            return Err(Error::Gpu(format!(
                "no stage has a generated({name}) block"
            )));
        }
        let prelude = prelude(self);
        let mut blocks = vec![("prelude", Some(prelude.as_str()))];
        for name in self.blocks {
            let code = config.blocks.iter().find(|(n, _)| n == name);
            blocks.push((name, code.map(|(_, code)| code.as_str())));
        }
        let mut source = format!("{COMMON}\n");
        for include in self.includes {
            source.push_str(include);
            source.push('\n');
        }
        source.push_str(self.source);
        splice(self.name, &source, &blocks)
    }
}

/// A stage's pipeline and bind group layout.
pub struct Pipeline {
    pub layout: wgpu::BindGroupLayout,
    pub pipeline: wgpu::ComputePipeline,
}

impl Pipeline {
    /// Compiles `stage` on `device`, with `config`'s generated code.
    pub fn new(device: &wgpu::Device, stage: &Stage, config: &ShaderConfig) -> Result<Pipeline> {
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
                    Binding::Read(_) | Binding::ReadWrite(_) => wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Storage {
                            read_only: matches!(b, Binding::Read(_)),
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
            source: wgpu::ShaderSource::Wgsl(stage.wgsl(config)?.into()),
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(&label("pipeline")),
            layout: Some(&pipeline_layout),
            module: &module,
            entry_point: Some(stage.name),
            compilation_options: Default::default(),
            cache: None,
        });
        Ok(Pipeline { layout, pipeline })
    }

    /// Compiles `stage` like [`Pipeline::new`], turning a shader or validation error into
    /// an error that names the stage instead of a panic or a silently broken pipeline.
    pub fn build(device: &wgpu::Device, stage: &Stage, config: &ShaderConfig) -> Result<Pipeline> {
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let pipeline = Pipeline::new(device, stage, config);
        match pollster::block_on(scope.pop()) {
            Some(e) => Err(Error::Gpu(format!(
                "building the {} stage: {e}",
                stage.name
            ))),
            None => pipeline,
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
