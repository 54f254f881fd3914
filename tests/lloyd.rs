//! The control loop on every backend: Lloyd never increases the cost beyond the
//! discretization, gradient descent descends, and degenerate inputs give no NaN.

mod common;

use covgrid::simulation::{simulate, IterationState, Observer};

use common::{on_every_backend, scenario};

/// Records the cost of every iteration.
#[derive(Default)]
struct Costs(Vec<f64>);

impl Observer for Costs {
    fn iteration(
        &mut self,
        s: &IterationState,
        _: &mut dyn covgrid::backend::Backend,
    ) -> covgrid::Result<()> {
        assert!(
            s.cost.is_finite(),
            "iteration {}: cost {}",
            s.iteration,
            s.cost
        );
        let d = s.detail()?;
        for (p, v) in d.positions.iter().zip(d.sums) {
            assert!(
                p.is_finite()
                    && v.centroid.is_finite()
                    && v.gradient.is_finite()
                    && v.mass.is_finite()
            );
        }
        self.0.push(s.cost);
        Ok(())
    }
}

/// Lloyd with gain 1 moves each vehicle to the centroid of its cell, which minimizes the
/// cell's squared cost exactly (parallel axis theorem), and reassigning cells to their
/// nearest vehicle can only lower it further. What can raise H: snapping the centroid to the
/// lattice (≤ M u²/2 in all, u the lattice unit) and the f32 rounding of cell values (each
/// within 16 ulps, so H within 2^-20 H).
fn allowed_increase(s: &covgrid::scenario::Scenario, h: f64, total_mass: f64) -> f64 {
    let u = s.problem.grid.unit();
    total_mass * u * u / 2.0 + 2f64.powi(-20) * h
}

#[test]
fn lloyd_never_increases_the_cost() {
    let cases = [
        covgrid::scenario::DEFAULT_SCENARIO.replace("resolution = 512", "resolution = 160"),
        "[domain]\nboundary = [[0.0, 0.0], [2.0, 0.0], [2.0, 0.5], [0.8, 0.6], [1.1, 1.2], [0.0, 1.3]]\nobstacles = [[[0.2, 0.2], [0.5, 0.2], [0.4, 0.5]]]\n[grid]\nresolution = 120\n[density]\nkind = \"gaussian\"\ncomponents = [{ center = [1.2, 0.3], sigma = 0.3, weight = 1.0 }]\n[vehicles]\ncount = 40\nseed = 3\n[control]\niterations = 60\n".to_string(),
    ];
    for text in cases {
        let s = scenario(&text);
        on_every_backend(
            "lloyd_never_increases_the_cost",
            &s.problem,
            s.positions.len(),
            |kind, b| {
                let mut costs = Costs::default();
                let result = simulate(&s, b, &mut costs).unwrap();
                let mass: f64 = result.sums.iter().map(|v| v.mass).sum();
                for (k, w) in costs.0.windows(2).enumerate() {
                    let slack = allowed_increase(&s, w[0], mass);
                    assert!(
                        w[1] <= w[0] + slack,
                        "{kind:?}: iteration {}: {} after {}",
                        k + 1,
                        w[1],
                        w[0]
                    );
                }
                assert!(
                    costs.0.last().unwrap() < &(0.5 * costs.0[0]),
                    "{kind:?}: the cost barely fell"
                );
            },
        );
    }
}

#[test]
fn gradient_descent_lowers_the_cost() {
    let s = scenario(
        "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n[grid]\nresolution = 96\n[cost]\nkind = \"distance\"\n[vehicles]\ncount = 6\nseed = 5\n[control]\nlaw = \"gradient\"\ndt = 0.5\niterations = 80\n",
    );
    on_every_backend(
        "gradient_descent_lowers_the_cost",
        &s.problem,
        6,
        |kind, b| {
            let mut costs = Costs::default();
            simulate(&s, b, &mut costs).unwrap();
            assert!(
                costs.0.last().unwrap() < &(0.8 * costs.0[0]),
                "{kind:?}: {:?}",
                costs.0
            );
        },
    );
}

#[test]
fn coincident_vehicles_and_empty_cells_stay_finite_and_still() {
    // Five vehicles on one point: the lowest index owns every cell, the others own none
    // and must stay put for the step (after it, vehicle 1 inherits the spot's cells). A
    // sixth sits where the density is zero (far out in a long strip) and never moves.
    let s = scenario(
        "[domain]\nboundary = [[0.0, 0.0], [10.0, 0.0], [10.0, 1.0], [0.0, 1.0]]\n[grid]\nresolution = 400\n[density]\nkind = \"gaussian\"\ncomponents = [{ center = [0.5, 0.5], sigma = 0.05, weight = 1.0 }]\n[vehicles]\npositions = [[0.3, 0.3], [0.3, 0.3], [0.3, 0.3], [0.3, 0.3], [0.3, 0.3], [9.5, 0.5]]\n[control]\niterations = 1\n",
    );
    on_every_backend(
        "coincident_vehicles_and_empty_cells",
        &s.problem,
        6,
        |kind, b| {
            let mut costs = Costs::default();
            let result = simulate(&s, b, &mut costs).unwrap();
            for k in 1..5 {
                assert_eq!(
                    result.positions[k], s.positions[k],
                    "{kind:?}: vehicle {k} moved without cells"
                );
            }
            assert_eq!(result.sums[5].mass, 0.0, "{kind:?}: mass far in the tail");
            assert_eq!(
                result.positions[5], s.positions[5],
                "{kind:?}: the massless vehicle moved"
            );
            assert_eq!(result.sums[5].gradient, glam::DVec2::ZERO);
            assert!(
                result.positions[0] != s.positions[0],
                "{kind:?}: the owner did not move"
            );
        },
    );
}

#[test]
fn relaxed_lloyd_needs_fewer_iterations_for_an_equal_or_lower_cost() {
    let text = covgrid::scenario::DEFAULT_SCENARIO
        .replace("resolution = 512", "resolution = 200")
        .replace("iterations = 200", "iterations = 1000");
    let plain = scenario(&text);
    let relaxed = scenario(&text.replace("law = \"lloyd\"", "law = \"relaxed-lloyd\""));
    on_every_backend(
        "relaxed_lloyd_needs_fewer_iterations",
        &plain.problem,
        16,
        |kind, b| {
            let p = simulate(&plain, b, &mut ()).unwrap();
            let mut costs = Costs::default();
            let r = simulate(&relaxed, b, &mut costs).unwrap();
            assert!(
                p.converged && r.converged,
                "{kind:?}: both must reach the tolerance"
            );
            assert!(
                r.iterations < p.iterations,
                "{kind:?}: {} relaxed against {} plain",
                r.iterations,
                p.iterations
            );
            // Equal up to the discretization's slack (see allowed_increase), or lower.
            assert!(
                r.final_cost <= p.final_cost * (1.0 + 1e-6),
                "{kind:?}: {} against {}",
                r.final_cost,
                p.final_cost
            );
            // Accepted steps never raise H (rejected ones are taken back before they count).
            assert!(
                costs.0.windows(2).all(|w| w[1] <= w[0]),
                "{kind:?}: the relaxed run raised H"
            );
        },
    );
}
