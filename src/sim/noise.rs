//! A small seeded random source for sensor noise: SplitMix64 (Steele, Lea, Flood 2014) for
//! uniform bits and the Box-Muller transform for Gaussian samples.
//!
//! Hand-written on purpose: the sequence for a seed is fixed by this file, not by a crate's
//! version, so a recorded trace stays reproducible across dependency updates.

/// Seeded Gaussian noise source. The same seed gives the same sequence on every platform.
#[derive(Clone, Debug)]
pub struct Noise {
    state: u64,
    /// The second Box-Muller sample, kept for the next call.
    spare: Option<f64>,
}

impl Noise {
    /// A source seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        Self {
            state: seed,
            spare: None,
        }
    }

    /// The next 64 uniform bits (SplitMix64).
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A uniform sample in (0, 1]: 53 random bits, never zero (Box-Muller takes its log).
    pub fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 1.0) * (1.0 / (1u64 << 53) as f64)
    }

    /// A standard normal sample.
    pub fn gaussian(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let r = (-2.0 * self.uniform().ln()).sqrt();
        let phi = std::f64::consts::TAU * self.uniform();
        let (s, c) = phi.sin_cos();
        self.spare = Some(r * s);
        r * c
    }

    /// `mean + std * N(0, 1)`; with `std == 0` no sample is drawn, so ideal sensors leave
    /// the sequence of the others unchanged.
    pub fn sample(&mut self, mean: f64, std: f64) -> f64 {
        if std == 0.0 {
            mean
        } else {
            mean + std * self.gaussian()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_sequence_and_plausible_moments() {
        let mut a = Noise::new(7);
        let mut b = Noise::new(7);
        let n = 200_000;
        let (mut sum, mut sq) = (0.0, 0.0);
        for _ in 0..n {
            let x = a.gaussian();
            assert_eq!(x.to_bits(), b.gaussian().to_bits());
            sum += x;
            sq += x * x;
        }
        let mean = sum / n as f64;
        let var = sq / n as f64 - mean * mean;
        assert!(mean.abs() < 0.01, "{mean}");
        assert!((var - 1.0).abs() < 0.02, "{var}");
        assert_ne!(Noise::new(8).next_u64(), Noise::new(7).next_u64());
    }

    #[test]
    fn known_first_value() {
        // SplitMix64's reference output for seed 0.
        assert_eq!(Noise::new(0).next_u64(), 0xE220_A839_7B1D_CDAF);
    }
}
