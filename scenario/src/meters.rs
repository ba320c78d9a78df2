//! Meter faults (`[[meter_fault]]`) and the settings of the meters' self-organization (`[meters]`).
//!
//! ```toml
//! [[meter_fault]]
//! meter = "velocity"   # "velocity" | "angle" | "position"
//! kind = "noise"       # "dead" | "stuck" | "noise" | "outliers"
//! at_s = 21600.0       # from this simulated time on (within [0, duration_s])
//! until_s = 32400.0    # optional: the meter recovers here (absent = to the end), > at_s
//! factor = 5.0         # noise: true σ = factor × nominal σ; outliers: error size in nominal σ (both > 0)
//! rate = 0.02          # outliers only: fraction of the meter's samples hit, in (0, 1]
//! ```
//!
//! - `dead`: no reading (the meter's bit in `meters_present` is cleared) for at_s ≤ t < until_s.
//! - `stuck`: the reading holds the value of the last sample before at_s (the first sample's if at_s = 0).
//! - `noise`: the noise is factor × σ; the sample still carries the nominal σ (a meter does not know it degraded).
//! - `outliers`: each sample is hit with probability `rate` by an error of ±factor·σ (random sign), drawn from
//!   the same counter-based generator as the noise (sample k's draw depends on (seed, k) only, so a resumed
//!   run is bit-identical).
//!
//! `factor` is required for noise and outliers and refused for dead and stuck; `rate` is required for outliers
//! and refused otherwise. Several faults may hit one meter; where they overlap, dead wins over stuck, stuck over
//! the others, and noise factors multiply.

use model::MeasurementKind;

/// What goes wrong with the meter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MeterFaultKind {
    Dead,
    Stuck,
    Noise,
    Outliers,
}

impl MeterFaultKind {
    pub const ALL: [MeterFaultKind; 4] =
        [MeterFaultKind::Dead, MeterFaultKind::Stuck, MeterFaultKind::Noise, MeterFaultKind::Outliers];

    /// The name in the file.
    pub fn name(self) -> &'static str {
        match self {
            MeterFaultKind::Dead => "dead",
            MeterFaultKind::Stuck => "stuck",
            MeterFaultKind::Noise => "noise",
            MeterFaultKind::Outliers => "outliers",
        }
    }
}

/// One validated `[[meter_fault]]` entry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeterFault {
    pub meter: MeasurementKind,
    pub kind: MeterFaultKind,
    /// Start [s].
    pub at_s: f64,
    /// End [s] (`None`: to the end of the run).
    pub until_s: Option<f64>,
    /// noise: σ multiplier; outliers: error size in nominal σ; 1 for dead and stuck (unused).
    pub factor: f64,
    /// outliers: probability that a sample is hit; 0 otherwise.
    pub rate: f64,
}

impl MeterFault {
    /// Whether the fault acts at `t_s` (at_s ≤ t < until_s).
    pub fn active_at(&self, t_s: f64) -> bool {
        t_s >= self.at_s && self.until_s.is_none_or(|until| t_s < until)
    }
}

/// `[meters]`, validated, with the defaults documented on each field (`docs/estimator.md`, "Meters").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeterSettings {
    /// Per-sample gate: a reading whose innovation against the local predictor exceeds gate_sigma times its
    /// σ is rejected (default 5; the nominal rejection rate of a Gaussian at 5σ is 5.7e-7).
    pub gate_sigma: f64,
    /// Wald's α of the variance tests: probability of declaring a healthy meter degraded (default 1e-3).
    pub alpha: f64,
    /// Wald's β of the variance tests: probability of missing a degradation of size λ (default 1e-2).
    pub beta: f64,
    /// λ of the noise test: H1 variance λ·σ², λ > 1 (default 2, a σ larger by √2).
    pub lambda_noise: f64,
    /// λ of the collapse test: H1 variance λ·σ², 0 < λ < 1 (default 0.25, a σ halved): a stuck meter.
    pub lambda_collapse: f64,
    /// A meter whose re-estimated σ exceeds this multiple of its nominal σ is excluded instead of re-weighted
    /// (default 20): beyond that its rows carry almost no information and its "noise" is more likely a failure.
    pub exclude_sigma_ratio: f64,
    /// A meter without a reading for this long [s] is dead (default 10 s; never less than 3 sample periods).
    pub dead_timeout_s: f64,
    /// A meter whose gate rejects more than this fraction of a cycle's readings has failed (default 0.1; the
    /// gate's nominal rate is ~1e-6).
    pub rejected_fraction_limit: f64,
    /// Consecutive passing cycles before a re-weighted or excluded meter returns to its nominal σ (default 2).
    pub probation_cycles: u32,
}

impl Default for MeterSettings {
    fn default() -> Self {
        MeterSettings {
            gate_sigma: 5.0,
            alpha: 1e-3,
            beta: 1e-2,
            lambda_noise: 2.0,
            lambda_collapse: 0.25,
            exclude_sigma_ratio: 20.0,
            dead_timeout_s: 10.0,
            rejected_fraction_limit: 0.1,
            probation_cycles: 2,
        }
    }
}

/// The three meters' state of one sample as the faults make it (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeterCondition {
    /// No reading.
    pub dead: bool,
    /// The reading holds the value at the last sample before this time [s].
    pub stuck_since_s: Option<f64>,
    /// Noise σ multiplier (1 = nominal).
    pub noise_factor: f64,
    /// (rate, size in σ) of the outliers, if any.
    pub outliers: Option<(f64, f64)>,
}

impl Default for MeterCondition {
    fn default() -> Self {
        MeterCondition { dead: false, stuck_since_s: None, noise_factor: 1.0, outliers: None }
    }
}

/// The condition of `meter` at `t_s` under `faults`.
pub fn condition_at(faults: &[MeterFault], meter: MeasurementKind, t_s: f64) -> MeterCondition {
    let mut c = MeterCondition::default();
    for f in faults.iter().filter(|f| f.meter == meter && f.active_at(t_s)) {
        match f.kind {
            MeterFaultKind::Dead => c.dead = true,
            MeterFaultKind::Stuck => c.stuck_since_s = Some(c.stuck_since_s.map_or(f.at_s, |s: f64| s.min(f.at_s))),
            MeterFaultKind::Noise => c.noise_factor *= f.factor,
            MeterFaultKind::Outliers => c.outliers = Some((f.rate, f.factor)),
        }
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlapping_faults_combine() {
        let fault = |kind, at_s, until_s, factor| MeterFault {
            meter: MeasurementKind::Velocity,
            kind,
            at_s,
            until_s,
            factor,
            rate: 0.0,
        };
        let faults =
            [fault(MeterFaultKind::Noise, 10.0, Some(20.0), 5.0), fault(MeterFaultKind::Noise, 15.0, None, 2.0)];
        assert_eq!(condition_at(&faults, MeasurementKind::Velocity, 9.0).noise_factor, 1.0);
        assert_eq!(condition_at(&faults, MeasurementKind::Velocity, 16.0).noise_factor, 10.0);
        assert_eq!(condition_at(&faults, MeasurementKind::Velocity, 20.0).noise_factor, 2.0);
        assert_eq!(condition_at(&faults, MeasurementKind::Angle, 16.0), MeterCondition::default());
    }

    const BASE: &str = "[run]\nduration_s = 7200\nrate_hz = 1\ncycle_s = 600\nseed = 7\n[noise]\nvelocity_mps = 0.05\nangle_rad = 2.4e-5\nposition_m = 30\n[prior]\nf1 = 1\nf2 = 1\nf3 = 1\nf4 = 1\nf5 = 1\nf6 = 1\nf7 = 1\nf8 = 1\n";

    fn parse(extra: &str) -> Result<crate::Scenario, String> {
        crate::Scenario::from_str(&format!("{BASE}{extra}"), "m.toml").map_err(|e| e.to_string())
    }

    #[test]
    fn meter_faults_parse_and_bad_ones_name_file_line_and_key() {
        let s = parse("[[meter_fault]]\nmeter = \"velocity\"\nkind = \"outliers\"\nat_s = 100\nfactor = 20\nrate = 0.02\n[[meter_fault]]\nmeter = \"angle\"\nkind = \"dead\"\nat_s = 3600\nuntil_s = 4000\n").unwrap();
        assert_eq!(s.meter_faults().len(), 2);
        assert_eq!(s.meter_faults()[0].rate, 0.02);
        assert_eq!(s.meter_faults()[1].until_s, Some(4000.0));
        assert_eq!(*s.meters(), MeterSettings::default());
        let cases = [
            ("[[meter_fault]]\nmeter = \"speed\"\nkind = \"dead\"\nat_s = 1\n", "meter"),
            ("[[meter_fault]]\nmeter = \"angle\"\nkind = \"broken\"\nat_s = 1\n", "kind"),
            ("[[meter_fault]]\nmeter = \"angle\"\nkind = \"dead\"\nat_s = 9000\n", "at_s"),
            ("[[meter_fault]]\nmeter = \"angle\"\nkind = \"dead\"\nat_s = 10\nuntil_s = 5\n", "until_s"),
            ("[[meter_fault]]\nmeter = \"angle\"\nkind = \"dead\"\nat_s = 10\nfactor = 2\n", "factor"),
            ("[[meter_fault]]\nmeter = \"angle\"\nkind = \"noise\"\nat_s = 10\n", "factor"),
            ("[[meter_fault]]\nmeter = \"angle\"\nkind = \"noise\"\nat_s = 10\nfactor = -1\n", "factor"),
            ("[[meter_fault]]\nmeter = \"angle\"\nkind = \"noise\"\nat_s = 10\nfactor = 2\nrate = 0.1\n", "rate"),
            ("[[meter_fault]]\nmeter = \"angle\"\nkind = \"outliers\"\nat_s = 10\nfactor = 2\n", "rate"),
            ("[[meter_fault]]\nmeter = \"angle\"\nkind = \"outliers\"\nat_s = 10\nfactor = 2\nrate = 1.5\n", "rate"),
            ("[[meter_fault]]\nmeter = \"angle\"\nkind = \"dead\"\nat_s = 10\nsize = 2\n", "size"),
            ("[meters]\nlambda_noise = 0.5\n", "lambda_noise"),
            ("[meters]\nlambda_collapse = 1.5\n", "lambda_collapse"),
            ("[meters]\nprobation_cycles = 0\n", "probation_cycles"),
            ("[meters]\nalpha = 0.7\n", "alpha"),
            ("[meters]\ngate = 3\n", "gate"),
        ];
        for (extra, key) in cases {
            let error = parse(extra).unwrap_err();
            assert!(error.starts_with("m.toml:19:") || error.starts_with("m.toml:2"), "{extra}: {error}");
            assert!(error.contains(key), "{extra}: {error}");
        }
        let s = parse("[meters]\ngate_sigma = 4\nprobation_cycles = 3\n").unwrap();
        assert_eq!((s.meters().gate_sigma, s.meters().probation_cycles), (4.0, 3));
    }
}
