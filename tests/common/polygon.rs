//! Polygons compared as cyclic vertex sequences within a tolerance, for the tests of exact
//! Voronoi cells (`tests/voronoi.rs`, `tests/figures.rs`).

use glam::DVec2;

/// The polygon's corners: near-repeated vertices (within `tol`) merged, and vertices
/// within `tol` of the segment between their neighbours (a straight angle, which bounds
/// the same region with or without them) dropped, cyclically.
pub fn dedup(poly: &[DVec2], tol: f64) -> Vec<DVec2> {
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

/// Whether `a` and `b` are the same cyclic sequence of vertices, each within `tol`.
pub fn same_polygon(a: &[DVec2], b: &[DVec2], tol: f64) -> Result<(), String> {
    let (a, b) = (dedup(a, tol), dedup(b, tol));
    if a.len() != b.len() {
        return Err(format!("{} vertices, expected {}", a.len(), b.len()));
    }
    let n = a.len();
    let fits = |s: usize| (0..n).all(|k| (a[k] - b[(s + k) % n]).length() <= tol);
    if n == 0 || (0..n).any(fits) {
        Ok(())
    } else {
        Err(format!("{a:?} is not {b:?}"))
    }
}
