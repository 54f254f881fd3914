//! Every WGSL stage parses and validates with naga (no GPU needed), as written and with the
//! code generated for expression densities and costs and image densities spliced in; each
//! stage's bindings have the kinds and element sizes of the stage table; the shared structs
//! have the same sizes in WGSL as in `shader_data.rs`; the generated prelude carries the
//! Rust values; and a missing generated block is an error. All failures are reported at once.
//! Each stage validates on both integer paths: emulated without any capability, native
//! (shaders/native64.wgsl spliced in) with naga's 64-bit integer and atomic capabilities.

use covgrid::gpu::pipelines::{
    prelude, Binding, IntPath, ShaderConfig, Stage, BUCKETS, NATIVE64_BLOCKS, REDUCE, STAGES,
};
use covgrid::shader_data::{BucketConfig, BucketGrid, DensityTerm, Edge, Params};

fn module(wgsl: &str) -> Result<naga::Module, String> {
    module_with(wgsl, naga::valid::Capabilities::empty())
}

/// The capabilities wgpu gives naga on a device with `pipelines::INT64_FEATURES`.
fn int64_capabilities() -> naga::valid::Capabilities {
    naga::valid::Capabilities::SHADER_INT64 | naga::valid::Capabilities::SHADER_INT64_ATOMIC_ALL_OPS
}

/// The module of `wgsl` validated for `path`: the emulated path needs no capability.
fn module_for(wgsl: &str, path: IntPath) -> Result<naga::Module, String> {
    match path {
        IntPath::Emulated => module(wgsl),
        IntPath::Native => module_with(wgsl, int64_capabilities()),
    }
}

const PATHS: [IntPath; 2] = [IntPath::Emulated, IntPath::Native];

fn config(path: IntPath) -> ShaderConfig {
    ShaderConfig::default().with_int_path(path).unwrap()
}

fn module_with(
    wgsl: &str,
    capabilities: naga::valid::Capabilities,
) -> Result<naga::Module, String> {
    let module = naga::front::wgsl::parse_str(wgsl).map_err(|e| e.emit_to_string(wgsl))?;
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), capabilities)
        .validate(&module)
        .map_err(|e| e.emit_to_string(wgsl))?;
    Ok(module)
}

#[test]
fn every_stage_validates_with_naga() {
    let failures: Vec<String> = PATHS
        .iter()
        .flat_map(|&path| STAGES.iter().map(move |stage| (path, stage)))
        .filter_map(|(path, stage)| {
            module_for(&stage.wgsl(&config(path)).unwrap(), path)
                .err()
                .map(|e| format!("{} ({path:?}):\n{e}", stage.name))
        })
        .collect();
    assert!(
        failures.is_empty(),
        "{} stage(s) failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn the_native_path_replaces_the_emulated_arithmetic_everywhere() {
    for stage in STAGES {
        let emulated = stage.wgsl(&config(IntPath::Emulated)).unwrap();
        let native = stage.wgsl(&config(IntPath::Native)).unwrap();
        // The emulated source needs no 64-bit capability; the native one needs it.
        assert!(
            emulated.contains("alias Fixed = vec4<u32>;"),
            "{}",
            stage.name
        );
        assert!(!emulated.contains("u64("), "{}", stage.name);
        assert!(
            native.contains("alias Fixed = vec2<u64>;"),
            "{}",
            stage.name
        );
        assert!(!native.contains("let a0 = a & 0xffffu;"), "{}", stage.name);
        assert!(
            module(&native).is_err(),
            "{}: the native source validated without the int64 capability",
            stage.name
        );
    }
    let reduce = REDUCE.wgsl(&config(IntPath::Native)).unwrap();
    assert!(
        reduce.contains("array<atomic<u64>"),
        "the table's sums are not u64"
    );
    for name in NATIVE64_BLOCKS {
        assert!(STAGES.iter().any(|s| s.blocks.contains(&name)), "{name}");
    }
}

#[test]
fn every_stage_has_its_entry_point_and_bindings() {
    for (path, stage) in PATHS
        .iter()
        .flat_map(|&p| STAGES.iter().map(move |s| (p, s)))
    {
        let m = module_for(&stage.wgsl(&config(path)).unwrap(), path).unwrap();
        let entry = m.entry_points.iter().find(|e| e.name == stage.name);
        let entry =
            entry.unwrap_or_else(|| panic!("{}: no entry point named after the stage", stage.name));
        assert_eq!(
            entry.workgroup_size[..2],
            stage.workgroup,
            "{}: workgroup size",
            stage.name
        );
        let bound = m
            .global_variables
            .iter()
            .filter(|(_, v)| v.binding.is_some())
            .count();
        assert_eq!(bound, stage.bindings.len(), "{}: binding count", stage.name);
    }
}

/// How `m`'s bindings differ from `stage`'s table: each binding's address space and access
/// (uniform, read-only or read-write storage) and size (the uniform's struct, the storage
/// array's element stride or the storage struct's size).
fn binding_mismatches(stage: &Stage, m: &naga::Module) -> Vec<String> {
    let mut found = Vec::new();
    for (_, var) in m.global_variables.iter() {
        let Some(binding) = &var.binding else {
            continue;
        };
        let inner = &m.types[var.ty].inner;
        let kind = match var.space {
            naga::AddressSpace::Uniform => Some(Binding::Params),
            naga::AddressSpace::Storage { access } => {
                let stride = match inner {
                    naga::TypeInner::Array { stride, .. } => *stride,
                    naga::TypeInner::Struct { span, .. } => *span,
                    _ => 0,
                };
                if access.contains(naga::StorageAccess::STORE) {
                    Some(Binding::ReadWrite(stride))
                } else {
                    Some(Binding::Read(stride))
                }
            }
            _ => None,
        };
        let expected = stage.bindings.get(binding.binding as usize);
        let name = var.name.as_deref().unwrap_or("?");
        if binding.group != 0 || expected.is_none() {
            found.push(format!(
                "{}: {name} at group {} binding {} is not in the table",
                stage.name, binding.group, binding.binding
            ));
            continue;
        }
        if kind.as_ref() != expected {
            found.push(format!(
                "{}: {name} (binding {}) is {kind:?} in WGSL, {expected:?} in the table",
                stage.name, binding.binding
            ));
        }
        if kind == Some(Binding::Params) {
            let size = inner.size(m.to_ctx()) as usize;
            if size != std::mem::size_of::<Params>() {
                found.push(format!(
                    "{}: {name} holds {size} bytes, Params {}",
                    stage.name,
                    std::mem::size_of::<Params>()
                ));
            }
        }
    }
    let bound = m
        .global_variables
        .iter()
        .filter(|(_, v)| v.binding.is_some())
        .count();
    if bound != stage.bindings.len() {
        found.push(format!(
            "{}: {bound} bindings in WGSL, {} in the table",
            stage.name,
            stage.bindings.len()
        ));
    }
    found
}

#[test]
fn every_binding_has_the_kind_and_size_of_the_stage_table() {
    let failures: Vec<String> = PATHS
        .iter()
        .flat_map(|&path| STAGES.iter().map(move |stage| (path, stage)))
        .flat_map(|(path, stage)| {
            let m = module_for(&stage.wgsl(&config(path)).unwrap(), path).unwrap();
            binding_mismatches(stage, &m)
        })
        .collect();
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn the_bucket_stage_validates_with_its_entry_points_and_bindings() {
    // It uses 32-bit integers only: the same source on both integer paths.
    let m = module(&BUCKETS.wgsl(&ShaderConfig::default()).unwrap()).unwrap();
    let failures = binding_mismatches(&BUCKETS, &m);
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    let names: Vec<&str> = m.entry_points.iter().map(|e| e.name.as_str()).collect();
    for name in [
        "bucket_bounds",
        "bucket_shape",
        "bucket_mark",
        "bucket_keys",
        "bucket_count",
        "bucket_scan",
        "bucket_scan_totals",
        "bucket_scatter",
        "bucket_starts",
    ] {
        assert!(names.contains(&name), "no entry point {name}: {names:?}");
    }
    // The grid's shape is one struct of BucketGrid's size (binding 3).
    let mut bindings = BUCKETS.bindings.to_vec();
    bindings[3] = Binding::ReadWrite(20);
    let wrong = Stage {
        bindings: Box::leak(bindings.into_boxed_slice()),
        ..BUCKETS
    };
    assert_eq!(binding_mismatches(&wrong, &m).len(), 1);
}

#[test]
fn a_binding_unlike_the_table_is_found() {
    let m = module(&REDUCE.wgsl(&ShaderConfig::default()).unwrap()).unwrap();
    // positions (binding 1) as 4-byte elements, owners (binding 3) as read-write.
    let mut bindings = REDUCE.bindings.to_vec();
    bindings[1] = Binding::Read(4);
    bindings[3] = Binding::ReadWrite(4);
    let wrong = Stage {
        bindings: Box::leak(bindings.into_boxed_slice()),
        ..REDUCE
    };
    let found = binding_mismatches(&wrong, &m);
    assert_eq!(found.len(), 2, "{found:?}");
    assert!(found[0].contains("positions"), "{found:?}");
    assert!(found[1].contains("owners"), "{found:?}");
    let fewer = Stage {
        bindings: &REDUCE.bindings[..5],
        ..REDUCE
    };
    assert!(!binding_mismatches(&fewer, &m).is_empty());
}

#[test]
fn the_prelude_carries_the_rust_values() {
    use covgrid::shader_data::{ACCUMULATOR_WORDS, OUTSIDE, STRIP, SUM_COUNT, TILE};
    for stage in STAGES {
        let m = module(&stage.wgsl(&ShaderConfig::default()).unwrap()).unwrap();
        let value = |name: &str| -> u64 {
            let (_, c) = m
                .constants
                .iter()
                .find(|(_, c)| c.name.as_deref() == Some(name))
                .unwrap_or_else(|| panic!("{}: no constant {name}", stage.name));
            match m.global_expressions[c.init] {
                naga::Expression::Literal(naga::Literal::U32(v)) => u64::from(v),
                naga::Expression::Literal(naga::Literal::I32(v)) => v as u64,
                ref e => panic!("{name}: {e:?}"),
            }
        };
        assert_eq!(value("TILE"), u64::from(TILE));
        assert_eq!(value("STRIP"), u64::from(STRIP));
        assert_eq!(
            value("TABLE_CAPACITY"),
            u64::from(covgrid::shader_data::TABLE_CAPACITY)
        );
        assert_eq!(
            1u64 << value("TABLE_BITS"),
            u64::from(covgrid::shader_data::TABLE_CAPACITY)
        );
        assert_eq!(value("SUM_COUNT"), SUM_COUNT as u64);
        assert_eq!(value("ACCUMULATOR_WORDS"), ACCUMULATOR_WORDS as u64);
        assert_eq!(value("OUTSIDE"), u64::from(OUTSIDE));
        assert_eq!(value("SUBCELL"), covgrid::grid::SUBCELL as u64);
        assert_eq!(value("METRIC_LINF"), u64::from(covgrid::metric::kind::LINF));
        assert_eq!(
            value("DENSITY_IMAGE"),
            u64::from(covgrid::density::kind::IMAGE)
        );
        assert_eq!(
            value("COST_EXPRESSION"),
            u64::from(covgrid::cost::kind::EXPRESSION)
        );
        assert_eq!(value("WORKGROUP_X"), u64::from(stage.workgroup[0]));
        assert_eq!(value("WORKGROUP_Y"), u64::from(stage.workgroup[1]));
        assert!(prelude(&stage).contains("const QUANTITY_OF_SUM"));
    }
}

#[test]
fn a_missing_generated_block_is_an_error() {
    // A stage that declares a block its source lacks.
    let lacking = Stage {
        blocks: &["cost_expr", "density_expr"],
        ..STAGES[0]
    };
    let e = lacking.wgsl(&ShaderConfig::default()).unwrap_err();
    assert!(e.to_string().contains("generated(density_expr)"), "{e}");
    // A config block that no stage has.
    let config = ShaderConfig {
        blocks: vec![("densty_expr", "fn f() {}".into())],
    };
    let e = REDUCE.wgsl(&config).unwrap_err();
    assert!(e.to_string().contains("densty_expr"), "{e}");
}

#[test]
fn shared_structs_have_the_same_size_in_wgsl_and_rust() {
    let m = module(&STAGES[0].wgsl(&ShaderConfig::default()).unwrap()).unwrap();
    let size_of = |name: &str| {
        m.types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some(name))
            .map(|(_, t)| t.inner.size(m.to_ctx()))
            .unwrap_or_else(|| panic!("struct {name} not in common.wgsl"))
    };
    assert_eq!(size_of("Params") as usize, std::mem::size_of::<Params>());
    assert_eq!(
        size_of("DensityTerm") as usize,
        std::mem::size_of::<DensityTerm>()
    );
    assert_eq!(size_of("Edge") as usize, std::mem::size_of::<Edge>());
    assert_eq!(
        size_of("BucketGrid") as usize,
        std::mem::size_of::<BucketGrid>()
    );
    let m = module(&BUCKETS.wgsl(&ShaderConfig::default()).unwrap()).unwrap();
    let config = m
        .types
        .iter()
        .find(|(_, t)| t.name.as_deref() == Some("BucketConfig"))
        .map(|(_, t)| t.inner.size(m.to_ctx()))
        .expect("struct BucketConfig in buckets.wgsl");
    assert_eq!(config as usize, std::mem::size_of::<BucketConfig>());
}

#[test]
fn a_broken_shader_is_reported() {
    // The validator above must not accept anything: a type error has to fail.
    assert!(module("fn f() -> u32 { return 1.5; }").is_err());
}

/// Scenarios whose stages carry generated code.
const GENERATED: [(&str, &str); 5] = [
    (
        "[density]\nkind = \"expression\"\nexpr = \"2 + sin(3*x) * cos(y - t) + abs(x - 0.5)^1.5 + atan2(y, x + 1)\"",
        "[cost]\nkind = \"expression\"\nexpr = \"clamp(x, 0.1, 0.4)^3 + pow(x + 1, x) + log10(1 + x^2) - min(x, tan(x / 4))\"",
    ),
    (
        "[density]\nkind = \"expression\"\nexpr = \"1\"",
        "[cost]\nkind = \"expression\"\nexpr = \"x\"",
    ),
    (
        "[density]\nkind = \"expression\"\nexpr = \"exp(-(x^2 + y^2) / 0.1) + 1e-3 * x^-2 * 0 + 0.5\"",
        "[cost]\nkind = \"expression\"\nexpr = \"max(x^2, 0.5 * x) - e^-x + pi\"",
    ),
    (
        "[density]\nkind = \"image\"\npath = \"IMAGE\"\ninvert = true\ngamma = 2.2",
        "[cost]\nkind = \"expression\"\nexpr = \"sqrt(x) * (1 + x)\"",
    ),
    (
        "[density]\nkind = \"expression\"\nexpr = \"1 + x*y*t\"",
        "[cost]\nkind = \"squared\"\n[metric]\nnorm = \"linf\"",
    ),
];

#[test]
fn generated_sources_validate_with_naga() {
    let image = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("covgrid-shader-{}.png", std::process::id()));
    image::GrayImage::from_fn(5, 3, |c, r| image::Luma([(40 * c + 30 * r) as u8]))
        .save(&image)
        .unwrap();
    let mut failures = Vec::new();
    for (density, cost) in GENERATED {
        let text = format!(
            "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n[grid]\nresolution = 32\n{}\n{cost}\n[vehicles]\ncount = 3\n",
            density.replace("IMAGE", &image.display().to_string())
        );
        let s = covgrid::scenario::parse(&text, std::path::Path::new("shader.toml"))
            .unwrap_or_else(|e| panic!("{e}"));
        let generated = ShaderConfig::for_problem(&s.problem);
        assert!(!generated.blocks.is_empty(), "{density}: nothing generated");
        for (path, stage) in PATHS
            .iter()
            .flat_map(|&p| STAGES.iter().map(move |s| (p, s)))
        {
            let config = generated.clone().with_int_path(path).unwrap();
            let source = stage.wgsl(&config).unwrap();
            // The splice happened: each block's code is in the stage that has its block.
            for (name, code) in &config.blocks {
                if stage
                    .wgsl(&ShaderConfig::default())
                    .unwrap()
                    .contains(&format!("// generated({name})"))
                {
                    assert!(
                        source.contains(code.as_str()),
                        "{}: {name} not spliced",
                        stage.name
                    );
                }
            }
            if let Err(e) = module_for(&source, path) {
                failures.push(format!(
                    "{} ({path:?}) with {density} / {cost}:\n{e}",
                    stage.name
                ));
            }
        }
    }
    let _ = std::fs::remove_file(&image);
    assert!(
        failures.is_empty(),
        "{} generated stage(s) failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
}
