//! Changing a scenario's text through its typed form: the keys of `[run]` by name ([`RunKey`]) and whole
//! `[[fault]]` / `[[meter_fault]]` entries as typed rows ([`FaultRow`], [`MeterFaultRow`]), written into the
//! file's TOML document and checked again as a whole ([`ScenarioEdit::finish`]), so an edit can never produce a
//! scenario that the processes would refuse. Every program that derives a scenario from another (the
//! launcher's `--speed`/`--fault`/`--meter-fault`, the benchmarks' rates and lengths, the tests) edits it here.
//!
//! Comments and the order of keys are not kept: the result is the document as `toml` writes it.

use serde::Serialize;

use crate::{RunMode, Scenario, ScenarioError};

/// A key of `[run]` that takes a number.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunKey {
    DurationS,
    RateHz,
    Speed,
    CycleS,
}

impl RunKey {
    /// The key as written in the file.
    pub fn as_str(self) -> &'static str {
        match self {
            RunKey::DurationS => "duration_s",
            RunKey::RateHz => "rate_hz",
            RunKey::Speed => "speed",
            RunKey::CycleS => "cycle_s",
        }
    }
}

/// One `[[fault]]` entry (`crate::file::FaultTable`'s keys).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FaultRow {
    /// Parameter name (SI name or alias f1..f8).
    pub param: String,
    pub at_s: f64,
    pub step: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ramp_per_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub until_s: Option<f64>,
}

/// One `[[meter_fault]]` entry (`crate::file::MeterFaultTable`'s keys).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MeterFaultRow {
    pub meter: String,
    pub kind: String,
    pub at_s: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub factor: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub until_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rate: Option<f64>,
}

/// What can go wrong while editing: the text was not a scenario to begin with, or the edited one is not.
#[derive(Debug, thiserror::Error)]
pub enum EditError {
    /// The text to edit is not a TOML document whose tables are where the format has them.
    #[error("{origin}: cannot edit the scenario: {message}")]
    NotEditable { origin: String, message: String },
    /// The edited scenario breaks a rule of the format (named as in any scenario file, with `origin`).
    #[error(transparent)]
    Invalid(#[from] ScenarioError),
}

/// A scenario's TOML document being edited.
#[derive(Debug, Clone)]
pub struct ScenarioEdit {
    doc: toml::Table,
    origin: String,
}

impl ScenarioEdit {
    /// Starts from `text` (a scenario file's contents); `origin` names it in errors.
    pub fn new(text: &str, origin: &str) -> Result<ScenarioEdit, EditError> {
        let doc = text
            .parse::<toml::Table>()
            .map_err(|e| EditError::NotEditable { origin: origin.to_string(), message: e.message().to_string() })?;
        Ok(ScenarioEdit { doc, origin: origin.to_string() })
    }

    fn not_editable(&self, message: String) -> EditError {
        EditError::NotEditable { origin: self.origin.clone(), message }
    }

    /// Sets `[run] key = value` (the table is made when absent).
    pub fn set_run(&mut self, key: RunKey, value: f64) -> Result<&mut Self, EditError> {
        self.set_in_run(key.as_str(), value)
    }

    /// Sets `[run] mode` (the table is made when absent).
    pub fn set_mode(&mut self, mode: RunMode) -> Result<&mut Self, EditError> {
        self.set_in_run("mode", mode.name())
    }

    /// Sets `[run] seed = seed` (an integer, as the format wants; the table is made when absent).
    pub fn set_seed(&mut self, seed: u64) -> Result<&mut Self, EditError> {
        let value = i64::try_from(seed).map_err(|_| self.not_editable(format!("seed {seed} does not fit TOML")))?;
        self.set_in_run("seed", value)
    }

    /// Sets `[run] key = value`, making the table when absent.
    fn set_in_run(&mut self, key: &str, value: impl Into<toml::Value>) -> Result<&mut Self, EditError> {
        match self.doc.entry("run").or_insert_with(|| toml::Table::new().into()).as_table_mut() {
            Some(run) => {
                run.insert(key.into(), value.into());
                Ok(self)
            }
            None => Err(self.not_editable("[run] is not a table".into())),
        }
    }

    /// Sets the number at `path`, a key already in the file: `TABLE.KEY` (`truth.gyro_drift_radps`,
    /// `sprt.alpha`) or `ARRAY.N.KEY` for the N-th (from 0) `[[fault]]` / `[[meter_fault]]` (`fault.0.step`).
    /// A path that names no number of the file is an error naming it (a sweep over a misspelt key must not
    /// run the same scenario N times).
    pub fn set_number(&mut self, path: &str, value: f64) -> Result<&mut Self, EditError> {
        let parts: Vec<&str> = path.split('.').collect();
        let origin = self.origin.clone();
        let missing = |what: String| EditError::NotEditable { origin: origin.clone(), message: what };
        let slot = match parts.as_slice() {
            [table, key] => self.doc.get_mut(*table).and_then(|t| t.as_table_mut()).and_then(|t| t.get_mut(*key)),
            [array, index, key] => {
                let index: usize =
                    index.parse().map_err(|_| missing(format!("'{path}': '{index}' is not an index")))?;
                self.doc
                    .get_mut(*array)
                    .and_then(|a| a.as_array_mut())
                    .and_then(|rows| rows.get_mut(index))
                    .and_then(|row| row.as_table_mut())
                    .and_then(|row| row.get_mut(*key))
            }
            _ => return Err(missing(format!("'{path}': want TABLE.KEY or ARRAY.N.KEY"))),
        };
        match slot {
            Some(number @ (toml::Value::Float(_) | toml::Value::Integer(_))) => {
                *number = toml::Value::Float(value);
                Ok(self)
            }
            Some(_) => Err(missing(format!("'{path}' is not a number"))),
            None => Err(missing(format!("no key '{path}' in the scenario"))),
        }
    }

    /// The number at `[run] key`, as written (an integer or a float), if there is one.
    pub fn run_value(&self, key: RunKey) -> Option<f64> {
        let value = self.doc.get("run")?.get(key.as_str())?;
        value.as_float().or_else(|| value.as_integer().map(|i| i as f64))
    }

    /// Keeps the `[[fault]]` entries whose `at_s` passes `keep` (an entry without a number there is dropped).
    pub fn retain_faults(&mut self, keep: impl Fn(f64) -> bool) -> &mut Self {
        if let Some(rows) = self.doc.get_mut("fault").and_then(|faults| faults.as_array_mut()) {
            rows.retain(|row| {
                row.get("at_s")
                    .and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)))
                    .is_some_and(&keep)
            });
        }
        self
    }

    /// Appends a `[[fault]]`.
    pub fn push_fault(&mut self, fault: &FaultRow) -> Result<&mut Self, EditError> {
        self.push("fault", fault)
    }

    /// Appends a `[[meter_fault]]`.
    pub fn push_meter_fault(&mut self, fault: &MeterFaultRow) -> Result<&mut Self, EditError> {
        self.push("meter_fault", fault)
    }

    fn push(&mut self, key: &str, row: &impl Serialize) -> Result<&mut Self, EditError> {
        let table = toml::Table::try_from(row).map_err(|e| self.not_editable(format!("[[{key}]]: {e}")))?;
        match self.doc.entry(key).or_insert_with(|| toml::value::Array::new().into()).as_array_mut() {
            Some(rows) => {
                rows.push(table.into());
                Ok(self)
            }
            None => Err(self.not_editable(format!("'{key}' is not an array of tables"))),
        }
    }

    /// The edited text, with `header` as a comment line (`# …`) before the document; not checked (the
    /// launcher checks it with its own tables, [`finish`](Self::finish) as a scenario).
    pub fn text(&self, header: Option<&str>) -> Result<String, EditError> {
        let body = toml::to_string(&self.doc).map_err(|e| self.not_editable(e.to_string()))?;
        Ok(match header {
            Some(header) => format!("# {header}\n{body}"),
            None => body,
        })
    }

    /// [`text`](Self::text), checked as a scenario named `origin` (the name its errors carry), with the
    /// scenario.
    pub fn finish(&self, header: Option<&str>, origin: &str) -> Result<(String, Scenario), EditError> {
        let text = self.text(header)?;
        let scenario = Scenario::from_str(&text, origin)?;
        Ok((text, scenario))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn short() -> String {
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/short.toml")).unwrap()
    }

    #[test]
    fn numbers_are_set_at_a_key_path_of_the_file_only() {
        let mut edit = ScenarioEdit::new(&short(), "short.toml").unwrap();
        edit.set_number("truth.gyro_drift_radps", 1e-9).unwrap();
        let (_, scenario) = edit.finish(None, "edited.toml").unwrap();
        assert_eq!(scenario.truth()[model::Param::GyroDrift.index()], 1e-9);
        for bad in ["truth.gyro_drift", "fault.7.step", "run.mode", "truth", "fault.x.step"] {
            let err = ScenarioEdit::new(&short(), "short.toml").unwrap().set_number(bad, 1.0).map(|_| ()).unwrap_err();
            assert!(err.to_string().contains(bad.split('.').next().unwrap()), "{bad}: {err}");
        }
    }

    #[test]
    fn run_keys_and_faults_land_in_the_scenario() {
        let mut edit = ScenarioEdit::new(&short(), "short.toml").unwrap();
        assert_eq!(edit.run_value(RunKey::RateHz), Some(1.0));
        edit.set_run(RunKey::RateHz, 10.0).unwrap().set_run(RunKey::Speed, 300.0).unwrap().set_seed(7).unwrap();
        edit.push_fault(&FaultRow { param: "f1".into(), at_s: 1800.0, step: 1e-4, ramp_per_s: None, until_s: None })
            .unwrap();
        edit.push_meter_fault(&MeterFaultRow {
            meter: "velocity".into(),
            kind: "dead".into(),
            at_s: 600.0,
            factor: None,
            until_s: Some(1200.0),
            rate: None,
        })
        .unwrap();
        let (text, scenario) = edit.finish(Some("short.toml, edited"), "edited.toml").unwrap();
        let mut without = ScenarioEdit::new(&text, "edited.toml").unwrap();
        without.retain_faults(|at_s| at_s < 3600.0);
        assert_eq!(without.finish(None, "edited.toml").unwrap().1.faults().len(), 1, "the one at 1800 s kept");
        assert!(text.starts_with("# short.toml, edited\n"));
        assert_eq!((scenario.run().rate_hz, scenario.run().speed, scenario.run().seed), (10.0, 300.0, 7));
        assert_eq!(scenario.sample_count(), 72_000);
        assert_eq!(scenario.faults().len(), 2, "the file's own fault and the one pushed");
        assert_eq!(scenario.meter_faults().len(), 1);
    }

    /// An edit that breaks a rule is refused like any scenario, naming the edited one.
    #[test]
    fn an_invalid_edit_is_refused_with_its_origin() {
        let mut edit = ScenarioEdit::new(&short(), "short.toml").unwrap();
        edit.set_run(RunKey::RateHz, -1.0).unwrap();
        let e = edit.finish(None, "edited.toml").unwrap_err().to_string();
        assert!(e.starts_with("edited.toml:") && e.contains("rate_hz"), "{e}");
        let e = ScenarioEdit::new("[run", "broken.toml").unwrap_err().to_string();
        assert!(e.starts_with("broken.toml: cannot edit the scenario"), "{e}");
    }
}
