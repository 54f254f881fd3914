//! The density grid and the fixed-point lattice every backend computes on.
//!
//! # How it works
//! The domain's bounding box is covered by square cells of side `h = longer side /
//! resolution` (REFERENCE.md). Positions that take part in comparisons (cell centres,
//! polygon vertices, vehicle positions) live on a finer integer *lattice* of pitch
//! `u = h / 2^16`: cell `i`'s centre is at lattice coordinate `i·2^16 + 2^15`, and vehicles
//! are snapped to the nearest lattice point after every update. Squared distances and
//! point-in-polygon cross products are then exact integer arithmetic (64-bit; emulated with
//! pairs of `u32` in WGSL), so the CPU and GPU backends agree on every owner and every
//! inside/outside decision by construction, not by luck of rounding.
//!
//! Lattice coordinates are non-negative and below `2^30` (resolution at most 16384), so
//! coordinate differences fit in `i32` and their squares in `u64` (distances are compared
//! through `metric::key`).

use glam::DVec2;

/// Bits of sub-cell precision in the lattice.
pub const SUBCELL_BITS: u32 = 16;
/// Lattice units per cell side.
pub const SUBCELL: i64 = 1 << SUBCELL_BITS;
/// Largest supported resolution (cells along the longer side), so lattice coordinates
/// stay below 2^30.
pub const MAX_RESOLUTION: u32 = 16384;

/// A point on the lattice, in lattice units from the grid origin.
pub type LatticePoint = [i32; 2];

/// The cell grid over the domain's bounding box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    /// World coordinates of the grid's lower-left corner.
    pub origin: DVec2,
    /// Side of one cell, in world units.
    pub cell_size: f64,
    /// Cells along x.
    pub width: u32,
    /// Cells along y.
    pub height: u32,
}

impl Grid {
    /// The grid of `resolution` cells along the longer side of the box `[min, max]`.
    pub fn covering(min: DVec2, max: DVec2, resolution: u32) -> Grid {
        let extent = max - min;
        let longer = extent.x.max(extent.y);
        let cell_size = longer / f64::from(resolution);
        // The longer side gets exactly `resolution` cells; the shorter one enough to cover
        // it (a relative slack of 1e-9 keeps round-off from adding a sliver column).
        let cells_along = |side: f64| -> u32 {
            if side >= longer {
                resolution
            } else {
                ((side / cell_size) * (1.0 - 1e-9)).ceil().max(1.0) as u32
            }
        };
        Grid {
            origin: min,
            cell_size,
            width: cells_along(extent.x),
            height: cells_along(extent.y),
        }
    }

    /// Number of cells.
    pub fn cells(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// World length of one lattice unit.
    pub fn unit(&self) -> f64 {
        self.cell_size / SUBCELL as f64
    }

    /// Largest lattice coordinate along x and y (the far edge of the grid).
    pub fn lattice_extent(&self) -> [i32; 2] {
        [
            (i64::from(self.width) * SUBCELL) as i32,
            (i64::from(self.height) * SUBCELL) as i32,
        ]
    }

    /// The lattice point nearest `p`, clamped to the grid's box.
    pub fn snap(&self, p: DVec2) -> LatticePoint {
        let [ex, ey] = self.lattice_extent();
        let l = (p - self.origin) / self.unit();
        let clamp = |v: f64, hi: i32| -> i32 {
            if v.is_nan() {
                0
            } else {
                v.round().clamp(0.0, f64::from(hi)) as i32
            }
        };
        [clamp(l.x, ex), clamp(l.y, ey)]
    }

    /// World coordinates of a lattice point.
    pub fn to_world(&self, p: LatticePoint) -> DVec2 {
        self.origin + DVec2::new(f64::from(p[0]), f64::from(p[1])) * self.unit()
    }

    /// `p` moved to the nearest lattice point inside the grid's box.
    pub fn snapped(&self, p: DVec2) -> DVec2 {
        self.to_world(self.snap(p))
    }

    /// Lattice coordinate of the centre of cell column (or row) `i`.
    pub fn centre_lattice(i: u32) -> i32 {
        (i64::from(i) * SUBCELL + SUBCELL / 2) as i32
    }

    /// World coordinates of the centre of cell `(i, j)`.
    pub fn cell_centre(&self, i: u32, j: u32) -> DVec2 {
        self.origin + (DVec2::new(f64::from(i), f64::from(j)) + 0.5) * self.cell_size
    }

    /// The cell containing world point `p`, if it lies in the grid.
    pub fn cell_of(&self, p: DVec2) -> Option<(u32, u32)> {
        let c = (p - self.origin) / self.cell_size;
        if c.x < 0.0 || c.y < 0.0 {
            return None;
        }
        let (i, j) = (c.x.floor() as u64, c.y.floor() as u64);
        (i < u64::from(self.width) && j < u64::from(self.height)).then_some((i as u32, j as u32))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn longer_side_gets_the_resolution_and_shorter_side_covers() {
        let g = Grid::covering(DVec2::ZERO, DVec2::new(3.0, 1.0), 300);
        assert_eq!((g.width, g.height), (300, 100));
        let g = Grid::covering(DVec2::ZERO, DVec2::new(1.0, 1.05), 100);
        assert_eq!((g.width, g.height), (96, 100));
        assert!(f64::from(g.width) * g.cell_size >= 1.0);
    }

    #[test]
    fn snapping_is_idempotent_and_clamped() {
        let g = Grid::covering(DVec2::ZERO, DVec2::ONE, 64);
        let p = g.snapped(DVec2::new(0.123456789, 0.987654321));
        assert_eq!(g.snapped(p), p);
        assert!((p - DVec2::new(0.123456789, 0.987654321)).length() <= g.unit());
        assert_eq!(g.snap(DVec2::new(-5.0, 9.0)), [0, 64 << 16]);
        assert_eq!(g.snap(DVec2::new(f64::NAN, 0.0)), [0, 0]);
    }

    #[test]
    fn cell_centres_are_on_the_lattice() {
        let g = Grid::covering(DVec2::new(-1.0, 2.0), DVec2::new(1.0, 3.0), 32);
        let c = g.cell_centre(3, 5);
        assert_eq!(
            g.snap(c),
            [Grid::centre_lattice(3), Grid::centre_lattice(5)]
        );
        assert_eq!(g.cell_of(c), Some((3, 5)));
    }
}
