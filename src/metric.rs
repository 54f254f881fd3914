//! The distance: the L2, L1 or L∞ norm (seed Section II-C), used alike by the assignment
//! (which cells a vehicle owns), the cost f(dist) and its gradient.
//!
//! # How it works
//! On the lattice every norm is compared exactly through an integer *key* of the absolute
//! coordinate differences: `dx² + dy²` for L2 (the squared distance), `dx + dy` for L1 and
//! `max(dx, dy)` for L∞ (the distances themselves: below 2^31 since coordinates are below
//! 2^30). Keys order points exactly as distances do, so owners are exact for every norm.
//! The assignment's tile bound needs only two facts that hold for any norm: the farthest
//! point of a rectangle is one of its corners, and a point within distance D of a
//! rectangle is within D of it along each axis (every one of these norms is at least the
//! L∞ norm), so a search window grown by D along each axis holds every candidate.
//!
//! The gradient uses ∂d/∂p = (p − q)/d for L2, `sign(p − q)` per component for L1, and for
//! L∞ the sign along the component of larger |p − q|; where the two components tie (cells
//! on a diagonal through the vehicle), half along each, the midpoint of the subgradients.
//! Where d = 0 the gradient is 0.

use glam::DVec2;
use serde::{Deserialize, Serialize};

/// `[metric] norm`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Norm {
    /// Euclidean distance.
    #[default]
    L2,
    /// |dx| + |dy| (Manhattan).
    L1,
    /// max(|dx|, |dy|) (Chebyshev).
    Linf,
}

/// Norm codes, shared with `shaders/common.wgsl` (keep in sync).
pub mod kind {
    pub const L2: u32 = 0;
    pub const L1: u32 = 1;
    pub const LINF: u32 = 2;
}

impl Norm {
    /// The code the shaders switch on.
    pub fn code(self) -> u32 {
        match self {
            Norm::L2 => kind::L2,
            Norm::L1 => kind::L1,
            Norm::Linf => kind::LINF,
        }
    }

    /// The norm of `v`, in `f64`.
    pub fn length(self, v: DVec2) -> f64 {
        match self {
            Norm::L2 => v.length(),
            Norm::L1 => v.x.abs() + v.y.abs(),
            Norm::Linf => v.x.abs().max(v.y.abs()),
        }
    }

    /// ∂|v|/∂v with the conventions of the module doc, for a `v` given exactly as integer
    /// lattice components `(vx, vy)` (so ties are decided exactly) and its world value.
    pub fn gradient(self, vx: i64, vy: i64, world: DVec2) -> DVec2 {
        let s = |k: i64| k.signum() as f64;
        match self {
            Norm::L2 => {
                let d = world.length();
                if d > 0.0 {
                    world / d
                } else {
                    DVec2::ZERO
                }
            }
            Norm::L1 => DVec2::new(s(vx), s(vy)),
            Norm::Linf => match vx.abs().cmp(&vy.abs()) {
                std::cmp::Ordering::Greater => DVec2::new(s(vx), 0.0),
                std::cmp::Ordering::Less => DVec2::new(0.0, s(vy)),
                std::cmp::Ordering::Equal => DVec2::new(s(vx), s(vy)) * 0.5,
            },
        }
    }
}

/// A norm's exact comparison on the lattice. The assignment is generic over it, so each
/// norm gets its own compiled loop (the shaders switch on `Params::metric` instead).
pub trait LatticeNorm {
    /// The norm this type stands for.
    const NORM: Norm;
    /// The comparison key of absolute differences `dx`, `dy` (each below 2^30). Twin of
    /// `dist_key` in shaders/common.wgsl.
    fn key(dx: u64, dy: u64) -> u64;
    /// The smallest distance along one axis that a key can stand for (at least the
    /// distance, rounded up). Twin of `key_radius` in shaders/assign.wgsl.
    fn radius(key: u64) -> i64;
}

/// Euclidean: the key is the squared distance.
pub struct L2;
/// Manhattan: the key is the distance.
pub struct L1;
/// Chebyshev: the key is the distance.
pub struct Linf;

impl LatticeNorm for L2 {
    const NORM: Norm = Norm::L2;
    fn key(dx: u64, dy: u64) -> u64 {
        dx * dx + dy * dy
    }
    fn radius(key: u64) -> i64 {
        ceil_sqrt(key)
    }
}

impl LatticeNorm for L1 {
    const NORM: Norm = Norm::L1;
    fn key(dx: u64, dy: u64) -> u64 {
        dx + dy
    }
    fn radius(key: u64) -> i64 {
        key as i64
    }
}

impl LatticeNorm for Linf {
    const NORM: Norm = Norm::Linf;
    fn key(dx: u64, dy: u64) -> u64 {
        dx.max(dy)
    }
    fn radius(key: u64) -> i64 {
        key as i64
    }
}

/// The key between two lattice points.
pub fn key<N: LatticeNorm>(a: [i32; 2], b: [i32; 2]) -> u64 {
    let d = |k: usize| (i64::from(a[k]) - i64::from(b[k])).unsigned_abs();
    N::key(d(0), d(1))
}

/// Smallest integer whose square is at least `d2`.
pub fn ceil_sqrt(d2: u64) -> i64 {
    let mut r = (d2 as f64).sqrt() as i64;
    while (r as u64) * (r as u64) < d2 {
        r += 1;
    }
    while r > 0 && ((r - 1) as u64) * ((r - 1) as u64) >= d2 {
        r -= 1;
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lattice_key(norm: Norm, a: [i32; 2], b: [i32; 2]) -> u64 {
        match norm {
            Norm::L2 => key::<L2>(a, b),
            Norm::L1 => key::<L1>(a, b),
            Norm::Linf => key::<Linf>(a, b),
        }
    }

    #[test]
    fn keys_order_points_as_the_norms_do() {
        let a = [0, 0];
        for (b, c) in [([3, 4], [5, 0]), ([1, 7], [5, 4]), ([2, 2], [0, 3])] {
            for norm in [Norm::L2, Norm::L1, Norm::Linf] {
                let v = |p: [i32; 2]| DVec2::new(f64::from(p[0]), f64::from(p[1]));
                let by_key = lattice_key(norm, a, b).cmp(&lattice_key(norm, a, c));
                let by_length = norm.length(v(b)).partial_cmp(&norm.length(v(c))).unwrap();
                assert_eq!(by_key, by_length, "{norm:?} {b:?} {c:?}");
            }
        }
        assert_eq!(L2::radius(L2::key(3, 4)), 5);
        assert_eq!(L2::radius(26), 6);
    }

    #[test]
    fn gradients_follow_the_conventions() {
        let w = DVec2::new(3.0, -3.0);
        assert_eq!(Norm::L1.gradient(3, -3, w), DVec2::new(1.0, -1.0));
        assert_eq!(Norm::Linf.gradient(3, -3, w), DVec2::new(0.5, -0.5));
        assert_eq!(Norm::Linf.gradient(4, -3, w), DVec2::new(1.0, 0.0));
        assert_eq!(Norm::L1.gradient(0, 2, w), DVec2::new(0.0, 1.0));
        assert_eq!(Norm::L2.gradient(0, 0, DVec2::ZERO), DVec2::ZERO);
    }
}
