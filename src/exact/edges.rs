//! Per iteration, for a density that is not uniform under f = x²: the cells that one
//! Voronoi edge crosses and nothing else (*clean* cells, nearly all the split cells),
//! corrected in closed form as each edge is walked, without a nearest-vehicle query, a
//! clip or a sort per cell. The other special cells go to the per-cell path
//! (`Exact::cell_delta` in `mod.rs`) with the vehicles walked through them.
//!
//! # How it works
//! 1. Each vehicle's Voronoi cell is built as in `split.rs`, each edge labelled with the
//!    neighbour whose bisector bounds it ([`split::voronoi_cell_labelled`]). An edge is
//!    walked from the side of its lower index only (the cells within [`split::PAD`] of it,
//!    [`split::walk`]), each cell it meets recorded as `(cell, neighbour)`: every Voronoi
//!    edge once.
//! 2. A byte per cell counts the edges that met it.
//! 3. A cell met by exactly one edge, of vehicles `v < u`, that lies wholly inside the
//!    domain (its centre inside, no domain edge crossing it) and that their bisector
//!    really cuts (corners strictly on both sides) lies within the Voronoi cells of `v`
//!    and `u`: a third vehicle's cell meeting it would have an edge crossing it, which
//!    the walk would have met. So the owner of its centre (the backends' centre rule) is
//!    the nearer of the two by exact lattice distances, ties to `v`. The owner keeps the
//!    whole cell less the part beyond the bisector, which the other vehicle gains: one
//!    polygon (`halfsquare::square_part`, a triangle or a quadrilateral, cell-local
//!    coordinates), its moments shifted to each vehicle. The owner's centre-rule values
//!    stay, so the unsplit cells' sixth-of-mass term (`mod.rs`) completes its second
//!    moment; the part's moments, times φ at the centre, are taken from the owner and
//!    given to the other.
//! 4. Every other met cell goes to the per-cell path with both vehicles of each edge
//!    that met it: the set the per-cell path walks every polygon's edges to find.
//! 5. The counts are set back to zero, cell by cell from the records.
//!
//! The clean cells' corrections are added vehicle by vehicle, each vehicle's records in
//! the order of its edges: the same order for any thread count. The work is the Voronoi
//! cells and O(1) per cell an edge meets, with no per-cell state but the counts.
//!
//! One assumption beyond the per-cell path's: no Voronoi edge lies within rounding of
//! exactly [`split::PAD`] from a cell (where its two copies could meet the cell from one
//! side only); the per-cell path assumes only that rounding is far below `PAD`.

use glam::DVec2;
use rayon::prelude::*;

use crate::geometry::{HalfPlane, Moments};
use crate::grid::{Grid, LatticePoint};
use crate::Result;

use super::halfsquare;
use super::split::{self, Buckets, BOX_SIDE};

/// Cells per side of the square tiles that the per-cell tables (φ, the walk's counts) are
/// stored in: a walk along an edge, in any direction, stays in one cache line for several
/// cells, where a row-major table takes a new line at every row.
pub const TILE: u32 = 4;

/// The place of cell `cell` (row-major) of a `width`-wide grid in a tiled table: tiles in
/// row-major order, cells row-major within a tile.
pub fn tiled(cell: u32, width: u32) -> usize {
    let (i, j) = (cell % width, cell / width);
    let tiles_x = width.div_ceil(TILE) as usize;
    ((j / TILE) as usize * tiles_x + (i / TILE) as usize) * (TILE * TILE) as usize
        + ((j % TILE) * TILE + i % TILE) as usize
}

/// The length of a tiled table over a `width` × `height` grid (whole tiles).
pub fn tiled_len(width: u32, height: u32) -> usize {
    width.div_ceil(TILE) as usize * height.div_ceil(TILE) as usize * (TILE * TILE) as usize
}

/// How a cell an edge meets is taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Place {
    /// Wholly outside the domain (no domain edge crosses it, its centre outside): nothing.
    Outside,
    /// Wholly inside the domain: clean when one edge meets it and cuts it.
    Inside,
    /// A domain edge crosses it: the per-cell path.
    Boundary,
}

/// A clean cell's correction: the part of `cell` beyond the bisector from the owner of its
/// centre, with its moments about the owner and about the other vehicle (cell units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CleanCell {
    pub cell: u32,
    pub owner: u32,
    pub other: u32,
    pub about_owner: Moments,
    pub about_other: Moments,
}

/// The unit square's corners.
const CORNERS: [DVec2; 4] = [
    DVec2::new(0.0, 0.0),
    DVec2::new(1.0, 0.0),
    DVec2::new(1.0, 1.0),
    DVec2::new(0.0, 1.0),
];

/// The correction of cell `cell` (met by one edge only, wholly inside the domain) between
/// vehicles `v < u`, or `None` when their bisector does not cut its square (a line along a
/// side or through one corner, or one that passes within `PAD` only): then the per-cell
/// path takes it.
pub fn clean_cell(
    lattice: &[LatticePoint],
    width: u32,
    cell: u32,
    v: u32,
    u: u32,
) -> Option<CleanCell> {
    let (i, j) = (cell % width, cell / width);
    let corner = DVec2::new(f64::from(i), f64::from(j));
    let (lv, lu) = (lattice[v as usize], lattice[u as usize]);
    let (p, q) = (
        split::cell_point(lv) - corner,
        split::cell_point(lu) - corner,
    );
    let half = HalfPlane::nearer(p, q);
    let sides = CORNERS.map(|c| half.side(c));
    if !(sides.iter().any(|&s| s < 0.0) && sides.iter().any(|&s| s > 0.0)) {
        return None;
    }
    // The backends' owner of the centre: exact squared lattice distances, ties to the
    // lower index.
    let centre = [
        i64::from(Grid::centre_lattice(i)),
        i64::from(Grid::centre_lattice(j)),
    ];
    let d2 = |l: LatticePoint| {
        let (dx, dy) = (i64::from(l[0]) - centre[0], i64::from(l[1]) - centre[1]);
        (dx * dx + dy * dy) as u64
    };
    let v_owns = d2(lv) <= d2(lu);
    let (owner, other, po, pt, beyond) = if v_owns {
        (v, u, p, q, HalfPlane::nearer(q, p))
    } else {
        (u, v, q, p, half)
    };
    let m = halfsquare::square_part(&beyond, DVec2::ZERO);
    Some(CleanCell {
        cell,
        owner,
        other,
        about_owner: m.shifted(po),
        about_other: m.shifted(pt),
    })
}

/// Walks every Voronoi edge once (step 1 to 5 of the module docs): calls `clean` with each
/// clean cell's correction, vehicle by vehicle, and returns the other met cells' `(cell,
/// vehicle)` pairs, sorted and without repeats. `marks` (one byte per cell, [`tiled`],
/// [`tiled_len`] long) must be zero and is zero again on return.
#[allow(clippy::too_many_arguments)]
pub fn walk_edges(
    lattice: &[LatticePoint],
    alive: &[bool],
    buckets: &Buckets,
    width: u32,
    height: u32,
    marks: &mut [u8],
    place: impl Fn(u32) -> Place,
    mut clean: impl FnMut(&CleanCell) -> Result<()>,
) -> Result<Vec<(u32, u32)>> {
    let records: Vec<Vec<(u32, u32)>> = (0..lattice.len() as u32)
        .into_par_iter()
        .map_init(Vec::new, |labels, v| {
            let mut out = Vec::new();
            if !alive[v as usize] {
                return out;
            }
            let poly =
                split::voronoi_cell_labelled(v, lattice, buckets, width, height, labels, |_| {});
            let n = poly.len();
            for k in 0..n {
                let u = labels[k];
                if u != BOX_SIDE && u > v {
                    split::walk(poly[k], poly[(k + 1) % n], width, height, |c| {
                        out.push((c, u))
                    });
                }
            }
            out
        })
        .collect();
    for &(c, _) in records.iter().flatten() {
        let m = &mut marks[tiled(c, width)];
        *m = m.saturating_add(1);
    }
    let mut pairs = Vec::new();
    let mut walk = || -> Result<()> {
        for (v, list) in records.iter().enumerate() {
            let v = v as u32;
            for &(c, u) in list {
                let here = place(c);
                if here == Place::Outside {
                    continue;
                }
                if here == Place::Inside && marks[tiled(c, width)] == 1 {
                    if let Some(cc) = clean_cell(lattice, width, c, v, u) {
                        clean(&cc)?;
                        continue;
                    }
                }
                pairs.push((c, v));
                pairs.push((c, u));
            }
        }
        Ok(())
    };
    let result = walk();
    for &(c, _) in records.iter().flatten() {
        marks[tiled(c, width)] = 0;
    }
    result?;
    pairs.par_sort_unstable();
    pairs.dedup();
    Ok(pairs)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::SUBCELL;

    const S: i32 = SUBCELL as i32;

    #[test]
    fn a_clean_cell_moves_the_part_beyond_the_bisector() {
        // Vehicles at (0.5, 1.5) and (2.5, 1.5) cells: the bisector x = 1.5 halves column
        // 1. Cell (1, 1) on a 4-wide grid; its centre (1.5, 1.5) is a tie: vehicle 0 owns it.
        let lattice = [[S / 2, 3 * S / 2], [5 * S / 2, 3 * S / 2]];
        let c = clean_cell(&lattice, 4, 5, 0, 1).unwrap();
        assert_eq!((c.owner, c.other), (0, 1));
        // The right half [1.5, 2] × [1, 2]: area 1/2, centroid (1.75, 1.5).
        assert!((c.about_owner.area - 0.5).abs() < 1e-15);
        assert!((c.about_owner.centroid() - DVec2::new(1.25, 0.0)).length() < 1e-15);
        assert!((c.about_other.centroid() - DVec2::new(-0.75, 0.0)).length() < 1e-15);
        // Second moment about the other vehicle: ∫ over x' ∈ [-1, -0.5], y' ∈ [-0.5, 0.5].
        let want = (1.0 - 0.125) / 3.0 + 0.5 / 12.0;
        assert!((c.about_other.second - want).abs() < 1e-15, "{:?}", c);
        // Vehicle 0 one lattice unit farther left: vehicle 1 owns the centre and gives the
        // left half.
        let lattice = [[S / 2 - 1, 3 * S / 2], [5 * S / 2, 3 * S / 2]];
        let c = clean_cell(&lattice, 4, 5, 0, 1).unwrap();
        assert_eq!((c.owner, c.other), (1, 0));
        assert!(c.about_owner.centroid().x < -0.7);
    }

    #[test]
    fn tiles_place_every_cell_once() {
        for (w, h) in [(4u32, 4u32), (9, 5), (1, 7), (13, 1)] {
            let mut seen = vec![false; tiled_len(w, h)];
            for c in 0..w * h {
                let t = tiled(c, w);
                assert!(!seen[t], "{w}x{h}: cell {c} at {t} twice");
                seen[t] = true;
            }
        }
        // 9 wide: cell (5, 2) is in tile (1, 0), at row 2, column 1 of it.
        assert_eq!(tiled(2 * 9 + 5, 9), 16 + 2 * 4 + 1);
        // Cell (0, 4) is in the second row of tiles, which starts after 3 tiles.
        assert_eq!(tiled(4 * 9, 9), 3 * 16);
    }

    #[test]
    fn a_bisector_along_a_side_or_missing_the_square_is_not_clean() {
        // x = 1: along the side of cell (1, 0); cell (3, 0) lies wholly on one side.
        let lattice = [[S / 2, S / 2], [3 * S / 2, S / 2]];
        assert!(clean_cell(&lattice, 4, 1, 0, 1).is_none());
        assert!(clean_cell(&lattice, 4, 3, 0, 1).is_none());
        // A diagonal through one corner only (y = −x + 1 touches cell (1, 0) at (1, 0)).
        let lattice = [[0, 0], [S, S]];
        assert!(clean_cell(&lattice, 4, 1, 0, 1).is_none());
        assert!(clean_cell(&lattice, 4, 0, 0, 1).is_some());
    }
}
