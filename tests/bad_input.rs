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
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
            .join(format!("bad_input-{name}-{}", std::process::id()));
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
        let limit = 400 + file.display().to_string().len();
        assert!(
            stderr.chars().count() <= limit,
            "error is over {limit} characters:\n{}",
            stderr.chars().take(limit * 2).collect::<String>()
        );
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

// --- the table of bad files -----------------------------------------------------------

/// One bad file: its text, where the error points (`None`: no line and column), the field
/// path (empty: none), fragments the message contains, and fragments it must not.
struct Bad {
    name: &'static str,
    text: String,
    at: Option<(usize, usize)>,
    field: &'static str,
    words: &'static [&'static str],
    absent: &'static [&'static str],
}

fn bad(
    name: &'static str,
    text: impl Into<String>,
    at: Option<(usize, usize)>,
    field: &'static str,
    words: &'static [&'static str],
) -> Bad {
    Bad {
        name,
        text: text.into(),
        at,
        field,
        words,
        absent: &[],
    }
}

impl Bad {
    fn without(mut self, absent: &'static [&'static str]) -> Bad {
        self.absent = absent;
        self
    }
}

fn gaussian(sigma: &str, weight: &str) -> String {
    square(&format!(
        "[density]\nkind = \"gaussian\"\n[[density.components]]\ncenter = [0.5, 0.5]\nsigma = {sigma}\nweight = {weight}\n{VEHICLES}"
    ))
}

fn exponential(center: &str, rate: &str) -> String {
    square(&format!(
        "[density]\nkind = \"exponential\"\ncenter = {center}\nrate = {rate}\n{VEHICLES}"
    ))
}

fn control(lines: &str) -> String {
    square(&format!("{VEHICLES}[control]\n{lines}\n"))
}

fn pair(lambda: &str, distance: &str, weight: &str) -> String {
    square(&format!(
        "{VEHICLES}[formation]\nlambda = {lambda}\npairs = [{{ i = 0, j = 1, distance = {distance}, weight = {weight} }}]\n"
    ))
}

/// toml's own wording for a value of the wrong type at an enum field.
const TOML_ENUM_WORDS: &[&str] = &[
    "wanted string or table",
    "wanted exactly 1 element",
    "variant identifier",
    "expected table, found",
];

fn cases() -> Vec<Bad> {
    let long_digits = format!("-1{}.0", "0".repeat(308));
    let long_string = format!("\"{}\"", "a".repeat(1 << 20));
    vec![
        // TOML syntax.
        bad(
            "malformed",
            "[domain]\nboundary [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]\n",
            Some((2, 10)),
            "",
            &["expected `=`"],
        ),
        // Unknown and missing keys.
        bad(
            "unknown-top",
            format!("colour = \"red\"\n{SQUARE}{VEHICLES}"),
            Some((1, 1)),
            "colour",
            &["unknown field"],
        ),
        bad(
            "unknown-grid",
            square(&format!("[grid]\nresolutoin = 5\n{VEHICLES}")),
            Some((4, 1)),
            "grid.resolutoin",
            // The message lists the known keys.
            &["unknown field", "resolution"],
        ),
        // `[density]` is an internally tagged enum: serde loses the key's span, so the error
        // is pointed at the key by looking it up in the table.
        bad(
            "unknown-density",
            square(&format!("[density]\nkind = \"exponential\"\ncenter = [0.5, 0.5]\nrate = 1.0\ncentre = 2\n{VEHICLES}")),
            Some((7, 1)),
            "density.centre",
            &["unknown field"],
        ),
        bad(
            "unknown-kind",
            square(&format!("[density]\nkind = \"gaussan\"\n{VEHICLES}")),
            Some((4, 8)),
            "density.kind",
            &["unknown variant"],
        ),
        // An enum field given a value that is not a string: the field and its accepted
        // values, not toml's "wanted string or table".
        bad(
            "law-number",
            control("law = 3"),
            Some((6, 7)),
            "control.law",
            &["invalid type: integer `3`, expected one of `lloyd`, `gradient`, `relaxed-lloyd`"],
        )
        .without(TOML_ENUM_WORDS),
        bad(
            "norm-number",
            square(&format!("[metric]\nnorm = 3\n{VEHICLES}")),
            Some((4, 8)),
            "metric.norm",
            &["invalid type: integer `3`, expected one of `l2`, `l1`, `linf`"],
        )
        .without(TOML_ENUM_WORDS),
        bad(
            "density-kind-number",
            square(&format!("[density]\nkind = 3\n{VEHICLES}")),
            Some((4, 8)),
            "density.kind",
            &["invalid type: integer `3`, expected one of `uniform`, `gaussian`, `exponential`, `expression`, `image`"],
        )
        .without(TOML_ENUM_WORDS),
        bad(
            "cost-kind-boolean",
            square(&format!("[cost]\nkind = true\n{VEHICLES}")),
            Some((4, 8)),
            "cost.kind",
            &["invalid type: boolean `true`, expected one of `squared`, `distance`, `exponential`, `power`, `expression`"],
        )
        .without(TOML_ENUM_WORDS),
        bad(
            "init-float",
            square("[vehicles]\ncount = 3\ninit = 1.5\n"),
            Some((5, 8)),
            "vehicles.init",
            &["invalid type: float `1.5`, expected `random` or `cluster`"],
        )
        .without(TOML_ENUM_WORDS),
        bad(
            "quadrature-datetime",
            square(&format!("[grid]\nquadrature = 1979-05-27\n{VEHICLES}")),
            Some((4, 14)),
            "grid.quadrature",
            &["invalid type: datetime `1979-05-27`, expected `centre` or `exact`"],
        )
        .without(TOML_ENUM_WORDS),
        bad(
            "figure-number",
            square(&format!("{VEHICLES}[output]\nfigures = [\"png\", 1]\n")),
            Some((6, 19)),
            "output.figures[1]",
            &["invalid type: integer `1`, expected one of `png`, `svg`, `pdf`"],
        )
        .without(TOML_ENUM_WORDS),
        bad(
            "animation-array",
            square(&format!("{VEHICLES}[output]\nanimation = [1]\n")),
            Some((6, 13)),
            "output.animation",
            &["invalid type: array, expected one of `none`, `gif`, `apng`"],
        )
        .without(TOML_ENUM_WORDS),
        bad(
            "law-empty-table",
            control("law = {}"),
            Some((6, 7)),
            "control.law",
            &["invalid type: table, expected one of `lloyd`, `gradient`, `relaxed-lloyd`"],
        )
        .without(TOML_ENUM_WORDS),
        // toml reads `{ lloyd = {} }` as the variant `lloyd`; refused all the same.
        bad(
            "law-variant-table",
            control("law = { lloyd = {} }"),
            Some((6, 7)),
            "control.law",
            &["invalid type: table, expected one of `lloyd`, `gradient`, `relaxed-lloyd`"],
        ),
        bad(
            "figure-variant-table",
            square(&format!("{VEHICLES}[output]\nfigures = [\"png\", {{ svg = {{}} }}]\n")),
            Some((6, 19)),
            "output.figures[1]",
            &["invalid type: table, expected one of `png`, `svg`, `pdf`"],
        ),
        bad(
            "law-table",
            control("law = { lloyd = 1 }"),
            Some((6, 7)),
            "control.law",
            &["invalid type: table, expected one of `lloyd`, `gradient`, `relaxed-lloyd`"],
        )
        .without(TOML_ENUM_WORDS),
        bad(
            "missing-boundary",
            format!("[domain]\nobstacles = []\n{VEHICLES}"),
            Some((1, 1)),
            "domain.boundary",
            &["missing"],
        ),
        // A key missing from the document itself has no line to point at.
        bad("missing-vehicles", SQUARE, None, "vehicles", &["missing"]),
        bad(
            "no-positions-no-count",
            square("[vehicles]\nseed = 3\n"),
            Some((3, 1)),
            "vehicles",
            &["missing", "positions", "count"],
        ),
        bad(
            "positions-and-count",
            square("[vehicles]\npositions = [[0.5, 0.5]]\ncount = 3\n"),
            Some((5, 9)),
            "vehicles.count",
            &["not both"],
        ),
        // Finding 9: a missing λ belongs to [formation], not to the pair.
        bad(
            "missing-lambda",
            square(&format!(
                "{VEHICLES}[[formation.pairs]]\ni = 0\nj = 1\ndistance = 0.1\n"
            )),
            Some((5, 3)),
            "formation.lambda",
            &["missing key"],
        ),
        // Keys beside a kind that takes none are unknown keys too (serde ignores them).
        bad(
            "uniform-with-a-key",
            square(&format!("{VEHICLES}[density]\nkind = \"uniform\"\nsigma = 0.1\n")),
            Some((7, 1)),
            "density.sigma",
            &["unknown key", "takes no other keys"],
        ),
        bad(
            "squared-with-an-exponent",
            square(&format!("{VEHICLES}[cost]\nkind = \"squared\"\nexponent = 3.0\n")),
            Some((7, 1)),
            "cost.exponent",
            &["unknown key", "kind = \"squared\""],
        ),
        // A key missing inside an array element of an internally tagged table.
        bad(
            "missing-component-weight",
            square(&format!(
                "{VEHICLES}[density]\nkind = \"gaussian\"\n[[density.components]]\ncenter = [0.5, 0.5]\nsigma = 0.1\n"
            )),
            Some((7, 1)),
            "density.components[0].weight",
            &["missing key"],
        ),
        bad(
            "missing-pair-key",
            square(&format!(
                "{VEHICLES}[formation]\nlambda = 1.0\n[[formation.pairs]]\ni = 0\n"
            )),
            Some((7, 1)),
            "formation.pairs[0].j",
            &["missing key"],
        ),
        // Polygons.
        bad(
            "boundary-two-points",
            format!("[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0]]\n{VEHICLES}"),
            Some((2, 12)),
            "domain.boundary",
            &["at least 3 points"],
        ),
        bad(
            "obstacle-two-points",
            square(&format!("obstacles = [[[0.2, 0.2], [0.4, 0.4]]]\n{VEHICLES}")),
            Some((3, 14)),
            "domain.obstacles[0]",
            &["at least 3 points"],
        ),
        // Symmetric, so its signed area is zero too: the message must still say why.
        bad(
            "bow-tie-boundary",
            format!("[domain]\nboundary = [[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]]\n{VEHICLES}"),
            Some((2, 12)),
            "domain.boundary",
            &["intersects itself"],
        ),
        bad(
            "bow-tie-obstacle",
            square(&format!("obstacles = [[[0.1, 0.1], [0.2, 0.1], [0.2, 0.2], [0.1, 0.2]], [[0.4, 0.4], [0.6, 0.6], [0.6, 0.4], [0.4, 0.6]]]\n{VEHICLES}")),
            Some((3, 64)),
            "domain.obstacles[1]",
            &["intersects itself"],
        ),
        bad(
            "repeated-point",
            format!("[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n{VEHICLES}"),
            Some((2, 12)),
            "domain.boundary",
            &["repeats"],
        ),
        bad(
            "closed-ring",
            format!("[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 0.0]]\n{VEHICLES}"),
            Some((2, 12)),
            "domain.boundary",
            &["the last point repeats the first"],
        ),
        bad(
            "obstacle-outside",
            square(&format!("obstacles = [[[2.0, 2.0], [3.0, 2.0], [3.0, 3.0]]]\n{VEHICLES}")),
            Some((3, 14)),
            "domain.obstacles[0]",
            &["not inside the boundary"],
        ),
        bad(
            "obstacle-straddling",
            square(&format!("obstacles = [[[0.8, 0.4], [1.2, 0.4], [1.2, 0.6], [0.8, 0.6]]]\n{VEHICLES}")),
            Some((3, 14)),
            "domain.obstacles[0]",
            &["not inside the boundary"],
        ),
        // Every vertex of the triangle is inside the notched square, but its top edge
        // crosses the notch: only the edge test catches it.
        bad(
            "obstacle-crossing",
            "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.5, 0.5], [0.0, 1.0]]\nobstacles = [[[0.2, 0.7], [0.8, 0.7], [0.5, 0.3]]]\n[vehicles]\npositions = [[0.5, 0.1]]\n",
            Some((3, 14)),
            "domain.obstacles[0]",
            &["not inside the boundary"],
        ),
        bad(
            "collinear",
            format!("[domain]\nboundary = [[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]\n{VEHICLES}"),
            Some((2, 12)),
            "domain.boundary",
            &["zero area"],
        ),
        // Points on y = 0.3: the shoelace sum is not exactly zero in floating point.
        bad(
            "collinear-horizontal",
            format!("[domain]\nboundary = [[0.1, 0.3], [0.7, 0.3], [2.3, 0.3], [1.1, 0.3]]\n{VEHICLES}"),
            Some((2, 12)),
            "domain.boundary",
            &["zero area"],
        ),
        bad(
            "huge-coordinates",
            format!("[domain]\nboundary = [[-1e308, -1e308], [1e308, -1e308], [1e308, 1e308], [-1e308, 1e308]]\n{VEHICLES}"),
            Some((2, 12)),
            "domain.boundary",
            &["too large"],
        ),
        // Finding 9: a unit square far from the origin is limited by f64 precision of the
        // lattice, not by its area.
        bad(
            "far-from-origin",
            "[domain]\nboundary = [[1e8, 1e8], [100000001.0, 1e8], [100000001.0, 100000001.0], [1e8, 100000001.0]]\n[grid]\nresolution = 16384\n[vehicles]\ncount = 1\n",
            Some((2, 12)),
            "domain.boundary",
            &["f64 precision", "nearer the origin"],
        )
        .without(&["zero area"]),
        bad(
            "far-expression",
            "[domain]\nboundary = [[1e8, 1e8], [100000001.0, 1e8], [100000001.0, 100000001.0], [1e8, 100000001.0]]\n[density]\nkind = \"expression\"\nexpr = \"x\"\n[vehicles]\ncount = 1\n",
            Some((2, 12)),
            "domain.boundary",
            &["in f32", "nearer the origin"],
        ),
        // Grid.
        bad(
            "resolution-zero",
            square(&format!("[grid]\nresolution = 0\n{VEHICLES}")),
            Some((4, 14)),
            "grid.resolution",
            &["between 1 and 16384"],
        ),
        bad(
            "resolution-memory",
            square(&format!("[grid]\nresolution = 16384\nmax_memory_mb = 1\n{VEHICLES}")),
            Some((4, 14)),
            "grid.resolution",
            // 16384² cells × 10 bytes = 2560 MiB.
            &["grid.max_memory_mb", "16384×16384", "2560 MiB"],
        ),
        // Finding 9: 8×8 cells × 10 bytes is 640 bytes, not "1 MiB".
        bad(
            "memory-zero",
            square(&format!("[grid]\nresolution = 8\nmax_memory_mb = 0\n{VEHICLES}")),
            Some((4, 14)),
            "grid.resolution",
            &["needs 640 bytes"],
        )
        .without(&["1 MiB"]),
        bad(
            "resolution-max",
            square(&format!("[grid]\nresolution = 16385\n{VEHICLES}")),
            Some((4, 14)),
            "grid.resolution",
            &["between 1 and 16384"],
        ),
        bad(
            "resolution-u32",
            square(&format!("[grid]\nresolution = 5000000000\n{VEHICLES}")),
            Some((4, 14)),
            "grid.resolution",
            &["invalid value"],
        ),
        bad(
            "resolution-negative",
            square(&format!("[grid]\nresolution = -4\n{VEHICLES}")),
            Some((4, 14)),
            "grid.resolution",
            &["invalid value"],
        ),
        // Finding 9: no resolution helps a 1e6 × 1 strip; the message says what does.
        bad(
            "thin-strip",
            "[domain]\nboundary = [[0.0, 0.0], [1e6, 0.0], [1e6, 1.0], [0.0, 1.0]]\n[vehicles]\ncount = 1\n",
            None,
            "grid.resolution",
            &["aspect ratio 1000000:1", "less elongated"],
        )
        .without(&["raise"]),
        // Vehicles.
        bad(
            "count-zero",
            square("[vehicles]\ncount = 0\n"),
            Some((4, 9)),
            "vehicles.count",
            &["at least 1"],
        ),
        // Would try to allocate 64 GB for the positions.
        bad(
            "count-huge",
            square("[grid]\nresolution = 32\n[vehicles]\ncount = 4000000000\n"),
            Some((6, 9)),
            "vehicles.count",
            &["cells inside the domain"],
        ),
        // Finding 9: one cell is "1 cell".
        bad(
            "count-one-cell",
            square("[grid]\nresolution = 1\n[vehicles]\ncount = 2\n"),
            Some((6, 9)),
            "vehicles.count",
            &["only 1 cell inside"],
        ),
        bad(
            "vehicle-outside",
            square("[vehicles]\npositions = [[0.25, 0.25], [0.75, 0.25], [1.5, 0.5]]\n"),
            Some((4, 42)),
            "vehicles.positions[2]",
            &["vehicle 2 at (1.5, 0.5) is outside the domain"],
        ),
        // Finding 9: just beyond the closed domain's top-right corner.
        bad(
            "vehicle-past-the-corner",
            square("[vehicles]\npositions = [[1.0, 1.0], [1.01, 1.0]]\n"),
            Some((4, 26)),
            "vehicles.positions[1]",
            &["vehicle 1 at (1.01, 1) is outside the domain"],
        ),
        bad(
            "vehicle-in-obstacle",
            square("obstacles = [[[0.4, 0.4], [0.6, 0.4], [0.6, 0.6], [0.4, 0.6]]]\n[vehicles]\npositions = [[0.25, 0.25], [0.5, 0.5]]\n"),
            Some((5, 28)),
            "vehicles.positions[1]",
            &["vehicle 1 at (0.5, 0.5) is inside obstacle 0"],
        ),
        bad(
            "cluster-outside",
            square("[vehicles]\ncount = 4\ninit = \"cluster\"\ncenter = [2.0, 2.0]\nradius = 0.1\n"),
            Some((6, 10)),
            "vehicles.center",
            &["not in the domain"],
        ),
        // Density and cost parameters.
        bad(
            "sigma-zero",
            gaussian("0.0", "1.0"),
            Some((7, 9)),
            "density.components[0].sigma",
            &["must be positive"],
        ),
        bad(
            "sigma-negative",
            gaussian("-0.2", "1.0"),
            Some((7, 9)),
            "density.components[0].sigma",
            &["must be positive"],
        ),
        bad(
            "weight-negative",
            gaussian("0.2", "-1.0"),
            Some((8, 10)),
            "density.components[0].weight",
            &["must not be negative"],
        ),
        bad(
            "sigma-nan",
            gaussian("nan", "1.0"),
            Some((7, 9)),
            "density.components[0].sigma",
            &["not a finite number"],
        ),
        bad(
            "weights-zero",
            gaussian("0.2", "0.0"),
            Some((5, 1)),
            "density.components",
            &["weights are zero"],
        ),
        bad(
            "sigma-tiny",
            gaussian("1e-25", "1.0"),
            Some((7, 9)),
            "density.components[0].sigma",
            &["at least 1e-19", "f32"],
        ),
        bad(
            "weights-overflow",
            square(&format!("[density]\nkind = \"gaussian\"\ncomponents = [{{ center = [0.5, 0.5], sigma = 0.1, weight = 1e308 }}, {{ center = [0.2, 0.5], sigma = 0.1, weight = 1e308 }}]\n{VEHICLES}")),
            Some((5, 114)),
            "density.components[1].weight",
            &["add up", "scale them down"],
        ),
        bad(
            "velocity-huge",
            square(&format!("[density]\nkind = \"gaussian\"\ncomponents = [{{ center = [0.5, 0.5], sigma = 0.1, weight = 1.0, velocity = [1e20, 0.0] }}]\n{VEHICLES}")),
            Some((5, 76)),
            "density.components[0].velocity",
            &["farther than 1e18"],
        ),
        bad(
            "rate-negative",
            exponential("[0.5, 0.5]", "-1.0"),
            Some((6, 8)),
            "density.rate",
            &["must not be negative"],
        ),
        bad(
            "rate-nan",
            exponential("[0.5, 0.5]", "nan"),
            Some((6, 8)),
            "density.rate",
            &["'nan' is not a finite number"],
        ),
        bad(
            "rate-huge",
            exponential("[0.5, 0.5]", "1e39"),
            Some((6, 8)),
            "density.rate",
            &["at most 1e38", "f32"],
        ),
        bad(
            "center-inf",
            exponential("[inf, 0.5]", "1.0"),
            Some((5, 11)),
            "density.center[0]",
            &["'inf' is not a finite number"],
        ),
        // Finding 9: the field inside a tagged table, not the table.
        bad(
            "center-short",
            exponential("[0.5]", "1.0"),
            Some((5, 10)),
            "density.center",
            &["invalid length 1"],
        ),
        bad(
            "center-far",
            exponential("[1e20, 0.5]", "1.0"),
            Some((5, 10)),
            "density.center",
            &["within 1e18"],
        ),
        bad(
            "component-sigma-string",
            square(&format!("[density]\nkind = \"gaussian\"\ncomponents = [{{ center = [0.5, 0.5], sigma = \"wide\", weight = 1.0 }}]\n{VEHICLES}")),
            Some((5, 46)),
            "density.components[0].sigma",
            &["invalid type: string \"wide\", expected f64"],
        ),
        bad(
            "cost-scale",
            square(&format!("[cost]\nkind = \"exponential\"\nscale = 0.0\n{VEHICLES}")),
            Some((5, 9)),
            "cost.scale",
            &["must be positive"],
        ),
        bad(
            "cost-scale-tiny",
            square(&format!("[cost]\nkind = \"exponential\"\nscale = 1e-40\n{VEHICLES}")),
            Some((5, 9)),
            "cost.scale",
            &["must be between", "f32"],
        ),
        bad(
            "cost-exponent-string",
            square(&format!("[cost]\nkind = \"power\"\nexponent = \"2\"\n{VEHICLES}")),
            Some((5, 12)),
            "cost.exponent",
            &["invalid type"],
        ),
        // Finding 9: serde's Rust type names do not leak.
        bad(
            "domain-not-a-table",
            format!("domain = 3\n{VEHICLES}"),
            Some((1, 10)),
            "domain",
            &["expected a table"],
        )
        .without(&["struct", "DomainSpec"]),
        bad(
            "density-not-a-table",
            format!("density = 3\n{SQUARE}{VEHICLES}"),
            Some((1, 11)),
            "density",
            &["expected a table"],
        )
        .without(&["enum", "Density"]),
        bad(
            "pair-not-a-table",
            square(&format!("{VEHICLES}[formation]\nlambda = 1.0\npairs = [3]\n")),
            Some((7, 10)),
            "formation.pairs[0]",
            &["expected a table"],
        )
        .without(&["FormationPair"]),
        // Non-finite numbers anywhere.
        bad(
            "gain-inf",
            control("gain = inf"),
            Some((6, 8)),
            "control.gain",
            &["'inf' is not a finite number"],
        ),
        bad(
            "tolerance-inf",
            control("tolerance = -inf"),
            Some((6, 13)),
            "control.tolerance",
            &["'-inf' is not a finite number"],
        ),
        bad(
            "gain-range",
            control("gain = 2.5"),
            Some((6, 8)),
            "control.gain",
            &["must be in (0, 2)"],
        ),
        bad(
            "boundary-inf",
            format!("[domain]\nboundary = [[0.0, 0.0], [1.0, inf], [1.0, 1.0], [0.0, 1.0]]\n{VEHICLES}"),
            Some((2, 31)),
            "domain.boundary[1][1]",
            &["'inf' is not a finite number"],
        ),
        bad(
            "position-nan",
            square("[vehicles]\npositions = [[0.25, 0.25], [nan, 0.5]]\n"),
            Some((4, 29)),
            "vehicles.positions[1][0]",
            &["'nan' is not a finite number"],
        ),
        bad(
            "overflow",
            control("dt = 1e400"),
            Some((6, 6)),
            "control.dt",
            &["not a finite number"],
        ),
        // Range checks: t = iteration × dt is an f32.
        bad(
            "dt-huge",
            control("dt = 1e38"),
            Some((6, 6)),
            "control.dt",
            &["must be between", "f32"],
        ),
        bad(
            "dt-times-iterations",
            control("dt = 1e29\niterations = 200"),
            Some((6, 6)),
            "control.dt",
            &["dt × iterations = 2e31", "lower dt or iterations"],
        ),
        // Finding 6: λ and τ of any size are enforced (the proximal step is robust), but a
        // distance beyond what f32 squares is not representable.
        bad(
            "pair-distance-huge",
            pair("1.0", "1e19", "1.0"),
            Some((7, 37)),
            "formation.pairs[0].distance",
            &["at most 1e18"],
        ),
        bad(
            "lambda-negative",
            pair("-1.0", "0.1", "1.0"),
            Some((6, 10)),
            "formation.lambda",
            &["must not be negative"],
        ),
        // Finding 9: echoed values are cut to 60 characters.
        bad(
            "sigma-308-digits",
            gaussian(&long_digits, "1.0"),
            Some((7, 9)),
            "density.components[0].sigma",
            &["must be positive, got -1e308"],
        ),
        bad(
            "string-megabyte",
            square(&format!("[grid]\nresolution = {long_string}\n{VEHICLES}")),
            Some((4, 14)),
            "grid.resolution",
            &["invalid type", "aaaaaaaaaa…\""],
        ),
        bad(
            "key-megabyte",
            format!("{} = 1\n{SQUARE}{VEHICLES}", "k".repeat(1 << 20)),
            Some((1, 1)),
            "",
            &["kkkkkkkkkk…: unknown field `k", "kkkkkkkkkk…`, expected one of"],
        ),
        // Wrong types.
        bad(
            "string-resolution",
            square(&format!("[grid]\nresolution = \"big\"\n{VEHICLES}")),
            Some((4, 14)),
            "grid.resolution",
            &["invalid type"],
        ),
        bad(
            "string-point",
            format!("[domain]\nboundary = [[0.0, 0.0], [1.0, \"a\"], [1.0, 1.0]]\n{VEHICLES}"),
            Some((2, 31)),
            "domain.boundary[1][1]",
            &["invalid type"],
        ),
        bad(
            "string-inline",
            format!("vehicles = {{ count = \"three\" }}\n{SQUARE}"),
            Some((1, 22)),
            "vehicles.count",
            &["invalid type"],
        ),
        bad(
            "point-length",
            format!("[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0, 2.0], [1.0, 1.0]]\n{VEHICLES}"),
            Some((2, 25)),
            "domain.boundary[1]",
            &["a point has 2 coordinates, got 3"],
        ),
        bad(
            "point-short",
            square("[vehicles]\npositions = [[0.25, 0.25], [0.5]]\n"),
            Some((4, 28)),
            "vehicles.positions[1]",
            &["invalid length 1"],
        ),
        bad(
            "center-length",
            square("[vehicles]\ncount = 4\ninit = \"cluster\"\ncenter = [0.5, 0.5, 0.5]\nradius = 0.1\n"),
            Some((6, 10)),
            "vehicles.center",
            &["a point has 2 coordinates, got 3"],
        ),
    ]
}

#[test]
fn bad_files_are_rejected_with_their_line_column_field_and_message() {
    let mut failures = Vec::new();
    for case in cases() {
        let t = Case::new(case.name);
        let file = t.scenario(&case.text);
        let stderr = t.rejects(&file);
        let mut head = file.display().to_string();
        if let Some((line, column)) = case.at {
            head.push_str(&format!(":{line}:{column}"));
        }
        head.push_str(": ");
        if !case.field.is_empty() {
            head.push_str(&format!("{}: ", case.field));
        }
        let mut problems = Vec::new();
        if !stderr.contains(&head) {
            problems.push(format!("expected `{head}`"));
        }
        problems.extend(
            case.words
                .iter()
                .filter(|w| !stderr.contains(**w))
                .map(|w| format!("expected `{w}`")),
        );
        problems.extend(
            case.absent
                .iter()
                .filter(|w| stderr.contains(**w))
                .map(|w| format!("unexpected `{w}`")),
        );
        if !problems.is_empty() {
            failures.push(format!(
                "{}: {}\n  {stderr}",
                case.name,
                problems.join(", ")
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The table's comparison fails on a wrong expectation (a negative test of the loop's
/// checks): the same file against a wrong line, field or fragment.
#[test]
fn the_table_check_fails_on_a_wrong_expectation() {
    let t = Case::new("negative");
    let file = t.scenario(&control("gain = 2.5"));
    let stderr = t.rejects(&file);
    let right = format!("{}:6:8: control.gain: ", file.display());
    assert!(stderr.contains(&right), "{stderr}");
    for wrong in [
        format!("{}:5:8: control.gain: ", file.display()),
        format!("{}:6:8: control.dt: ", file.display()),
    ] {
        assert!(!stderr.contains(&wrong), "{wrong} matched:\n{stderr}");
    }
    assert!(!stderr.contains("must be positive"), "{stderr}");
}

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

/// Finding 9: the first byte that is not UTF-8 is located (line, column, byte offset).
#[test]
fn invalid_utf8_names_its_position() {
    let t = Case::new("utf8");
    let file = t.dir.join("scenario.toml");
    let mut bytes = SQUARE.as_bytes().to_vec();
    bytes.extend_from_slice(b"name = \"caf\xc3\xa9 \xff\"\n");
    std::fs::write(&file, &bytes).unwrap();
    let stderr = t.rejects(&file);
    let offset = SQUARE.len() + "name = \"café ".len();
    let head = format!(
        "{}:3:14: invalid UTF-8 (byte 0xff at byte offset {offset})",
        file.display()
    );
    assert!(stderr.contains(&head), "expected `{head}` in:\n{stderr}");
}

// --- TOML syntax ----------------------------------------------------------------------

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

// --- files that are valid -------------------------------------------------------------

/// `covgrid check FILE` succeeds.
fn accepts(name: &str, text: &str) {
    let t = Case::new(name);
    let file = t.scenario(text);
    let output = Command::new(env!("CARGO_BIN_EXE_covgrid"))
        .arg("check")
        .arg(&file)
        .output()
        .unwrap();
    assert_eq!(
        output.status.code(),
        Some(0),
        "{name}: {}",
        String::from_utf8_lossy(&output.stderr)
    );
}

#[test]
fn huge_memory_limit_does_not_overflow() {
    // `max_memory_mb` in bytes exceeds u64: it must not wrap to 0 and reject every grid.
    accepts(
        "memory-overflow",
        &square(&format!(
            "[grid]\nresolution = 32\nmax_memory_mb = 17592186044416\n{VEHICLES}"
        )),
    );
}

/// Finding 9: the domain is closed: vehicles on every edge and corner are inside it,
/// obstacle edges included.
#[test]
fn vehicles_on_the_boundary_are_inside() {
    accepts(
        "on-the-boundary",
        &square("obstacles = [[[0.4, 0.4], [0.6, 0.4], [0.6, 0.6], [0.4, 0.6]]]\n[vehicles]\npositions = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [1.0, 0.5], [0.5, 1.0], [0.5, 0.0], [0.0, 0.5], [0.4, 0.5], [0.6, 0.6]]\n"),
    );
}

/// Finding 9: a unit square far from the origin has its area; finding 6: a huge λ or pair
/// weight is accepted (and enforced: `formation::tests`).
#[test]
fn far_domains_and_huge_formation_weights_are_accepted() {
    accepts(
        "far-square",
        "[domain]\nboundary = [[1e8, 1e8], [100000001.0, 1e8], [100000001.0, 100000001.0], [1e8, 100000001.0]]\n[vehicles]\ncount = 3\n",
    );
    accepts("huge-lambda", &pair("1e154", "0.2", "1.0"));
    accepts("huge-pair-weight", &pair("1.0", "0.2", "1e300"));
}

/// Finding 6: a huge λ holds the formation (here at distance 0.2) in a real run, as hard
/// as a large finite λ does, instead of being dropped like λ = 0.
#[test]
fn huge_lambda_holds_the_formation_in_a_run() {
    let gap = |lambda: &str| {
        let text = pair(lambda, "0.2", "1.0") + "[grid]\nresolution = 64\n";
        let s = scenario::parse(&text, Path::new("formation.toml")).expect("valid");
        let mut backend = covgrid::cpu::CpuBackend::new(&s.problem, s.positions.len());
        let result = covgrid::simulation::simulate(&s, &mut backend, &mut ()).expect("runs");
        let p = result.positions;
        (p[0].distance(p[1]) - 0.2).abs()
    };
    let (none, stiff, huge) = (gap("0.0"), gap("1e6"), gap("1e154"));
    assert!(huge < 1e-4, "λ = 1e154: |r − d| = {huge}");
    assert!(stiff < 1e-4, "λ = 1e6: |r − d| = {stiff}");
    assert!(none > 1e-2, "λ = 0 should not hold the formation: {none}");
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
    // Finding 9: beyond u32, the option is named, not the generated scenario's field.
    bench_rejects(&["--vehicles", "4294967296"], "covgrid bench: --vehicles: ");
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
