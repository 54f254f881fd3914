//! Scenario files under random damage, and `covgrid check`'s printed form.
//!
//! - Mutations of the example files (byte flips, deletions, duplicated lines, numbers
//!   replaced by extremes) never panic, and load either to a scenario or to an input error
//!   (exit code 2) that names the file. Run on a thread with a small stack, so that deep
//!   recursion on hostile input would show.
//! - For every example, `scenario::to_toml` (what `covgrid check` prints) parses and
//!   resolves to an equal `ScenarioFile`, and has no line holding a lone number.

use std::path::{Path, PathBuf};

use covgrid::scenario::{self, ScenarioFile};
use proptest::prelude::*;

fn examples() -> Vec<(PathBuf, String)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("examples/")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|p| {
            let text = std::fs::read_to_string(&p).expect("read example");
            (p, text)
        })
        .collect()
}

/// Replacements for a number in the text.
const EXTREMES: &[&str] = &[
    "1e308",
    "-1e308",
    "-0",
    "-0.0",
    "nan",
    "\"nan\"",
    "inf",
    "18446744073709551616",
    "-9223372036854775809",
    "4294967296",
    "1e-320",
    "0",
];

/// One damage to `text`, chosen by `kind` and placed by `at` (a fraction of the length).
fn mutate(text: &str, kind: u8, at: f64, pick: usize) -> Vec<u8> {
    let mut bytes = text.as_bytes().to_vec();
    let k = ((bytes.len() as f64 * at) as usize).min(bytes.len().saturating_sub(1));
    match kind % 4 {
        0 => bytes[k] ^= 1 << (pick % 8),
        1 => {
            let end = (k + 1 + pick % 16).min(bytes.len());
            bytes.drain(k..end);
        }
        2 => {
            let lines: Vec<&str> = text.split_inclusive('\n').collect();
            let line = (lines.len() as f64 * at) as usize % lines.len().max(1);
            let mut out = String::new();
            for (n, l) in lines.iter().enumerate() {
                out.push_str(l);
                if n == line {
                    out.push_str(l);
                }
            }
            bytes = out.into_bytes();
        }
        _ => {
            // The number nearest after `k`, replaced by an extreme.
            let starts: Vec<usize> = (0..bytes.len())
                .filter(|&i| {
                    bytes[i].is_ascii_digit() && (i == 0 || !bytes[i - 1].is_ascii_alphanumeric())
                })
                .collect();
            if let Some(&s) = starts.iter().find(|&&s| s >= k).or(starts.first()) {
                let mut e = s;
                while e < bytes.len() && (bytes[e].is_ascii_digit() || b".eE_".contains(&bytes[e]))
                {
                    e += 1;
                }
                bytes.splice(s..e, EXTREMES[pick % EXTREMES.len()].bytes());
            }
        }
    }
    bytes
}

/// Loads `bytes` as a scenario file next to the examples' (so an image path resolves)
/// and checks the contract: Ok, or an exit-2 error naming the file.
fn load_checks(name: &str, bytes: &[u8]) -> Result<(), TestCaseError> {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("scenario_props-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch folder");
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/map.png"),
        dir.join("map.png"),
    )
    .expect("copy map.png");
    let file = dir.join(name);
    std::fs::write(&file, bytes).expect("write");
    if let Err(e) = scenario::load(&file) {
        let message = e.to_string();
        prop_assert_eq!(e.exit_code(), 2, "{}", message);
        prop_assert!(
            message.contains(&file.display().to_string()),
            "no file name: {}",
            message
        );
        prop_assert!(message.chars().count() < 1000, "long message: {}", message);
    }
    Ok(())
}

#[test]
fn mutated_examples_load_or_fail_cleanly() {
    let files = examples();
    let run = move || {
        let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig {
            cases: 96,
            failure_persistence: None,
            ..ProptestConfig::default()
        });
        let strategy = (0..files.len(), any::<u8>(), 0.0..1.0f64, any::<usize>());
        runner
            .run(&strategy, |(f, kind, at, pick)| {
                let (path, text) = &files[f];
                let name = path.file_name().unwrap().to_string_lossy().into_owned();
                load_checks(&name, &mutate(text, kind, at, pick))
            })
            .map_err(|e| e.to_string())
    };
    let result = std::thread::Builder::new()
        .stack_size(256 << 10)
        .spawn(run)
        .expect("spawn")
        .join()
        .expect("no panic");
    result.unwrap();
}

#[test]
fn every_mutation_kind_changes_the_text() {
    // The generator is not a no-op (a negative test of the property's input).
    let (_, text) = &examples()[0];
    for kind in 0..4 {
        assert_ne!(mutate(text, kind, 0.5, 3), text.as_bytes(), "kind {kind}");
    }
}

/// Whether a line holds nothing but a number (with an optional trailing comma).
fn lone_number(line: &str) -> bool {
    let t = line.trim().trim_end_matches(',');
    !t.is_empty() && t.parse::<f64>().is_ok()
}

#[test]
fn check_output_of_every_example_resolves_to_the_same_file() {
    for (path, _) in examples() {
        let original = scenario::load(&path).expect("example loads");
        let printed = scenario::to_toml(&original.file);
        let bad: Vec<&str> = printed.lines().filter(|l| lone_number(l)).collect();
        assert!(
            bad.is_empty(),
            "{}: lone numbers {bad:?} in\n{printed}",
            path.display()
        );
        let parsed: ScenarioFile = toml::from_str(&printed).expect("valid TOML");
        assert_eq!(parsed, original.file, "{}", path.display());
        // Resolved next to the original, so relative paths (an image) still resolve.
        let again = scenario::parse(&printed, &path).expect("printed scenario validates");
        assert_eq!(again.file, original.file, "{}", path.display());
        assert_eq!(again.positions, original.positions, "{}", path.display());
    }
}

#[test]
fn lone_number_detects_the_mangled_layout() {
    // The layout `covgrid check` must not print: a negative test of the comparator.
    let mangled = "boundary = [\n    [\n    0.0,\n    0.0,\n],\n]\n";
    assert!(mangled.lines().any(lone_number));
    assert!(!"    [0.0, 0.0],".lines().any(lone_number));
}
