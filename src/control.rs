//! Control laws: one update of every vehicle from its cell's sums (REFERENCE.md), with the
//! formation penalty and the speed limit.
//!
//! # Formation (seed Section III-C)
//! With `[formation]`, the vehicles descend `H + λF` (`formation.rs`):
//!
//! - gradient law: `p_i ← p_i − dt (∇_i H + λ ∇_i F)`;
//! - Lloyd's law, read as gradient descent with the per-vehicle step `g / (2 M_i)` (for the
//!   squared cost `∇_i H = 2 M_i (p_i − C_i)`, so that step is exactly Lloyd's):
//!   `p_i ← p_i + g (M_i / M̃_i) (C_i − p_i) − g λ ∇_i F / (2 M̃_i)`, with
//!   `M̃_i = max(M_i, M̄ / 10)` and `M̄` the mean mass per vehicle. For every vehicle with at
//!   least a tenth of the mean mass this is Lloyd's step plus `−g λ ∇_i F / (2 M_i)`; the
//!   floor keeps light vehicles (and those with no mass, which the formation alone moves)
//!   from taking huge steps, and only slows them: the fixed points are those of `H + λF`
//!   either way (`2 M_i (p_i − C_i) + λ ∇_i F = 0`). Without `[formation]` Lloyd's law is
//!   unchanged.
//!
//! # Speed limit
//! `max_speed` caps the length of each step (world units per iteration), measured after the
//! new position is snapped to the lattice: the capped step is shortened by one lattice unit
//! first, so snapping cannot lengthen it past the limit.

use glam::DVec2;

use crate::backend::VehicleSums;
use crate::formation::Formation;
use crate::scenario::{ControlSpec, Law};

/// The floor of `M̃_i`, as a fraction of the mean mass.
pub const FORMATION_MASS_FLOOR: f64 = 0.1;

/// The unconstrained next position of a vehicle at `p` with sums `s`.
///
/// Lloyd: `p + gain (C − p)`; gradient: `p − dt ∇H`. A vehicle whose cell holds no mass
/// has `C = p` and zero gradient, so it stays.
pub fn next_position(control: &ControlSpec, p: DVec2, s: &VehicleSums) -> DVec2 {
    let next = match control.law {
        Law::Lloyd => p + control.gain * (s.centroid - p),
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
    sums: &[VehicleSums],
) -> Vec<DVec2> {
    let Some(formation) = formation else {
        return positions
            .iter()
            .zip(sums)
            .map(|(&p, s)| next_position(control, p, s))
            .collect();
    };
    let pull = formation.gradient(positions);
    let lambda = formation.lambda;
    let mean = sums.iter().map(|s| s.mass).sum::<f64>() / sums.len().max(1) as f64;
    positions
        .iter()
        .zip(sums)
        .zip(pull)
        .map(|((&p, s), gf)| {
            let next = match control.law {
                Law::Gradient => p - control.dt * (s.gradient + lambda * gf),
                Law::Lloyd => {
                    let m = s.mass.max(FORMATION_MASS_FLOOR * mean);
                    if m > 0.0 {
                        let g = control.gain;
                        p + g * (s.mass / m) * (s.centroid - p) - g * lambda * gf / (2.0 * m)
                    } else {
                        p
                    }
                }
            };
            finite_or(next, p)
        })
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
