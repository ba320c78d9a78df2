//! The whole configuration of a run, checked before anything starts: the scenario (every table, `[sprt]`
//! included, which only the supervisor uses), the scenario with the command line's overrides, and the
//! pipeline file. Every error is a [`ConfigError`]: one line naming the file, line, column and key (or the
//! option), exit code 2, and nothing written or started.
//!
//! The overrides (`--speed`, `--fault`, `--meter-fault`) are written into the scenario's TOML document
//! (`[run] speed`, `[[fault]]`, `[[meter_fault]]` tables) and the result is validated by the scenario crate, so
//! this crate does not repeat the scenario's rules; the run's processes read that document as
//! `DIR/scenario.toml` (the user's file copied unchanged when there is no override).

use std::path::{Path, PathBuf};

use scenario::{FaultRow, MeterFaultRow, RunKey, Scenario, ScenarioEdit, ScenarioError};

use crate::pipeline::PipelineError;
use crate::spec::{DriftSpec, MeterFaultSpec};

/// A configuration error: exit code 2, never a restart.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The scenario with the overrides applied is refused (e.g. `--fault` names a parameter that has no drift).
    #[error("the scenario with the {options} options: {source}")]
    Overridden {
        options: String,
        #[source]
        source: Box<ConfigError>,
    },
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    /// A fault option names a process the pipeline does not have.
    #[error("{option} '{spec}': '{name}' is not a process of {pipeline} ({known})")]
    UnknownProcess { option: &'static str, spec: String, name: String, pipeline: String, known: String },
    /// Any other option that cannot be used; the message names it.
    #[error("{0}")]
    Option(String),
    /// The scenario's `[model]` is one the processes do not run yet (they would run the Schuler channel).
    #[error("{origin}: model kind {kind} is not yet supported by the pipeline (sensor-sim ins-errors runs it)")]
    UnsupportedModel { origin: String, kind: &'static str },
}

/// The command line's changes to the scenario.
#[derive(Debug, Clone, Default)]
pub struct Overrides {
    pub speed: Option<f64>,
    pub drifts: Vec<DriftSpec>,
    pub meter_faults: Vec<MeterFaultSpec>,
}

impl Overrides {
    pub fn is_empty(&self) -> bool {
        self.speed.is_none() && self.drifts.is_empty() && self.meter_faults.is_empty()
    }

    /// "--speed, --fault" — the options present, for messages.
    fn options(&self) -> String {
        let mut v = Vec::new();
        if !self.drifts.is_empty() {
            v.push("--fault");
        }
        if !self.meter_faults.is_empty() {
            v.push("--meter-fault");
        }
        if self.speed.is_some() {
            v.push("--speed");
        }
        v.join(", ")
    }
}

/// A scenario file checked as a whole: its text and the parsed scenario.
#[derive(Debug, Clone)]
pub struct CheckedScenario {
    pub text: String,
    pub scenario: Scenario,
}

/// Reads and checks a scenario file (the scenario crate's rules, `[sprt]` included).
pub fn check_scenario_file(path: &Path) -> Result<CheckedScenario, ConfigError> {
    let origin = path.display().to_string();
    let text =
        std::fs::read_to_string(path).map_err(|source| ScenarioError::Read { origin: origin.clone(), source })?;
    check_scenario_text(text, &origin)
}

/// As [`check_scenario_file`], for a text named `origin` in messages. A model the pipeline does not run yet
/// (`[model] kind = "local-level"`) is refused here, before anything starts.
pub fn check_scenario_text(text: String, origin: &str) -> Result<CheckedScenario, ConfigError> {
    let scenario = Scenario::from_str(&text, origin)?;
    if scenario.model().local_level().is_some() {
        return Err(ConfigError::UnsupportedModel { origin: origin.to_string(), kind: scenario.model().kind_name() });
    }
    Ok(CheckedScenario { text, scenario })
}

/// The run's scenario: the user's checked text with `overrides` written into its TOML document, checked
/// again (named `run_origin` in messages). Without overrides the text is the user's, unchanged.
pub fn apply_overrides(
    user: &CheckedScenario,
    overrides: &Overrides,
    run_origin: &str,
) -> Result<CheckedScenario, ConfigError> {
    if overrides.is_empty() {
        return Ok(user.clone());
    }
    let overridden =
        |source: ConfigError| ConfigError::Overridden { options: overrides.options(), source: Box::new(source) };
    let not_editable = |e: scenario::EditError| overridden(ConfigError::Option(e.to_string()));
    let mut edit = ScenarioEdit::new(&user.text, user.scenario.origin()).map_err(not_editable)?;
    if let Some(speed) = overrides.speed {
        edit.set_run(RunKey::Speed, speed).map_err(not_editable)?;
    }
    for d in &overrides.drifts {
        let row = FaultRow {
            param: d.param.clone(),
            at_s: d.at_s,
            step: d.step,
            ramp_per_s: d.ramp_per_s,
            until_s: d.until_s,
        };
        edit.push_fault(&row).map_err(not_editable)?;
    }
    for m in &overrides.meter_faults {
        let row = MeterFaultRow {
            meter: m.meter.clone(),
            kind: m.kind.clone(),
            at_s: m.at_s,
            factor: m.factor,
            until_s: m.until_s,
            rate: m.rate,
        };
        edit.push_meter_fault(&row).map_err(not_editable)?;
    }
    let header = format!(
        "{} with the options {} of selforg launch (written by the launcher; the processes read this copy)",
        user.scenario.origin(),
        overrides.options()
    );
    let text = edit.text(Some(&header)).map_err(not_editable)?;
    check_scenario_text(text, run_origin).map_err(overridden)
}

/// The path of the run's scenario in a run directory.
pub fn run_scenario_path(run_dir: &Path) -> PathBuf {
    run_dir.join("scenario.toml")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn short() -> String {
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/short.toml")).unwrap()
    }

    fn sprt_error(text: &str) -> String {
        check_scenario_text(text.to_string(), "s.toml").unwrap_err().to_string()
    }

    #[test]
    fn sprt_is_checked_with_line_and_key() {
        let text = short();
        assert!(check_scenario_text(text.clone(), "s.toml").is_ok());
        let line = text.lines().position(|l| l.starts_with("alpha")).expect("short.toml has [sprt] alpha") + 1;
        let e = sprt_error(&text.replacen("alpha", "alpah", 1));
        assert!(e.starts_with(&format!("s.toml:{line}:1: ")) && e.contains("alpah"), "{e}");
        let e = sprt_error(&text.replacen("alpha = ", "alpha = 2.0 #", 1));
        assert!(e.starts_with(&format!("s.toml:{line}:")) && e.contains("alpha = 2"), "{e}");
        let e = sprt_error(&text.replacen("alpha = ", "alpha = \"x\" #", 1));
        assert!(e.starts_with(&format!("s.toml:{line}:")), "{e}");
    }

    #[test]
    fn a_local_level_scenario_is_refused_by_the_pipeline() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/moored_ship_60n.toml");
        let e = check_scenario_text(std::fs::read_to_string(path).unwrap(), "ship.toml").unwrap_err();
        assert_eq!(
            e.to_string(),
            "ship.toml: model kind local-level is not yet supported by the pipeline (sensor-sim ins-errors runs it)"
        );
    }

    #[test]
    fn overrides_are_written_into_the_document_and_checked() {
        let user = check_scenario_text(short(), "short.toml").unwrap();
        let none = apply_overrides(&user, &Overrides::default(), "run.toml").unwrap();
        assert_eq!(none.text, user.text, "copied unchanged");
        let o = Overrides {
            speed: Some(1200.0),
            drifts: vec!["gyro_drift_radps@5000:1e-8:1e-12:6000".parse().unwrap()],
            meter_faults: vec![],
        };
        let run = apply_overrides(&user, &o, "run.toml").unwrap();
        assert_eq!(run.scenario.run().speed, 1200.0);
        let faults = run.scenario.faults();
        assert_eq!(faults.len(), user.scenario.faults().len() + 1);
        let added = faults.iter().find(|f| f.at_s == 5000.0).expect("the --fault");
        assert_eq!((added.step, added.ramp_per_s, added.until_s), (1e-8, 1e-12, Some(6000.0)));
        // Reading the written text again gives the same scenario (numbers round-trip).
        assert_eq!(check_scenario_text(run.text.clone(), "again.toml").unwrap().scenario.faults(), faults);

        let bad = Overrides { drifts: vec!["initial_tilt_rad@100:1e-5".parse().unwrap()], ..Overrides::default() };
        let e = apply_overrides(&user, &bad, "run.toml").unwrap_err().to_string();
        assert!(e.starts_with("the scenario with the --fault options: run.toml:"), "{e}");
        let bad = Overrides { speed: Some(-1.0), ..Overrides::default() };
        let e = apply_overrides(&user, &bad, "run.toml").unwrap_err().to_string();
        assert!(e.contains("speed"), "{e}");
    }

    /// `--meter-fault …:outliers:FACTOR:rate=RATE` reaches the scenario's `[[meter_fault]] rate`; without it
    /// (or out of (0, 1]) the scenario crate refuses it and says so.
    #[test]
    fn meter_fault_rate_reaches_the_scenario() {
        let user = check_scenario_text(short(), "short.toml").unwrap();
        let with = |spec: &str| Overrides { meter_faults: vec![spec.parse().unwrap()], ..Overrides::default() };
        let run = apply_overrides(&user, &with("velocity@3600:outliers:20:5400:rate=0.02"), "run.toml").unwrap();
        let m = *run.scenario.meter_faults().last().expect("the --meter-fault");
        assert_eq!((m.rate, m.factor, m.until_s), (0.02, 20.0, Some(5400.0)));
        for bad in ["velocity@3600:outliers:20", "velocity@3600:outliers:20:rate=1.5", "velocity@3600:noise:2:rate=0.1"]
        {
            let e = apply_overrides(&user, &with(bad), "run.toml").unwrap_err().to_string();
            assert!(
                e.starts_with("the scenario with the --meter-fault options: run.toml:") && e.contains("rate"),
                "{bad}: {e}"
            );
        }
    }
}
