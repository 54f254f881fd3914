//! The gradient ∇_i H each backend reduces, against closed forms and finite differences,
//! for every cost kind (expressions included) under every norm.

mod common;

use covgrid::grid::SUBCELL;
use covgrid::scenario::Scenario;
use glam::DVec2;

use common::{on_every_backend, scenario};

const NONCONVEX: &str =
    "[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.55, 1.0], [0.5, 0.45], [0.45, 1.0], [0.0, 1.0]]";

fn make(boundary: &str, resolution: u32, positions: &[[f64; 2]], extra: &str) -> Scenario {
    let list: Vec<String> = positions
        .iter()
        .map(|p| format!("[{:?}, {:?}]", p[0], p[1]))
        .collect();
    scenario(&format!(
        "[domain]\nboundary = {boundary}\nobstacles = [[[0.1, 0.1], [0.3, 0.1], [0.2, 0.3]]]\n[grid]\nresolution = {resolution}\n[vehicles]\npositions = [{}]\n{extra}\n",
        list.join(", ")
    ))
}

#[test]
fn squared_cost_gradient_is_twice_mass_times_offset_from_centroid() {
    let s = make(NONCONVEX, 96, &[[0.2, 0.7], [0.8, 0.2], [0.7, 0.8], [0.35, 0.45], [0.52, 0.3]], "[density]\nkind = \"gaussian\"\ncomponents = [{ center = [0.6, 0.4], sigma = 0.2, weight = 3.0 }]\n");
    on_every_backend(
        "squared_cost_gradient",
        &s.problem,
        s.positions.len(),
        |kind, b| {
            for (v, p) in common::sums_at_start(&s, b).iter().zip(&s.positions) {
                let expected = 2.0 * v.mass * (*p - v.centroid);
                // The two are the same fixed-point sums scaled two ways: equal to rounding.
                assert!(
                    (v.gradient - expected).length() <= 1e-12 * expected.length().max(1e-12),
                    "{kind:?}: {} vs {expected}",
                    v.gradient
                );
            }
        },
    );
}

/// Central finite difference of the reference H (f64, exact φ and f) in x and y around
/// vehicle 0, the only vehicle: no cell changes owner and H is smooth in p away from cell
/// centres.
fn finite_difference(s: &Scenario, eps: f64) -> DVec2 {
    let p = s.positions[0];
    let cost = |q: DVec2| common::reference(&s.problem, &[q]).1[0].cost;
    DVec2::new(
        (cost(p + DVec2::X * eps) - cost(p - DVec2::X * eps)) / (2.0 * eps),
        (cost(p + DVec2::Y * eps) - cost(p - DVec2::Y * eps)) / (2.0 * eps),
    )
}

#[test]
fn gradients_of_other_costs_match_finite_differences() {
    let r = 64u32;
    let h = 1.0 / f64::from(r);
    // A third of a cell off a cell corner: p ± eps never crosses a cell centre, where
    // |q − p| has its kink.
    let p = [(20.0 + 1.0 / 3.0) * h, (41.0 + 1.0 / 3.0) * h];
    // eps = h/256 is a whole number of lattice units, so p ± eps are exact lattice points.
    let eps = h / 256.0;
    assert_eq!((eps / (h / SUBCELL as f64)).fract(), 0.0);
    let costs = [
        "[cost]\nkind = \"distance\"",
        "[cost]\nkind = \"exponential\"\nscale = 0.25",
        "[cost]\nkind = \"power\"\nexponent = 1.5",
        "[cost]\nkind = \"power\"\nexponent = 3.0",
        "[cost]\nkind = \"squared\"",
        "[cost]\nkind = \"expression\"\nexpr = \"x^2 * (1 + sin(5 * x)) + 0.2 * sqrt(x)\"",
        "[cost]\nkind = \"expression\"\nexpr = \"1 - exp(-x^2 / 0.02) + x / (1 + x)\"",
    ];
    // Under L1 and L∞ the distance has kinks where p's x or y meets a cell centre's (never
    // crossed: p is a third of a cell off) and, for L∞, on the diagonals through p; cells
    // exactly on a diagonal contribute the mean of the one-sided derivatives, which the
    // central difference measures and the backends' half-and-half split reproduces.
    let norms = ["l2", "l1", "linf"];
    for (cost, norm) in costs.iter().flat_map(|c| norms.iter().map(move |n| (c, n))) {
        let s = make(
            NONCONVEX,
            r,
            &[p],
            &format!(
                "{cost}\n[metric]\nnorm = \"{norm}\"\n[density]\nkind = \"exponential\"\ncenter = [0.2, 0.2]\nrate = 2.0\n"
            ),
        );
        // The finite difference of the f64 reference: truncation (eps²/6)|∂³H| with
        // |∂³H| ≲ Σ w f'(0)/d² over the cells nearest p (d ≥ h/3), about 1e-7 here;
        // rounding 1e-16·H/eps, negligible.
        let fd = finite_difference(&s, eps);
        on_every_backend("gradients_of_other_costs", &s.problem, 1, |kind, b| {
            let g = common::sums_at_start(&s, b)[0].gradient;
            // The backend sums f32 cell values exactly; each is within 16 ulps (2^-20
            // relative), so the gradient is within 2^-20 of Σ|terms| ≤ a few |∇H| here:
            // 1e-5 relative is a safe bound for both errors together.
            let err = (g - fd).length();
            assert!(
                err <= 1e-5 * g.length(),
                "{kind:?} {cost} {norm}: gradient {g}, finite difference {fd}, relative error {:e}",
                err / g.length()
            );
        });
    }
}
