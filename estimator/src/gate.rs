//! The per-sample gate of one meter and its noise statistic (`model.md`, "Meters": the outlier gate and its
//! trap). O(1) per sample, a few numbers of state.
//!
//! Both work on the raw difference l = INS − meter, never on the compensation: l is the INS error plus the
//! meter's bias and noise, a smooth signal (the INS error moves with the Schuler period, 84 min) plus white
//! noise, so a compensation changing at a cycle boundary cannot disturb them, and a new systematic error — a
//! gyro step, a ramp — is followed like any other slow change instead of being rejected (the trap: a gate
//! against the compensation's prediction rejects exactly the growing residuals of a new systematic error,
//! and the maladjustment test never sees it).
//!
//! **Gate.** A local predictor, an α-β (level and trend) filter with α = 0.2, β = α²/(2 − α) (Benedict–
//! Bordner), predicts l_k from the accepted readings before it:
//!
//! ```text
//! p_k = x + v·Δt,   e_k = l_k − p_k,   reject when |e_k| > g·σ·√(κ·max(q, 1))
//! accepted:  x ← p_k + α·e_k,   v ← v + (β/Δt)·e_k
//! ```
//!
//! κ = 1 + Var(p)/σ² is the filter's steady-state innovation variance over σ² (1.178 for α = 0.2, computed in
//! [`innovation_variance_factor`]). q tracks the innovations' scale, q ← q + w·(min(e²/(κσ²), 9q) − q) with
//! w = 0.01 over every reading: a noise increase raises it within ~100 readings so that a noisier meter is not
//! gated away (the variance test re-weights it instead), while each outlier moves it by at most 8w·q (with 2 %
//! outliers q settles near 1.2, a gate of 5.5σ). Only accepted readings move the predictor, so the outliers it
//! rejects cannot corrupt it. A run of [`RESET_AFTER`] rejections in a row means the level itself moved (a
//! meter bias step): the predictor restarts at the reading and accepts it — the rejected fraction stays
//! bounded and a step is never locked out. The lag of the filter behind a curving signal is a·Δt²/β (2.3 m
//! for the 0.05 m/s² of an uncompensated 30 km Schuler oscillation at 1 Hz, against σ = 30 m).
//!
//! **Noise statistic.** For three consecutive accepted readings equally spaced in time, the second difference
//! d = l_k − 2l_{k−1} + l_{k−2} has variance 6σ² for white noise, and anything smooth (the INS error, a bias, a
//! ramp) contributes a·Δt² — nothing. Σ d²/(6σ²) over a block, with the count of terms, is the variance test's
//! input ([`crate::variance`]: ν = Σ/n with k = 18n/35 degrees of freedom). A stuck meter gives d = 0 exactly
//! (ν → 0, the collapse test), a meter five times noisier ν ≈ 25.

/// Consecutive rejections after which the predictor restarts at the reading (4 outliers in a row at a 2 %
/// outlier rate: 1.6e-7 per reading).
pub const RESET_AFTER: u32 = 4;
/// Readings after a (re)start during which the gate is three times wider (the trend is still settling).
pub const WARM_UP: u32 = 10;
const ALPHA: f64 = 0.2;
const BETA: f64 = ALPHA * ALPHA / (2.0 - ALPHA);
const SCALE_WEIGHT: f64 = 0.01;
const SCALE_CLIP: f64 = 9.0;

/// 1 + Var(prediction)/σ² of the α-β filter in steady state, by iterating the error covariance (per-sample
/// units: the trend error times Δt).
pub fn innovation_variance_factor() -> f64 {
    // State error (position ε, trend·Δt u); measurement noise variance 1.
    let (mut pxx, mut pxu, mut puu) = (1.0_f64, 0.0_f64, 0.0_f64);
    let mut innovation_var = 1.0;
    for _ in 0..10_000 {
        // Prediction: ε⁻ = ε + u.
        let (mxx, mxu, muu) = (pxx + 2.0 * pxu + puu, pxu + puu, puu);
        innovation_var = 1.0 + mxx;
        // Update with the innovation i = n − ε⁻: ε = (1−α)ε⁻ + α n, u = u − β ε⁻ + β n.
        let a = ALPHA;
        let b = BETA;
        pxx = (1.0 - a).powi(2) * mxx + a * a;
        pxu = (1.0 - a) * (mxu - b * mxx) + a * b;
        puu = muu - 2.0 * b * mxu + b * b * mxx + b * b;
    }
    innovation_var
}

/// Whether the gate let a reading through.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GateOutcome {
    Accepted,
    Rejected,
}

/// One meter's gate and second-difference chain (serializable exactly: all its numbers are finite).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Gate {
    gate_sigma: f64,
    kappa: f64,
    /// Restart the predictor when the gap since the last accepted reading exceeds this [s].
    restart_gap_s: f64,
    started: bool,
    level: f64,
    trend_per_s: f64,
    last_t_s: f64,
    scale: f64,
    rejected_in_a_row: u32,
    warm_up_left: u32,
    /// The last two accepted readings (t, l), older first.
    chain: [Option<(f64, f64)>; 2],
}

/// A second difference produced by an accepted reading: d²/(6σ²).
pub type SecondDifference = Option<f64>;

impl Gate {
    pub fn new(gate_sigma: f64, restart_gap_s: f64) -> Gate {
        Gate {
            gate_sigma,
            kappa: innovation_variance_factor(),
            restart_gap_s,
            started: false,
            level: 0.0,
            trend_per_s: 0.0,
            last_t_s: 0.0,
            scale: 1.0,
            rejected_in_a_row: 0,
            warm_up_left: 0,
            chain: [None, None],
        }
    }

    /// Judges reading `l` at `t_s` with the σ the meter is currently believed to have; on acceptance also
    /// returns the new second difference normalized by `sigma_nominal`, if three equally spaced accepted
    /// readings are available.
    pub fn judge(&mut self, t_s: f64, l: f64, sigma: f64, sigma_nominal: f64) -> (GateOutcome, SecondDifference) {
        if !self.started || t_s - self.last_t_s > self.restart_gap_s {
            self.restart(t_s, l);
            return (GateOutcome::Accepted, self.chain_push(t_s, l, sigma_nominal));
        }
        let dt = t_s - self.last_t_s;
        let e = l - (self.level + self.trend_per_s * dt);
        let ratio = e * e / (self.kappa * sigma * sigma);
        let widen = if self.warm_up_left > 0 { 9.0 } else { 1.0 };
        let accept = ratio <= widen * self.gate_sigma * self.gate_sigma * self.scale.max(1.0);
        self.scale += SCALE_WEIGHT * (ratio.min(SCALE_CLIP * self.scale) - self.scale);
        if accept {
            self.level += self.trend_per_s * dt + ALPHA * e;
            if dt > 0.0 {
                self.trend_per_s += BETA / dt * e;
            }
            self.last_t_s = t_s;
            self.rejected_in_a_row = 0;
            self.warm_up_left = self.warm_up_left.saturating_sub(1);
            return (GateOutcome::Accepted, self.chain_push(t_s, l, sigma_nominal));
        }
        self.rejected_in_a_row += 1;
        if self.rejected_in_a_row >= RESET_AFTER {
            // The level moved: restart there (keeping the trend) and take the reading.
            let trend = self.trend_per_s;
            self.restart(t_s, l);
            self.trend_per_s = trend;
            return (GateOutcome::Accepted, self.chain_push(t_s, l, sigma_nominal));
        }
        (GateOutcome::Rejected, None)
    }

    fn restart(&mut self, t_s: f64, l: f64) {
        self.started = true;
        self.level = l;
        self.trend_per_s = 0.0;
        self.last_t_s = t_s;
        self.rejected_in_a_row = 0;
        self.warm_up_left = WARM_UP;
        self.chain = [None, None];
    }

    fn chain_push(&mut self, t_s: f64, l: f64, sigma: f64) -> SecondDifference {
        let out = match self.chain {
            [Some((t0, l0)), Some((t1, l1))] => {
                let (h0, h1) = (t1 - t0, t_s - t1);
                // Equally spaced (to 0.1 %): a reading in between was rejected or lost otherwise.
                ((h1 - h0).abs() <= 1e-3 * h0).then(|| {
                    let d = l - 2.0 * l1 + l0;
                    d * d / (6.0 * sigma * sigma)
                })
            }
            _ => None,
        };
        self.chain = [self.chain[1], Some((t_s, l))];
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};
    use rand_distr::StandardNormal;

    #[test]
    fn kappa_matches_the_closed_form() {
        // Kalata: Var(prediction)/σ² = (2α² + 2β + αβ) / (α(4 − 2α − β)) for the α-β filter.
        let (a, b) = (ALPHA, BETA);
        let closed = 1.0 + (2.0 * a * a + 2.0 * b + a * b) / (a * (4.0 - 2.0 * a - b));
        assert!((innovation_variance_factor() - closed).abs() < 1e-9, "{} vs {closed}", innovation_variance_factor());
    }

    /// 200 000 readings of a curving signal (a 30 km Schuler oscillation, σ = 30 m) with 2 % outliers at 20σ:
    /// every outlier is rejected (a 20σ error against a gate near 5.5σ), at most 1e-4 of the clean readings
    /// (the Gaussian rate beyond 5σ is 5.7e-7; the bound leaves room for the filter's lag); ν ≈ 1 within 2 %
    /// (its standard error is √(2/k) = 0.45 % for k ≈ 0.5·190 000). Seeded.
    #[test]
    fn gate_rejects_outliers_not_signal_and_second_differences_measure_the_noise() {
        let mut rng = StdRng::seed_from_u64(11);
        let mut gate = Gate::new(5.0, 10.0);
        let (sigma, omega) = (30.0, 1.24e-3);
        let (mut clean, mut clean_rejected, mut hits, mut hits_rejected) = (0u64, 0u64, 0u64, 0u64);
        let (mut sum, mut n) = (0.0, 0u64);
        for k in 0..200_000u64 {
            let t = k as f64;
            let hit = rng.random::<f64>() < 0.02;
            let mut l = 30_000.0 * (omega * t).sin() + sigma * rng.sample::<f64, _>(StandardNormal);
            if hit {
                l += if rng.random::<bool>() { 20.0 } else { -20.0 } * sigma;
            }
            let (outcome, d2) = gate.judge(t, l, sigma, sigma);
            let rejected = outcome == GateOutcome::Rejected;
            if hit {
                hits += 1;
                hits_rejected += u64::from(rejected);
            } else {
                clean += 1;
                clean_rejected += u64::from(rejected);
            }
            if let Some(d2) = d2 {
                sum += d2;
                n += 1;
            }
        }
        assert!(hits_rejected as f64 >= 0.99 * hits as f64, "{hits_rejected} of {hits}");
        assert!((clean_rejected as f64) <= 1e-4 * clean as f64, "{clean_rejected} of {clean}");
        let nu = sum / n as f64;
        assert!((nu - 1.0).abs() < 0.02, "ν = {nu}");
    }

    /// A stuck reading gives ν = 0; a step in the level is taken after RESET_AFTER rejections.
    #[test]
    fn stuck_readings_collapse_and_a_step_is_not_locked_out() {
        let mut gate = Gate::new(5.0, 10.0);
        for k in 0..100 {
            let (outcome, d2) = gate.judge(k as f64, 7.0 + 0.001 * k as f64, 1.0, 1.0);
            assert_eq!(outcome, GateOutcome::Accepted);
            assert!(d2.is_none_or(|d| d < 1e-20));
        }
        let outcomes: Vec<GateOutcome> = (100..110).map(|k| gate.judge(k as f64, 1000.0, 1.0, 1.0).0).collect();
        assert_eq!(outcomes.iter().filter(|o| **o == GateOutcome::Rejected).count(), RESET_AFTER as usize - 1);
        assert!(outcomes[RESET_AFTER as usize - 1..].iter().all(|o| *o == GateOutcome::Accepted));
    }
}
