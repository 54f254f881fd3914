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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Moments;
    use crate::rng::SplitMix64;

    /// The convex cell by brute force: the box clipped against every other site, in
    /// index order.
    fn brute(boundary: &[DVec2], sites: &[DVec2], i: usize) -> Vec<DVec2> {
        let (lo, hi) = geometry::bounding_box(boundary);
        if sites[..i].contains(&sites[i]) {
            return Vec::new();
        }
        geometry::clip_all(
            &box_polygon(lo, hi),
            sites
                .iter()
                .enumerate()
                .filter(|&(j, &q)| j != i && q != sites[i])
                .map(|(_, &q)| HalfPlane::nearer(sites[i], q)),
        )
    }

    /// The polygon's corners: near-repeated vertices (within `tol`) merged, and vertices
    /// within `tol` of the segment between their neighbours (a straight angle, which bounds
    /// the same region with or without them) dropped, cyclically.
    fn dedup(poly: &[DVec2], tol: f64) -> Vec<DVec2> {
        let mut out: Vec<DVec2> = Vec::new();
        for &v in poly {
            if out.last().is_none_or(|&l| (l - v).length() > tol) {
                out.push(v);
            }
        }
        while out.len() > 1 && (out[0] - out[out.len() - 1]).length() <= tol {
            out.pop();
        }
        let straight = |a: DVec2, v: DVec2, b: DVec2| {
            let d = b - a;
            let t = ((v - a).dot(d) / d.length_squared()).clamp(0.0, 1.0);
            (a + d * t - v).length() <= tol
        };
        let mut k = 0;
        while out.len() > 3 && k < out.len() {
            let n = out.len();
            if straight(out[(k + n - 1) % n], out[k], out[(k + 1) % n]) {
                out.remove(k);
                k = 0;
            } else {
                k += 1;
            }
        }
        out
    }

    /// Whether `a` and `b` are the same cyclic vertex sequence within `tol`.
    fn same_polygon(a: &[DVec2], b: &[DVec2], tol: f64) -> bool {
        let (a, b) = (dedup(a, tol), dedup(b, tol));
        if a.len() != b.len() {
            return false;
        }
        if a.is_empty() {
            return true;
        }
        (0..b.len()).any(|s| (0..a.len()).all(|k| (a[k] - b[(s + k) % b.len()]).length() <= tol))
    }

    fn random_sites(n: usize, seed: u64, lo: DVec2, hi: DVec2) -> Vec<DVec2> {
        let mut rng = SplitMix64::new(seed);
        (0..n)
            .map(|_| lo + (hi - lo) * DVec2::new(rng.next_f64(), rng.next_f64()))
            .collect()
    }

    #[test]
    fn cells_equal_brute_force_clipping() {
        let boundary = box_polygon(DVec2::new(-1.0, 2.0), DVec2::new(3.0, 4.5));
        for (n, seed) in [(1, 1), (2, 2), (7, 3), (60, 4), (400, 5)] {
            let mut sites = random_sites(n, seed, DVec2::new(-1.0, 2.0), DVec2::new(3.0, 4.5));
            if n > 7 {
                // Clustered sites and a coincident pair.
                sites[3] = sites[1];
                for s in sites.iter_mut().take(n / 2).skip(10) {
                    *s = DVec2::new(-0.9, 2.1) + (*s - DVec2::new(-1.0, 2.0)) * 0.01;
                }
            }
            let fast = convex_cells(&boundary, &sites);
            let mut area = 0.0;
            for (i, cell) in fast.iter().enumerate() {
                let reference = brute(&boundary, &sites, i);
                assert!(
                    same_polygon(cell, &reference, 1e-9),
                    "n {n}, cell {i}: {cell:?} vs {reference:?}"
                );
                area += geometry::signed_area(cell);
            }
            assert!((area - 10.0).abs() < 1e-9, "cells tile the box: {area}");
            if n > 7 {
                assert!(fast[3].is_empty() && !fast[1].is_empty());
            }
        }
    }

    #[test]
    fn the_comparator_tells_polygons_apart() {
        let square = box_polygon(DVec2::ZERO, DVec2::ONE);
        let mut rotated = square.clone();
        rotated.rotate_left(1);
        assert!(same_polygon(&square, &rotated, 1e-9));
        let mut moved = square.clone();
        moved[2].x += 1e-8;
        assert!(!same_polygon(&square, &moved, 1e-9));
        assert!(!same_polygon(&square, &square[..3], 1e-9));
        let mut reversed = square.clone();
        reversed.reverse();
        assert!(!same_polygon(&square, &reversed, 1e-9));
        // A vertex in the middle of an edge bounds the same region; one 1e-8 off it does
        // not.
        let mut straight = square.clone();
        straight.insert(1, DVec2::new(0.5, 0.0));
        assert!(same_polygon(&square, &straight, 1e-9));
        straight[1].y -= 1e-8;
        assert!(!same_polygon(&square, &straight, 1e-9));
    }

    #[test]
    fn clipped_cells_of_a_non_convex_domain_have_its_area() {
        // An L shape: the cells' areas add up to the domain's, each cell's moments are
        // those of the brute-force clip of the domain.
        let l = vec![
            DVec2::new(0.0, 0.0),
            DVec2::new(2.0, 0.0),
            DVec2::new(2.0, 1.0),
            DVec2::new(1.0, 1.0),
            DVec2::new(1.0, 2.0),
            DVec2::new(0.0, 2.0),
        ];
        let mut sites = random_sites(200, 9, DVec2::ZERO, DVec2::splat(2.0));
        sites.retain(|&p| geometry::contains(&l, p));
        let cells = cells(&l, &sites);
        let total: f64 = cells.iter().map(|c| geometry::signed_area(c)).sum();
        assert!((total - 3.0).abs() < 1e-9, "{total}");
        for (i, cell) in cells.iter().enumerate() {
            let halves = sites
                .iter()
                .enumerate()
                .filter(|&(j, _)| j != i)
                .map(|(_, &q)| HalfPlane::nearer(sites[i], q));
            let reference = Moments::of_polygon(&geometry::clip_all(&l, halves), DVec2::ZERO);
            let m = Moments::of_polygon(cell, DVec2::ZERO);
            assert!((m.area - reference.area).abs() < 1e-12, "cell {i}");
            assert!((m.first - reference.first).length() < 1e-12, "cell {i}");
        }
    }

    #[test]
    fn sites_on_a_line_and_one_site() {
        let boundary = box_polygon(DVec2::ZERO, DVec2::new(4.0, 1.0));
        let sites: Vec<DVec2> = (0..4).map(|k| DVec2::new(k as f64 + 0.5, 0.5)).collect();
        let c = cells(&boundary, &sites);
        for (k, cell) in c.iter().enumerate() {
            let want = box_polygon(DVec2::new(k as f64, 0.0), DVec2::new(k as f64 + 1.0, 1.0));
            assert!(same_polygon(cell, &want, 1e-12), "{k}: {cell:?}");
        }
        let one = cells(&boundary, &sites[..1]);
        assert!(same_polygon(&one[0], &boundary, 0.0));
        assert!(cells(&boundary, &[]).is_empty());
    }
}
