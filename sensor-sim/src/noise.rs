//! Counter-based meter noise: the noise of sample k is a function of (seed, k) only.
//!
//! Each sample draws its three standard normals from a fresh `StdRng` (ChaCha12 in rand 0.9.2, pinned in the
//! workspace) keyed by the 32-byte seed (seed, k, a fixed tag). So sample k has the same noise whether the run
//! started at 0 or was resumed at any j ≤ k, and distinct (seed, k) never share a key. Gaussian draws use
//! `rand_distr::StandardNormal`.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

/// Tag in the key's last 16 bytes, so this stream is not any other use of the same (seed, k).
const TAG: &[u8; 16] = b"selforg-meter-nz";

/// The generator for sample `seq` of a run with noise seed `seed`.
pub fn sample_rng(seed: u64, seq: u64) -> StdRng {
    let mut key = [0u8; 32];
    key[..8].copy_from_slice(&seed.to_le_bytes());
    key[8..16].copy_from_slice(&seq.to_le_bytes());
    key[16..].copy_from_slice(TAG);
    StdRng::from_seed(key)
}

/// Sample `seq`'s meter noise, `sigma` (velocity, angle, position) times three independent N(0, 1) draws.
pub fn meter_noise(seed: u64, seq: u64, sigma: [f64; 3]) -> [f64; 3] {
    let mut rng = sample_rng(seed, seq);
    sigma.map(|s| s * rng.sample::<f64, _>(StandardNormal))
}

/// Tag of the outlier stream (a key distinct from the noise's for the same (seed, k)).
const OUTLIER_TAG: &[u8; 16] = b"selforg-outliers";

/// Sample `seq`'s outlier draws per meter (velocity, angle, position): a uniform u ∈ [0, 1) (the sample is hit
/// when u < rate) and a sign ±1, counter-based like the noise, so a resumed run draws the same outliers.
pub fn outlier_draws(seed: u64, seq: u64) -> [(f64, f64); 3] {
    let mut key = [0u8; 32];
    key[..8].copy_from_slice(&seed.to_le_bytes());
    key[8..16].copy_from_slice(&seq.to_le_bytes());
    key[16..].copy_from_slice(OUTLIER_TAG);
    let mut rng = StdRng::from_seed(key);
    [0; 3].map(|_| {
        let u: f64 = rng.random();
        let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
        (u, sign)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_and_seq_give_the_same_noise_and_others_differ() {
        let sigma = [0.05, 2.4e-5, 30.0];
        assert_eq!(meter_noise(7, 1000, sigma), meter_noise(7, 1000, sigma));
        assert_ne!(meter_noise(7, 1000, sigma), meter_noise(7, 1001, sigma));
        assert_ne!(meter_noise(7, 1000, sigma), meter_noise(8, 1000, sigma));
        // Swapping seed and seq must not give the same key.
        assert_ne!(meter_noise(3, 5, sigma), meter_noise(5, 3, sigma));
    }

    /// Over N = 40 000 samples the sample mean of each N(0, σ²) component has standard error σ/√N = 0.005σ and
    /// the sample σ has ≈ σ/√(2N) = 0.0035σ; the bounds (0.025σ and 3 %) are about 5 and 8 standard errors, and
    /// the seed is fixed, so the test is deterministic.
    #[test]
    fn noise_has_the_requested_sigma_and_no_bias() {
        let sigma = [0.05, 2.4e-5, 30.0];
        let n = 40_000;
        let mut sum = [0.0; 3];
        let mut sum_sq = [0.0; 3];
        let mut lag_product = 0.0;
        let mut previous = [0.0; 3];
        for seq in 0..n {
            let x = meter_noise(1966, seq, sigma);
            for i in 0..3 {
                sum[i] += x[i];
                sum_sq[i] += x[i] * x[i];
            }
            lag_product += x[0] * previous[0] / (sigma[0] * sigma[0]);
            previous = x;
        }
        let n = n as f64;
        for i in 0..3 {
            let mean = sum[i] / n;
            let sd = (sum_sq[i] / n - mean * mean).sqrt();
            assert!(mean.abs() < 0.025 * sigma[i], "component {i}: mean {mean}");
            assert!((sd / sigma[i] - 1.0).abs() < 0.03, "component {i}: sd {sd} vs {}", sigma[i]);
        }
        // Lag-1 correlation of consecutive samples: standard error 1/√N = 0.005.
        assert!((lag_product / n).abs() < 0.025, "lag-1 correlation {}", lag_product / n);
    }
}
