//! The closed forms of REFERENCE.md, on every backend.
//!
//! Tolerances follow from the grid:
//! - k×k fixed points on an R×R grid with k | R: every cell value is a small multiple of a
//!   power of two in cell units and sums are exact, so `H_disc = (1/(6n))(1 − k²/R²)` holds
//!   to rounding of the final `f64` scaling: 1e-9 relative is a loose bound.
//! - Lloyd from a generic start ends on a discrete fixed point near the listed one: the
//!   discrete problem has fixed points wherever moving a vehicle by less than a cell changes
//!   no owner, so a vehicle may stop up to about a cell away. With displacement δ ≤ 1.5h,
//!   the parallel axis theorem bounds the cost excess by Σ M_i δ² = M·(1.5h)².
//! - Continuous values (disk, f = x) differ from the discrete ones by the midpoint rule's
//!   error and the cells cut by the boundary; each test states its bound.

mod common;

use covgrid::backend::Backend;
use covgrid::simulation::{simulate, RunResult};
use glam::DVec2;

use common::{on_every_backend, scenario, unit_square};

fn run(s: &covgrid::scenario::Scenario, backend: &mut dyn Backend) -> RunResult {
    simulate(s, backend, &mut ()).expect("run")
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

fn grid_positions(k: usize) -> Vec<[f64; 2]> {
    let c = |a: usize| (2 * a + 1) as f64 / (2 * k) as f64;
    (0..k * k).map(|m| [c(m % k), c(m / k)]).collect()
}

#[test]
fn k_by_k_grids_are_fixed_points_with_the_discrete_cost() {
    let r = 60u32;
    for k in 1..=6usize {
        let s = unit_square(r, &grid_positions(k), "");
        let n = (k * k) as f64;
        let expected = (1.0 / (6.0 * n)) * (1.0 - (k * k) as f64 / f64::from(r * r));
        on_every_backend(
            "k_by_k_grids_are_fixed_points",
            &s.problem,
            k * k,
            |kind, b| {
                let sums = common::sums_at_start(&s, b);
                let h: f64 = sums.iter().map(|v| v.cost).sum();
                assert!(
                    rel(h, expected) <= 1e-9,
                    "{kind:?} k={k}: H = {h}, expected {expected}"
                );
                for (v, p) in sums.iter().zip(&s.positions) {
                    assert!(
                        (v.centroid - *p).length() <= 1e-12,
                        "{kind:?} k={k}: not a fixed point"
                    );
                    assert!(
                        rel(v.mass, 1.0 / n) <= 1e-12,
                        "{kind:?} k={k}: mass {}",
                        v.mass
                    );
                }
            },
        );
    }
}

/// Discrete polar moment of an a×b block of cells of side h about its centre.
fn block_cost(cells_x: f64, cells_y: f64, h: f64) -> f64 {
    let moment = |m: f64| (m * m * m - m) / 12.0;
    h.powi(4) * (cells_y * moment(cells_x) + cells_x * moment(cells_y))
}

#[test]
fn lloyd_converges_to_the_listed_configurations() {
    let r = 60u32;
    let h = 1.0 / f64::from(r);
    let rf = f64::from(r);
    let control = "[control]\niterations = 400\ntolerance = 1e-12\n";
    // (start, expected end, discrete cost of the expected end)
    type Case = (Vec<[f64; 2]>, Vec<[f64; 2]>, f64);
    let cases: Vec<Case> = vec![
        (vec![[0.3, 0.6]], vec![[0.5, 0.5]], block_cost(rf, rf, h)),
        (
            vec![[0.45, 0.3], [0.55, 0.65]],
            vec![[0.5, 0.25], [0.5, 0.75]],
            2.0 * block_cost(rf, rf / 2.0, h),
        ),
        (
            vec![[0.2, 0.3], [0.7, 0.2], [0.35, 0.8], [0.8, 0.7]],
            vec![[0.25, 0.25], [0.75, 0.25], [0.25, 0.75], [0.75, 0.75]],
            4.0 * block_cost(rf / 2.0, rf / 2.0, h),
        ),
        (
            grid_positions(3)
                .iter()
                .enumerate()
                .map(|(m, p)| {
                    [
                        p[0] + 0.03 * ((m % 3) as f64 - 1.0),
                        p[1] - 0.02 * ((m / 2) % 2) as f64,
                    ]
                })
                .collect(),
            grid_positions(3),
            9.0 * block_cost(rf / 3.0, rf / 3.0, h),
        ),
    ];
    // Closed forms of the continuous problem, to tie the discrete values to REFERENCE.md.
    let continuous = [1.0 / 6.0, 5.0 / 48.0, 1.0 / 24.0, 1.0 / 54.0];
    for ((start, expected, cost), h_cont) in cases.into_iter().zip(continuous) {
        // The discrete cost differs from the continuous one by O(h²) (midpoint rule).
        assert!(
            rel(cost, h_cont) <= 10.0 * h * h * 4.0,
            "discrete form {cost} vs {h_cont}"
        );
        let s = unit_square(r, &start, control);
        on_every_backend(
            "lloyd_converges_to_the_listed_configurations",
            &s.problem,
            start.len(),
            |kind, b| {
                let result = run(&s, b);
                assert!(
                    result.converged,
                    "{kind:?} n={}: did not converge",
                    start.len()
                );
                let slack = 1.5 * h;
                let excess = result.final_cost - cost;
                assert!(
                    (-1e-12..=slack * slack).contains(&excess),
                    "{kind:?} n={}: H = {} vs {cost}",
                    start.len(),
                    result.final_cost
                );
                // n = 2 may split either way: compare up to the square's 90° symmetry.
                let matches = |swap: bool| {
                    expected.iter().all(|e| {
                        let e = if swap {
                            DVec2::new(e[1], e[0])
                        } else {
                            DVec2::from(*e)
                        };
                        result.positions.iter().any(|p| (*p - e).length() <= slack)
                    })
                };
                assert!(
                    matches(false) || matches(true),
                    "{kind:?}: ended at {:?}",
                    result.positions
                );
            },
        );
    }
}

#[test]
fn unit_disk_single_vehicle_cost_is_pi_over_two_within_the_grid_bound() {
    let r = 256u32;
    let sides = 2048;
    let boundary: Vec<String> = (0..sides)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / sides as f64;
            format!("[{:?}, {:?}]", a.cos(), a.sin())
        })
        .collect();
    let s = scenario(&format!(
        "[domain]\nboundary = [{}]\n[grid]\nresolution = {r}\n[vehicles]\npositions = [[0.0, 0.0]]\n",
        boundary.join(", ")
    ));
    let h = 2.0 / f64::from(r);
    // Bound: interior cells carry the midpoint-rule error h⁴/6 each (≤ π h²/6 in all), each
    // cell the boundary may cut (centre within h/√2 of the circle) at most h²·(1 + h)², and
    // the inscribed polygon misses π − area(polygon) of the disk where f ≤ 1.
    let grid = &s.problem.grid;
    let mut cut = 0u32;
    for j in 0..grid.height {
        for i in 0..grid.width {
            let d = grid.cell_centre(i, j).length();
            if (d - 1.0).abs() <= h / std::f64::consts::SQRT_2 {
                cut += 1;
            }
        }
    }
    let polygon_deficit =
        std::f64::consts::PI - covgrid::geometry::signed_area(&s.problem.boundary);
    let bound = std::f64::consts::PI * h * h / 6.0
        + f64::from(cut) * h * h * (1.0 + h).powi(2)
        + polygon_deficit;
    on_every_backend("unit_disk_single_vehicle", &s.problem, 1, |kind, b| {
        let cost = common::sums_at_start(&s, b)[0].cost;
        let err = (cost - std::f64::consts::FRAC_PI_2).abs();
        assert!(
            err <= bound,
            "{kind:?}: H = {cost}, error {err} over the bound {bound}"
        );
    });
}

#[test]
fn unit_square_distance_cost_matches_its_closed_form() {
    let r = 128u32;
    let s = unit_square(r, &[[0.5, 0.5]], "[cost]\nkind = \"distance\"\n");
    let exact = (2f64.sqrt() + (1.0 + 2f64.sqrt()).ln()) / 6.0;
    // Midpoint rule: error ≈ (h²/24)∫Δf = (h²/24)∫ 1/|q − p| = (h²/24)·4 ln(1 + √2)
    // ≈ 0.147 h² = 9e-6 at R = 128; 1e-4 relative leaves a margin of four.
    on_every_backend("unit_square_distance_cost", &s.problem, 1, |kind, b| {
        let cost = common::sums_at_start(&s, b)[0].cost;
        assert!(
            rel(cost, exact) <= 1e-4,
            "{kind:?}: H = {cost}, exact {exact}"
        );
    });
}

#[test]
fn thin_strip_converges_to_the_one_dimensional_optimum_at_the_predicted_rate() {
    let r = 4096u32;
    let n = 4usize;
    let delta = 1.0 / f64::from(r);
    let start: Vec<String> = (0..n)
        .map(|i| format!("[{:?}, {:?}]", 0.05 + 0.1 * i as f64, delta / 2.0))
        .collect();
    let s = scenario(&format!(
        "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, {delta:?}], [0.0, {delta:?}]]\n[grid]\nresolution = {r}\n[vehicles]\npositions = [{}]\n[control]\niterations = 1\ntolerance = 0.0\n",
        start.join(", ")
    ));
    assert_eq!(s.problem.grid.height, 1);
    let optimum: Vec<f64> = (1..=n)
        .map(|i| (2 * i - 1) as f64 / (2 * n) as f64)
        .collect();
    let expected_rate = (std::f64::consts::PI / (2 * n) as f64).cos().powi(2);
    on_every_backend("thin_strip_converges", &s.problem, n, |kind, b| {
        let mut s = s.clone();
        let mut errors = Vec::new();
        for _ in 0..400 {
            let result = run(&s, b);
            s.positions = result.positions.clone();
            let err = s
                .positions
                .iter()
                .zip(&optimum)
                .map(|(p, x)| (p.x - x).abs())
                .fold(0.0, f64::max);
            errors.push(err);
        }
        let h = s.problem.grid.cell_size;
        // Contraction measured while the error is far above the cell size.
        let window: Vec<f64> = errors
            .iter()
            .copied()
            .filter(|&e| e < 0.05 && e > 20.0 * h)
            .collect();
        assert!(
            window.len() >= 10,
            "{kind:?}: too few iterations in the window: {errors:?}"
        );
        let rate = (window[window.len() - 1] / window[0]).powf(1.0 / (window.len() - 1) as f64);
        assert!(
            (rate - expected_rate).abs() <= 0.05,
            "{kind:?}: rate {rate}, predicted {expected_rate}"
        );
        // The discrete optimum is within a cell of the continuous one.
        assert!(
            *errors.last().unwrap() <= h,
            "{kind:?}: final error {}",
            errors.last().unwrap()
        );
        let cost: f64 = common::sums_at_start(&s, b).iter().map(|v| v.cost).sum();
        let expected = delta / (12.0 * (n * n) as f64) * (1.0 - (n * n) as f64 / f64::from(r * r));
        // A vehicle a cell off the optimum adds at most M·h² (parallel axis), M = delta.
        assert!(
            (cost - expected).abs() <= delta * h * h,
            "{kind:?}: H = {cost}, expected {expected}"
        );
    });
}
