//! Bad scenario files, through the real binary: each gives a short error that names the
//! file, the field and (where the file spells it out) the line and column; exits 2; does
//! not panic; and writes nothing (the `--out` folder is never created).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use covgrid::scenario::{self, ScenarioFile};

/// A fresh temporary folder for one test, removed when dropped.
struct Case {
    dir: PathBuf,
}

impl Case {
    fn new(name: &str) -> Case {
        let dir =
            std::env::temp_dir().join(format!("covgrid-bad_input-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create the test folder");
        Case { dir }
    }

    /// Writes `text` to `scenario.toml` in the folder and returns its path.
    fn scenario(&self, text: &str) -> PathBuf {
        let path = self.dir.join("scenario.toml");
        std::fs::write(&path, text).expect("write the scenario");
        path
    }

    fn out(&self) -> PathBuf {
        self.dir.join("out")
    }

    /// `covgrid run FILE --out DIR/out --backend cpu`.
    fn run(&self, file: &Path) -> Output {
        Command::new(env!("CARGO_BIN_EXE_covgrid"))
            .arg("run")
            .arg(file)
            .arg("--out")
            .arg(self.out())
            .args(["--backend", "cpu"])
            .output()
            .expect("start covgrid")
    }

    /// Runs `file`, checks the common contract of a bad input, and returns stderr.
    fn rejects(&self, file: &Path) -> String {
        let output = self.run(file);
        let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
        assert_eq!(
            output.status.code(),
            Some(2),
            "exit status; stderr:\n{stderr}"
        );
        assert!(!stderr.contains("panicked"), "panic:\n{stderr}");
        assert!(
            stderr.contains(&file.display().to_string()),
            "stderr does not name the file:\n{stderr}"
        );
        assert!(stderr.lines().count() <= 2, "error is not short:\n{stderr}");
        assert!(
            !self.out().exists(),
            "the output folder was created:\n{stderr}"
        );
        assert!(
            output.stdout.is_empty(),
            "stdout: {}",
            String::from_utf8_lossy(&output.stdout)
        );
        stderr
    }

    /// Writes `text`, runs it, and checks the error reads `FILE:LINE:COL: FIELD: ...` and
    /// contains `word`.
    fn rejects_at(
        &self,
        text: &str,
        line: usize,
        column: usize,
        field: &str,
        word: &str,
    ) -> String {
        let file = self.scenario(text);
        let stderr = self.rejects(&file);
        let head = format!("{}:{line}:{column}: {field}: ", file.display());
        assert!(stderr.contains(&head), "expected `{head}` in:\n{stderr}");
        assert!(stderr.contains(word), "expected `{word}` in:\n{stderr}");
        stderr
    }
}

impl Drop for Case {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// The unit square with `extra` after `[domain]`'s boundary (line 3 on), and 3 vehicles.
const SQUARE: &str = "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n";

fn square(extra: &str) -> String {
    format!("{SQUARE}{extra}")
}

const VEHICLES: &str = "[vehicles]\npositions = [[0.25, 0.25], [0.75, 0.25], [0.5, 0.75]]\n";

// --- unreadable files ---------------------------------------------------------------

#[test]
fn missing_file() {
    let t = Case::new("missing-file");
    let file = t.dir.join("no-such-scenario.toml");
    let stderr = t.rejects(&file);
    assert!(stderr.contains("cannot read"), "{stderr}");
}

#[test]
fn directory_given_as_the_file() {
    let t = Case::new("directory");
    let file = t.dir.join("a-folder.toml");
    std::fs::create_dir(&file).unwrap();
    let stderr = t.rejects(&file);
    assert!(stderr.contains("cannot read"), "{stderr}");
}

#[test]
fn read_error_names_its_cause_once() {
    let t = Case::new("read-cause");
    let file = t.dir.join("no-such-scenario.toml");
    let stderr = t.rejects(&file);
    let cause = std::fs::read(&file).unwrap_err().to_string();
    assert_eq!(
        stderr.matches(&cause).count(),
        1,
        "cause `{cause}` missing or repeated:\n{stderr}"
    );
}

// --- TOML syntax ----------------------------------------------------------------------

#[test]
fn malformed_toml() {
    let t = Case::new("malformed");
    // Line 2 has a key without `=`.
    let file = t.scenario("[domain]\nboundary [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]\n");
    let stderr = t.rejects(&file);
    let head = format!("{}:2:10: ", file.display());
    assert!(stderr.contains(&head), "expected `{head}` in:\n{stderr}");
    assert!(stderr.contains("expected `=`"), "{stderr}");
}

#[test]
fn unterminated_string() {
    let t = Case::new("unterminated");
    let file = t.scenario("name = \"fig2\n[domain]\n");
    let stderr = t.rejects(&file);
    assert!(
        stderr.contains(&format!("{}:1:", file.display())),
        "{stderr}"
    );
    assert!(stderr.contains("string"), "{stderr}");
}

#[test]
fn duplicate_table() {
    let t = Case::new("duplicate");
    let text = square(&format!(
        "[grid]\nresolution = 32\n{VEHICLES}[grid]\nresolution = 64\n"
    ));
    let file = t.scenario(&text);
    let stderr = t.rejects(&file);
    assert!(
        stderr.contains(&format!("{}:7:", file.display())),
        "{stderr}"
    );
    assert!(stderr.contains("duplicate"), "{stderr}");
}

// --- unknown and missing keys ---------------------------------------------------------

#[test]
fn unknown_top_level_key() {
    let t = Case::new("unknown-top");
    let text = format!("colour = \"red\"\n{SQUARE}{VEHICLES}");
    t.rejects_at(&text, 1, 1, "colour", "unknown field");
}

#[test]
fn unknown_key_in_a_table() {
    let t = Case::new("unknown-grid");
    let text = square(&format!("[grid]\nresolutoin = 5\n{VEHICLES}"));
    let stderr = t.rejects_at(&text, 4, 1, "grid.resolutoin", "unknown field");
    assert!(
        stderr.contains("resolution"),
        "the message should list the known keys:\n{stderr}"
    );
}

#[test]
fn unknown_key_in_a_tagged_table() {
    // `[density]` is an internally tagged enum: serde loses the key's span, so the error
    // is pointed at the key by looking it up in the table.
    let t = Case::new("unknown-density");
    let text = square(&format!("[density]\nkind = \"exponential\"\ncenter = [0.5, 0.5]\nrate = 1.0\ncentre = 2\n{VEHICLES}"));
    t.rejects_at(&text, 7, 1, "density.centre", "unknown field");
}

#[test]
fn unknown_density_kind() {
    let t = Case::new("unknown-kind");
    let text = square(&format!("[density]\nkind = \"gaussan\"\n{VEHICLES}"));
    t.rejects_at(&text, 4, 8, "density.kind", "unknown variant");
}

#[test]
fn missing_boundary() {
    let t = Case::new("missing-boundary");
    let text = format!("[domain]\nobstacles = []\n{VEHICLES}");
    t.rejects_at(&text, 1, 1, "domain.boundary", "missing");
}

#[test]
fn missing_vehicles_table() {
    let t = Case::new("missing-vehicles");
    let file = t.scenario(SQUARE);
    let stderr = t.rejects(&file);
    // A key missing from the document itself has no line to point at.
    let head = format!("{}: vehicles: ", file.display());
    assert!(stderr.contains(&head), "expected `{head}` in:\n{stderr}");
    assert!(stderr.contains("missing"), "{stderr}");
}

#[test]
fn vehicles_with_neither_positions_nor_count() {
    let t = Case::new("no-positions-no-count");
    let text = square("[vehicles]\nseed = 3\n");
    let stderr = t.rejects_at(&text, 3, 1, "vehicles", "missing");
    assert!(
        stderr.contains("positions") && stderr.contains("count"),
        "{stderr}"
    );
}

#[test]
fn positions_and_count_together() {
    let t = Case::new("positions-and-count");
    let text = square("[vehicles]\npositions = [[0.5, 0.5]]\ncount = 3\n");
    t.rejects_at(&text, 5, 9, "vehicles.count", "not both");
}

// --- polygons -------------------------------------------------------------------------

#[test]
fn boundary_with_two_points() {
    let t = Case::new("boundary-two-points");
    let text = format!("[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0]]\n{VEHICLES}");
    t.rejects_at(&text, 2, 12, "domain.boundary", "at least 3 points");
}

#[test]
fn obstacle_with_two_points() {
    let t = Case::new("obstacle-two-points");
    let text = square(&format!(
        "obstacles = [[[0.2, 0.2], [0.4, 0.4]]]\n{VEHICLES}"
    ));
    t.rejects_at(&text, 3, 14, "domain.obstacles[0]", "at least 3 points");
}

#[test]
fn bow_tie_boundary() {
    // Symmetric, so its signed area is zero too: the message must still say why.
    let t = Case::new("bow-tie-boundary");
    let text = format!(
        "[domain]\nboundary = [[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]]\n{VEHICLES}"
    );
    t.rejects_at(&text, 2, 12, "domain.boundary", "intersects itself");
}

#[test]
fn bow_tie_obstacle() {
    let t = Case::new("bow-tie-obstacle");
    let text = square(&format!(
        "obstacles = [[[0.1, 0.1], [0.2, 0.1], [0.2, 0.2], [0.1, 0.2]], [[0.4, 0.4], [0.6, 0.6], [0.6, 0.4], [0.4, 0.6]]]\n{VEHICLES}"
    ));
    t.rejects_at(&text, 3, 64, "domain.obstacles[1]", "intersects itself");
}

#[test]
fn repeated_boundary_point() {
    let t = Case::new("repeated-point");
    let text = format!("[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n{VEHICLES}");
    t.rejects_at(&text, 2, 12, "domain.boundary", "repeats");
}

#[test]
fn closed_boundary_repeats_its_first_point() {
    let t = Case::new("closed-ring");
    let text = format!("[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 0.0]]\n{VEHICLES}");
    t.rejects_at(
        &text,
        2,
        12,
        "domain.boundary",
        "the last point repeats the first",
    );
}

#[test]
fn obstacle_fully_outside_the_boundary() {
    let t = Case::new("obstacle-outside");
    let text = square(&format!(
        "obstacles = [[[2.0, 2.0], [3.0, 2.0], [3.0, 3.0]]]\n{VEHICLES}"
    ));
    t.rejects_at(
        &text,
        3,
        14,
        "domain.obstacles[0]",
        "not inside the boundary",
    );
}

#[test]
fn obstacle_straddling_the_boundary() {
    let t = Case::new("obstacle-straddling");
    let text = square(&format!(
        "obstacles = [[[0.8, 0.4], [1.2, 0.4], [1.2, 0.6], [0.8, 0.6]]]\n{VEHICLES}"
    ));
    t.rejects_at(
        &text,
        3,
        14,
        "domain.obstacles[0]",
        "not inside the boundary",
    );
}

#[test]
fn obstacle_edge_crossing_a_notch() {
    // Every vertex of the triangle is inside the notched square, but its top edge crosses
    // the notch: only the edge test catches it.
    let t = Case::new("obstacle-crossing");
    let text = "[domain]\n\
        boundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.5, 0.5], [0.0, 1.0]]\n\
        obstacles = [[[0.2, 0.7], [0.8, 0.7], [0.5, 0.3]]]\n\
        [vehicles]\npositions = [[0.5, 0.1]]\n";
    t.rejects_at(
        text,
        3,
        14,
        "domain.obstacles[0]",
        "not inside the boundary",
    );
}

#[test]
fn collinear_boundary() {
    let t = Case::new("collinear");
    let text = format!("[domain]\nboundary = [[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]\n{VEHICLES}");
    t.rejects_at(&text, 2, 12, "domain.boundary", "zero area");
}

#[test]
fn collinear_boundary_off_axis_values() {
    // Points on y = 0.3: the shoelace sum is not exactly zero in floating point.
    let t = Case::new("collinear-horizontal");
    let text = format!(
        "[domain]\nboundary = [[0.1, 0.3], [0.7, 0.3], [2.3, 0.3], [1.1, 0.3]]\n{VEHICLES}"
    );
    t.rejects_at(&text, 2, 12, "domain.boundary", "zero area");
}

#[test]
fn boundary_coordinates_whose_area_overflows() {
    let t = Case::new("huge-coordinates");
    let text = format!("[domain]\nboundary = [[-1e308, -1e308], [1e308, -1e308], [1e308, 1e308], [-1e308, 1e308]]\n{VEHICLES}");
    t.rejects_at(&text, 2, 12, "domain.boundary", "too large");
}

// --- grid -----------------------------------------------------------------------------

#[test]
fn resolution_zero() {
    let t = Case::new("resolution-zero");
    let text = square(&format!("[grid]\nresolution = 0\n{VEHICLES}"));
    t.rejects_at(&text, 4, 14, "grid.resolution", "between 1 and 16384");
}

#[test]
fn resolution_over_the_memory_limit() {
    let t = Case::new("resolution-memory");
    let text = square(&format!(
        "[grid]\nresolution = 16384\nmax_memory_mb = 1\n{VEHICLES}"
    ));
    let stderr = t.rejects_at(&text, 4, 14, "grid.resolution", "grid.max_memory_mb");
    let mib = (16384u64 * 16384 * covgrid::scenario::BYTES_PER_CELL) >> 20;
    assert!(
        stderr.contains("16384×16384") && stderr.contains(&format!("{mib} MiB")),
        "{stderr}"
    );
}

#[test]
fn resolution_above_the_maximum() {
    let t = Case::new("resolution-max");
    let text = square(&format!("[grid]\nresolution = 16385\n{VEHICLES}"));
    t.rejects_at(&text, 4, 14, "grid.resolution", "between 1 and 16384");
}

#[test]
fn resolution_beyond_u32() {
    let t = Case::new("resolution-u32");
    let text = square(&format!("[grid]\nresolution = 5000000000\n{VEHICLES}"));
    t.rejects_at(&text, 4, 14, "grid.resolution", "invalid value");
}

#[test]
fn negative_resolution() {
    let t = Case::new("resolution-negative");
    let text = square(&format!("[grid]\nresolution = -4\n{VEHICLES}"));
    t.rejects_at(&text, 4, 14, "grid.resolution", "invalid value");
}

#[test]
fn huge_memory_limit_does_not_overflow() {
    // `max_memory_mb` in bytes exceeds u64; it used to wrap to 0 and reject every grid.
    let t = Case::new("memory-overflow");
    let file = t.scenario(&square(&format!(
        "[grid]\nresolution = 32\nmax_memory_mb = 17592186044416\n{VEHICLES}"
    )));
    let output = Command::new(env!("CARGO_BIN_EXE_covgrid"))
        .arg("check")
        .arg(&file)
        .output()
        .unwrap();
    assert_eq!(
        output.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
}

// --- vehicles -------------------------------------------------------------------------

#[test]
fn count_zero() {
    let t = Case::new("count-zero");
    let text = square("[vehicles]\ncount = 0\n");
    t.rejects_at(&text, 4, 9, "vehicles.count", "at least 1");
}

#[test]
fn count_beyond_the_cells() {
    // Used to abort trying to allocate 64 GB for the positions.
    let t = Case::new("count-huge");
    let text = square("[grid]\nresolution = 32\n[vehicles]\ncount = 4000000000\n");
    t.rejects_at(&text, 6, 9, "vehicles.count", "cells inside the domain");
}

#[test]
fn vehicle_outside_the_domain() {
    let t = Case::new("vehicle-outside");
    let text = square("[vehicles]\npositions = [[0.25, 0.25], [0.75, 0.25], [1.5, 0.5]]\n");
    t.rejects_at(
        &text,
        4,
        42,
        "vehicles.positions[2]",
        "vehicle 2 at (1.5, 0.5) is outside the domain",
    );
}

#[test]
fn vehicle_inside_an_obstacle() {
    let t = Case::new("vehicle-in-obstacle");
    let text = square(
        "obstacles = [[[0.4, 0.4], [0.6, 0.4], [0.6, 0.6], [0.4, 0.6]]]\n[vehicles]\npositions = [[0.25, 0.25], [0.5, 0.5]]\n",
    );
    t.rejects_at(
        &text,
        5,
        28,
        "vehicles.positions[1]",
        "vehicle 1 at (0.5, 0.5) is inside obstacle 0",
    );
}

#[test]
fn cluster_center_outside_the_domain() {
    let t = Case::new("cluster-outside");
    let text =
        square("[vehicles]\ncount = 4\ninit = \"cluster\"\ncenter = [2.0, 2.0]\nradius = 0.1\n");
    t.rejects_at(&text, 6, 10, "vehicles.center", "not in the domain");
}

// --- density and cost parameters ------------------------------------------------------

fn gaussian(sigma: &str, weight: &str) -> String {
    square(&format!(
        "[density]\nkind = \"gaussian\"\n[[density.components]]\ncenter = [0.5, 0.5]\nsigma = {sigma}\nweight = {weight}\n{VEHICLES}"
    ))
}

#[test]
fn gaussian_sigma_zero() {
    let t = Case::new("sigma-zero");
    t.rejects_at(
        &gaussian("0.0", "1.0"),
        7,
        9,
        "density.components[0].sigma",
        "must be positive",
    );
}

#[test]
fn gaussian_sigma_negative() {
    let t = Case::new("sigma-negative");
    t.rejects_at(
        &gaussian("-0.2", "1.0"),
        7,
        9,
        "density.components[0].sigma",
        "must be positive",
    );
}

#[test]
fn gaussian_weight_negative() {
    let t = Case::new("weight-negative");
    t.rejects_at(
        &gaussian("0.2", "-1.0"),
        8,
        10,
        "density.components[0].weight",
        "must not be negative",
    );
}

#[test]
fn gaussian_sigma_nan() {
    let t = Case::new("sigma-nan");
    t.rejects_at(
        &gaussian("nan", "1.0"),
        7,
        9,
        "density.components[0].sigma",
        "not a finite number",
    );
}

#[test]
fn gaussian_weights_all_zero() {
    let t = Case::new("weights-zero");
    t.rejects_at(
        &gaussian("0.2", "0.0"),
        5,
        1,
        "density.components",
        "weights are zero",
    );
}

fn exponential(center: &str, rate: &str) -> String {
    square(&format!(
        "[density]\nkind = \"exponential\"\ncenter = {center}\nrate = {rate}\n{VEHICLES}"
    ))
}

#[test]
fn exponential_rate_negative() {
    let t = Case::new("rate-negative");
    t.rejects_at(
        &exponential("[0.5, 0.5]", "-1.0"),
        6,
        8,
        "density.rate",
        "must not be negative",
    );
}

#[test]
fn exponential_rate_nan() {
    let t = Case::new("rate-nan");
    t.rejects_at(
        &exponential("[0.5, 0.5]", "nan"),
        6,
        8,
        "density.rate",
        "'nan' is not a finite number",
    );
}

#[test]
fn exponential_center_inf() {
    let t = Case::new("center-inf");
    t.rejects_at(
        &exponential("[inf, 0.5]", "1.0"),
        5,
        11,
        "density.center[0]",
        "'inf' is not a finite number",
    );
}

#[test]
fn cost_scale_not_positive() {
    let t = Case::new("cost-scale");
    let text = square(&format!(
        "[cost]\nkind = \"exponential\"\nscale = 0.0\n{VEHICLES}"
    ));
    t.rejects_at(&text, 5, 9, "cost.scale", "must be positive");
}

// --- non-finite numbers anywhere ------------------------------------------------------

#[test]
fn control_gain_inf() {
    let t = Case::new("gain-inf");
    let text = square(&format!("{VEHICLES}[control]\ngain = inf\n"));
    t.rejects_at(&text, 6, 8, "control.gain", "'inf' is not a finite number");
}

#[test]
fn control_tolerance_minus_inf() {
    let t = Case::new("tolerance-inf");
    let text = square(&format!("{VEHICLES}[control]\ntolerance = -inf\n"));
    t.rejects_at(
        &text,
        6,
        13,
        "control.tolerance",
        "'-inf' is not a finite number",
    );
}

#[test]
fn control_gain_out_of_range() {
    let t = Case::new("gain-range");
    let text = square(&format!("{VEHICLES}[control]\ngain = 2.5\n"));
    t.rejects_at(&text, 6, 8, "control.gain", "must be in (0, 2)");
}

#[test]
fn boundary_point_inf() {
    let t = Case::new("boundary-inf");
    let text = format!(
        "[domain]\nboundary = [[0.0, 0.0], [1.0, inf], [1.0, 1.0], [0.0, 1.0]]\n{VEHICLES}"
    );
    t.rejects_at(
        &text,
        2,
        31,
        "domain.boundary[1][1]",
        "'inf' is not a finite number",
    );
}

#[test]
fn vehicle_position_nan() {
    let t = Case::new("position-nan");
    let text = square("[vehicles]\npositions = [[0.25, 0.25], [nan, 0.5]]\n");
    t.rejects_at(
        &text,
        4,
        29,
        "vehicles.positions[1][0]",
        "'nan' is not a finite number",
    );
}

#[test]
fn float_that_overflows_to_inf() {
    let t = Case::new("overflow");
    let text = square(&format!("{VEHICLES}[control]\ndt = 1e400\n"));
    t.rejects_at(&text, 6, 6, "control.dt", "not a finite number");
}

// --- wrong types ----------------------------------------------------------------------

#[test]
fn string_for_a_number() {
    let t = Case::new("string-resolution");
    let text = square(&format!("[grid]\nresolution = \"big\"\n{VEHICLES}"));
    t.rejects_at(&text, 4, 14, "grid.resolution", "invalid type");
}

#[test]
fn string_in_a_boundary_point() {
    let t = Case::new("string-point");
    let text = format!("[domain]\nboundary = [[0.0, 0.0], [1.0, \"a\"], [1.0, 1.0]]\n{VEHICLES}");
    t.rejects_at(&text, 2, 31, "domain.boundary[1][1]", "invalid type");
}

#[test]
fn string_in_an_inline_table() {
    let t = Case::new("string-inline");
    let text = format!("vehicles = {{ count = \"three\" }}\n{SQUARE}");
    t.rejects_at(&text, 1, 22, "vehicles.count", "invalid type");
}

#[test]
fn point_with_three_coordinates() {
    let t = Case::new("point-length");
    let text =
        format!("[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0, 2.0], [1.0, 1.0]]\n{VEHICLES}");
    t.rejects_at(
        &text,
        2,
        25,
        "domain.boundary[1]",
        "a point has 2 coordinates, got 3",
    );
}

#[test]
fn point_with_one_coordinate() {
    let t = Case::new("point-short");
    let text = square("[vehicles]\npositions = [[0.25, 0.25], [0.5]]\n");
    t.rejects_at(&text, 4, 28, "vehicles.positions[1]", "invalid length 1");
}

#[test]
fn cluster_center_with_three_coordinates() {
    let t = Case::new("center-length");
    let text = square(
        "[vehicles]\ncount = 4\ninit = \"cluster\"\ncenter = [0.5, 0.5, 0.5]\nradius = 0.1\n",
    );
    t.rejects_at(
        &text,
        6,
        10,
        "vehicles.center",
        "a point has 2 coordinates, got 3",
    );
}

// --- covgrid bench --------------------------------------------------------------------

/// `covgrid bench ARGS` rejects its numbers with exit code 2, a message naming `names`,
/// and nothing on stdout.
fn bench_rejects(args: &[&str], names: &str) {
    let output = Command::new(env!("CARGO_BIN_EXE_covgrid"))
        .arg("bench")
        .args(["--backend", "cpu"])
        .args(args)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{args:?}: {stderr}");
    assert!(stderr.contains(names), "{args:?}: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(output.stdout.is_empty(), "{args:?} printed a result");
}

#[test]
fn bench_rejects_bad_numbers() {
    bench_rejects(&["--iterations", "0"], "--iterations");
    bench_rejects(&["--iterations=-3"], "--iterations");
    bench_rejects(&["--resolution", "0"], "covgrid bench: --resolution: ");
    bench_rejects(&["--resolution", "100000"], "covgrid bench: --resolution: ");
    bench_rejects(&["--vehicles", "0"], "covgrid bench: --vehicles: ");
    let crowded = ["--resolution", "8", "--vehicles", "100"];
    bench_rejects(&crowded, "covgrid bench: --vehicles: ");
    bench_rejects(&crowded, "raise --resolution");
}

// --- covgrid check --------------------------------------------------------------------

#[test]
fn check_rejects_a_bad_file_with_the_same_message() {
    let t = Case::new("check-bad");
    let file = t.scenario(&square(
        "[vehicles]\npositions = [[0.25, 0.25], [0.75, 0.25], [1.5, 0.5]]\n",
    ));
    let run_stderr = t.rejects(&file);
    let output = Command::new(env!("CARGO_BIN_EXE_covgrid"))
        .arg("check")
        .arg(&file)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert!(output.stdout.is_empty());
    assert_eq!(stderr, run_stderr);
    assert!(
        stderr.contains(&format!("{}:4:42: vehicles.positions[2]: ", file.display())),
        "{stderr}"
    );
}

#[test]
fn check_prints_the_scenario_with_defaults_that_parses_back() {
    let t = Case::new("check-good");
    // No [grid], [control], [density], [cost] or [output]: all defaults.
    let file = t.scenario(&square(
        "obstacles = [[[0.4, 0.4], [0.6, 0.4], [0.6, 0.6], [0.4, 0.6]]]\n[vehicles]\ncount = 5\nseed = 7\n",
    ));
    let output = Command::new(env!("CARGO_BIN_EXE_covgrid"))
        .arg("check")
        .arg(&file)
        .output()
        .unwrap();
    let stdout = String::from_utf8(output.stdout).unwrap();
    assert_eq!(
        output.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(
        stdout.lines().any(|l| l.trim() == "resolution = 512"),
        "{stdout}"
    );
    assert!(
        stdout.lines().any(|l| l.trim() == "name = \"scenario\""),
        "{stdout}"
    );
    assert!(stdout.contains("# resolved: grid 512x512"), "{stdout}");

    let original = scenario::load(&file).expect("the file is valid");
    let printed: ScenarioFile = toml::from_str(&stdout).expect("check prints valid TOML");
    assert_eq!(printed, original.file);
    assert_eq!(printed.grid.resolution, 512);
    // And it validates to the same scenario.
    let again =
        scenario::parse(&stdout, Path::new("printed.toml")).expect("printed scenario validates");
    assert_eq!(again.file, original.file);
    assert_eq!(again.positions, original.positions);
    assert_eq!(
        again.problem.cells_inside(),
        original.problem.cells_inside()
    );
    assert!(!t.out().exists());
}
