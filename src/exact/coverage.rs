//! Per simulation: the cells the domain's boundary or an obstacle crosses, and for each the
//! part of the cell inside the domain, as polygons in the cell's own coordinates.
//!
//! Every lattice edge of `Problem::edges` is walked through the cells its closed segment
//! meets (a supercover: [`edge_cells`], exact integer arithmetic, a segment along a cell
//! side or through a corner taking the cells on both sides). A cell no edge meets lies
//! wholly inside or wholly outside the domain, and its centre says which. For a crossed
//! cell the boundary polygon and each obstacle are clipped to the square (four
//! half-planes); the domain's part is the boundary's piece minus the obstacles' pieces
//! (the obstacles lie inside the boundary and apart from each other). Stored sparsely:
//! O(perimeter) cells.

use glam::DVec2;
use rayon::prelude::*;

use crate::geometry::{box_halves, clip_all, signed_area, Moments};
use crate::grid::SUBCELL;
use crate::problem::Problem;
use crate::shader_data::Edge;

/// One cell a polygon's edge meets.
#[derive(Debug, Clone, PartialEq)]
pub struct BoundaryCell {
    /// Row-major index.
    pub index: u32,
    /// The boundary polygon clipped to the cell, counter-clockwise, in cell coordinates
    /// relative to the cell's lower-left corner (the square is `[0, 1]²`); empty when the
    /// cell lies outside it.
    pub boundary: Vec<DVec2>,
    /// Each obstacle's piece in the cell, the same way (only the non-empty ones).
    pub obstacles: Vec<Vec<DVec2>>,
}

impl BoundaryCell {
    /// The moments of the domain's part of the cell about `o` (cell-local coordinates).
    pub fn moments(&self, o: DVec2) -> Moments {
        self.obstacles
            .iter()
            .fold(Moments::of_polygon(&self.boundary, o), |m, piece| {
                m - Moments::of_polygon(piece, o)
            })
    }
}

/// The crossed cells of a problem, by increasing index.
#[derive(Debug, Clone, Default)]
pub struct Coverage {
    pub cells: Vec<BoundaryCell>,
}

/// `floor(num / den)` for `den > 0`.
fn floor_div(num: i128, den: i128) -> i128 {
    num.div_euclid(den)
}

/// The cells `(i, j)` (possibly outside the grid) whose closed squares meet the closed
/// lattice segment `a b`, found exactly: per column of cells the segment's `y` range over
/// the column, and the rows that range meets (a value on a cell side counts for both).
pub fn edge_cells(a: [i32; 2], b: [i32; 2], out: &mut Vec<(i64, i64)>) {
    let s = i128::from(SUBCELL as i32);
    let (a, b) = if a[0] <= b[0] { (a, b) } else { (b, a) };
    let (ax, ay, bx, by) = (
        i128::from(a[0]),
        i128::from(a[1]),
        i128::from(b[0]),
        i128::from(b[1]),
    );
    // The cells whose closed range [k·s, (k+1)·s] holds v: one, or two on a cell side.
    let lowest = |v: i128| floor_div(v, s) - i128::from(v % s == 0);
    let highest = |v: i128| floor_div(v, s);
    let (c0, c1) = (lowest(ax), highest(bx));
    for c in c0..=c1 {
        // The segment's part over x ∈ [c·s, (c+1)·s] ∩ [ax, bx].
        let x0 = (c * s).max(ax);
        let x1 = ((c + 1) * s).min(bx);
        let (ylo, yhi) = if ax == bx {
            (ay.min(by), ay.max(by))
        } else {
            // y(x) = ay + (x − ax)(by − ay)/(bx − ax), as a fraction over bx − ax.
            let den = bx - ax;
            let num = |x: i128| ay * den + (x - ax) * (by - ay);
            let (n0, n1) = (num(x0), num(x1));
            let (nlo, nhi) = (n0.min(n1), n0.max(n1));
            // Rows: the lowest row holding nlo/den, the highest holding nhi/den.
            let rlo = floor_div(nlo, den * s) - i128::from(nlo % (den * s) == 0);
            let rhi = floor_div(nhi, den * s);
            for r in rlo..=rhi {
                out.push((c as i64, r as i64));
            }
            continue;
        };
        for r in lowest(ylo)..=highest(yhi) {
            out.push((c as i64, r as i64));
        }
    }
}

/// `poly` made counter-clockwise.
fn counter_clockwise(mut poly: Vec<DVec2>) -> Vec<DVec2> {
    if signed_area(&poly) < 0.0 {
        poly.reverse();
    }
    poly
}

/// `problem`'s polygons in cell coordinates (exact: lattice / 2^16), counter-clockwise,
/// the boundary first, then the obstacles.
pub fn polygons(problem: &Problem) -> Vec<Vec<DVec2>> {
    let starts = &problem.polygon_starts;
    (0..starts.len() - 1)
        .map(|k| {
            let edges: &[Edge] = &problem.edges[starts[k] as usize..starts[k + 1] as usize];
            counter_clockwise(
                edges
                    .iter()
                    .map(|e| DVec2::new(f64::from(e.a[0]), f64::from(e.a[1])) / SUBCELL as f64)
                    .collect(),
            )
        })
        .collect()
}

impl Coverage {
    /// The crossed cells of `problem`'s lattice-snapped domain.
    pub fn new(problem: &Problem) -> Coverage {
        let grid = &problem.grid;
        let (w, h) = (i64::from(grid.width), i64::from(grid.height));
        let mut cells = Vec::new();
        for e in &problem.edges {
            edge_cells(e.a, e.b, &mut cells);
        }
        let mut indices: Vec<u32> = cells
            .into_iter()
            .filter(|&(i, j)| i >= 0 && j >= 0 && i < w && j < h)
            .map(|(i, j)| (j * w + i) as u32)
            .collect();
        indices.par_sort_unstable();
        indices.dedup();
        let polygons = polygons(problem);
        let cells = indices
            .par_iter()
            .map(|&index| {
                let (i, j) = (index % grid.width, index / grid.width);
                let corner = DVec2::new(f64::from(i), f64::from(j));
                let piece = |poly: &Vec<DVec2>| {
                    let local: Vec<DVec2> = poly.iter().map(|&p| p - corner).collect();
                    clip_all(&local, box_halves(DVec2::ZERO, DVec2::ONE))
                };
                let boundary = piece(&polygons[0]);
                let obstacles = if boundary.is_empty() {
                    Vec::new()
                } else {
                    polygons[1..]
                        .iter()
                        .map(piece)
                        .filter(|p| !p.is_empty())
                        .collect()
                };
                BoundaryCell {
                    index,
                    boundary,
                    obstacles,
                }
            })
            .collect();
        Coverage { cells }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: i32 = SUBCELL as i32;

    fn cells(a: [i32; 2], b: [i32; 2]) -> Vec<(i64, i64)> {
        let mut out = Vec::new();
        edge_cells(a, b, &mut out);
        out.sort_unstable();
        out.dedup();
        out
    }

    #[test]
    fn a_diagonal_inside_cells_meets_the_cells_it_passes() {
        // From (0.5, 0.5) to (2.5, 1.5): through cells (0,0), (1,0)? y = 0.5 + (x−0.5)/2:
        // at x = 1, y = 0.75 (row 0); at x = 2, y = 1.25 (row 1).
        let got = cells([S / 2, S / 2], [5 * S / 2, 3 * S / 2]);
        assert_eq!(got, vec![(0, 0), (1, 0), (1, 1), (2, 1)]);
    }

    #[test]
    fn a_segment_along_a_cell_side_takes_both_sides() {
        let got = cells([S, S / 4], [S, 3 * S / 4]);
        assert_eq!(got, vec![(0, 0), (1, 0)]);
        // Through a corner: the four cells around it.
        let got = cells([S / 2, S / 2], [3 * S / 2, 3 * S / 2]);
        assert_eq!(got, vec![(0, 0), (0, 1), (1, 0), (1, 1)]);
    }

    #[test]
    fn a_wrong_walk_would_be_seen() {
        // Negative check: a steep segment crosses several rows in one column.
        let got = cells([S / 2, S / 2], [S / 2 + 1, 3 * S + S / 2]);
        assert_eq!(got, vec![(0, 0), (0, 1), (0, 2), (0, 3)]);
        assert_ne!(got, cells([S / 2, S / 2], [S / 2 + 1, 2 * S + S / 2]));
    }
}
