//! Physical constants of the channel (`model.md`, "State and dynamics").

/// Gravity g [m/s²] (standard gravity).
pub const GRAVITY_MPS2: f64 = 9.80665;

/// Earth radius R [m].
pub const EARTH_RADIUS_M: f64 = 6.371e6;

/// Schuler frequency ω = √(g/R) [rad/s] (period 2π/ω ≈ 84.4 min).
pub const SCHULER_RADPS: f64 = 1.240_670_726_594_529_7e-3;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schuler_frequency_is_sqrt_g_over_r() {
        let expected = (GRAVITY_MPS2 / EARTH_RADIUS_M).sqrt();
        assert!((SCHULER_RADPS - expected).abs() <= 1e-15 * expected, "{SCHULER_RADPS} vs {expected}");
        let period_min = 2.0 * std::f64::consts::PI / SCHULER_RADPS / 60.0;
        assert!((period_min - 84.4).abs() < 0.05, "Schuler period {period_min} min");
    }
}
