//! The CPU fast path's reductions for a density that changes in time (issue 14): an
//! expression density under the squared cost sums every run from its moments
//! (`Reduction::TimedMoments`), and an expression cost is reduced in blocks of cells
//! gathered across each row's runs (`Reduction::TimedCells`). Each test counts the runs
//! and blocks that took each path (`FastPath::taken`), so a silent fallback to the blocks
//! of cells or to the value-by-value sums fails here, and proves the count sees such a
//! fallback where one must happen; the sums are compared with the twins' and the
//! reference's.

mod common;

use covgrid::backend::Backend;
use covgrid::cpu::spans::{FastPath, Reduction};
use covgrid::cpu::{CpuBackend, Strategy};
use covgrid::grid::LatticePoint;
use covgrid::scenario::Scenario;
use glam::DVec2;

use common::{compare_owners, compare_sums, reference_at, scenario, sums_at};

const SQUARE: &str = "boundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]";
/// A domain with an obstacle, so that some rows have cells outside between their ends.
const HOLED: &str = "boundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\nobstacles = [[[0.2, 0.2], [0.6, 0.25], [0.4, 0.7]]]";
const EXPRESSION: &str = "kind = \"expression\"\nexpr = \"1 + 0.5 * sin(t + 3 * x) * cos(2 * y)\"";
const MOVING: &str = "kind = \"gaussian\"\ncomponents = [{ center = [0.3, 0.4], sigma = 0.2, weight = 1.0, velocity = [0.05, 0.02] }]";
/// 1 at t = 0; negative near (0.53, 0.41) at t = 1.
const TURNS_NEGATIVE: &str =
    "kind = \"expression\"\nexpr = \"1 - 3 * t * exp(-((x - 0.53)^2 + (y - 0.41)^2) / 0.002)\"";

fn case(domain: &str, density: &str, cost: &str, vehicles: u32, resolution: u32) -> Scenario {
    scenario(&format!(
        "[domain]\n{domain}\n[grid]\nresolution = {resolution}\n[density]\n{density}\n[cost]\n{cost}\n[vehicles]\ncount = {vehicles}\nseed = 5\n"
    ))
}

fn lattice(s: &Scenario) -> Vec<LatticePoint> {
    s.positions
        .iter()
        .map(|&p| s.problem.grid.snap(p))
        .collect()
}

fn fast_path(cpu: &CpuBackend) -> &FastPath {
    match cpu.strategy() {
        Strategy::FastPath(fast) => fast,
        _ => panic!("not the fast path: {}", cpu.name()),
    }
}

/// At each time: the fast path's owners equal the reference's and its sums are within 1e-5
/// of the reference's and of the twins'; `check` sees the paths the runs took.
fn agrees_at_times(s: &Scenario, times: &[f64], check: impl Fn(f64, &FastPath)) {
    let lattice = lattice(s);
    let world: Vec<DVec2> = lattice
        .iter()
        .map(|&p| s.problem.grid.to_world(p))
        .collect();
    let mut cpu = CpuBackend::new(&s.problem, lattice.len());
    let mut twin = CpuBackend::twin(&s.problem);
    for &t in times {
        let (owners, expected) = reference_at(&s.problem, &world, t);
        cpu.set_time(t);
        twin.set_time(t);
        let got = sums_at(s, &mut cpu, &lattice);
        check(t, fast_path(&cpu));
        compare_owners(
            &cpu.owners().unwrap(),
            &owners,
            s.problem.grid.width as usize,
        )
        .unwrap_or_else(|e| panic!("t = {t}: owners: {e}"));
        compare_sums(&got, &expected, 1.0, 1e-5)
            .unwrap_or_else(|e| panic!("t = {t}, against the reference: {e}"));
        compare_sums(&got, &sums_at(s, &mut twin, &lattice), 1.0, 1e-5)
            .unwrap_or_else(|e| panic!("t = {t}, against the twins: {e}"));
    }
}

#[test]
fn the_expression_density_sums_every_run_from_its_moments() {
    // Widths that are not multiples of 64 (the density's blocks) or of 4 (the moments'
    // lanes); with and without cells outside inside the rows' extents.
    for (domain, resolution, vehicles) in [(SQUARE, 150, 40), (HOLED, 97, 13), (SQUARE, 64, 1)] {
        let s = case(
            domain,
            EXPRESSION,
            "kind = \"squared\"",
            vehicles,
            resolution,
        );
        let fast = CpuBackend::new(&s.problem, vehicles as usize);
        assert_eq!(fast_path(&fast).reduction(), Reduction::TimedMoments);
        agrees_at_times(&s, &[0.0, 0.7, 3.0, 40.0], |t, fast| {
            let taken = fast.taken();
            assert!(
                taken.moment_runs >= u64::from(resolution),
                "t = {t}: {taken:?}"
            );
            assert_eq!(taken.cell_runs, 0, "t = {t}: runs fell back: {taken:?}");
            assert_eq!(taken.exact_blocks, 0, "t = {t}: {taken:?}");
        });
    }
}

#[test]
fn rows_the_moments_cannot_vouch_for_are_counted() {
    // A density that turns negative at t = 1: the rows through that spot take the blocks
    // of cells, which find the bad cell; the count sees them (the negative of the test
    // above: a fallback there would fail it).
    let s = case(SQUARE, TURNS_NEGATIVE, "kind = \"squared\"", 9, 120);
    let lattice = lattice(&s);
    let mut cpu = CpuBackend::new(&s.problem, lattice.len());
    cpu.set_time(0.0);
    cpu.evaluate(&lattice).expect("fine at t = 0");
    let at_rest = fast_path(&cpu).taken();
    assert!(
        at_rest.moment_runs > 0 && at_rest.cell_runs == 0,
        "{at_rest:?}"
    );
    cpu.set_time(1.0);
    let error = cpu.evaluate(&lattice).unwrap_err();
    assert!(matches!(error, covgrid::Error::Density(_)), "{error}");
    let taken = fast_path(&cpu).taken();
    assert!(taken.cell_runs > 0, "{taken:?}");
    assert!(taken.exact_blocks > 0, "{taken:?}");
    assert!(
        taken.moment_runs > 0,
        "the other rows keep the moments: {taken:?}"
    );
}

#[test]
fn an_expression_cost_is_reduced_in_blocks_across_each_row() {
    let costs = [
        "kind = \"expression\"\nexpr = \"1 - exp(-x / 0.3)\"",
        "kind = \"expression\"\nexpr = \"x^3 + sqrt(x + 0.01) + abs(x - 0.2)\"",
        "kind = \"distance\"",
    ];
    for (k, cost) in costs.iter().enumerate() {
        for (domain, density, resolution, vehicles) in [
            (SQUARE, MOVING, 150, 40),
            (HOLED, MOVING, 97, 13),
            (HOLED, EXPRESSION, 70, 3),
        ] {
            let s = case(domain, density, cost, vehicles, resolution);
            let fast = CpuBackend::new(&s.problem, vehicles as usize);
            assert_eq!(fast_path(&fast).reduction(), Reduction::TimedCells);
            agrees_at_times(&s, &[0.0, 1.7], |t, fast| {
                let taken = fast.taken();
                assert!(
                    taken.cell_runs >= u64::from(resolution),
                    "{k}, t = {t}: {taken:?}"
                );
                assert_eq!(taken.moment_runs, 0, "{k}, t = {t}: {taken:?}");
                assert_eq!(taken.exact_blocks, 0, "{k}, t = {t}: {taken:?}");
            });
        }
    }
    // Negative: where the density turns negative, blocks take the exact path, and the
    // count sees them.
    let s = case(SQUARE, TURNS_NEGATIVE, costs[0], 9, 120);
    let lattice = lattice(&s);
    let mut cpu = CpuBackend::new(&s.problem, lattice.len());
    cpu.set_time(1.0);
    assert!(cpu.evaluate(&lattice).is_err());
    let taken = fast_path(&cpu).taken();
    assert!(taken.exact_blocks > 0 && taken.cell_runs > 0, "{taken:?}");
}
