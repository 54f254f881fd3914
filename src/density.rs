//! The density φ: its kinds, and their evaluation at cell centres.
//!
//! # How it works
//! A density is packed once per run into [`DensityTerm`]s (see `shader_data.rs`), and both
//! backends evaluate φ from that same packed form: `density_at` below is the CPU twin of
//! `density_at` in `shaders/common.wgsl`, line for line, in `f32`. Offsets are taken relative
//! to each term's centre (`(i + ½)·h + (x0 − cx)`) so that large world coordinates do not
//! cost `f32` precision.
//!
//! φ is normalised by an upper bound (the peak for a uniform or exponential density, the
//! sum of weights for a Gaussian mixture) so that packed values lie in `[0, 1]`; the
//! backends undo the factor in `f64` when they report masses and costs.

use glam::DVec2;
use serde::{Deserialize, Serialize};

use crate::grid::Grid;
use crate::shader_data::DensityTerm;

/// One Gaussian bump `weight · exp(−|q − center|² / (2 sigma²))` (peak value `weight`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GaussianComponent {
    pub center: [f64; 2],
    pub sigma: f64,
    pub weight: f64,
}

/// The density φ over the domain.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Density {
    /// φ = 1 (the default).
    #[default]
    Uniform,
    /// φ = Σ weight · exp(−|q − center|² / (2 sigma²)).
    Gaussian { components: Vec<GaussianComponent> },
    /// φ = exp(−rate · |q − center|) (seed Fig. 3).
    Exponential { center: [f64; 2], rate: f64 },
}

/// Kind codes, shared with `shaders/common.wgsl` (keep in sync).
pub mod kind {
    pub const UNIFORM: u32 = 0;
    pub const GAUSSIAN: u32 = 1;
    pub const EXPONENTIAL: u32 = 2;
}

impl Density {
    /// The kind code the shaders switch on.
    pub fn code(&self) -> u32 {
        match self {
            Density::Uniform => kind::UNIFORM,
            Density::Gaussian { .. } => kind::GAUSSIAN,
            Density::Exponential { .. } => kind::EXPONENTIAL,
        }
    }

    /// An upper bound of φ over the plane; packed values are φ divided by it.
    pub fn bound(&self) -> f64 {
        match self {
            Density::Uniform | Density::Exponential { .. } => 1.0,
            Density::Gaussian { components } => {
                let total: f64 = components.iter().map(|c| c.weight).sum();
                if total > 0.0 {
                    total
                } else {
                    1.0
                }
            }
        }
    }

    /// The exact φ at world point `q`, in `f64` (for tests and figures).
    pub fn value(&self, q: DVec2) -> f64 {
        match self {
            Density::Uniform => 1.0,
            Density::Gaussian { components } => components
                .iter()
                .map(|c| {
                    let r2 = (q - DVec2::from(c.center)).length_squared();
                    c.weight * (-r2 / (2.0 * c.sigma * c.sigma)).exp()
                })
                .sum(),
            Density::Exponential { center, rate } => {
                (-rate * (q - DVec2::from(*center)).length()).exp()
            }
        }
    }

    /// The packed terms both backends evaluate (at least one, so buffers are never empty).
    pub fn pack(&self, grid: &Grid) -> Vec<DensityTerm> {
        let norm = 1.0 / self.bound();
        let offset = |c: [f64; 2]| [(grid.origin.x - c[0]) as f32, (grid.origin.y - c[1]) as f32];
        match self {
            Density::Uniform => vec![DensityTerm {
                offset: [0.0; 2],
                shape: 0.0,
                weight: 1.0,
            }],
            Density::Gaussian { components } => components
                .iter()
                .map(|c| DensityTerm {
                    offset: offset(c.center),
                    shape: (1.0 / (2.0 * c.sigma * c.sigma)) as f32,
                    weight: (c.weight * norm) as f32,
                })
                .collect(),
            Density::Exponential { center, rate } => vec![DensityTerm {
                offset: offset(*center),
                shape: *rate as f32,
                weight: 1.0,
            }],
        }
    }
}

/// Packed φ at the centre of cell `(i, j)`. Twin of `density_at` in `shaders/common.wgsl`.
pub fn density_at(kind: u32, terms: &[DensityTerm], cell_size: f32, i: u32, j: u32) -> f32 {
    let cx = (i as f32 + 0.5) * cell_size;
    let cy = (j as f32 + 0.5) * cell_size;
    match kind {
        kind::GAUSSIAN => {
            let mut sum = 0.0f32;
            for t in terms {
                let dx = cx + t.offset[0];
                let dy = cy + t.offset[1];
                sum += t.weight * (-(dx * dx + dy * dy) * t.shape).exp();
            }
            sum
        }
        kind::EXPONENTIAL => {
            let t = &terms[0];
            let dx = cx + t.offset[0];
            let dy = cy + t.offset[1];
            t.weight * (-t.shape * (dx * dx + dy * dy).sqrt()).exp()
        }
        _ => 1.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packed_density_matches_the_exact_value_over_its_bound() {
        let grid = Grid::covering(DVec2::new(10.0, 20.0), DVec2::new(11.0, 21.0), 64);
        let densities = [
            Density::Uniform,
            Density::Gaussian {
                components: vec![
                    GaussianComponent {
                        center: [10.3, 20.4],
                        sigma: 0.2,
                        weight: 2.0,
                    },
                    GaussianComponent {
                        center: [10.8, 20.7],
                        sigma: 0.1,
                        weight: 1.0,
                    },
                ],
            },
            Density::Exponential {
                center: [10.1, 20.1],
                rate: 3.0,
            },
        ];
        for d in &densities {
            let terms = d.pack(&grid);
            for (i, j) in [(0, 0), (13, 40), (63, 63)] {
                let packed = density_at(d.code(), &terms, grid.cell_size as f32, i, j);
                let exact = d.value(grid.cell_centre(i, j)) / d.bound();
                assert!(
                    (f64::from(packed) - exact).abs() <= 1e-6,
                    "{d:?} at {i},{j}"
                );
            }
        }
    }
}
