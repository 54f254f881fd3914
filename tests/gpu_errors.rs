//! The GPU backend fails with clear errors, never a panic: problems beyond the adapter's
//! limits are refused before anything is allocated, a broken shader names its stage, and
//! a device lost mid-run (destroyed through the `Gpu` handle the backend shares) ends the
//! next iteration, and a run, with the backend's error.

mod common;

use std::sync::atomic::AtomicBool;

use covgrid::backend::Backend;
use covgrid::gpu::pipelines::{Binding, Pipeline, ShaderConfig, Stage};
use covgrid::gpu::{choose_adapter, Gpu, GpuBackend};
use covgrid::grid::LatticePoint;
use covgrid::run_folder::run_to_folder;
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
        includes: &[],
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

/// A backend on a device that the returned handle (a clone sharing the device) can destroy.
fn backend_and_handle(
    adapter: wgpu::Adapter,
    s: &covgrid::scenario::Scenario,
) -> (GpuBackend, Gpu) {
    let gpu = Gpu::open(adapter).expect("a device");
    let handle = gpu.clone();
    let backend = GpuBackend::with_gpu(gpu, &s.problem, s.positions.len()).expect("a backend");
    (backend, handle)
}

#[test]
fn an_iteration_on_a_lost_device_is_the_backends_error() {
    let Some(adapter) = adapter("an_iteration_on_a_lost_device_is_the_backends_error") else {
        return;
    };
    let s = common::unit_square(64, &[[0.25, 0.25], [0.75, 0.5]], "");
    let lattice: Vec<LatticePoint> = s
        .positions
        .iter()
        .map(|&p| s.problem.grid.snap(p))
        .collect();
    let (mut backend, handle) = backend_and_handle(adapter, &s);
    let before = backend
        .evaluate(&lattice)
        .expect("an iteration before the loss");
    assert_eq!(before.len(), 2);
    handle.device.destroy();
    for attempt in 0..2 {
        match backend.evaluate(&lattice) {
            Err(e @ Error::Gpu(_)) => {
                // wgpu refuses the submission on a destroyed device; the error names the
                // cause the device reported, not the failed wait.
                let message = e.to_string();
                assert!(
                    message.contains("device lost"),
                    "attempt {attempt}: {message}"
                );
                assert_eq!(e.exit_code(), 1);
            }
            Err(e) => panic!("attempt {attempt}: expected a GPU error, got {e}"),
            Ok(_) => panic!("attempt {attempt}: an iteration on a destroyed device succeeded"),
        }
    }
    assert!(
        backend.owners().is_err(),
        "owners read from a destroyed device"
    );
}

#[test]
fn a_run_on_a_lost_device_fails_with_exit_1_and_leaves_no_summary() {
    let Some(adapter) = adapter("a_run_on_a_lost_device_fails_with_exit_1_and_leaves_no_summary")
    else {
        return;
    };
    let s = common::unit_square(
        64,
        &[[0.25, 0.25], [0.75, 0.5]],
        "[control]\niterations = 5\n[output]\nframes_every = 0\n",
    );
    let (mut backend, handle) = backend_and_handle(adapter, &s);
    handle.device.destroy();
    let dir = common::scratch("lost-device-run");
    let result = run_to_folder(&s, &dir, &mut backend, &mut (), &AtomicBool::new(false));
    match result {
        Err(e @ Error::Gpu(_)) => {
            assert!(e.to_string().contains("device lost"), "{e}");
            assert_eq!(e.exit_code(), 1);
        }
        Err(e) => panic!("expected a GPU error, got {e}"),
        Ok(_) => panic!("a run on a destroyed device finished"),
    }
    assert!(
        !dir.join("summary.json").exists(),
        "a failed run left a summary"
    );
    assert!(!dir.join("cost.csv").exists(), "a failed run left results");
}
