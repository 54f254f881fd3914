//! Scenarios for the exact-quadrature tests: random non-convex domains with holes.

use covgrid::grid::LatticePoint;
use covgrid::rng::SplitMix64;
use covgrid::scenario::Scenario;

use super::scenario;

/// A random star-shaped (non-convex) boundary about `(0.5, 0.5)` with a random hole around
/// its centre and a square hole beside it.
pub fn random_domain(rng: &mut SplitMix64) -> String {
    let k = 7 + (rng.next_u64() % 6) as usize;
    let point = |r: f64, a: f64| format!("[{:?}, {:?}]", 0.5 + r * a.cos(), 0.5 + r * a.sin());
    let boundary: Vec<String> = (0..k)
        .map(|m| {
            let a = std::f64::consts::TAU * (m as f64 + 0.3 * rng.next_f64()) / k as f64;
            point(0.3 + 0.2 * rng.next_f64(), a)
        })
        .collect();
    let hole: Vec<String> = (0..5)
        .map(|m| {
            let a = std::f64::consts::TAU * (m as f64 + 0.5 * rng.next_f64()) / 5.0;
            point(0.04 + 0.05 * rng.next_f64(), a)
        })
        .collect();
    format!(
        "[domain]\nboundary = [{}]\nobstacles = [[{}], [[0.62, 0.5], [0.7, 0.5], [0.7, 0.56], [0.62, 0.56]]]\n",
        boundary.join(", "),
        hole.join(", ")
    )
}

/// A scenario on `domain` under `[grid] quadrature = "exact"`, with `vehicles` (the
/// `[vehicles]` table's body) and `extra` tables.
pub fn exact_scenario(domain: &str, resolution: u32, vehicles: &str, extra: &str) -> Scenario {
    scenario(&format!(
        "{domain}[grid]\nresolution = {resolution}\nquadrature = \"exact\"\n[vehicles]\n{vehicles}\n{extra}"
    ))
}

/// The scenario's starting positions snapped to its lattice.
pub fn lattice(s: &Scenario) -> Vec<LatticePoint> {
    s.positions
        .iter()
        .map(|&p| s.problem.grid.snap(p))
        .collect()
}
