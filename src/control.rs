//! Control laws: one update of every vehicle from its cell's sums (REFERENCE.md).

use glam::DVec2;

use crate::backend::VehicleSums;
use crate::scenario::{ControlSpec, Law};

/// The unconstrained next position of a vehicle at `p` with sums `s`.
///
/// Lloyd: `p + gain (C − p)`; gradient: `p − dt ∇H`. A vehicle whose cell holds no mass
/// has `C = p` and zero gradient, so it stays.
pub fn next_position(control: &ControlSpec, p: DVec2, s: &VehicleSums) -> DVec2 {
    let next = match control.law {
        Law::Lloyd | Law::RelaxedLloyd => p + control.gain * (s.centroid - p),
        Law::Gradient => p - control.dt * s.gradient,
    };
    if next.is_finite() {
        next
    } else {
        p
    }
}
