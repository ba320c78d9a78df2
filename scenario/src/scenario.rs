//! The validated scenario: parsing, the validation rules, and accessors in column order (`Param::index`).
//!
//! # Validation rules
//! Every rule's error names the file, line, column, table, key and the value as written:
//! - `[run]`: duration_s > 0 and finite; rate_hz > 0 and finite; the run holds at least one sample
//!   (duration_s·rate_hz ≥ 1); speed ≥ 0 and finite; 0 < cycle_s ≤ duration_s, and a cycle holds at least one
//!   sample (cycle_s·rate_hz ≥ 1); mode is "auto", "full" or "reduced".
//! - `[model]`: kind and, for the local-level model, its trajectory, `[noise]`, `[truth]`, `[prior]` and
//!   `[[fault]]` keys: see [`crate::model_kind`]. The rules below are the Schuler channel's.
//! - `[noise]`: each σ > 0 and finite (velocity_mps, angle_rad, position_m).
//! - `[truth]`: names are parameter names or aliases, each parameter at most once, values finite.
//! - `[prior]`: the same names, all eight present, each σ > 0 and finite.
//! - `[[fault]]`: 0 ≤ at_s ≤ duration_s; param a valid name and not f3, f4, f5 (see [`crate::fault`]); step and
//!   ramp_per_s finite; until_s finite and > at_s.
//! - `[vehicle]`: velocity_mps finite.
//! - `[[meter_fault]]`: meter "velocity", "angle" or "position"; kind "dead", "stuck", "noise" or "outliers";
//!   0 ≤ at_s ≤ duration_s; until_s finite and > at_s; factor > 0 and finite, required for noise and outliers and
//!   refused for dead and stuck; rate in (0, 1], required for outliers and refused otherwise.
//! - `[meters]`: gate_sigma > 0; 0 < alpha, beta < 0.5; lambda_noise > 1; 0 < lambda_collapse < 1;
//!   exclude_sigma_ratio > √lambda_noise; dead_timeout_s > 0; 0 < rejected_fraction_limit ≤ 1;
//!   probation_cycles an integer ≥ 1; all finite.
//! - `[sprt]`: see [`crate::sprt`].
//! - `[record]`: `nav` is "all", "every:N" (N ≥ 1) or "none"; `format` is "arrow" or "csv"; `raw` is "none" or
//!   "all" (`crate::record`).
//! - Anywhere: unknown keys and tables are errors; a missing required key is an error.

use crate::error::{Location, ScenarioError};
use crate::fault::Fault;
use crate::file::{FaultTable, MeterFaultTable, MetersTable, ScenarioFile};
use crate::locate::{array_entry_name, from_toml_error};
use crate::meters::{MeterFault, MeterFaultKind, MeterSettings};
use crate::model_kind::ModelSpec;
use crate::sprt::SprtSettings;
use model::{ErrorState, Mode, PARAM_COUNT, Param};
use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;
use toml::Spanned;

/// How the estimator's mode is chosen (`[run] mode`): by the supervisor, or pinned to one [`Mode`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RunMode {
    /// The supervisor decides (the default); the estimator starts in full mode.
    #[default]
    Auto,
    /// Pinned: `full` (all eight disturbances, with priors) or `reduced` (f3, f4, f5).
    Fixed(Mode),
}

impl RunMode {
    pub const ALL: [RunMode; 3] = [RunMode::Auto, RunMode::Fixed(Mode::Full), RunMode::Fixed(Mode::Reduced)];

    /// The name used in the file: "auto", "full" or "reduced".
    pub fn name(self) -> &'static str {
        match self {
            RunMode::Auto => "auto",
            RunMode::Fixed(mode) => mode.name(),
        }
    }

    /// The pinned mode, if any.
    pub fn fixed(self) -> Option<Mode> {
        match self {
            RunMode::Auto => None,
            RunMode::Fixed(mode) => Some(mode),
        }
    }

    /// The mode the estimator starts in: the pinned one, else full.
    pub fn initial(self) -> Mode {
        self.fixed().unwrap_or(Mode::Full)
    }
}

impl fmt::Display for RunMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// `[run]`, validated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Run {
    /// Simulated length of the run [s].
    pub duration_s: f64,
    /// Sample rate [Hz].
    pub rate_hz: f64,
    /// Simulated seconds per wall-clock second; 0 = as fast as possible.
    pub speed: f64,
    /// Estimation cycle length [s].
    pub cycle_s: f64,
    /// Noise seed.
    pub seed: u64,
    /// How the estimator's mode is chosen.
    pub mode: RunMode,
}

/// `[noise]`, validated: 1σ of each meter's white noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Noise {
    pub velocity_mps: f64,
    pub angle_rad: f64,
    pub position_m: f64,
}

impl Noise {
    /// The three σ in measurement order (velocity, angle, position = `MeasurementKind::index`).
    pub fn sigmas(&self) -> [f64; 3] {
        [self.velocity_mps, self.angle_rad, self.position_m]
    }
}

/// `[vehicle]`, validated: the true motion.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Vehicle {
    /// Constant ground speed [m/s].
    pub velocity_mps: f64,
}

/// A validated scenario. Built only by [`Scenario::from_file`] or [`Scenario::from_str`], so every value in it
/// has passed the rules of this module.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    origin: String,
    run: Run,
    noise: Noise,
    truth: [f64; PARAM_COUNT],
    prior_sigma: [f64; PARAM_COUNT],
    faults: Vec<Fault>,
    sprt: SprtSettings,
    vehicle: Vehicle,
    record: crate::record::Record,
    meter_faults: Vec<MeterFault>,
    meters: MeterSettings,
    model: ModelSpec,
}

impl Scenario {
    /// Reads and validates the scenario file at `path`; errors name `path`.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Scenario, ScenarioError> {
        let path = path.as_ref();
        let origin = path.display().to_string();
        let text =
            std::fs::read_to_string(path).map_err(|source| ScenarioError::Read { origin: origin.clone(), source })?;
        Scenario::from_str(&text, &origin)
    }

    /// Parses and validates scenario `text`; `origin` (a path or a name) starts every error message.
    pub fn from_str(text: &str, origin: &str) -> Result<Scenario, ScenarioError> {
        let file: ScenarioFile = toml::from_str(text).map_err(|e| from_toml_error(origin, text, &e))?;
        Checker { origin, text }.scenario(file)
    }

    /// The file path or name the scenario was read from.
    pub fn origin(&self) -> &str {
        &self.origin
    }

    pub fn run(&self) -> &Run {
        &self.run
    }

    pub fn noise(&self) -> &Noise {
        &self.noise
    }

    pub fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }

    pub fn faults(&self) -> &[Fault] {
        &self.faults
    }

    /// `[[meter_fault]]`: the meters' failures and degradations, in file order.
    pub fn meter_faults(&self) -> &[MeterFault] {
        &self.meter_faults
    }

    /// `[model]`: the error model and, for the local-level model, its trajectory, noise, truth, priors and faults.
    pub fn model(&self) -> &ModelSpec {
        &self.model
    }

    /// The error model of `[model]` (the Schuler channel when the table is absent).
    pub fn error_model(&self) -> model::ErrorModel {
        self.model.error_model()
    }

    /// `[meters]`: the gate and variance-test settings (defaults where absent).
    pub fn meters(&self) -> &MeterSettings {
        &self.meters
    }

    /// `[record]`: what the recorder writes per sample.
    pub fn record(&self) -> &crate::record::Record {
        &self.record
    }

    /// `[sprt]`: the supervisor's sequential-test settings (defaults where absent).
    pub fn sprt(&self) -> &SprtSettings {
        &self.sprt
    }

    /// True f1..f8 at t = 0 (SI, column order `Param::index`), before any fault.
    pub fn truth(&self) -> [f64; PARAM_COUNT] {
        self.truth
    }

    /// A priori 1σ of f1..f8 (SI, column order).
    pub fn prior_sigma(&self) -> [f64; PARAM_COUNT] {
        self.prior_sigma
    }

    /// The true error state at t = 0: (δv, φ, δs) = (f3, f4, f5) of `[truth]`.
    pub fn initial_state(&self) -> ErrorState {
        let t = &self.truth;
        ErrorState { velocity_mps: t[2], tilt_rad: t[3], position_m: t[4] }
    }

    /// True f1..f8 at `t_s` with the faults applied: `[truth]` + Σ Δf(t) (see [`crate::fault`]). The entries
    /// f3, f4, f5 stay the t = 0 state (faults cannot touch them).
    pub fn true_params_at(&self, t_s: f64) -> [f64; PARAM_COUNT] {
        crate::fault::params_at(&self.truth, &self.faults, |p| p.index(), t_s)
    }

    /// d/dt of [`Scenario::true_params_at`] at `t_s` (the sum of the growing ramps; at a breakpoint, the rate
    /// just after it).
    pub fn true_param_rates_at(&self, t_s: f64) -> [f64; PARAM_COUNT] {
        crate::fault::param_rates_at(&self.faults, |p| p.index(), t_s)
    }

    /// The sorted, distinct times where a true parameter or its rate jumps (every at_s and until_s).
    pub fn breakpoints_s(&self) -> Vec<f64> {
        crate::fault::breakpoints_s(&self.faults)
    }

    /// Number of samples N = ⌊duration_s·rate_hz⌋ (≥ 1); samples are k = 0..N, t_k = k / rate_hz < duration_s.
    pub fn sample_count(&self) -> u64 {
        sample_count(self.run.duration_s, self.run.rate_hz)
    }

    /// Time of sample `seq`: t = seq / rate_hz [s].
    pub fn sample_time_s(&self, seq: u64) -> f64 {
        seq as f64 / self.run.rate_hz
    }

    /// Number of cycles ⌈duration_s / cycle_s⌉ (the last one may be shorter).
    pub fn cycle_count(&self) -> u64 {
        (self.run.duration_s / self.run.cycle_s - 1e-9).ceil().max(1.0) as u64
    }
}

/// ⌊duration·rate⌋, tolerant to rounding (100 s at 0.1 Hz is 10 samples, not 9).
fn sample_count(duration_s: f64, rate_hz: f64) -> u64 {
    (duration_s * rate_hz * (1.0 + 1e-12)).floor() as u64
}

/// One entry of a parameter table: the name as written and its value.
pub(crate) type Entry<'t> = (&'t str, &'t Spanned<f64>);

/// A model's parameter, as a column of a `[truth]` or `[prior]` table.
pub(crate) trait Column: Copy + fmt::Display {
    /// Number of columns.
    const COUNT: usize;
    /// The parameter a key names, if any.
    fn parse_name(name: &str) -> Option<Self>;
    /// Its column.
    fn column(self) -> usize;
    /// The accepted names, for messages.
    fn expected() -> String;
}

impl Column for Param {
    const COUNT: usize = PARAM_COUNT;

    fn parse_name(name: &str) -> Option<Param> {
        name.parse().ok()
    }

    fn column(self) -> usize {
        self.index()
    }

    fn expected() -> String {
        param_names()
    }
}

/// The Schuler channel's `[noise]`, `[truth]`, `[prior]` and `[[fault]]`, validated.
struct SeedTables {
    noise: Noise,
    truth: [f64; PARAM_COUNT],
    prior_sigma: [f64; PARAM_COUNT],
    faults: Vec<Fault>,
}

impl SeedTables {
    /// For a local-level scenario: no disturbance of the Schuler channel (zeros), and its noise read from the
    /// local-level `[noise]` (velocity, attitude as the angle, position), so the seed's accessors stay total.
    fn unused(noise: &crate::file::NoiseTable, model: &ModelSpec) -> SeedTables {
        let angle_rad = match model {
            ModelSpec::LocalLevel(m) => m.noise.attitude_rad,
            ModelSpec::Schuler => 0.0,
        };
        SeedTables {
            noise: Noise {
                velocity_mps: *noise.velocity_mps.get_ref(),
                angle_rad,
                position_m: *noise.position_m.get_ref(),
            },
            truth: [0.0; PARAM_COUNT],
            prior_sigma: [0.0; PARAM_COUNT],
            faults: Vec::new(),
        }
    }
}

/// Validation of a parsed file, with what is needed to name places in it.
pub(crate) struct Checker<'a> {
    origin: &'a str,
    text: &'a str,
}

impl Checker<'_> {
    fn location<T>(&self, spanned: &Spanned<T>) -> Location {
        Location::of_offset(self.text, spanned.span().start)
    }

    /// `Ok(value)` if `ok(value)`, else an `Invalid` error quoting the value as written.
    pub(crate) fn check(
        &self,
        table: &str,
        key: &str,
        value: &Spanned<f64>,
        ok: bool,
        rule: &str,
    ) -> Result<f64, ScenarioError> {
        if ok { Ok(*value.get_ref()) } else { Err(self.invalid(table, key, value, rule)) }
    }

    pub(crate) fn invalid<T>(&self, table: &str, key: &str, value: &Spanned<T>, rule: &str) -> ScenarioError {
        ScenarioError::Invalid {
            origin: self.origin.to_string(),
            location: self.location(value),
            table: table.to_string(),
            key: key.to_string(),
            value: self.text[value.span()].trim().to_string(),
            rule: rule.into(),
        }
    }

    pub(crate) fn positive(&self, table: &str, key: &str, value: &Spanned<f64>) -> Result<f64, ScenarioError> {
        let v = *value.get_ref();
        self.check(table, key, value, v > 0.0 && v.is_finite(), "must be > 0 and finite")
    }

    pub(crate) fn finite(&self, table: &str, key: &str, value: &Spanned<f64>) -> Result<f64, ScenarioError> {
        self.check(table, key, value, value.get_ref().is_finite(), "must be finite")
    }

    fn scenario(&self, file: ScenarioFile) -> Result<Scenario, ScenarioError> {
        let run = self.run(&file)?;
        let model = self.model(&file, &run)?;
        let seed = match model {
            ModelSpec::Schuler => self.seed_tables(&file, &run)?,
            ModelSpec::LocalLevel(_) => SeedTables::unused(file.noise.get_ref(), &model),
        };
        let vehicle = match &file.vehicle {
            Some(v) => Vehicle {
                velocity_mps: v
                    .get_ref()
                    .velocity_mps
                    .as_ref()
                    .map_or(Ok(0.0), |v| self.finite("[vehicle]", "velocity_mps", v))?,
            },
            None => Vehicle::default(),
        };
        let record = match &file.record {
            Some(r) => self.record(r.get_ref())?,
            None => crate::record::Record::default(),
        };
        let meter_faults = file
            .meter_fault
            .iter()
            .enumerate()
            .map(|(i, f)| self.meter_fault(&array_entry_name("meter_fault", i), f, &run))
            .collect::<Result<Vec<_>, _>>()?;
        let meters = match &file.meters {
            Some(m) => self.meters(m.get_ref())?,
            None => MeterSettings::default(),
        };
        let sprt = file.sprt.as_ref().map_or_else(|| Ok(SprtSettings::default()), |t| self.sprt(t))?;
        Ok(Scenario {
            meter_faults,
            meters,
            origin: self.origin.to_string(),
            run,
            noise: seed.noise,
            truth: seed.truth,
            prior_sigma: seed.prior_sigma,
            faults: seed.faults,
            model,
            sprt,
            vehicle,
            record,
        })
    }

    /// `[noise]`, `[truth]`, `[prior]` and `[[fault]]` of the Schuler channel.
    fn seed_tables(&self, file: &ScenarioFile, run: &Run) -> Result<SeedTables, ScenarioError> {
        let raw_noise = file.noise.get_ref();
        self.refuse_local_level_noise(raw_noise)?;
        let angle_rad =
            raw_noise.angle_rad.as_ref().ok_or_else(|| self.missing("[noise]", "angle_rad", &file.noise))?;
        let noise = Noise {
            velocity_mps: self.positive("[noise]", "velocity_mps", &raw_noise.velocity_mps)?,
            angle_rad: self.positive("[noise]", "angle_rad", angle_rad)?,
            position_m: self.positive("[noise]", "position_m", &raw_noise.position_m)?,
        };
        let truth = self.params::<Param>("[truth]", &file.truth)?;
        let truth = collect(std::array::from_fn::<_, PARAM_COUNT, _>(|i| {
            truth[i].map_or(Ok(0.0), |v| self.finite("[truth]", v.0, v.1))
        }))?;
        let prior = self.params::<Param>("[prior]", file.prior.get_ref())?;
        let prior_sigma = collect(Param::ALL.map(|p| match prior[p.index()] {
            Some((name, value)) => self.positive("[prior]", name, value),
            None => Err(self.missing("[prior]", &format!("{} (or {})", p.name(), p.seed_name()), &file.prior)),
        }))?;
        let faults = file
            .fault
            .iter()
            .enumerate()
            .map(|(i, f)| self.fault(&array_entry_name("fault", i), f.get_ref(), run))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(SeedTables { noise, truth, prior_sigma, faults })
    }

    /// `[record]`: each key parsed by its `FromStr` (the rule in the error is that parser's message).
    fn record(&self, table: &crate::record::RecordTable) -> Result<crate::record::Record, ScenarioError> {
        let mut record = crate::record::Record::default();
        if let Some(v) = &table.nav {
            record.nav = v.get_ref().parse().map_err(|rule: String| self.invalid("[record]", "nav", v, &rule))?;
        }
        if let Some(v) = &table.format {
            record.format = v.get_ref().parse().map_err(|rule: String| self.invalid("[record]", "format", v, &rule))?;
        }
        if let Some(v) = &table.raw {
            record.raw = v.get_ref().parse().map_err(|rule: String| self.invalid("[record]", "raw", v, &rule))?;
        }
        Ok(record)
    }

    fn meter_fault(
        &self,
        table: &str,
        spanned: &Spanned<MeterFaultTable>,
        run: &Run,
    ) -> Result<MeterFault, ScenarioError> {
        let raw = spanned.get_ref();
        let meter: model::MeasurementKind =
            raw.meter.get_ref().parse().map_err(|_| {
                self.invalid(table, "meter", &raw.meter, "must be \"velocity\", \"angle\" or \"position\"")
            })?;
        let kind = MeterFaultKind::ALL.into_iter().find(|k| k.name() == raw.kind.get_ref()).ok_or_else(|| {
            self.invalid(table, "kind", &raw.kind, "must be \"dead\", \"stuck\", \"noise\" or \"outliers\"")
        })?;
        let at = &raw.at_s;
        let at_s = self.start_s(table, at, run)?;
        let until_s = self.until_s(table, raw.until_s.as_ref(), at_s)?;
        let needs_factor = matches!(kind, MeterFaultKind::Noise | MeterFaultKind::Outliers);
        let factor = match (&raw.factor, needs_factor) {
            (Some(f), true) => self.positive(table, "factor", f)?,
            (Some(f), false) => {
                return Err(self.invalid(
                    table,
                    "factor",
                    f,
                    &format!("has no meaning for kind \"{}\" (only noise and outliers)", kind.name()),
                ));
            }
            (None, true) => {
                return Err(self.missing(table, &format!("factor (required for kind \"{}\")", kind.name()), spanned));
            }
            (None, false) => 1.0,
        };
        let rate = match (&raw.rate, kind == MeterFaultKind::Outliers) {
            (Some(r), true) => {
                self.check(table, "rate", r, *r.get_ref() > 0.0 && *r.get_ref() <= 1.0, "must be in (0, 1]")?
            }
            (Some(r), false) => {
                return Err(self.invalid(
                    table,
                    "rate",
                    r,
                    &format!("has no meaning for kind \"{}\" (only outliers)", kind.name()),
                ));
            }
            (None, true) => return Err(self.missing(table, "rate (required for kind \"outliers\")", spanned)),
            (None, false) => 0.0,
        };
        Ok(MeterFault { meter, kind, at_s, until_s, factor, rate })
    }

    fn meters(&self, raw: &MetersTable) -> Result<MeterSettings, ScenarioError> {
        let t = "[meters]";
        let mut m = MeterSettings::default();
        let get = |key: &str, value: &Option<Spanned<f64>>, ok: &dyn Fn(f64) -> bool, rule: &str, slot: &mut f64| {
            if let Some(v) = value {
                *slot = self.check(t, key, v, v.get_ref().is_finite() && ok(*v.get_ref()), rule)?;
            }
            Ok::<(), ScenarioError>(())
        };
        get("gate_sigma", &raw.gate_sigma, &|v| v > 0.0, "must be > 0 and finite", &mut m.gate_sigma)?;
        get("alpha", &raw.alpha, &|v| v > 0.0 && v < 0.5, "must be in (0, 0.5)", &mut m.alpha)?;
        get("beta", &raw.beta, &|v| v > 0.0 && v < 0.5, "must be in (0, 0.5)", &mut m.beta)?;
        get("lambda_noise", &raw.lambda_noise, &|v| v > 1.0, "must be > 1 and finite (H1: λ·σ²)", &mut m.lambda_noise)?;
        get(
            "lambda_collapse",
            &raw.lambda_collapse,
            &|v| v > 0.0 && v < 1.0,
            "must be in (0, 1) (H1: λ·σ²)",
            &mut m.lambda_collapse,
        )?;
        get("dead_timeout_s", &raw.dead_timeout_s, &|v| v > 0.0, "must be > 0 and finite", &mut m.dead_timeout_s)?;
        get(
            "rejected_fraction_limit",
            &raw.rejected_fraction_limit,
            &|v| v > 0.0 && v <= 1.0,
            "must be in (0, 1]",
            &mut m.rejected_fraction_limit,
        )?;
        let lambda = m.lambda_noise;
        get(
            "exclude_sigma_ratio",
            &raw.exclude_sigma_ratio,
            &|v| v > lambda.sqrt(),
            &format!("must be finite and > √lambda_noise = {}", lambda.sqrt()),
            &mut m.exclude_sigma_ratio,
        )?;
        if let Some(p) = &raw.probation_cycles {
            let v = *p.get_ref();
            if !(1..=255).contains(&v) {
                return Err(self.invalid(t, "probation_cycles", p, "must be an integer in [1, 255]"));
            }
            m.probation_cycles = v as u32;
        }
        Ok(m)
    }

    fn run(&self, file: &ScenarioFile) -> Result<Run, ScenarioError> {
        let raw = file.run.get_ref();
        let t = "[run]";
        let duration_s = self.positive(t, "duration_s", &raw.duration_s)?;
        let rate_hz = self.positive(t, "rate_hz", &raw.rate_hz)?;
        if sample_count(duration_s, rate_hz) == 0 {
            return Err(self.invalid(
                t,
                "rate_hz",
                &raw.rate_hz,
                &format!("the run of duration_s = {duration_s} holds no sample (needs duration_s·rate_hz ≥ 1)"),
            ));
        }
        let speed = match &raw.speed {
            Some(s) => self.check(
                t,
                "speed",
                s,
                *s.get_ref() >= 0.0 && s.get_ref().is_finite(),
                "must be ≥ 0 and finite (0 = as fast as possible)",
            )?,
            None => 0.0,
        };
        let c = &raw.cycle_s;
        let cycle_s = self.check(
            t,
            "cycle_s",
            c,
            *c.get_ref() > 0.0 && *c.get_ref() <= duration_s,
            &format!("must be > 0 and ≤ duration_s = {duration_s}"),
        )?;
        if sample_count(cycle_s, rate_hz) == 0 {
            return Err(self.invalid(
                t,
                "cycle_s",
                c,
                &format!("a cycle holds no sample at rate_hz = {rate_hz} (needs cycle_s·rate_hz ≥ 1)"),
            ));
        }
        let mode = match &raw.mode {
            Some(m) => RunMode::ALL
                .into_iter()
                .find(|mode| mode.name() == m.get_ref())
                .ok_or_else(|| self.invalid(t, "mode", m, "must be \"auto\", \"full\" or \"reduced\""))?,
            None => RunMode::Auto,
        };
        Ok(Run { duration_s, rate_hz, speed, cycle_s, seed: *raw.seed.get_ref(), mode })
    }

    /// The entries of a parameter table by column: (name as written, value). Unknown names and a parameter given
    /// twice (e.g. as `f2` and as `gyro_drift_radps`) are errors.
    pub(crate) fn params<'t, C: Column>(
        &self,
        table: &str,
        entries: &'t BTreeMap<Spanned<String>, Spanned<f64>>,
    ) -> Result<Vec<Option<Entry<'t>>>, ScenarioError> {
        let mut columns: Vec<Option<(Entry<'t>, C)>> = vec![None; C::COUNT];
        let mut in_file_order: Vec<_> = entries.iter().collect();
        in_file_order.sort_by_key(|(name, _)| name.span().start);
        for (name, value) in in_file_order {
            let param = C::parse_name(name.get_ref()).ok_or_else(|| ScenarioError::UnknownKey {
                origin: self.origin.to_string(),
                location: self.location(name),
                table: table.to_string(),
                key: name.get_ref().clone(),
                expected: "a parameter name: ".to_string() + &C::expected(),
            })?;
            if let Some(((first, _), _)) = columns[param.column()] {
                return Err(self.invalid(
                    table,
                    name.get_ref(),
                    value,
                    &format!("{param} is already given as '{first}'"),
                ));
            }
            columns[param.column()] = Some(((name.get_ref().as_str(), value), param));
        }
        Ok(columns.into_iter().map(|c| c.map(|(entry, _)| entry)).collect())
    }

    pub(crate) fn missing<T>(&self, table: &str, key: &str, at: &Spanned<T>) -> ScenarioError {
        ScenarioError::MissingKey {
            origin: self.origin.to_string(),
            location: self.location(at),
            table: table.to_string(),
            key: key.to_string(),
        }
    }

    /// A fault's `at_s`: within [0, duration_s].
    pub(crate) fn start_s(&self, table: &str, at: &Spanned<f64>, run: &Run) -> Result<f64, ScenarioError> {
        self.check(
            table,
            "at_s",
            at,
            (0.0..=run.duration_s).contains(at.get_ref()),
            &format!("must be within [0, duration_s = {}]", run.duration_s),
        )
    }

    /// A fault's optional `until_s`: finite and after its `at_s`.
    pub(crate) fn until_s(
        &self,
        table: &str,
        until: Option<&Spanned<f64>>,
        at_s: f64,
    ) -> Result<Option<f64>, ScenarioError> {
        until
            .map(|u| {
                self.check(
                    table,
                    "until_s",
                    u,
                    *u.get_ref() > at_s && u.get_ref().is_finite(),
                    &format!("must be finite and > at_s = {at_s}"),
                )
            })
            .transpose()
    }

    fn fault(&self, table: &str, raw: &FaultTable, run: &Run) -> Result<Fault, ScenarioError> {
        let at = &raw.at_s;
        let at_s = self.start_s(table, at, run)?;
        let param: Param = raw.param.get_ref().parse().map_err(|_| {
            self.invalid(table, "param", &raw.param, &format!("unknown parameter (expected {})", param_names()))
        })?;
        if param.is_initial_error() {
            return Err(self.invalid(
                table,
                "param",
                &raw.param,
                &format!("{param} is an initial error (the state at t = 0), not a constant a fault can change; faults apply to f1, f2, f6, f7, f8"),
            ));
        }
        let step = raw.step.as_ref().map_or(Ok(0.0), |s| self.finite(table, "step", s))?;
        let ramp_per_s = raw.ramp_per_s.as_ref().map_or(Ok(0.0), |r| self.finite(table, "ramp_per_s", r))?;
        let until_s = self.until_s(table, raw.until_s.as_ref(), at_s)?;
        Ok(Fault { at_s, param, step, ramp_per_s, until_s })
    }
}

fn collect<const N: usize>(values: [Result<f64, ScenarioError>; N]) -> Result<[f64; N], ScenarioError> {
    let mut out = [0.0; N];
    for (slot, value) in out.iter_mut().zip(values) {
        *slot = value?;
    }
    Ok(out)
}

fn param_names() -> String {
    let names: Vec<&str> = Param::ALL.iter().map(|p| p.name()).collect();
    format!("{}, or f1..f8", names.join(", "))
}
