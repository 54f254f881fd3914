//! What `covgrid run` leaves in its output folder: complete results and `summary.json` for a
//! run that ends, interrupted by SIGINT or SIGTERM included; nothing presented as results,
//! and no older `summary.json`, for a run that fails at load or mid-way, or that a second
//! SIGINT ends at once. Also inputs that must neither write outside the folder nor block:
//! names that are paths, FIFOs, folders, huge thread counts.

mod common;

use common::TempDir;

use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

fn covgrid(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_covgrid"));
    c.args(args);
    c
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn output(mut c: Command) -> Output {
    let o = c.output().expect("start covgrid");
    assert!(!stderr(&o).contains("panicked"), "panic:\n{}", stderr(&o));
    o
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The names in `dir`, sorted.
fn listing(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

/// Waits for `child` to exit; kills it and fails if it is still running after `bound`
/// (a guard against a hang, not a timing check).
fn wait_bounded(mut child: Child, bound: Duration, what: &str) -> Output {
    let start = Instant::now();
    while child.try_wait().expect("poll covgrid").is_none() {
        if start.elapsed() > bound {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{what}: covgrid still running after {bound:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let o = child.wait_with_output().expect("collect covgrid's output");
    assert!(!stderr(&o).contains("panicked"), "panic:\n{}", stderr(&o));
    o
}

const SQUARE: &str = "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n";

/// A run far longer than any test waits: a moving density (so the vehicles never settle)
/// on the CPU twins, a million iterations, no tolerance.
fn endless(name: &str) -> String {
    format!(
        "name = \"{name}\"\n{SQUARE}[grid]\nresolution = 128\n[density]\nkind = \"expression\"\nexpr = \"2 + sin(6*x + t)\"\n[vehicles]\ncount = 8\n[control]\niterations = 1000000\ntolerance = 0.0\n"
    )
}

const STALE: &str = "{\"scenario\": \"an older run\"}\n";

/// Starts an endless run into `dir`, sends it `signal` once it has begun iterating, and
/// checks that it ended cleanly with exit status `code` and complete outputs.
fn interrupt_with(signal: &str, code: i32) {
    let tmp = TempDir::new(&format!("signal-{signal}"));
    let file = tmp.join("endless.toml");
    std::fs::write(&file, endless("endless")).unwrap();
    let dir = tmp.join("out");
    let child = covgrid(&["run", file.to_str().unwrap(), "--backend", "cpu", "-q"])
        .arg("--out")
        .arg(&dir)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start covgrid");
    // The CSVs exist once the handlers are installed and the run has started.
    let start = Instant::now();
    while !dir.join(".cost.csv.partial").exists() {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "the run did not start"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(500));
    let sent = Command::new("kill")
        .args([&format!("-{signal}"), &child.id().to_string()])
        .status()
        .expect("run kill");
    assert!(sent.success(), "kill -{signal} failed");
    let o = wait_bounded(child, Duration::from_secs(120), signal);
    assert_eq!(o.status.code(), Some(code), "{signal}: {}", stderr(&o));

    let summary: Value = serde_json::from_str(&read(&dir.join("summary.json"))).unwrap();
    assert_eq!(summary["stopped"], "interrupted", "{summary}");
    assert_eq!(summary["converged"], false);
    let iterations = summary["iterations"].as_u64().unwrap() as usize;
    assert!(iterations < 1_000_000, "the run was not cut short");
    // "stopped" comes right after "converged".
    let text = read(&dir.join("summary.json"));
    let (c, s) = (
        text.find("\"converged\"").unwrap(),
        text.find("\"stopped\"").unwrap(),
    );
    assert!(c < s && !text[c..s].contains("\"final_cost\""), "{text}");

    // Every iteration the summary counts, and no more, is in the CSVs.
    let cost = read(&dir.join("cost.csv"));
    let mut lines = cost.lines();
    assert_eq!(lines.next(), Some("iteration,cost,max_step"));
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), iterations + 1, "cost.csv rows");
    assert!(rows[iterations].starts_with(&format!("{iterations},")));
    let trajectory = read(&dir.join("trajectory.csv"));
    assert_eq!(trajectory.lines().count(), 1 + (iterations + 1) * 8);
    assert!(trajectory
        .lines()
        .last()
        .unwrap()
        .starts_with(&format!("{iterations},7,")));
    let names = listing(&dir);
    for name in ["scenario.toml", "paths.png", "final.png", "cost.png"] {
        assert!(names.iter().any(|n| n == name), "{name} missing: {names:?}");
    }
    assert!(
        !names.iter().any(|n| n.ends_with(".partial")),
        "temporary files left: {names:?}"
    );
    // `covgrid render` reads the interrupted run back.
    let o = output(covgrid(&["render", dir.to_str().unwrap()]));
    assert_eq!(o.status.code(), Some(0), "render: {}", stderr(&o));
}

#[test]
#[cfg(unix)]
fn sigint_ends_a_run_cleanly_with_status_130() {
    interrupt_with("INT", 130);
}

#[test]
#[cfg(unix)]
fn sigterm_ends_a_run_cleanly_with_status_143() {
    interrupt_with("TERM", 143);
}

#[test]
#[cfg(unix)]
fn a_second_sigint_ends_the_process_at_once_with_status_130() {
    let tmp = TempDir::new("signal-twice");
    let file = tmp.join("big.toml");
    // Figures of 8192 pixels with 64 cells to tint: each takes a while to draw, so the
    // second signal, sent once the first figure is in place, finds the others undrawn.
    let scenario =
        endless("big").replace("count = 8", "count = 64") + "[output]\nframe_size = 8192\n";
    std::fs::write(&file, scenario).unwrap();
    let dir = tmp.join("out");
    let mut child = covgrid(&["run", file.to_str().unwrap(), "--backend", "cpu", "-q"])
        .arg("--out")
        .arg(&dir)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start covgrid");
    let sigint = |child: &Child| {
        let sent = Command::new("kill")
            .args(["-INT", &child.id().to_string()])
            .status()
            .expect("run kill");
        assert!(sent.success(), "kill -INT failed");
    };
    // Waits (bounded, as a hang guard) until `path` exists; fails if covgrid exits first.
    let wait_for = |child: &mut Child, path: &Path| {
        let start = Instant::now();
        while !path.exists() {
            if let Some(status) = child.try_wait().expect("poll covgrid") {
                panic!(
                    "covgrid exited ({status}) before {} appeared",
                    path.display()
                );
            }
            if start.elapsed() > Duration::from_secs(300) {
                let _ = child.kill();
                let _ = child.wait();
                panic!("{} did not appear", path.display());
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    // The handlers are installed and the run is iterating: the first signal ends it after
    // its iteration, and the end phase draws the figures, paths.png first.
    wait_for(&mut child, &dir.join(".cost.csv.partial"));
    sigint(&child);
    wait_for(&mut child, &dir.join("paths.png"));
    sigint(&child);
    let o = wait_bounded(child, Duration::from_secs(300), "second INT");
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));

    // The run presented no results: no summary, no CSVs or scenario under their final names
    // (they are renamed into place only after the figures); what is left is temporary files
    // and figures that were complete when the process ended.
    let names = listing(&dir);
    for name in [
        "summary.json",
        "cost.csv",
        "trajectory.csv",
        "scenario.toml",
    ] {
        assert!(
            !names.iter().any(|n| n == name),
            "{name} present: {names:?}"
        );
    }
    let figures: Vec<&String> = names.iter().filter(|n| !n.ends_with(".partial")).collect();
    assert!(
        figures.len() < 5,
        "every figure was drawn, so the second signal came too late: {names:?}"
    );
    for name in figures {
        assert!(name.ends_with(".png"), "unexpected file {name}: {names:?}");
        let (width, height, _) = covgrid::render::decode_png(&dir.join(name))
            .unwrap_or_else(|e| panic!("{name} is not a complete PNG: {e}"));
        assert_eq!(width.max(height), 8192, "{name}");
    }
}

#[test]
fn a_density_that_turns_negative_midway_leaves_no_results() {
    // 1 - t is fine until t = 1 and negative from iteration 11 (t = 1.1) on.
    let tmp = TempDir::new("negative");
    let file = tmp.join("fading.toml");
    std::fs::write(
        &file,
        format!("name = \"fading\"\n{SQUARE}[density]\nkind = \"expression\"\nexpr = \"1 - t\"\n[grid]\nresolution = 32\n[vehicles]\ncount = 4\n[control]\niterations = 30\ntolerance = 0.0\n"),
    )
    .unwrap();
    // A folder that held an older run: its summary must go, its other files stay.
    let dir = tmp.join("out");
    std::fs::create_dir(&dir).unwrap();
    std::fs::write(dir.join("summary.json"), STALE).unwrap();
    std::fs::write(dir.join("notes.txt"), "mine\n").unwrap();
    let o = output({
        let mut c = covgrid(&["run", file.to_str().unwrap(), "--backend", "cpu", "-q"]);
        c.arg("--out").arg(&dir);
        c
    });
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    // The load-time format: file:line:column: field: message (expr's value is at 6:8).
    let expected = format!(
        "{}:6:8: density.expr: the density is negative",
        file.display()
    );
    assert!(err.contains(&expected), "{err}");
    assert!(err.contains("t = 1.1"), "{err}");
    assert_eq!(listing(&dir), ["notes.txt"], "{err}");

    // The same into a folder that did not exist: none is left behind.
    let fresh = tmp.join("fresh");
    let mut c = covgrid(&["run", file.to_str().unwrap(), "--backend", "cpu", "-q"]);
    c.arg("--out").arg(&fresh);
    assert_eq!(output(c).status.code(), Some(2));
    assert!(!fresh.exists(), "{:?}", listing(&fresh));
}

#[test]
fn a_bad_scenario_removes_a_stale_summary_from_out() {
    let tmp = TempDir::new("bad");
    let file = tmp.join("bad.toml");
    std::fs::write(
        &file,
        format!("{SQUARE}[grid]\nresolution = \"many\"\n[vehicles]\ncount = 4\n"),
    )
    .unwrap();
    let dir = tmp.join("out");
    std::fs::create_dir(&dir).unwrap();
    std::fs::write(dir.join("summary.json"), STALE).unwrap();
    std::fs::write(dir.join("cost.csv"), "iteration,cost,max_step\n0,1,0\n").unwrap();
    let mut c = covgrid(&["run", file.to_str().unwrap(), "--backend", "cpu", "-q"]);
    c.arg("--out").arg(&dir);
    let o = output(c);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("grid.resolution"), "{err}");
    // The summary is gone; the older run's other files are as they were.
    assert_eq!(listing(&dir), ["cost.csv"]);
    assert_eq!(
        read(&dir.join("cost.csv")),
        "iteration,cost,max_step\n0,1,0\n"
    );
}

#[test]
fn names_that_are_not_plain_file_names_are_refused() {
    let tmp = TempDir::new("names");
    let body = format!(
        "{SQUARE}[grid]\nresolution = 16\n[vehicles]\ncount = 2\n[control]\niterations = 2\n"
    );
    for name in [
        "../../escaped",
        "/tmp/covgrid-absolute",
        "..",
        ".",
        "",
        "a/b",
        "a b",
        "a\\\\b",
    ] {
        let file = tmp.join("named.toml");
        std::fs::write(&file, format!("name = \"{name}\"\n{body}")).unwrap();
        for command in ["check", "run"] {
            let o = output({
                let mut c = covgrid(&[command, file.to_str().unwrap()]);
                c.current_dir(&tmp.0);
                c
            });
            let err = stderr(&o);
            assert_eq!(o.status.code(), Some(2), "{command} {name:?}: {err}");
            assert!(
                err.contains(&format!("{}:1:8: name: ", file.display())),
                "{command} {name:?}: {err}"
            );
        }
        // Nothing was written anywhere: not in covgrid-out, not beside it.
        assert_eq!(listing(&tmp.0), ["named.toml"], "{name:?}");
    }
    assert!(!Path::new("/tmp/covgrid-absolute").exists());
    // A stem that is not a plain name, without `name`, is refused too, and says so.
    let file = tmp.join("two words.toml");
    std::fs::write(&file, &body).unwrap();
    let o = output(covgrid(&["check", file.to_str().unwrap()]));
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("name: \"two words\" (the file's stem"),
        "{}",
        stderr(&o)
    );
    // Plain names pass, and name the folder under covgrid-out.
    let file = tmp.join("named.toml");
    std::fs::write(&file, format!("name = \"Run-1_v.2\"\n{body}")).unwrap();
    let o = output({
        let mut c = covgrid(&["run", file.to_str().unwrap(), "--backend", "cpu", "-q"]);
        c.current_dir(&tmp.0);
        c
    });
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(tmp.join("covgrid-out/Run-1_v.2/summary.json").is_file());
}

#[cfg(unix)]
fn mkfifo(path: &Path) {
    let made = Command::new("mkfifo")
        .arg(path)
        .status()
        .expect("run mkfifo");
    assert!(made.success(), "mkfifo {}", path.display());
}

#[test]
#[cfg(unix)]
fn a_fifo_or_a_folder_as_the_scenario_is_refused() {
    let tmp = TempDir::new("fifo-scenario");
    let fifo = tmp.join("fifo.toml");
    mkfifo(&fifo);
    let folder = tmp.join("folder.toml");
    std::fs::create_dir(&folder).unwrap();
    for (path, what) in [(&fifo, "a FIFO"), (&folder, "a folder")] {
        for command in ["check", "run"] {
            let child = covgrid(&[command, path.to_str().unwrap()])
                .current_dir(&tmp.0)
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .expect("start covgrid");
            let o = wait_bounded(child, Duration::from_secs(30), what);
            let err = stderr(&o);
            assert_eq!(o.status.code(), Some(2), "{command} {what}: {err}");
            assert!(
                err.contains(&format!(
                    "{}: cannot read: not a regular file ({what})",
                    path.display()
                )),
                "{err}"
            );
        }
    }
}

#[test]
#[cfg(unix)]
fn a_fifo_as_the_density_image_is_refused() {
    let tmp = TempDir::new("fifo-image");
    mkfifo(&tmp.join("map.png"));
    let file = tmp.join("image.toml");
    std::fs::write(
        &file,
        format!("{SQUARE}[density]\nkind = \"image\"\npath = \"map.png\"\n[vehicles]\ncount = 2\n"),
    )
    .unwrap();
    let child = covgrid(&["check", file.to_str().unwrap()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start covgrid");
    let o = wait_bounded(child, Duration::from_secs(30), "image FIFO");
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("density.path") && err.contains("not a regular file (a FIFO)"),
        "{err}"
    );
}

#[test]
fn a_thread_count_above_1024_is_refused() {
    let tmp = TempDir::new("threads");
    for threads in ["99999999999", "1025", "0"] {
        for args in [
            vec!["run", "--threads", threads, "--backend", "cpu", "-q"],
            vec![
                "bench",
                "--threads",
                threads,
                "--backend",
                "cpu",
                "--resolution",
                "8",
            ],
        ] {
            let o = output({
                let mut c = covgrid(&args);
                c.current_dir(&tmp.0);
                c
            });
            let err = stderr(&o);
            assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
            assert!(err.contains("--threads"), "{err}");
        }
    }
    assert_eq!(listing(&tmp.0), Vec::<String>::new(), "nothing is written");
}

#[test]
fn a_cost_that_turns_infinite_while_running_is_a_located_error() {
    // 1/|x − 0.25| is positive at every sampled distance, so the scenario loads; the cell
    // centre at exactly 0.25 from the vehicle makes it infinite in the first evaluation.
    let tmp = TempDir::new("pole");
    let file = tmp.join("pole.toml");
    std::fs::write(
        &file,
        format!("name = \"pole\"\n{SQUARE}[cost]\nkind = \"expression\"\nexpr = \"1/abs(x-0.25)\"\n[grid]\nresolution = 4\n[vehicles]\npositions = [[0.375, 0.125]]\n"),
    )
    .unwrap();
    let dir = tmp.join("out");
    let o = output({
        let mut c = covgrid(&["run", file.to_str().unwrap(), "--backend", "cpu", "-q"]);
        c.arg("--out").arg(&dir);
        c
    });
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    let expected = format!("{}:6:8: cost.expr: f(x) = inf", file.display());
    assert!(err.contains(&expected), "{err}");
    assert!(err.contains("x = 0.25") && err.contains("t = 0"), "{err}");
    assert!(!dir.exists(), "{:?}", listing(&dir));
}
