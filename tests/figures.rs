//! Vector figures: the SVG and PDF files a run and `covgrid render --format` write, and
//! `[output] figures`.
//!
//! The SVG's Voronoi cells are checked against an independent reference: the domain
//! clipped by the bisector half-planes of the vehicle against every other vehicle (brute
//! force, no spatial index), from the positions in `trajectory.csv`.

mod common;

use common::polygon::same_polygon;

use std::path::{Path, PathBuf};
use std::process::Command;

use glam::DVec2;

use covgrid::backend::Backend;
use covgrid::cpu::CpuBackend;
use covgrid::geometry::{self, HalfPlane};
use covgrid::output::RunWriter;
use covgrid::render::options::FigureFormat;
use covgrid::render::{self, RenderObserver};
use covgrid::scenario::{self, Scenario};
use covgrid::simulation::{simulate, IterationState, Observer};
use covgrid::Error;

/// A convex hexagon with one obstacle and 12 vehicles placed at random; `output` is the
/// `[output]` table's body.
fn scenario_text(iterations: u32, output: &str) -> String {
    format!(
        r#"
name = "hexagon"
[domain]
boundary = [[0.2, 0.0], [1.3, 0.1], [1.6, 0.6], [1.2, 1.1], [0.3, 1.0], [0.0, 0.5]]
obstacles = [[[0.7, 0.45], [0.9, 0.45], [0.9, 0.6], [0.7, 0.6]]]
[grid]
resolution = 96
[density]
kind = "gaussian"
components = [{{ center = [0.5, 0.4], sigma = 0.3, weight = 1.0 }}]
[vehicles]
count = 12
seed = 7
[control]
iterations = {iterations}
tolerance = 0.0
[output]
{output}
"#
    )
}

fn parse(text: &str) -> Scenario {
    scenario::parse(text, Path::new("hexagon.toml")).expect("the test scenario is valid")
}

/// A fresh folder under the target's temporary directory.
fn out_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("figures-tests")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

struct Both<'a>(&'a mut dyn Observer, &'a mut dyn Observer);

impl Observer for Both<'_> {
    fn iteration(&mut self, s: &IterationState, b: &mut dyn Backend) -> covgrid::Result<()> {
        self.0.iteration(s, b)?;
        self.1.iteration(s, b)
    }
}

/// Runs `s` on the CPU into `dir` as `covgrid run` does.
fn run(s: &Scenario, dir: &Path) {
    let mut backend = CpuBackend::new(&s.problem, s.positions.len());
    let mut writer = RunWriter::create(dir).unwrap();
    writer.write_scenario(s).unwrap();
    let mut pictures = RenderObserver::start(s, dir).unwrap();
    let result = simulate(s, &mut backend, &mut Both(&mut writer, &mut pictures)).unwrap();
    pictures.finish(&mut backend).unwrap();
    writer.finish(s, &mut backend, &result, 0.0).unwrap();
}

/// The positions of iteration `k` in `dir/trajectory.csv`.
fn positions(dir: &Path, k: usize) -> Vec<DVec2> {
    let text = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    text.lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| f[0].parse::<usize>().unwrap() == k)
        .map(|f| DVec2::new(f[2].parse().unwrap(), f[3].parse().unwrap()))
        .collect()
}

/// The reference cell of vehicle `i`: `boundary` clipped against every other vehicle in
/// index order; empty when a lower-indexed vehicle sits at the same point.
fn reference_cell(boundary: &[DVec2], sites: &[DVec2], i: usize) -> Vec<DVec2> {
    if sites[..i].contains(&sites[i]) {
        return Vec::new();
    }
    let halves = sites
        .iter()
        .enumerate()
        .filter(|&(j, &q)| j != i && q != sites[i])
        .map(|(_, &q)| HalfPlane::nearer(sites[i], q));
    geometry::clip_all(boundary, halves)
}

/// The `<polygon id="cell-K">` elements of an SVG document, by K, as world points.
fn svg_cells(svg: &str) -> Vec<(usize, Vec<DVec2>)> {
    let doc = roxmltree::Document::parse(svg).expect("the SVG parses");
    let mut cells: Vec<(usize, Vec<DVec2>)> = doc
        .descendants()
        .filter(|n| n.has_tag_name("polygon"))
        .filter_map(|n| {
            let k = n.attribute("id")?.strip_prefix("cell-")?.parse().ok()?;
            let points = n
                .attribute("points")
                .expect("a polygon has points")
                .split_whitespace()
                .map(|xy| {
                    let (x, y) = xy.split_once(',').expect("x,y");
                    DVec2::new(x.parse().unwrap(), y.parse().unwrap())
                })
                .collect();
            Some((k, points))
        })
        .collect();
    cells.sort_by_key(|c| c.0);
    cells
}

#[test]
fn svg_figures_hold_each_vehicles_exact_clipped_cell() {
    let text = scenario_text(5, "frame_size = 200\nfigures = [\"png\", \"svg\"]");
    let s = parse(&text);
    let dir = out_dir("svg-cells");
    run(&s, &dir);
    let n = s.positions.len();
    for (name, k) in [("initial", 0), ("final", 5)] {
        let svg = std::fs::read_to_string(dir.join(format!("{name}.svg"))).unwrap();
        let sites = positions(&dir, k);
        assert_eq!(sites.len(), n);
        let cells = svg_cells(&svg);
        let ids: Vec<usize> = cells.iter().map(|c| c.0).collect();
        assert_eq!(
            ids,
            (0..n).collect::<Vec<_>>(),
            "{name}: one polygon per vehicle"
        );
        let mut area = 0.0;
        for (i, cell) in &cells {
            let reference = reference_cell(&s.problem.boundary, &sites, *i);
            if let Err(e) = same_polygon(cell, &reference, 1e-9) {
                panic!("{name}, cell {i}: {e}");
            }
            area += geometry::signed_area(cell).abs();
        }
        let domain = geometry::signed_area(&s.problem.boundary).abs();
        assert!(
            (area - domain).abs() < 1e-9,
            "{name}: cells cover {area} of {domain}"
        );
        // Text as text, the density as an embedded image, the obstacle as a polygon.
        let doc = roxmltree::Document::parse(&svg).unwrap();
        let texts: Vec<String> = doc
            .descendants()
            .filter(|n| n.has_tag_name("text"))
            .filter_map(|n| n.text().map(str::to_string))
            .collect();
        assert!(
            texts.iter().any(|t| t.starts_with(name)),
            "{name}: {texts:?}"
        );
        assert!(doc.descendants().any(|n| n.has_tag_name("image")));
        let obstacle = doc
            .descendants()
            .filter(|n| n.has_tag_name("polygon"))
            .any(|n| {
                n.attribute("id").is_none()
                    && n.attribute("points")
                        .is_some_and(|p| p.contains("0.7,0.45"))
            });
        assert!(
            obstacle,
            "{name}: the obstacle is a polygon in world coordinates"
        );
    }
    // PNG and SVG both, and no PDF: exactly the formats asked for.
    for name in ["paths", "initial", "final", "cost", "density"] {
        assert!(dir.join(format!("{name}.png")).is_file(), "{name}.png");
        assert!(dir.join(format!("{name}.svg")).is_file(), "{name}.svg");
        assert!(!dir.join(format!("{name}.pdf")).exists(), "{name}.pdf");
    }
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".partial"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn the_polygon_comparator_fails_on_wrong_cells() {
    let dir = out_dir("svg-cells-negative");
    let s = parse(&scenario_text(0, "frame_size = 100\nfigures = [\"svg\"]"));
    run(&s, &dir);
    let sites = positions(&dir, 0);
    let cells = svg_cells(&std::fs::read_to_string(dir.join("final.svg")).unwrap());
    let boundary = &s.problem.boundary;
    let (i, cell) = &cells[0];
    assert!(same_polygon(cell, &reference_cell(boundary, &sites, *i), 1e-9).is_ok());
    // Another vehicle's cell, a vertex moved by 1e-8, a vertex dropped, the reverse order.
    assert!(same_polygon(cell, &reference_cell(boundary, &sites, 1), 1e-9).is_err());
    let mut moved = cell.clone();
    moved[1].y += 1e-8;
    assert!(same_polygon(&moved, cell, 1e-9).is_err());
    assert!(same_polygon(&cell[1..], cell, 1e-9).is_err());
    let mut bulged = cell.clone();
    let mid = (cell[0] + cell[1]) * 0.5;
    bulged.insert(1, mid);
    assert!(
        same_polygon(&bulged, cell, 1e-9).is_ok(),
        "a straight angle is no corner"
    );
    bulged[1] += (cell[1] - cell[0]).perp().normalize() * 1e-8;
    assert!(same_polygon(&bulged, cell, 1e-9).is_err());
    let mut reversed = cell.clone();
    reversed.reverse();
    assert!(same_polygon(&reversed, cell, 1e-9).is_err());
    // The reference itself changes when a vehicle moves.
    let mut other = sites.clone();
    other[*i] += DVec2::new(0.01, 0.0);
    assert!(same_polygon(cell, &reference_cell(boundary, &other, *i), 1e-9).is_err());
}

/// Checks that `bytes` is a PDF with one page and, when `text`, DejaVu Sans embedded and
/// text drawn as text on the page; returns why not.
fn check_pdf(bytes: &[u8], text: bool) -> Result<(), String> {
    if !bytes.starts_with(b"%PDF-") {
        return Err("no %PDF- header".into());
    }
    let doc = lopdf::Document::load_mem(bytes).map_err(|e| format!("does not load: {e}"))?;
    let pages = doc.get_pages();
    if pages.len() != 1 {
        return Err(format!("{} pages", pages.len()));
    }
    let fonts: Vec<String> = doc
        .objects
        .values()
        .filter_map(|o| o.as_dict().ok())
        .filter_map(|d| d.get(b"BaseFont").ok())
        .filter_map(|f| f.as_name().ok())
        .map(|n| String::from_utf8_lossy(n).into_owned())
        .collect();
    if !text {
        return Ok(());
    }
    if !fonts.iter().any(|f| f.contains("DejaVuSans")) {
        return Err(format!("fonts {fonts:?}"));
    }
    let page = *pages.values().next().unwrap();
    let content = doc
        .get_page_content(page)
        .map_err(|e| format!("no content: {e}"))?;
    let ops = lopdf::content::Content::decode(&content)
        .map_err(|e| format!("content: {e}"))?
        .operations;
    if !ops.iter().any(|o| o.operator == "Tj" || o.operator == "TJ") {
        return Err("no text operators".into());
    }
    Ok(())
}

#[test]
fn pdf_figures_open_with_one_page_and_text_as_text() {
    let dir = out_dir("pdf");
    run(
        &parse(&scenario_text(3, "frame_size = 160\nfigures = [\"pdf\"]")),
        &dir,
    );
    for name in ["paths", "initial", "final", "cost", "density"] {
        let bytes = std::fs::read(dir.join(format!("{name}.pdf"))).unwrap();
        // `paths` has no text.
        if let Err(e) = check_pdf(&bytes, name != "paths") {
            panic!("{name}.pdf: {e}");
        }
        assert!(!dir.join(format!("{name}.png")).exists(), "no {name}.png");
    }
    // The comparator's negatives: a truncated file, a file that is not a PDF.
    let good = std::fs::read(dir.join("cost.pdf")).unwrap();
    assert!(check_pdf(&good[..good.len() / 2], false).is_err());
    assert!(check_pdf(b"%PNG not a pdf", false).is_err());
    // Nor does a page without text pass for one with text.
    let paths = std::fs::read(dir.join("paths.pdf")).unwrap();
    assert!(check_pdf(&paths, false).is_ok() && check_pdf(&paths, true).is_err());
    // Deterministic: the same run gives the same bytes.
    let again = out_dir("pdf-again");
    run(
        &parse(&scenario_text(3, "frame_size = 160\nfigures = [\"pdf\"]")),
        &again,
    );
    assert!(good == std::fs::read(again.join("cost.pdf")).unwrap());
}

#[test]
fn render_format_writes_the_formats_asked_for() {
    let dir = out_dir("render-format");
    run(&parse(&scenario_text(2, "frame_size = 120")), &dir);
    assert!(dir.join("final.png").is_file() && !dir.join("final.svg").exists());
    let png = std::fs::read(dir.join("final.png")).unwrap();
    let bin = env!("CARGO_BIN_EXE_covgrid");
    let out = Command::new(bin)
        .args(["render", "--format", "svg,pdf"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for name in ["paths", "initial", "final", "cost", "density"] {
        let svg = std::fs::read_to_string(dir.join(format!("{name}.svg"))).unwrap();
        roxmltree::Document::parse(&svg).unwrap_or_else(|e| panic!("{name}.svg: {e}"));
        check_pdf(
            &std::fs::read(dir.join(format!("{name}.pdf"))).unwrap(),
            name != "paths",
        )
        .unwrap_or_else(|e| panic!("{name}.pdf: {e}"));
    }
    assert!(
        png == std::fs::read(dir.join("final.png")).unwrap(),
        "PNG untouched"
    );
    // An unknown format is a usage error (exit 2) that names it, and writes nothing.
    let out = Command::new(bin)
        .args(["render", "--format", "svg,tiff"])
        .arg(&dir)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("tiff"));
    // The library call with a format list.
    std::fs::remove_file(dir.join("cost.svg")).unwrap();
    render::rundir::redraw_as(&dir, Some(&[FigureFormat::Svg])).unwrap();
    assert!(dir.join("cost.svg").is_file());
}

#[test]
fn the_figures_key_is_validated_with_its_location() {
    let e = scenario::parse(
        &scenario_text(1, "figures = [\"png\", \"tiff\"]"),
        Path::new("hexagon.toml"),
    )
    .unwrap_err();
    assert!(matches!(e, Error::Parse { .. }), "{e}");
    assert_eq!(e.exit_code(), 2);
    let msg = e.to_string();
    assert!(
        msg.contains("hexagon.toml") && msg.contains("tiff"),
        "{msg}"
    );
    assert!(msg.contains("output.figures"), "{msg}");
    // The line and column of the bad value.
    let line = scenario_text(1, "figures = [\"png\", \"tiff\"]")
        .lines()
        .position(|l| l.starts_with("figures"))
        .unwrap()
        + 1;
    assert!(msg.contains(&format!(":{line}:")), "{msg}");
    let ok = parse(&scenario_text(1, "figures = [\"svg\", \"pdf\"]"));
    assert_eq!(
        ok.file.output.figures,
        [FigureFormat::Svg, FigureFormat::Pdf]
    );
    assert_eq!(
        parse(&scenario_text(1, "")).file.output.figures,
        [FigureFormat::Png]
    );
    let again = scenario::parse(&scenario::to_toml(&ok.file), Path::new("scenario.toml")).unwrap();
    assert_eq!(again.file.output.figures, ok.file.output.figures);
}

/// The width and height of the root's `viewBox`, which must start at 0 0.
fn view_box(svg: &str) -> (f32, f32) {
    let doc = roxmltree::Document::parse(svg).expect("the SVG parses");
    let numbers: Vec<f32> = doc
        .root_element()
        .attribute("viewBox")
        .expect("a viewBox")
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(numbers[..2], [0.0, 0.0], "{numbers:?}");
    (numbers[2], numbers[3])
}

/// Checks that a figure of `pixels` (its PNG's width and height) is drawn on paper 6.5
/// inches (468 points) wide at its aspect: the SVG's `width` and `height` in points with
/// the pixels as its viewBox, and the PDF's MediaBox; returns why not.
fn check_paper_size(pixels: (u32, u32), svg: &str, pdf: &[u8]) -> Result<(), String> {
    let want = (468.0, 468.0 * f64::from(pixels.1) / f64::from(pixels.0));
    let doc = roxmltree::Document::parse(svg).map_err(|e| e.to_string())?;
    let root = doc.root_element();
    let view_box = format!("0 0 {} {}", pixels.0, pixels.1);
    if root.attribute("viewBox") != Some(view_box.as_str()) {
        return Err(format!("viewBox {:?}", root.attribute("viewBox")));
    }
    let points = |name: &str| {
        root.attribute(name)
            .and_then(|v| v.strip_suffix("pt"))
            .and_then(|v| v.parse::<f64>().ok())
    };
    match (points("width"), points("height")) {
        (Some(w), Some(h)) if (w - want.0).abs() < 1e-9 && (h - want.1).abs() < 1e-9 => {}
        other => return Err(format!("SVG size {other:?} pt, expected {want:?}")),
    }
    let doc = lopdf::Document::load_mem(pdf).map_err(|e| format!("PDF: {e}"))?;
    let page = *doc.get_pages().values().next().ok_or("no page")?;
    let media_box: Vec<f64> = doc
        .get_dictionary(page)
        .and_then(|d| d.get(b"MediaBox"))
        .and_then(|b| b.as_array())
        .map_err(|e| format!("MediaBox: {e}"))?
        .iter()
        .map(|v| match v {
            lopdf::Object::Integer(i) => *i as f64,
            lopdf::Object::Real(r) => f64::from(*r),
            _ => f64::NAN,
        })
        .collect();
    // PDF reals are written to a few decimals.
    let close = |a: f64, b: f64| (a - b).abs() < 1e-3;
    match media_box.as_slice() {
        [x0, y0, x1, y1]
            if close(*x0, 0.0) && close(*y0, 0.0) && close(*x1, want.0) && close(*y1, want.1) => {}
        other => return Err(format!("MediaBox {other:?}, expected {want:?}")),
    }
    Ok(())
}

#[test]
fn vector_figures_are_six_and_a_half_inches_wide() {
    let dir = out_dir("paper-size");
    run(
        &parse(&scenario_text(
            2,
            "frame_size = 200\nfigures = [\"png\", \"svg\", \"pdf\"]",
        )),
        &dir,
    );
    let file = |name: &str, ext: &str| dir.join(format!("{name}.{ext}"));
    let size = |name: &str| {
        let (w, h, _) = render::decode_png(&file(name, "png")).unwrap();
        (w, h)
    };
    let svg = |name: &str| std::fs::read_to_string(file(name, "svg")).unwrap();
    let pdf = |name: &str| std::fs::read(file(name, "pdf")).unwrap();
    for name in ["paths", "initial", "final", "cost", "density"] {
        if let Err(e) = check_paper_size(size(name), &svg(name), &pdf(name)) {
            panic!("{name}: {e}");
        }
    }
    // The hexagon's box is wider than tall: not a square page.
    let (w, h) = size("final");
    assert!(h < w, "{w}×{h}");
    // The check's negatives: another aspect, and the PDF at one point per pixel.
    assert!(check_paper_size((w, h + 1), &svg("final"), &pdf("final")).is_err());
    let pixel_sized = svg("final").replace(r#"width="468pt""#, &format!(r#"width="{w}pt""#));
    assert!(check_paper_size((w, h), &pixel_sized, &pdf("final")).is_err());
    let mut doc = lopdf::Document::load_mem(&pdf("final")).unwrap();
    let page = *doc.get_pages().values().next().unwrap();
    let pixels: Vec<lopdf::Object> =
        vec![0.into(), 0.into(), i64::from(w).into(), i64::from(h).into()];
    doc.get_dictionary_mut(page)
        .unwrap()
        .set("MediaBox", pixels);
    let mut pixel_page = Vec::new();
    doc.save_to(&mut pixel_page).unwrap();
    assert!(check_paper_size((w, h), &svg("final"), &pdf("final")).is_ok());
    assert!(check_paper_size((w, h), &svg("final"), &pixel_page).is_err());
}

/// `svg` rasterized by resvg (an independent SVG renderer) with DejaVu Sans, as RGB.
fn resvg_rgb(svg: &str) -> (u32, u32, Vec<u8>) {
    let font = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/fonts/DejaVuSans.ttf");
    let mut options = resvg::usvg::Options::default();
    options.fontdb_mut().load_font_file(&font).unwrap();
    options.font_family = "DejaVu Sans".into();
    let tree = resvg::usvg::Tree::from_str(svg, &options).expect("the SVG parses");
    // At one pixel per user unit (the viewBox's size), not at its size on paper.
    let (w, h) = view_box(svg);
    let size = tiny_skia::IntSize::from_wh(w.round() as u32, h.round() as u32).unwrap();
    let mut pixmap = resvg::tiny_skia::Pixmap::new(size.width(), size.height()).unwrap();
    pixmap.fill(resvg::tiny_skia::Color::WHITE);
    let (sx, sy) = (w / tree.size().width(), h / tree.size().height());
    resvg::render(
        &tree,
        resvg::tiny_skia::Transform::from_scale(sx, sy),
        &mut pixmap.as_mut(),
    );
    let rgb = pixmap
        .data()
        .chunks_exact(4)
        .flat_map(|c| [c[0], c[1], c[2]])
        .collect();
    (size.width(), size.height(), rgb)
}

/// Whether two RGB images agree: the same size, and at most `fraction` of the pixels
/// differ by more than `channel` in some channel (two renderers anti-alias edges and
/// glyphs differently). Returns why not.
fn agree(a: &(u32, u32, Vec<u8>), b: &(u32, u32, Vec<u8>)) -> Result<(), String> {
    const CHANNEL: u8 = 48;
    const FRACTION: f64 = 0.02;
    if (a.0, a.1) != (b.0, b.1) {
        return Err(format!("{}×{} vs {}×{}", a.0, a.1, b.0, b.1));
    }
    let bad =
        a.2.chunks_exact(3)
            .zip(b.2.chunks_exact(3))
            .filter(|(p, q)| (0..3).any(|c| p[c].abs_diff(q[c]) > CHANNEL))
            .count();
    let pixels = (a.0 * a.1) as usize;
    if bad as f64 > FRACTION * pixels as f64 {
        return Err(format!(
            "{bad} of {pixels} pixels differ by more than {CHANNEL}"
        ));
    }
    Ok(())
}

#[test]
fn the_svg_draws_what_the_png_shows() {
    // One description for every format: the SVG, drawn by another renderer, shows the
    // PNG's picture.
    let dir = out_dir("svg-vs-png");
    run(
        &parse(&scenario_text(
            4,
            "frame_size = 240\nfigures = [\"png\", \"svg\"]",
        )),
        &dir,
    );
    let svg = |name: &str| std::fs::read_to_string(dir.join(format!("{name}.svg"))).unwrap();
    let png = |name: &str| render::decode_png(&dir.join(format!("{name}.png"))).unwrap();
    for name in ["paths", "initial", "final", "cost", "density"] {
        let drawn = resvg_rgb(&svg(name));
        if let Err(e) = agree(&drawn, &png(name)) {
            let path = dir.join(format!("{name}-resvg.png"));
            let rgba = drawn
                .2
                .chunks_exact(3)
                .flat_map(|c| [c[0], c[1], c[2], 255]);
            let size = tiny_skia::IntSize::from_wh(drawn.0, drawn.1).unwrap();
            let pixmap = tiny_skia::Pixmap::from_vec(rgba.collect(), size).unwrap();
            render::write_png(&path, &pixmap).unwrap();
            panic!(
                "{name}.svg and {name}.png: {e}; resvg's drawing: {}",
                path.display()
            );
        }
    }
    // The comparator's negatives: another figure of the same size, a block painted over.
    assert!(agree(&resvg_rgb(&svg("initial")), &png("final")).is_err());
    let mut block = png("final");
    for y in 20..80 {
        for x in 20..80 {
            let k = (y * block.0 as usize + x) * 3;
            block.2[k..k + 3].copy_from_slice(&[255, 0, 0]);
        }
    }
    assert!(agree(&resvg_rgb(&svg("final")), &block).is_err());
}

#[test]
fn a_sweep_plots_in_its_runs_figure_formats() {
    let dir = out_dir("sweep");
    let base = scenario_text(2, "frame_size = 64\nfigures = [\"svg\", \"pdf\"]");
    let mut sweep = String::from("[base]\n");
    // The base as an inline table: its own tables under [base.X].
    for line in base.lines() {
        match line.strip_prefix('[') {
            Some(rest) => sweep.push_str(&format!("[base.{rest}\n")),
            None => {
                sweep.push_str(line);
                sweep.push('\n');
            }
        }
    }
    sweep.push_str("[axes]\n\"vehicles.seed\" = [1, 2]\n\"vehicles.count\" = [6, 8]\n");
    let file = dir.join("sweep.toml");
    std::fs::write(&file, sweep).unwrap();
    let out = dir.join("out");
    let status = Command::new(env!("CARGO_BIN_EXE_covgrid"))
        .args(["sweep", "-q", "--out"])
        .arg(&out)
        .arg(&file)
        .output()
        .unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    let svg = std::fs::read_to_string(out.join("sweep.svg")).unwrap();
    let doc = roxmltree::Document::parse(&svg).expect("sweep.svg parses");
    let texts: Vec<&str> = doc
        .descendants()
        .filter(|n| n.has_tag_name("text"))
        .filter_map(|n| n.text())
        .collect();
    assert!(
        texts.iter().any(|t| t.starts_with("final cost")),
        "{texts:?}"
    );
    assert!(texts.contains(&"vehicles.count"), "{texts:?}");
    check_pdf(&std::fs::read(out.join("sweep.pdf")).unwrap(), true).unwrap();
    assert!(!out.join("sweep.png").exists(), "only the runs' formats");
}

#[test]
fn under_l1_the_cells_are_the_frames_pixels_not_bisector_polygons() {
    let dir = out_dir("l1");
    let text = scenario_text(1, "frame_size = 100\nfigures = [\"svg\"]")
        .replace("[control]", "[metric]\nnorm = \"l1\"\n[control]");
    run(&parse(&text), &dir);
    let svg = std::fs::read_to_string(dir.join("final.svg")).unwrap();
    assert!(svg_cells(&svg).is_empty(), "no bisector polygons under L1");
    let doc = roxmltree::Document::parse(&svg).unwrap();
    assert_eq!(
        doc.descendants()
            .filter(|n| n.has_tag_name("image"))
            .count(),
        1,
        "the cells as one image"
    );
    // The L2 run of the same scenario has its polygons.
    let l2 = out_dir("l1-as-l2");
    run(
        &parse(&scenario_text(1, "frame_size = 100\nfigures = [\"svg\"]")),
        &l2,
    );
    let l2_svg = std::fs::read_to_string(l2.join("final.svg")).unwrap();
    assert_eq!(svg_cells(&l2_svg).len(), 12);
}
