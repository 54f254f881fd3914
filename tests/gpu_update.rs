//! The control law on the device (shaders/update.wgsl, `GpuBackend::update_on_device`):
//! over 50 iterations of the Lloyd and gradient laws, each fed its own last positions, the
//! device's next lattice positions, each vehicle's step and the largest step are the
//! CPU's `simulation::update` bit for bit, on both integer paths of the stages before it. The stage validates with
//! naga's `f64` capability (and not without it). Needs a GPU adapter with `f64` (lavapipe
//! has it); without one each case prints `SKIPPED` (fails with `COVGRID_REQUIRE_GPU=1`).

mod common;

use covgrid::backend::{cell_integrals, Backend};
use covgrid::gpu::pipelines::{IntPath, UPDATE};
use covgrid::gpu::update::DeviceLaw;
use covgrid::gpu::GpuBackend;
use covgrid::grid::LatticePoint;
use covgrid::scenario::Scenario;
use covgrid::simulation;

use common::trace::paths;
use common::{scenario, shared_gpu, skip, update_gpu, validate_stage};

#[test]
fn the_update_stage_validates_with_f64_and_only_with_it() {
    use naga::valid::Capabilities as C;
    validate_stage(&UPDATE, C::FLOAT64 | C::SHADER_INT64).unwrap();
    assert!(
        validate_stage(&UPDATE, C::SHADER_INT64).is_err(),
        "validated without f64"
    );
}

/// A scenario under `control` (the `[control]` table's body), with `density` and `cost`.
fn case(control: &str, density: &str, cost: &str, n: u32) -> Scenario {
    scenario(&format!(
        "[domain]\nboundary = [[0.0, 0.0], [1.5, 0.0], [1.5, 0.4], [0.7, 0.5], [0.9, 1.0], [0.0, 1.1]]\nobstacles = [[[0.2, 0.2], [0.4, 0.2], [0.3, 0.4]]]\n[grid]\nresolution = 96\n[density]\n{density}\n[cost]\n{cost}\n[control]\n{control}\ntolerance = 0.0\n[vehicles]\ncount = {n}\nseed = 5\n"
    ))
}

fn device_law(s: &Scenario) -> DeviceLaw {
    simulation::device_law(&s.file.control).expect("a device law")
}

/// Runs `iterations` updates of `s` from its snapped start, the device's against the
/// CPU's `simulation::update` of the same sums; `law` is what the device is told (the
/// scenario's own for the real test). Returns the first mismatch, and how many iterations
/// moved a vehicle.
fn compare(
    b: &mut GpuBackend,
    s: &Scenario,
    law: DeviceLaw,
    iterations: u32,
) -> (Option<String>, u32) {
    let grid = &s.problem.grid;
    let mut lattice: Vec<LatticePoint> = s.positions.iter().map(|&p| grid.snap(p)).collect();
    let mut moving = 0;
    for k in 0..iterations {
        b.set_time(f64::from(k) * s.file.control.dt);
        let sums = cell_integrals(b, &s.problem, &lattice).unwrap();
        let world: Vec<_> = lattice.iter().map(|&l| grid.to_world(l)).collect();
        let (next, max_step) = simulation::update(s, &world, &sums);
        let want: Vec<LatticePoint> = next.iter().map(|&p| grid.snap(p)).collect();
        let got = b
            .update_on_device(law)
            .unwrap()
            .expect("the device has f64");
        if let Some(v) = (0..want.len()).find(|&v| got.lattice[v] != want[v]) {
            let m = format!(
                "iteration {k}, vehicle {v}: device {:?}, CPU {:?}",
                got.lattice[v], want[v]
            );
            return (Some(m), moving);
        }
        // Each vehicle's step as simulation::step measures it: |snapped − p|.
        if let Some(v) = (0..want.len()).find(|&v| {
            let step = (grid.to_world(want[v]) - world[v]).length();
            got.steps[v].to_bits() != step.to_bits()
        }) {
            let m = format!(
                "iteration {k}, vehicle {v}: step {:e} on the device",
                got.steps[v]
            );
            return (Some(m), moving);
        }
        if got.max_step().to_bits() != max_step.to_bits() {
            let m = format!(
                "iteration {k}: largest step {:e} on the device, {max_step:e} on the CPU",
                got.max_step()
            );
            return (Some(m), moving);
        }
        moving += u32::from(max_step > 0.0);
        lattice = got.lattice;
    }
    (None, moving)
}

#[test]
fn the_device_update_equals_the_cpus_bit_for_bit_over_50_iterations() {
    let test = "the_device_update_equals_the_cpus_bit_for_bit_over_50_iterations";
    let Some(gpu) = update_gpu(test) else {
        return;
    };
    let gaussian = "kind = \"gaussian\"\ncomponents = [{ center = [0.3, 0.7], sigma = 0.2, weight = 2.0, velocity = [0.05, -0.02] }]";
    let cases = [
        (
            "law = \"lloyd\"\ngain = 1.0",
            "kind = \"uniform\"",
            "kind = \"squared\"",
            40,
        ),
        (
            "law = \"lloyd\"\ngain = 0.7",
            gaussian,
            "kind = \"squared\"",
            25,
        ),
        (
            "law = \"gradient\"\ndt = 2.0",
            gaussian,
            "kind = \"squared\"",
            30,
        ),
        (
            "law = \"gradient\"\ndt = 1.5",
            "kind = \"uniform\"",
            "kind = \"distance\"",
            20,
        ),
    ];
    let int_paths = paths(&gpu);
    for (control, density, cost, n) in cases {
        let s = case(control, density, cost, n);
        for &path in &int_paths {
            let mut b =
                GpuBackend::with_gpu_path(gpu.clone(), &s.problem, n as usize, path).unwrap();
            let (mismatch, moving) = compare(&mut b, &s, device_law(&s), 50);
            let at = format!("{test}: {control:?}, {cost}, {path:?}");
            assert_eq!(mismatch, None, "{at}");
            assert!(
                moving >= 10,
                "{at}: only {moving} iterations moved a vehicle"
            );
        }
    }
}

/// Lattice coordinates beyond 2^23 (grids of 128 cells or more across; here a 4096 × 1
/// strip, up to 2^28) round as the CPU's `f64::round` does: an `f64` `trunc` that
/// returns such values unchanged (lavapipe's, an `f32` threshold) snaps a target of
/// fraction 0.79 down instead of up at iteration 0.
#[test]
fn the_device_rounds_lattice_coordinates_beyond_2_to_the_23_as_the_cpu() {
    let test = "the_device_rounds_lattice_coordinates_beyond_2_to_the_23_as_the_cpu";
    let Some(gpu) = update_gpu(test) else {
        return;
    };
    let d = 1.0f64 / 4096.0;
    let s = scenario(&format!(
        "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, {d:?}], [0.0, {d:?}]]\n[grid]\nresolution = 4096\n[vehicles]\npositions = [[0.05, {h:?}], [0.15, {h:?}], [0.25, {h:?}], [0.35, {h:?}]]\n[control]\ntolerance = 0.0\n",
        h = d / 2.0
    ));
    assert!(s.problem.grid.lattice_extent()[0] > 1 << 23);
    for path in paths(&gpu) {
        let mut b = GpuBackend::with_gpu_path(gpu.clone(), &s.problem, 4, path).unwrap();
        let (mismatch, moving) = compare(&mut b, &s, DeviceLaw::Lloyd { gain: 1.0 }, 50);
        assert_eq!(mismatch, None, "{test}: {path:?}");
        assert!(
            moving >= 10,
            "{test}: {path:?}: only {moving} iterations moved"
        );
    }
}

#[test]
fn a_device_update_under_another_law_is_caught() {
    let test = "a_device_update_under_another_law_is_caught";
    let Some(gpu) = update_gpu(test) else {
        return;
    };
    let s = case(
        "law = \"lloyd\"\ngain = 1.0",
        "kind = \"uniform\"",
        "kind = \"squared\"",
        30,
    );
    for wrong in [
        DeviceLaw::Lloyd { gain: 0.9 },
        DeviceLaw::Gradient { dt: 1.0 },
    ] {
        let mut b =
            GpuBackend::with_gpu_path(gpu.clone(), &s.problem, 30, IntPath::Emulated).unwrap();
        let (mismatch, _) = compare(&mut b, &s, wrong, 3);
        assert!(
            mismatch.is_some(),
            "{test}: {wrong:?} matched Lloyd's gain 1"
        );
    }
}

#[test]
fn the_device_update_needs_values_first() {
    let test = "the_device_update_needs_values_first";
    let Some(gpu) = update_gpu(test) else {
        return;
    };
    let s = case(
        "law = \"lloyd\"",
        "kind = \"uniform\"",
        "kind = \"squared\"",
        5,
    );
    let lattice: Vec<LatticePoint> = s
        .positions
        .iter()
        .map(|&p| s.problem.grid.snap(p))
        .collect();
    let mut b = GpuBackend::with_gpu_path(gpu.clone(), &s.problem, 5, IntPath::Emulated).unwrap();
    let law = DeviceLaw::Lloyd { gain: 1.0 };
    assert!(
        b.update_on_device(law).is_err(),
        "{test}: before any evaluation"
    );
    b.evaluate(&lattice).unwrap();
    assert!(b.update_on_device(law).is_err(), "{test}: after evaluate");
    b.evaluate_values(&lattice).unwrap();
    assert!(b.update_on_device(law).unwrap().is_some(), "{test}");
}

#[test]
fn covgrid_info_says_whether_each_adapter_has_f64() {
    let test = "covgrid_info_says_whether_each_adapter_has_f64";
    let gpu = match shared_gpu() {
        Ok(gpu) => gpu,
        Err(e) => return skip(test, &e),
    };
    let bin = common::covgrid_bin();
    let o = std::process::Command::new(bin)
        .arg("info")
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{test}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let text = String::from_utf8_lossy(&o.stdout);
    // The shared device's adapter's block: its name line, then its indented lines.
    let name = gpu.describe();
    let block: Vec<&str> = text
        .lines()
        .skip_while(|l| *l != name)
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .collect();
    let line = block
        .iter()
        .find(|l| l.starts_with("  f64 arithmetic: "))
        .unwrap_or_else(|| panic!("{test}: no f64 line for {name} in\n{text}"));
    let has = gpu
        .adapter
        .features()
        .contains(covgrid::gpu::pipelines::UPDATE_FEATURES);
    assert_eq!(
        line.starts_with("  f64 arithmetic: yes"),
        has,
        "{test}: {line}"
    );
    assert_eq!(
        gpu.has_update(),
        has,
        "{test}: the device was opened with what it offers"
    );
}
