//! The scenario file format, as it is written: TOML, SI units, one struct per table.
//!
//! The doc comment of each field is the documentation of its key. Unknown keys are an error
//! (`deny_unknown_fields`); values keep their place in the file ([`Spanned`]) so that validation errors
//! can point at them. Validation itself is in [`crate::scenario`].
//!
//! ```toml
//! [run]                 # the clock of the run
//! [model]               # optional: the error model, "schuler" (default) or "local-level" (crate::model_kind)
//! [noise]               # 1σ of each external meter
//! [truth]               # true values of f1..f8 at t = 0
//! [prior]               # 1σ a priori of f1..f8 (full mode)
//! [[fault]]             # zero or more changes of a true value during the run
//! [sprt]                # optional sequential-test settings (crate::sprt)
//! [vehicle]             # optional true motion
//! [[meter_fault]]       # zero or more meter failures (crate::meters)
//! [meters]              # optional gate and variance-test settings (crate::meters)
//! [record]              # optional: what the recorder writes per sample (crate::record)
//! ```

use serde::Deserialize;
use std::collections::BTreeMap;
use toml::Spanned;

/// The whole file. `[run]`, `[noise]` and `[prior]` are required; the other tables are optional.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// The run's clock: duration, sample rate, speed, cycle length, seed and mode.
    pub run: Spanned<RunTable>,
    /// The error model (`[model] kind`). Optional: an absent table is the Schuler channel.
    #[serde(default)]
    pub model: Option<Spanned<ModelTable>>,
    /// 1σ of the white noise of each external meter.
    pub noise: Spanned<NoiseTable>,
    /// True disturbances at t = 0, by parameter name (SI name or alias f1..f8); missing ones are 0.
    #[serde(default)]
    pub truth: BTreeMap<Spanned<String>, Spanned<f64>>,
    /// 1σ a priori of each of the eight disturbances, by parameter name (SI name or alias f1..f8); all eight
    /// are required. The full-mode estimator needs them: without a prior the full problem has rank 6
    /// (`model.md`, "Observability").
    pub prior: Spanned<BTreeMap<Spanned<String>, Spanned<f64>>>,
    /// Changes of a true disturbance during the run (`[[fault]]`, zero or more).
    #[serde(default)]
    pub fault: Vec<Spanned<FaultTable>>,
    /// Settings of the supervisor's sequential test (`crate::sprt`). Optional: defaults.
    #[serde(default)]
    pub sprt: Option<Spanned<SprtTable>>,
    /// The vehicle's true motion. Optional: an absent table means the vehicle stands still.
    #[serde(default)]
    pub vehicle: Option<Spanned<VehicleTable>>,
    /// Failures and unstable operation of the external meters (`[[meter_fault]]`, zero or more;
    /// `crate::meters`).
    #[serde(default)]
    pub meter_fault: Vec<Spanned<MeterFaultTable>>,
    /// Settings of the meters' gate and variance tests (`crate::meters::MeterSettings`). Optional: defaults.
    #[serde(default)]
    pub meters: Option<Spanned<MetersTable>>,
    /// What the recorder writes per sample (`crate::record`). Optional: every sample, Arrow.
    #[serde(default)]
    pub record: Option<Spanned<crate::record::RecordTable>>,
}

/// `[run]`: the clock of the run.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunTable {
    /// Simulated length of the run [s], > 0. The run has ⌊duration_s·rate_hz⌋ samples.
    pub duration_s: Spanned<f64>,
    /// Sample rate of the INS and the meters [Hz], > 0 and finite; sample k is at t = k / rate_hz.
    pub rate_hz: Spanned<f64>,
    /// Simulated seconds per wall-clock second, ≥ 0; 0 (the default) runs as fast as the pipeline allows.
    pub speed: Option<Spanned<f64>>,
    /// Length of one estimation cycle [s], > 0 and ≤ duration_s; must hold at least one sample.
    pub cycle_s: Spanned<f64>,
    /// Seed of the meters' noise (an integer ≥ 0); the same seed gives the same samples.
    pub seed: Spanned<u64>,
    /// Estimator mode: "auto" (the default: the supervisor decides), "full" or "reduced" (pinned).
    pub mode: Option<Spanned<String>>,
}

/// `[noise]`: 1σ of the zero-mean white Gaussian noise of each external meter; each > 0 and finite.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseTable {
    /// Velocity meter noise [m/s] (for the local-level model: per axis, north and east).
    pub velocity_mps: Spanned<f64>,
    /// Angle meter noise [rad] (the Schuler channel only, where it is required).
    pub angle_rad: Option<Spanned<f64>>,
    /// Attitude meter noise of roll and pitch [rad] (the local-level model only, where it is required).
    pub attitude_rad: Option<Spanned<f64>>,
    /// Attitude meter noise of heading [rad] (the local-level model only, where it is required).
    pub heading_rad: Option<Spanned<f64>>,
    /// Position meter noise [m] (for the local-level model: per axis, north and east).
    pub position_m: Spanned<f64>,
}

/// `[model]`: which error model the scenario uses (`crate::model_kind`). Optional: the Schuler channel.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelTable {
    /// "schuler" (the default: the seed's single channel) or "local-level" (two horizontal channels, azimuth and
    /// the Earth's rate, 19 disturbances).
    pub kind: Option<Spanned<String>>,
    /// local-level: geodetic latitude at t = 0 [deg], required, within [−89, 89].
    pub latitude_deg: Option<Spanned<f64>>,
    /// local-level: longitude at t = 0 [deg], required, finite.
    pub longitude_deg: Option<Spanned<f64>>,
    /// local-level: constant north velocity [m/s] (default 0: at rest).
    pub velocity_n_mps: Option<Spanned<f64>>,
    /// local-level: constant east velocity [m/s] (default 0: at rest).
    pub velocity_e_mps: Option<Spanned<f64>>,
}

/// `[[fault]]`: from `at_s` on, the true value of `param` is its `[truth]` value plus
/// `step + ramp_per_s·(min(t, until_s) − at_s)`. Several faults on one parameter add up.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultTable {
    /// Time the fault starts [s], within [0, duration_s].
    pub at_s: Spanned<f64>,
    /// The disturbance it changes: a parameter name or alias. Only the constants can change: f1, f2 (the
    /// sensors) and f6, f7, f8 (the meter biases); f3, f4, f5 are the error state at t = 0 and are rejected.
    pub param: Spanned<String>,
    /// Added to the true value from `at_s` on, in the parameter's SI unit (default 0).
    pub step: Option<Spanned<f64>>,
    /// Added per second after `at_s`, in the parameter's SI unit per second (default 0).
    pub ramp_per_s: Option<Spanned<f64>>,
    /// Optional end of the ramp [s], > at_s: the ramp stops growing there and its value stays.
    pub until_s: Option<Spanned<f64>>,
}

/// `[vehicle]`: the vehicle's true motion along the channel, kept simple.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleTable {
    /// Constant ground speed [m/s], finite (default 0); position = velocity·t, angle = position / R.
    pub velocity_mps: Option<Spanned<f64>>,
}

/// `[[meter_fault]]`: a meter fails or degrades from `at_s` on (`crate::meters`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeterFaultTable {
    /// "velocity", "angle" or "position".
    pub meter: Spanned<String>,
    /// "dead", "stuck", "noise" or "outliers".
    pub kind: Spanned<String>,
    /// Start [s], within [0, duration_s].
    pub at_s: Spanned<f64>,
    /// Optional end [s], > at_s: the meter recovers here.
    pub until_s: Option<Spanned<f64>>,
    /// noise: true σ = factor × nominal σ; outliers: error size in nominal σ. Required for those, refused otherwise.
    pub factor: Option<Spanned<f64>>,
    /// outliers only: fraction of the samples hit, in (0, 1].
    pub rate: Option<Spanned<f64>>,
}

/// `[meters]`: the gate and the variance tests of the meters (every key optional; defaults in
/// `crate::meters::MeterSettings`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MetersTable {
    pub gate_sigma: Option<Spanned<f64>>,
    pub alpha: Option<Spanned<f64>>,
    pub beta: Option<Spanned<f64>>,
    pub lambda_noise: Option<Spanned<f64>>,
    pub lambda_collapse: Option<Spanned<f64>>,
    pub exclude_sigma_ratio: Option<Spanned<f64>>,
    pub dead_timeout_s: Option<Spanned<f64>>,
    pub rejected_fraction_limit: Option<Spanned<f64>>,
    pub probation_cycles: Option<Spanned<i64>>,
}

/// `[sprt]`: the sequential test's constants and the mode policy's return rule (every key optional; rules and
/// defaults in `crate::sprt`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SprtTable {
    /// Error of the first kind of each parameter's test, in (0, 1) (default 1e-3).
    pub alpha: Option<Spanned<f64>>,
    /// Error of the second kind, in (0, 1), alpha + beta < 1 (default 1e-2).
    pub beta: Option<Spanned<f64>>,
    /// The parameters tested in reduced mode, by SI name or alias f1..f8 (default f3, f4, f5).
    pub monitored: Option<Spanned<Vec<Spanned<String>>>>,
    /// d in SI for some monitored parameters, e.g. `d = { initial_velocity_mps = 0.01 }`.
    pub d: Option<Spanned<BTreeMap<Spanned<String>, Spanned<f64>>>>,
    /// d as a multiple of each cycle's σ, for the monitored parameters not in `d` (default 3).
    pub d_sigma: Option<Spanned<f64>>,
    /// k of the full → reduced rule: every dropped estimate within k·σ of zero (default 3).
    pub return_k_sigma: Option<Spanned<f64>>,
    /// `true`: the seed's test for positive bias only (default false).
    pub one_sided: Option<Spanned<bool>>,
}
