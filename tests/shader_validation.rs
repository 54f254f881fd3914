//! Every WGSL stage parses and validates with naga (no GPU needed), as written and with the
//! code generated for expression densities and costs and image densities spliced in, and
//! the shared structs have the same sizes in WGSL as in `shader_data.rs`. All failures are
//! reported at once.

use covgrid::gpu::pipelines::{ShaderConfig, STAGES};
use covgrid::shader_data::{DensityTerm, Edge, Params};

fn module(wgsl: &str) -> Result<naga::Module, String> {
    let module = naga::front::wgsl::parse_str(wgsl).map_err(|e| e.emit_to_string(wgsl))?;
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::empty(),
    )
    .validate(&module)
    .map_err(|e| e.emit_to_string(wgsl))?;
    Ok(module)
}

#[test]
fn every_stage_validates_with_naga() {
    let failures: Vec<String> = STAGES
        .iter()
        .filter_map(|stage| {
            module(&stage.wgsl(&ShaderConfig::default()))
                .err()
                .map(|e| format!("{}:\n{e}", stage.name))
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
fn every_stage_has_its_entry_point_and_bindings() {
    for stage in STAGES {
        let m = module(&stage.wgsl(&ShaderConfig::default())).unwrap();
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

#[test]
fn shared_structs_have_the_same_size_in_wgsl_and_rust() {
    let m = module(&STAGES[0].wgsl(&ShaderConfig::default())).unwrap();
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
        let config = ShaderConfig::for_problem(&s.problem);
        assert!(!config.blocks.is_empty(), "{density}: nothing generated");
        for stage in STAGES {
            let source = stage.wgsl(&config);
            // The splice happened: each block's code is in the stage that has its block.
            for (name, code) in &config.blocks {
                if stage
                    .wgsl(&ShaderConfig::default())
                    .contains(&format!("// generated({name})"))
                {
                    assert!(
                        source.contains(code.as_str()),
                        "{}: {name} not spliced",
                        stage.name
                    );
                }
            }
            if let Err(e) = module(&source) {
                failures.push(format!("{} with {density} / {cost}:\n{e}", stage.name));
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
