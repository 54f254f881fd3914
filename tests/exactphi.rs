//! `[grid] quadrature = "exact"` with a density that is not uniform, under f = x²: the
//! walk of the Voronoi edges (`exact/edges.rs`, the cells one edge crosses in closed form)
//! against the per-cell path it replaces (`SplitPath::PerCell`, every special cell clipped
//! on its own), on random non-convex domains with holes, several densities and
//! resolutions, degenerate placements and a density that moves. The comparator is shown to
//! fail on a pair that differs, and the walk is shown to be the path taken.

mod common;

use covgrid::backend::Backend;
use covgrid::exact::{Exact, PathCounts, SplitPath};
use covgrid::fixed::{to_f64, QUANTITY_OF_SUM};
use covgrid::grid::{LatticePoint, SUBCELL};
use covgrid::problem::FixedCellSums;
use covgrid::rng::SplitMix64;
use covgrid::scenario::Scenario;

use common::exact::{
    degenerate_placements, exact_scenario, lattice, placed, placed_in, random_domain,
    SQUARE_WITH_HOLE, UNIT_SQUARE,
};

const GAUSSIANS: &str = "[density]\nkind = \"gaussian\"\ncomponents = [{ center = [0.3, 0.6], sigma = 0.15, weight = 2.0 }, { center = [0.7, 0.3], sigma = 0.25, weight = 1.0 }]\n";
const EXPRESSION: &str =
    "[density]\nkind = \"expression\"\nexpr = \"1.5 + sin(9 * x) * cos(7 * y) + x * y\"\n";
const EXPONENTIAL: &str = "[density]\nkind = \"exponential\"\ncenter = [0.45, 0.55]\nrate = 3.0\n";
/// A Gaussian that moves: re-evaluated at each time.
const MOVING: &str = "[density]\nkind = \"gaussian\"\ncomponents = [{ center = [0.4, 0.5], sigma = 0.2, weight = 1.0, velocity = [0.3, -0.2] }]\n";

/// The six sums of every vehicle as `f64` (cell units).
fn values(s: &Scenario, fixed: &[FixedCellSums]) -> Vec<[f64; 6]> {
    let bits = |k: usize| s.problem.scales[QUANTITY_OF_SUM[k]].fraction_bits;
    fixed
        .iter()
        .map(|f| std::array::from_fn(|k| to_f64(f.sums[k], bits(k))))
        .collect()
}

/// The centre rule's sums (the CPU backend) at time `t`, corrected by `path`, with the
/// path's counts.
fn corrected(
    s: &Scenario,
    l: &[LatticePoint],
    t: f64,
    path: SplitPath,
) -> (Vec<[f64; 6]>, PathCounts) {
    corrected_by(s, l, t, &Exact::with_path(&s.problem, path).unwrap())
}

/// The centre rule's sums at time `t` corrected by `exact`, with its counts.
fn corrected_by(
    s: &Scenario,
    l: &[LatticePoint],
    t: f64,
    exact: &Exact,
) -> (Vec<[f64; 6]>, PathCounts) {
    let mut cpu = covgrid::cpu::CpuBackend::new(&s.problem, l.len());
    cpu.set_time(t);
    let fixed = cpu.evaluate(l).unwrap();
    let out = exact.correct(&fixed, l, t).unwrap();
    (values(s, &out), exact.path_counts())
}

/// Every sum of every vehicle within `tol` of `want`, relative to the larger of its own
/// size and the mean size of that sum over the vehicles (first moments and gradients can
/// be near zero).
fn compare(got: &[[f64; 6]], want: &[[f64; 6]], tol: f64) -> Result<(), String> {
    let n = want.len() as f64;
    for k in 0..6 {
        let mean = want.iter().map(|w| w[k].abs()).sum::<f64>() / n;
        for (v, (g, w)) in got.iter().zip(want).enumerate() {
            // Written so that a NaN fails.
            let within = (g[k] - w[k]).abs() <= tol * w[k].abs().max(mean);
            if !within {
                return Err(format!("vehicle {v}, sum {k}: {} vs {}", g[k], w[k]));
            }
        }
    }
    Ok(())
}

/// The walk against the per-cell path at time `t`; the walk takes cells in closed form.
fn walk_matches_per_cell(s: &Scenario, l: &[LatticePoint], t: f64, what: &str) -> PathCounts {
    let (walk, counts) = corrected(s, l, t, SplitPath::Walk);
    let (cells, reference_counts) = corrected(s, l, t, SplitPath::PerCell);
    compare(&walk, &cells, 1e-12).unwrap_or_else(|e| panic!("{what}: {e}"));
    assert_eq!(reference_counts.clean, 0, "{what}");
    counts
}

#[test]
fn the_walk_matches_the_per_cell_path_on_random_domains() {
    let mut rng = SplitMix64::new(17);
    let mut clean = 0;
    for seed in 0..3u64 {
        let domain = random_domain(&mut rng);
        for (r, resolution) in [37u32, 64, 101, 160].into_iter().enumerate() {
            for (d, density) in [GAUSSIANS, EXPRESSION, EXPONENTIAL].into_iter().enumerate() {
                let n = [3, 12, 30, 60][(seed as usize + r + d) % 4];
                let s = exact_scenario(
                    &domain,
                    resolution,
                    &format!("count = {n}\nseed = {}", seed + 1),
                    density,
                );
                let what =
                    format!("seed {seed}, resolution {resolution}, density {d}, {n} vehicles");
                clean += walk_matches_per_cell(&s, &lattice(&s), 0.0, &what).clean;
            }
        }
    }
    assert!(clean > 1000, "{clean} clean cells in all");
}

#[test]
fn the_walk_matches_the_per_cell_path_for_a_moving_density() {
    let mut rng = SplitMix64::new(23);
    let domain = random_domain(&mut rng);
    let s = exact_scenario(&domain, 90, "count = 25\nseed = 5", MOVING);
    let l = lattice(&s);
    for t in [0.0, 0.35, 1.2] {
        let counts = walk_matches_per_cell(&s, &l, t, &format!("t = {t}"));
        assert!(counts.clean > 0, "{counts:?}");
    }
    // The density moved: the sums at two times differ (so the time reached φ).
    let (a, _) = corrected(&s, &l, 0.0, SplitPath::Walk);
    let (b, _) = corrected(&s, &l, 1.2, SplitPath::Walk);
    assert!(compare(&a, &b, 1e-6).is_err());
}

#[test]
fn degenerate_placements_match_the_per_cell_path() {
    for (what, points) in degenerate_placements() {
        for resolution in [16, 33] {
            let (s, l) = placed(what, &points, resolution, GAUSSIANS);
            walk_matches_per_cell(&s, &l, 0.0, &format!("{what}, {resolution}"));
        }
    }
    // The corner case is on the corner after snapping.
    let s = exact_scenario(
        SQUARE_WITH_HOLE,
        16,
        "positions = [[0.3125, 0.6875], [0.7, 0.3]]",
        "",
    );
    assert_eq!(lattice(&s)[0], [5 * SUBCELL as i32, 11 * SUBCELL as i32]);
}

#[test]
fn the_comparator_fails_on_a_wrong_pair() {
    let mut rng = SplitMix64::new(31);
    let domain = random_domain(&mut rng);
    let s = exact_scenario(&domain, 64, "count = 12\nseed = 3", GAUSSIANS);
    let l = lattice(&s);
    let (walk, _) = corrected(&s, &l, 0.0, SplitPath::Walk);
    let (cells, _) = corrected(&s, &l, 0.0, SplitPath::PerCell);
    compare(&walk, &cells, 1e-12).unwrap();
    // One vehicle moved by one lattice unit for the reference: caught.
    let mut moved = l.clone();
    moved[4][0] += 1;
    let (other, _) = corrected(&s, &moved, 0.0, SplitPath::PerCell);
    assert!(compare(&walk, &other, 1e-12).is_err());
    // The centre rule's sums: caught.
    let mut cpu = covgrid::cpu::CpuBackend::new(&s.problem, l.len());
    let centre = values(&s, &cpu.evaluate(&l).unwrap());
    assert!(compare(&centre, &cells, 1e-12).is_err());
    // One sum of one vehicle off by 1e-11 of its size: caught.
    let mut off = walk.clone();
    off[7][3] *= 1.0 + 1e-11;
    assert!(compare(&off, &cells, 1e-12).is_err());
    // A NaN is not within any tolerance.
    off[7][3] = f64::NAN;
    assert!(compare(&off, &cells, 1.0).is_err());
}

#[test]
fn the_walk_is_taken_for_a_density_that_is_not_uniform_under_the_squared_cost() {
    let square = "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n";
    let s = exact_scenario(square, 256, "count = 100\nseed = 2", GAUSSIANS);
    let l = lattice(&s);
    let counts = walk_matches_per_cell(&s, &l, 0.0, "256², 100 vehicles");
    // Nearly every split cell is clean: the per-cell path takes the cells at Voronoi
    // vertices (about two per vehicle, a few cells each). The square's edges run along
    // cell sides: no crossed cell has a partial domain part.
    assert!(
        counts.clean > 8 * counts.per_cell && counts.per_cell > 0,
        "{counts:?}"
    );
    // Another cost keeps the per-cell path.
    let other = exact_scenario(
        square,
        64,
        "count = 10\nseed = 2",
        &format!("{GAUSSIANS}[cost]\nkind = \"exponential\"\nscale = 0.1\n"),
    );
    let (_, counts) = corrected(&other, &lattice(&other), 0.0, SplitPath::Walk);
    assert_eq!(counts.clean, 0);
    assert!(counts.per_cell > 0);
}

#[test]
fn on_the_grid_a_uniform_density_gives_the_polygon_formulas() {
    // Both grid paths, forced for a uniform density, against the stage's per-vehicle
    // polygons (which tests/exact_geometry.rs holds to its own polygon reference): the
    // clean cells' closed form and the per-cell path each checked against the geometry
    // itself, not only against each other.
    let mut rng = SplitMix64::new(41);
    for seed in 0..3u64 {
        let domain = random_domain(&mut rng);
        for resolution in [29u32, 64, 127] {
            let n = [5, 20, 45][seed as usize];
            let s = exact_scenario(
                &domain,
                resolution,
                &format!("count = {n}\nseed = {seed}"),
                "",
            );
            let l = lattice(&s);
            let (polygons, _) = corrected_by(&s, &l, 0.0, &Exact::new(&s.problem).unwrap());
            for path in [SplitPath::Walk, SplitPath::PerCell] {
                let exact = Exact::on_the_grid(&s.problem, path).unwrap();
                let (got, counts) = corrected_by(&s, &l, 0.0, &exact);
                compare(&got, &polygons, 1e-9).unwrap_or_else(|e| {
                    panic!("seed {seed}, resolution {resolution}, {path:?}: {e}")
                });
                assert_eq!(counts.clean > 0, path == SplitPath::Walk, "{counts:?}");
            }
            // The centre rule alone is not the polygons' answer.
            let mut cpu = covgrid::cpu::CpuBackend::new(&s.problem, l.len());
            let centre = values(&s, &cpu.evaluate(&l).unwrap());
            assert!(compare(&centre, &polygons, 1e-9).is_err());
        }
    }
}

/// The per-vehicle polygons (Green's theorem over the rows' sums of φ) against the per-cell
/// path at time 0, within `tol`; returns the largest relative difference seen and the
/// edges walked once for both vehicles.
fn polygons_match_per_cell(s: &Scenario, l: &[LatticePoint], tol: f64, what: &str) -> (f64, usize) {
    let (polygons, counts) = corrected(s, l, 0.0, SplitPath::Polygons);
    let (cells, _) = corrected(s, l, 0.0, SplitPath::PerCell);
    compare(&polygons, &cells, tol).unwrap_or_else(|e| panic!("{what}: {e}"));
    assert_eq!(
        counts,
        PathCounts {
            polygons: covgrid::exact::split::alive(l)
                .iter()
                .filter(|&&a| a)
                .count(),
            shared: counts.shared,
            ..PathCounts::default()
        },
        "{what}"
    );
    let mut worst: f64 = 0.0;
    for k in 0..6 {
        let mean = cells.iter().map(|w| w[k].abs()).sum::<f64>() / cells.len() as f64;
        for (g, w) in polygons.iter().zip(&cells) {
            worst = worst.max((g[k] - w[k]).abs() / w[k].abs().max(mean));
        }
    }
    (worst, counts.shared)
}

#[test]
fn the_polygons_match_the_per_cell_path_on_random_domains() {
    let mut rng = SplitMix64::new(19);
    let mut worst: f64 = 0.0;
    let mut shared = 0;
    for seed in 0..3u64 {
        let domain = random_domain(&mut rng);
        for (r, resolution) in [37u32, 64, 101, 160].into_iter().enumerate() {
            for (d, density) in [GAUSSIANS, EXPRESSION, EXPONENTIAL].into_iter().enumerate() {
                let n = [3, 12, 30, 60][(seed as usize + r + d) % 4];
                let s = exact_scenario(
                    &domain,
                    resolution,
                    &format!("count = {n}\nseed = {}", seed + 1),
                    density,
                );
                let what =
                    format!("seed {seed}, resolution {resolution}, density {d}, {n} vehicles");
                let (difference, borrowed) = polygons_match_per_cell(&s, &lattice(&s), 1e-9, &what);
                worst = worst.max(difference);
                shared += borrowed;
            }
        }
    }
    eprintln!("largest relative difference {worst:e}, {shared} edges walked once for both");
    // The shared walk itself is what these cases compare, not only the lone polygons.
    assert!(shared > 100, "{shared} edges walked once for both");
}

#[test]
fn the_polygons_match_the_per_cell_path_in_degenerate_placements() {
    // With the hole every Voronoi cell meets a domain edge and is walked alone; on the
    // plain square (the grid's rectangle) every cell is kept and the ties meet the walk
    // of each edge once for both vehicles.
    let mut shared = 0;
    for domain in [SQUARE_WITH_HOLE, UNIT_SQUARE] {
        for (what, points) in degenerate_placements() {
            for resolution in [16, 33] {
                for density in [GAUSSIANS, EXPRESSION] {
                    let (s, l) = placed_in(domain, what, &points, resolution, density);
                    let what = format!("{what}, {resolution}, {domain:?}");
                    let (_, borrowed) = polygons_match_per_cell(&s, &l, 1e-11, &what);
                    if domain == UNIT_SQUARE {
                        shared += borrowed;
                    }
                }
            }
        }
    }
    assert!(
        shared > 0,
        "no edge walked once for both on the plain square"
    );
}

#[test]
fn the_polygons_comparison_fails_on_a_wrong_pair() {
    let mut rng = SplitMix64::new(37);
    let domain = random_domain(&mut rng);
    let s = exact_scenario(&domain, 71, "count = 15\nseed = 4", EXPRESSION);
    let l = lattice(&s);
    let (polygons, _) = corrected(&s, &l, 0.0, SplitPath::Polygons);
    let (cells, _) = corrected(&s, &l, 0.0, SplitPath::PerCell);
    compare(&polygons, &cells, 1e-11).unwrap();
    // A vehicle moved by one lattice unit for the reference: caught.
    let mut moved = l.clone();
    moved[2][1] += 1;
    let (other, _) = corrected(&s, &moved, 0.0, SplitPath::PerCell);
    assert!(compare(&polygons, &other, 1e-11).is_err());
    // Another density (the same domain and vehicles): caught.
    let g = exact_scenario(&domain, 71, "count = 15\nseed = 4", GAUSSIANS);
    let (gaussian, _) = corrected(&g, &l, 0.0, SplitPath::PerCell);
    assert!(compare(&polygons, &gaussian, 1e-6).is_err());
    // The centre rule: caught.
    let mut cpu = covgrid::cpu::CpuBackend::new(&s.problem, l.len());
    let centre = values(&s, &cpu.evaluate(&l).unwrap());
    assert!(compare(&centre, &cells, 1e-11).is_err());
}

#[test]
fn the_default_path_is_the_polygons_for_a_static_density_and_the_walk_for_a_moving_one() {
    let square = "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n";
    let s = exact_scenario(square, 128, "count = 50\nseed = 2", GAUSSIANS);
    let l = lattice(&s);
    let exact = Exact::new(&s.problem).unwrap();
    let (_, counts) = corrected_by(&s, &l, 0.0, &exact);
    // On the grid's rectangle every cell is kept for the shared walk: each of the about
    // 3n interior Voronoi edges is walked once, by one vehicle, and borrowed by the other.
    assert!(counts.shared > 50, "{counts:?}");
    assert_eq!(
        counts,
        PathCounts {
            polygons: 50,
            shared: counts.shared,
            ..PathCounts::default()
        }
    );
    // φ and its row sums: 4 + 1.5 bytes per cell.
    assert_eq!(exact.cell_bytes(), 128 * 128 * 4 + 128 * 8 * 24);
    let moving = exact_scenario(square, 64, "count = 10\nseed = 2", MOVING);
    let (_, counts) = corrected_by(
        &moving,
        &lattice(&moving),
        0.5,
        &Exact::new(&moving.problem).unwrap(),
    );
    assert!(counts.polygons == 0 && counts.clean > 0, "{counts:?}");
    // Another cost: the per-cell path.
    let other = exact_scenario(
        square,
        64,
        "count = 10\nseed = 2",
        &format!("{GAUSSIANS}[cost]\nkind = \"exponential\"\nscale = 0.1\n"),
    );
    let (_, counts) = corrected_by(
        &other,
        &lattice(&other),
        0.0,
        &Exact::new(&other.problem).unwrap(),
    );
    assert!(counts.polygons == 0 && counts.clean == 0 && counts.per_cell > 0);
}

#[test]
fn a_static_density_bad_inside_the_domain_is_an_error_and_outside_it_is_not() {
    // A triangle: cells beyond its hypotenuse lie outside the domain.
    let triangle = "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]\n";
    let vehicles = "positions = [[0.2, 0.2], [0.5, 0.1], [0.1, 0.6]]";
    // Negative only on cells wholly outside (centres beyond x + y = 1 + h): no error, and
    // the same sums as the per-cell path.
    let s = exact_scenario(
        triangle,
        64,
        vehicles,
        "[density]\nkind = \"expression\"\nexpr = \"1.02 - x - y\"\n",
    );
    polygons_match_per_cell(&s, &lattice(&s), 1e-11, "negative outside");
    // Negative on cells inside: the scenario is refused before any stage is made (the
    // stage's own check of the cells with area in the domain guards problems built
    // otherwise).
    let text = format!(
        "{triangle}[grid]\nresolution = 64\nquadrature = \"exact\"\n[vehicles]\n{vehicles}\n[density]\nkind = \"expression\"\nexpr = \"0.9 - x - y\"\n"
    );
    let e = covgrid::scenario::parse(&text, std::path::Path::new("q.toml")).unwrap_err();
    assert!(e.to_string().contains("negative"), "{e}");
    assert_eq!(e.exit_code(), 2);
}
