//! `covgrid sweep` and `covgrid collect` end to end: expansion, ids, validation messages,
//! the results table against the runs' summaries, collect, shards, resume after SIGKILL,
//! and a real SLURM cluster when one is there (`scripts/slurm-local.sh start`).

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

/// A fresh scratch folder under target/tmp for one test.
fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("target/tmp/sweep")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("make the scratch folder");
    dir
}

/// A base scenario on a 64² unit square with `iterations` iterations.
fn base(iterations: u32, extra: &str) -> String {
    format!(
        r#"[base]
[base.domain]
boundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
[base.grid]
resolution = 64
[base.vehicles]
count = 4
init = "random"
seed = 1
[base.control]
iterations = {iterations}
{extra}
"#
    )
}

/// A 2 × 3 product sweep of `vehicles.count` and `vehicles.seed` in `dir`.
fn sweep_2x3(dir: &Path) -> PathBuf {
    let path = dir.join("s.toml");
    let text = format!(
        "combine = \"product\"\n{}\n[axes]\n\"vehicles.count\" = [3, 6]\n\"vehicles.seed\" = [1, 2, 3]\n",
        base(15, "")
    );
    std::fs::write(&path, text).unwrap();
    path
}

fn covgrid(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_covgrid"));
    c.args(args);
    c
}

fn run(mut c: Command) -> Output {
    let o = c.output().expect("start covgrid");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!stderr.contains("panicked"), "panic:\n{stderr}");
    o
}

fn ok(c: Command) -> Output {
    let o = run(c);
    assert!(
        o.status.success(),
        "covgrid failed ({}):\n{}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

fn sweep(path: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut c = covgrid(&["sweep"]);
    c.arg(path).arg("--out").arg(out).args(["--backend", "cpu"]);
    c.args(extra);
    ok(c)
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The rows of a CSV (no quoted commas in these tests).
fn csv(text: &str) -> Vec<Vec<String>> {
    text.lines()
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

/// `results.csv` without its `seconds` column: what must be byte-identical between sweeps.
fn without_seconds(text: &str) -> String {
    let rows = csv(text);
    let k = rows[0]
        .iter()
        .position(|c| c == "seconds")
        .expect("a seconds column");
    rows.iter()
        .map(|r| {
            let mut r = r.clone();
            r.remove(k);
            r.join(",")
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The dry run's lines: (id, values).
fn dry_run(path: &Path) -> Vec<(String, String)> {
    let mut c = covgrid(&["sweep", "--dry-run"]);
    c.arg(path);
    let o = ok(c);
    String::from_utf8(o.stdout)
        .unwrap()
        .lines()
        .map(|l| {
            let (id, rest) = l.split_once(' ').expect("id and values");
            (id.to_string(), rest.to_string())
        })
        .collect()
}

#[test]
fn dry_run_expands_the_product_in_order_with_stable_ids() {
    let dir = scratch("dry-product");
    let path = sweep_2x3(&dir);
    let runs = dry_run(&path);
    let values: Vec<&str> = runs.iter().map(|(_, v)| v.as_str()).collect();
    assert_eq!(
        values,
        [
            "vehicles.count=3 vehicles.seed=1",
            "vehicles.count=3 vehicles.seed=2",
            "vehicles.count=3 vehicles.seed=3",
            "vehicles.count=6 vehicles.seed=1",
            "vehicles.count=6 vehicles.seed=2",
            "vehicles.count=6 vehicles.seed=3",
        ]
    );
    for (k, (id, _)) in runs.iter().enumerate() {
        let (index, hash) = id.split_once('-').expect("index-hash");
        assert_eq!(index, format!("{k:03}"));
        assert_eq!(hash.len(), 12, "{id}");
    }
    let mut hashes: Vec<&str> = runs.iter().map(|(id, _)| &id[4..]).collect();
    hashes.sort();
    hashes.dedup();
    assert_eq!(hashes.len(), 6, "each run's scenario differs: {runs:?}");
    // The same file gives the same ids; nothing is written by a dry run.
    assert_eq!(dry_run(&path), runs);
    assert!(!dir.join("covgrid-out").exists());
    // A change of the base that every run sees changes every hash, not the indices.
    let text = read(&path).replace("iterations = 15", "iterations = 16");
    std::fs::write(&path, text).unwrap();
    let changed = dry_run(&path);
    for (a, b) in runs.iter().zip(&changed) {
        assert_eq!(a.0[..3], b.0[..3]);
        assert_ne!(a.0, b.0);
        assert_eq!(a.1, b.1);
    }
}

#[test]
fn dry_run_zips_axes_of_one_length() {
    let dir = scratch("dry-zip");
    let path = dir.join("z.toml");
    let text = format!(
        "combine = \"zip\"\n{}\n[axes]\n\"vehicles.count\" = [2, 5, 7]\n\"control.law\" = [\"lloyd\", \"gradient\", \"relaxed-lloyd\"]\n",
        base(5, "")
    );
    std::fs::write(&path, text).unwrap();
    let values: Vec<String> = dry_run(&path).into_iter().map(|(_, v)| v).collect();
    assert_eq!(
        values,
        [
            "vehicles.count=2 control.law=lloyd",
            "vehicles.count=5 control.law=gradient",
            "vehicles.count=7 control.law=relaxed-lloyd",
        ]
    );
}

#[test]
fn bad_sweeps_name_the_file_axis_value_and_run() {
    let dir = scratch("bad");
    let axes = "[axes]\n\"vehicles.count\" = [3, 6]\n";
    // (sweep text, fragments the message must hold)
    let thousand = (1..=1000)
        .map(|k| k.to_string())
        .collect::<Vec<_>>()
        .join(", ");
    let cases: Vec<(String, Vec<&str>)> = vec![
        // A million runs are refused before any is resolved (each would be validated).
        (
            format!(
                "{}\n[axes]\n\"vehicles.seed\" = [{thousand}]\n\"control.iterations\" = [{thousand}]\n",
                base(5, "")
            ),
            vec!["axes", "1000000 runs, more than 100000", "split"],
        ),
        (
            format!("{}\n[axes]\n\"vehicles.count\" = [3, 0]\n", base(5, "")),
            vec![
                "axes.\"vehicles.count\"",
                "value 0",
                "run 1",
                "vehicles.count: must be at least 1",
                ":15:24:",
            ],
        ),
        (
            format!("{}\n{axes}\"vehicles.cont\" = [1]\n", base(5, "")),
            vec![
                "axes.\"vehicles.cont\"",
                "value 1",
                "run 0",
                "unknown field `cont`",
            ],
        ),
        (
            format!("{}\n{axes}\"vehicles.count.x\" = [1]\n", base(5, "")),
            vec![
                "axes.\"vehicles.count.x\"",
                "run 0",
                "vehicles.count is an integer in the base scenario, not a table",
            ],
        ),
        (
            format!(
                "{}\n[axes]\n\"control.law\" = [\"lloyd\", \"newton\"]\n",
                base(5, "")
            ),
            vec![
                "axes.\"control.law\"",
                "value newton",
                "run 1",
                "control.law",
            ],
        ),
        (
            format!(
                "combine = \"zip\"\n{}\n{axes}\"vehicles.seed\" = [1]\n",
                base(5, "")
            ),
            vec!["axes.\"vehicles.seed\"", "zip", "has 1", "has 2"],
        ),
        (
            format!("combine = \"all\"\n{}\n{axes}", base(5, "")),
            vec!["combine", ":1:11", "\"product\" or \"zip\""],
        ),
        (
            format!("runs = 3\n{}\n{axes}", base(5, "")),
            vec![":1:1", "unknown key `runs`"],
        ),
        (
            format!("{}\n[axes]\n\"vehicles.count\" = []\n", base(5, "")),
            vec!["axes.\"vehicles.count\"", "non-empty array"],
        ),
        (
            "base = \"missing.toml\"\n[axes]\n\"vehicles.count\" = [1]\n".to_string(),
            vec!["base", ":1:8", "missing.toml", "cannot read"],
        ),
    ];
    for (k, (text, fragments)) in cases.iter().enumerate() {
        let path = dir.join(format!("bad{k}.toml"));
        std::fs::write(&path, text).unwrap();
        for dry in [true, false] {
            let mut c = covgrid(&["sweep"]);
            c.arg(&path).arg("--out").arg(dir.join(format!("out{k}")));
            if dry {
                c.arg("--dry-run");
            }
            let o = run(c);
            let stderr = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "case {k}: {stderr}");
            assert!(
                stderr.contains(&format!("bad{k}.toml")),
                "case {k}: {stderr}"
            );
            for f in fragments {
                assert!(stderr.contains(f), "case {k}: {f:?} not in {stderr}");
            }
            // Validation comes before any run: nothing is written.
            assert!(!dir.join(format!("out{k}")).exists(), "case {k}");
        }
    }
}

/// Checks `results.csv` in `out` against the run folders' summaries and the dry run's
/// values; an error says what differs.
fn check_results(out: &Path, runs: &[(String, String)]) -> Result<(), String> {
    let rows = csv(&read(&out.join("results.csv")));
    let header = &rows[0];
    let want = [
        "run",
        "vehicles.count",
        "vehicles.seed",
        "iterations",
        "converged",
        "final_cost",
        "seconds",
        "backend",
    ];
    if header != &want {
        return Err(format!("header {header:?}"));
    }
    if rows.len() - 1 != runs.len() {
        return Err(format!("{} rows for {} runs", rows.len() - 1, runs.len()));
    }
    for (row, (id, values)) in rows[1..].iter().zip(runs) {
        if &row[0] != id {
            return Err(format!("row {row:?} for run {id}"));
        }
        let v = format!("vehicles.count={} vehicles.seed={}", row[1], row[2]);
        if &v != values {
            return Err(format!("{id}: values {v:?}, the dry run says {values:?}"));
        }
        let s: Value = serde_json::from_str(&read(&out.join("runs").join(id).join("summary.json")))
            .map_err(|e| e.to_string())?;
        let text = |k: &str| match &s[k] {
            Value::String(t) => t.clone(),
            other => other.to_string(),
        };
        for (col, key) in [
            (3, "iterations"),
            (4, "converged"),
            (5, "final_cost"),
            (6, "seconds"),
            (7, "backend"),
        ] {
            if row[col] != text(key) {
                return Err(format!(
                    "{id}: {key} {} in the table, {} in the summary",
                    row[col],
                    text(key)
                ));
            }
        }
        if s["vehicles"]
            .as_array()
            .map(Vec::len)
            .map(|n| n.to_string())
            != Some(row[1].clone())
        {
            return Err(format!(
                "{id}: the summary's vehicles do not match the count"
            ));
        }
    }
    Ok(())
}

#[test]
fn results_table_matches_the_summaries_and_collect_rebuilds_it() {
    let dir = scratch("results");
    let path = sweep_2x3(&dir);
    let out = dir.join("out");
    let runs = dry_run(&path);
    sweep(&path, &out, &["--jobs", "2"]);
    check_results(&out, &runs).unwrap();
    assert!(out.join("sweep.png").is_file());
    for (id, _) in &runs {
        assert!(
            out.join("runs").join(id).join("paths.png").is_file(),
            "{id}"
        );
    }
    let first = read(&out.join("results.csv"));

    // The comparison fails on a wrong table.
    let k = first.find(",cpu").unwrap();
    let wrong = first.replacen(",cpu", ",gpu", 1);
    assert_ne!(wrong, first, "{k}");
    std::fs::write(out.join("results.csv"), &wrong).unwrap();
    assert!(check_results(&out, &runs).is_err());

    // collect rebuilds the same bytes.
    std::fs::remove_file(out.join("results.csv")).unwrap();
    let mut c = covgrid(&["collect"]);
    c.arg(&out);
    ok(c);
    assert_eq!(read(&out.join("results.csv")), first);

    // A run whose summary is gone is missing: named, exit 1, no row.
    let gone = &runs[4].0;
    std::fs::remove_file(out.join("runs").join(gone).join("summary.json")).unwrap();
    let mut c = covgrid(&["collect"]);
    c.arg(&out);
    let o = run(c);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(&format!("missing 1 runs: {gone}")),
        "{stderr}"
    );
    let table = read(&out.join("results.csv"));
    assert_eq!(table.lines().count(), 6);
    assert!(!table.contains(gone.as_str()));

    // Sweeping again runs only that one; the table is whole again (seconds aside).
    let o = sweep(&path, &out, &["--jobs", "2"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("1 of 6 runs finished here, 5 already done"),
        "{stderr}"
    );
    assert_eq!(
        without_seconds(&read(&out.join("results.csv"))),
        without_seconds(&first)
    );
}

#[test]
fn without_seconds_sees_other_changes() {
    let a = "run,final_cost,seconds,backend\n000-a,0.5,1.25,cpu\n";
    assert_eq!(
        without_seconds(a),
        without_seconds("run,final_cost,seconds,backend\n000-a,0.5,9.5,cpu\n")
    );
    assert_ne!(
        without_seconds(a),
        without_seconds("run,final_cost,seconds,backend\n000-a,0.6,1.25,cpu\n")
    );
}

/// The ids of the runs whose folder holds a summary.
fn finished(out: &Path) -> Vec<String> {
    let mut ids: Vec<String> = std::fs::read_dir(out.join("runs"))
        .map(|d| {
            d.filter_map(|e| e.ok())
                .filter(|e| e.path().join("summary.json").is_file())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    ids.sort();
    ids
}

#[test]
fn shards_together_make_the_whole_sweep() {
    let dir = scratch("shards");
    let path = sweep_2x3(&dir);
    let runs = dry_run(&path);
    let whole = dir.join("whole");
    sweep(&path, &whole, &[]);
    let out = dir.join("sharded");
    for k in 0..3 {
        let o = sweep(&path, &out, &["--shard", &format!("{k}/3"), "--jobs", "1"]);
        assert!(String::from_utf8_lossy(&o.stderr).contains("covgrid collect"));
        let want: Vec<String> = runs
            .iter()
            .enumerate()
            .filter(|(i, _)| i % 3 <= k)
            .map(|(_, r)| r.0.clone())
            .collect();
        assert_eq!(finished(&out), want, "after shard {k}/3");
        // A shard of several writes no table.
        assert!(!out.join("results.csv").exists());
    }
    let mut c = covgrid(&["collect"]);
    c.arg(&out);
    ok(c);
    check_results(&out, &runs).unwrap();
    assert_eq!(
        without_seconds(&read(&out.join("results.csv"))),
        without_seconds(&read(&whole.join("results.csv")))
    );
    // Bad shards are usage errors, before anything is written.
    for bad in ["3/3", "1", "x/2"] {
        let mut c = covgrid(&["sweep", "--shard", bad]);
        c.arg(&path).arg("--out").arg(dir.join("never"));
        let o = run(c);
        assert_eq!(o.status.code(), Some(2), "{bad}");
        assert!(!dir.join("never").exists());
    }
}

#[test]
fn resume_after_sigkill_finishes_only_the_missing_runs() {
    let dir = scratch("resume");
    // Runs slow enough (frames) that the kill lands mid-sweep.
    let path = dir.join("r.toml");
    let text = format!(
        "{}\n[axes]\n\"vehicles.seed\" = [1, 2, 3, 4, 5, 6, 7, 8]\n",
        base(
            40,
            "tolerance = 0.0\n[base.output]\nframes_every = 1\nframe_size = 320\n"
        )
    );
    std::fs::write(&path, text).unwrap();
    let whole = dir.join("whole");
    sweep(&path, &whole, &["--jobs", "1"]);
    let out = dir.join("killed");
    let mut child = covgrid(&["sweep", "--backend", "cpu", "--jobs", "1", "-q"])
        .arg(&path)
        .arg("--out")
        .arg(&out)
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while finished(&out).len() < 2 && start.elapsed() < Duration::from_secs(120) {
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let before = finished(&out);
    assert!(
        (2..8).contains(&before.len()),
        "the kill must land mid-sweep: {before:?}"
    );
    let summaries: Vec<String> = before
        .iter()
        .map(|id| read(&out.join("runs").join(id).join("summary.json")))
        .collect();
    let o = sweep(&path, &out, &["--jobs", "1"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains(&format!(
            "{} of 8 runs finished here, {} already done",
            8 - before.len(),
            before.len()
        )),
        "{stderr}"
    );
    // No run done twice: the earlier summaries (their `seconds` included) are untouched.
    for (id, s) in before.iter().zip(&summaries) {
        assert_eq!(
            &read(&out.join("runs").join(id).join("summary.json")),
            s,
            "{id}"
        );
    }
    assert_eq!(
        without_seconds(&read(&out.join("results.csv"))),
        without_seconds(&read(&whole.join("results.csv")))
    );
    for id in finished(&whole) {
        for f in ["cost.csv", "trajectory.csv", "frames/frame_00040.png"] {
            assert_eq!(
                std::fs::read(whole.join("runs").join(&id).join(f)).unwrap(),
                std::fs::read(out.join("runs").join(&id).join(f)).unwrap(),
                "{id}/{f}"
            );
        }
        // Nothing the killed run left half-written stays.
        assert!(!out
            .join("runs")
            .join(&id)
            .join(".cost.csv.partial")
            .exists());
    }
}

#[test]
fn slurm_array_gives_the_local_results() {
    let has_sbatch = Command::new("sbatch")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_sbatch {
        assert!(
            std::env::var("COVGRID_REQUIRE_SLURM").as_deref() != Ok("1"),
            "COVGRID_REQUIRE_SLURM=1 but sbatch is not on PATH"
        );
        println!("SKIPPED slurm_array_gives_the_local_results: no sbatch on PATH");
        return;
    }
    let dir = scratch("slurm");
    let path = sweep_2x3(&dir);
    let local = dir.join("local");
    sweep(&path, &local, &["--jobs", "2"]);
    let out = dir.join("cluster");
    let o = sweep(
        &path,
        &out,
        &["--slurm", "--submit", "--max-parallel", "2", "--time", "10"],
    );
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    let script = read(&out.join("sweep.sbatch"));
    assert!(script.contains("#SBATCH --array=0-5%2"), "{script}");
    assert!(
        script.contains("--shard \"$SLURM_ARRAY_TASK_ID/6\""),
        "{script}"
    );
    let ids: Vec<&str> = stdout
        .lines()
        .find_map(|l| l.strip_prefix("submitted array job "))
        .map(|l| l.split(" and collect job ").collect())
        .unwrap_or_else(|| panic!("no job ids in {stdout}"));
    assert_eq!(ids.len(), 2, "{stdout}");
    let start = Instant::now();
    loop {
        let q = Command::new("squeue")
            .args(["-h", "-j", &format!("{},{}", ids[0], ids[1])])
            .output()
            .unwrap();
        let queued = String::from_utf8_lossy(&q.stdout).trim().to_string();
        if queued.is_empty() && out.join("results.csv").exists() {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "the jobs did not finish: {queued}"
        );
        std::thread::sleep(Duration::from_millis(250));
    }
    assert_eq!(
        without_seconds(&read(&out.join("results.csv"))),
        without_seconds(&read(&local.join("results.csv")))
    );
}

/// A sweep over array elements: a density component's field and one coordinate of one
/// vehicle's position.
const INDEXED: &str = r#"combine = "zip"
[base]
[base.domain]
boundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
[base.grid]
resolution = 32
[base.density]
kind = "gaussian"
components = [
    { center = [0.3, 0.3], sigma = 0.1, weight = 1.0 },
    { center = [0.7, 0.7], sigma = 0.2, weight = 2.0 },
]
[base.vehicles]
positions = [[0.125, 0.125], [0.875, 0.875]]
[base.control]
iterations = 1

[axes]
"density.components[1].sigma" = [0.05, 0.3]
"vehicles.positions[0][1]" = [0.25, 0.5]
"#;

/// The value at `steps` (keys and indices) in a TOML table.
fn at<'t>(table: &'t toml::Table, steps: &[&str]) -> &'t toml::Value {
    let (first, rest) = steps.split_first().expect("a step");
    let mut node = &table[*first];
    for step in rest {
        node = match step.parse::<usize>() {
            Ok(i) => &node[i],
            Err(_) => &node[*step],
        };
    }
    node
}

#[test]
fn array_elements_are_swept_by_index() {
    let dir = scratch("indexed");
    let path = dir.join("i.toml");
    std::fs::write(&path, INDEXED).unwrap();
    let runs = dry_run(&path);
    let values: Vec<&str> = runs.iter().map(|(_, v)| v.as_str()).collect();
    assert_eq!(
        values,
        [
            "density.components[1].sigma=0.05 vehicles.positions[0][1]=0.25",
            "density.components[1].sigma=0.3 vehicles.positions[0][1]=0.5",
        ]
    );
    let out = dir.join("out");
    sweep(&path, &out, &[]);
    for ((id, _), (sigma, y)) in runs.iter().zip([(0.05, 0.25), (0.3, 0.5)]) {
        let run = out.join("runs").join(id);
        let s: toml::Table = toml::from_str(&read(&run.join("scenario.toml"))).unwrap();
        let float = |steps: &[&str]| at(&s, steps).as_float().unwrap_or(f64::NAN);
        // The swept element's field, and nothing else of either array, changes.
        assert_eq!(float(&["density", "components", "1", "sigma"]), sigma);
        assert_eq!(float(&["density", "components", "1", "weight"]), 2.0);
        assert_eq!(float(&["density", "components", "1", "center", "0"]), 0.7);
        assert_eq!(float(&["density", "components", "0", "sigma"]), 0.1);
        assert_eq!(float(&["vehicles", "positions", "0", "0"]), 0.125);
        assert_eq!(float(&["vehicles", "positions", "0", "1"]), y);
        assert_eq!(float(&["vehicles", "positions", "1", "1"]), 0.875);
        // The run started from that position (on the lattice, which holds it exactly).
        let start = read(&run.join("trajectory.csv"));
        assert!(
            start.lines().any(|l| l == format!("0,0,0.125,{y}")),
            "{id}: {start}"
        );
    }
}

/// The `line:column:` of the first `needle` in `text`, as messages write it.
fn line_column(text: &str, needle: &str) -> String {
    let at = text.find(needle).expect("needle in text");
    let line = text[..at].matches('\n').count() + 1;
    let column = text[..at].chars().rev().take_while(|&c| c != '\n').count() + 1;
    format!(":{line}:{column}:")
}

#[test]
fn bad_array_keys_are_located() {
    let dir = scratch("bad-indexed");
    let one = "[base.density]\nkind = \"gaussian\"\ncomponents = [{ center = [0.5, 0.5], sigma = 0.1, weight = 1.0 }]\n";
    // (axis line, where the error points, fragments the message must hold)
    let cases: Vec<(&str, &str, Vec<&str>)> = vec![
        (
            "\"density.components[1].sigma\" = [0.2]",
            "\"density.components[1]",
            vec![
                "axes.\"density.components[1].sigma\"",
                "run 0",
                "density.components[1]: index 1 is out of range",
                "density.components has 1 element in the base scenario",
            ],
        ),
        (
            "\"vehicles.count[0]\" = [2]",
            "\"vehicles.count[0]",
            vec![
                "axes.\"vehicles.count[0]\"",
                "vehicles.count is an integer in the base scenario, not an array",
            ],
        ),
        (
            "\"density.components.0.sigma\" = [0.2]",
            "\"density.components.0",
            vec![
                "density.components is an array in the base scenario, not a table",
                "density.components[0]",
            ],
        ),
        (
            "\"formation.pairs[0].i\" = [1]",
            "\"formation.pairs",
            vec!["formation.pairs is not in the base scenario"],
        ),
        (
            "\"density.components[x].sigma\" = [0.2]",
            "\"density.components[x]",
            vec!["expected a dotted scenario key"],
        ),
        (
            "\"density.components[0.sigma\" = [0.2]",
            "\"density.components[0.",
            vec!["expected a dotted scenario key"],
        ),
        (
            "\"[0]\" = [0.2]",
            "\"[0]",
            vec!["expected a dotted scenario key"],
        ),
        // A value the loader refuses: its message names the element's field, located
        // at the value.
        (
            "\"density.components[0].sigma\" = [0.1, -1.0]",
            "-1.0",
            vec![
                "axes.\"density.components[0].sigma\"",
                "value -1.0, run 1",
                "density.components[0].sigma",
            ],
        ),
    ];
    for (k, (axis, location_of, fragments)) in cases.iter().enumerate() {
        let text = format!("{}\n[axes]\n{axis}\n", base(5, one));
        let path = dir.join(format!("bad{k}.toml"));
        std::fs::write(&path, &text).unwrap();
        let mut c = covgrid(&["sweep", "--dry-run"]);
        c.arg(&path);
        let o = run(c);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "case {k}: {stderr}");
        let located = format!("bad{k}.toml{}", line_column(&text, location_of));
        assert!(
            stderr.contains(&located),
            "case {k}: {located:?} not in {stderr}"
        );
        for f in fragments {
            assert!(stderr.contains(f), "case {k}: {f:?} not in {stderr}");
        }
    }
}
