//! `[model]`: the scenario's error model — the seed's Schuler channel (the default, and what an absent table
//! means) or the local-level INS (`shared/design/model.md`, "Beyond the seed: a local-level INS").
//!
//! A local-level scenario names its 19 disturbances by their keys (`model::local_level::Disturbance`) in
//! `[truth]`, `[prior]` (all 19 σ required) and `[[fault]] param` (the sensor constants and the meter biases;
//! the seven initial errors are the state at t = 0 and are refused, as for the seed), and its `[noise]` has
//! `velocity_mps`, `attitude_rad` (roll and pitch), `heading_rad` and `position_m` (per axis). Its motion is
//! `[model] velocity_n_mps`, `velocity_e_mps`; `[vehicle]` is the Schuler channel's and is refused.
//!
//! # Validation rules
//! - kind is "schuler" or "local-level"; the local-level keys have no meaning for "schuler".
//! - local-level: latitude_deg within [−89, 89] and, on a course, still there at the end of the run;
//!   longitude_deg finite; velocities finite.

use crate::error::ScenarioError;
use crate::fault::Fault;
use crate::file::{FaultTable, ModelTable, NoiseTable, ScenarioFile};
use crate::locate::array_entry_name;
use crate::scenario::{Checker, Column, Run};
use model::ErrorModel;
use model::error_model::MAX_PARAMS;
use model::local_level::{Channel, DISTURBANCE_COUNT, Disturbance, LocalLevel, Trajectory};
use toml::Spanned;

/// The largest |latitude| the local-level model is used at [deg] (the model has tan L and 1/cos L).
pub const MAX_LATITUDE_DEG: f64 = 89.0;

/// The validated `[model]`.
#[derive(Debug, Clone, PartialEq)]
pub enum ModelSpec {
    /// The seed's single channel: `[noise]`, `[truth]`, `[prior]`, `[[fault]]` are the Scenario's own.
    Schuler,
    /// The local-level INS with its own trajectory, noise, truth, priors and faults.
    LocalLevel(Box<LocalLevelScenario>),
}

impl ModelSpec {
    /// "schuler" or "local-level".
    pub fn kind_name(&self) -> &'static str {
        self.error_model().kind_name()
    }

    /// The error model it describes.
    pub fn error_model(&self) -> ErrorModel {
        match self {
            ModelSpec::Schuler => ErrorModel::Schuler,
            ModelSpec::LocalLevel(m) => ErrorModel::LocalLevel(LocalLevel::new(m.trajectory())),
        }
    }

    /// The local-level part, if the model is local-level.
    pub fn local_level(&self) -> Option<&LocalLevelScenario> {
        match self {
            ModelSpec::Schuler => None,
            ModelSpec::LocalLevel(m) => Some(m),
        }
    }
}

/// A local-level `[noise]`, validated: 1σ of each meter's white noise, per axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalLevelNoise {
    /// Velocity meter, north and east [m/s].
    pub velocity_mps: f64,
    /// Attitude meter, roll and pitch [rad].
    pub attitude_rad: f64,
    /// Attitude meter, heading [rad].
    pub heading_rad: f64,
    /// Position meter, north and east [m].
    pub position_m: f64,
}

impl LocalLevelNoise {
    /// The σ of the seven channels, in `Channel` order.
    pub fn sigmas(&self) -> [f64; 7] {
        Channel::ALL.map(|c| match c {
            Channel::PositionN | Channel::PositionE => self.position_m,
            Channel::VelocityN | Channel::VelocityE => self.velocity_mps,
            Channel::Roll | Channel::Pitch => self.attitude_rad,
            Channel::Heading => self.heading_rad,
        })
    }
}

/// A local-level scenario's model part, validated.
#[derive(Debug, Clone, PartialEq)]
pub struct LocalLevelScenario {
    /// Latitude at t = 0 [deg].
    pub latitude_deg: f64,
    /// Longitude at t = 0 [deg].
    pub longitude_deg: f64,
    /// Constant north velocity [m/s].
    pub velocity_n_mps: f64,
    /// Constant east velocity [m/s].
    pub velocity_e_mps: f64,
    pub noise: LocalLevelNoise,
    truth: [f64; DISTURBANCE_COUNT],
    prior_sigma: [f64; DISTURBANCE_COUNT],
    faults: Vec<Fault<Disturbance>>,
}

impl LocalLevelScenario {
    /// The reference trajectory: at rest, or the constant velocity from the start position.
    pub fn trajectory(&self) -> Trajectory {
        Trajectory::course(
            self.latitude_deg.to_radians(),
            self.longitude_deg.to_radians(),
            self.velocity_n_mps,
            self.velocity_e_mps,
        )
    }

    /// True values of the 19 disturbances at t = 0 (SI, column order `Disturbance::index`).
    pub fn truth(&self) -> [f64; DISTURBANCE_COUNT] {
        self.truth
    }

    /// A priori 1σ of the 19 disturbances (SI, column order).
    pub fn prior_sigma(&self) -> [f64; DISTURBANCE_COUNT] {
        self.prior_sigma
    }

    /// `[[fault]]`, in file order.
    pub fn faults(&self) -> &[Fault<Disturbance>] {
        &self.faults
    }

    /// The true disturbances at `t_s` with the faults applied (the initial errors stay the t = 0 state).
    pub fn true_params_at(&self, t_s: f64) -> [f64; DISTURBANCE_COUNT] {
        crate::fault::params_at(&self.truth, &self.faults, |p| p.index(), t_s)
    }

    /// d/dt of [`LocalLevelScenario::true_params_at`] (the growing ramps; at a breakpoint, just after it).
    pub fn true_param_rates_at(&self, t_s: f64) -> [f64; DISTURBANCE_COUNT] {
        crate::fault::param_rates_at(&self.faults, |p| p.index(), t_s)
    }

    /// The sorted, distinct times where a true disturbance or its rate jumps.
    pub fn breakpoints_s(&self) -> Vec<f64> {
        crate::fault::breakpoints_s(&self.faults)
    }
}

impl Column for Disturbance {
    const COUNT: usize = DISTURBANCE_COUNT;

    fn parse_name(name: &str) -> Option<Disturbance> {
        name.parse().ok()
    }

    fn column(self) -> usize {
        self.index()
    }

    fn expected() -> String {
        Disturbance::ALL.map(Disturbance::name).join(", ")
    }
}

const KINDS: &str = "must be \"schuler\" or \"local-level\"";

impl Checker<'_> {
    /// `[model]`: the Schuler channel when absent or `kind = "schuler"`, else the checked local-level model.
    pub(crate) fn model(&self, file: &ScenarioFile, run: &Run) -> Result<ModelSpec, ScenarioError> {
        let Some(table) = &file.model else { return Ok(ModelSpec::Schuler) };
        let raw = table.get_ref();
        match raw.kind.as_ref().map(|k| (k, k.get_ref().as_str())) {
            None | Some((_, "schuler")) => {
                self.refuse_local_level_keys(raw)?;
                Ok(ModelSpec::Schuler)
            }
            Some((_, "local-level")) => Ok(ModelSpec::LocalLevel(Box::new(self.local_level(file, table, run)?))),
            Some((kind, _)) => Err(self.invalid("[model]", "kind", kind, KINDS)),
        }
    }

    /// The Schuler channel has no trajectory keys.
    fn refuse_local_level_keys(&self, raw: &ModelTable) -> Result<(), ScenarioError> {
        let keys = [
            ("latitude_deg", &raw.latitude_deg),
            ("longitude_deg", &raw.longitude_deg),
            ("velocity_n_mps", &raw.velocity_n_mps),
            ("velocity_e_mps", &raw.velocity_e_mps),
        ];
        match keys.into_iter().find_map(|(key, value)| value.as_ref().map(|v| (key, v))) {
            Some((key, value)) => Err(self.invalid("[model]", key, value, "has no meaning for kind \"schuler\"")),
            None => Ok(()),
        }
    }

    /// The Schuler channel's `[noise]` has no attitude or heading keys.
    pub(crate) fn refuse_local_level_noise(&self, raw: &NoiseTable) -> Result<(), ScenarioError> {
        let keys = [("attitude_rad", &raw.attitude_rad), ("heading_rad", &raw.heading_rad)];
        match keys.into_iter().find_map(|(key, value)| value.as_ref().map(|v| (key, v))) {
            Some((key, value)) => Err(self.invalid(
                "[noise]",
                key,
                value,
                "is a local-level key ([model] kind = \"local-level\"); the Schuler channel has angle_rad",
            )),
            None => Ok(()),
        }
    }

    fn local_level(
        &self,
        file: &ScenarioFile,
        table: &Spanned<ModelTable>,
        run: &Run,
    ) -> Result<LocalLevelScenario, ScenarioError> {
        let raw = table.get_ref();
        let t = "[model]";
        let latitude = raw.latitude_deg.as_ref().ok_or_else(|| self.missing(t, "latitude_deg", table))?;
        let latitude_deg = self.check(
            t,
            "latitude_deg",
            latitude,
            latitude.get_ref().abs() <= MAX_LATITUDE_DEG,
            &format!("must be within [-{MAX_LATITUDE_DEG}, {MAX_LATITUDE_DEG}]"),
        )?;
        let longitude = raw.longitude_deg.as_ref().ok_or_else(|| self.missing(t, "longitude_deg", table))?;
        let longitude_deg = self.finite(t, "longitude_deg", longitude)?;
        let velocity = |key, v: &Option<Spanned<f64>>| v.as_ref().map_or(Ok(0.0), |v| self.finite(t, key, v));
        let velocity_n_mps = velocity("velocity_n_mps", &raw.velocity_n_mps)?;
        let velocity_e_mps = velocity("velocity_e_mps", &raw.velocity_e_mps)?;
        self.refuse_vehicle(file)?;
        let mut model = LocalLevelScenario {
            latitude_deg,
            longitude_deg,
            velocity_n_mps,
            velocity_e_mps,
            noise: self.local_level_noise(file)?,
            truth: [0.0; DISTURBANCE_COUNT],
            prior_sigma: [0.0; DISTURBANCE_COUNT],
            faults: Vec::new(),
        };
        self.course_stays_off_the_poles(&model, raw, run)?;
        self.local_level_disturbances(file, run, &mut model)?;
        Ok(model)
    }

    /// On a course the latitude at the end of the run is still within the model's range.
    fn course_stays_off_the_poles(
        &self,
        model: &LocalLevelScenario,
        raw: &ModelTable,
        run: &Run,
    ) -> Result<(), ScenarioError> {
        let end_deg = model.trajectory().point_at(run.duration_s).latitude_rad.to_degrees();
        match &raw.velocity_n_mps {
            Some(v) if end_deg.abs() > MAX_LATITUDE_DEG => Err(self.invalid(
                "[model]",
                "velocity_n_mps",
                v,
                &format!("the course reaches latitude {end_deg:.2} deg by the end of the run (the model needs |L| <= {MAX_LATITUDE_DEG})"),
            )),
            _ => Ok(()),
        }
    }

    /// `[vehicle]` is the Schuler channel's motion.
    fn refuse_vehicle(&self, file: &ScenarioFile) -> Result<(), ScenarioError> {
        match file.vehicle.as_ref().and_then(|v| v.get_ref().velocity_mps.as_ref()) {
            Some(v) => Err(self.invalid(
                "[vehicle]",
                "velocity_mps",
                v,
                "is the Schuler channel's motion; a local-level scenario moves by [model] velocity_n_mps, velocity_e_mps",
            )),
            None => Ok(()),
        }
    }

    fn local_level_noise(&self, file: &ScenarioFile) -> Result<LocalLevelNoise, ScenarioError> {
        let (t, raw) = ("[noise]", file.noise.get_ref());
        if let Some(angle) = &raw.angle_rad {
            return Err(self.invalid(
                t,
                "angle_rad",
                angle,
                "is the Schuler channel's key; a local-level scenario has attitude_rad (roll, pitch) and heading_rad",
            ));
        }
        let required = |key: &str, v: &Option<Spanned<f64>>| match v {
            Some(v) => self.positive(t, key, v),
            None => Err(self.missing(t, key, &file.noise)),
        };
        Ok(LocalLevelNoise {
            velocity_mps: self.positive(t, "velocity_mps", &raw.velocity_mps)?,
            attitude_rad: required("attitude_rad", &raw.attitude_rad)?,
            heading_rad: required("heading_rad", &raw.heading_rad)?,
            position_m: self.positive(t, "position_m", &raw.position_m)?,
        })
    }

    /// `[truth]`, `[prior]` (all 19 σ) and `[[fault]]` by the local-level keys.
    fn local_level_disturbances(
        &self,
        file: &ScenarioFile,
        run: &Run,
        model: &mut LocalLevelScenario,
    ) -> Result<(), ScenarioError> {
        let truth = self.params::<Disturbance>("[truth]", &file.truth)?;
        for (slot, entry) in model.truth.iter_mut().zip(truth) {
            *slot = entry.map_or(Ok(0.0), |(name, v)| self.finite("[truth]", name, v))?;
        }
        let prior = self.params::<Disturbance>("[prior]", file.prior.get_ref())?;
        for (d, entry) in Disturbance::ALL.into_iter().zip(prior) {
            model.prior_sigma[d.index()] = match entry {
                Some((name, value)) => self.positive("[prior]", name, value)?,
                None => return Err(self.missing("[prior]", d.name(), &file.prior)),
            };
        }
        model.faults = file
            .fault
            .iter()
            .enumerate()
            .map(|(i, f)| self.local_level_fault(&array_entry_name("fault", i), f.get_ref(), run))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(())
    }

    fn local_level_fault(&self, table: &str, raw: &FaultTable, run: &Run) -> Result<Fault<Disturbance>, ScenarioError> {
        let at_s = self.start_s(table, &raw.at_s, run)?;
        let param: Disturbance = raw.param.get_ref().parse().map_err(|_| {
            self.invalid(
                table,
                "param",
                &raw.param,
                &format!("unknown parameter (expected {})", Disturbance::expected()),
            )
        })?;
        if param.is_initial_error() {
            return Err(self.invalid(
                table,
                "param",
                &raw.param,
                &format!("{param} is an initial error (the state at t = 0), not a constant a fault can change; faults apply to the gyro drifts, the accelerometer biases and the meter biases"),
            ));
        }
        let step = raw.step.as_ref().map_or(Ok(0.0), |s| self.finite(table, "step", s))?;
        let ramp_per_s = raw.ramp_per_s.as_ref().map_or(Ok(0.0), |r| self.finite(table, "ramp_per_s", r))?;
        let until_s = self.until_s(table, raw.until_s.as_ref(), at_s)?;
        Ok(Fault { at_s, param, step, ramp_per_s, until_s })
    }
}

/// The true parameters in the column order of the scenario's model ([`Scenario::error_model`]), whichever it
/// is: the first `param_count()` entries of a [`MAX_PARAMS`] array.
impl crate::Scenario {
    /// The true parameters at `t_s` with the faults applied.
    pub fn model_params_at(&self, t_s: f64) -> [f64; MAX_PARAMS] {
        match self.model() {
            ModelSpec::Schuler => padded(&self.true_params_at(t_s)),
            ModelSpec::LocalLevel(m) => padded(&m.true_params_at(t_s)),
        }
    }

    /// d/dt of [`crate::Scenario::model_params_at`] at `t_s` (at a breakpoint, just after it).
    pub fn model_param_rates_at(&self, t_s: f64) -> [f64; MAX_PARAMS] {
        match self.model() {
            ModelSpec::Schuler => padded(&self.true_param_rates_at(t_s)),
            ModelSpec::LocalLevel(m) => padded(&m.true_param_rates_at(t_s)),
        }
    }

    /// The times where a true parameter of the model or its rate jumps, sorted and distinct.
    pub fn model_breakpoints_s(&self) -> Vec<f64> {
        match self.model() {
            ModelSpec::Schuler => self.breakpoints_s(),
            ModelSpec::LocalLevel(m) => m.breakpoints_s(),
        }
    }
}

fn padded(values: &[f64]) -> [f64; MAX_PARAMS] {
    let mut out = [0.0; MAX_PARAMS];
    out[..values.len()].copy_from_slice(values);
    out
}
