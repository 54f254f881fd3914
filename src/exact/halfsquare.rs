//! The unit square `[0, 1]²` cut by one line: the moments of the part on one side, from a
//! fixed-size polygon of at most five vertices (the square's corners on that side and the
//! line's two crossings of its sides), without the general clipping path's buffers.
//!
//! The cells one Voronoi edge crosses and no other (most of the special cells) are split
//! between two vehicles by their bisector: each vehicle's part is the square on its side
//! of that one line. A square wholly on one side gets the closed form of the whole
//! square.

use glam::DVec2;

use crate::geometry::{HalfPlane, Moments};

/// The unit square's corners, counter-clockwise from the origin.
const CORNERS: [DVec2; 4] = [
    DVec2::new(0.0, 0.0),
    DVec2::new(1.0, 0.0),
    DVec2::new(1.0, 1.0),
    DVec2::new(0.0, 1.0),
];

/// The moments of the whole unit square about `o`: area 1, first moment `c − o` and
/// second moment `|c − o|² + 1/6` (`c` its centre; 1/6 the square's second moment about
/// its centre).
pub fn square_moments(o: DVec2) -> Moments {
    let d = DVec2::splat(0.5) - o;
    Moments {
        area: 1.0,
        first: d,
        second: d.length_squared() + 1.0 / 6.0,
    }
}

/// The moments about `o` of the part of the unit square inside `half` (the closed side,
/// `half.side(x) ≤ 0`), as `geometry::clip` of the square followed by
/// `Moments::of_polygon`, up to rounding.
pub fn square_part(half: &HalfPlane, o: DVec2) -> Moments {
    let s = CORNERS.map(|c| half.side(c));
    if s.iter().all(|&x| x <= 0.0) {
        return square_moments(o);
    }
    if s.iter().all(|&x| x > 0.0) {
        return Moments::default();
    }
    // Sutherland–Hodgman on the four corners, into a fixed array.
    let mut poly = [DVec2::ZERO; 5];
    let mut n = 0;
    for k in 0..4 {
        let (a, b) = (CORNERS[k], CORNERS[(k + 1) % 4]);
        let (sa, sb) = (s[k], s[(k + 1) % 4]);
        if sa <= 0.0 {
            poly[n] = a;
            n += 1;
        }
        if (sa < 0.0 && sb > 0.0) || (sa > 0.0 && sb < 0.0) {
            poly[n] = a + (b - a) * (sa / (sa - sb));
            n += 1;
        }
    }
    Moments::of_polygon(&poly[..n], o)
}

/// The most half-planes [`square_clipped`] takes: each adds at most two vertices (one to a
/// convex polygon; two where rounding left it slightly non-convex) to the square's four.
pub const MAX_HALVES: usize = 6;

/// The moments about `o` of the part of the unit square inside every one of `halves` (at
/// most [`MAX_HALVES`]), as `geometry::clip_all` followed by `Moments::of_polygon`, in
/// fixed-size arrays.
pub fn square_clipped(halves: &[HalfPlane], o: DVec2) -> Moments {
    assert!(halves.len() <= MAX_HALVES, "{} half-planes", halves.len());
    const N: usize = 4 + 2 * MAX_HALVES;
    let (mut a, mut b) = ([DVec2::ZERO; N], [DVec2::ZERO; N]);
    a[..4].copy_from_slice(&CORNERS);
    let mut n = 4;
    for half in halves {
        let mut m = 0;
        for k in 0..n {
            let (p, q) = (a[k], a[(k + 1) % n]);
            let (sp, sq) = (half.side(p), half.side(q));
            if sp <= 0.0 {
                b[m] = p;
                m += 1;
            }
            if (sp < 0.0 && sq > 0.0) || (sp > 0.0 && sq < 0.0) {
                b[m] = p + (q - p) * (sp / (sp - sq));
                m += 1;
            }
        }
        std::mem::swap(&mut a, &mut b);
        n = m;
        if n == 0 {
            return Moments::default();
        }
    }
    Moments::of_polygon(&a[..n], o)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::clip;
    use crate::rng::SplitMix64;

    /// The general path: the square clipped by `half`, then Green's theorem.
    fn reference(half: &HalfPlane, o: DVec2) -> Moments {
        let mut out = Vec::new();
        clip(&CORNERS, half, &mut out);
        Moments::of_polygon(&out, o)
    }

    fn close(a: &Moments, b: &Moments) -> bool {
        let scale = 1.0 + b.second.abs();
        (a.area - b.area).abs() <= 1e-12 * scale
            && (a.first - b.first).length() <= 1e-12 * scale
            && (a.second - b.second).abs() <= 1e-12 * scale
    }

    fn uniform(rng: &mut SplitMix64, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * rng.next_f64()
    }

    #[test]
    fn random_lines_match_clipping_and_moments() {
        let mut rng = SplitMix64::new(7);
        let (mut cut, mut whole, mut empty) = (0, 0, 0);
        for _ in 0..20_000 {
            // Two vehicles around the cell, as for a cell a bisector crosses (and some
            // that miss it), moments about either one.
            let p = DVec2::new(uniform(&mut rng, -4.0, 5.0), uniform(&mut rng, -4.0, 5.0));
            let q = DVec2::new(uniform(&mut rng, -4.0, 5.0), uniform(&mut rng, -4.0, 5.0));
            let half = HalfPlane::nearer(p, q);
            let got = square_part(&half, p);
            let want = reference(&half, p);
            assert!(close(&got, &want), "{half:?}: {got:?} vs {want:?}");
            // The two sides make up the whole square.
            let other = square_part(&HalfPlane::nearer(q, p), p);
            assert!(close(&(got + other), &square_moments(p)), "{half:?}");
            if got.area == 0.0 {
                empty += 1;
            } else if got.area == 1.0 {
                whole += 1;
            } else {
                cut += 1;
            }
        }
        // Every case was taken.
        assert!(
            cut > 1000 && whole > 1000 && empty > 1000,
            "{cut} {whole} {empty}"
        );
    }

    #[test]
    fn several_lines_match_clipping_and_moments() {
        let mut rng = SplitMix64::new(19);
        let (mut cut, mut empty) = (0, 0);
        for k in 0..5000 {
            // Up to MAX_HALVES bisectors of a vehicle near the cell against others around
            // it, as at a Voronoi vertex.
            let p = DVec2::new(uniform(&mut rng, -1.0, 2.0), uniform(&mut rng, -1.0, 2.0));
            let halves: Vec<HalfPlane> = (0..=k % MAX_HALVES)
                .map(|_| {
                    let q = DVec2::new(uniform(&mut rng, -2.0, 3.0), uniform(&mut rng, -2.0, 3.0));
                    HalfPlane::nearer(p, q)
                })
                .collect();
            let got = square_clipped(&halves, p);
            let want = Moments::of_polygon(&crate::geometry::clip_all(&CORNERS, halves.clone()), p);
            assert!(close(&got, &want), "{halves:?}: {got:?} vs {want:?}");
            if got.area == 0.0 {
                empty += 1;
            } else if got.area < 1.0 {
                cut += 1;
            }
        }
        assert!(cut > 1000 && empty > 500, "{cut} {empty}");
        // No half-plane: the square.
        assert!(close(
            &square_clipped(&[], DVec2::ZERO),
            &square_moments(DVec2::ZERO)
        ));
    }

    #[test]
    fn lines_through_corners_and_along_sides() {
        let o = DVec2::new(0.3, -2.0);
        for (point, normal) in [
            (DVec2::new(0.0, 0.0), DVec2::new(1.0, 1.0)),
            (DVec2::new(1.0, 0.0), DVec2::new(-1.0, 1.0)),
            (DVec2::new(0.0, 0.5), DVec2::new(0.0, 1.0)),
            (DVec2::new(1.0, 0.0), DVec2::new(1.0, 0.0)),
            (DVec2::new(0.0, 0.0), DVec2::new(1.0, 0.0)),
            (DVec2::new(0.5, 0.5), DVec2::new(0.2, -1.0)),
        ] {
            for normal in [normal, -normal] {
                let half = HalfPlane { point, normal };
                let (got, want) = (square_part(&half, o), reference(&half, o));
                assert!(close(&got, &want), "{half:?}: {got:?} vs {want:?}");
            }
        }
    }

    #[test]
    fn the_comparison_sees_a_wrong_side() {
        // Negative check: the part on the other side of the line, or about another
        // origin, is told apart from the reference.
        let half = HalfPlane::nearer(DVec2::new(0.2, 0.4), DVec2::new(0.9, 0.7));
        let o = DVec2::new(0.2, 0.4);
        let want = reference(&half, o);
        let flipped = HalfPlane {
            point: half.point,
            normal: -half.normal,
        };
        assert!(!close(&square_part(&flipped, o), &want));
        assert!(!close(
            &square_part(&half, o + DVec2::new(1e-6, 0.0)),
            &want
        ));
        assert!(close(&square_part(&half, o), &want));
    }
}
