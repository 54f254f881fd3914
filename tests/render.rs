//! Frames, figures, animations and `covgrid render`, checked through the library and the
//! binary.
//!
//! The golden tests compare one small frame with `tests/golden/small_frame.png` and the
//! same run's `final.png` (drawn from its scene) with `tests/golden/small_final.png`.
//! After an intended change to the drawing, rewrite them with
//! `COVGRID_UPDATE_GOLDEN=1 cargo test --test render golden`, look at the new file, and
//! commit it. When the comparison fails, the test writes the frame it drew and a diff image
//! (differing pixels red over a faded copy of the golden one) under `target/tmp/` and names
//! them in its message.

use std::path::{Path, PathBuf};

use glam::DVec2;

use covgrid::backend::Backend;
use covgrid::cpu::CpuBackend;
use covgrid::grid::LatticePoint;
use covgrid::output::RunWriter;
use covgrid::render::{
    self, colormap, palette, Backdrop, FrameRenderer, RenderObserver, Snapshot, View,
};
use covgrid::scenario::{self, Scenario};
use covgrid::simulation::{simulate, IterationState, Observer};
use covgrid::Error;

/// A unit square with one square obstacle in the middle and four vehicles, one per
/// quadrant; `output` is the `[output]` table's body.
fn scenario_text(density: &str, iterations: u32, output: &str) -> String {
    format!(
        r#"
name = "small"
[domain]
boundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
obstacles = [[[0.42, 0.42], [0.58, 0.42], [0.58, 0.58], [0.42, 0.58]]]
[grid]
resolution = 64
[density]
{density}
[vehicles]
positions = [[0.25, 0.75], [0.75, 0.75], [0.25, 0.25], [0.75, 0.25]]
[control]
iterations = {iterations}
tolerance = 0.0
[output]
{output}
"#
    )
}

const UNIFORM: &str = r#"kind = "uniform""#;
const GAUSSIAN: &str = r#"kind = "gaussian"
components = [{ center = [0.2, 0.3], sigma = 0.25, weight = 1.0 }]"#;

fn parse(text: &str) -> Scenario {
    scenario::parse(text, Path::new("small.toml")).expect("the test scenario is valid")
}

/// A fresh folder under the target's temporary directory.
fn out_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("render-tests")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Two observers in turn.
struct Both<'a>(&'a mut dyn Observer, &'a mut dyn Observer);

impl Observer for Both<'_> {
    fn iteration(&mut self, s: &IterationState, b: &mut dyn Backend) -> covgrid::Result<()> {
        self.0.iteration(s, b)?;
        self.1.iteration(s, b)
    }
}

/// Runs `s` on the CPU into `dir` as `covgrid run` does.
fn run(s: &Scenario, dir: &Path) -> render::observer::RenderReport {
    let mut backend = CpuBackend::new(&s.problem, s.positions.len());
    let mut writer = RunWriter::create(dir).unwrap();
    writer.write_scenario(s).unwrap();
    let mut pictures = RenderObserver::start(s, dir).unwrap();
    let result = simulate(s, &mut backend, &mut Both(&mut writer, &mut pictures)).unwrap();
    let report = pictures.finish(&mut backend).unwrap();
    writer.finish(s, &mut backend, &result, 0.0).unwrap();
    report
}

fn decode(path: &Path) -> (u32, u32, Vec<u8>) {
    render::decode_png(path).unwrap_or_else(|e| panic!("{e}"))
}

/// The pixel whose square contains world point `p`.
fn pixel(view: &View, p: DVec2) -> (u32, u32) {
    let (x, y) = view.to_pixel(p);
    (x.floor() as u32, y.floor() as u32)
}

#[test]
fn frames_have_the_expected_size_and_count() {
    let s = parse(&scenario_text(
        UNIFORM,
        10,
        "frames_every = 3\nframe_size = 200",
    ));
    let dir = out_dir("frames");
    let report = run(&s, &dir);
    // Every third iteration, and the last one (10) as well.
    let expected: Vec<PathBuf> = [0, 3, 6, 9, 10]
        .iter()
        .map(|&k| render::frame_path(&dir, k))
        .collect();
    assert_eq!(report.frames, expected);
    let mut names: Vec<String> = std::fs::read_dir(dir.join("frames"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "frame_00000.png",
            "frame_00003.png",
            "frame_00006.png",
            "frame_00009.png",
            "frame_00010.png"
        ]
    );
    // A last iteration on a multiple of frames_every gets one frame, not two.
    let s10 = parse(&scenario_text(
        UNIFORM,
        10,
        "frames_every = 5\nframe_size = 32",
    ));
    let dir10 = out_dir("frames-on-the-last");
    let frames: Vec<PathBuf> = [0, 5, 10].map(|k| render::frame_path(&dir10, k)).into();
    assert_eq!(run(&s10, &dir10).frames, frames);
    let view = View::new(&s.problem.grid, 200);
    assert_eq!(view.width.max(view.height), 200);
    for path in &expected {
        let (w, h, _) = decode(path);
        assert_eq!((w, h), (view.width, view.height), "{}", path.display());
    }
    for name in ["paths.png", "initial.png", "final.png", "density.png"] {
        let (w, h, _) = decode(&dir.join(name));
        assert_eq!((w, h), (view.width, view.height), "{name}");
    }
    assert_eq!(decode(&dir.join("cost.png")).0, 200);
    assert_eq!(report.animation, None);
    assert!(!dir.join("animation.gif").exists());
}

#[test]
fn no_frames_when_frames_every_is_zero_and_old_frames_are_removed() {
    let dir = out_dir("no-frames");
    run(
        &parse(&scenario_text(
            UNIFORM,
            4,
            "frames_every = 1\nframe_size = 64",
        )),
        &dir,
    );
    assert_eq!(std::fs::read_dir(dir.join("frames")).unwrap().count(), 5);
    let report = run(&parse(&scenario_text(UNIFORM, 4, "frame_size = 64")), &dir);
    assert!(report.frames.is_empty());
    assert_eq!(std::fs::read_dir(dir.join("frames")).unwrap().count(), 0);
    assert!(dir.join("final.png").exists());
}

/// The CPU state of `s`'s vehicles at their start, with a renderer of `size` pixels.
fn initial_state(s: &Scenario, size: u32) -> (FrameRenderer, Snapshot) {
    let mut backend = CpuBackend::new(&s.problem, s.positions.len());
    let lattice: Vec<LatticePoint> = s
        .positions
        .iter()
        .map(|&p| s.problem.grid.snap(p))
        .collect();
    let centroids = covgrid::backend::cell_integrals(&mut backend, &s.problem, &lattice)
        .unwrap()
        .iter()
        .map(|v| v.centroid)
        .collect();
    let owners = backend.owners().unwrap();
    let output = &s.file.output;
    let renderer = FrameRenderer::new(Backdrop::new(
        &s.problem,
        size,
        output.colormap_scale,
        &owners,
    ));
    let state = Snapshot {
        iteration: 0,
        cost: 0.1,
        owners,
        positions: s.positions.clone(),
        centroids,
    };
    (renderer, state)
}

fn pixmap_rgb(p: &tiny_skia::Pixmap, x: u32, y: u32) -> [u8; 3] {
    let c = p.pixel(x, y).unwrap();
    [c.red(), c.green(), c.blue()]
}

#[test]
fn pixels_at_known_points_have_the_expected_colours() {
    let s = parse(&scenario_text(UNIFORM, 0, ""));
    let (renderer, state) = initial_state(&s, 800);
    let view = *renderer.view();
    let frame = renderer.render(&state, &[], "");
    let at = |p: DVec2| {
        let (x, y) = pixel(&view, p);
        pixmap_rgb(&frame, x, y)
    };
    // A vehicle's dot, at its centre.
    assert_eq!(at(s.positions[1]), palette::INK);
    // The obstacle's middle is filled grey.
    assert_eq!(at(DVec2::new(0.5, 0.5)), palette::OBSTACLE);
    // The margin outside the domain is background.
    assert_eq!(pixmap_rgb(&frame, 2, 2), palette::BACKGROUND);
    // Deep inside vehicle 3's cell: the uniform heat map (the colormap's top) under the
    // vehicle's tint, exactly.
    let heat = colormap::sample(1.0);
    let tint = palette::vehicle(3);
    let w = palette::TINT_WEIGHT;
    let blend: [u8; 3] = std::array::from_fn(|c| {
        ((u32::from(heat[c]) * (256 - w) + u32::from(tint[c]) * w + 128) >> 8) as u8
    });
    assert_eq!(at(DVec2::new(0.85, 0.1)), blend);
    assert_ne!(
        at(DVec2::new(0.1, 0.1)),
        blend,
        "vehicle 2's cell has its own tint"
    );
    // The domain boundary (the bottom edge, y = 0) is a dark stroke; a few pixels inside
    // it is not.
    let (bx, by) = pixel(&view, DVec2::new(0.3, 0.0));
    let darkest = (by - 1..=by)
        .map(|y| {
            pixmap_rgb(&frame, bx, y)
                .iter()
                .map(|&c| u32::from(c))
                .sum::<u32>()
        })
        .min();
    assert!(
        darkest.unwrap() < 3 * 110,
        "boundary at ({bx}, {by}) is not dark: {darkest:?}"
    );
    assert_eq!(pixmap_rgb(&frame, bx, by - 6), blend_of(2));
    // The cell boundary between vehicles 0 and 1 (the bisector x = 0.5) is a line of
    // CELL_EDGE pixels within a pixel or two of x = 0.5, and only there.
    let (cx, cy) = pixel(&view, DVec2::new(0.5, 0.9));
    let edges: Vec<u32> = (cx - 8..=cx + 8)
        .filter(|&x| pixmap_rgb(&frame, x, cy) == palette::CELL_EDGE)
        .collect();
    assert!(
        !edges.is_empty() && edges.iter().all(|&x| x.abs_diff(cx) <= 2),
        "edge pixels at {edges:?}, bisector at {cx}"
    );
}

/// The colour inside vehicle `k`'s cell under the uniform density.
fn blend_of(k: u32) -> [u8; 3] {
    let (heat, tint, w) = (
        colormap::sample(1.0),
        palette::vehicle(k),
        palette::TINT_WEIGHT,
    );
    std::array::from_fn(|c| {
        ((u32::from(heat[c]) * (256 - w) + u32::from(tint[c]) * w + 128) >> 8) as u8
    })
}

/// How two images may differ and still match.
struct Tolerance {
    /// Largest per-channel difference that counts as equal.
    channel: u8,
    /// Most pixels (a fraction of all) allowed beyond `channel`.
    fraction: f64,
}

const GOLDEN_TOLERANCE: Tolerance = Tolerance {
    channel: 16,
    fraction: 0.002,
};

/// Compares RGB images; on a mismatch returns a message and a diff image (RGB).
fn compare(
    actual: &(u32, u32, Vec<u8>),
    expected: &(u32, u32, Vec<u8>),
    tol: &Tolerance,
) -> Result<(), (String, Vec<u8>)> {
    if (actual.0, actual.1) != (expected.0, expected.1) {
        let msg = format!(
            "size {}×{}, expected {}×{}",
            actual.0, actual.1, expected.0, expected.1
        );
        return Err((msg, Vec::new()));
    }
    let mut diff = Vec::with_capacity(expected.2.len());
    let (mut bad, mut worst) = (0usize, 0u8);
    for (a, e) in actual.2.chunks_exact(3).zip(expected.2.chunks_exact(3)) {
        let d = (0..3).map(|c| a[c].abs_diff(e[c])).max().unwrap();
        worst = worst.max(d);
        if d > tol.channel {
            bad += 1;
            diff.extend([255, 0, 0]);
        } else {
            diff.extend(e.iter().map(|&v| 255 - (255 - v) / 4));
        }
    }
    let pixels = (actual.0 * actual.1) as usize;
    if bad as f64 > tol.fraction * pixels as f64 {
        let msg = format!(
            "{bad} of {pixels} pixels differ by more than {} (largest difference {worst})",
            tol.channel
        );
        return Err((msg, diff));
    }
    Ok(())
}

fn write_rgb(path: &Path, w: u32, h: u32, rgb: &[u8]) {
    let rgba: Vec<u8> = rgb
        .chunks_exact(3)
        .flat_map(|c| [c[0], c[1], c[2], 255])
        .collect();
    let pixmap =
        tiny_skia::Pixmap::from_vec(rgba, tiny_skia::IntSize::from_wh(w, h).unwrap()).unwrap();
    render::write_png(path, &pixmap).unwrap();
}

/// The golden scene's run: the Gaussian density, after 4 Lloyd iterations, with trails
/// and a caption, 160 pixels wide, into `dir`.
fn golden_run(dir: &str) -> (PathBuf, render::observer::RenderReport) {
    let s = parse(&scenario_text(
        GAUSSIAN,
        4,
        "frames_every = 4\nframe_size = 160",
    ));
    let dir = out_dir(dir);
    let report = run(&s, &dir);
    (dir, report)
}

/// Compares PNG `bytes` with `tests/golden/NAME` (or rewrites it when
/// `COVGRID_UPDATE_GOLDEN=1`); on a mismatch writes the actual image and a diff.
fn check_golden(name: &str, bytes: &[u8]) {
    let golden = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/golden")
        .join(name);
    if std::env::var_os("COVGRID_UPDATE_GOLDEN").is_some_and(|v| v == "1") {
        std::fs::write(&golden, bytes).unwrap();
        eprintln!("rewrote {}", golden.display());
        return;
    }
    let actual = render::decode_png_bytes(bytes).unwrap();
    let expected = decode(&golden);
    if let Err((msg, diff)) = compare(&actual, &expected, &GOLDEN_TOLERANCE) {
        let out = out_dir(&format!("golden-failure-{name}"));
        std::fs::write(out.join("actual.png"), bytes).unwrap();
        if !diff.is_empty() {
            write_rgb(&out.join("diff.png"), expected.0, expected.1, &diff);
        }
        panic!(
            "the picture differs from {}: {msg}; wrote {} and {} (COVGRID_UPDATE_GOLDEN=1 rewrites the golden file)",
            golden.display(),
            out.join("actual.png").display(),
            out.join("diff.png").display()
        );
    }
}

#[test]
fn golden_frame_matches_within_tolerance() {
    let (_, report) = golden_run("golden-run");
    let bytes = std::fs::read(report.frames.last().expect("frame 4")).unwrap();
    check_golden("small_frame.png", &bytes);
}

#[test]
fn golden_final_figure_matches_within_tolerance() {
    // final.png is rasterized from the figure's scene, the description its SVG and PDF
    // are written from (exact cell polygons over the heat map).
    let (dir, _) = golden_run("golden-figure-run");
    check_golden(
        "small_final.png",
        &std::fs::read(dir.join("final.png")).unwrap(),
    );
}

#[test]
fn the_comparator_fails_on_images_that_differ() {
    let golden =
        decode(&Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/small_frame.png"));
    assert!(compare(&golden, &golden, &GOLDEN_TOLERANCE).is_ok());
    // A faint change everywhere is within tolerance.
    let mut faint = golden.clone();
    faint.2.iter_mut().for_each(|v| *v = v.saturating_add(3));
    assert!(compare(&faint, &golden, &GOLDEN_TOLERANCE).is_ok());
    // A 12×12 block turned black is not.
    let mut block = golden.clone();
    for y in 40..52 {
        for x in 60..72 {
            let k = (y * golden.0 + x) as usize * 3;
            block.2[k..k + 3].copy_from_slice(&[0, 0, 0]);
        }
    }
    let (msg, diff) =
        compare(&block, &golden, &GOLDEN_TOLERANCE).expect_err("a black block must fail");
    assert!(msg.contains("pixels differ"), "{msg}");
    assert_eq!(diff.len(), golden.2.len());
    // Nor is another size.
    let small = (
        golden.0 - 1,
        golden.1,
        golden.2[..((golden.0 - 1) * golden.1 * 3) as usize].to_vec(),
    );
    assert!(compare(&small, &golden, &GOLDEN_TOLERANCE).is_err());
}

#[test]
fn output_is_deterministic_and_render_redraws_the_same_figures() {
    let text = scenario_text(
        GAUSSIAN,
        6,
        "frames_every = 2\nframe_size = 120\ncolormap_scale = \"log\"",
    );
    let (a, b) = (out_dir("determinism-a"), out_dir("determinism-b"));
    run(&parse(&text), &a);
    run(&parse(&text), &b);
    let names = [
        "paths.png",
        "initial.png",
        "final.png",
        "cost.png",
        "density.png",
        "frames/frame_00006.png",
    ];
    let read = |dir: &Path, name: &str| std::fs::read(dir.join(name)).unwrap();
    for name in names {
        assert_eq!(
            read(&a, name),
            read(&b, name),
            "{name} differs between two runs"
        );
    }
    let figures = &names[..5];
    let before: Vec<Vec<u8>> = figures.iter().map(|n| read(&a, n)).collect();
    for n in figures {
        std::fs::remove_file(a.join(n)).unwrap();
    }
    render::redraw(&a).unwrap();
    for (n, bytes) in figures.iter().zip(&before) {
        assert_eq!(&read(&a, n), bytes, "covgrid render drew {n} differently");
    }
    // The initial and final figures differ: the vehicles moved.
    assert_ne!(before[1], before[2]);
}

#[test]
fn gif_and_apng_animations_hold_every_frame() {
    use image::AnimationDecoder;
    let gif_dir = out_dir("gif");
    let report = run(
        &parse(&scenario_text(
            UNIFORM,
            4,
            "frames_every = 2\nframe_size = 64\nanimation = \"gif\"",
        )),
        &gif_dir,
    );
    let path = report.animation.expect("a GIF");
    assert_eq!(path, gif_dir.join("animation.gif"));
    let file = std::io::BufReader::new(std::fs::File::open(&path).unwrap());
    let frames = image::codecs::gif::GifDecoder::new(file)
        .unwrap()
        .into_frames()
        .collect_frames()
        .unwrap();
    assert_eq!(frames.len(), 3);
    let (w, h, _) = decode(&report.frames[0]);
    assert_eq!(frames[0].buffer().dimensions(), (w, h));

    let apng_dir = out_dir("apng");
    let report = run(
        &parse(&scenario_text(
            UNIFORM,
            4,
            "frames_every = 1\nframe_size = 64\nanimation = \"apng\"",
        )),
        &apng_dir,
    );
    let path = report.animation.expect("an APNG");
    assert_eq!(path, apng_dir.join("animation.png"));
    let file = std::io::BufReader::new(std::fs::File::open(&path).unwrap());
    let reader = png::Decoder::new(file).read_info().unwrap();
    let control = reader.info().animation_control.expect("an acTL chunk");
    assert_eq!(control.num_frames, 5);
    assert_eq!((reader.info().width, reader.info().height), (w, h));
}

/// A finished run to break in the error tests.
fn finished_run(name: &str) -> PathBuf {
    let dir = out_dir(name);
    run(&parse(&scenario_text(UNIFORM, 3, "frame_size = 64")), &dir);
    dir
}

fn expect_error(dir: &Path, file: &str) -> Error {
    let e = render::redraw(dir).expect_err("render must fail");
    assert_eq!(e.exit_code(), 2, "{e}");
    assert!(e.to_string().contains(file), "'{e}' does not name {file}");
    e
}

#[test]
fn render_names_the_missing_or_corrupt_file() {
    let missing = Path::new(env!("CARGO_TARGET_TMPDIR")).join("render-tests/no-such-run");
    let e = expect_error(&missing, "no-such-run");
    assert!(matches!(e, Error::Read { .. }));

    let dir = finished_run("no-summary");
    std::fs::remove_file(dir.join("summary.json")).unwrap();
    assert!(matches!(
        expect_error(&dir, "summary.json"),
        Error::Read { .. }
    ));

    let dir = finished_run("bad-summary");
    std::fs::write(dir.join("summary.json"), "{ \"iterations\": 3,").unwrap();
    assert!(matches!(
        expect_error(&dir, "summary.json"),
        Error::Corrupt { .. }
    ));

    let dir = finished_run("no-scenario");
    std::fs::remove_file(dir.join("scenario.toml")).unwrap();
    expect_error(&dir, "scenario.toml");

    let dir = finished_run("bad-cost");
    let text = std::fs::read_to_string(dir.join("cost.csv"))
        .unwrap()
        .replacen("\n1,", "\n1,x", 1);
    std::fs::write(dir.join("cost.csv"), text).unwrap();
    let e = expect_error(&dir, "cost.csv");
    assert!(matches!(e, Error::Corrupt { line: Some(3), .. }), "{e:?}");

    let dir = finished_run("short-trajectory");
    let text = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    std::fs::write(
        dir.join("trajectory.csv"),
        lines[..lines.len() - 1].join("\n"),
    )
    .unwrap();
    assert!(matches!(
        expect_error(&dir, "trajectory.csv"),
        Error::Corrupt { .. }
    ));

    let dir = finished_run("shuffled-trajectory");
    let text = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    lines.swap(2, 3);
    std::fs::write(dir.join("trajectory.csv"), lines.join("\n")).unwrap();
    let e = expect_error(&dir, "trajectory.csv");
    assert!(matches!(e, Error::Corrupt { line: Some(3), .. }), "{e:?}");
}

#[test]
fn the_binary_exits_with_2_on_a_missing_run_folder() {
    let missing = Path::new(env!("CARGO_TARGET_TMPDIR")).join("render-tests/not-a-run");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_covgrid"))
        .arg("render")
        .arg(&missing)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("not-a-run"), "{stderr}");
}

#[test]
fn output_keys_are_validated() {
    let err = |output: &str| {
        scenario::parse(&scenario_text(UNIFORM, 1, output), Path::new("small.toml")).unwrap_err()
    };
    for size in [0, 15, 8193] {
        let e = err(&format!("frame_size = {size}"));
        assert!(
            matches!(&e, Error::Invalid { field, .. } if field == "output.frame_size"),
            "{e}"
        );
        assert!(e.to_string().contains("output.frame_size"), "{e}");
        assert_eq!(e.exit_code(), 2);
    }
    for bad in [
        "frame_sise = 100",
        "colormap_scale = \"cubic\"",
        "animation = \"mp4\"",
        "cost_scale = \"cubic\"",
    ] {
        assert!(matches!(err(bad), Error::Parse { .. }), "{bad}");
    }
    let ok = parse(&scenario_text(
        UNIFORM,
        1,
        "frame_size = 16\ncolormap_scale = \"log\"\nanimation = \"apng\"\ncost_scale = \"linear\"",
    ));
    assert_eq!(ok.file.output.frame_size, 16);
    assert_eq!(
        ok.file.output.cost_scale,
        render::options::CostScale::Linear
    );
    let defaults = parse(&scenario_text(UNIFORM, 1, ""));
    assert_eq!(defaults.file.output, scenario::OutputSpec::default());
    assert_eq!(defaults.file.output.frame_size, 800);
    // The resolved scenario round-trips through scenario.toml.
    let again = scenario::parse(&scenario::to_toml(&ok.file), Path::new("scenario.toml")).unwrap();
    assert_eq!(again.file, ok.file);
}

#[test]
fn the_final_figure_draws_a_moving_density_at_the_last_iterations_time() {
    // One bump moving from (0.5, 0.5) to (1.5, 0.5) over ten iterations of dt = 1.
    let s = parse(
        "[domain]\nboundary = [[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]]\n[grid]\nresolution = 64\n[density]\nkind = \"gaussian\"\ncomponents = [{ center = [0.5, 0.5], sigma = 0.1, weight = 1.0, velocity = [0.1, 0.0] }]\n[vehicles]\npositions = [[1.0, 0.2]]\n[control]\niterations = 10\ntolerance = 0.0\ndt = 1.0\n[output]\nframe_size = 200\n",
    );
    let dir = out_dir("moving-final");
    run(&s, &dir);
    let view = View::new(&s.problem.grid, 200);
    let brightness = |name: &str, p: DVec2| {
        let (w, _, data) = decode(&dir.join(name));
        // Beside the bump's centre, clear of its marker ring and the vehicle.
        let (x, y) = pixel(&view, p + DVec2::new(0.0, 0.04));
        let k = 3 * (y * w + x) as usize;
        data[k..k + 3].iter().map(|&c| u32::from(c)).sum::<u32>()
    };
    let (start, end) = (DVec2::new(0.5, 0.5), DVec2::new(1.5, 0.5));
    assert!(brightness("final.png", end) > brightness("initial.png", end));
    assert!(brightness("initial.png", start) > brightness("final.png", start));
    // `covgrid render` redraws the same final figure.
    let before = decode(&dir.join("final.png"));
    render::rundir::redraw(&dir).unwrap();
    assert!(before == decode(&dir.join("final.png")), "redraw differs");
}

#[test]
fn a_moving_density_is_drawn_where_it_is_at_the_frames_time() {
    let s = parse(
        "[domain]\nboundary = [[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]]\n[grid]\nresolution = 128\n[density]\nkind = \"gaussian\"\ncomponents = [{ center = [0.5, 0.5], sigma = 0.1, weight = 1.0, velocity = [0.1, 0.0] }]\n[vehicles]\npositions = [[1.0, 0.5]]\n",
    );
    let mut backend = CpuBackend::new(&s.problem, 1);
    let lattice = [s.problem.grid.snap(s.positions[0])];
    backend.evaluate(&lattice).unwrap();
    let mask = backend.owners().unwrap();
    let scale = s.file.output.colormap_scale;
    let at = |t: f64| Backdrop::at_time(&s.problem, 200, scale, &mask, t);
    let (start, later) = (at(0.0), at(10.0));
    // The bump's centre moves from (0.5, 0.5) to (1.5, 0.5), and so do its marker and the
    // brightest pixel of the heat map.
    assert_eq!(start.markers(), &[DVec2::new(0.5, 0.5)]);
    assert_eq!(later.markers(), &[DVec2::new(1.5, 0.5)]);
    let brightest = |b: &Backdrop| {
        let k = (0..b.heat().len())
            .max_by_key(|&k| b.heat()[k].iter().map(|&c| u32::from(c)).sum::<u32>())
            .unwrap();
        let v = b.view();
        v.pixel_centre(k as u32 % v.width, k as u32 / v.width)
    };
    assert!((brightest(&start) - DVec2::new(0.5, 0.5)).length() < 0.05);
    assert!((brightest(&later) - DVec2::new(1.5, 0.5)).length() < 0.05);
}

#[test]
fn an_image_density_run_renders_after_its_folder_moves() {
    // The run folder keeps a copy of the image beside its scenario.toml, so `covgrid render`
    // finds it wherever the folder goes (and whatever the working folder is).
    let root = out_dir("image-moved");
    let scenario = root.join("image.toml");
    let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    std::fs::copy(example.join("map.png"), root.join("map.png")).unwrap();
    let text = std::fs::read_to_string(example.join("image-density.toml")).unwrap();
    std::fs::write(
        &scenario,
        format!("{text}\n").replace("resolution = 192", "resolution = 48"),
    )
    .unwrap();
    let covgrid = || std::process::Command::new(env!("CARGO_BIN_EXE_covgrid"));
    let first = root.join("first");
    let out = covgrid()
        .args(["run", "--backend", "cpu", "-q", "--out"])
        .arg(&first)
        .arg(&scenario)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(first.join("density-image.png").is_file());
    let moved = root.join("elsewhere").join("moved");
    std::fs::create_dir_all(moved.parent().unwrap()).unwrap();
    std::fs::rename(&first, &moved).unwrap();
    std::fs::remove_file(root.join("map.png")).unwrap();
    let before = std::fs::read(moved.join("density.png")).unwrap();
    std::fs::remove_file(moved.join("density.png")).unwrap();
    let out = covgrid()
        .current_dir(moved.parent().unwrap())
        .arg("render")
        .arg("moved")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(std::fs::read(moved.join("density.png")).unwrap(), before);
}

/// Every iteration's (iteration, H) and largest step.
#[derive(Default)]
struct Costs(Vec<(u32, f64)>, Vec<f64>);

impl Observer for Costs {
    fn iteration(&mut self, s: &IterationState, _: &mut dyn Backend) -> covgrid::Result<()> {
        self.0.push((s.iteration, s.cost));
        self.1.push(s.max_step);
        Ok(())
    }
}

fn costs_of(s: &Scenario) -> Costs {
    let mut backend = CpuBackend::new(&s.problem, s.positions.len());
    let mut costs = Costs::default();
    simulate(s, &mut backend, &mut costs).unwrap();
    costs
}

#[test]
fn the_cost_plot_takes_a_log_axis_for_paper_fig2_and_a_linear_one_for_a_flat_curve() {
    use covgrid::render::options::CostScale;
    use covgrid::render::plot::{cost_axis, cost_plot, Axis};
    let fig2 =
        scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/paper-fig2.toml"))
            .unwrap();
    let Costs(costs, steps) = costs_of(&fig2);
    let (first, last) = (costs[0].1, costs[costs.len() - 1].1);
    eprintln!(
        "paper-fig2: H {first} -> {last}, {} iterations",
        costs.len()
    );
    assert_eq!(cost_axis(&costs, CostScale::Auto), Axis::Log);
    assert_eq!(cost_axis(&costs, CostScale::Linear), Axis::Linear);
    // The four vehicles of the small scenario start near their cells' centroids: H
    // hardly moves.
    let flat = costs_of(&parse(&scenario_text(UNIFORM, 10, "")));
    let (lo, hi) = flat.0.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), c| {
        (lo.min(c.1), hi.max(c.1))
    });
    assert!(hi < 2.0 * lo, "{lo} .. {hi}");
    assert_eq!(cost_axis(&flat.0, CostScale::Auto), Axis::Linear);
    assert_eq!(cost_axis(&flat.0, CostScale::Log), Axis::Log);
    // The override changes the picture; the same input draws the same pixels.
    let draw = |scale| cost_plot(&costs, &steps, 400, scale).data().to_vec();
    assert_eq!(draw(CostScale::Auto), draw(CostScale::Log));
    assert_ne!(draw(CostScale::Auto), draw(CostScale::Linear));
    let dir = out_dir("cost-plot");
    for (name, scale) in [
        ("log.png", CostScale::Log),
        ("linear.png", CostScale::Linear),
    ] {
        render::write_png(&dir.join(name), &cost_plot(&costs, &steps, 800, scale)).unwrap();
    }
}

/// Whether `rgb`'s picture holds `scale`'s colour bar at `corner`: the bar's colour under
/// every tick, and a dark tick mark below it.
fn has_colour_bar(
    picture: &(u32, u32, Vec<u8>),
    view: &View,
    scale: &colormap::HeatScale,
    corner: render::colorbar::Corner,
) -> bool {
    let (x, y, w, h) = render::colorbar::bar_rect(view, corner);
    let at = |px: u32, py: u32| -> [u8; 3] {
        let k = ((py * picture.0 + px) * 3) as usize;
        [picture.2[k], picture.2[k + 1], picture.2[k + 2]]
    };
    let ticks = render::colorbar::bar_ticks(scale);
    !ticks.is_empty()
        && ticks.iter().all(|t| {
            let cx = x + (t.position * f64::from(w - 1)).round() as u32;
            let (bar, want) = (at(cx, y + h / 2), scale.colour(t.value));
            (0..3).all(|c| bar[c].abs_diff(want[c]) <= 3) && at(cx, y + h) == palette::INK
        })
}

#[test]
fn density_png_and_frames_with_colorbar_true_show_the_colour_bar() {
    use render::colorbar::Corner;
    let with = parse(&scenario_text(
        GAUSSIAN,
        2,
        "frames_every = 2\nframe_size = 400\ncolorbar = true",
    ));
    let without = parse(&scenario_text(
        GAUSSIAN,
        2,
        "frames_every = 2\nframe_size = 400",
    ));
    assert!(with.file.output.colorbar && !without.file.output.colorbar);
    let (a, b) = (out_dir("colorbar-on"), out_dir("colorbar-off"));
    run(&with, &a);
    run(&without, &b);
    let (renderer, _) = initial_state(&with, 400);
    let (view, scale) = (renderer.view(), renderer.backdrop().heat_scale());
    for dir in [&a, &b] {
        let density = decode(&dir.join("density.png"));
        assert!(has_colour_bar(&density, view, scale, Corner::TopLeft));
        assert!(!has_colour_bar(&density, view, scale, Corner::TopRight));
    }
    let frame = |dir: &Path| decode(&dir.join("frames/frame_00002.png"));
    assert!(has_colour_bar(&frame(&a), view, scale, Corner::TopRight));
    assert!(!has_colour_bar(&frame(&b), view, scale, Corner::TopRight));
    // The summary's Voronoi figures stay without one.
    let last = decode(&a.join("final.png"));
    assert!(!has_colour_bar(&last, view, scale, Corner::TopRight));
}
