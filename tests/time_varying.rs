//! Time-varying densities, t = iteration × dt: moving Gaussians against Gaussians placed
//! where they have moved to, one backend re-evaluated at many times (nothing but
//! `Params::time` changes) against the reference, and vehicles following a moving density.

mod common;

use covgrid::backend::Backend;
use covgrid::cpu::CpuBackend;
use covgrid::simulation::{simulate, IterationState, Observer};
use glam::DVec2;

use common::{compare_sums, on_every_backend, reference_at, scenario, sums_at, unit_square};

const VEHICLES: [[f64; 2]; 5] = [
    [0.2, 0.3],
    [0.7, 0.25],
    [0.55, 0.8],
    [0.31, 0.62],
    [0.9, 0.9],
];

#[test]
fn a_moving_gaussian_is_the_gaussian_where_it_has_moved() {
    let moving = unit_square(
        80,
        &VEHICLES,
        "[density]\nkind = \"gaussian\"\ncomponents = [{ center = [0.2, 0.3], sigma = 0.15, weight = 2.0, velocity = [0.4, 0.1] }, { center = [0.8, 0.8], sigma = 0.2, weight = 1.0, velocity = [-0.2, -0.3] }]",
    );
    assert!(!moving.problem.density.is_static());
    let lattice: Vec<_> = moving
        .positions
        .iter()
        .map(|&p| moving.problem.grid.snap(p))
        .collect();
    for t in [0.0, 0.5, 1.25] {
        let placed = unit_square(
            80,
            &VEHICLES,
            &format!(
                "[density]\nkind = \"gaussian\"\ncomponents = [{{ center = [{:?}, {:?}], sigma = 0.15, weight = 2.0 }}, {{ center = [{:?}, {:?}], sigma = 0.2, weight = 1.0 }}]",
                0.2 + 0.4 * t,
                0.3 + 0.1 * t,
                0.8 - 0.2 * t,
                0.8 - 0.3 * t
            ),
        );
        assert!(placed.problem.density.is_static());
        let mut expected = CpuBackend::new(&placed.problem, placed.positions.len());
        let expected = sums_at(&placed, &mut expected, &lattice);
        on_every_backend("a_moving_gaussian", &moving.problem, 5, |kind, b| {
            b.set_time(t);
            compare_sums(&sums_at(&moving, b, &lattice), &expected, 1.0, 1e-5)
                .unwrap_or_else(|e| panic!("{kind:?} t = {t}: {e}"));
        });
    }
}

#[test]
fn one_backend_follows_the_time_against_the_reference() {
    let s = scenario(
        "[domain]\nboundary = [[-1.0, 2.0], [1.0, 2.0], [1.0, 3.0], [-1.0, 3.0]]\nobstacles = [[[0.1, 2.2], [0.5, 2.2], [0.3, 2.6]]]\n[grid]\nresolution = 96\n[density]\nkind = \"expression\"\nexpr = \"1.2 + sin(3 * x - 2 * t) * cos(4 * (y - 2) + t^2) + exp(-((x - 0.5 * t)^2 + (y - 2.5)^2) / 0.02)\"\n[cost]\nkind = \"expression\"\nexpr = \"x^2 + 0.3 * x^3\"\n[vehicles]\ncount = 40\nseed = 9\n",
    );
    assert!(!s.problem.density.is_static());
    let lattice: Vec<_> = s
        .positions
        .iter()
        .map(|&p| s.problem.grid.snap(p))
        .collect();
    on_every_backend("one_backend_follows_the_time", &s.problem, 40, |kind, b| {
        let mut previous: Option<Vec<covgrid::backend::CellIntegrals>> = None;
        for t in [0.0, 0.3, 1.1, 2.0, 0.3] {
            b.set_time(t);
            let got = sums_at(&s, b, &lattice);
            let (_, expected) = reference_at(&s.problem, &s.positions, t);
            compare_sums(&got, &expected, 2.0, 1e-5)
                .unwrap_or_else(|e| panic!("{kind:?} t = {t}: {e}"));
            if let Some(p) = &previous {
                assert!(
                    compare_sums(&got, p, 2.0, 1e-5).is_err(),
                    "{kind:?} t = {t}: the density did not change"
                );
            }
            previous = Some(got);
        }
    });
}

/// The mean x of the vehicles at each iteration.
#[derive(Default)]
struct MeanX(Vec<f64>);

impl Observer for MeanX {
    fn iteration(&mut self, s: &IterationState, _: &mut dyn Backend) -> covgrid::Result<()> {
        let positions = s.detail()?.positions;
        self.0
            .push(positions.iter().map(|p| p.x).sum::<f64>() / positions.len() as f64);
        Ok(())
    }
}

#[test]
fn vehicles_follow_a_moving_density() {
    // A bump crossing a 4 × 1 strip at 0.3 per unit time; dt = 0.25, 40 iterations: it
    // moves 3 units. Lloyd keeps the group on it.
    let s = scenario(
        "[domain]\nboundary = [[0.0, 0.0], [4.0, 0.0], [4.0, 1.0], [0.0, 1.0]]\n[grid]\nresolution = 160\n[density]\nkind = \"gaussian\"\ncomponents = [{ center = [0.5, 0.5], sigma = 0.25, weight = 1.0, velocity = [0.3, 0.0] }]\n[vehicles]\ncount = 6\ninit = \"cluster\"\ncenter = [0.5, 0.5]\nradius = 0.3\n[control]\ndt = 0.25\niterations = 40\ntolerance = 0.0\n",
    );
    on_every_backend(
        "vehicles_follow_a_moving_density",
        &s.problem,
        6,
        |kind, b| {
            let mut mean = MeanX::default();
            let result = simulate(&s, b, &mut mean).unwrap();
            assert_eq!(result.iterations, 40);
            let centre = 0.5 + 0.3 * 40.0 * 0.25;
            let (start, end) = (mean.0[0], *mean.0.last().unwrap());
            // Lloyd trails a moving target (each step goes to where the mass was), by a few
            // steps' travel here; the group must still cross the strip with the bump.
            assert!(
                end - start > 0.8 * (centre - 0.5) && (centre - end).abs() < 0.5,
                "{kind:?}: the group went from x = {start} to {end}, the bump to {centre}"
            );
            assert!(
                mean.0.windows(2).all(|w| w[1] >= w[0] - 1e-3),
                "{kind:?}: the group went back: {:?}",
                mean.0
            );
            assert!(result.positions.iter().all(|p| p.is_finite()));
            let spread = result
                .positions
                .iter()
                .map(|p| (*p - DVec2::new(centre, 0.5)).length())
                .fold(0.0, f64::max);
            assert!(
                spread < 0.8,
                "{kind:?}: a vehicle was left behind ({spread})"
            );
        },
    );
}
