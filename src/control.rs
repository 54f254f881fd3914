//! Control laws: one update of every vehicle from its cell's sums (REFERENCE.md), with the
//! formation penalty and the speed limit.
//!
//! # Formation (seed Section III-C)
//! With `[formation]`, the vehicles descend `H + λF` (`formation.rs`) by forward–backward
//! splitting: the control law's usual (explicit) step on H gives `z`, then a proximal
//! (implicit) step on λF in the same metric gives the new positions,
//!
//! `p⁺ = argmin_q Σ_i W_i |q_i − z_i|² + λ F(q)`,
//!
//! - gradient law: `z = p − dt ∇H` and `W_i = 1 / (2 dt)`, so `p⁺ = p − dt (∇H(p) + λ∇F(p⁺))`
//!   (semi-implicit Euler of the gradient flow of H + λF);
//! - Lloyd's law: `z = p + g (C − p)` and `W_i = M_i / g`. For the squared cost
//!   `∇_i H = 2 M_i (p_i − C_i)`, so Lloyd's step is the gradient step of H with step
//!   `g / (2 M_i)`, and this is the same splitting in that metric:
//!   `2 M_i (p⁺_i − C_i) + λ ∇_i F(p⁺)` differs from zero only by how far p⁺ is from p.
//!   A vehicle's mass is floored at `1e-3` of the mean, so one with no mass still follows
//!   the formation (and all weights are 1 if no vehicle has mass).
//!
//! Either way the fixed points are exactly the stationary points of H + λF
//! (`∇H + λ∇F = 0`), λ = 0 gives the plain law back, the step is stable however stiff the
//! formation (unlike adding `−λ∇F` explicitly, which diverges once `λτ` outweighs the
//! vehicles' masses), and the proximal step keeps the weighted centre `Σ W_i q_i` of `z`,
//! so coverage moves the group while the formation keeps its shape. Without
//! `[formation]` the laws are unchanged.
//!
//! # Speed limit
//! `max_speed` caps the length of each step (world units per iteration), measured after the
//! new position is snapped to the lattice: the capped step is shortened by one lattice unit
//! first, so snapping cannot lengthen it past the limit.

use glam::DVec2;

use serde::{Deserialize, Serialize};

use crate::formation::Formation;
use crate::problem::CellIntegrals;

/// The control law.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Law {
    /// `p ← p + gain · (C − p)`.
    Lloyd,
    /// `p ← p − dt · ∇H` (explicit Euler of the gradient flow).
    Gradient,
    /// Lloyd with adaptive over-relaxation: `p ← p + ω · gain · (C − p)`, ω in [1, 1.6]
    /// (see `simulation::Relaxation`); fewer iterations to the same fixed points.
    #[serde(rename = "relaxed-lloyd")]
    RelaxedLloyd,
}

/// `[control]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlSpec {
    #[serde(default = "default_law")]
    pub law: Law,
    /// Lloyd gain, in (0, 2); 1 jumps to the centroid.
    #[serde(default = "default_gain")]
    pub gain: f64,
    /// Gradient step, > 0.
    #[serde(default = "default_dt")]
    pub dt: f64,
    /// Most iterations to run.
    #[serde(default = "default_iterations")]
    pub iterations: u32,
    /// Stop when the largest step is below this (world units); 0 never stops early.
    #[serde(default = "default_tolerance")]
    pub tolerance: f64,
    /// Longest step a vehicle may take per iteration (world units); none by default.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_speed: Option<f64>,
}

fn default_law() -> Law {
    Law::Lloyd
}
fn default_gain() -> f64 {
    1.0
}
fn default_dt() -> f64 {
    0.1
}
fn default_iterations() -> u32 {
    200
}
fn default_tolerance() -> f64 {
    1e-6
}

impl Default for ControlSpec {
    fn default() -> Self {
        ControlSpec {
            law: default_law(),
            gain: default_gain(),
            dt: default_dt(),
            iterations: default_iterations(),
            tolerance: default_tolerance(),
            max_speed: None,
        }
    }
}

/// The floor of a vehicle's mass in the Lloyd metric, as a fraction of the mean.
pub const FORMATION_MASS_FLOOR: f64 = 1e-3;

/// The unconstrained next position of a vehicle at `p` with sums `s`.
///
/// Lloyd: `p + gain (C − p)`; gradient: `p − dt ∇H`. A vehicle whose cell holds no mass
/// has `C = p` and zero gradient, so it stays.
pub fn next_position(control: &ControlSpec, p: DVec2, s: &CellIntegrals) -> DVec2 {
    let next = match control.law {
        Law::Lloyd | Law::RelaxedLloyd => p + control.gain * (s.centroid - p),
        Law::Gradient => p - control.dt * s.gradient,
    };
    finite_or(next, p)
}

fn finite_or(next: DVec2, p: DVec2) -> DVec2 {
    if next.is_finite() {
        next
    } else {
        p
    }
}

/// The next position of every vehicle under the control law and, when given, the
/// formation penalty (module doc). The speed limit is applied separately ([`limit_speed`]).
pub fn next_positions(
    control: &ControlSpec,
    formation: Option<&Formation>,
    positions: &[DVec2],
    sums: &[CellIntegrals],
) -> Vec<DVec2> {
    let explicit: Vec<DVec2> = positions
        .iter()
        .zip(sums)
        .map(|(&p, s)| next_position(control, p, s))
        .collect();
    let Some(formation) = formation.filter(|f| f.lambda > 0.0) else {
        return explicit;
    };
    let weights: Vec<f64> = match control.law {
        Law::Gradient => vec![0.5 / control.dt; sums.len()],
        Law::Lloyd | Law::RelaxedLloyd => {
            let mean = sums.iter().map(|s| s.mass).sum::<f64>() / sums.len().max(1) as f64;
            sums.iter()
                .map(|s| {
                    if mean > 0.0 {
                        s.mass.max(FORMATION_MASS_FLOOR * mean) / control.gain
                    } else {
                        1.0
                    }
                })
                .collect()
        }
    };
    formation
        .proximal(&explicit, &weights)
        .into_iter()
        .zip(&explicit)
        .map(|(q, &z)| finite_or(q, z))
        .collect()
}

/// `target`, pulled back toward `p` so the step is at most `max_speed − slack` long (no
/// limit: `target`). `slack` is what snapping can add (a lattice unit).
pub fn limit_speed(max_speed: Option<f64>, p: DVec2, target: DVec2, slack: f64) -> DVec2 {
    let Some(limit) = max_speed else {
        return target;
    };
    let limit = (limit - slack).max(0.0);
    let step = target - p;
    let length = step.length();
    if length > limit {
        p + step * (limit / length)
    } else {
        target
    }
}
