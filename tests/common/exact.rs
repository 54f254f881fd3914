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

/// The unit square with a square obstacle: the domain of [`degenerate_placements`].
pub const SQUARE_WITH_HOLE: &str = "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\nobstacles = [[[0.25, 0.25], [0.5, 0.25], [0.5, 0.5], [0.25, 0.5]]]\n";

/// Placements on [`SQUARE_WITH_HOLE`] where exact geometry meets its degenerate cases at
/// 16² (h = 1/16): each a name and the vehicles' positions in world units. The one named
/// "vehicles in the obstacle and on its edge" is refused by a scenario; [`placed`] puts it
/// on the lattice.
pub fn degenerate_placements() -> Vec<(&'static str, Vec<[f64; 2]>)> {
    let h = 1.0 / 16.0;
    // The centre of cell (10, 4) at 16² is (10.5, 4.5)·h.
    let (cx, cy) = (10.5 * h, 4.5 * h);
    vec![
        (
            "a vehicle on a cell corner",
            vec![[5.0 * h, 11.0 * h], [0.7, 0.3], [0.8, 0.8]],
        ),
        (
            "two vehicles in one cell",
            vec![[0.71, 0.72], [0.73, 0.74], [0.1, 0.1]],
        ),
        (
            "three regions in one cell",
            vec![[0.52, 0.72], [0.82, 0.8932], [0.82, 0.5468]],
        ),
        (
            "coincident vehicles",
            vec![[0.8, 0.2], [0.2, 0.8], [0.8, 0.2], [0.2, 0.8]],
        ),
        (
            "a centre equidistant from four vehicles",
            vec![
                [cx + 1.5 * h, cy + h],
                [cx - 1.5 * h, cy + h],
                [cx + 1.5 * h, cy - h],
                [cx - 1.5 * h, cy - h],
                [0.2, 0.8],
            ],
        ),
        (
            "a centre equidistant from three vehicles",
            vec![
                [cx - 1.5 * h, cy - h],
                [cx + 1.5 * h, cy + h],
                [cx - 1.5 * h, cy + h],
                [0.3, 0.9],
            ],
        ),
        (
            "a bisector along a cell side",
            vec![[0.75 - 2.0 * h, 0.8], [0.75 + 2.0 * h, 0.8]],
        ),
        (
            "a bisector through cell corners",
            vec![[3.0 * h, 13.0 * h], [5.0 * h, 15.0 * h], [0.8, 0.1]],
        ),
        (
            "vehicles on cell centres in a row",
            vec![[8.5 * h, 2.5 * h], [10.5 * h, 2.5 * h], [12.5 * h, 2.5 * h]],
        ),
        (
            "vehicles on cell centres in a grid",
            (0..9)
                .map(|k| {
                    [
                        (2.5 + 4.0 * f64::from(k % 3)) * h,
                        (8.5 + 2.0 * f64::from(k / 3)) * h,
                    ]
                })
                .collect(),
        ),
        (
            "vehicles in the obstacle and on its edge",
            vec![[0.3, 0.3], [0.5, 0.4], [0.375, 0.25], [0.8, 0.7]],
        ),
        ("one vehicle", vec![[0.3, 0.65]]),
    ]
}

/// The unit square without the hole: the domain is the grid's rectangle, where the exact
/// stage keeps every Voronoi cell for the edges walked once for both vehicles.
pub const UNIT_SQUARE: &str =
    "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n";

/// A scenario of [`exact_scenario`] on [`SQUARE_WITH_HOLE`] with the placement `what` of
/// `points` at `resolution` and `density`, and its lattice positions. A scenario refuses
/// vehicles in an obstacle: that placement's scenario lists others, and its lattice holds
/// the points snapped.
pub fn placed(
    what: &str,
    points: &[[f64; 2]],
    resolution: u32,
    density: &str,
) -> (Scenario, Vec<LatticePoint>) {
    placed_in(SQUARE_WITH_HOLE, what, points, resolution, density)
}

/// [`placed`] on `domain` (a `[domain]` table).
pub fn placed_in(
    domain: &str,
    what: &str,
    points: &[[f64; 2]],
    resolution: u32,
    density: &str,
) -> (Scenario, Vec<LatticePoint>) {
    let in_obstacle = what.contains("obstacle");
    let listed: Vec<String> = points
        .iter()
        .map(|p| match in_obstacle {
            true => "[0.9, 0.1]".to_string(),
            false => format!("[{:?}, {:?}]", p[0], p[1]),
        })
        .collect();
    let s = exact_scenario(
        domain,
        resolution,
        &format!("positions = [{}]", listed.join(", ")),
        density,
    );
    let l = match in_obstacle {
        true => points
            .iter()
            .map(|&p| s.problem.grid.snap(glam::DVec2::from(p)))
            .collect(),
        false => lattice(&s),
    };
    (s, l)
}
