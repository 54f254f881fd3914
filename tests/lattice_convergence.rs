//! Convergence at the lattice's resolution (issue 18): no law spins between lattice points.
//! Positions live on a lattice of pitch h/65536, so a law whose fixed point lies between
//! lattice points can step back and forth for ever. Such a run ends as converged with
//! `stopped = "lattice"`; over-relaxed Lloyd takes a relaxed step only when it lowers H by
//! more than rounding; plain Lloyd gives the same bytes as before the lattice stop.

mod common;

use std::path::Path;
use std::process::Command;

use covgrid::cpu::CpuBackend;
use covgrid::scenario::Scenario;
use covgrid::simulation::{simulate, IterationState, Observer, RunResult, Stopped};
use glam::DVec2;
use serde_json::Value;

use common::{on_every_backend, scratch};

/// Records every iteration's positions and cost.
#[derive(Default)]
struct Trace {
    positions: Vec<Vec<DVec2>>,
    costs: Vec<f64>,
}

impl Observer for Trace {
    fn iteration(
        &mut self,
        s: &IterationState,
        _: &mut dyn covgrid::backend::Backend,
    ) -> covgrid::Result<()> {
        self.positions.push(s.detail()?.positions.to_vec());
        self.costs.push(s.cost);
        Ok(())
    }
}

impl Trace {
    /// The first iteration whose positions equal an earlier iteration's, if any.
    fn first_repeat(&self) -> Option<usize> {
        (1..self.positions.len()).find(|&k| self.positions[..k].contains(&self.positions[k]))
    }
}

/// The case: the unit square, 16 vehicles placed at random with `seed`.
fn random_square(resolution: u32, seed: u32, law: &str, tolerance: &str) -> String {
    format!(
        "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n[grid]\nresolution = {resolution}\n[vehicles]\ncount = 16\ninit = \"random\"\nseed = {seed}\n[control]\nlaw = \"{law}\"\ntolerance = {tolerance}\niterations = 3000\n"
    )
}

fn on_cpu(s: &Scenario, observer: &mut dyn Observer) -> RunResult {
    let mut backend = CpuBackend::new(&s.problem, s.positions.len());
    simulate(s, &mut backend, observer).unwrap()
}

/// One vehicle in the unit square under the gradient law with dt = 1/M (M = 1): the step
/// `p − dt ∇H = p − 2 (p − C) = 2C − p` reflects it through its centroid (0.5, 0.5), so a
/// start `offset` from it is a 2-cycle of steps `2·offset` long.
fn reflection(offset: f64, tolerance: &str, density: &str) -> Scenario {
    common::scenario(&format!(
        "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n[grid]\nresolution = 64\n{density}[vehicles]\npositions = [[{:?}, 0.5]]\n[control]\nlaw = \"gradient\"\ndt = 1.0\ntolerance = {tolerance}\niterations = 50\n",
        0.5 + offset
    ))
}

/// The lattice pitch of [`reflection`]'s grid: h/65536 with h = 1/64.
const PITCH_64: f64 = 1.0 / 64.0 / 65536.0;

#[test]
fn relaxed_lloyd_seed_7_converges_like_plain_lloyd() {
    // At 1024² seed 7's over-relaxed steps and the snap made a 2-cycle of two-pitch steps
    // with H equal to the last bit, for all 3000 iterations.
    let relaxed = common::scenario(&random_square(1024, 7, "relaxed-lloyd", "1e-9"));
    let plain = common::scenario(&random_square(1024, 7, "lloyd", "1e-9"));
    let mut trace = Trace::default();
    let r = on_cpu(&relaxed, &mut trace);
    let p = on_cpu(&plain, &mut ());
    assert!(
        r.converged,
        "relaxed: {:?} after {}",
        r.stopped, r.iterations
    );
    assert_ne!(r.stopped, Stopped::Iterations);
    assert!(p.converged, "plain: {:?}", p.stopped);
    assert!(
        r.iterations <= p.iterations,
        "relaxed {} against plain {} iterations",
        r.iterations,
        p.iterations
    );
    assert!(
        r.final_cost <= p.final_cost * (1.0 + 1e-9),
        "{} against {}",
        r.final_cost,
        p.final_cost
    );
    // Accepted relaxed steps lower H; a plain fallback step may raise it by what the snap
    // and the f32 cell values allow (as in tests/lloyd.rs).
    let mass: f64 = r.sums.iter().map(|s| s.mass).sum();
    let u = relaxed.problem.grid.unit();
    for (k, w) in trace.costs.windows(2).enumerate() {
        let slack = mass * u * u / 2.0 + 2f64.powi(-20) * w[0];
        assert!(
            w[1] <= w[0] + slack,
            "iteration {}: {} after {}",
            k + 1,
            w[1],
            w[0]
        );
    }
}

#[test]
fn relaxed_lloyd_never_runs_past_the_first_repeat() {
    // Seed 7 at 1024² repeated its positions from iteration 81 on and ran to 3000 before
    // the lattice stop; the others and the smaller grids check the rule more widely.
    let mut cases: Vec<(u32, u32)> = (1..=8).map(|seed| (1024, seed)).collect();
    cases.extend((1..=6).map(|seed| (256, seed)));
    for (resolution, seed) in cases {
        let s = common::scenario(&random_square(resolution, seed, "relaxed-lloyd", "1e-12"));
        let mut trace = Trace::default();
        let r = on_cpu(&s, &mut trace);
        assert!(r.converged, "{resolution}² seed {seed}: {:?}", r.stopped);
        if let Some(k) = trace.first_repeat() {
            assert!(
                r.iterations as usize <= k,
                "{resolution}² seed {seed}: positions repeat at iteration {k}, the run went on to {}",
                r.iterations
            );
        }
    }
}

#[test]
fn a_two_cycle_of_lattice_steps_stops_as_lattice() {
    let s = reflection(PITCH_64, "1e-12", "");
    on_every_backend(
        "a_two_cycle_of_lattice_steps_stops_as_lattice",
        &s.problem,
        1,
        |kind, b| {
            let mut trace = Trace::default();
            let r = simulate(&s, b, &mut trace).unwrap();
            let k = trace
                .first_repeat()
                .expect("the reflection repeats its start");
            assert_eq!(r.stopped, Stopped::Lattice, "{kind:?}");
            assert!(r.converged, "{kind:?}");
            assert_eq!(
                r.iterations as usize, k,
                "{kind:?}: stops at the first repeat"
            );
            assert!(
                trace.positions[1] != trace.positions[0],
                "{kind:?}: the case must move to mean anything"
            );
        },
    );
}

#[test]
fn an_oscillation_of_large_steps_is_not_convergence() {
    // The same reflection 0.2 from the centroid: a 2-cycle too, but of 0.4-long steps.
    let s = reflection(-0.2, "1e-12", "");
    let mut trace = Trace::default();
    let r = on_cpu(&s, &mut trace);
    assert!(trace.first_repeat().is_some(), "the case must repeat");
    assert_eq!(r.stopped, Stopped::Iterations);
    assert!(!r.converged);
    assert_eq!(r.iterations, s.file.control.iterations);
}

#[test]
fn tolerance_zero_and_a_moving_density_run_every_iteration() {
    let zero = reflection(PITCH_64, "0.0", "");
    // A Gaussian that moves: positions may repeat while φ does not.
    let moving = reflection(
        PITCH_64,
        "1e-12",
        "[density]\nkind = \"gaussian\"\ncomponents = [{ center = [0.5, 0.5], sigma = 5.0, weight = 1.0, velocity = [1e-9, 0.0] }]\n",
    );
    for s in [zero, moving] {
        let mut trace = Trace::default();
        let r = on_cpu(&s, &mut trace);
        assert!(trace.first_repeat().is_some(), "the case must repeat");
        assert_eq!(r.stopped, Stopped::Iterations);
        assert_eq!(r.iterations, s.file.control.iterations);
    }
}

fn covgrid(args: &[&str]) -> std::process::Output {
    let output = Command::new(env!("CARGO_BIN_EXE_covgrid"))
        .args(args)
        .output()
        .expect("start covgrid");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!stderr.contains("panicked"), "panic:\n{stderr}");
    output
}

fn notes(output: &std::process::Output) -> usize {
    String::from_utf8_lossy(&output.stderr)
        .lines()
        .filter(|l| l.starts_with("note:"))
        .count()
}

#[test]
fn summary_records_the_lattice_stop_and_a_fine_tolerance_gets_one_note() {
    let dir = scratch("lattice-cli");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let unit = 1.0 / 64.0 / 65536.0;
    let text = format!(
        "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n[grid]\nresolution = 64\n[vehicles]\npositions = [[{:?}, 0.5]]\n[control]\nlaw = \"gradient\"\ndt = 1.0\ntolerance = 1e-12\niterations = 50\n",
        0.5 + unit
    );
    let fine = dir.join("fine.toml");
    std::fs::write(&fine, &text).unwrap();
    let coarse = dir.join("coarse.toml");
    std::fs::write(
        &coarse,
        text.replace("tolerance = 1e-12", "tolerance = 1e-6"),
    )
    .unwrap();
    let fine_s = fine.to_str().unwrap();
    let out = dir.join("out");
    let out_s = out.to_str().unwrap();

    let o = covgrid(&["run", fine_s, "--out", out_s, "--backend", "cpu"]);
    assert_eq!(o.status.code(), Some(0));
    assert_eq!(notes(&o), 1, "{}", String::from_utf8_lossy(&o.stderr));
    let note = String::from_utf8_lossy(&o.stderr);
    assert!(note.contains("h/65536"), "{note}");
    let text = std::fs::read_to_string(out.join("summary.json")).unwrap();
    let summary: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(summary["stopped"], "lattice", "{summary:#}");
    assert_eq!(summary["converged"], true);
    assert_eq!(summary["iterations"], 2);
    // "stopped" follows "converged".
    assert!(
        text.contains("\"converged\": true,\n  \"stopped\": \"lattice\","),
        "{text}"
    );
    // `render` reads the summary back.
    let o = covgrid(&["render", out_s]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );

    let o = covgrid(&["check", fine_s]);
    assert_eq!(o.status.code(), Some(0));
    assert_eq!(notes(&o), 1);
    // A tolerance above the pitch gets none, nor does `run -q`.
    let o = covgrid(&["check", coarse.to_str().unwrap()]);
    assert_eq!(notes(&o), 0);
    let o = covgrid(&["run", fine_s, "--out", out_s, "--backend", "cpu", "-q"]);
    assert!(o.stderr.is_empty());
}

/// Runs `scenario` with the CLI on the CPU backend and returns those of `cost.csv` and
/// `trajectory.csv` that differ from `tests/golden/<golden>/`. The golden files were
/// written by main's binary at 2b05020, before the lattice stop; plain Lloyd must
/// reproduce them byte for byte (a difference is a change of results, not a file to
/// re-record).
fn differs_from_golden(scenario: &Path, golden: &str, tag: &str) -> Vec<&'static str> {
    let out = scratch(&format!("golden-{golden}-{tag}"));
    let o = covgrid(&[
        "run",
        scenario.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--backend",
        "cpu",
        "-q",
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/golden")
        .join(golden);
    ["cost.csv", "trajectory.csv"]
        .into_iter()
        .filter(|file| {
            let want = std::fs::read(dir.join(file)).unwrap();
            let got = std::fs::read(out.join(file)).unwrap();
            got != want
        })
        .collect()
}

#[test]
fn plain_lloyd_gives_the_same_bytes() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let fig2 = root.join("examples/paper-fig2.toml");
    let diff = differs_from_golden(&fig2, "lloyd-paper-fig2", "plain");
    assert!(diff.is_empty(), "paper-fig2: {diff:?} differ");
    // A tolerance below the pitch: plain Lloyd runs to its fixed point as before.
    let tight = scratch("lloyd-tight.toml");
    std::fs::write(&tight, random_square(128, 7, "lloyd", "1e-9")).unwrap();
    let diff = differs_from_golden(&tight, "lloyd-tight", "plain");
    assert!(diff.is_empty(), "the tight case: {diff:?} differ");
}

#[test]
fn the_golden_comparison_sees_another_run() {
    // The negative case of the comparison: relaxed Lloyd from the same start differs.
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/paper-fig2.toml"),
    )
    .unwrap();
    let relaxed = scratch("paper-fig2-relaxed.toml");
    std::fs::write(
        &relaxed,
        text.replace("law = \"lloyd\"", "law = \"relaxed-lloyd\""),
    )
    .unwrap();
    assert_eq!(
        differs_from_golden(&relaxed, "lloyd-paper-fig2", "relaxed"),
        ["cost.csv", "trajectory.csv"]
    );
}
