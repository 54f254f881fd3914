//! The L1 and L∞ per-run sums from the density's moments (`cpu::runs`,
//! `Reduction::Moments`): taken for the squared cost over a static density (a silent
//! fallback to the blocks of cells fails here), the same owners as the reference and sums
//! within the cross-backend tolerance of the twin's and of the reference definitions, with
//! vehicles on cell centres, cell corners, row centre lines and the diagonals of cell
//! centres; the comparison fails on a pair that differs.

mod common;

use covgrid::backend::Backend;
use covgrid::cpu::runs::Reduction;
use covgrid::cpu::{CpuBackend, Strategy};
use covgrid::grid::{LatticePoint, SUBCELL};
use covgrid::rng::SplitMix64;
use covgrid::scenario::Scenario;
use glam::DVec2;

use common::{compare_owners, compare_sums, reference, scenario, sums_at};

const SQUARE: &str = "boundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]";
const HOLED: &str = "boundary = [[0.0, 0.0], [2.0, 0.0], [2.0, 0.5], [0.8, 0.6], [1.1, 1.2], [0.0, 1.3]]\nobstacles = [[[0.2, 0.2], [0.5, 0.2], [0.4, 0.5]], [[1.4, 0.1], [1.7, 0.1], [1.7, 0.35], [1.4, 0.35]]]";
const GAUSSIAN: &str = "kind = \"gaussian\"\ncomponents = [{ center = [0.3, 0.4], sigma = 0.25, weight = 2.0 }, { center = [0.8, 0.3], sigma = 0.1, weight = 0.5 }]";
const MOVING: &str = "kind = \"gaussian\"\ncomponents = [{ center = [0.3, 0.4], sigma = 0.25, weight = 2.0, velocity = [0.1, 0.0] }]";

fn case(domain: &str, density: &str, cost: &str, norm: &str, n: u32, resolution: u32) -> Scenario {
    scenario(&format!(
        "[domain]\n{domain}\n[grid]\nresolution = {resolution}\n[density]\n{density}\n[cost]\nkind = \"{cost}\"\n[metric]\nnorm = \"{norm}\"\n[vehicles]\ncount = {n}\nseed = {resolution}\n"
    ))
}

fn size(s: &Scenario) -> f64 {
    let g = &s.problem.grid;
    f64::from(g.width.max(g.height)) * g.cell_size
}

/// The scenario's vehicles snapped to the lattice, then moved as `layout` says: 0 where
/// they are, 1 onto cell centres (every cell centre of a vehicle's row and column then
/// lies at a whole number of cells from it, so the L∞ diagonals pass through cell
/// centres), 2 onto cell corners, 3 onto the centre line of a row (dy = 0 along it) at any
/// x, 4 a mix of all of these.
fn placed(s: &Scenario, layout: usize, rng: &mut SplitMix64) -> Vec<LatticePoint> {
    let sub = SUBCELL as i32;
    let cell = |x: i32| x - x % sub;
    s.positions
        .iter()
        .map(|&p| {
            let [x, y] = s.problem.grid.snap(p);
            let pick = if layout == 4 {
                (rng.next_u64() % 4) as usize
            } else {
                layout
            };
            match pick {
                1 => [cell(x) + sub / 2, cell(y) + sub / 2],
                2 => [cell(x), cell(y)],
                3 => [x, cell(y) + sub / 2],
                _ => [x, y],
            }
        })
        .collect()
}

/// How the CPU backend for `s` sums its runs, and the runs its first evaluation summed
/// from moments and in blocks of cells.
fn path_taken(s: &Scenario) -> (Reduction, (u64, u64)) {
    let mut cpu = CpuBackend::new(&s.problem, s.positions.len());
    let lattice: Vec<LatticePoint> = s
        .positions
        .iter()
        .map(|&p| s.problem.grid.snap(p))
        .collect();
    cpu.set_time(0.5);
    cpu.evaluate(&lattice).expect("evaluate");
    match cpu.strategy() {
        Strategy::Runs(runs) => (runs.reduction(), runs.summed()),
        _ => panic!("{} instead of the row walks", cpu.name()),
    }
}

#[test]
fn l1_and_linf_squared_over_a_static_density_take_the_moments() {
    for norm in ["l1", "linf"] {
        for domain in [SQUARE, HOLED] {
            for density in ["kind = \"uniform\"", GAUSSIAN] {
                let s = case(domain, density, "squared", norm, 40, 61);
                let (reduction, (moments, cells)) = path_taken(&s);
                assert_eq!(reduction, Reduction::Moments, "{norm}, {density}");
                // Every run from its moments: none fell back to the blocks of cells.
                assert!(
                    moments > 0 && cells == 0,
                    "{norm}: {moments} runs by moments, {cells} by cells"
                );
            }
            // Another cost, or a density that moves: the blocks of cells, every run.
            for (density, cost) in [(GAUSSIAN, "distance"), (MOVING, "squared")] {
                let s = case(domain, density, cost, norm, 40, 61);
                let (reduction, (moments, cells)) = path_taken(&s);
                assert_eq!(reduction, Reduction::Cells, "{norm}, {density}, {cost}");
                assert!(
                    moments == 0 && cells > 0,
                    "{norm}: {moments} by moments, {cells} by cells"
                );
            }
        }
    }
}

#[test]
fn moment_sums_match_the_twin_and_the_reference() {
    let mut rng = SplitMix64::new(19);
    let mut checked = 0;
    for norm in ["l1", "linf"] {
        for (k, (domain, density)) in [
            (SQUARE, GAUSSIAN),
            (HOLED, "kind = \"uniform\""),
            (HOLED, GAUSSIAN),
        ]
        .into_iter()
        .enumerate()
        {
            for layout in 0..5 {
                let (n, resolution) = ([1, 6, 30, 120, 45][layout], [40, 47, 53][k]);
                let s = case(domain, density, "squared", norm, n, resolution);
                let lattice = placed(&s, layout, &mut rng);
                let world: Vec<DVec2> = lattice
                    .iter()
                    .map(|&p| s.problem.grid.to_world(p))
                    .collect();
                let (owners, expected) = reference(&s.problem, &world);
                let mut cpu = CpuBackend::new(&s.problem, lattice.len());
                let mut twin = CpuBackend::twin(&s.problem);
                let got = sums_at(&s, &mut cpu, &lattice);
                let by_twin = sums_at(&s, &mut twin, &lattice);
                let what = format!("{norm}, case {k}, layout {layout}");
                let Strategy::Runs(runs) = cpu.strategy() else {
                    panic!("{what}: {}", cpu.name());
                };
                assert_eq!(runs.summed().1, 0, "{what}: a run fell back to the cells");
                let width = s.problem.grid.width as usize;
                compare_owners(&cpu.owners().unwrap(), &owners, width)
                    .unwrap_or_else(|e| panic!("{what}: owners: {e}"));
                compare_sums(&got, &by_twin, size(&s), 1e-5)
                    .unwrap_or_else(|e| panic!("{what}, against the twin: {e}"));
                compare_sums(&got, &expected, size(&s), 1e-5)
                    .unwrap_or_else(|e| panic!("{what}, against the reference: {e}"));
                // A wrong pair: the twin's sums with every vehicle an eighth of a cell to
                // the right.
                let shifted: Vec<LatticePoint> = lattice
                    .iter()
                    .map(|&[x, y]| [(x + SUBCELL as i32 / 8).min((width << 16) as i32), y])
                    .collect();
                let moved = sums_at(&s, &mut twin, &shifted);
                assert!(
                    compare_sums(&got, &moved, size(&s), 1e-5).is_err(),
                    "{what}: a shifted pair passed"
                );
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 30);
}
