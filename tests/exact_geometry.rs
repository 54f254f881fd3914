//! `[grid] quadrature = "exact"` against an exact polygon reference written here (its own
//! half-plane clipping and shoelace moments, not the crate's geometry module): with a
//! uniform density and f = x², every vehicle's mass, centroid and cost are those of its
//! Voronoi cell clipped to the lattice-snapped domain, on every backend, at several
//! resolutions. Also closed forms, second-order convergence for a Gaussian density, and
//! degenerate placements. The comparator is shown to fail on the centre rule's sums.

mod common;

use covgrid::backend::{cell_integrals, BackendChoice, CellIntegrals};
use covgrid::exact::ExactBackend;
use covgrid::grid::{LatticePoint, SUBCELL};
use covgrid::problem::Quadrature;
use covgrid::rng::SplitMix64;
use covgrid::scenario::Scenario;

use common::exact::{exact_scenario, lattice, random_domain};
use common::{backends, scenario};

type P = [f64; 2];

fn sub(a: P, b: P) -> P {
    [a[0] - b[0], a[1] - b[1]]
}

/// The part of `poly` where `n · (x − a) ≤ 0`.
fn clip_half(poly: &[P], a: P, n: P) -> Vec<P> {
    let side = |x: P| n[0] * (x[0] - a[0]) + n[1] * (x[1] - a[1]);
    let mut out = Vec::new();
    for k in 0..poly.len() {
        let (p, q) = (poly[k], poly[(k + 1) % poly.len()]);
        let (sp, sq) = (side(p), side(q));
        if sp <= 0.0 {
            out.push(p);
        }
        if (sp < 0.0) != (sq < 0.0) && sp != 0.0 && sq != 0.0 {
            let t = sp / (sp - sq);
            out.push([p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])]);
        }
    }
    out
}

/// Area, ∫(q − o) and ∫|q − o|² of a counter-clockwise polygon (shoelace sums).
fn moments(poly: &[P], o: P) -> (f64, P, f64) {
    let (mut a, mut m, mut s) = (0.0, [0.0, 0.0], 0.0);
    for k in 0..poly.len() {
        let (p, q) = (sub(poly[k], o), sub(poly[(k + 1) % poly.len()], o));
        let c = p[0] * q[1] - q[0] * p[1];
        a += c / 2.0;
        m[0] += (p[0] + q[0]) * c / 6.0;
        m[1] += (p[1] + q[1]) * c / 6.0;
        s += (p[0] * p[0] + p[0] * q[0] + q[0] * q[0] + p[1] * p[1] + p[1] * q[1] + q[1] * q[1])
            * c
            / 12.0;
    }
    (a, m, s)
}

#[derive(Debug, Clone, Copy)]
struct Reference {
    mass: f64,
    centroid: P,
    cost: f64,
}

/// The problem's polygons on the lattice, in world coordinates, counter-clockwise.
fn polygons(s: &Scenario) -> Vec<Vec<P>> {
    let pr = &s.problem;
    (0..pr.polygon_starts.len() - 1)
        .map(|k| {
            let edges = &pr.edges[pr.polygon_starts[k] as usize..pr.polygon_starts[k + 1] as usize];
            let mut poly: Vec<P> = edges
                .iter()
                .map(|e| {
                    let w = pr.grid.to_world(e.a);
                    [w.x, w.y]
                })
                .collect();
            if moments(&poly, poly[0]).0 < 0.0 {
                poly.reverse();
            }
            poly
        })
        .collect()
}

/// Each vehicle's clipped Voronoi cell, uniform density, f = x²: the domain's polygons
/// clipped by the bisectors against every other vehicle (a vehicle that shares a lower
/// index's position owns nothing).
fn reference(s: &Scenario, lattice: &[LatticePoint]) -> Vec<Reference> {
    let polys = polygons(s);
    let world: Vec<P> = lattice
        .iter()
        .map(|&l| {
            let w = s.problem.grid.to_world(l);
            [w.x, w.y]
        })
        .collect();
    (0..lattice.len())
        .map(|v| {
            let p = world[v];
            if (0..v).any(|u| lattice[u] == lattice[v]) {
                return Reference {
                    mass: 0.0,
                    centroid: p,
                    cost: 0.0,
                };
            }
            let cell = |poly: &[P]| {
                let mut c = poly.to_vec();
                for (u, &q) in world.iter().enumerate() {
                    if u != v && lattice[u] != lattice[v] {
                        c = clip_half(&c, [(p[0] + q[0]) / 2.0, (p[1] + q[1]) / 2.0], sub(q, p));
                    }
                }
                moments(&c, p)
            };
            let (mut a, mut m, mut c) = cell(&polys[0]);
            for hole in &polys[1..] {
                let (ha, hm, hc) = cell(hole);
                a -= ha;
                m = sub(m, hm);
                c -= hc;
            }
            Reference {
                mass: a,
                centroid: if a > 0.0 {
                    [p[0] + m[0] / a, p[1] + m[1] / a]
                } else {
                    p
                },
                cost: c,
            }
        })
        .collect()
}

/// Every vehicle's mass, centroid and cost within `tol` of the reference: relative to its
/// own value, or to the mean over the vehicles for small ones; centroids relative to the
/// domain's size.
fn compare(got: &[CellIntegrals], want: &[Reference], size: f64, tol: f64) -> Result<(), String> {
    let n = want.len() as f64;
    let mean_mass = want.iter().map(|r| r.mass).sum::<f64>() / n;
    let mean_cost = want.iter().map(|r| r.cost).sum::<f64>() / n;
    for (v, (g, w)) in got.iter().zip(want).enumerate() {
        if (g.mass - w.mass).abs() > tol * w.mass.max(mean_mass) {
            return Err(format!("vehicle {v}: mass {} vs {}", g.mass, w.mass));
        }
        if (g.cost - w.cost).abs() > tol * w.cost.max(mean_cost) {
            return Err(format!("vehicle {v}: cost {} vs {}", g.cost, w.cost));
        }
        let d = ((g.centroid.x - w.centroid[0]).powi(2) + (g.centroid.y - w.centroid[1]).powi(2))
            .sqrt();
        if w.mass > 0.0 && d > tol * size {
            return Err(format!(
                "vehicle {v}: centroid {:?} vs {:?}",
                g.centroid, w.centroid
            ));
        }
    }
    Ok(())
}

fn size(s: &Scenario) -> f64 {
    let g = &s.problem.grid;
    f64::from(g.width.max(g.height)) * g.cell_size
}

/// `s` at `lattice` on every backend with the exact stage, each against the reference; with
/// a uniform density and f = x² the stage computes every cell itself, so the backends'
/// sums are the same bits.
fn check_every_backend(test: &str, s: &Scenario, lattice: &[LatticePoint], what: &str) {
    let want = reference(s, lattice);
    let mut first: Option<Vec<covgrid::backend::FixedCellSums>> = None;
    for (kind, inner) in backends(test, &s.problem, lattice.len()) {
        let mut b = ExactBackend::new(inner, &s.problem).unwrap();
        let got = cell_integrals(&mut b, &s.problem, lattice).unwrap();
        compare(&got, &want, size(s), 1e-9).unwrap_or_else(|e| panic!("{what}, {kind:?}: {e}"));
        let fixed = covgrid::backend::Backend::evaluate(&mut b, lattice).unwrap();
        match &first {
            None => first = Some(fixed),
            Some(f) => assert_eq!(f, &fixed, "{what}, {kind:?}: sums differ from the CPU's"),
        }
    }
}

#[test]
fn random_domains_match_the_polygon_reference_on_every_backend() {
    let mut rng = SplitMix64::new(5);
    for seed in 0..4u64 {
        let domain = random_domain(&mut rng);
        for resolution in [37, 64, 101] {
            let n = [3, 12, 30][(seed as usize + resolution as usize) % 3];
            let s = exact_scenario(
                &domain,
                resolution,
                &format!("count = {n}\nseed = {}", seed + 1),
                "",
            );
            check_every_backend(
                "random_domains_match_the_polygon_reference_on_every_backend",
                &s,
                &lattice(&s),
                &format!("seed {seed}, resolution {resolution}, {n} vehicles"),
            );
        }
    }
}

#[test]
fn the_comparator_fails_on_the_centre_rule_and_on_a_wrong_reference() {
    let mut rng = SplitMix64::new(9);
    let domain = random_domain(&mut rng);
    let s = exact_scenario(&domain, 64, "count = 12\nseed = 3", "");
    let l = lattice(&s);
    let want = reference(&s, &l);
    let mut centre = covgrid::cpu::CpuBackend::new(&s.problem, l.len());
    let got = cell_integrals(&mut centre, &s.problem, &l).unwrap();
    assert!(compare(&got, &want, size(&s), 1e-9).is_err());
    let mut exact = ExactBackend::new(Box::new(centre), &s.problem).unwrap();
    let got = cell_integrals(&mut exact, &s.problem, &l).unwrap();
    compare(&got, &want, size(&s), 1e-9).unwrap();
    // One vehicle moved by one lattice unit in the reference: caught.
    let mut moved = l.clone();
    moved[0][0] += 1;
    assert!(compare(&got, &reference(&s, &moved), size(&s), 1e-9).is_err());
}

#[test]
fn the_unit_square_in_blocks_has_cost_one_sixth_of_n() {
    let square = "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n";
    for k in [1u32, 2, 3] {
        for resolution in [7, 16, 33] {
            let positions: Vec<String> = (0..k * k)
                .map(|m| {
                    let (x, y) = (m % k, m / k);
                    format!(
                        "[{:?}, {:?}]",
                        (f64::from(x) + 0.5) / f64::from(k),
                        (f64::from(y) + 0.5) / f64::from(k)
                    )
                })
                .collect();
            let s = exact_scenario(
                square,
                resolution,
                &format!("positions = [{}]", positions.join(", ")),
                "",
            );
            let l = lattice(&s);
            for (kind, inner) in backends("the_unit_square_in_blocks", &s.problem, l.len()) {
                let mut b = ExactBackend::new(inner, &s.problem).unwrap();
                let got = cell_integrals(&mut b, &s.problem, &l).unwrap();
                let total: f64 = got.iter().map(|c| c.cost).sum();
                // Block centres snap to the lattice; the reference holds them exactly, and
                // H = 1/(6 k²) when they are exactly at the centres.
                let want: f64 = reference(&s, &l).iter().map(|r| r.cost).sum();
                assert!(
                    (total - want).abs() <= 1e-9 * want,
                    "k {k}, {resolution}, {kind:?}: {total} vs {want}"
                );
                let n = f64::from(k * k);
                assert!(
                    (total - 1.0 / (6.0 * n)).abs() <= 1e-6 / n,
                    "k {k}, {resolution}, {kind:?}: {total} vs 1/(6n) = {}",
                    1.0 / (6.0 * n)
                );
            }
        }
    }
}

#[test]
fn the_unit_square_with_one_and_four_vehicles_on_the_lattice_is_exact() {
    // Resolutions where the block centres are lattice points: H = 1/6 and 1/24 to 1e-12.
    let square = "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n";
    for (positions, n) in [
        ("[[0.5, 0.5]]", 1.0),
        (
            "[[0.25, 0.25], [0.75, 0.25], [0.25, 0.75], [0.75, 0.75]]",
            4.0,
        ),
    ] {
        for resolution in [8, 13, 64] {
            let s = exact_scenario(square, resolution, &format!("positions = {positions}"), "");
            let l = lattice(&s);
            for (kind, inner) in backends("unit_square_exact", &s.problem, l.len()) {
                let mut b = ExactBackend::new(inner, &s.problem).unwrap();
                let got = cell_integrals(&mut b, &s.problem, &l).unwrap();
                let total: f64 = got.iter().map(|c| c.cost).sum();
                let want = 1.0 / (6.0 * n);
                let snapped = l
                    .iter()
                    .zip(&s.positions)
                    .all(|(&q, p)| s.problem.grid.to_world(q) == *p);
                assert!(
                    snapped,
                    "{resolution}: the block centres are lattice points"
                );
                assert!(
                    (total - want).abs() <= 1e-12 * want,
                    "n {n}, {resolution}, {kind:?}: {total} vs {want}"
                );
            }
        }
    }
}

/// The Gaussian case at `resolution`.
fn gaussian(resolution: u32) -> Scenario {
    exact_scenario(
        "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\nobstacles = [[[0.6, 0.6], [0.8, 0.62], [0.7, 0.8]]]\n",
        resolution,
        "positions = [[0.2, 0.3], [0.7, 0.2], [0.35, 0.8], [0.55, 0.45], [0.9, 0.9]]",
        "[density]\nkind = \"gaussian\"\ncomponents = [{ center = [0.4, 0.5], sigma = 0.2, weight = 1.0 }]\n",
    )
}

/// Total cost of the Gaussian case at `resolution` (CPU backend, exact cells).
fn gaussian_cost(resolution: u32) -> f64 {
    let s = gaussian(resolution);
    let l = lattice(&s);
    let mut b = ExactBackend::new(
        Box::new(covgrid::cpu::CpuBackend::new(&s.problem, l.len())),
        &s.problem,
    )
    .unwrap();
    let got = cell_integrals(&mut b, &s.problem, &l).unwrap();
    got.iter().map(|c| c.cost).sum()
}

#[test]
fn a_gaussian_density_converges_at_second_order() {
    let fine = gaussian_cost(1024);
    let errors: Vec<f64> = [32, 64, 128]
        .iter()
        .map(|&r| (gaussian_cost(r) - fine).abs())
        .collect();
    for w in errors.windows(2) {
        assert!(
            w[0] >= 3.5 * w[1],
            "errors {errors:?}: not falling 3.5× per halving"
        );
    }
    // The corrected sums agree across backends (each rounds its own centre-rule values).
    let s = gaussian(64);
    let l = lattice(&s);
    let mut costs = Vec::new();
    for (kind, inner) in backends("a_gaussian_density_converges", &s.problem, l.len()) {
        let mut b = ExactBackend::new(inner, &s.problem).unwrap();
        let got = cell_integrals(&mut b, &s.problem, &l).unwrap();
        costs.push((kind, got.iter().map(|c| c.cost).sum::<f64>()));
    }
    for &(kind, c) in &costs[1..] {
        assert!(
            (c - costs[0].1).abs() <= 1e-6 * c,
            "{kind:?}: {c} vs {}",
            costs[0].1
        );
    }
}

#[test]
fn degenerate_placements_match_the_reference() {
    let h = 1.0 / 16.0;
    let square = "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\nobstacles = [[[0.25, 0.25], [0.5, 0.25], [0.5, 0.5], [0.25, 0.5]]]\n";
    let cases: [(&str, Vec<P>); 5] = [
        // On a cell corner.
        (
            "a vehicle on a cell corner",
            vec![[5.0 * h, 11.0 * h], [0.7, 0.3]],
        ),
        // Two in one cell.
        (
            "two vehicles in one cell",
            vec![
                [0.7 + 0.01, 0.7 + 0.02],
                [0.7 + 0.03, 0.7 + 0.04],
                [0.1, 0.1],
            ],
        ),
        // Three regions meeting inside one cell: a circumcentre at (0.72, 0.72).
        (
            "three regions in one cell",
            vec![
                [0.72 - 0.2, 0.72],
                [0.72 + 0.1, 0.72 + 0.1732],
                [0.72 + 0.1, 0.72 - 0.1732],
            ],
        ),
        // Coincident vehicles: the second owns nothing.
        (
            "coincident vehicles",
            vec![[0.8, 0.2], [0.2, 0.8], [0.8, 0.2]],
        ),
        // Bisector along a cell side: x = 0.75 = 12 h.
        (
            "a bisector along a cell side",
            vec![[0.75 - 2.0 * h, 0.8], [0.75 + 2.0 * h, 0.8]],
        ),
    ];
    for (what, points) in cases {
        let list: Vec<String> = points
            .iter()
            .map(|p| format!("[{:?}, {:?}]", p[0], p[1]))
            .collect();
        // 16 cells: the obstacle's edges run along cell sides.
        let s = exact_scenario(
            square,
            16,
            &format!("positions = [{}]", list.join(", ")),
            "",
        );
        let l = lattice(&s);
        check_every_backend("degenerate_placements_match_the_reference", &s, &l, what);
    }
    // A vehicle on a cell corner after snapping, checked on the lattice.
    let s = exact_scenario(square, 16, "positions = [[0.3125, 0.6875], [0.7, 0.3]]", "");
    assert_eq!(lattice(&s)[0], [5 * SUBCELL as i32, 11 * SUBCELL as i32]);
}

#[test]
fn exact_quadrature_is_refused_under_another_norm() {
    let text = "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n[grid]\nquadrature = \"exact\"\n[metric]\nnorm = \"l1\"\n[vehicles]\ncount = 3\n";
    let e = covgrid::scenario::parse(text, std::path::Path::new("q.toml")).unwrap_err();
    let m = e.to_string();
    assert!(m.contains("grid.quadrature") && m.contains("l2"), "{m}");
    assert_eq!(e.exit_code(), 2);
}

#[test]
fn the_sums_do_not_depend_on_the_thread_count() {
    let mut rng = SplitMix64::new(21);
    let domain = random_domain(&mut rng);
    // A Gaussian density (the special cells' corrections) and a uniform one (the
    // per-vehicle polygons).
    for density in [
        "[density]\nkind = \"gaussian\"\ncomponents = [{ center = [0.4, 0.5], sigma = 0.2, weight = 1.0 }]\n",
        "",
    ] {
        let s = exact_scenario(&domain, 90, "count = 40\nseed = 7", density);
        same_sums_for_any_thread_count(&s);
    }
}

fn same_sums_for_any_thread_count(s: &Scenario) {
    let l = lattice(s);
    let sums = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let inner = Box::new(covgrid::cpu::CpuBackend::new(&s.problem, l.len()));
            let mut b = ExactBackend::new(inner, &s.problem).unwrap();
            covgrid::backend::Backend::evaluate(&mut b, &l).unwrap()
        })
    };
    let one = sums(1);
    assert_eq!(one, sums(2));
    assert_eq!(one, sums(3));
}

#[test]
fn create_wraps_the_backend_only_for_exact_quadrature() {
    let square = "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n";
    let exact = exact_scenario(square, 20, "count = 5\nseed = 2", "");
    let centre = scenario(&format!(
        "{square}[grid]\nresolution = 20\n[vehicles]\ncount = 5\nseed = 2\n"
    ));
    assert_eq!(exact.file.grid.quadrature, Quadrature::Exact);
    assert_eq!(centre.problem.quadrature, Quadrature::Centre);
    let l = lattice(&exact);
    let (mut b, _) = covgrid::backend::create(BackendChoice::Cpu, &exact.problem, l.len()).unwrap();
    assert!(b.name().ends_with("exact cells"), "{}", b.name());
    let got = cell_integrals(b.as_mut(), &exact.problem, &l).unwrap();
    compare(&got, &reference(&exact, &l), size(&exact), 1e-9).unwrap();
    let (mut c, _) =
        covgrid::backend::create(BackendChoice::Cpu, &centre.problem, l.len()).unwrap();
    assert!(!c.name().contains("exact"), "{}", c.name());
    let got = cell_integrals(c.as_mut(), &centre.problem, &l).unwrap();
    assert!(compare(&got, &reference(&exact, &l), size(&exact), 1e-9).is_err());
    // `covgrid check` prints the key, and the printed file loads back the same.
    let text = covgrid::scenario::to_toml(&exact.file);
    assert!(text.contains("quadrature = \"exact\""), "{text}");
    assert_eq!(scenario(&text).problem.quadrature, Quadrature::Exact);
}

#[test]
fn covgrid_run_and_bench_take_the_quadrature() {
    use std::process::Command;
    let dir = common::TempDir::new("exact-cli");
    let file = dir.join("exact.toml");
    std::fs::write(
        &file,
        "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\nobstacles = [[[0.3, 0.3], [0.6, 0.35], [0.4, 0.6]]]\n[grid]\nresolution = 48\nquadrature = \"exact\"\n[vehicles]\ncount = 6\nseed = 4\n[control]\niterations = 30\n",
    )
    .unwrap();
    let bin = env!("CARGO_BIN_EXE_covgrid");
    let check = Command::new(bin).arg("check").arg(&file).output().unwrap();
    assert!(check.status.success());
    assert!(String::from_utf8_lossy(&check.stdout).contains("quadrature = \"exact\""));
    let out = dir.join("run");
    let run = Command::new(bin)
        .args(["run", "-q", "--backend", "cpu", "--out"])
        .arg(&out)
        .arg(&file)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert!(
        summary["backend"]
            .as_str()
            .unwrap()
            .ends_with("exact cells"),
        "{summary}"
    );
    // The masses are the domain's exact area: 1 minus the triangle's.
    let tri = [[0.3, 0.3], [0.6, 0.35], [0.4, 0.6]];
    let area = 1.0 - moments(&tri, [0.0, 0.0]).0.abs();
    let total: f64 = summary["vehicles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v["mass"].as_f64().unwrap())
        .sum();
    let snapped = scenario(&std::fs::read_to_string(&file).unwrap());
    let lattice_area: f64 = {
        let polys = polygons(&snapped);
        moments(&polys[0], polys[0][0]).0 - moments(&polys[1], polys[1][0]).0
    };
    assert!(
        (total - lattice_area).abs() <= 1e-9 * lattice_area,
        "{total} vs {lattice_area}"
    );
    assert!((total - area).abs() < 1e-3, "{total} vs {area}");
    // The GPU bench refuses the exact stage with a message naming the option.
    let bench = Command::new(bin)
        .args([
            "bench",
            "--backend",
            "gpu",
            "--quadrature",
            "exact",
            "--iterations",
            "1",
        ])
        .arg(&file)
        .output()
        .unwrap();
    assert_eq!(bench.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bench.stderr).contains("--quadrature"));
}

#[test]
fn a_density_that_turns_negative_is_still_an_error() {
    let s = exact_scenario(
        "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n",
        24,
        "count = 4\nseed = 2",
        "[density]\nkind = \"expression\"\nexpr = \"1.5 - t - x\"\n",
    );
    let l = lattice(&s);
    for (kind, inner) in backends("a_density_that_turns_negative", &s.problem, l.len()) {
        let mut b = ExactBackend::new(inner, &s.problem).unwrap();
        covgrid::backend::Backend::set_time(&mut b, 0.0);
        assert!(cell_integrals(&mut b, &s.problem, &l).is_ok(), "{kind:?}");
        covgrid::backend::Backend::set_time(&mut b, 1.0);
        let e = cell_integrals(&mut b, &s.problem, &l).unwrap_err();
        assert!(e.to_string().contains("negative"), "{kind:?}: {e}");
        assert_eq!(e.exit_code(), 2);
    }
}
