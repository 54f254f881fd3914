//! Crowded inputs for the assign stage on every backend: vehicles in a disc (tiles with
//! far more candidates than one round of the shader's workgroup list holds: 20,000 at
//! 128², and 100,000 at 1024², about 2 minutes on lavapipe on the development VM, so
//! ignored by default) and 1,000 vehicles at one point (a 1×1 bucket grid). Owners are checked
//! against a brute force (nearest by exact squared distance, ties to the lowest index) on
//! every cell or a sample, and the backends against each other on every cell. Each case
//! is evaluated twice more: once as it is (seeded from the previous owners) and once with
//! the vehicles renumbered and moved (previous owners that are stale seeds).

mod common;

use covgrid::backend::Backend;
use covgrid::grid::LatticePoint;

use common::{compare_owners, scenario};

/// The lattice pitch per cell.
const SUB: i32 = covgrid::grid::SUBCELL as i32;
const SQUARE: &str = "boundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]";

/// The brute-force owner (smallest squared distance, ties to the lowest index) of every
/// `step`-th cell of an all-inside grid of `width` columns and `cells` cells.
fn brute_force_sample(
    lattice: &[LatticePoint],
    width: usize,
    cells: usize,
    step: usize,
) -> Vec<(usize, u32)> {
    use rayon::prelude::*;
    (0..cells)
        .into_par_iter()
        .step_by(step)
        .map(|k| {
            let c = [
                covgrid::grid::Grid::centre_lattice((k % width) as u32) as i64,
                covgrid::grid::Grid::centre_lattice((k / width) as u32) as i64,
            ];
            let mut best = (i64::MAX, 0u32);
            for (v, p) in lattice.iter().enumerate() {
                let (dx, dy) = (p[0] as i64 - c[0], p[1] as i64 - c[1]);
                if dx * dx + dy * dy < best.0 {
                    best = (dx * dx + dy * dy, v as u32);
                }
            }
            (k, best.1)
        })
        .collect()
}

/// Evaluates `lattice`, again, then `moved`, on every backend: the owners equal the
/// brute force on its sample and the first backend's on every cell.
fn owners_are_exact(
    test: &str,
    s: &covgrid::scenario::Scenario,
    lattice: &[LatticePoint],
    moved: &[LatticePoint],
    step: usize,
) {
    let width = s.problem.grid.width as usize;
    let cells = s.problem.grid.cells();
    let expected = brute_force_sample(lattice, width, cells, step);
    let expected_moved = brute_force_sample(moved, width, cells, step);
    assert!(
        expected != expected_moved,
        "{test}: the moved vehicles must change the owners for the last step to mean anything"
    );
    let mut first: Vec<Vec<u32>> = Vec::new();
    common::on_every_backend(
        test,
        &s.problem,
        lattice.len(),
        |kind, b: &mut dyn Backend| {
            for (step, (points, sample)) in [
                (lattice, &expected),
                (lattice, &expected),
                (moved, &expected_moved),
            ]
            .into_iter()
            .enumerate()
            {
                b.evaluate(points).unwrap();
                let owners = b.owners().unwrap();
                for &(k, v) in sample.iter() {
                    assert_eq!(
                    owners[k], v,
                    "{test}, {kind:?}, evaluation {step}: cell ({}, {}) against the brute force",
                    k % width,
                    k / width
                );
                }
                if first.len() <= step {
                    first.push(owners);
                } else {
                    compare_owners(&owners, &first[step], width)
                        .unwrap_or_else(|e| panic!("{test}, {kind:?}, evaluation {step}: {e}"));
                }
            }
        },
    );
}

/// `n` vehicles uniformly in the disc of radius `radius` around (0.4, 0.55) of the unit
/// square at `resolution`, checked on every `step`-th cell against the brute force.
fn disc_case(test: &str, resolution: u32, n: usize, radius: f64, step: usize) {
    // The scenario's count is what the grid allows (a vehicle per inside cell); the
    // backends take any number of lattice points.
    let s = scenario(&format!(
        "[domain]\n{SQUARE}\n[grid]\nresolution = {resolution}\n[vehicles]\ncount = 16\n"
    ));
    let mut rng = covgrid::rng::SplitMix64::new(7);
    let lattice: Vec<LatticePoint> = (0..n)
        .map(|_| loop {
            let (x, y) = (2.0 * rng.next_f64() - 1.0, 2.0 * rng.next_f64() - 1.0);
            if x * x + y * y <= 1.0 {
                let p = glam::DVec2::new(0.4 + radius * x, 0.55 + radius * y);
                break s.problem.grid.snap(p);
            }
        })
        .collect();
    // More vehicles in one 8×8 tile than a round of the tile's candidate list holds (256).
    let tile = s.problem.grid.snap(glam::DVec2::new(0.4, 0.55));
    let side = 8 * SUB;
    let in_tile = lattice
        .iter()
        .filter(|p| (p[0] - tile[0]).abs() < side / 2 && (p[1] - tile[1]).abs() < side / 2)
        .count();
    assert!(in_tile > 512, "{in_tile} vehicles near the centre");
    // Renumbered (reversed) and moved by a few cells.
    let moved: Vec<LatticePoint> = lattice
        .iter()
        .rev()
        .map(|&[x, y]| [x + 3 * SUB + 5, y - 2 * SUB])
        .collect();
    owners_are_exact(test, &s, &lattice, &moved, step);
}

#[test]
fn twenty_thousand_in_a_disc_get_brute_force_owners() {
    // Every tile of the disc overflows one round of the shader's list: it gathers in
    // several rounds. Small enough for lavapipe (see ARCHITECTURE.md, Limits).
    disc_case("twenty_thousand_in_a_disc", 128, 20_000, 0.1, 1);
}

#[test]
#[ignore = "about 2 minutes on lavapipe on the shared 2-vCPU VM (112 s measured); run with --ignored"]
fn a_hundred_thousand_in_a_small_disc_get_brute_force_owners() {
    disc_case(
        "a_hundred_thousand_in_a_small_disc",
        1024,
        100_000,
        0.05,
        97,
    );
}

/// The CPU twin's work per tile for 100,000 vehicles in a disc of radius 0.05 at 1024²,
/// first without previous owners (the ring search and its walk), then seeded from them
/// after the vehicles moved: every lane of a shader tile scans each of its tile's
/// candidates and reads a share of its bucket lists, and lavapipe silently cuts an
/// invocation's loops after 65,535 iterations, so each tile must stay far below that.
/// The disc's tiles do need several rounds (the bound is not met by gathering little).
#[test]
fn the_tiles_of_a_dense_disc_gather_few_candidates() {
    use covgrid::buckets::Buckets;
    use covgrid::cpu::assign::assign_counted;
    let s = scenario(&format!(
        "[domain]\n{SQUARE}\n[grid]\nresolution = 1024\n[vehicles]\ncount = 100000\ninit = \"cluster\"\ncenter = [0.4, 0.55]\nradius = 0.05\nseed = 7\n"
    ));
    let grid = s.problem.grid;
    let lattice: Vec<LatticePoint> = s.positions.iter().map(|&p| grid.snap(p)).collect();
    let moved: Vec<LatticePoint> = lattice
        .iter()
        .rev()
        .map(|&[x, y]| [x + 3 * SUB + 5, y - 2 * SUB])
        .collect();
    let mut owners = vec![covgrid::shader_data::UNASSIGNED; grid.cells()];
    for (step, points) in [&lattice, &moved].into_iter().enumerate() {
        let buckets = Buckets::build(points);
        let params = s.problem.params(points.len() as u32);
        let work = assign_counted(&params, &mut owners, points, &buckets);
        assert_eq!(work.len(), grid.cells() / 64);
        let most = work.iter().map(|w| w.candidates + w.reads).max().unwrap();
        let rounds = work.iter().map(|w| w.rounds).max().unwrap();
        assert!(
            most < 8_192,
            "evaluation {step}: a tile gathered and read {most} vehicles"
        );
        assert!(rounds > 2, "evaluation {step}: at most {rounds} rounds");
    }
}

#[test]
fn a_thousand_at_one_point_get_brute_force_owners() {
    let s = scenario(&format!(
        "[domain]\n{SQUARE}\n[grid]\nresolution = 96\n[vehicles]\ncount = 1000\nseed = 3\n"
    ));
    let point = s.problem.grid.snap(glam::DVec2::new(0.3, 0.7));
    let lattice = vec![point; 1000];
    // Then 900 at another point (indices 100..1000) among 100 spread ones.
    let other = s.problem.grid.snap(glam::DVec2::new(0.62, 0.41));
    let moved: Vec<LatticePoint> = s
        .positions
        .iter()
        .enumerate()
        .map(|(v, &p)| {
            if v < 100 {
                s.problem.grid.snap(p)
            } else {
                other
            }
        })
        .collect();
    owners_are_exact("a_thousand_at_one_point", &s, &lattice, &moved, 1);
}
