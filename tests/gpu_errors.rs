//! The GPU backend fails with clear errors, never a panic: problems beyond the adapter's
//! limits are refused before anything is allocated, and a broken shader names its stage.

mod common;

use covgrid::gpu::pipelines::{Binding, Pipeline, ShaderConfig, Stage};
use covgrid::gpu::{choose_adapter, Gpu, GpuBackend};
use covgrid::Error;

fn adapter(test: &str) -> Option<wgpu::Adapter> {
    match choose_adapter(false) {
        Ok(a) => Some(a),
        Err(e) => {
            common::skip(test, &e.to_string());
            None
        }
    }
}

#[test]
fn a_grid_beyond_the_storage_binding_limit_is_refused() {
    let Some(adapter) = adapter("a_grid_beyond_the_storage_binding_limit_is_refused") else {
        return;
    };
    // A 1 MiB binding limit: the 1024×1024 owner grid needs 4 MiB.
    let limits = wgpu::Limits {
        max_storage_buffer_binding_size: 1 << 20,
        ..adapter.limits()
    };
    let gpu = Gpu::open_with_limits(adapter, limits).expect("a device with tighter limits");
    let s = common::unit_square(1024, &[[0.5, 0.5]], "");
    match GpuBackend::with_gpu(gpu, &s.problem, 1) {
        Err(Error::TooLarge(message)) => {
            assert!(
                message.contains("1024×1024") && message.contains("1 MiB"),
                "{message}"
            );
            assert_eq!(Error::TooLarge(message).exit_code(), 2);
        }
        Err(e) => panic!("expected TooLarge, got {e}"),
        Ok(_) => panic!("a 4 MiB owner grid was accepted under a 1 MiB binding limit"),
    }
}

#[test]
fn a_shader_error_is_an_error_naming_the_stage() {
    let Some(adapter) = adapter("a_shader_error_is_an_error_naming_the_stage") else {
        return;
    };
    let gpu = Gpu::open(adapter).expect("a device");
    let broken = Stage {
        name: "broken",
        source: "@compute @workgroup_size(1) fn broken() { let x: u32 = 1.5; }",
        bindings: &[Binding::Params],
        workgroup: [1, 1],
        cells_per_invocation: [1, 1],
        blocks: &[],
    };
    match Pipeline::build(&gpu.device, &broken, &ShaderConfig::default()) {
        Err(Error::Gpu(message)) => assert!(message.contains("broken"), "{message}"),
        Err(e) => panic!("expected a GPU error, got {e}"),
        Ok(_) => panic!("a shader with a type error built"),
    }
    gpu.errors
        .check()
        .expect("the scoped error is not also reported as uncaptured");
}
