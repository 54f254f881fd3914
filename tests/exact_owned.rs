//! `[grid] quadrature = "exact"` on the per-vehicle paths (a uniform density, or a static
//! one under f = x²) runs no pass of the backend over the grid: the stage gives every
//! vehicle's sums and cell count itself (`Exact::alone`, `exact/owned.rs`) and the backend
//! evaluates only when its owner grid is asked for. Held, over Lloyd iterations on random
//! non-convex domains with holes, odd resolutions and degenerate placements, on every
//! backend: the cell counts and owners equal the centre rule's (the plain CPU backend's),
//! the sums equal the backend's pass corrected by the stage (`Exact::correct`, which the
//! stage ran before) bit for bit. The comparison is shown to catch a count off by one.

mod common;

use covgrid::backend::{cell_integrals, Backend};
use covgrid::cpu::CpuBackend;
use covgrid::exact::{Exact, ExactBackend};
use covgrid::grid::{LatticePoint, SUBCELL};
use covgrid::problem::FixedCellSums;
use covgrid::rng::SplitMix64;
use covgrid::scenario::Scenario;

use common::exact::{
    degenerate_placements, exact_scenario, lattice, placed, random_domain, SQUARE_WITH_HOLE,
};
use common::{backends, Kind};

const GAUSSIANS: &str = "[density]\nkind = \"gaussian\"\ncomponents = [{ center = [0.3, 0.6], sigma = 0.15, weight = 2.0 }, { center = [0.7, 0.3], sigma = 0.25, weight = 1.0 }]\n";

/// Each vehicle's cell count equal to the centre rule's; the first difference otherwise.
fn same_cells(got: &[FixedCellSums], want: &[FixedCellSums]) -> Result<(), String> {
    if got.len() != want.len() {
        return Err(format!("{} vehicles vs {}", got.len(), want.len()));
    }
    match got.iter().zip(want).position(|(g, w)| g.cells != w.cells) {
        None => Ok(()),
        Some(v) => Err(format!(
            "vehicle {v}: {} cells vs {}",
            got[v].cells, want[v].cells
        )),
    }
}

/// `iterations` Lloyd steps of `s` from `start` on every backend with the exact stage:
/// at each, the cells against the plain CPU backend's, the sums against the CPU's pass
/// corrected by the stage, and (every other step) the owners against the plain
/// backend's. Returns how many evaluations needed the backend's pass (0 where the stage
/// stood in for it every time), the most over the backends.
fn lloyd_matches_the_centre_rule(
    test: &str,
    s: &Scenario,
    start: &[LatticePoint],
    iterations: usize,
    what: &str,
) -> u64 {
    let problem = &s.problem;
    let stage = Exact::new(problem).unwrap();
    let mut most = 0;
    for (kind, inner) in backends(test, problem, start.len()) {
        let mut exact = ExactBackend::<dyn Backend>::new(inner, problem).unwrap();
        let mut plain = CpuBackend::new(problem, start.len());
        let mut reference = CpuBackend::new(problem, start.len());
        let mut at = start.to_vec();
        let mut owner_reads = 0;
        for step in 0..iterations {
            let what = format!("{what}, {kind:?}, step {step}");
            let got = exact.evaluate(&at).unwrap();
            let centre = plain.evaluate(&at).unwrap();
            same_cells(&got, &centre).unwrap_or_else(|e| panic!("{what}: {e}"));
            let before = stage
                .correct(&reference.evaluate(&at).unwrap(), &at, 0.0)
                .unwrap();
            assert_eq!(got, before, "{what}: the sums or counts differ");
            if step % 2 == 1 || kind == Kind::Gpu {
                assert_eq!(exact.owners().unwrap(), plain.owners().unwrap(), "{what}");
                owner_reads += 1;
            }
            // Lloyd: each vehicle to its centroid.
            let integrals = cell_integrals(&mut exact, problem, &at).unwrap();
            at = integrals
                .iter()
                .map(|c| problem.grid.snap(c.centroid))
                .collect();
        }
        // Each owner read took one pass; every other pass was a fallback.
        most = most.max(exact.inner_passes() - owner_reads);
    }
    most
}

#[test]
fn cells_and_owners_equal_the_centre_rule_over_lloyd_on_random_domains() {
    let test = "cells_and_owners_equal_the_centre_rule_over_lloyd_on_random_domains";
    let mut rng = SplitMix64::new(29);
    for seed in 0..3u64 {
        let domain = random_domain(&mut rng);
        for (r, resolution) in [37u32, 64, 101].into_iter().enumerate() {
            for (d, density) in ["", GAUSSIANS].into_iter().enumerate() {
                let n = [5, 17, 40][(seed as usize + r + d) % 3];
                let s = exact_scenario(
                    &domain,
                    resolution,
                    &format!("count = {n}\nseed = {}", seed + 1),
                    density,
                );
                let what =
                    format!("seed {seed}, resolution {resolution}, density {d}, {n} vehicles");
                let fallbacks = lloyd_matches_the_centre_rule(test, &s, &lattice(&s), 4, &what);
                assert_eq!(fallbacks, 0, "{what}: the backend's pass ran");
            }
        }
    }
}

#[test]
fn cells_and_owners_equal_the_centre_rule_in_degenerate_placements() {
    let test = "cells_and_owners_equal_the_centre_rule_in_degenerate_placements";
    for (what, points) in degenerate_placements() {
        for resolution in [16, 33] {
            for density in ["", GAUSSIANS] {
                let (s, l) = placed(what, &points, resolution, density);
                let what = format!("{what}, {resolution}");
                // The first evaluation at the placement itself, then Lloyd from it.
                let fallbacks = lloyd_matches_the_centre_rule(test, &s, &l, 3, &what);
                assert_eq!(fallbacks, 0, "{what}: the backend's pass ran");
            }
        }
    }
    // The ties are ties after snapping: four vehicles at one squared distance from the
    // centre of cell (10, 4), (10.5, 4.5)·h at 16².
    let h = 1.0 / 16.0;
    let (cx, cy) = (10.5 * h, 4.5 * h);
    let s = exact_scenario(
        SQUARE_WITH_HOLE,
        16,
        &format!(
            "positions = [[{:?}, {:?}], [{:?}, {:?}]]",
            cx + 1.5 * h,
            cy + h,
            cx - 1.5 * h,
            cy - h
        ),
        "",
    );
    let l = lattice(&s);
    let centre = [10 * SUBCELL + SUBCELL / 2, 4 * SUBCELL + SUBCELL / 2];
    let d2 = |p: LatticePoint| {
        let (dx, dy) = (i64::from(p[0]) - centre[0], i64::from(p[1]) - centre[1]);
        dx * dx + dy * dy
    };
    assert_eq!(d2(l[0]), d2(l[1]));
    assert_eq!(l[0][0] - l[1][0], 3 * SUBCELL as i32);
}

#[test]
fn outside_the_grid_the_backend_pass_runs_and_the_counts_stay_the_centre_rules() {
    // A vehicle outside the grid (a position the scenarios never give: they snap into
    // it): the backend's cells' range checks are needed, so its pass runs.
    let square = "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n";
    let s = exact_scenario(square, 24, "count = 6\nseed = 3", "");
    let mut l = lattice(&s);
    let inner = Box::new(CpuBackend::new(&s.problem, l.len()));
    let mut exact = ExactBackend::new(inner, &s.problem).unwrap();
    exact.evaluate(&l).unwrap();
    assert_eq!(exact.inner_passes(), 0);
    l[2] = [-3 * SUBCELL as i32, 5 * SUBCELL as i32];
    let got = exact.evaluate(&l).unwrap();
    assert_eq!(exact.inner_passes(), 1);
    let mut plain = CpuBackend::new(&s.problem, l.len());
    same_cells(&got, &plain.evaluate(&l).unwrap()).unwrap();
    assert!(Exact::new(&s.problem)
        .unwrap()
        .alone(&l, 0.0)
        .unwrap()
        .is_none());
}

#[test]
fn the_cell_comparison_catches_a_count_off_by_one() {
    let mut rng = SplitMix64::new(13);
    let domain = random_domain(&mut rng);
    let s = exact_scenario(&domain, 45, "count = 12\nseed = 2", GAUSSIANS);
    let l = lattice(&s);
    let got = Exact::new(&s.problem)
        .unwrap()
        .alone(&l, 0.0)
        .unwrap()
        .expect("the stage stands in for the pass");
    let mut plain = CpuBackend::new(&s.problem, l.len());
    let want = plain.evaluate(&l).unwrap();
    same_cells(&got, &want).unwrap();
    for (v, delta) in [(0usize, 1i64), (7, -1)] {
        let mut off = got.clone();
        off[v].cells = (i64::from(off[v].cells) + delta) as u32;
        assert!(same_cells(&off, &want).is_err(), "vehicle {v} {delta:+}");
    }
    // And the stage's own total check: the counts add up to the centres in the domain.
    let total: u64 = got.iter().map(|f| u64::from(f.cells)).sum();
    assert_eq!(total, s.problem.cells_inside());
}

#[test]
fn a_moving_density_keeps_the_backend_pass() {
    let square = "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n";
    let moving = "[density]\nkind = \"gaussian\"\ncomponents = [{ center = [0.4, 0.5], sigma = 0.2, weight = 1.0, velocity = [0.3, -0.2] }]\n";
    let s = exact_scenario(square, 30, "count = 8\nseed = 2", moving);
    let l = lattice(&s);
    assert!(Exact::new(&s.problem)
        .unwrap()
        .alone(&l, 0.0)
        .unwrap()
        .is_none());
    let inner = Box::new(CpuBackend::new(&s.problem, l.len()));
    let mut exact = ExactBackend::new(inner, &s.problem).unwrap();
    exact.evaluate(&l).unwrap();
    exact.owners().unwrap();
    assert_eq!(exact.inner_passes(), 1);
}
