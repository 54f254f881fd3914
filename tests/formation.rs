//! Formation constraints and the speed limit, on every backend: a rigid square formation
//! holds while the group spreads to cover the domain (Lloyd and gradient laws), the run
//! ends at a stationary point of H + λF, λ = 0 is plain Lloyd, every step respects
//! `max_speed`, and bad `[formation]` tables are errors naming the field.

mod common;

use covgrid::backend::Backend;
use covgrid::formation::Formation;
use covgrid::simulation::{simulate, IterationState, Observer, RunResult};
use glam::DVec2;

use common::{on_every_backend, scenario};

/// A 0.3 square in the lower-left corner of the unit square, held by its sides and
/// diagonals.
fn square(law: &str, lambda: f64, iterations: u32, extra: &str) -> covgrid::scenario::Scenario {
    let side = 0.3;
    let diagonal = side * std::f64::consts::SQRT_2;
    scenario(&format!(
        "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n[grid]\nresolution = 96\n[vehicles]\npositions = [[0.05, 0.05], [0.35, 0.05], [0.35, 0.35], [0.05, 0.35]]\n[control]\nlaw = \"{law}\"\ndt = 0.5\niterations = {iterations}\ntolerance = 1e-7\n{extra}\n[formation]\nlambda = {lambda:?}\npairs = [{{ i = 0, j = 1, distance = {side} }}, {{ i = 1, j = 2, distance = {side} }}, {{ i = 2, j = 3, distance = {side} }}, {{ i = 3, j = 0, distance = {side} }}, {{ i = 0, j = 2, distance = {diagonal:?}, weight = 0.5 }}, {{ i = 1, j = 3, distance = {diagonal:?}, weight = 0.5 }}]\n"
    ))
}

/// Costs of every iteration.
#[derive(Default)]
struct Costs(Vec<f64>);

impl Observer for Costs {
    fn iteration(&mut self, s: &IterationState, _: &mut dyn Backend) -> covgrid::Result<()> {
        self.0.push(s.cost);
        Ok(())
    }
}

fn worst_gap(f: &Formation, p: &[DVec2]) -> f64 {
    f.pairs
        .iter()
        .map(|q| (p[q.i as usize].distance(p[q.j as usize]) - q.distance).abs() / q.distance)
        .fold(0.0, f64::max)
}

fn centre(p: &[DVec2]) -> DVec2 {
    p.iter().copied().sum::<DVec2>() / p.len() as f64
}

#[test]
fn the_formation_holds_while_the_group_covers() {
    for law in ["lloyd", "gradient"] {
        let s = square(law, 100.0, 400, "");
        let formation = s.file.formation.clone().unwrap();
        on_every_backend("the_formation_holds", &s.problem, 4, |kind, b| {
            let mut costs = Costs::default();
            let r: RunResult = simulate(&s, b, &mut costs).unwrap();
            assert!(r.converged, "{kind:?} {law}: not converged");
            let gap = worst_gap(&formation, &r.positions);
            assert!(gap < 0.01, "{kind:?} {law}: the formation is {gap:e} off");
            let c = centre(&r.positions);
            assert!(
                (c - DVec2::splat(0.5)).length() < 0.01,
                "{kind:?} {law}: the group sits at {c}"
            );
            let (first, last) = (costs.0[0], *costs.0.last().unwrap());
            assert!(
                last < 0.4 * first,
                "{kind:?} {law}: coverage cost {first} -> {last}"
            );
            // A stationary point of H + λF: 2 M (p − C) + λ ∇F = 0 (squared cost), up to the
            // last step (below the tolerance) and the lattice: snapping moves a pair's ends
            // by up to √2 lattice units, which changes λ∇F by up to λ · 4 Σ τ · √2 u.
            let pull = formation.gradient(&r.positions);
            let mut force = 0.0f64;
            let mut residual = 0.0f64;
            for ((p, v), g) in r.positions.iter().zip(&r.sums).zip(&pull) {
                let coverage = 2.0 * v.mass * (*p - v.centroid);
                force = force.max(coverage.length());
                residual = residual.max((coverage + formation.lambda * *g).length());
            }
            let stiffness = 4.0 * formation.lambda * 2.5;
            let lattice = stiffness * std::f64::consts::SQRT_2 * s.problem.grid.unit();
            assert!(
                residual < 1e-3 * force + lattice,
                "{kind:?} {law}: residual {residual:e} against forces {force:e}"
            );
        });
    }
    // Without the penalty the same start spreads to the quarter centres: side 0.5.
    let free = square("lloyd", 0.0, 400, "");
    let mut cpu = covgrid::cpu::CpuBackend::new(&free.problem, free.positions.len());
    let r = simulate(&free, &mut cpu, &mut ()).unwrap();
    assert!((r.positions[0].distance(r.positions[1]) - 0.5).abs() < 0.03);
}

#[test]
fn a_formation_with_no_weight_is_plain_lloyd() {
    let with = square("lloyd", 0.0, 400, "");
    let mut without = with.clone();
    without.file.formation = None;
    let mut a = covgrid::cpu::CpuBackend::new(&with.problem, with.positions.len());
    let mut b = covgrid::cpu::CpuBackend::new(&without.problem, without.positions.len());
    let (ra, rb) = (
        simulate(&with, &mut a, &mut ()).unwrap(),
        simulate(&without, &mut b, &mut ()).unwrap(),
    );
    assert_eq!(ra.positions, rb.positions);
}

/// The largest step of every iteration.
#[derive(Default)]
struct Steps(Vec<f64>, Vec<Vec<DVec2>>);

impl Observer for Steps {
    fn iteration(&mut self, s: &IterationState, _: &mut dyn Backend) -> covgrid::Result<()> {
        self.0.push(s.max_step);
        self.1.push(s.detail()?.positions.to_vec());
        Ok(())
    }
}

#[test]
fn no_step_is_longer_than_max_speed() {
    for (law, formation) in [("lloyd", 0.0), ("gradient", 0.0), ("lloyd", 100.0)] {
        let s = square(law, formation, 60, "max_speed = 0.0123");
        on_every_backend(
            "no_step_is_longer_than_max_speed",
            &s.problem,
            4,
            |kind, b| {
                let mut steps = Steps::default();
                simulate(&s, b, &mut steps).unwrap();
                for w in steps.1.windows(2) {
                    for (p, q) in w[0].iter().zip(&w[1]) {
                        assert!(
                            p.distance(*q) <= 0.0123,
                            "{kind:?} {law}: step {}",
                            p.distance(*q)
                        );
                    }
                }
                // The limit is what held them back: the first steps are at it.
                assert!(
                    steps.0[1] > 0.0123 * 0.999,
                    "{kind:?} {law}: first step {}",
                    steps.0[1]
                );
            },
        );
    }
}

#[test]
fn bad_formations_are_errors_naming_the_field() {
    let base = "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n[vehicles]\ncount = 3\n[formation]\n";
    let cases = [
        ("lambda = 1.0\npairs = [{ i = 0, j = 3, distance = 0.2 }]", "formation.pairs[0].j: vehicle 3 does not exist: there are 3 vehicles"),
        ("lambda = 1.0\npairs = [{ i = 1, j = 1, distance = 0.2 }]", "formation.pairs[0].j: a pair needs two different vehicles"),
        ("lambda = 1.0\npairs = [{ i = 0, j = 1, distance = 0.2 }, { i = 1, j = 0, distance = 0.3 }]", "formation.pairs[1].j: vehicles 1 and 0 are already paired in formation.pairs[0]"),
        ("lambda = -1.0\npairs = [{ i = 0, j = 1, distance = 0.2 }]", "formation.lambda: must not be negative, got -1"),
        ("lambda = 1.0\npairs = [{ i = 0, j = 1, distance = -0.2 }]", "formation.pairs[0].distance: must not be negative, got -0.2"),
        ("lambda = 1.0\npairs = [{ i = 0, j = 1, distance = 0.2, weight = -1.0 }]", "formation.pairs[0].weight: must not be negative, got -1"),
        ("lambda = 1.0\npairs = []", "formation.pairs: needs at least one pair"),
        ("lambda = 1.0\npairs = [{ i = 0, j = 1, length = 0.2 }]", "formation.pairs[0].length: unknown field `length`"),
    ];
    for (table, message) in cases {
        let e =
            covgrid::scenario::parse(&format!("{base}{table}\n"), std::path::Path::new("f.toml"))
                .unwrap_err();
        assert_eq!(e.exit_code(), 2);
        assert!(e.to_string().contains(message), "{table}: {e}");
        assert!(
            e.to_string().starts_with("f.toml:6:") || e.to_string().starts_with("f.toml:7:"),
            "{e}"
        );
    }
    let e = covgrid::scenario::parse(
        &format!("{base}lambda = 1.0\npairs = [{{ i = 0, j = 1, distance = 0.2 }}]\n")
            .replace("[formation]", "[control]\nmax_speed = 0.0\n[formation]"),
        std::path::Path::new("f.toml"),
    )
    .unwrap_err();
    assert!(
        e.to_string()
            .contains("control.max_speed: must be positive, got 0"),
        "{e}"
    );
}
