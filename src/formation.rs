//! Formation constraints (seed Section III-C) as a penalty: the vehicles descend
//! `H + λ F` with
//!
//! `F = Σ_{i≠j} τ_ij (|p_i − p_j| − d_ij)²`
//!
//! (REFERENCE.md). The sum runs over ordered pairs and `τ_ij = τ_ji`: a pair `{ i, j }`
//! listed once in `[formation] pairs` sets both, so it contributes twice,
//! `2 τ (|p_i − p_j| − d)²`. Distances between vehicles are Euclidean whatever
//! `[metric]` says (the metric shapes coverage; the formation is a shape in the plane).
//! The penalty's gradient is
//!
//! `∇_i F = Σ_j 4 τ_ij (|p_i − p_j| − d_ij) (p_i − p_j) / |p_i − p_j|`,
//!
//! with the direction taken as 0 where two vehicles coincide. How the control laws use it
//! is in `control.rs`. Everything here is CPU-side, in `f64`.

use glam::DVec2;
use serde::{Deserialize, Serialize};

fn default_weight() -> f64 {
    1.0
}

/// One pair `{ i, j, distance, weight }`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FormationPair {
    pub i: u32,
    pub j: u32,
    /// d_ij, world units.
    pub distance: f64,
    /// τ_ij (default 1).
    #[serde(default = "default_weight")]
    pub weight: f64,
}

/// `[formation]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Formation {
    /// λ ≥ 0, the weight of F against H.
    pub lambda: f64,
    pub pairs: Vec<FormationPair>,
}

impl Formation {
    /// F at `positions` (without λ).
    pub fn penalty(&self, positions: &[DVec2]) -> f64 {
        self.pairs
            .iter()
            .map(|p| {
                let gap = positions[p.i as usize].distance(positions[p.j as usize]) - p.distance;
                2.0 * p.weight * gap * gap
            })
            .sum()
    }

    /// ∇F at `positions`, one vector per vehicle (without λ).
    pub fn gradient(&self, positions: &[DVec2]) -> Vec<DVec2> {
        let mut g = vec![DVec2::ZERO; positions.len()];
        for p in &self.pairs {
            let (i, j) = (p.i as usize, p.j as usize);
            let v = positions[i] - positions[j];
            let r = v.length();
            if r > 0.0 {
                let pull = 4.0 * p.weight * (r - p.distance) * v / r;
                g[i] += pull;
                g[j] -= pull;
            }
        }
        g
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_matches_finite_differences_of_the_penalty() {
        let f = Formation {
            lambda: 1.0,
            pairs: vec![
                FormationPair {
                    i: 0,
                    j: 1,
                    distance: 0.3,
                    weight: 2.0,
                },
                FormationPair {
                    i: 1,
                    j: 2,
                    distance: 0.5,
                    weight: 0.5,
                },
            ],
        };
        let p = vec![
            DVec2::new(0.1, 0.2),
            DVec2::new(0.6, 0.3),
            DVec2::new(0.4, 0.9),
        ];
        let g = f.gradient(&p);
        let eps = 1e-6;
        for k in 0..3 {
            for axis in [DVec2::X, DVec2::Y] {
                let (mut a, mut b) = (p.clone(), p.clone());
                a[k] += axis * eps;
                b[k] -= axis * eps;
                let fd = (f.penalty(&a) - f.penalty(&b)) / (2.0 * eps);
                assert!((fd - g[k].dot(axis)).abs() < 1e-6, "{k}: {fd} vs {}", g[k]);
            }
        }
        // Coincident vehicles: no direction, no NaN.
        let same = vec![DVec2::ONE; 3];
        assert!(f.gradient(&same).iter().all(|v| *v == DVec2::ZERO));
    }
}
