//! The fault options of `selforg launch`, parsed once (`FromStr`, so clap parses them):
//!
//! ```text
//! --kill NAME@WHEN                                   SIGKILL
//! --stall NAME@WHEN:DURATION_S                       SIGSTOP, SIGCONT DURATION_S wall seconds later
//! --fault PARAM@AT_S:STEP[:RAMP_PER_S[:UNTIL_S]]     a [[fault]] of the scenario (a drift of one parameter)
//! --meter-fault METER@AT_S:KIND[:FACTOR[:UNTIL_S]][:rate=RATE]
//!                                                    a [[meter_fault]] of the scenario (a meter going bad)
//! ```
//!
//! `rate=RATE` (outliers only: the fraction of readings hit, in (0, 1]; required for them by the scenario
//! crate) is a keyed last field, so its meaning does not depend on the kind and the positional fields keep
//! theirs: `velocity@21600:outliers:20:rate=0.02`, `velocity@21600:outliers:20:43200:rate=0.02`.
//!
//! WHEN is `SECONDS` (wall seconds after sensor-sim's first sample), `sim=SECONDS` (once the simulated time
//! reaches it) or `cycle-end=N` (right after the estimator closed cycle N). Whether NAME is a process of the
//! pipeline and whether PARAM, METER and KIND exist is checked where that is known (the pipeline file, the
//! scenario crate); this module checks the form and the numbers.

use std::fmt;
use std::str::FromStr;

/// When a kill or stall is injected.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum When {
    /// Wall seconds after sensor-sim's first publication.
    WallS(f64),
    /// Once sensor-sim's progress reaches this simulated time [s].
    SimS(f64),
    /// Right after the estimator closed this cycle (its checkpoint's cycle passed it).
    CycleEnd(u64),
}

impl fmt::Display for When {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            When::WallS(s) => write!(f, "{s}"),
            When::SimS(s) => write!(f, "sim={s}"),
            When::CycleEnd(n) => write!(f, "cycle-end={n}"),
        }
    }
}

/// A fault option that does not parse; the message names the option, the text and the expected form.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{option} '{text}': {why} (expected {form})")]
pub struct SpecError {
    pub option: &'static str,
    pub text: String,
    pub why: String,
    pub form: &'static str,
}

fn number(text: &str, what: &str) -> Result<f64, String> {
    let value: f64 = text.trim().parse().map_err(|_| format!("{what} '{text}' is not a number"))?;
    if value.is_finite() { Ok(value) } else { Err(format!("{what} '{text}' is not finite")) }
}

fn non_negative(text: &str, what: &str) -> Result<f64, String> {
    let value = number(text, what)?;
    if value >= 0.0 { Ok(value) } else { Err(format!("{what} {value} is negative")) }
}

impl FromStr for When {
    type Err = String;

    fn from_str(text: &str) -> Result<When, String> {
        if let Some(t) = text.strip_prefix("sim=") {
            Ok(When::SimS(non_negative(t, "simulated time")?))
        } else if let Some(n) = text.strip_prefix("cycle-end=") {
            n.parse().map(When::CycleEnd).map_err(|_| format!("cycle '{n}' is not a whole number"))
        } else {
            Ok(When::WallS(non_negative(text, "wall seconds")?))
        }
    }
}

/// `NAME@REST` with a non-empty name of letters, digits, '-' and '_'.
fn name_at(text: &str) -> Result<(&str, &str), String> {
    let (name, rest) = text.split_once('@').ok_or("no '@'")?;
    if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_') {
        return Err(format!("'{name}' is not a name"));
    }
    Ok((name, rest))
}

/// `--kill NAME@WHEN`.
#[derive(Debug, Clone, PartialEq)]
pub struct KillSpec {
    pub process: String,
    pub when: When,
}

impl FromStr for KillSpec {
    type Err = SpecError;

    fn from_str(text: &str) -> Result<KillSpec, SpecError> {
        let err = |why: String| SpecError {
            option: "--kill",
            text: text.to_string(),
            why,
            form: "NAME@SECONDS, NAME@sim=SECONDS or NAME@cycle-end=N",
        };
        let (name, when) = name_at(text).map_err(err)?;
        Ok(KillSpec { process: name.to_string(), when: when.parse().map_err(err)? })
    }
}

impl fmt::Display for KillSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}@{}", self.process, self.when)
    }
}

/// `--stall NAME@WHEN:DURATION_S`.
#[derive(Debug, Clone, PartialEq)]
pub struct StallSpec {
    pub process: String,
    pub when: When,
    pub duration_s: f64,
}

impl FromStr for StallSpec {
    type Err = SpecError;

    fn from_str(text: &str) -> Result<StallSpec, SpecError> {
        let err = |why: String| SpecError {
            option: "--stall",
            text: text.to_string(),
            why,
            form: "NAME@WHEN:DURATION_S, WHEN = SECONDS, sim=SECONDS or cycle-end=N",
        };
        let (name, rest) = name_at(text).map_err(err)?;
        let (when, duration) = rest.rsplit_once(':').ok_or_else(|| err("no ':DURATION_S'".into()))?;
        Ok(StallSpec {
            process: name.to_string(),
            when: when.parse().map_err(err)?,
            duration_s: non_negative(duration, "duration").map_err(err)?,
        })
    }
}

impl fmt::Display for StallSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}@{}:{}", self.process, self.when, self.duration_s)
    }
}

/// `--fault PARAM@AT_S:STEP[:RAMP_PER_S[:UNTIL_S]]`: a `[[fault]]` table of the scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct DriftSpec {
    pub param: String,
    pub at_s: f64,
    pub step: f64,
    pub ramp_per_s: Option<f64>,
    pub until_s: Option<f64>,
    /// The option's text, as given.
    pub text: String,
}

impl FromStr for DriftSpec {
    type Err = SpecError;

    fn from_str(text: &str) -> Result<DriftSpec, SpecError> {
        let err = |why: String| SpecError {
            option: "--fault",
            text: text.to_string(),
            why,
            form: "PARAM@AT_S:STEP[:RAMP_PER_S[:UNTIL_S]]",
        };
        let (param, rest) = name_at(text).map_err(err)?;
        let fields: Vec<&str> = rest.split(':').collect();
        if !(2..=4).contains(&fields.len()) {
            return Err(err(format!("{} fields after '@', not 2 to 4", fields.len())));
        }
        let optional = |k: usize, what: &str| fields.get(k).map(|t| number(t, what)).transpose();
        Ok(DriftSpec {
            param: param.to_string(),
            at_s: non_negative(fields[0], "AT_S").map_err(err)?,
            step: number(fields[1], "STEP").map_err(err)?,
            ramp_per_s: optional(2, "RAMP_PER_S").map_err(err)?,
            until_s: optional(3, "UNTIL_S").map_err(err)?,
            text: text.to_string(),
        })
    }
}

/// `--meter-fault METER@AT_S:KIND[:FACTOR[:UNTIL_S]][:rate=RATE]`: a `[[meter_fault]]` table of the scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct MeterFaultSpec {
    pub meter: String,
    pub at_s: f64,
    pub kind: String,
    pub factor: Option<f64>,
    pub until_s: Option<f64>,
    /// `rate=RATE`: the fraction of readings an `outliers` fault hits.
    pub rate: Option<f64>,
    /// The option's text, as given.
    pub text: String,
}

impl FromStr for MeterFaultSpec {
    type Err = SpecError;

    fn from_str(text: &str) -> Result<MeterFaultSpec, SpecError> {
        let err = |why: String| SpecError {
            option: "--meter-fault",
            text: text.to_string(),
            why,
            form: "METER@AT_S:KIND[:FACTOR[:UNTIL_S]][:rate=RATE]",
        };
        let (meter, rest) = name_at(text).map_err(err)?;
        let mut fields: Vec<&str> = rest.split(':').collect();
        // The keyed field: only `rate=`, only last.
        let mut rate = None;
        if let Some(k) = fields.iter().position(|f| f.contains('=')) {
            let (key, value) = fields[k].split_once('=').expect("contains '='");
            if key.trim() != "rate" {
                return Err(err(format!("unknown key '{}' (the only keyed field is rate=RATE)", key.trim())));
            }
            if k + 1 != fields.len() {
                return Err(err("rate=RATE must be the last field".into()));
            }
            if k < 2 {
                return Err(err("rate=RATE comes after AT_S:KIND".into()));
            }
            rate = Some(number(value, "RATE").map_err(err)?);
            fields.pop();
        }
        if !(2..=4).contains(&fields.len()) {
            return Err(err(format!("{} positional fields after '@', not 2 to 4", fields.len())));
        }
        let kind = fields[1].trim();
        if kind.is_empty() || !kind.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
            return Err(err(format!("'{kind}' is not a kind")));
        }
        let optional = |k: usize, what: &str| fields.get(k).map(|t| number(t, what)).transpose();
        Ok(MeterFaultSpec {
            meter: meter.to_string(),
            at_s: non_negative(fields[0], "AT_S").map_err(err)?,
            kind: kind.to_string(),
            factor: optional(2, "FACTOR").map_err(err)?,
            until_s: optional(3, "UNTIL_S").map_err(err)?,
            rate,
            text: text.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn when_forms() {
        assert_eq!("2.5".parse::<When>(), Ok(When::WallS(2.5)));
        assert_eq!("sim=2700".parse::<When>(), Ok(When::SimS(2700.0)));
        assert_eq!("cycle-end=4".parse::<When>(), Ok(When::CycleEnd(4)));
        assert!("cycle-end=x".parse::<When>().is_err());
        assert!("sim=-1".parse::<When>().is_err());
        assert!("soon".parse::<When>().is_err());
    }

    #[test]
    fn kill_and_stall() {
        let k: KillSpec = "estimator@sim=2700".parse().unwrap();
        assert_eq!(k, KillSpec { process: "estimator".into(), when: When::SimS(2700.0) });
        assert_eq!(k.to_string(), "estimator@sim=2700");
        let s: StallSpec = "supervisor@cycle-end=3:0.6".parse().unwrap();
        assert_eq!((s.when, s.duration_s), (When::CycleEnd(3), 0.6));
        let s: StallSpec = "supervisor@2.5:1".parse().unwrap();
        assert_eq!((s.when, s.duration_s), (When::WallS(2.5), 1.0));
        let e = "estimator".parse::<KillSpec>().unwrap_err();
        assert_eq!(
            e.to_string(),
            "--kill 'estimator': no '@' (expected NAME@SECONDS, NAME@sim=SECONDS or NAME@cycle-end=N)"
        );
        assert!("x@sim=1".parse::<StallSpec>().is_err(), "no duration");
        assert!("x@1:-2".parse::<StallSpec>().is_err(), "negative duration");
        assert!("@1".parse::<KillSpec>().is_err(), "no name");
    }

    #[test]
    fn drift() {
        let d: DriftSpec = "gyro_drift_radps@3600:5e-8".parse().unwrap();
        assert_eq!(
            (d.param.as_str(), d.at_s, d.step, d.ramp_per_s, d.until_s),
            ("gyro_drift_radps", 3600.0, 5e-8, None, None)
        );
        let d: DriftSpec = "f2@3600:0:1e-12:7200".parse().unwrap();
        assert_eq!((d.ramp_per_s, d.until_s), (Some(1e-12), Some(7200.0)));
        assert!("f2@3600".parse::<DriftSpec>().is_err());
        assert!("f2@3600:x".parse::<DriftSpec>().is_err());
        assert!("f2@3600:1:2:3:4".parse::<DriftSpec>().is_err());
        assert!("f2@nan:1".parse::<DriftSpec>().is_err());
    }

    #[test]
    fn meter_fault() {
        let m: MeterFaultSpec = "velocity@3600:noise:4".parse().unwrap();
        assert_eq!(
            (m.meter.as_str(), m.at_s, m.kind.as_str(), m.factor, m.until_s),
            ("velocity", 3600.0, "noise", Some(4.0), None)
        );
        let m: MeterFaultSpec = "position@100:dropout".parse().unwrap();
        assert_eq!((m.kind.as_str(), m.factor), ("dropout", None));
        let m: MeterFaultSpec = "angle@100:noise:3:200".parse().unwrap();
        assert_eq!(m.until_s, Some(200.0));
        assert!("angle@100".parse::<MeterFaultSpec>().is_err());
        assert!("angle@100::3".parse::<MeterFaultSpec>().is_err());
        assert_eq!(m.rate, None);
    }

    #[test]
    fn meter_fault_rate() {
        let m: MeterFaultSpec = "velocity@21600:outliers:20:rate=0.02".parse().unwrap();
        assert_eq!((m.kind.as_str(), m.factor, m.until_s, m.rate), ("outliers", Some(20.0), None, Some(0.02)));
        let m: MeterFaultSpec = "velocity@21600:outliers:20:43200:rate=1".parse().unwrap();
        assert_eq!((m.factor, m.until_s, m.rate), (Some(20.0), Some(43200.0), Some(1.0)));
        let e = |t: &str| t.parse::<MeterFaultSpec>().unwrap_err().to_string();
        assert_eq!(
            e("velocity@1:outliers:20:rate=x"),
            "--meter-fault 'velocity@1:outliers:20:rate=x': RATE 'x' is not a number (expected METER@AT_S:KIND[:FACTOR[:UNTIL_S]][:rate=RATE])"
        );
        assert!(e("velocity@1:outliers:rate=0.1:20").contains("must be the last field"));
        assert!(e("velocity@1:outliers:20:ratio=0.1").contains("unknown key 'ratio'"));
        assert!(e("velocity@rate=0.1").contains("after AT_S:KIND"));
        assert!(e("velocity@1:outliers:20:3:4:rate=0.1").contains("5 positional fields"));
        assert!(e("velocity@1:outliers:20:rate=inf").contains("not finite"));
    }
}
