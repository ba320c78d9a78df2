//! The simulated samples: truth, INS indications and meter readings at t_k = k / rate_hz.
//!
//! For sample k (t = t_k), with the vehicle's true velocity v, position s = v·t and angle s/R, the true error
//! state (δv, φ, δs) integrated by [`crate::integrate`] and the true f6, f7, f8 at t (faults included):
//!
//! ```text
//! INS:    velocity = v + δv          angle = s/R + (δs/R − φ)      position = s + δs
//! meters: velocity = v + f6 + n_v    angle = s/R + f7 + n_a        position = s + f8 + n_p
//! ```
//!
//! so INS − meter = (δv − f6, (δs/R − φ) − f7, δs − f8) − n, which is `model.md`'s l_v, l_a, l_p ("Measurements",
//! position in metres) plus zero-mean white noise n ~ N(0, σ²) per meter ([`crate::noise`]).
//!
//! Meter faults (`[[meter_fault]]`, `scenario::meters`) act on the readings only: a dead meter's bit in `present`
//! is cleared (its reading is then the healthy one, never to be used); a stuck meter repeats the reading of
//! the last sample before the fault (recomputed: the reading of sample j depends only on j); a noisy meter's
//! noise is factor·n; an outlier adds ±factor·σ to the reading of a sample hit (counter-based draw,
//! [`crate::noise::outlier_draws`]). The σ in the sample stays the nominal one.
//!
//! Samples are k = 0, 1, …, N − 1 with N = ⌊duration_s·rate_hz⌋ ([`Scenario::sample_count`]): every sample
//! time is < duration_s, and a cycle [j·cycle_s, (j + 1)·cycle_s) holds cycle_s·rate_hz of them.

use crate::integrate::propagate;
use crate::noise::{meter_noise, outlier_draws};
use model::{EARTH_RADIUS_M, ErrorState, MeasurementKind, PARAM_COUNT, Param};
use scenario::{Scenario, condition_at};

/// One simulated sample. Arrays of three are (velocity [m/s], angle [rad], position [m]), the order of
/// `model::MeasurementKind::index`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimSample {
    /// Sample number k, from 0.
    pub seq: u64,
    /// Simulated time t_k = k / rate_hz [s].
    pub t_s: f64,
    /// INS indications: truth + INS error.
    pub ins: [f64; 3],
    /// External meter readings: truth + meter bias + noise.
    pub meter: [f64; 3],
    /// 1σ of each meter's noise (from `[noise]`).
    pub sigma: [f64; 3],
    /// The true INS error (δv, φ, δs) at t_k.
    pub truth_error: ErrorState,
    /// The true f1..f8 at t_k (SI, column order), faults included; f3, f4, f5 are the t = 0 state.
    pub true_params: [f64; PARAM_COUNT],
    /// The vehicle's true velocity, angle and position.
    pub vehicle: [f64; 3],
    /// Bit k set: meter k has a reading (cleared by a `dead` meter fault); the bits of `meters_present`.
    pub present: u8,
    /// Bit k set: meter k's reading carries an outlier (`outliers` meter fault), for evaluation.
    pub outliers: u8,
}

impl SimSample {
    /// The measurement the estimator forms, INS − meter (velocity, angle, position): l_v, l_a, l_p + noise.
    pub fn measurement(&self) -> [f64; 3] {
        [0, 1, 2].map(|i| self.ins[i] - self.meter[i])
    }
}

/// Iterates over a scenario's samples, integrating the truth from one sample to the next.
#[derive(Debug, Clone)]
pub struct Simulator {
    scenario: Scenario,
    breakpoints_s: Vec<f64>,
    sample_count: u64,
    /// The sample `next_sample` returns next.
    next_seq: u64,
    /// The true error state at the time of `next_seq`.
    state: ErrorState,
}

impl Simulator {
    /// A simulator at sample 0, from the `[truth]` initial state (f3, f4, f5).
    pub fn new(scenario: &Scenario) -> Simulator {
        Simulator {
            scenario: scenario.clone(),
            breakpoints_s: scenario.breakpoints_s(),
            sample_count: scenario.sample_count(),
            next_seq: 0,
            state: scenario.initial_state(),
        }
    }

    /// A simulator whose next sample is `seq`, bit-identical to the one an uninterrupted run produces there:
    /// the truth is re-integrated from 0 over the same intervals (RK4 is cheap: a day at 1 Hz takes a few
    /// milliseconds) and the noise is per sample ([`crate::noise`]). A `seq` at or past the end gives a finished
    /// simulator.
    pub fn resume_at(scenario: &Scenario, seq: u64) -> Simulator {
        let mut sim = Simulator::new(scenario);
        let target = seq.min(sim.sample_count);
        while sim.next_seq < target {
            sim.advance();
        }
        sim.next_seq = seq.max(sim.next_seq);
        sim
    }

    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The number of samples of the run, N.
    pub fn sample_count(&self) -> u64 {
        self.sample_count
    }

    /// The sequence number the next call to [`Simulator::next_sample`] returns.
    pub fn next_seq(&self) -> u64 {
        self.next_seq
    }

    /// The next sample, or `None` after the last one (k = N − 1).
    pub fn next_sample(&mut self) -> Option<SimSample> {
        if self.next_seq >= self.sample_count {
            return None;
        }
        let sample = self.sample();
        self.advance();
        Some(sample)
    }

    /// The sample at `next_seq` from the current state.
    fn sample(&self) -> SimSample {
        let seq = self.next_seq;
        let t_s = self.scenario.sample_time_s(seq);
        let e = self.state;
        let true_params = self.scenario.true_params_at(t_s);
        let velocity_mps = self.scenario.vehicle().velocity_mps;
        let position_m = velocity_mps * t_s;
        let vehicle = [velocity_mps, position_m / EARTH_RADIUS_M, position_m];
        let ins_error = [e.velocity_mps, e.angle_error_rad(), e.position_m];
        let sigma = self.scenario.noise().sigmas();
        let mut meter = [0.0; 3];
        let mut present = 0;
        let mut outliers = 0;
        for kind in MeasurementKind::ALL {
            let k = kind.index();
            let condition = condition_at(self.scenario.meter_faults(), kind, t_s);
            if !condition.dead {
                present |= 1 << k;
            }
            let reading_seq = match condition.stuck_since_s {
                // The last sample before the fault started (the first sample when it starts at 0).
                Some(since_s) => {
                    ((since_s * self.scenario.run().rate_hz * (1.0 - 1e-12)).ceil() as u64).saturating_sub(1).min(seq)
                }
                None => seq,
            };
            let (value, hit) = self.reading(kind, reading_seq);
            meter[k] = value;
            if hit {
                outliers |= 1 << k;
            }
        }
        SimSample {
            seq,
            t_s,
            ins: [0, 1, 2].map(|i| vehicle[i] + ins_error[i]),
            meter,
            sigma,
            truth_error: e,
            true_params,
            vehicle,
            present,
            outliers,
        }
    }

    /// The reading meter `kind` gives at sample `seq` (a function of seq alone): truth + bias + noise (times the
    /// noise factor of a `noise` fault) + an outlier if one hits; and whether one hit.
    fn reading(&self, kind: MeasurementKind, seq: u64) -> (f64, bool) {
        let k = kind.index();
        let t_s = self.scenario.sample_time_s(seq);
        let bias = self.scenario.true_params_at(t_s)
            [[Param::VelocityMeterBias, Param::AngleMeterBias, Param::PositionMeterBias][k].index()];
        let velocity_mps = self.scenario.vehicle().velocity_mps;
        let position_m = velocity_mps * t_s;
        let vehicle = [velocity_mps, position_m / EARTH_RADIUS_M, position_m][k];
        let sigma = self.scenario.noise().sigmas();
        let seed = self.scenario.run().seed;
        let condition = condition_at(self.scenario.meter_faults(), kind, t_s);
        let noise = meter_noise(seed, seq, sigma)[k] * condition.noise_factor;
        let mut value = vehicle + bias + noise;
        let mut hit = false;
        if let Some((rate, size)) = condition.outliers {
            let (u, sign) = outlier_draws(seed, seq)[k];
            if u < rate {
                value += sign * size * sigma[k];
                hit = true;
            }
        }
        (value, hit)
    }

    /// Moves the truth from t_k to t_{k+1}.
    fn advance(&mut self) {
        let from_s = self.scenario.sample_time_s(self.next_seq);
        let to_s = self.scenario.sample_time_s(self.next_seq + 1);
        self.state = propagate(&self.scenario, &self.breakpoints_s, &self.state, from_s, to_s);
        self.next_seq += 1;
    }
}

impl Iterator for Simulator {
    type Item = SimSample;

    fn next(&mut self) -> Option<SimSample> {
        self.next_sample()
    }
}

/// The `[noise]` and `[prior]` tables of this crate's unit-test scenarios (the default meters' noise, a unit
/// prior on every parameter); each test adds its `[run]` and `[truth]`.
#[cfg(test)]
pub(crate) const TEST_NOISE_AND_PRIOR: &str = r#"
[noise]
velocity_mps = 0.05
angle_rad = 2.4e-5
position_m = 30
[prior]
f1 = 1
f2 = 1
f3 = 1
f4 = 1
f5 = 1
f6 = 1
f7 = 1
f8 = 1
"#;

#[cfg(test)]
mod tests {
    use super::*;

    /// 100 s at 2 Hz, constant biases and a moving vehicle.
    static TEXT: std::sync::LazyLock<String> = std::sync::LazyLock::new(|| {
        let run = "[run]\nduration_s = 100\nrate_hz = 2\ncycle_s = 50\nseed = 9\n";
        let truth = "[truth]\nf3 = 0.2\nf6 = 0.02\nf7 = 1e-5\nf8 = 10\n[vehicle]\nvelocity_mps = 10\n";
        format!("{run}{truth}{TEST_NOISE_AND_PRIOR}")
    });

    #[test]
    fn run_has_duration_times_rate_samples_all_before_the_end() {
        let s = Scenario::from_str(&TEXT, "test").unwrap();
        let samples: Vec<SimSample> = Simulator::new(&s).collect();
        assert_eq!(samples.len(), 200);
        assert_eq!(samples[0].t_s, 0.0);
        assert_eq!(samples[199].seq, 199);
        assert_eq!(samples[199].t_s, 99.5);
    }

    #[test]
    fn first_sample_is_truth_plus_errors() {
        let s = Scenario::from_str(&TEXT, "test").unwrap();
        let first = Simulator::new(&s).next_sample().unwrap();
        assert_eq!(first.truth_error, ErrorState { velocity_mps: 0.2, tilt_rad: 0.0, position_m: 0.0 });
        assert_eq!(first.vehicle, [10.0, 0.0, 0.0]);
        assert_eq!(first.ins, [10.2, 0.0, 0.0]);
        let noise = meter_noise(9, 0, first.sigma);
        let m = first.measurement();
        assert!((m[0] - (0.2 - 0.02 - noise[0])).abs() < 1e-13, "{m:?}");
        assert!((m[1] - (-1e-5 - noise[1])).abs() < 1e-18, "{m:?}");
        assert!((m[2] - (-10.0 - noise[2])).abs() < 1e-12, "{m:?}");
    }

    #[test]
    fn resume_past_the_end_is_finished() {
        let s = Scenario::from_str(&TEXT, "test").unwrap();
        assert!(Simulator::resume_at(&s, 200).next_sample().is_none());
        assert!(Simulator::resume_at(&s, 5000).next_sample().is_none());
        assert_eq!(Simulator::resume_at(&s, 199).next_sample().unwrap().seq, 199);
    }

    /// Dead clears the bit, stuck repeats the reading before at_s, noise scales the noise, outliers hit about
    /// `rate` of the samples (200 samples at rate 0.25: 50 expected, σ = 6.1; the bound 25..75 is 4σ, and
    /// the seed is fixed) with ±factor·σ, and a resumed simulator draws the same.
    #[test]
    fn meter_faults_act_on_the_readings_only() {
        let text = format!(
            "{}[[meter_fault]]\nmeter = \"angle\"\nkind = \"dead\"\nat_s = 10\nuntil_s = 20\n\
             [[meter_fault]]\nmeter = \"position\"\nkind = \"stuck\"\nat_s = 30.25\n\
             [[meter_fault]]\nmeter = \"velocity\"\nkind = \"outliers\"\nat_s = 0\nfactor = 20\nrate = 0.25\n",
            *TEXT
        );
        let s = Scenario::from_str(&text, "test").unwrap();
        let healthy: Vec<SimSample> = Simulator::new(&Scenario::from_str(&TEXT, "test").unwrap()).collect();
        let faulty: Vec<SimSample> = Simulator::new(&s).collect();
        for (h, f) in healthy.iter().zip(&faulty) {
            assert_eq!(h.ins, f.ins);
            assert_eq!(f.present & 0b010 == 0, (10.0..20.0).contains(&f.t_s), "t = {}", f.t_s);
            if f.t_s >= 30.25 {
                assert_eq!(f.meter[2], healthy[60].meter[2], "stuck at the reading of t = 30 s");
            } else {
                assert_eq!(f.meter[2], h.meter[2]);
            }
            let hit = f.outliers & 1 != 0;
            let jump = (f.meter[0] - h.meter[0]).abs();
            assert!(if hit { (jump - 20.0 * 0.05).abs() < 1e-9 } else { jump == 0.0 }, "t = {}: {jump}", f.t_s);
        }
        let hits = faulty.iter().filter(|f| f.outliers & 1 != 0).count();
        assert!((25..75).contains(&hits), "{hits} hits of 200");
        let resumed: Vec<SimSample> = Simulator::resume_at(&s, 150).collect();
        assert_eq!(resumed, faulty[150..]);
    }
}
