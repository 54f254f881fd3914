//! The update on the device inside the simulation loop (`simulation::update_mode`,
//! `Backend::evaluate_and_update`): a run whose update the GPU makes gives the same
//! trajectory, bit for bit (every iteration's positions, largest step, cost and sums), as
//! the same GPU backend with the CPU's update, on both integer paths, for the Lloyd and
//! gradient laws; it stops on the same iteration for the same reason; an error names the
//! same cell and time; a law or backend the device does not serve keeps the CPU's update
//! and says why. The comparator is shown to catch a one-ulp change. Needs a GPU adapter
//! with `f64` (lavapipe has it); without one each case prints `SKIPPED` (fails with
//! `COVGRID_REQUIRE_GPU=1`).

mod common;

use std::sync::atomic::AtomicBool;

use covgrid::cpu::CpuBackend;
use covgrid::gpu::pipelines::IntPath;
use covgrid::gpu::{Gpu, GpuBackend};
use covgrid::scenario::Scenario;
use covgrid::simulation::{self, simulate_with_mode, RunResult, Stopped, UpdateMode};

use common::trace::{case, first_difference, law_cases, paths, Trace};
use common::{scenario, update_gpu};

/// A run of `s` on a fresh GPU backend (integer path `path`) with the update where `mode`
/// says (`None`: where `update_mode` chooses), and its trace.
fn run_on(
    gpu: &Gpu,
    s: &Scenario,
    path: IntPath,
    mode: Option<UpdateMode>,
) -> covgrid::Result<(Trace, RunResult)> {
    let n = s.positions.len();
    let mut b = GpuBackend::with_gpu_path(gpu.clone(), &s.problem, n, path).unwrap();
    let mode = mode.unwrap_or_else(|| simulation::update_mode_with(s, &b, true));
    let mut trace = Trace::default();
    let r = simulate_with_mode(s, &mut b, &mut trace, &AtomicBool::new(false), mode)?;
    Ok((trace, r))
}

fn on_cpu() -> Option<UpdateMode> {
    Some(UpdateMode::Cpu {
        reason: "the test's comparison".into(),
    })
}

/// The device's run and the CPU update's run of `s` on every integer path, compared;
/// returns the device runs' results.
fn device_equals_cpu(test: &str, gpu: &Gpu, s: &Scenario) -> Vec<RunResult> {
    let mut results = Vec::new();
    for path in paths(gpu) {
        let device = run_on(gpu, s, path, None).unwrap();
        assert!(
            matches!(device.1.update, UpdateMode::Device { .. }),
            "{test} ({path:?}): {:?}",
            device.1.update
        );
        let cpu = run_on(gpu, s, path, on_cpu()).unwrap();
        assert!(matches!(cpu.1.update, UpdateMode::Cpu { .. }));
        if let Some(d) = first_difference(&device, &cpu) {
            panic!("{test} ({path:?}): the device's update and the CPU's differ: {d}");
        }
        results.push(device.1);
    }
    results
}

#[test]
fn the_device_update_gives_the_cpu_updates_trajectory_bit_for_bit() {
    let test = "the_device_update_gives_the_cpu_updates_trajectory_bit_for_bit";
    let Some(gpu) = update_gpu(test) else {
        return;
    };
    for (control, density, cost) in law_cases(20) {
        let s = case(&control, density, cost, 40);
        for r in device_equals_cpu(test, &gpu, &s) {
            assert_eq!(r.stopped, Stopped::Iterations, "{test}: {control}");
            assert_eq!(r.iterations, s.file.control.iterations);
        }
    }
}

#[test]
fn the_device_update_stops_on_the_same_iteration() {
    let test = "the_device_update_stops_on_the_same_iteration";
    let Some(gpu) = update_gpu(test) else {
        return;
    };
    // A tolerance of a few pitches ends by it; one below the pitch needs a step of zero
    // or a lattice cycle.
    let unit = case("", "kind = \"uniform\"", "kind = \"squared\"", 12)
        .problem
        .grid
        .unit();
    for tolerance in [1e-3, 0.5 * unit] {
        let s = case(
            &format!("law = \"lloyd\"\niterations = 400\ntolerance = {tolerance:e}"),
            "kind = \"uniform\"",
            "kind = \"squared\"",
            12,
        );
        for r in device_equals_cpu(test, &gpu, &s) {
            assert!(
                r.converged && r.iterations < 400,
                "{test}: tolerance {tolerance:e}: {} iterations, {:?}",
                r.iterations,
                r.stopped
            );
        }
    }
}

#[test]
fn an_error_names_the_same_cell_and_time_with_the_device_update() {
    let test = "an_error_names_the_same_cell_and_time_with_the_device_update";
    let Some(gpu) = update_gpu(test) else {
        return;
    };
    // Fine at t = 0, negative from t = 1 (iteration 2) on.
    let s = case(
        "law = \"lloyd\"\ndt = 0.5\niterations = 10",
        "kind = \"expression\"\nexpr = \"x + 0.5 - t\"",
        "kind = \"squared\"",
        6,
    );
    for path in paths(&gpu) {
        let device = run_on(&gpu, &s, path, None).unwrap_err().to_string();
        let cpu = run_on(&gpu, &s, path, on_cpu()).unwrap_err().to_string();
        assert_eq!(device, cpu, "{test} ({path:?})");
        assert!(device.contains("t = 1"), "{test}: {device}");
    }
}

#[test]
fn laws_and_backends_the_device_does_not_serve_keep_the_cpus_update_and_say_why() {
    let test = "laws_and_backends_the_device_does_not_serve_keep_the_cpus_update_and_say_why";
    let plain = case(
        "law = \"lloyd\"\niterations = 3",
        "kind = \"uniform\"",
        "kind = \"squared\"",
        8,
    );
    let cpu = CpuBackend::new(&plain.problem, 8);
    match simulation::update_mode_with(&plain, &cpu, true) {
        UpdateMode::Cpu { reason } => assert!(reason.contains("cpu"), "{test}: {reason}"),
        m => panic!("{test}: the CPU backend got {m:?}"),
    }
    let Some(gpu) = update_gpu(test) else {
        return;
    };
    for (control, formation, why) in [
        (
            "law = \"relaxed-lloyd\"\niterations = 3",
            "",
            "relaxed-lloyd",
        ),
        (
            "law = \"lloyd\"\niterations = 3\nmax_speed = 0.01",
            "",
            "max_speed",
        ),
        (
            "law = \"lloyd\"\niterations = 3",
            "[formation]\nlambda = 1.0\npairs = [{ i = 0, j = 1, distance = 0.2 }]\n",
            "[formation]",
        ),
    ] {
        let s = scenario(&format!(
            "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n[grid]\nresolution = 48\n[control]\n{control}\n[vehicles]\ncount = 8\nseed = 3\n{formation}"
        ));
        let (_, r) = run_on(&gpu, &s, IntPath::Emulated, None).unwrap();
        match &r.update {
            UpdateMode::Cpu { reason } => assert!(reason.contains(why), "{test}: {reason}"),
            m => panic!("{test}: {why}: {m:?}"),
        }
        assert_eq!(r.iterations, 3, "{test}: {why}: the run still runs");
    }
    // A start off the lattice: the device reads lattice points.
    let mut off = plain.clone();
    off.positions[0].x += 0.25 * off.problem.grid.unit();
    let b = GpuBackend::with_gpu_path(gpu.clone(), &off.problem, 8, IntPath::Emulated).unwrap();
    match simulation::update_mode_with(&off, &b, true) {
        UpdateMode::Cpu { reason } => assert!(reason.contains("lattice"), "{test}: {reason}"),
        m => panic!("{test}: off the lattice: {m:?}"),
    }
    assert!(matches!(
        simulation::update_mode_with(&plain, &b, true),
        UpdateMode::Device { .. }
    ));
}

#[test]
fn the_comparator_sees_a_one_ulp_change() {
    let test = "the_comparator_sees_a_one_ulp_change";
    let Some(gpu) = update_gpu(test) else {
        return;
    };
    let s = case(
        "law = \"lloyd\"\niterations = 4\ntolerance = 0.0",
        "kind = \"uniform\"",
        "kind = \"squared\"",
        10,
    );
    let run = run_on(&gpu, &s, IntPath::Emulated, None).unwrap();
    assert_eq!(first_difference(&run, &run.clone()), None, "{test}");
    fn ulp(x: &mut u64) {
        *x += 1;
    }
    type Change = fn(&mut (Trace, RunResult));
    let changes: [(&str, Change); 6] = [
        ("a position", |r| ulp(&mut r.0.rows[2].positions[3][1])),
        ("a largest step", |r| ulp(&mut r.0.rows[1].max_step)),
        ("a cost", |r| ulp(&mut r.0.rows[3].cost)),
        ("a sum", |r| ulp(&mut r.0.rows[4].sums[9][4])),
        ("a final position", |r| {
            r.1.positions[0].y = f64::from_bits(r.1.positions[0].y.to_bits() + 1)
        }),
        ("the stop", |r| r.1.stopped = Stopped::Tolerance),
    ];
    for (what, change) in changes {
        let mut other = run.clone();
        change(&mut other);
        assert!(
            first_difference(&run, &other).is_some(),
            "{test}: {what} one ulp off passed"
        );
    }
}

#[test]
fn bench_json_names_the_update_and_its_transfers() {
    let test = "bench_json_names_the_update_and_its_transfers";
    let Some(_gpu) = update_gpu(test) else {
        return;
    };
    let bin = common::covgrid_bin();
    let bench = |device_update: &str| -> serde_json::Value {
        let o = std::process::Command::new(&bin)
            .args([
                "bench",
                "--backend",
                "gpu",
                "--allow-software",
                "--resolution",
                "64",
                "--vehicles",
                "50",
                "--iterations",
                "3",
                "--json",
            ])
            .env(simulation::DEVICE_UPDATE_VAR, device_update)
            // One iteration per submission (tests/gpubatch.rs counts batches).
            .env(simulation::DEVICE_BATCH_VAR, "1")
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{test}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let device = bench("1");
    assert_eq!(device["update"]["place"], "device", "{test}: {device}");
    assert_eq!(device["update"]["iterations_per_submission"], 1);
    let cpu = bench("0");
    assert_eq!(cpu["update"]["place"], "cpu", "{test}: {cpu}");
    assert!(
        cpu["update"]["reason"]
            .as_str()
            .is_some_and(|r| r.contains(simulation::DEVICE_UPDATE_VAR)),
        "{test}: {cpu}"
    );
    let t = |r: &serde_json::Value, key: &str| {
        r["transfers_per_iteration"][key]
            .as_f64()
            .unwrap_or_else(|| panic!("{test}: no {key} in {r}"))
    };
    for r in [&device, &cpu] {
        assert_eq!(t(r, "round_trips"), 1.0, "{test}: {r}");
    }
    // The device's output, 16 bytes per vehicle, and the iteration's status (40 bytes:
    // totals, largest step, lattice hash) ride in the same map.
    assert_eq!(
        t(&device, "bytes_downloaded") - t(&cpu, "bytes_downloaded"),
        50.0 * 16.0 + 40.0,
        "{test}"
    );
}
