//! SplitMix64: a tiny, fixed random stream, so that `init = "random"` places the same
//! vehicles for a seed on every platform and every version of covgrid.

/// The SplitMix64 generator (Steele, Lea, Flood 2014).
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        SplitMix64(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        finalize(self.0)
    }

    /// Uniform in [0, 1), 53 bits.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// SplitMix64's output function: a bijective 64-bit mix (also the lattice hash's,
/// `backend::status`; its WGSL twin is `mix` in `shaders/status.wgsl`).
pub fn finalize(z: u64) -> u64 {
    let z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    let z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    #[test]
    fn stream_is_fixed() {
        // First output for seed 0 from the reference implementation.
        assert_eq!(super::SplitMix64::new(0).next_u64(), 0xe220_a839_7b1d_cdaf);
    }
}
