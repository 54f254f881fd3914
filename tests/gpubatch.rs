//! Several iterations per GPU submission (`UpdateMode::Device`'s
//! `iterations_per_submission`, `Backend::evaluate_and_update_batch`, `gpu/batch.rs`): a
//! run with k iterations per submission gives the same trajectory as one per submission,
//! bit for bit (every iteration's positions, largest step, cost and sums, the stop and its
//! iteration, the final state and owner grid), on both integer paths, for the Lloyd and
//! gradient laws and a moving density; also when the run stops by tolerance or by the
//! lattice inside a batch, draws frames at iterations inside what would be a batch, is
//! interrupted, or fails at an iteration inside a batch. The batches make fewer round
//! trips, counted. Batch b + 1 runs on the device while b is read back (double
//! buffering, counted as overlapped): a stop in the last or the first slot of b, or an
//! interrupt inside it, discards b + 1 and its error (a density that turns negative in
//! b + 1) and gives k = 1's run. The comparator is shown to catch a changed owner grid and a dropped
//! iteration. Needs a GPU adapter with `f64` (lavapipe has it); without one each case
//! prints `SKIPPED` (fails with `COVGRID_REQUIRE_GPU=1`).

mod common;

use std::sync::atomic::{AtomicBool, Ordering};

use covgrid::backend::Backend;
use covgrid::gpu::pipelines::IntPath;
use covgrid::gpu::{Gpu, GpuBackend, Traffic};
use covgrid::scenario::Scenario;
use covgrid::simulation::{
    self, simulate_with_mode, IterationState, Need, Observer, RunResult, Stopped, UpdateMode,
};

use common::trace::{case, first_difference, law_cases, paths, Trace};
use common::update_gpu;

/// What one run gave: its trace and result, the owner grid after it, and the backend's
/// traffic over the run.
struct Run {
    run: (Trace, RunResult),
    final_owners: Vec<u32>,
    traffic: Traffic,
}

/// Sets the interrupt flag once iteration `at` is reported, as a signal handler would.
struct InterruptAt<'a> {
    trace: Trace,
    at: Option<u32>,
    flag: &'a AtomicBool,
}

impl Observer for InterruptAt<'_> {
    fn iteration(&mut self, s: &IterationState, b: &mut dyn Backend) -> covgrid::Result<()> {
        self.trace.iteration(s, b)?;
        if Some(s.iteration) == self.at {
            self.flag.store(true, Ordering::Relaxed);
        }
        Ok(())
    }
    fn need(&self, iteration: u32) -> Need {
        self.trace.need(iteration)
    }
}

/// A run of `s` on a fresh GPU backend (integer path `path`) with the device's update and
/// `k` iterations per submission, the trace reading the owner grid at `frames`, and
/// interrupted after iteration `interrupt`.
fn run_k(
    gpu: &Gpu,
    s: &Scenario,
    path: IntPath,
    k: u32,
    frames: &[u32],
    interrupt: Option<u32>,
) -> covgrid::Result<Run> {
    run_with(gpu, s, path, Some(k), frames, interrupt, false)
}

/// [`run_k`] with `k` iterations per submission on the device, or the CPU's update for
/// `None`, and a trace that reads only each iteration's status when `status_only`.
fn run_with(
    gpu: &Gpu,
    s: &Scenario,
    path: IntPath,
    k: Option<u32>,
    frames: &[u32],
    interrupt: Option<u32>,
    status_only: bool,
) -> covgrid::Result<Run> {
    let n = s.positions.len();
    let mut b = GpuBackend::with_gpu_path(gpu.clone(), &s.problem, n, path).unwrap();
    let mode = match k {
        Some(k) => {
            let mode = simulation::update_mode_with(s, &b, true).with_batch(k, n);
            assert_eq!(
                mode,
                UpdateMode::Device {
                    law: mode.device_law().expect("a device law"),
                    iterations_per_submission: k
                }
            );
            mode
        }
        None => simulation::update_mode_with(s, &b, false),
    };
    let flag = AtomicBool::new(false);
    let mut observer = InterruptAt {
        trace: Trace {
            frames: frames.to_vec(),
            status_only,
            ..Trace::default()
        },
        at: interrupt,
        flag: &flag,
    };
    let before = b.traffic();
    let r = simulate_with_mode(s, &mut b, &mut observer, &flag, mode)?;
    let traffic = b.traffic().since(&before);
    Ok(Run {
        run: (observer.trace, r),
        final_owners: b.owners()?,
        traffic,
    })
}

/// `s` with k = 1 and with each of `ks` per submission on every integer path, compared
/// bit for bit (the owner grids at `frames` and after the run included); returns the
/// runs, k = 1's first, per path.
fn same_as_one(
    test: &str,
    gpu: &Gpu,
    s: &Scenario,
    ks: &[u32],
    frames: &[u32],
    interrupt: Option<u32>,
) -> Vec<Vec<Run>> {
    let mut all = Vec::new();
    for path in paths(gpu) {
        let one = run_k(gpu, s, path, 1, frames, interrupt).unwrap();
        let mut runs = Vec::new();
        for &k in ks {
            let batched = run_k(gpu, s, path, k, frames, interrupt).unwrap();
            if let Some(d) = first_difference(&batched.run, &one.run) {
                panic!("{test} ({path:?}): {k} iterations per submission differ from one: {d}");
            }
            assert!(
                batched.final_owners == one.final_owners,
                "{test} ({path:?}, k = {k}): the owner grid after the run differs"
            );
            runs.push(batched);
        }
        runs.insert(0, one);
        all.push(runs);
    }
    all
}

#[test]
fn k_iterations_per_submission_give_the_same_trajectory_as_one() {
    let test = "k_iterations_per_submission_give_the_same_trajectory_as_one";
    let Some(gpu) = update_gpu(test) else {
        return;
    };
    for (control, density, cost) in law_cases(25) {
        let s = case(&control, density, cost, 40);
        for runs in same_as_one(test, &gpu, &s, &[8, 3], &[], None) {
            let (one, eight, three) = (&runs[0], &runs[1], &runs[2]);
            assert_eq!(one.run.1.stopped, Stopped::Iterations, "{test}");
            assert_eq!(one.run.1.iterations, 25, "{test}");
            // 26 evaluations: 26 maps one at a time, 4 in batches of 8 (8, 8, 8, 2).
            assert_eq!(one.traffic.maps, 26, "{test}: {:?}", one.traffic);
            assert_eq!(eight.traffic.maps, 4, "{test}: {:?}", eight.traffic);
            assert_eq!(eight.traffic.uploads, 4, "{test}");
            assert_eq!(one.traffic.round_trips(), 26, "{test}");
            // Each batch after the first was submitted before the one before it was
            // collected, from the positions that one left on the device: one map per
            // batch, and the positions uploaded once (the Params, 96 bytes, per slot).
            for (run, batches) in [(eight, 4), (three, 9)] {
                let t = &run.traffic;
                assert_eq!(
                    (t.batches, t.overlapped, t.discarded),
                    (batches, batches - 1, 0),
                    "{test}: {t:?}"
                );
                assert_eq!(t.round_trips(), batches, "{test}: {t:?}");
                assert_eq!(t.bytes_uploaded, 26 * 96 + 40 * 8, "{test}: {t:?}");
            }
            assert_eq!((one.traffic.overlapped, one.traffic.batches), (0, 26));
        }
    }
}

#[test]
fn a_stop_inside_a_batch_is_the_same_stop() {
    let test = "a_stop_inside_a_batch_is_the_same_stop";
    let Some(gpu) = update_gpu(test) else {
        return;
    };
    let unit = case("", "kind = \"uniform\"", "kind = \"squared\"", 12)
        .problem
        .grid
        .unit();
    // By tolerance (a few pitches), and below the pitch: a step of zero or a cycle.
    let mut inside = 0;
    let mut stops = Vec::new();
    for tolerance in [1e-3, 0.5 * unit] {
        let s = case(
            &format!("law = \"lloyd\"\niterations = 400\ntolerance = {tolerance:e}"),
            "kind = \"uniform\"",
            "kind = \"squared\"",
            12,
        );
        for runs in same_as_one(test, &gpu, &s, &[8, 5], &[], None) {
            let r = &runs[0].run.1;
            assert!(r.converged && r.iterations < 400, "{test}: {r:?}");
            stops.push(r.stopped);
            // The stop falls inside a batch when the last evaluation is not a batch's
            // last slot: the slots after it were dropped and the final state evaluated
            // again (the owner grid compared above).
            for (run, k) in runs[1..].iter().zip([8, 5]) {
                inside += u32::from((r.iterations + 1) % k != 0);
                assert!(run.run.1.converged, "{test}");
            }
        }
    }
    assert!(inside > 0, "{test}: no stop fell inside a batch");
    assert!(stops.contains(&Stopped::Tolerance), "{test}: {stops:?}");
}

#[test]
fn a_lattice_cycle_inside_a_batch_is_the_same_stop() {
    let test = "a_lattice_cycle_inside_a_batch_is_the_same_stop";
    let Some(gpu) = update_gpu(test) else {
        return;
    };
    // Over-relaxed Lloyd steps (gain 1.5) end stepping back and forth at the lattice's
    // resolution, which the cycle watch ends (tolerance below the pitch).
    let s = lattice_cycle_case();
    for runs in same_as_one(test, &gpu, &s, &[8, 7], &[], None) {
        let r = &runs[0].run.1;
        assert_eq!(r.stopped, Stopped::Lattice, "{test}: {r:?}");
        // Inside a batch of 8 and of 7 (the later slots dropped).
        for k in [8, 7] {
            assert_ne!(
                (r.iterations + 1) % k,
                0,
                "{test}: {} iterations",
                r.iterations
            );
        }
    }
}

/// A scenario whose run ends by [`Stopped::Lattice`].
fn lattice_cycle_case() -> Scenario {
    let unit = case("", "kind = \"uniform\"", "kind = \"squared\"", 12)
        .problem
        .grid
        .unit();
    case(
        &format!(
            "law = \"lloyd\"\ngain = 1.5\niterations = 300\ntolerance = {:e}",
            0.5 * unit
        ),
        "kind = \"uniform\"",
        "kind = \"squared\"",
        6,
    )
}

#[test]
fn frames_inside_a_batch_see_their_own_iterations_owners() {
    let test = "frames_inside_a_batch_see_their_own_iterations_owners";
    let Some(gpu) = update_gpu(test) else {
        return;
    };
    let s = case(
        "law = \"lloyd\"\ndt = 0.05\niterations = 20\ntolerance = 0.0",
        "kind = \"expression\"\nexpr = \"1 + 0.5 * sin(3 * x + t)\"",
        "kind = \"squared\"",
        30,
    );
    // Iterations 5 and 13 are inside batches of 8 from 0; each ends a batch there.
    let frames = [0, 5, 13];
    for runs in same_as_one(test, &gpu, &s, &[8], &frames, None) {
        let rows = &runs[1].run.0.rows;
        for &f in &frames {
            assert!(rows[f as usize].owners.is_some(), "{test}: frame {f}");
        }
        // Batches [0], [1..5], [6..13], [14..20]: four maps, and one per frame read.
        assert_eq!(runs[1].traffic.maps, 4 + 3, "{test}: {:?}", runs[1].traffic);
    }
}

#[test]
fn an_interrupt_inside_a_batch_ends_at_the_same_iteration() {
    let test = "an_interrupt_inside_a_batch_ends_at_the_same_iteration";
    let Some(gpu) = update_gpu(test) else {
        return;
    };
    let s = case(
        "law = \"lloyd\"\niterations = 30\ntolerance = 0.0",
        "kind = \"uniform\"",
        "kind = \"squared\"",
        20,
    );
    for runs in same_as_one(test, &gpu, &s, &[8], &[], Some(10)) {
        let r = &runs[1].run.1;
        assert_eq!(r.stopped, Stopped::Interrupted, "{test}");
        assert_eq!(r.iterations, 10, "{test}");
    }
}

#[test]
fn an_error_inside_a_batch_is_the_same_error() {
    let test = "an_error_inside_a_batch_is_the_same_error";
    let Some(gpu) = update_gpu(test) else {
        return;
    };
    // Fine at t = 0 and 0.5, negative from t = 1 (iteration 2) on: slot 2 of the first
    // batch fails, after the observer saw iterations 0 and 1.
    let s = case(
        "law = \"lloyd\"\ndt = 0.5\niterations = 10",
        "kind = \"expression\"\nexpr = \"x + 0.5 - t\"",
        "kind = \"squared\"",
        6,
    );
    for path in paths(&gpu) {
        let one = run_k(&gpu, &s, path, 1, &[], None).err().unwrap();
        let eight = run_k(&gpu, &s, path, 8, &[], None).err().unwrap();
        assert_eq!(eight.to_string(), one.to_string(), "{test} ({path:?})");
        assert!(one.to_string().contains("t = 1"), "{test}: {one}");
        // A status-only batch: the failing slot's positions, which did not come back,
        // from the batch run again up to it.
        let bare = run_with(&gpu, &s, path, Some(8), &[], None, true)
            .err()
            .unwrap();
        assert_eq!(bare.to_string(), one.to_string(), "{test} ({path:?})");
    }
}

#[test]
fn the_comparator_sees_a_changed_owner_and_a_dropped_iteration() {
    let test = "the_comparator_sees_a_changed_owner_and_a_dropped_iteration";
    let Some(gpu) = update_gpu(test) else {
        return;
    };
    let s = case(
        "law = \"lloyd\"\niterations = 6\ntolerance = 0.0",
        "kind = \"uniform\"",
        "kind = \"squared\"",
        10,
    );
    let run = run_k(&gpu, &s, IntPath::Emulated, 8, &[3], None)
        .unwrap()
        .run;
    assert_eq!(first_difference(&run, &run.clone()), None, "{test}");
    let mut owner = run.clone();
    owner.0.rows[3].owners.as_mut().unwrap()[100] ^= 1;
    assert!(first_difference(&run, &owner).is_some(), "{test}: an owner");
    let mut dropped = run.clone();
    dropped.0.rows.remove(4);
    assert!(first_difference(&run, &dropped).is_some(), "{test}: a row");
    // A batch whose slots all saw the first slot's positions (the device's moves not
    // carried from slot to slot) is caught: the run differs from iteration 1 on.
    let mut stale = run.clone();
    for row in &mut stale.0.rows[1..] {
        row.positions = run.0.rows[0].positions.clone();
    }
    assert!(first_difference(&run, &stale).is_some(), "{test}: stale");
}

#[test]
fn bench_counts_one_map_per_batch() {
    let test = "bench_counts_one_map_per_batch";
    let Some(_gpu) = update_gpu(test) else {
        return;
    };
    let bin = common::covgrid_bin();
    let bench = |batch: &str| -> serde_json::Value {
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
                "--warmup",
                "3",
                "--iterations",
                "16",
                "--batch",
                batch,
                "--json",
            ])
            .env_remove(simulation::DEVICE_UPDATE_VAR)
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{test}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let one = bench("1");
    let eight = bench("8");
    assert_eq!(eight["update"]["iterations_per_submission"], 8, "{test}");
    assert_eq!(one["update"]["iterations_per_submission"], 1, "{test}");
    let t = |r: &serde_json::Value, key: &str| {
        r["transfers_per_iteration"][key]
            .as_f64()
            .unwrap_or_else(|| panic!("{test}: no {key} in {r}"))
    };
    assert_eq!(t(&one, "round_trips"), 1.0, "{test}");
    assert_eq!(t(&eight, "round_trips"), 1.0 / 8.0, "{test}");
    assert_eq!(t(&eight, "uploads"), 1.0 / 8.0, "{test}");
    // The timed batches [3..10] and [11..18] were each submitted before the batch before
    // them was collected (the warm-up's [0..2] first), from the positions it left on the
    // device: one map per batch, nothing discarded.
    assert_eq!(t(&eight, "batches"), 1.0 / 8.0, "{test}");
    assert_eq!(t(&eight, "overlapped"), 1.0 / 8.0, "{test}");
    assert_eq!(t(&eight, "discarded"), 0.0, "{test}");
    assert_eq!(t(&one, "overlapped"), 0.0, "{test}");
    // Up: the Params of each slot (96 bytes), and one at a time the positions.
    assert_eq!(t(&one, "bytes_uploaded"), 96.0 + 50.0 * 8.0, "{test}");
    assert_eq!(t(&eight, "bytes_uploaded"), 96.0, "{test}");
    // Down: per iteration the status region and the timestamps alike; one at a time
    // each iteration's values and moves (68 bytes per vehicle), in batches only the last
    // slot's moves (16 bytes per vehicle per batch).
    assert_eq!(
        t(&one, "bytes_downloaded") - t(&eight, "bytes_downloaded"),
        50.0 * 68.0 - 50.0 * 16.0 / 8.0,
        "{test}"
    );
}

/// Every case of a status-only run against k = 1 and the CPU's update: the same
/// iterations, costs, largest steps, stop, final state and owner grid.
fn status_only_as_one(
    test: &str,
    gpu: &Gpu,
    s: &Scenario,
    frames: &[u32],
    interrupt: Option<u32>,
) -> Vec<(Run, Run)> {
    let mut out = Vec::new();
    for path in paths(gpu) {
        let one = run_with(gpu, s, path, Some(1), frames, interrupt, false).unwrap();
        let cpu = run_with(gpu, s, path, None, frames, interrupt, false).unwrap();
        let eight = run_with(gpu, s, path, Some(8), frames, interrupt, true).unwrap();
        let want = (one.run.0.statuses(), one.run.1.clone());
        if let Some(d) = first_difference(&eight.run, &want) {
            panic!("{test} ({path:?}): a status-only run differs from one per submission: {d}");
        }
        let from_cpu = (cpu.run.0.statuses(), cpu.run.1.clone());
        if let Some(d) = first_difference(&eight.run, &from_cpu) {
            panic!("{test} ({path:?}): a status-only run differs from the CPU's update: {d}");
        }
        assert!(
            eight.final_owners == one.final_owners,
            "{test} ({path:?}): the owner grid after the run differs"
        );
        out.push((one, eight));
    }
    out
}

#[test]
fn status_only_batches_give_the_same_run_as_one_and_as_the_cpu_update() {
    let test = "status_only_batches_give_the_same_run_as_one_and_as_the_cpu_update";
    let Some(gpu) = update_gpu(test) else {
        return;
    };
    for (control, density, cost) in law_cases(25) {
        let s = case(&control, density, cost, 40);
        for (one, eight) in status_only_as_one(test, &gpu, &s, &[], None) {
            assert_eq!(one.run.1.iterations, 25, "{test}");
            // 4 batches; the bytes down: per slot 52 bytes and the timestamps, per batch
            // the moves (16 bytes per vehicle), and the last iteration in full.
            assert_eq!(eight.traffic.maps, 4, "{test}: {:?}", eight.traffic);
            let per_slot = (one.traffic.bytes_downloaded - 26 * 40 * 68) / 26;
            assert_eq!(
                eight.traffic.bytes_downloaded,
                26 * per_slot + 4 * 40 * 16 + 40 * 60,
                "{test}: {:?} against {:?}",
                eight.traffic,
                one.traffic
            );
        }
    }
    // Stops by tolerance and by the lattice, and an interrupt, inside a batch: the
    // stop's positions come from its batch run again, the final state once more.
    let by_tolerance = case(
        "law = \"lloyd\"\niterations = 400\ntolerance = 1e-3",
        "kind = \"uniform\"",
        "kind = \"squared\"",
        12,
    );
    for (one, _) in status_only_as_one(test, &gpu, &by_tolerance, &[], None) {
        let r = &one.run.1;
        assert_eq!(r.stopped, Stopped::Tolerance, "{test}: {r:?}");
        assert_ne!(
            (r.iterations + 1) % 8,
            0,
            "{test}: {} iterations",
            r.iterations
        );
    }
    for (one, _) in status_only_as_one(test, &gpu, &lattice_cycle_case(), &[], None) {
        let r = &one.run.1;
        assert_eq!(r.stopped, Stopped::Lattice, "{test}: {r:?}");
        assert_ne!(
            (r.iterations + 1) % 8,
            0,
            "{test}: {} iterations",
            r.iterations
        );
    }
    let gradient = case(
        "law = \"gradient\"\ndt = 1.0\niterations = 30\ntolerance = 0.0",
        "kind = \"uniform\"",
        "kind = \"power\"\nexponent = 3.0",
        20,
    );
    for (one, _) in status_only_as_one(test, &gpu, &gradient, &[0, 5], Some(11)) {
        assert_eq!(one.run.1.stopped, Stopped::Interrupted, "{test}");
        assert_eq!(one.run.1.iterations, 11, "{test}");
    }
}

#[test]
fn a_batch_size_that_is_not_a_number_is_refused() {
    let test = "a_batch_size_that_is_not_a_number_is_refused";
    let bin = common::covgrid_bin();
    for bad in ["0", "eight", "-1"] {
        let o = std::process::Command::new(&bin)
            .args([
                "bench",
                "--backend",
                "cpu",
                "--resolution",
                "16",
                "--vehicles",
                "4",
                "--iterations",
                "1",
            ])
            .env(simulation::DEVICE_BATCH_VAR, bad)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{test}: {bad}: {err}");
        assert!(
            err.contains(simulation::DEVICE_BATCH_VAR),
            "{test}: {bad}: {err}"
        );
    }
}

/// Lloyd to a tolerance over a density of 1 that turns negative from time `fail` on
/// (dt = 0.1): the same run as over a uniform density up to `fail`, an error after.
fn failing_case(fail: f64, tolerance: f64, iterations: u32) -> Scenario {
    case(
        &format!("law = \"lloyd\"\ndt = 0.1\niterations = {iterations}\ntolerance = {tolerance:e}"),
        &format!("kind = \"expression\"\nexpr = \"min(1, 100 * ({fail:?} - t))\""),
        "kind = \"squared\"",
        12,
    )
}

#[test]
fn a_stop_in_the_last_or_first_slot_of_a_batch_discards_the_batch_ahead_and_its_error() {
    let test = "a_stop_in_the_last_or_first_slot_of_a_batch_discards_the_batch_ahead_and_its_error";
    let Some(gpu) = update_gpu(test) else {
        return;
    };
    let never = failing_case(1e6, 1e-3, 400);
    let one = run_k(&gpu, &never, IntPath::Emulated, 1, &[], None).unwrap();
    assert_eq!(one.run.1.stopped, Stopped::Tolerance, "{test}");
    let stop = one.run.1.iterations;
    let smallest = |ok: &dyn Fn(u32) -> bool| (2..).find(|&k| ok(k)).unwrap();
    // The stop in the last slot of batch b (k divides stop + 1), and in its first (k
    // divides stop); batch b + 1, in flight, fails from its first slot on.
    let last = smallest(&|k| (stop + 1) % k == 0);
    let first = smallest(&|k| stop % k == 0);
    for (k, next) in [(last, stop + 1), (first, stop + first)] {
        let s = failing_case((f64::from(next) - 0.5) * 0.1, 1e-3, 400);
        for runs in same_as_one(test, &gpu, &s, &[k], &[], None) {
            let (one, ahead) = (&runs[0].run.1, &runs[1].traffic);
            assert_eq!((one.stopped, one.iterations), (Stopped::Tolerance, stop));
            assert_eq!(ahead.discarded, 1, "{test} (k = {k}): {ahead:?}");
            assert!(ahead.overlapped >= 1, "{test} (k = {k}): {ahead:?}");
        }
        // Past the stop the density does fail at `next`, the first slot of b + 1.
        let on = failing_case((f64::from(next) - 0.5) * 0.1, 0.0, 400);
        let e = run_k(&gpu, &on, IntPath::Emulated, k, &[], None)
            .err()
            .expect("a negative density");
        let at = format!("t = {}", f64::from(next) * 0.1);
        assert!(e.to_string().contains(&at), "{test}: {e} (want {at})");
    }
}

#[test]
fn an_interrupt_inside_a_batch_discards_the_batch_ahead_and_its_error() {
    let test = "an_interrupt_inside_a_batch_discards_the_batch_ahead_and_its_error";
    let Some(gpu) = update_gpu(test) else {
        return;
    };
    // Interrupted at 10, slot 2 of [8..15]; [16..23], in flight, fails from 16 on.
    let s = failing_case(1.55, 0.0, 30);
    for runs in same_as_one(test, &gpu, &s, &[8], &[], Some(10)) {
        let (one, ahead) = (&runs[0].run.1, &runs[1].traffic);
        assert_eq!((one.stopped, one.iterations), (Stopped::Interrupted, 10));
        // [8..15] went up ahead of [0..7]'s map, [16..23] ahead of [8..15]'s.
        assert_eq!(
            (ahead.discarded, ahead.overlapped),
            (1, 2),
            "{test}: {ahead:?}"
        );
    }
    let e = run_k(&gpu, &s, IntPath::Emulated, 8, &[], None)
        .err()
        .expect("a negative density");
    assert!(e.to_string().contains("t = 1.6"), "{test}: {e}");
}
