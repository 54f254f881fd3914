//! Polygon geometry in world coordinates: area, simplicity and containment checks,
//! clipping by half-planes and exact moments.
//!
//! The checks run once, when a scenario is validated. The per-cell inside test that the
//! backends use is exact integer arithmetic on lattice coordinates
//! (`cpu::rasterize::inside`, twin of `shaders/rasterize.wgsl`).
//!
//! Clipping ([`clip`]) is Sutherland–Hodgman against one half-plane at a time. Any simple
//! polygon, convex or not, can be clipped: where the kept part falls apart, the output
//! joins its pieces by edges that run along the clipping line and back, which bound no
//! area, so the [`Moments`] of the output (seed IV-B: Green's theorem over the edges) are
//! exactly those of the kept part. A Voronoi cell clipped to a domain is the domain clipped
//! by the bisector half-planes of the cell's vehicle against the others.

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

/// The points `x` with `normal · (x − point) ≤ 0`: the closed half-plane on the side of
/// `point`'s line away from `normal`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HalfPlane {
    pub point: DVec2,
    pub normal: DVec2,
}

impl HalfPlane {
    /// The points at least as near to `p` as to `q`: bounded by their perpendicular
    /// bisector.
    pub fn nearer(p: DVec2, q: DVec2) -> HalfPlane {
        HalfPlane {
            point: (p + q) * 0.5,
            normal: q - p,
        }
    }

    /// `normal · (x − point)`: negative inside, zero on the line, positive outside.
    pub fn side(&self, x: DVec2) -> f64 {
        self.normal.dot(x - self.point)
    }
}

/// The part of `poly` inside `half` (Sutherland–Hodgman), into `out` (cleared first). The
/// output may hold edges of zero area along the clipping line (see the module docs).
pub fn clip(poly: &[DVec2], half: &HalfPlane, out: &mut Vec<DVec2>) {
    out.clear();
    let n = poly.len();
    for k in 0..n {
        let (a, b) = (poly[k], poly[(k + 1) % n]);
        let (sa, sb) = (half.side(a), half.side(b));
        if sa <= 0.0 {
            out.push(a);
        }
        if (sa < 0.0 && sb > 0.0) || (sa > 0.0 && sb < 0.0) {
            out.push(a + (b - a) * (sa / (sa - sb)));
        }
    }
}

/// The part of `poly` inside every one of `halves`.
pub fn clip_all(poly: &[DVec2], halves: impl IntoIterator<Item = HalfPlane>) -> Vec<DVec2> {
    let (mut cur, mut next) = (poly.to_vec(), Vec::with_capacity(poly.len() + 4));
    for half in halves {
        if cur.is_empty() {
            break;
        }
        clip(&cur, &half, &mut next);
        std::mem::swap(&mut cur, &mut next);
    }
    cur
}

/// [`clip_all`] into `a`, with `b` as scratch, so a loop over many polygons reuses two
/// buffers.
pub fn clip_all_into(poly: &[DVec2], halves: &[HalfPlane], a: &mut Vec<DVec2>, b: &mut Vec<DVec2>) {
    a.clear();
    a.extend_from_slice(poly);
    for half in halves {
        if a.is_empty() {
            break;
        }
        clip(a, half, b);
        std::mem::swap(a, b);
    }
}

/// The four half-planes of the box `[lo, hi]`: its left, bottom, right and top sides.
pub fn box_halves(lo: DVec2, hi: DVec2) -> [HalfPlane; 4] {
    [
        HalfPlane {
            point: lo,
            normal: DVec2::new(-1.0, 0.0),
        },
        HalfPlane {
            point: lo,
            normal: DVec2::new(0.0, -1.0),
        },
        HalfPlane {
            point: hi,
            normal: DVec2::new(1.0, 0.0),
        },
        HalfPlane {
            point: hi,
            normal: DVec2::new(0.0, 1.0),
        },
    ]
}

/// Exact integrals over a region, about an origin `o`: `area = ∫ dq`,
/// `first = ∫ (q − o) dq`, `second = ∫ |q − o|² dq`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Moments {
    pub area: f64,
    pub first: DVec2,
    pub second: f64,
}

impl Moments {
    /// The moments of the region bounded by `poly` (counter-clockwise gives positive
    /// area, clockwise negative), about `o`, by Green's theorem over its edges.
    pub fn of_polygon(poly: &[DVec2], o: DVec2) -> Moments {
        let n = poly.len();
        let mut m = Moments::default();
        for k in 0..n {
            let (a, b) = (poly[k] - o, poly[(k + 1) % n] - o);
            let c = a.perp_dot(b);
            m.area += c;
            m.first += (a + b) * c;
            m.second += (a.x * a.x + a.x * b.x + b.x * b.x + a.y * a.y + a.y * b.y + b.y * b.y) * c;
        }
        Moments {
            area: m.area / 2.0,
            first: m.first / 6.0,
            second: m.second / 12.0,
        }
    }

    /// The same region's moments about `o + shift`.
    pub fn shifted(&self, shift: DVec2) -> Moments {
        Moments {
            area: self.area,
            first: self.first - shift * self.area,
            second: self.second - 2.0 * shift.dot(self.first) + shift.length_squared() * self.area,
        }
    }

    /// The centroid, relative to the origin the moments are taken about.
    pub fn centroid(&self) -> DVec2 {
        self.first / self.area
    }
}

impl std::ops::Add for Moments {
    type Output = Moments;
    fn add(self, r: Moments) -> Moments {
        Moments {
            area: self.area + r.area,
            first: self.first + r.first,
            second: self.second + r.second,
        }
    }
}

impl std::ops::Sub for Moments {
    type Output = Moments;
    fn sub(self, r: Moments) -> Moments {
        Moments {
            area: self.area - r.area,
            first: self.first - r.first,
            second: self.second - r.second,
        }
    }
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

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()))
    }

    #[test]
    fn moments_of_a_rectangle_are_its_closed_forms() {
        // [1, 4] × [2, 3]: area 3, centroid (2.5, 2.5); about its centroid the second
        // moment is A·(w² + h²)/12 = 3·(9 + 1)/12.
        let r = [
            DVec2::new(1.0, 2.0),
            DVec2::new(4.0, 2.0),
            DVec2::new(4.0, 3.0),
            DVec2::new(1.0, 3.0),
        ];
        let m = Moments::of_polygon(&r, DVec2::ZERO);
        assert!(close(m.area, 3.0));
        assert!(close(m.centroid().x, 2.5) && close(m.centroid().y, 2.5));
        let c = m.shifted(DVec2::splat(2.5));
        assert!(close(c.second, 2.5), "{}", c.second);
        assert!(c.first.length() < 1e-12);
        let direct = Moments::of_polygon(&r, DVec2::splat(2.5));
        assert!(close(direct.second, c.second) && close(direct.area, c.area));
        // Clockwise: every moment changes sign.
        let mut cw = r;
        cw.reverse();
        assert!(close(Moments::of_polygon(&cw, DVec2::ZERO).area, -3.0));
    }

    #[test]
    fn clipping_a_square_by_its_diagonal_keeps_a_triangle() {
        // x + y ≤ 1 keeps the triangle (0,0), (1,0), (0,1): area 1/2, centroid (1/3, 1/3).
        let half = HalfPlane {
            point: DVec2::new(0.5, 0.5),
            normal: DVec2::new(1.0, 1.0),
        };
        let mut out = Vec::new();
        clip(&square(), &half, &mut out);
        let m = Moments::of_polygon(&out, DVec2::ZERO);
        assert!(close(m.area, 0.5));
        assert!(close(m.centroid().x, 1.0 / 3.0) && close(m.centroid().y, 1.0 / 3.0));
        // Wholly inside and wholly outside.
        let all = HalfPlane {
            point: DVec2::splat(2.0),
            normal: DVec2::X,
        };
        clip(&square(), &all, &mut out);
        assert_eq!(out, square());
        let none = HalfPlane {
            point: DVec2::splat(-1.0),
            normal: DVec2::X,
        };
        clip(&square(), &none, &mut out);
        assert!(out.is_empty());
    }

    #[test]
    fn clipping_a_non_convex_polygon_that_falls_apart_keeps_both_pieces() {
        // A U shape: [0,3]×[0,1] with two arms [0,1]×[1,3] and [2,3]×[1,3] (area 7).
        // Keeping y ≥ 2 leaves the arms' tops, two unit squares, area 2, centroid (1.5, 2.5).
        let u = [
            DVec2::new(0.0, 0.0),
            DVec2::new(3.0, 0.0),
            DVec2::new(3.0, 3.0),
            DVec2::new(2.0, 3.0),
            DVec2::new(2.0, 1.0),
            DVec2::new(1.0, 1.0),
            DVec2::new(1.0, 3.0),
            DVec2::new(0.0, 3.0),
        ];
        assert!(close(Moments::of_polygon(&u, DVec2::ZERO).area, 7.0));
        let top = clip_all(
            &u,
            [HalfPlane {
                point: DVec2::new(0.0, 2.0),
                normal: DVec2::new(0.0, -1.0),
            }],
        );
        let m = Moments::of_polygon(&top, DVec2::ZERO);
        assert!(close(m.area, 2.0), "{}", m.area);
        assert!(close(m.centroid().x, 1.5) && close(m.centroid().y, 2.5));
        // Each arm's top about (0, 0): ∫x²+y² over [0,1]×[2,3] and [2,3]×[2,3].
        let box_second = |x0: f64, y0: f64| {
            ((x0 + 1.0).powi(3) - x0.powi(3)) / 3.0 + ((y0 + 1.0).powi(3) - y0.powi(3)) / 3.0
        };
        assert!(close(m.second, box_second(0.0, 2.0) + box_second(2.0, 2.0)));
    }

    #[test]
    fn the_bisector_half_plane_keeps_the_nearer_side() {
        let (p, q) = (DVec2::new(0.0, 0.0), DVec2::new(2.0, 0.0));
        let h = HalfPlane::nearer(p, q);
        assert!(h.side(p) < 0.0 && h.side(q) > 0.0);
        assert_eq!(h.side(DVec2::new(1.0, 5.0)), 0.0);
        // The unit square's Voronoi cells of two vehicles at (0.25, 0.5) and (0.75, 0.5)
        // are its halves.
        let (a, b) = (DVec2::new(0.25, 0.5), DVec2::new(0.75, 0.5));
        let left = clip_all(&square(), [HalfPlane::nearer(a, b)]);
        let m = Moments::of_polygon(&left, a);
        assert!(close(m.area, 0.5) && m.first.length() < 1e-12);
        // About its centroid a 1/2 × 1 rectangle has (1/2)·(1/4 + 1)/12.
        assert!(close(m.second, 0.5 * 1.25 / 12.0));
    }

    #[test]
    fn a_box_clips_to_itself_and_clip_all_into_is_clip_all() {
        // A triangle over the box [1, 3] × [−1, 2] (vertices outside it on three sides).
        let tri = [
            DVec2::new(0.0, -2.0),
            DVec2::new(5.0, 0.0),
            DVec2::new(1.5, 4.0),
        ];
        let (lo, hi) = (DVec2::new(1.0, -1.0), DVec2::new(3.0, 2.0));
        let halves = box_halves(lo, hi);
        let whole = clip_all(&tri, halves);
        let (mut a, mut b) = (vec![DVec2::ONE; 7], Vec::new());
        clip_all_into(&tri, &halves, &mut a, &mut b);
        assert_eq!(a, whole, "the buffers' old contents must not leak in");
        // Every kept vertex lies in the box; the big square over it clips to the box itself.
        assert!(whole
            .iter()
            .all(|p| p.x >= lo.x && p.x <= hi.x && p.y >= lo.y && p.y <= hi.y));
        let big = square().iter().map(|&p| p * 10.0 - 5.0).collect::<Vec<_>>();
        let m = Moments::of_polygon(&clip_all(&big, halves), lo);
        assert!(close(m.area, 6.0), "{m:?}");
        assert!(close(m.first.x, 6.0) && close(m.first.y, 9.0), "{m:?}");
        // A box that misses the polygon leaves nothing.
        clip_all_into(&tri, &box_halves(hi + 1.0, hi + 2.0), &mut a, &mut b);
        assert!(a.is_empty());
    }
}
