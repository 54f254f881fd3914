//! Polygon checks on world coordinates: area, simplicity, containment.
//!
//! These run once, when a scenario is validated. The per-cell inside test that the
//! backends use is exact integer arithmetic on lattice coordinates
//! (`cpu::rasterize::inside`, twin of `shaders/rasterize.wgsl`).

use glam::DVec2;

/// Signed area (positive when counter-clockwise), by the shoelace formula (seed IV-B),
/// taken about the first vertex so that a polygon far from the origin loses no precision
/// (the plain formula cancels terms of size |x|² down to the area).
pub fn signed_area(poly: &[DVec2]) -> f64 {
    let Some(&o) = poly.first() else {
        return 0.0;
    };
    let n = poly.len();
    (0..n)
        .map(|k| (poly[k] - o).perp_dot(poly[(k + 1) % n] - o))
        .sum::<f64>()
        / 2.0
}

/// Whether lattice point `p` lies on the closed segment `ab` (exact integer arithmetic).
pub fn on_lattice_segment(a: [i32; 2], b: [i32; 2], p: [i32; 2]) -> bool {
    let d = |u: [i32; 2], v: [i32; 2]| {
        [
            i64::from(v[0]) - i64::from(u[0]),
            i64::from(v[1]) - i64::from(u[1]),
        ]
    };
    let (ab, ap) = (d(a, b), d(a, p));
    ab[0] * ap[1] - ab[1] * ap[0] == 0
        && p[0] >= a[0].min(b[0])
        && p[0] <= a[0].max(b[0])
        && p[1] >= a[1].min(b[1])
        && p[1] <= a[1].max(b[1])
}

fn orientation(a: DVec2, b: DVec2, c: DVec2) -> f64 {
    (b - a).perp_dot(c - a)
}

fn on_segment(a: DVec2, b: DVec2, p: DVec2) -> bool {
    p.x >= a.x.min(b.x) && p.x <= a.x.max(b.x) && p.y >= a.y.min(b.y) && p.y <= a.y.max(b.y)
}

/// Whether closed segments `ab` and `cd` share a point.
pub fn segments_touch(a: DVec2, b: DVec2, c: DVec2, d: DVec2) -> bool {
    let (o1, o2) = (orientation(a, b, c), orientation(a, b, d));
    let (o3, o4) = (orientation(c, d, a), orientation(c, d, b));
    if ((o1 > 0.0 && o2 < 0.0) || (o1 < 0.0 && o2 > 0.0))
        && ((o3 > 0.0 && o4 < 0.0) || (o3 < 0.0 && o4 > 0.0))
    {
        return true;
    }
    (o1 == 0.0 && on_segment(a, b, c))
        || (o2 == 0.0 && on_segment(a, b, d))
        || (o3 == 0.0 && on_segment(c, d, a))
        || (o4 == 0.0 && on_segment(c, d, b))
}

/// The first pair of edges `(k, m)` that make `poly` non-simple: non-adjacent edges that
/// touch, or adjacent edges that fold back onto each other. Repeated vertices count.
pub fn self_intersection(poly: &[DVec2]) -> Option<(usize, usize)> {
    let n = poly.len();
    let edge = |k: usize| (poly[k], poly[(k + 1) % n]);
    for k in 0..n {
        let (a, b) = edge(k);
        if a == b {
            return Some((k, k));
        }
        for m in k + 1..n {
            let (c, d) = edge(m);
            let adjacent = m == k + 1 || (k == 0 && m == n - 1);
            if adjacent {
                // Adjacent edges share one vertex; they fail only when collinear and
                // overlapping beyond it.
                let (shared, other_k, other_m) = if m == k + 1 { (b, a, d) } else { (a, b, c) };
                if orientation(other_k, shared, other_m) == 0.0
                    && (other_k - shared).dot(other_m - shared) > 0.0
                {
                    return Some((k, m));
                }
            } else if segments_touch(a, b, c, d) {
                return Some((k, m));
            }
        }
    }
    None
}

/// Even-odd point-in-polygon test in world coordinates (for validation only).
pub fn contains(poly: &[DVec2], p: DVec2) -> bool {
    let n = poly.len();
    let mut inside = false;
    for k in 0..n {
        let (a, b) = (poly[k], poly[(k + 1) % n]);
        if (a.y > p.y) != (b.y > p.y) {
            let x = a.x + (p.y - a.y) * (b.x - a.x) / (b.y - a.y);
            if p.x < x {
                inside = !inside;
            }
        }
    }
    inside
}

/// Whether polygon `inner` lies inside `outer`: every vertex inside and no edges crossing.
pub fn polygon_inside(inner: &[DVec2], outer: &[DVec2]) -> bool {
    let (ni, no) = (inner.len(), outer.len());
    inner.iter().all(|&p| contains(outer, p))
        && (0..ni).all(|k| {
            (0..no).all(|m| {
                !segments_touch(inner[k], inner[(k + 1) % ni], outer[m], outer[(m + 1) % no])
            })
        })
}

/// Axis-aligned bounding box `(min, max)` of a point set.
pub fn bounding_box(points: &[DVec2]) -> (DVec2, DVec2) {
    points.iter().fold(
        (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)),
        |(lo, hi), &p| (lo.min(p), hi.max(p)),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> Vec<DVec2> {
        vec![
            DVec2::new(0.0, 0.0),
            DVec2::new(1.0, 0.0),
            DVec2::new(1.0, 1.0),
            DVec2::new(0.0, 1.0),
        ]
    }

    #[test]
    fn area_of_a_square() {
        assert_eq!(signed_area(&square()), 1.0);
    }

    #[test]
    fn bow_tie_is_not_simple_and_square_is() {
        assert_eq!(self_intersection(&square()), None);
        let mut bow = square();
        bow.swap(2, 3);
        assert!(self_intersection(&bow).is_some());
        let spike = vec![
            DVec2::ZERO,
            DVec2::new(2.0, 0.0),
            DVec2::new(1.0, 0.0),
            DVec2::new(1.0, 1.0),
        ];
        assert!(self_intersection(&spike).is_some());
    }

    #[test]
    fn area_far_from_the_origin_is_exact() {
        let far: Vec<DVec2> = square().iter().map(|&p| p + 1e8).collect();
        assert_eq!(signed_area(&far), 1.0);
    }

    #[test]
    fn lattice_segment_holds_its_ends_and_points_between() {
        let (a, b) = ([0, 0], [4, 2]);
        assert!(on_lattice_segment(a, b, [2, 1]));
        assert!(on_lattice_segment(a, b, a) && on_lattice_segment(a, b, b));
        assert!(!on_lattice_segment(a, b, [6, 3]));
        assert!(!on_lattice_segment(a, b, [2, 2]));
    }

    #[test]
    fn containment() {
        let s = square();
        assert!(contains(&s, DVec2::splat(0.5)));
        assert!(!contains(&s, DVec2::new(1.5, 0.5)));
        let hole: Vec<DVec2> = s.iter().map(|&p| p * 0.2 + 0.4).collect();
        assert!(polygon_inside(&hole, &s));
        let out: Vec<DVec2> = s.iter().map(|&p| p + 0.5).collect();
        assert!(!polygon_inside(&out, &s));
    }
}
