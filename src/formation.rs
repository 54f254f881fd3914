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
//! is in `control.rs`: an explicit step on H, then the proximal step on λF computed here
//! ([`Formation::proximal`]). Everything here is CPU-side, in `f64`.
//!
//! # The proximal step
//! `prox(z) = argmin_q Φ(q)`, `Φ(q) = Σ_i W_i |q_i − z_i|² + λ F(q)` for per-vehicle
//! weights `W_i > 0`, solved by damped Gauss–Newton from `q = z`: each iteration solves
//! `(2W + λ ∇²F⁺) δ = −∇Φ` by conjugate gradients (matrix-free over the pairs, block-Jacobi
//! preconditioned), where `∇²F⁺` is the pair Hessian `4τ [n nᵀ + (r − d)/r (I − n nᵀ)]`
//! with its negative part (r < d, across the pair) dropped so the system is positive
//! definite, then backtracks until Φ decreases. It stops when `|∇Φ|` is below `1e-13` of
//! the forces' scale or the step below `1e-14` of the group's extent (at most
//! [`PROXIMAL_ITERATIONS`]). At the solution `2 W_i (q_i − z_i) + λ ∇_i F(q) = 0`.
//! Vehicles in no pair are not moved. Each Gauss–Newton step keeps `Σ W_i q_i` (the pair
//! terms cancel in it), so the step changes the formation's shape, not where the group is.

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

/// Largest ratio of a pair's stiffness λτ to the heaviest vehicle weight the proximal step
/// solves with; beyond it the formation is held rigid to about 1e-9 of the group's extent (a
/// larger ratio loses more to round-off than it gains in rigidity).
pub const HARD_RATIO: f64 = 1e8;

/// Most Gauss–Newton iterations of the proximal step.
pub const PROXIMAL_ITERATIONS: usize = 100;

/// A 2×2 symmetric matrix `[a b; b c]`.
#[derive(Debug, Clone, Copy, Default)]
struct Sym2 {
    a: f64,
    b: f64,
    c: f64,
}

impl Sym2 {
    fn apply(&self, v: DVec2) -> DVec2 {
        DVec2::new(self.a * v.x + self.b * v.y, self.b * v.x + self.c * v.y)
    }

    fn solve(&self, v: DVec2) -> DVec2 {
        let det = self.a * self.c - self.b * self.b;
        DVec2::new(self.c * v.x - self.b * v.y, self.a * v.y - self.b * v.x) / det
    }

    fn add(&mut self, o: &Sym2, sign: f64) {
        self.a += sign * o.a;
        self.b += sign * o.b;
        self.c += sign * o.c;
    }
}

impl Formation {
    /// `Φ` of the proximal step (module doc).
    fn objective(&self, q: &[DVec2], z: &[DVec2], w: &[f64]) -> f64 {
        let anchor: f64 = (0..q.len())
            .map(|i| w[i] * (q[i] - z[i]).length_squared())
            .sum();
        anchor + self.lambda * self.penalty(q)
    }

    /// The positive semidefinite part of λ times pair `p`'s Hessian block at `q`.
    fn pair_hessian(&self, p: &FormationPair, q: &[DVec2]) -> Sym2 {
        let v = q[p.i as usize] - q[p.j as usize];
        let r = v.length();
        if r == 0.0 {
            return Sym2::default();
        }
        let n = v / r;
        let k = 4.0 * self.lambda * p.weight;
        let across = ((r - p.distance) / r).max(0.0);
        // k (n nᵀ + across (I − n nᵀ))
        Sym2 {
            a: k * (n.x * n.x + across * (1.0 - n.x * n.x)),
            b: k * (n.x * n.y * (1.0 - across)),
            c: k * (n.y * n.y + across * (1.0 - n.y * n.y)),
        }
    }

    /// The proximal step of `λF` from `z` with weights `weights` (module doc).
    ///
    /// A λτ beyond [`HARD_RATIO`] times the heaviest weight enforces the formation as hard
    /// as `f64` can: the step is solved with the pair stiffnesses `λτ_ij` capped there
    /// (their ratios kept), so neither λτ nor its squares overflow, whatever λ and τ are.
    pub fn proximal(&self, z: &[DVec2], weights: &[f64]) -> Vec<DVec2> {
        if self.lambda <= 0.0 || z.is_empty() {
            return z.to_vec();
        }
        let heaviest = weights.iter().copied().fold(0.0, f64::max);
        let stiffest = self.pairs.iter().map(|p| p.weight).fold(0.0, f64::max);
        if !(heaviest > 0.0 && heaviest.is_finite() && stiffest > 0.0) {
            return z.to_vec();
        }
        // λ' = min(λ, R W / τ_max); the stiffnesses λ'τ_ij, with λ' folded into the pairs.
        let lambda = self.lambda.min(HARD_RATIO * heaviest / stiffest);
        let scaled = Formation {
            lambda: 1.0,
            pairs: self
                .pairs
                .iter()
                .map(|p| FormationPair {
                    weight: lambda * p.weight,
                    ..*p
                })
                .collect(),
        };
        scaled.solve(z, weights)
    }

    /// The proximal step for stiffnesses that fit `f64` (`proximal`).
    fn solve(&self, z: &[DVec2], weights: &[f64]) -> Vec<DVec2> {
        let mut q = z.to_vec();
        let n = z.len();
        let (lo, hi) = z
            .iter()
            .fold((z[0], z[0]), |(lo, hi), &p| (lo.min(p), hi.max(p)));
        let longest = self.pairs.iter().map(|p| p.distance).fold(0.0, f64::max);
        let extent = (hi - lo).max_element().max(longest).max(f64::MIN_POSITIVE);
        let stiffest = self.pairs.iter().map(|p| p.weight).fold(0.0, f64::max);
        let heaviest = weights.iter().copied().fold(0.0, f64::max);
        let force_scale = extent * (2.0 * heaviest + 4.0 * self.lambda * stiffest);
        for _ in 0..PROXIMAL_ITERATIONS {
            let pull = self.gradient(&q);
            let g: Vec<DVec2> = (0..n)
                .map(|i| 2.0 * weights[i] * (q[i] - z[i]) + self.lambda * pull[i])
                .collect();
            let norm = |v: &[DVec2]| v.iter().map(|x| x.length_squared()).sum::<f64>().sqrt();
            if norm(&g) <= 1e-13 * force_scale {
                break;
            }
            let blocks: Vec<Sym2> = self
                .pairs
                .iter()
                .map(|p| self.pair_hessian(p, &q))
                .collect();
            let mut diagonal: Vec<Sym2> = weights
                .iter()
                .map(|&w| Sym2 {
                    a: 2.0 * w,
                    b: 0.0,
                    c: 2.0 * w,
                })
                .collect();
            for (p, b) in self.pairs.iter().zip(&blocks) {
                diagonal[p.i as usize].add(b, 1.0);
                diagonal[p.j as usize].add(b, 1.0);
            }
            let apply = |x: &[DVec2]| -> Vec<DVec2> {
                let mut y: Vec<DVec2> = (0..n).map(|i| 2.0 * weights[i] * x[i]).collect();
                for (p, b) in self.pairs.iter().zip(&blocks) {
                    let (i, j) = (p.i as usize, p.j as usize);
                    let t = b.apply(x[i] - x[j]);
                    y[i] += t;
                    y[j] -= t;
                }
                y
            };
            let step = conjugate_gradients(&apply, &diagonal, &g);
            // Backtrack until Φ decreases.
            let before = self.objective(&q, z, weights);
            let mut scale = 1.0;
            let mut moved = false;
            for _ in 0..40 {
                let trial: Vec<DVec2> = (0..n).map(|i| q[i] - step[i] * scale).collect();
                if self.objective(&trial, z, weights) < before {
                    q = trial;
                    moved = true;
                    break;
                }
                scale *= 0.5;
            }
            let length = norm(&step) * scale;
            if !moved || length <= 1e-14 * extent {
                break;
            }
        }
        q
    }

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

/// Solves `A x = b` for the symmetric positive definite `A` given by `apply`, with the
/// block-Jacobi preconditioner `diagonal`, to a relative residual of `1e-14`.
fn conjugate_gradients(
    apply: &dyn Fn(&[DVec2]) -> Vec<DVec2>,
    diagonal: &[Sym2],
    b: &[DVec2],
) -> Vec<DVec2> {
    let dot = |u: &[DVec2], v: &[DVec2]| u.iter().zip(v).map(|(a, b)| a.dot(*b)).sum::<f64>();
    let precondition =
        |r: &[DVec2]| -> Vec<DVec2> { r.iter().zip(diagonal).map(|(r, d)| d.solve(*r)).collect() };
    let mut x = vec![DVec2::ZERO; b.len()];
    let mut r = b.to_vec();
    let mut y = precondition(&r);
    let mut p = y.clone();
    let mut ry = dot(&r, &y);
    let target = 1e-28 * dot(b, b);
    for _ in 0..4 * b.len() + 20 {
        if dot(&r, &r) <= target || ry <= 0.0 {
            break;
        }
        let ap = apply(&p);
        let pap = dot(&p, &ap);
        if pap <= 0.0 {
            break;
        }
        let alpha = ry / pap;
        for k in 0..x.len() {
            x[k] += p[k] * alpha;
            r[k] -= ap[k] * alpha;
        }
        y = precondition(&r);
        let next = dot(&r, &y);
        let beta = next / ry;
        ry = next;
        for k in 0..p.len() {
            p[k] = y[k] + p[k] * beta;
        }
    }
    x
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
        assert_eq!(f.proximal(&same, &[1.0; 3]), same);
    }

    #[test]
    fn proximal_step_solves_its_optimality_conditions_and_keeps_the_weighted_centre() {
        let mut f = Formation {
            lambda: 50.0,
            pairs: vec![
                FormationPair {
                    i: 0,
                    j: 1,
                    distance: 0.3,
                    weight: 1.0,
                },
                FormationPair {
                    i: 1,
                    j: 2,
                    distance: 0.3,
                    weight: 1.0,
                },
                FormationPair {
                    i: 0,
                    j: 2,
                    distance: 0.3,
                    weight: 2.0,
                },
            ],
        };
        let z = vec![
            DVec2::new(0.1, 0.2),
            DVec2::new(0.7, 0.3),
            DVec2::new(0.4, 0.9),
        ];
        let w = [0.2, 0.5, 1.0];
        for lambda in [0.01, 1.0, 50.0, 1e6] {
            f.lambda = lambda;
            let q = f.proximal(&z, &w);
            let g = f.gradient(&q);
            for k in 0..3 {
                let residual = 2.0 * w[k] * (q[k] - z[k]) + lambda * g[k];
                assert!(
                    residual.length() < 1e-9 * lambda.max(1.0),
                    "λ = {lambda}: {residual}"
                );
            }
            let centre = |p: &[DVec2]| p.iter().zip(&w).map(|(p, w)| *p * *w).sum::<DVec2>();
            assert!((centre(&q) - centre(&z)).length() < 1e-12);
        }
        // A stiff formation is (nearly) rigid: the triangle's sides are 0.3.
        for (a, b) in [(0, 1), (1, 2), (0, 2)] {
            let q = f.proximal(&z, &w);
            assert!((q[a].distance(q[b]) - 0.3).abs() < 1e-5);
        }
    }

    #[test]
    fn huge_lambda_or_pair_weight_enforces_the_formation_hard() {
        let z = vec![DVec2::new(0.1, 0.2), DVec2::new(0.7, 0.3)];
        let w = [0.5, 1.0];
        let pair = |weight| FormationPair {
            i: 0,
            j: 1,
            distance: 0.3,
            weight,
        };
        for (lambda, weight) in [(1e154, 1.0), (1e300, 1.0), (1.0, 1e300), (1e300, 1e300)] {
            let f = Formation {
                lambda,
                pairs: vec![pair(weight)],
            };
            let q = f.proximal(&z, &w);
            assert!(
                q.iter().all(|p| p.is_finite()),
                "λ = {lambda}, τ = {weight}"
            );
            // Not the unmoved start (which is what a discarded step returns).
            assert_ne!(q, z);
            let gap = (q[0].distance(q[1]) - 0.3).abs();
            assert!(gap < 1e-8, "λ = {lambda}, τ = {weight}: |r − d| = {gap}");
            let centre = |p: &[DVec2]| p.iter().zip(&w).map(|(p, w)| *p * *w).sum::<DVec2>();
            // Both well below a lattice pitch (h / 65536) at any resolution on this scale.
            assert!(
                (centre(&q) - centre(&z)).length() < 1e-8,
                "λ = {lambda}, τ = {weight}"
            );
        }
    }
}
