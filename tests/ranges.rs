//! Every reported number is right or the run is an error: the sums' fixed-point scales
//! follow the problem (large costs are summed exactly, not wrapped), and values that
//! cannot be held are errors, at load where they can be known and while running where
//! they cannot.
//!
//! Tolerances: the sums themselves are exact, which the first test checks against the
//! `f64` sum of the same `f32` cell values to 1e-12. Against the `f64` brute-force
//! reference, each cell's kernel carries `f32` rounding: the squared distance `d²` from an
//! offset rounded to `f32` and squared (up to 3 roundings, 3·2^-24 relative), raised to
//! p/2 (so (3p/2)·2^-24), and `pow` itself (a few ulps on a GPU: lavapipe's is
//! `exp2(y·log2 x)`, measured near 6e-8 even for p = 2). In the worst case every cell errs
//! the same way, so a vehicle's cost is bounded by `(1.5p + 4)·2^-24` relative: 3.3e-7 at
//! p = 1, 1.3e-6 at p = 12 (measured on this machine: 1.7e-9 to 1.6e-7 on the CPU, 5.6e-8 to
//! 1.4e-7 on lavapipe). A tighter bound, such as 1e-9, is below what `f32` kernels give.

mod common;

use std::path::Path;

use covgrid::backend::Backend;
use covgrid::Error;

use common::{on_every_backend, scenario};

/// Four vehicles in the unit square at `resolution`, with a `[cost]` table.
fn four_vehicles(resolution: u32, cost: &str) -> String {
    format!(
        "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n[grid]\nresolution = {resolution}\n[vehicles]\ncount = 4\n[cost]\n{cost}\n"
    )
}

/// The backends' sums against the f64 brute-force reference, costs per vehicle to `tol`
/// relative (no floor: each vehicle's own cost).
fn matches_reference(test: &str, text: &str, tol: f64) {
    let s = scenario(text);
    let lattice: Vec<_> = s
        .positions
        .iter()
        .map(|&p| s.problem.grid.snap(p))
        .collect();
    let (_, expected) = common::reference(&s.problem, &s.positions);
    on_every_backend(test, &s.problem, s.positions.len(), |kind, b| {
        let sums = common::sums_at(&s, b, &lattice);
        if let Err(e) = common::compare_sums(&sums, &expected, 1.0, tol) {
            panic!("{test} {kind:?}: {e}\n{text}");
        }
        for (v, (got, want)) in sums.iter().zip(&expected).enumerate() {
            let err = (got.cost - want.cost).abs() / want.cost;
            assert!(
                err <= tol && got.cost > 0.0,
                "{test} {kind:?} vehicle {v}: cost {} against {} ({err:e})\n{text}",
                got.cost,
                want.cost
            );
        }
    });
}

/// The `f32` rounding bound of a power kernel's cost (module docs).
fn power_tolerance(p: f64) -> f64 {
    (1.5 * p + 4.0) * 2f64.powi(-24)
}

#[test]
fn sums_are_the_exact_sums_of_the_cell_values() {
    use covgrid::cpu::{reduce, CpuBackend};
    use covgrid::shader_data::{sum, OUTSIDE};
    for p in 1..=12 {
        let s = scenario(&four_vehicles(
            512,
            &format!("kind = \"power\"\nexponent = {p}.0"),
        ));
        let lattice: Vec<_> = s
            .positions
            .iter()
            .map(|&q| s.problem.grid.snap(q))
            .collect();
        let mut twin = CpuBackend::twin(&s.problem);
        let got = common::sums_at(&s, &mut twin, &lattice);
        let owners = twin.owners().expect("owners");
        let params = s.problem.params(4);
        let mut cost = [0f64; 4];
        let width = s.problem.grid.width;
        for (k, &o) in owners.iter().enumerate() {
            if o != OUTSIDE {
                let (i, j) = (k as u32 % width, k as u32 / width);
                let values = reduce::cell_values(&params, &s.problem, lattice[o as usize], i, j);
                cost[o as usize] += f64::from(values[sum::COST]);
            }
        }
        let h = s.problem.grid.cell_size;
        let (f_scale, _) = s.problem.cost.scales(h);
        for v in 0..4 {
            let expected = cost[v] * f_scale * h * h;
            let err = (got[v].cost - expected).abs() / expected;
            assert!(
                err <= 1e-12,
                "p = {p}, vehicle {v}: {} against {expected}",
                got[v].cost
            );
        }
    }
}

#[test]
fn power_costs_match_the_f64_reference_for_exponents_1_to_12() {
    for p in 1..=12 {
        let text = four_vehicles(512, &format!("kind = \"power\"\nexponent = {p}.0"));
        matches_reference("power_costs_match", &text, power_tolerance(f64::from(p)));
    }
}

#[test]
fn a_large_expression_cost_matches_the_f64_reference() {
    // 1e20 itself is not an f32: the backends multiply by its nearest f32,
    // 100000002004087734272 (2e-8 above), so the reference takes that constant; then the
    // rounding of x and x² remains (4·2^-24 in the worst case).
    let text = four_vehicles(512, "kind = \"expression\"\nexpr = \"1e20*x^2\"");
    let s = scenario(&text);
    let exact = four_vehicles(
        512,
        "kind = \"expression\"\nexpr = \"100000002004087734272*x^2\"",
    );
    let reference = scenario(&exact);
    let lattice: Vec<_> = s
        .positions
        .iter()
        .map(|&q| s.problem.grid.snap(q))
        .collect();
    let (_, expected) = common::reference(&reference.problem, &reference.positions);
    on_every_backend("large_expression_cost", &s.problem, 4, |kind, b| {
        let sums = common::sums_at(&s, b, &lattice);
        for (v, (got, want)) in sums.iter().zip(&expected).enumerate() {
            let err = (got.cost - want.cost).abs() / want.cost;
            assert!(
                err <= 4.0 * 2f64.powi(-24),
                "{kind:?} vehicle {v}: cost {} against {} ({err:e})",
                got.cost,
                want.cost
            );
        }
    });
}

#[test]
fn the_default_scales_are_those_of_plain_64_fraction_bits() {
    // Squared cost, uniform density: nothing near the limits, so the sums keep 64
    // fraction bits and the closed-form tests' exact values.
    let s = scenario(&four_vehicles(512, "kind = \"squared\""));
    assert!(s.problem.scales.iter().all(|q| q.fraction_bits == 64));
    // A sixth power over a 362-cell diagonal needs fewer fraction bits for the cost.
    let s = scenario(&four_vehicles(512, "kind = \"power\"\nexponent = 6.0"));
    assert!(
        s.problem.scales[2].fraction_bits < 64,
        "{:?}",
        s.problem.scales
    );
}

fn invalid(text: &str) -> (String, String) {
    match covgrid::scenario::parse(text, Path::new("range.toml")) {
        Err(Error::Invalid { field, message, .. }) => (field, message),
        other => panic!("expected an invalid field, got {other:?}\n{text}"),
    }
}

#[test]
fn a_power_past_f32_is_refused_at_load_naming_the_exponent() {
    let text = "[domain]\nboundary = [[0.0, 0.0], [100.0, 0.0], [100.0, 100.0], [0.0, 100.0]]\n[grid]\nresolution = 8\n[vehicles]\npositions = [[1.0, 1.0]]\n[cost]\nkind = \"power\"\nexponent = 1000.0\n";
    let (field, message) = invalid(text);
    assert_eq!(field, "cost.exponent");
    assert!(message.contains("at most"), "{message}");
    // The largest exponent it names is accepted.
    let largest: f64 = message
        .split("at most ")
        .nth(1)
        .and_then(|m| m.split(' ').next())
        .and_then(|m| m.parse().ok())
        .expect("a number");
    assert!(largest >= 10.0, "{message}");
    scenario(&text.replace("1000.0", &format!("{largest:?}")));
    let (field, _) = invalid(&text.replace("1000.0", &format!("{:?}", largest + 0.5)));
    assert_eq!(field, "cost.exponent");
}

#[test]
fn a_negative_expression_cost_is_refused_at_load() {
    // 1/(x − 0.25) is negative below 0.25 (and infinite at a cell centre's distance).
    let text = "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n[grid]\nresolution = 4\n[vehicles]\npositions = [[0.375, 0.125]]\n[cost]\nkind = \"expression\"\nexpr = \"1/(x-0.25)\"\n";
    let (field, message) = invalid(text);
    assert_eq!(field, "cost.expr");
    assert!(message.contains("negative"), "{message}");
}

#[test]
fn a_cost_infinite_between_its_samples_is_an_error_while_running() {
    // Positive everywhere, so the load-time samples pass; a cell centre at exactly 0.25
    // from the vehicle makes it infinite.
    let text = "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n[grid]\nresolution = 4\n[vehicles]\npositions = [[0.375, 0.125]]\n[cost]\nkind = \"expression\"\nexpr = \"1/abs(x-0.25)\"\n";
    let s = scenario(text);
    let lattice: Vec<_> = s
        .positions
        .iter()
        .map(|&p| s.problem.grid.snap(p))
        .collect();
    on_every_backend(
        "cost_infinite_while_running",
        &s.problem,
        1,
        |kind, b| match b.evaluate(&lattice) {
            Err(Error::Cost(message)) => {
                assert!(message.contains("not negative"), "{kind:?}: {message}");
                assert!(message.contains("x = 0.25"), "{kind:?}: {message}");
            }
            other => panic!("{kind:?}: expected a cost error, got {other:?}"),
        },
    );
}

#[test]
fn a_density_that_grows_past_its_range_is_an_error_while_running() {
    // 10^(30 t) is 1 at t = 0 (its bound) and 1e30 at t = 1: finite in f32, far past what
    // the mass sums were sized for.
    let text = "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n[grid]\nresolution = 16\n[vehicles]\npositions = [[0.3, 0.3], [0.7, 0.6]]\n[density]\nkind = \"expression\"\nexpr = \"10^(30*t)\"\n";
    let s = scenario(text);
    let lattice: Vec<_> = s
        .positions
        .iter()
        .map(|&p| s.problem.grid.snap(p))
        .collect();
    on_every_backend("density_grows_past_its_range", &s.problem, 2, |kind, b| {
        b.set_time(0.0);
        b.evaluate(&lattice)
            .unwrap_or_else(|e| panic!("{kind:?} at t = 0: {e}"));
        b.set_time(1.0);
        match b.evaluate(&lattice) {
            Err(Error::Density(message)) => {
                assert!(message.contains("t = 1"), "{kind:?}: {message}");
                assert!(message.contains("rescale"), "{kind:?}: {message}");
            }
            other => panic!("{kind:?}: expected a density error, got {other:?}"),
        }
    });
}

#[test]
fn reported_costs_are_finite_and_positive_for_every_built_in_cost() {
    // Each cost kind at its largest accepted size on a 512² grid gives finite, positive H.
    for cost in [
        "kind = \"squared\"",
        "kind = \"distance\"",
        "kind = \"exponential\"\nscale = 1e-3",
        "kind = \"power\"\nexponent = 0.25",
        "kind = \"power\"\nexponent = 20.0",
    ] {
        let s = scenario(&four_vehicles(512, cost));
        let lattice: Vec<_> = s
            .positions
            .iter()
            .map(|&p| s.problem.grid.snap(p))
            .collect();
        on_every_backend(
            "costs_are_finite",
            &s.problem,
            4,
            |kind, b: &mut dyn Backend| {
                let sums = common::sums_at(&s, b, &lattice);
                for v in &sums {
                    assert!(
                        v.cost.is_finite() && v.cost > 0.0 && v.gradient.is_finite(),
                        "{kind:?} {cost}: {v:?}"
                    );
                }
            },
        );
    }
}

#[test]
fn the_comparison_catches_sums_with_64_fraction_bits() {
    // The sixth power at 512² with the single 64-fraction-bit format every sum had: the
    // cost wraps, and the comparison against the reference fails, as it must.
    use covgrid::cpu::{assign, rasterize, reduce};
    use covgrid::fixed::to_f64;
    use covgrid::shader_data::sum;
    let s = scenario(&four_vehicles(512, "kind = \"power\"\nexponent = 6.0"));
    let lattice: Vec<_> = s.positions.iter().map(|&q| s.problem.grid.snap(q)).collect();
    let mut params = s.problem.params(4);
    let mut owners = rasterize::rasterize(&params, &s.problem.edges, &s.problem.polygon_starts);
    assign::assign_brute_force(&params, &mut owners, &lattice);
    let (_, expected) = common::reference(&s.problem, &s.positions);
    let h = s.problem.grid.cell_size;
    let (f_scale, _) = s.problem.cost.scales(h);
    let cost_of = |params: &covgrid::shader_data::Params| -> Vec<f64> {
        let reduced = reduce::reduce(params, &s.problem, &owners, &lattice);
        let bits = params.fraction_bits[2];
        reduced
            .sums
            .iter()
            .map(|f| to_f64(f.sums[sum::COST], bits) * f_scale * h * h)
            .collect()
    };
    let worst = |costs: &[f64]| {
        costs
            .iter()
            .zip(&expected)
            .map(|(c, e)| (c - e.cost).abs() / e.cost)
            .fold(0.0, f64::max)
    };
    assert!(worst(&cost_of(&params)) <= power_tolerance(6.0));
    params.fraction_bits = [64; 4];
    params.limit_bits = [127; 4];
    let wrapped = worst(&cost_of(&params));
    assert!(wrapped > 1e-3, "the wrapped sums compare as close: {wrapped:e}");
}
