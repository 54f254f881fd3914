//! Backends against the reference definitions and against each other, on random inputs:
//! non-convex domains with obstacles, every density and cost kind (expressions, images and
//! time-varying densities included) under every norm, coincident vehicles and vehicles on
//! cell centres and cell edges. The comparators are proven to fail on pairs that differ.

mod common;

use covgrid::backend::{Backend, CellIntegrals};
use covgrid::cpu::CpuBackend;
use covgrid::grid::{LatticePoint, SUBCELL};
use covgrid::rng::SplitMix64;
use covgrid::scenario::Scenario;
use glam::DVec2;

use common::{
    compare_owners, compare_sums, gpu_backend, reference, reference_at, reference_owners, scenario,
    sums_at,
};

const DOMAINS: [&str; 3] = [
    "boundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]",
    "boundary = [[0.0, 0.0], [2.0, 0.0], [2.0, 0.5], [0.8, 0.6], [1.1, 1.2], [0.0, 1.3]]\nobstacles = [[[0.2, 0.2], [0.5, 0.2], [0.4, 0.5]], [[1.4, 0.1], [1.7, 0.1], [1.7, 0.35], [1.4, 0.35]]]",
    "boundary = [[-3.0, 5.0], [-1.0, 5.0], [-1.0, 6.0], [-2.0, 6.0], [-2.0, 7.0], [-3.0, 7.0]]\nobstacles = [[[-2.8, 6.2], [-2.2, 6.2], [-2.5, 6.8]]]",
];
/// Densities, with centres relative to the domain's lower-left corner (see `case`).
const DENSITIES: [&str; 3] = [
    "kind = \"uniform\"",
    "kind = \"gaussian\"\ncomponents = [{ center = [X0.3, Y0.4], sigma = 0.25, weight = 2.0 }, { center = [X1.5, Y0.3], sigma = 0.1, weight = 0.5 }]",
    "kind = \"exponential\"\ncenter = [X0.1, Y0.1]\nrate = 3.0",
];
/// Lower-left corner of each domain's bounding box.
const ORIGINS: [[f64; 2]; 3] = [[0.0, 0.0], [0.0, 0.0], [-3.0, 5.0]];
const COSTS: [&str; 4] = [
    "kind = \"squared\"",
    "kind = \"distance\"",
    "kind = \"exponential\"\nscale = 0.2",
    "kind = \"power\"\nexponent = 0.7",
];

/// `density` with every `X<v>` / `Y<v>` replaced by the origin's coordinate plus v.
fn place(density: &str, [x0, y0]: [f64; 2]) -> String {
    let mut density = density.to_string();
    for (tag, origin) in [("X", x0), ("Y", y0)] {
        while let Some(at) = density.find(tag) {
            let end = at
                + 1
                + density[at + 1..]
                    .find(|c: char| c != '.' && !c.is_ascii_digit())
                    .unwrap();
            let value: f64 = density[at + 1..end].parse().unwrap();
            density.replace_range(at..end, &format!("{:?}", origin + value));
        }
    }
    density
}

/// A random case: scenario `k` of a fixed sequence, with `n` random vehicles.
fn case(k: usize, n: u32, resolution: u32) -> Scenario {
    let density = place(DENSITIES[(k / 3) % 3], ORIGINS[k % 3]);
    scenario(&format!(
        "[domain]\n{}\n[grid]\nresolution = {resolution}\n[density]\n{}\n[cost]\n{}\n[vehicles]\ncount = {n}\nseed = {}\n",
        DOMAINS[k % 3],
        density,
        COSTS[(k / 9) % 4],
        k + 1
    ))
}

fn size(s: &Scenario) -> f64 {
    let g = &s.problem.grid;
    f64::from(g.width.max(g.height)) * g.cell_size
}

/// Lattice positions with the awkward cases mixed in: duplicates of other vehicles, and
/// vehicles exactly on cell centres and on cell edges and corners.
fn awkward(s: &Scenario, rng: &mut SplitMix64) -> Vec<LatticePoint> {
    let grid = &s.problem.grid;
    let mut lattice: Vec<LatticePoint> = s.positions.iter().map(|&p| grid.snap(p)).collect();
    let n = lattice.len();
    for k in 0..n {
        let pick = (rng.next_u64() % 4) as u8;
        let p = lattice[k];
        let cell = |x: i32| x - x % SUBCELL as i32;
        lattice[k] = match pick {
            0 if k > 0 => lattice[(rng.next_u64() % k as u64) as usize],
            1 => [
                cell(p[0]) + SUBCELL as i32 / 2,
                cell(p[1]) + SUBCELL as i32 / 2,
            ],
            2 => [cell(p[0]), p[1]],
            _ => [cell(p[0]), cell(p[1])],
        };
    }
    lattice
}

#[test]
fn every_backend_matches_the_reference_definitions() {
    let mut rng = SplitMix64::new(7);
    for k in 0..36 {
        let n = [1, 3, 17, 60][k % 4];
        let s = case(k, n, 48 + (k as u32 % 3) * 8);
        let lattice = awkward(&s, &mut rng);
        matches_reference("every_backend_matches_the_reference", k, &s, &lattice, 0.0);
    }
}

/// Case `k` at time `time` on every backend: exactly the reference's owners, and sums to
/// 1e-5 of its exact f64 ones (f32 cell values are within 16 ulps, a few more through an
/// expression's primitives).
fn matches_reference(test: &str, k: usize, s: &Scenario, lattice: &[LatticePoint], time: f64) {
    let world: Vec<DVec2> = lattice
        .iter()
        .map(|&p| s.problem.grid.to_world(p))
        .collect();
    let (owners, expected) = reference_at(&s.problem, &world, time);
    common::on_every_backend(test, &s.problem, lattice.len(), |kind, b| {
        b.set_time(time);
        let got = sums_at(s, b, lattice);
        compare_owners(&b.owners().unwrap(), &owners, s.problem.grid.width as usize)
            .unwrap_or_else(|e| panic!("{kind:?} case {k}: owners: {e}"));
        compare_sums(&got, &expected, size(s), 1e-5)
            .unwrap_or_else(|e| panic!("{kind:?} case {k}: {e}"));
    });
}

/// The owner grid a backend hands out is that of its latest evaluation, whether or not it
/// was asked for in between (the CPU fast path writes it only when asked).
#[test]
fn the_reference_owners_agree_with_the_crates_brute_force() {
    // The reference's inside test and nearest-vehicle search are its own; the crate's
    // rasterize and brute-force assign must give the same owners on every domain and norm
    // with awkward positions, and swapping two vehicles must show as a difference.
    use covgrid::cpu::{assign, rasterize};
    let mut rng = SplitMix64::new(11);
    for k in 0..9 {
        let norm = ["l2", "l1", "linf"][k / 3];
        let n = [3, 17, 60][k % 3];
        let s = scenario(&format!(
            "[domain]\n{}\n[grid]\nresolution = 40\n[metric]\nnorm = \"{norm}\"\n[vehicles]\ncount = {n}\nseed = {}\n",
            DOMAINS[k % 3],
            k + 1
        ));
        let lattice = awkward(&s, &mut rng);
        let p = &s.problem;
        let params = p.params(n);
        let mut owners = rasterize::rasterize(&params, &p.edges, &p.polygon_starts);
        assign::assign_brute_force(&params, &mut owners, &lattice);
        assert_eq!(reference_owners(p, &lattice), owners, "case {k} ({norm})");
        let mut swapped = lattice.clone();
        swapped.swap(0, 1);
        if swapped != lattice && owners.iter().any(|&o| o <= 1) {
            assert_ne!(reference_owners(p, &swapped), owners, "case {k} swapped");
        }
    }
}

#[test]
fn owners_follow_the_latest_evaluation() {
    let mut rng = SplitMix64::new(5);
    let s = case(0, 40, 64);
    let first = awkward(&s, &mut rng);
    let second: Vec<LatticePoint> = first.iter().rev().map(|&[x, y]| [y, x]).collect();
    let expected = |lattice: &[LatticePoint]| {
        let world: Vec<DVec2> = lattice
            .iter()
            .map(|&p| s.problem.grid.to_world(p))
            .collect();
        reference_at(&s.problem, &world, 0.0).0
    };
    let (owners_first, owners_second) = (expected(&first), expected(&second));
    assert!(
        compare_owners(&owners_first, &owners_second, 64).is_err(),
        "the two evaluations must differ in their owners for this test to mean anything"
    );
    common::on_every_backend(
        "owners_follow_the_latest_evaluation",
        &s.problem,
        40,
        |kind, b| {
            sums_at(&s, b, &first);
            sums_at(&s, b, &second);
            compare_owners(&b.owners().unwrap(), &owners_second, 64)
                .unwrap_or_else(|e| panic!("{kind:?}, not asked in between: {e}"));
            sums_at(&s, b, &first);
            compare_owners(&b.owners().unwrap(), &owners_first, 64)
                .unwrap_or_else(|e| panic!("{kind:?}, asked after each: {e}"));
            compare_owners(&b.owners().unwrap(), &owners_first, 64)
                .unwrap_or_else(|e| panic!("{kind:?}, asked twice: {e}"));
        },
    );
}

#[test]
fn gpu_equals_cpu_on_random_inputs() {
    let mut rng = SplitMix64::new(11);
    for k in 0..36 {
        let n = [2, 9, 150, 1000][k % 4];
        let s = case(k, n, 96 + (k as u32 % 4) * 40);
        let lattice = awkward(&s, &mut rng);
        let Some(mut gpu) =
            gpu_backend("gpu_equals_cpu_on_random_inputs", &s.problem, lattice.len())
        else {
            return;
        };
        gpu_matches_cpu(k, &s, &mut gpu, &lattice, 0.0);
    }
}

/// Case `k` at time `time`: the GPU rasterizes the same mask, assigns the same owners and
/// reduces the same sums (to 1e-6) as the CPU, bit-identically from run to run.
fn gpu_matches_cpu(
    k: usize,
    s: &Scenario,
    gpu: &mut dyn Backend,
    lattice: &[LatticePoint],
    time: f64,
) {
    let mut cpu = CpuBackend::twin(&s.problem);
    assert_eq!(
        gpu.cells_inside(),
        cpu.cells_inside(),
        "case {k}: rasterized masks differ"
    );
    gpu.set_time(time);
    cpu.set_time(time);
    let (g, c) = (sums_at(s, gpu, lattice), sums_at(s, &mut cpu, lattice));
    compare_owners(
        &gpu.owners().unwrap(),
        &cpu.owners().unwrap(),
        s.problem.grid.width as usize,
    )
    .unwrap_or_else(|e| panic!("case {k}: {e}"));
    compare_sums(&g, &c, size(s), 1e-6).unwrap_or_else(|e| panic!("case {k}: {e}"));
    // Bit-identical from run to run.
    let again = gpu.evaluate(lattice).unwrap();
    assert_eq!(
        again,
        gpu.evaluate(lattice).unwrap(),
        "case {k}: GPU not deterministic"
    );
}

#[test]
fn large_vehicle_counts_and_crowds_assign_exactly() {
    // Enough vehicles in one spot to overflow the GPU's per-tile candidate list, and a
    // thousand spread ones: both paths of assign.wgsl against the brute-force reference.
    let s = case(0, 2000, 160);
    let mut lattice: Vec<LatticePoint> = s
        .positions
        .iter()
        .map(|&p| s.problem.grid.snap(p))
        .collect();
    let crowd = lattice[0];
    for p in lattice.iter_mut().take(700) {
        *p = crowd;
    }
    let world: Vec<DVec2> = lattice
        .iter()
        .map(|&p| s.problem.grid.to_world(p))
        .collect();
    let (owners, _) = reference(&s.problem, &world);
    common::on_every_backend(
        "large_vehicle_counts_and_crowds",
        &s.problem,
        lattice.len(),
        |kind, b| {
            b.evaluate(&lattice).unwrap();
            compare_owners(&b.owners().unwrap(), &owners, s.problem.grid.width as usize)
                .unwrap_or_else(|e| panic!("{kind:?}: {e}"));
        },
    );
}

/// Densities beyond the built-in static kinds: static and time-varying expressions, an
/// image, moving Gaussians
/// (`IMAGE` stands for a generated PNG's path).
const VARIED_DENSITIES: [&str; 5] = [
    "kind = \"expression\"\nexpr = \"1.5 + sin(3 * (x - X0.0)) * cos(2 * (y - Y0.0)) + exp(-((x - X0.4)^2 + (y - Y0.5)^2) / 0.05)\"",
    "kind = \"expression\"\nexpr = \"2 + sin(4 * (x - X0.0) + t) * cos(3 * (y - Y0.0) - 2 * t) + 0.3 * abs(x - X0.5) ^ 1.5\"",
    "kind = \"image\"\npath = \"IMAGE\"\ngamma = 1.5",
    "kind = \"gaussian\"\ncomponents = [{ center = [X0.3, Y0.4], sigma = 0.25, weight = 2.0, velocity = [0.2, -0.1] }, { center = [X1.5, Y0.3], sigma = 0.1, weight = 0.5, velocity = [-0.3, 0.05] }]",
    "kind = \"image\"\npath = \"IMAGE\"\ninvert = true",
];
const NEW_COSTS: [&str; 4] = [
    "kind = \"expression\"\nexpr = \"x^2 + 0.5 * x^3\"",
    "kind = \"squared\"",
    "kind = \"expression\"\nexpr = \"1 - exp(-x / 0.3) + 0.1 * sqrt(x + 0.01) + 0.05 * max(x - 0.2, 0)^2\"",
    "kind = \"distance\"",
];
const NORMS: [&str; 3] = ["l2", "l1", "linf"];

/// Case `k` of the varied kinds (each density under each norm, costs and domains
/// cycling), its image written to `image`, and the time to evaluate it at.
fn varied_case(k: usize, n: u32, resolution: u32, image: &str) -> (Scenario, f64) {
    let (d, m) = (k % VARIED_DENSITIES.len(), k / VARIED_DENSITIES.len() % 3);
    let domain = (d + 2 * m) % 3;
    let path = common::write_gray16(image, 37, 23, |c, r| {
        0.6 + 0.35 * (f64::from(c) / 5.0).sin() * (f64::from(r) / 4.0).cos()
    });
    let density =
        place(VARIED_DENSITIES[d], ORIGINS[domain]).replace("IMAGE", &path.display().to_string());
    let s = scenario(&format!(
        "[domain]\n{}\n[grid]\nresolution = {resolution}\n[density]\n{density}\n[cost]\n{}\n[metric]\nnorm = \"{}\"\n[vehicles]\ncount = {n}\nseed = {}\n",
        DOMAINS[domain],
        NEW_COSTS[(d + m) % 4],
        NORMS[m],
        k + 3
    ));
    let time = if s.problem.density.is_static() {
        0.0
    } else {
        0.75
    };
    (s, time)
}

#[test]
fn varied_kinds_match_the_reference_definitions_on_every_backend() {
    let mut rng = SplitMix64::new(17);
    for k in 0..15 {
        let n = [1, 3, 17, 60][k % 4];
        let (s, time) = varied_case(k, n, 48 + (k as u32 % 3) * 8, "reference.png");
        let lattice = awkward(&s, &mut rng);
        matches_reference(
            "new_kinds_match_the_reference_definitions",
            k,
            &s,
            &lattice,
            time,
        );
    }
}

/// Every density and cost kind under L2 runs the CPU's fast path (row envelopes), with the
/// reduction its density and cost call for, and L1 and L∞ the twins' assignment with sums
/// per run (`cpu::runs`): a silent fallback to the twins fails here.
#[test]
fn every_l2_problem_takes_the_fast_path() {
    use covgrid::backend::Backend;
    use covgrid::cpu::spans::Reduction;
    use covgrid::cpu::Strategy;
    let path = common::write_gray16("fast-path.png", 37, 23, |c, r| {
        0.5 + 0.1 * f64::from(c % 5) + 0.05 * f64::from(r % 3)
    });
    let densities = DENSITIES.iter().chain(&VARIED_DENSITIES);
    for (d, density) in densities.enumerate() {
        for (c, cost) in COSTS.iter().chain(&NEW_COSTS).enumerate() {
            for norm in NORMS {
                let density =
                    place(density, ORIGINS[0]).replace("IMAGE", &path.display().to_string());
                let s = scenario(&format!(
                    "[domain]\n{}\n[grid]\nresolution = 24\n[density]\n{density}\n[cost]\n{cost}\n[metric]\nnorm = \"{norm}\"\n[vehicles]\ncount = 3\n",
                    DOMAINS[0]
                ));
                let cpu = CpuBackend::new(&s.problem, 3);
                let what = format!("density {d}, cost {c}, {norm}");
                match (norm, cpu.strategy()) {
                    ("l2", Strategy::FastPath(fast)) => {
                        let expected =
                            match (s.problem.density.is_static(), cost.contains("\"squared\"")) {
                                (true, true) => Reduction::Moments,
                                (true, false) => Reduction::StaticCells,
                                (false, true) => Reduction::TimedMoments,
                                (false, false) => Reduction::TimedCells,
                            };
                        assert_eq!(fast.reduction(), expected, "{what}");
                        assert_eq!(cpu.name(), "cpu (spans)", "{what}");
                    }
                    ("l1" | "linf", Strategy::Runs(_)) => assert_eq!(cpu.name(), "cpu (runs)"),
                    _ => panic!("{what}: {}", cpu.name()),
                }
            }
        }
    }
}

/// The time-varying densities under L2 (the fast path evaluating φ per cell at the
/// iteration's time) at several times, under the squared and the distance cost.
#[test]
fn time_varying_densities_match_the_reference_at_several_times() {
    let mut rng = SplitMix64::new(29);
    for k in [1, 3, 16, 18] {
        let (s, _) = varied_case(k, 17, 40 + k as u32 * 2, "several-times.png");
        assert!(!s.problem.density.is_static(), "case {k} must move");
        let lattice = awkward(&s, &mut rng);
        for time in [0.0, 0.4, 1.7, 6.0] {
            matches_reference(
                "time_varying_densities_match_the_reference_at_several_times",
                k,
                &s,
                &lattice,
                time,
            );
        }
    }
}

/// L1 and L∞ on the CPU's row walks (`cpu::norm_rows`), the twin and the GPU: random,
/// clustered, coincident and collinear vehicles, odd resolutions, every domain (two with
/// holes), every density and cost; twice per case, so that the second evaluation seeds
/// from the first one's owners. The walk must be the path taken: its scans are counted.
#[test]
fn l1_and_linf_row_walks_match_the_reference() {
    use covgrid::cpu::Strategy;
    let mut rng = SplitMix64::new(41);
    for k in 0..24 {
        let norm = ["l1", "linf"][k % 2];
        let domain = k / 2 % 3;
        let (n, resolution) = ([1, 7, 40, 250][k / 6 % 4], [33, 45, 57][k % 3]);
        let density = place(DENSITIES[k % 3], ORIGINS[domain]);
        let s = scenario(&format!(
            "[domain]\n{}\n[grid]\nresolution = {resolution}\n[density]\n{density}\n[cost]\n{}\n[metric]\nnorm = \"{norm}\"\n[vehicles]\ncount = {n}\nseed = {}\n",
            DOMAINS[domain],
            COSTS[k / 3 % 4],
            k + 5
        ));
        let mut lattice = awkward(&s, &mut rng);
        let first = lattice[0];
        let step = SUBCELL as i32;
        let grid = &s.problem.grid;
        let (w, h) = ((grid.width << 16) as i32, (grid.height << 16) as i32);
        for (v, p) in lattice.iter_mut().enumerate().skip(1) {
            let v = v as i32;
            match k % 4 {
                // Clustered within three cells of the first vehicle.
                1 => {
                    *p = [
                        first[0] + v * 7919 % (3 * step),
                        first[1] + v * 104_729 % (3 * step),
                    ]
                }
                // Collinear: along the first vehicle's row, column and diagonal.
                2 => {
                    *p = match v % 3 {
                        0 => [p[0], first[1]],
                        1 => [first[0], p[1]],
                        _ => [first[0] + v * step / 2, first[1] + v * step / 2],
                    }
                }
                // Half of them at two points.
                3 if v % 2 == 0 => *p = [first, lattice_point(&s, 0.5)][v as usize % 4 / 2],
                _ => {}
            }
            *p = [p[0].clamp(0, w), p[1].clamp(0, h)];
        }
        // The second evaluation: every vehicle a cell to the right (or at the edge).
        let moved: Vec<LatticePoint> = lattice
            .iter()
            .map(|&[x, y]| [(x + step).min(w), y])
            .collect();
        for (step, lattice) in [&lattice, &moved].into_iter().enumerate() {
            matches_reference("l1_and_linf_row_walks", k, &s, lattice, 0.0);
            let mut cpu = CpuBackend::new(&s.problem, lattice.len());
            cpu.evaluate(lattice).expect("evaluate");
            let Strategy::Runs(runs) = cpu.strategy() else {
                panic!("case {k}: {} instead of the row walks", cpu.name());
            };
            let cells = s.problem.grid.width * s.problem.grid.height;
            assert!(
                runs.scans() > 0 && runs.scans() <= u64::from(cells),
                "case {k} step {step}: {} scans for {cells} cells",
                runs.scans()
            );
        }
    }
}

/// The lattice point at fraction `t` of the way across the grid, on both axes.
fn lattice_point(s: &Scenario, t: f64) -> LatticePoint {
    let g = &s.problem.grid;
    let at = |cells: u32| (f64::from(cells << 16) * t) as i32;
    [at(g.width), at(g.height)]
}

#[test]
fn gpu_equals_cpu_for_the_varied_kinds() {
    let mut rng = SplitMix64::new(23);
    for k in 0..15 {
        let n = [2, 9, 150, 1000][k % 4];
        let (s, time) = varied_case(k, n, 96 + (k as u32 % 4) * 40, "gpu-cpu.png");
        let lattice = awkward(&s, &mut rng);
        let Some(mut gpu) = gpu_backend(
            "gpu_equals_cpu_for_the_varied_kinds",
            &s.problem,
            lattice.len(),
        ) else {
            return;
        };
        gpu_matches_cpu(k, &s, &mut gpu, &lattice, time);
    }
}

#[test]
fn norms_change_the_owners() {
    // The same vehicles own different cells under different norms (so the norm reaches
    // both assignments), and each backend agrees with the brute force for each.
    let owners_under = |norm: &str| {
        let s = scenario(&format!(
            "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n[grid]\nresolution = 64\n[metric]\nnorm = \"{norm}\"\n[vehicles]\npositions = [[0.2, 0.2], [0.7, 0.4], [0.4, 0.8]]\n"
        ));
        let lattice: Vec<LatticePoint> = s
            .positions
            .iter()
            .map(|&p| s.problem.grid.snap(p))
            .collect();
        let (owners, _) = reference(&s.problem, &s.positions);
        common::on_every_backend("norms_change_the_owners", &s.problem, 3, |kind, b| {
            b.evaluate(&lattice).unwrap();
            compare_owners(&b.owners().unwrap(), &owners, 64)
                .unwrap_or_else(|e| panic!("{kind:?} {norm}: {e}"));
        });
        owners
    };
    let (l2, l1, linf) = (owners_under("l2"), owners_under("l1"), owners_under("linf"));
    assert!(compare_owners(&l2, &l1, 64).is_err());
    assert!(compare_owners(&l2, &linf, 64).is_err());
    assert!(compare_owners(&l1, &linf, 64).is_err());
}

#[test]
fn comparators_fail_on_results_that_differ() {
    let s = case(4, 20, 64);
    let lattice: Vec<LatticePoint> = s
        .positions
        .iter()
        .map(|&p| s.problem.grid.snap(p))
        .collect();
    let mut cpu = CpuBackend::new(&s.problem, lattice.len());
    let base = sums_at(&s, &mut cpu, &lattice);
    let d = size(&s);
    assert!(compare_sums(&base, &base, d, 1e-6).is_ok());
    let perturbed: [fn(&mut CellIntegrals); 5] = [
        |v| v.mass *= 1.0 + 1e-5,
        |v| v.cost *= 1.0 - 1e-5,
        |v| v.centroid.x += 1e-4,
        |v| v.gradient.y += 1e-3 * v.gradient.length().max(1.0),
        |v| v.cells += 1,
    ];
    for (k, change) in perturbed.iter().enumerate() {
        let mut other = base.clone();
        change(&mut other[7]);
        assert!(
            compare_sums(&base, &other, d, 1e-6).is_err(),
            "sums comparator missed change {k}"
        );
    }
    let owners = cpu.owners().unwrap();
    let mut other = owners.clone();
    let inside = other.iter().position(|&o| o < 20).unwrap();
    other[inside] = (other[inside] + 1) % 20;
    assert!(compare_owners(&owners, &owners, s.problem.grid.width as usize).is_ok());
    assert!(compare_owners(&owners, &other, s.problem.grid.width as usize).is_err());
    // And the assignment itself, given a wrong pair of vehicles, is caught by the reference.
    let mut swapped = lattice.clone();
    swapped.swap(0, 1);
    let world: Vec<DVec2> = swapped
        .iter()
        .map(|&p| s.problem.grid.to_world(p))
        .collect();
    let (ref_owners, _) = reference(&s.problem, &world);
    assert!(compare_owners(&owners, &ref_owners, s.problem.grid.width as usize).is_err());
}

#[test]
fn cpu_results_do_not_depend_on_the_thread_count() {
    // The fast path (its moments and its blocks of cells, over a static and a moving
    // density) and the per-run sums under L1 and L∞, each on 1 and 2 threads.
    let moving = place(VARIED_DENSITIES[3], ORIGINS[1]);
    for (k, cost, norm, density) in [
        (3usize, "squared", "l2", "kind = \"uniform\""),
        (4, "distance", "l2", "kind = \"uniform\""),
        (5, "squared", "l2", moving.as_str()),
        (6, "distance", "l1", moving.as_str()),
        (7, "squared", "linf", "kind = \"uniform\""),
    ] {
        let s = scenario(&format!(
            "[domain]\n{}\n[grid]\nresolution = 200\n[density]\n{density}\n[cost]\nkind = \"{cost}\"\n[metric]\nnorm = \"{norm}\"\n[vehicles]\ncount = 300\nseed = {k}\n",
            DOMAINS[1]
        ));
        let lattice: Vec<LatticePoint> = s
            .positions
            .iter()
            .map(|&p| s.problem.grid.snap(p))
            .collect();
        let on = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut cpu = CpuBackend::new(&s.problem, lattice.len());
                cpu.set_time(0.8);
                (cpu.evaluate(&lattice).unwrap(), cpu.owners().unwrap())
            })
        };
        assert_eq!(on(1), on(2), "{cost}, {norm}: 1 thread against 2");
    }
}

/// Every cost kind (expression costs with their derived f' included) over the two densities
/// that change in time, under L2, at several times, on the domains with and without
/// obstacles: the CPU's batched reductions (`TimedMoments` for the squared cost,
/// `TimedCells` otherwise, checked) and every other backend against the reference.
#[test]
fn every_cost_over_a_moving_density_matches_the_reference_at_several_times() {
    use covgrid::cpu::spans::Reduction;
    use covgrid::cpu::Strategy;
    let mut rng = SplitMix64::new(41);
    let costs = COSTS.iter().chain(&NEW_COSTS).enumerate();
    for (c, cost) in costs {
        for (d, density) in [VARIED_DENSITIES[1], VARIED_DENSITIES[3]]
            .iter()
            .enumerate()
        {
            let k = 2 * c + d;
            let domain = k % 3;
            let s = scenario(&format!(
                "[domain]\n{}\n[grid]\nresolution = {}\n[density]\n{}\n[cost]\n{cost}\n[vehicles]\ncount = {}\nseed = {k}\n",
                DOMAINS[domain],
                40 + 4 * (k as u32 % 4),
                place(density, ORIGINS[domain]),
                [2, 7, 19][k % 3]
            ));
            let expected = if cost.contains("\"squared\"") {
                Reduction::TimedMoments
            } else {
                Reduction::TimedCells
            };
            match CpuBackend::new(&s.problem, s.positions.len()).strategy() {
                Strategy::FastPath(fast) => assert_eq!(fast.reduction(), expected, "case {k}"),
                _ => panic!("case {k}: not the fast path"),
            }
            let lattice = awkward(&s, &mut rng);
            for time in [0.0, 0.4, 1.7] {
                matches_reference(
                    "every_cost_over_a_moving_density_matches_the_reference",
                    k,
                    &s,
                    &lattice,
                    time,
                );
            }
        }
    }
}

/// A density that turns negative, or grows past what the sums can hold (so that φ·f
/// does), at t = 1 in the middle of a row: the fast path's block-wide checks find the same lowest cell as the
/// twins' cell-by-cell ones, and give the same error, under the squared cost (moments per
/// run) and the distance cost (blocks of cells), and under L∞ (`cpu::runs`), with and
/// without obstacles.
#[test]
fn a_cell_that_fails_in_a_block_is_the_one_the_twins_name() {
    let mut checked = 0;
    for density in [
        "1 - 3 * t * exp(-((x - X0.53)^2 + (y - Y0.41)^2) / 0.002)",
        "1 + t * 1e36 * exp(-((x - X0.61)^2 + (y - Y0.37)^2) / 0.002)",
    ] {
        for (cost, norm) in [("squared", "l2"), ("distance", "l2"), ("squared", "linf")] {
            for domain in [0, 1] {
                let s = scenario(&format!(
                    "[domain]\n{}\n[grid]\nresolution = 150\n[density]\nkind = \"expression\"\nexpr = \"{}\"\n[cost]\nkind = \"{cost}\"\n[metric]\nnorm = \"{norm}\"\n[vehicles]\ncount = 5\nseed = 3\n",
                    DOMAINS[domain],
                    place(density, ORIGINS[domain])
                ));
                let lattice: Vec<LatticePoint> = s
                    .positions
                    .iter()
                    .map(|&p| s.problem.grid.snap(p))
                    .collect();
                let mut fast = CpuBackend::new(&s.problem, lattice.len());
                let name = if norm == "l2" {
                    "cpu (spans)"
                } else {
                    "cpu (runs)"
                };
                assert_eq!(fast.name(), name);
                let mut twin = CpuBackend::twin(&s.problem);
                for b in [&mut fast as &mut dyn Backend, &mut twin] {
                    b.set_time(0.0);
                    b.evaluate(&lattice).expect("fine at t = 0");
                    b.set_time(1.0);
                }
                let (f, t) = (
                    fast.evaluate(&lattice).unwrap_err(),
                    twin.evaluate(&lattice).unwrap_err(),
                );
                assert_eq!(
                    f.to_string(),
                    t.to_string(),
                    "{density}, {cost}, {norm}, domain {domain}"
                );
                // Negative: a density error; too large: past the cost's sums first.
                let negative = density.starts_with("1 - ");
                assert!(
                    matches!(
                        (&f, negative),
                        (covgrid::Error::Density(_), true) | (covgrid::Error::Cost(_), false)
                    ),
                    "{f}"
                );
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 12);
}
