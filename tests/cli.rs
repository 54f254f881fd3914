//! The `covgrid` command line, end to end: the default run and its outputs, determinism
//! across thread counts, what a failed run leaves behind, and the GPU-adapter error.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

mod common;

use common::TempDir;

fn covgrid(args: &[&str], out: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_covgrid"));
    c.args(args).arg("--out").arg(out);
    c
}

fn run(mut c: Command) -> Output {
    let output = c.output().expect("start covgrid");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!stderr.contains("panicked"), "panic:\n{stderr}");
    output
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The data rows of a CSV with header `header`, split on commas.
fn rows(text: &str, header: &str) -> Vec<Vec<String>> {
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(header), "CSV header");
    lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

/// Shoelace area of the default scenario's boundary, read from examples/paper-fig2.toml.
fn paper_fig2_area() -> f64 {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/paper-fig2.toml");
    let table: toml::Table = read(&path).parse().expect("paper-fig2.toml parses");
    let points: Vec<[f64; 2]> = table["domain"]["boundary"]
        .as_array()
        .expect("boundary is an array")
        .iter()
        .map(|p| {
            let p = p.as_array().expect("a point is an array");
            [p[0].as_float().unwrap(), p[1].as_float().unwrap()]
        })
        .collect();
    let n = points.len();
    let twice: f64 = (0..n)
        .map(|k| {
            let (a, b) = (points[k], points[(k + 1) % n]);
            a[0] * b[1] - a[1] * b[0]
        })
        .sum();
    twice.abs() / 2.0
}

/// Equal but for serde_json's float parsing, which (without its `float_roundtrip`
/// feature) may be off by an ulp from the value written.
fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 4.0 * f64::EPSILON * a.abs().max(b.abs())
}

#[test]
fn default_scenario_runs_and_writes_its_outputs() {
    let tmp = TempDir::new("default");
    let dir = tmp.join("out");
    let output = run(covgrid(&["run", "--backend", "cpu", "-q"], &dir));
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    assert!(output.stderr.is_empty(), "-q printed: {}", stderr(&output));

    // summary.json
    let summary: Value =
        serde_json::from_str(&read(&dir.join("summary.json"))).expect("summary.json is JSON");
    for key in [
        "scenario",
        "backend",
        "grid",
        "iterations",
        "converged",
        "final_cost",
        "vehicles",
        "seconds",
    ] {
        assert!(
            summary.get(key).is_some(),
            "summary.json lacks `{key}`:\n{summary:#}"
        );
    }
    for key in ["width", "height", "cell_size", "cells_inside"] {
        assert!(
            summary["grid"].get(key).is_some(),
            "summary.json lacks `grid.{key}`"
        );
    }
    assert_eq!(summary["scenario"], "paper-fig2");
    assert!(
        summary["backend"].as_str().unwrap().starts_with("cpu"),
        "{}",
        summary["backend"]
    );
    assert_eq!(summary["grid"]["width"], 512);
    assert!(summary["converged"].is_boolean());
    assert!(summary["seconds"].as_f64().unwrap() >= 0.0);
    let vehicles = summary["vehicles"].as_array().unwrap();
    assert_eq!(vehicles.len(), 16);
    let mut mass = 0.0;
    for (k, v) in vehicles.iter().enumerate() {
        for key in ["position", "mass", "centroid", "neighbors"] {
            assert!(v.get(key).is_some(), "vehicle {k} lacks `{key}`");
        }
        assert_eq!(v["position"].as_array().unwrap().len(), 2);
        assert_eq!(v["centroid"].as_array().unwrap().len(), 2);
        mass += v["mass"].as_f64().unwrap();
        // Voronoi neighbours are other vehicles, and the relation is symmetric.
        for n in v["neighbors"].as_array().unwrap() {
            let n = n.as_u64().unwrap() as usize;
            assert!(n < 16 && n != k, "vehicle {k}: neighbour {n}");
            let back = vehicles[n]["neighbors"].as_array().unwrap();
            assert!(
                back.iter().any(|m| m.as_u64() == Some(k as u64)),
                "{k} → {n} but not back"
            );
        }
    }
    let area = paper_fig2_area();
    assert!(
        (mass - area).abs() <= 0.01 * area,
        "masses sum to {mass}, the domain's area is {area}"
    );

    // cost.csv: iteration 0 first, one row per iteration, cost non-increasing.
    let iterations = summary["iterations"].as_u64().unwrap() as usize;
    let cost = rows(&read(&dir.join("cost.csv")), "iteration,cost,max_step");
    assert_eq!(cost.len(), iterations + 1);
    for (k, row) in cost.iter().enumerate() {
        assert_eq!(row.len(), 3);
        assert_eq!(row[0], k.to_string());
    }
    let costs: Vec<f64> = cost.iter().map(|r| r[1].parse().unwrap()).collect();
    for (k, w) in costs.windows(2).enumerate() {
        assert!(
            w[1] <= w[0] * (1.0 + 1e-9),
            "cost rose at iteration {}: {} → {}",
            k + 1,
            w[0],
            w[1]
        );
    }
    assert!(close(
        *costs.last().unwrap(),
        summary["final_cost"].as_f64().unwrap()
    ));
    assert_eq!(
        cost[0][2].parse::<f64>().unwrap(),
        0.0,
        "iteration 0 has no step"
    );

    // trajectory.csv: 16 rows per iteration, vehicles in order; the last matches the summary.
    let trajectory = rows(&read(&dir.join("trajectory.csv")), "iteration,vehicle,x,y");
    assert_eq!(trajectory.len(), 16 * (iterations + 1));
    for (k, row) in trajectory.iter().enumerate() {
        assert_eq!(row.len(), 4);
        assert_eq!(row[0], (k / 16).to_string());
        assert_eq!(row[1], (k % 16).to_string());
    }
    for (v, row) in vehicles.iter().zip(&trajectory[16 * iterations..]) {
        let p = v["position"].as_array().unwrap();
        assert!(
            close(row[2].parse().unwrap(), p[0].as_f64().unwrap()),
            "{row:?} vs {p:?}"
        );
        assert!(
            close(row[3].parse().unwrap(), p[1].as_f64().unwrap()),
            "{row:?} vs {p:?}"
        );
    }
    assert!(!dir.join(".summary.json.partial").exists());
}

/// A non-trivial scenario: non-convex boundary, an obstacle, a two-bump Gaussian density,
/// the exponential cost, and randomly placed vehicles.
const BUSY: &str = r#"
name = "busy"

[domain]
boundary = [[0.0, 0.0], [2.0, 0.0], [2.0, 1.5], [1.2, 1.5], [1.0, 0.9], [0.8, 1.5], [0.0, 1.5]]
obstacles = [[[1.3, 0.3], [1.7, 0.35], [1.5, 0.7]]]

[grid]
resolution = 128

[density]
kind = "gaussian"
components = [
    { center = [0.4, 0.4], sigma = 0.3, weight = 2.0 },
    { center = [1.6, 1.1], sigma = 0.2, weight = 1.0 },
]

[cost]
kind = "exponential"
scale = 0.5

[vehicles]
count = 12
seed = 42

[control]
law = "lloyd"
gain = 0.8
iterations = 25
tolerance = 0.0
"#;

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let tmp = TempDir::new("threads");
    let file = tmp.join("busy.toml");
    std::fs::write(&file, BUSY).unwrap();
    let file = file.to_str().unwrap();
    let outputs: Vec<PathBuf> = ["1", "2"]
        .iter()
        .map(|threads| {
            let dir = tmp.join(&format!("out-{threads}"));
            let o = run(covgrid(
                &["run", file, "--backend", "cpu", "--threads", threads, "-q"],
                &dir,
            ));
            assert_eq!(
                o.status.code(),
                Some(0),
                "--threads {threads}: {}",
                stderr(&o)
            );
            dir
        })
        .collect();
    let (one, two) = (&outputs[0], &outputs[1]);
    for name in ["cost.csv", "trajectory.csv"] {
        let (a, b) = (
            std::fs::read(one.join(name)).unwrap(),
            std::fs::read(two.join(name)).unwrap(),
        );
        assert!(a == b, "{name} differs between 1 and 2 threads");
    }
    // 25 iterations (tolerance 0 never stops early), 12 vehicles: not a trivial run.
    assert_eq!(read(&one.join("cost.csv")).lines().count(), 27);
    assert_eq!(
        read(&one.join("trajectory.csv")).lines().count(),
        1 + 26 * 12
    );

    // summary.json: identical but for the time taken.
    let summaries: Vec<String> = [one, two]
        .iter()
        .map(|d| read(&d.join("summary.json")))
        .collect();
    let backend = |s: &str| -> String {
        let v: Value = serde_json::from_str(s).unwrap();
        v["backend"].as_str().unwrap().to_string()
    };
    // An L2 problem: the CPU's fast path (per-run f64 sums in band order).
    assert_eq!(backend(&summaries[0]), "cpu (spans)");
    assert_eq!(backend(&summaries[1]), "cpu (spans)");
    let strip = |s: &str| -> String {
        s.lines()
            .filter(|l| !l.trim_start().starts_with("\"seconds\""))
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(strip(&summaries[0]), strip(&summaries[1]));
    let v: Value = serde_json::from_str(&summaries[0]).unwrap();
    assert_eq!(v["iterations"], 25);
    assert_eq!(v["converged"], false);
}

/// A small valid scenario (runs in well under a second).
const SMALL: &str = "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n[grid]\nresolution = 32\n[vehicles]\ncount = 16\n[control]\niterations = 40\ntolerance = 0.0\n";

const STALE: &str = "{\"scenario\": \"an older run\"}\n";

#[test]
#[cfg(target_os = "linux")]
fn a_run_that_fails_midway_leaves_no_summary() {
    // trajectory.csv's temporary file is a link to /dev/full: the run starts, writes fail
    // with ENOSPC once the buffer is flushed, and the run stops with a write error.
    let tmp = TempDir::new("midway");
    let file = tmp.join("small.toml");
    std::fs::write(&file, SMALL).unwrap();
    let dir = tmp.join("out");
    std::fs::create_dir(&dir).unwrap();
    std::fs::write(dir.join("summary.json"), STALE).unwrap();
    std::os::unix::fs::symlink("/dev/full", dir.join(".trajectory.csv.partial")).unwrap();
    let o = run(covgrid(
        &["run", file.to_str().unwrap(), "--backend", "cpu", "-q"],
        &dir,
    ));
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("trajectory.csv") && err.contains("cannot write"),
        "{err}"
    );
    assert!(
        !dir.join("summary.json").exists(),
        "a failed run left summary.json"
    );
    // Nothing of the failed run is left: no CSVs, no scenario, no temporary files.
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert!(left.is_empty(), "a failed run left {left:?}");
}

#[test]
fn bench_prints_one_json_report() {
    let output = Command::new(env!("CARGO_BIN_EXE_covgrid"))
        .args([
            "bench",
            "--backend",
            "cpu",
            "--resolution",
            "64",
            "--vehicles",
            "8",
        ])
        .args(["--iterations", "3", "--warmup", "1", "--json"])
        .output()
        .unwrap();
    assert!(output.status.success(), "{}", stderr(&output));
    let stdout = String::from_utf8(output.stdout).unwrap();
    assert_eq!(stdout.lines().count(), 1, "one JSON line:\n{stdout}");
    let r: Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(r["resolution"], 64);
    assert_eq!(r["vehicles"], 8);
    assert_eq!(r["iterations"], 3);
    assert_eq!(r["backend"], "cpu");
    assert_eq!(r["adapter"], "cpu (spans)");
    let median = r["ms_per_iteration_median"].as_f64().expect("a number");
    assert!(median > 0.0 && median.is_finite(), "{r}");
    let stages = r["stages_ms_median"].as_array().expect("stages");
    assert!(!stages.is_empty(), "{r}");
    assert!(r["gpu"].is_null(), "a CPU bench names a GPU: {r}");
    assert!(r["transfers_per_iteration"].is_null(), "{r}");
}

/// `covgrid bench --backend gpu` at 64² with 8 vehicles, with `extra` options and env.
fn gpu_bench(extra: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_covgrid"));
    c.args([
        "bench",
        "--backend",
        "gpu",
        "--resolution",
        "64",
        "--vehicles",
        "8",
    ])
    .args(["--iterations", "3", "--warmup", "1", "--json"])
    .args(extra);
    for (k, v) in env {
        c.env(k, v);
    }
    run(c)
}

/// The adapter `--backend gpu` would take, or `None` after reporting the skip.
fn any_adapter(test: &str) -> Option<wgpu::AdapterInfo> {
    match covgrid::gpu::choose_adapter(false) {
        Ok(a) => Some(a.get_info()),
        Err(e) => {
            common::skip(test, &e.to_string());
            None
        }
    }
}

/// The JSON report of a successful GPU bench, with the adapter and the per-iteration
/// traffic checked against what one iteration of the backend does.
fn check_gpu_report(o: &Output, adapter: &wgpu::AdapterInfo) -> Value {
    assert!(o.status.success(), "{}", stderr(o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(stdout.lines().count(), 1, "one JSON line:\n{stdout}");
    let r: Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(r["backend"], "gpu", "{r}");
    let g = &r["gpu"];
    assert_eq!(g["name"], adapter.name.as_str(), "{r}");
    assert_eq!(g["driver"], adapter.driver.as_str(), "{r}");
    assert_eq!(g["driver_info"], adapter.driver_info.as_str(), "{r}");
    assert_eq!(
        g["software"],
        !covgrid::gpu::device::is_hardware(adapter),
        "{r}"
    );
    let t = &r["transfers_per_iteration"];
    let n = |k: &str| t[k].as_f64().unwrap_or_else(|| panic!("{k} in {r}"));
    // One map per submission, which waits for it: the sums with the timestamps at their
    // tail. With the update on the device a submission holds up to k iterations: the 3
    // timed ones (after 1 of warm-up) are ceil(3 / k) submissions.
    let k = r["update"]["iterations_per_submission"]
        .as_f64()
        .unwrap_or(1.0);
    let per_iteration = (3.0 / k).ceil() / 3.0;
    assert_eq!(n("submissions_waited"), 0.0, "{r}");
    assert_eq!(n("maps"), per_iteration, "{r}");
    assert_eq!(n("round_trips"), n("submissions_waited") + n("maps"), "{r}");
    // One fill of the persistent upload buffer per submission.
    assert_eq!(n("uploads"), per_iteration, "{r}");
    // At least the positions (8 bytes each) go up. Down, with the CPU's update: the sums
    // converted on the device (52 bytes each), the 3 status words and the 6 timestamps'
    // room (60 bytes); with the update on the device: per iteration its status (52 bytes)
    // and the timestamps (48), per submission the last iteration's next lattice points
    // and steps (16 bytes each), and one at a time also the sums.
    assert!(n("bytes_uploaded") >= 8.0 * 8.0, "{r}");
    let down = match r["update"]["place"].as_str() {
        Some("device") if k > 1.0 => 52.0 + 48.0 + 8.0 * 16.0 * per_iteration,
        Some("device") => 52.0 + 48.0 + 8.0 * (52.0 + 16.0),
        Some("cpu") => 8.0 * 52.0 + 60.0,
        _ => panic!("no update place in {r}"),
    };
    assert_eq!(n("bytes_downloaded"), down, "{r}");
    r
}

#[test]
fn gpu_bench_refuses_a_software_adapter_unless_asked() {
    let test = "gpu_bench_refuses_a_software_adapter_unless_asked";
    let Some(adapter) = any_adapter(test) else {
        return;
    };
    let o = gpu_bench(&[], &[]);
    if covgrid::gpu::device::is_hardware(&adapter) {
        // A real GPU is there: plain `bench --backend gpu` takes it.
        check_gpu_report(&o, &adapter);
    } else {
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(3), "{err}");
        assert!(err.contains("software"), "{err}");
        assert!(err.contains("--allow-software"), "{err}");
        assert!(o.stdout.is_empty(), "a refused bench printed a report");
    }
}

#[test]
fn gpu_bench_with_allow_software_names_the_adapter_and_counts_transfers() {
    let test = "gpu_bench_with_allow_software_names_the_adapter_and_counts_transfers";
    let Some(adapter) = any_adapter(test) else {
        return;
    };
    let r = check_gpu_report(&gpu_bench(&["--allow-software"], &[]), &adapter);
    // The text form says the same.
    let mut c = Command::new(env!("CARGO_BIN_EXE_covgrid"));
    c.args([
        "bench",
        "--backend",
        "gpu",
        "--resolution",
        "64",
        "--vehicles",
        "8",
    ])
    // The JSON run's iterations: with k per submission the round trips per iteration
    // depend on them.
    .args(["--iterations", "3", "--warmup", "1", "--allow-software"]);
    let o = run(c);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains(&format!("driver: {}", adapter.driver)),
        "{text}"
    );
    let rt = r["transfers_per_iteration"]["round_trips"]
        .as_f64()
        .unwrap();
    assert!(
        text.contains(&format!("per iteration: {rt} round trips")),
        "{text}"
    );
}

#[test]
fn gpu_bench_takes_the_adapter_wgpu_adapter_name_names() {
    let test = "gpu_bench_takes_the_adapter_wgpu_adapter_name_names";
    let Some(adapter) = any_adapter(test) else {
        return;
    };
    let o = gpu_bench(&[], &[("WGPU_ADAPTER_NAME", &adapter.name)]);
    check_gpu_report(&o, &adapter);
}

/// A moving Gaussian under the distance cost on a 2:1 grid, with frames asked for.
const BENCH_FILE: &str = "name = \"bench-file\"\n[domain]\nboundary = [[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]]\n[grid]\nresolution = 48\n[density]\nkind = \"gaussian\"\ncomponents = [{ center = [0.5, 0.5], sigma = 0.3, weight = 1.0, velocity = [0.1, 0.0] }]\n[cost]\nkind = \"distance\"\n[vehicles]\ncount = 5\nseed = 2\n[output]\nframes_every = 1\n";

#[test]
fn bench_times_a_scenario_file() {
    let tmp = TempDir::new("bench-file");
    let file = tmp.join("moving.toml");
    std::fs::write(&file, BENCH_FILE).unwrap();
    let output = Command::new(env!("CARGO_BIN_EXE_covgrid"))
        .current_dir(&tmp.0)
        .args(["bench", file.to_str().unwrap(), "--backend", "cpu"])
        .args(["--iterations", "2", "--warmup", "1", "--json"])
        .output()
        .unwrap();
    assert!(output.status.success(), "{}", stderr(&output));
    let stdout = String::from_utf8(output.stdout).unwrap();
    let r: Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(r["scenario"], "bench-file");
    assert_eq!((&r["width"], &r["height"]), (&48.into(), &24.into()), "{r}");
    assert_eq!(r["resolution"], 48);
    assert_eq!(r["vehicles"], 5);
    assert_eq!(r["iterations"], 2);
    assert!(r["adapter"].as_str().unwrap().starts_with("cpu"), "{r}");
    assert!(!r["stages_ms_median"].as_array().unwrap().is_empty(), "{r}");
    // Frames off: the bench writes nothing, whatever [output] asks.
    let left: Vec<_> = std::fs::read_dir(&tmp.0)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left.len(), 1, "bench wrote {left:?}");
    // The synthetic problem's options do not apply to a file.
    let o = Command::new(env!("CARGO_BIN_EXE_covgrid"))
        .args(["bench", file.to_str().unwrap(), "--resolution", "64"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

/// Mesa's display probe, as wgpu starts, made libwayland print "error: XDG_RUNTIME_DIR is
/// invalid or not set" on headless machines: a successful run must print no error line.
#[test]
fn a_gpu_run_without_xdg_runtime_dir_prints_no_error_line() {
    let test = "a_gpu_run_without_xdg_runtime_dir_prints_no_error_line";
    if let Err(e) = covgrid::gpu::choose_adapter(false) {
        return common::skip(test, &e.to_string());
    }
    let tmp = TempDir::new("headless");
    let file = tmp.join("small.toml");
    std::fs::write(&file, SMALL).unwrap();
    let mut c = covgrid(
        &["run", file.to_str().unwrap(), "--backend", "gpu", "-q"],
        &tmp.join("out"),
    );
    c.env_remove("XDG_RUNTIME_DIR");
    let o = run(c);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        !err.contains("error"),
        "a successful run printed an error:\n{err}"
    );
}

#[test]
fn gpu_backend_with_an_unknown_adapter_name() {
    let tmp = TempDir::new("no-adapter");
    let file = tmp.join("small.toml");
    std::fs::write(&file, SMALL).unwrap();
    let dir = tmp.join("out");
    let mut c = covgrid(
        &["run", file.to_str().unwrap(), "--backend", "gpu", "-q"],
        &dir,
    );
    c.env("WGPU_ADAPTER_NAME", "no-such-adapter-xyz");
    let o = run(c);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert!(err.contains("no GPU adapter"), "{err}");
    assert!(
        err.contains("WGPU_ADAPTER_NAME"),
        "stderr does not name the variable:\n{err}"
    );
    assert!(err.contains("no-such-adapter-xyz"), "{err}");
    assert!(!dir.exists(), "the output folder was created");
}

#[test]
fn a_run_that_fails_before_starting_removes_a_stale_summary() {
    let tmp = TempDir::new("stale");
    let file = tmp.join("small.toml");
    std::fs::write(&file, SMALL).unwrap();
    let dir = tmp.join("out");
    std::fs::create_dir(&dir).unwrap();
    std::fs::write(dir.join("summary.json"), STALE).unwrap();
    let mut c = covgrid(
        &["run", file.to_str().unwrap(), "--backend", "gpu", "-q"],
        &dir,
    );
    c.env("WGPU_ADAPTER_NAME", "no-such-adapter-xyz");
    let o = run(c);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    assert!(
        !dir.join("summary.json").exists(),
        "a summary from an older run survived a failed run into the same folder"
    );
}
