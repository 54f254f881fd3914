//! Exact Voronoi cells (L2) of points clipped to a polygon, as polygons in world
//! coordinates: what the vector figures draw, and what exact-geometry code may reuse. It
//! depends on [`crate::geometry`] only.
//!
//! # How it works
//! Site `i`'s cell is found in two steps.
//! 1. Its convex cell inside the polygon's bounding box: the box (counter-clockwise) is
//!    clipped by the bisector half-planes [`HalfPlane::nearer`] of site `i` against the
//!    other sites, nearest buckets first. The sites sit in a uniform bucket grid (about two
//!    per bucket) and are visited ring by ring around `i`'s bucket. A site at distance `d`
//!    can only cut a cell whose vertices all lie within `R` of `p_i` if `d ≤ 2R` (its
//!    bisector is `d / 2` away), and every site of ring `r ≥ 1` is at least `(r − 1)·s`
//!    away (`s` the bucket side), so the search stops at the first ring with
//!    `(r − 1)·s > 2R`: a cell costs its neighbours, not n.
//! 2. That convex cell intersected with the polygon: the polygon clipped by the convex
//!    cell's edges, in order from its lowest-then-leftmost vertex ([`geometry::clip_all`],
//!    Sutherland–Hodgman: for a non-convex polygon the output may hold zero-area edges
//!    along a cell edge, which bound no area).
//!
//! Coincident sites: ties go to the lowest index, as in the discrete problem, so the cell
//! of a site that shares its position with a lower-indexed one is empty. Obstacles are not
//! cut out: callers draw them over the cells.

use glam::DVec2;

use crate::geometry::{self, HalfPlane};

/// A uniform grid of buckets over a point set, for nearest-first searches.
struct Buckets {
    origin: DVec2,
    side: f64,
    nx: usize,
    ny: usize,
    /// Per bucket (row-major), the indices of its points in increasing order.
    members: Vec<Vec<usize>>,
}

impl Buckets {
    fn new(points: &[DVec2]) -> Buckets {
        let (lo, hi) = geometry::bounding_box(points);
        let extent = (hi - lo).max(DVec2::ZERO);
        let n = points.len().max(1) as f64;
        // About two points per bucket over the box's area; a degenerate box (points on a
        // line or one point) gets buckets along its longer side.
        let longer = extent.x.max(extent.y);
        let mut side = (extent.x * extent.y * 2.0 / n).sqrt();
        if side.is_nan() || side <= longer / n {
            side = (longer * 2.0 / n).max(f64::MIN_POSITIVE);
        }
        if !side.is_finite() || side <= 0.0 {
            side = 1.0;
        }
        let count = |e: f64| ((e / side).floor() as usize).saturating_add(1).min(1 << 16);
        let (nx, ny) = (count(extent.x), count(extent.y));
        let mut members = vec![Vec::new(); nx * ny];
        let mut b = Buckets {
            origin: lo,
            side,
            nx,
            ny,
            members: Vec::new(),
        };
        for (k, &p) in points.iter().enumerate() {
            let (i, j) = b.bucket_of(p);
            members[j * nx + i].push(k);
        }
        b.members = members;
        b
    }

    fn bucket_of(&self, p: DVec2) -> (usize, usize) {
        let q = (p - self.origin) / self.side;
        let clamp = |v: f64, n: usize| (v.max(0.0) as usize).min(n - 1);
        (clamp(q.x, self.nx), clamp(q.y, self.ny))
    }

    /// The points of the buckets at Chebyshev distance exactly `r` from `(ci, cj)`, or
    /// `None` when the ring lies wholly outside the grid.
    fn ring(&self, (ci, cj): (usize, usize), r: usize, out: &mut Vec<usize>) -> bool {
        out.clear();
        let (ci, cj, r) = (ci as i64, cj as i64, r as i64);
        let (nx, ny) = (self.nx as i64, self.ny as i64);
        if ci - r < 0 && cj - r < 0 && ci + r >= nx && cj + r >= ny {
            return false;
        }
        let mut push = |i: i64, j: i64| {
            if (0..nx).contains(&i) && (0..ny).contains(&j) {
                out.extend_from_slice(&self.members[(j * nx + i) as usize]);
            }
        };
        if r == 0 {
            push(ci, cj);
            return true;
        }
        for i in ci - r..=ci + r {
            push(i, cj - r);
            push(i, cj + r);
        }
        for j in cj - r + 1..cj + r {
            push(ci - r, j);
            push(ci + r, j);
        }
        true
    }
}

/// The largest distance from `p` to a vertex of `poly`.
fn reach(poly: &[DVec2], p: DVec2) -> f64 {
    poly.iter().map(|&v| (v - p).length()).fold(0.0, f64::max)
}

/// The half-planes inside the edges of the convex counter-clockwise polygon `cell`, from
/// its lowest (then leftmost) vertex on.
pub fn edge_half_planes(cell: &[DVec2]) -> Vec<HalfPlane> {
    let n = cell.len();
    let start = (0..n)
        .min_by(|&a, &b| {
            (cell[a].y, cell[a].x)
                .partial_cmp(&(cell[b].y, cell[b].x))
                .unwrap_or(std::cmp::Ordering::Equal)
        })
        .unwrap_or(0);
    (0..n)
        .map(|k| {
            let (a, b) = (cell[(start + k) % n], cell[(start + k + 1) % n]);
            let d = b - a;
            HalfPlane {
                point: a,
                normal: DVec2::new(d.y, -d.x),
            }
        })
        .filter(|h| h.normal != DVec2::ZERO)
        .collect()
}

/// The box `[lo, hi]` counter-clockwise.
fn box_polygon(lo: DVec2, hi: DVec2) -> Vec<DVec2> {
    vec![lo, DVec2::new(hi.x, lo.y), hi, DVec2::new(lo.x, hi.y)]
}

/// Each site's Voronoi cell inside `boundary`'s bounding box: a convex polygon,
/// counter-clockwise, empty for a site that coincides with a lower-indexed one (see the
/// module docs for the search).
pub fn convex_cells(boundary: &[DVec2], sites: &[DVec2]) -> Vec<Vec<DVec2>> {
    if sites.is_empty() || boundary.len() < 3 {
        return vec![Vec::new(); sites.len()];
    }
    let (lo, hi) = geometry::bounding_box(boundary);
    let frame = box_polygon(lo, hi);
    let buckets = Buckets::new(sites);
    let mut ring = Vec::new();
    let (mut next, mut order) = (Vec::new(), Vec::new());
    sites
        .iter()
        .enumerate()
        .map(|(i, &p)| {
            let mut cell = frame.clone();
            let centre = buckets.bucket_of(p);
            let mut r = 0usize;
            'rings: loop {
                let radius = 2.0 * reach(&cell, p);
                if r >= 1 && (r - 1) as f64 * buckets.side > radius {
                    break;
                }
                if !buckets.ring(centre, r, &mut ring) {
                    break;
                }
                // Nearest first within the ring (ties by index), so the cell shrinks fast.
                order.clear();
                order.extend(
                    ring.iter()
                        .filter(|&&j| j != i)
                        .map(|&j| ((sites[j] - p).length_squared(), j)),
                );
                order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                for &(d2, j) in &order {
                    if d2 == 0.0 {
                        if j < i {
                            cell.clear();
                            break 'rings;
                        }
                        continue;
                    }
                    if d2.sqrt() > 2.0 * reach(&cell, p) {
                        continue;
                    }
                    geometry::clip(&cell, &HalfPlane::nearer(p, sites[j]), &mut next);
                    std::mem::swap(&mut cell, &mut next);
                    if cell.is_empty() {
                        break 'rings;
                    }
                }
                r += 1;
            }
            cell
        })
        .collect()
}

/// Each site's Voronoi cell clipped to the polygon `boundary`: the convex cell of
/// [`convex_cells`] intersected with `boundary` (obstacles not cut out). A cell is empty
/// when its site coincides with a lower-indexed one or the cell misses the polygon.
pub fn cells(boundary: &[DVec2], sites: &[DVec2]) -> Vec<Vec<DVec2>> {
    convex_cells(boundary, sites)
        .iter()
        .map(|cell| clip_to(boundary, cell))
        .collect()
}

/// `boundary` clipped to the convex counter-clockwise polygon `cell` (empty when `cell`
/// is).
pub fn clip_to(boundary: &[DVec2], cell: &[DVec2]) -> Vec<DVec2> {
    if cell.len() < 3 {
        return Vec::new();
    }
    let out = geometry::clip_all(boundary, edge_half_planes(cell));
    if geometry::signed_area(&out) == 0.0 {
        Vec::new()
    } else {
        out
    }
}
