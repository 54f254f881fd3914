//! The heat map's colours: a viridis-like perceptual colormap and the density scale.
//!
//! # How it works
//! [`VIRIDIS`] holds ten colours sampled evenly from matplotlib's viridis (dark blue-purple
//! to yellow, perceptually uniform and readable in grey scale); [`sample`] interpolates
//! linearly between the two stops around `t ∈ [0, 1]`. [`HeatScale`] turns a density value
//! into `t`: `φ / max φ` for the linear scale, or the position of `ln φ` between the
//! smallest and largest φ for the log scale (for peaked densities, whose tails a linear
//! scale paints all alike).

use crate::render::options::ColormapScale;

/// Viridis at t = 0, 1/9, …, 1 (sRGB).
pub const VIRIDIS: [[u8; 3]; 10] = [
    [0x44, 0x01, 0x54],
    [0x48, 0x28, 0x78],
    [0x3e, 0x49, 0x89],
    [0x31, 0x68, 0x8e],
    [0x26, 0x82, 0x8e],
    [0x1f, 0x9e, 0x89],
    [0x35, 0xb7, 0x79],
    [0x6e, 0xce, 0x58],
    [0xb5, 0xde, 0x2b],
    [0xfd, 0xe7, 0x25],
];

/// The colour at `t` (clamped to `[0, 1]`; NaN reads as 0).
pub fn sample(t: f64) -> [u8; 3] {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let x = t * (VIRIDIS.len() - 1) as f64;
    let k = (x.floor() as usize).min(VIRIDIS.len() - 2);
    let f = x - k as f64;
    let (a, b) = (VIRIDIS[k], VIRIDIS[k + 1]);
    std::array::from_fn(|c| {
        (f64::from(a[c]) + (f64::from(b[c]) - f64::from(a[c])) * f).round() as u8
    })
}

/// Smallest φ the log scale resolves, relative to the largest (12 decades).
const LOG_FLOOR: f64 = 1e-12;

/// Maps density values to colormap positions for one run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeatScale {
    scale: ColormapScale,
    min: f64,
    max: f64,
}

impl HeatScale {
    /// The scale for densities whose values (over the domain) are `values`.
    pub fn fit(scale: ColormapScale, values: impl IntoIterator<Item = f64>) -> HeatScale {
        let (mut min, mut max) = (f64::INFINITY, 0.0f64);
        for v in values.into_iter().filter(|v| v.is_finite() && *v > 0.0) {
            min = min.min(v);
            max = max.max(v);
        }
        if max <= 0.0 {
            min = 0.0;
        }
        HeatScale {
            scale,
            min: min.max(max * LOG_FLOOR),
            max,
        }
    }

    /// The colormap position of density `phi`.
    pub fn position(&self, phi: f64) -> f64 {
        if self.max <= 0.0 || !phi.is_finite() || phi <= 0.0 {
            return 0.0;
        }
        match self.scale {
            ColormapScale::Linear => phi / self.max,
            ColormapScale::Log => {
                let span = (self.max / self.min).ln();
                if span <= 0.0 {
                    1.0
                } else {
                    (phi.max(self.min) / self.min).ln() / span
                }
            }
        }
    }

    /// The colour of density `phi`.
    pub fn colour(&self, phi: f64) -> [u8; 3] {
        sample(self.position(phi))
    }

    /// Linear or log.
    pub fn kind(&self) -> ColormapScale {
        self.scale
    }

    /// Smallest and largest density the scale spans.
    pub fn range(&self) -> (f64, f64) {
        match self.scale {
            ColormapScale::Linear => (0.0, self.max),
            ColormapScale::Log => (self.min, self.max),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ends_and_stops_are_the_table() {
        assert_eq!(sample(0.0), VIRIDIS[0]);
        assert_eq!(sample(1.0), VIRIDIS[9]);
        assert_eq!(sample(5.0 / 9.0), VIRIDIS[5]);
        assert_eq!(sample(-3.0), VIRIDIS[0]);
        assert_eq!(sample(f64::NAN), VIRIDIS[0]);
        let mid = sample(0.5 / 9.0);
        for c in 0..3 {
            let (a, b) = (
                VIRIDIS[0][c].min(VIRIDIS[1][c]),
                VIRIDIS[0][c].max(VIRIDIS[1][c]),
            );
            assert!(mid[c] >= a && mid[c] <= b);
        }
    }

    #[test]
    fn linear_and_log_positions() {
        let lin = HeatScale::fit(ColormapScale::Linear, [1e-4, 1e-2, 1.0]);
        assert_eq!(lin.position(1.0), 1.0);
        assert!((lin.position(0.5) - 0.5).abs() < 1e-12);
        let log = HeatScale::fit(ColormapScale::Log, [1e-4, 1e-2, 1.0]);
        assert!((log.position(1e-2) - 0.5).abs() < 1e-12);
        assert_eq!(log.position(1e-4), 0.0);
        assert_eq!(log.position(0.0), 0.0);
        let flat = HeatScale::fit(ColormapScale::Log, [2.0, 2.0]);
        assert_eq!(flat.position(2.0), 1.0);
        let empty = HeatScale::fit(ColormapScale::Linear, []);
        assert_eq!(empty.position(1.0), 0.0);
    }
}
