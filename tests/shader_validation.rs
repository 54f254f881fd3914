//! Every WGSL stage parses and validates with naga (no GPU needed), and the shared structs
//! have the same sizes in WGSL as in `shader_data.rs`. All failures are reported at once.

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
