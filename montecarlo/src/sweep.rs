//! A sweep: the same study at each value of one scenario number (`--sweep fault.0.step=1e-10:1e-7:7:log`), with
//! the same seeds at every value (common random numbers: the curves differ by the value, not by the noise).
//! Each value's study is a normal `OUT/point-K/montecarlo.json` (shards and merges work per point); `OUT/sweep.json`
//! ([`SweepFile`]) lists the values with their figures, and [`table`] prints them as curves.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use anyhow::{Context, bail};
use scenario::ScenarioEdit;
use serde::{Deserialize, Serialize};

use crate::figures::Figures;
use crate::study::{StudyFile, StudySpec, run_days};

/// The file name of a sweep's result.
pub const SWEEP_JSON: &str = "sweep.json";

/// `KEY=START:STOP:STEPS[:log]`: `STEPS` values from `START` to `STOP`, evenly spaced, or geometrically with
/// `log` (both ends then of one sign, not zero).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sweep {
    /// The scenario number swept (`ScenarioEdit::set_number`'s path).
    pub key: String,
    pub values: Vec<f64>,
}

impl std::str::FromStr for Sweep {
    type Err = String;
    fn from_str(text: &str) -> Result<Sweep, String> {
        let bad = |why: &str| {
            format!("--sweep {text:?}: {why} (want KEY=START:STOP:STEPS[:log], e.g. fault.0.step=1e-9:1e-7:5:log)")
        };
        let (key, range) = text.split_once('=').ok_or_else(|| bad("no '='"))?;
        let parts: Vec<&str> = range.split(':').collect();
        let (log, numbers) = match parts.as_slice() {
            [a, b, n] => (false, [a, b, n]),
            [a, b, n, "log"] => (true, [a, b, n]),
            _ => return Err(bad("want three numbers and an optional 'log'")),
        };
        let number = |s: &str| s.trim().parse::<f64>().ok().filter(|v| v.is_finite());
        let (Some(start), Some(stop)) = (number(numbers[0]), number(numbers[1])) else {
            return Err(bad("START and STOP must be finite numbers"));
        };
        let steps: usize = numbers[2].trim().parse().map_err(|_| bad("STEPS must be a whole number"))?;
        if !(2..=1000).contains(&steps) {
            return Err(bad("STEPS must be 2 to 1000"));
        }
        if log && (start * stop <= 0.0) {
            return Err(bad("a 'log' sweep needs START and STOP of one sign, neither zero"));
        }
        let at = |k: usize| {
            let f = k as f64 / (steps - 1) as f64;
            if log { start * (stop / start).powf(f) } else { start + (stop - start) * f }
        };
        Ok(Sweep { key: key.trim().to_string(), values: (0..steps).map(at).collect() })
    }
}

/// One value of a sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepPoint {
    pub value: f64,
    /// Its study's directory, relative to the sweep's (`point-K`).
    pub dir: String,
    pub complete: bool,
    pub figures: Figures,
}

/// `sweep.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepFile {
    pub version: u32,
    pub key: String,
    pub runs_per_point: u64,
    pub seed_base: u64,
    pub points: Vec<SweepPoint>,
}

impl SweepFile {
    pub fn read(path: &Path) -> anyhow::Result<SweepFile> {
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
        serde_json::from_str(&text).with_context(|| format!("{} is not a sweep.json", path.display()))
    }

    fn write(&self, dir: &Path) -> anyhow::Result<PathBuf> {
        let path = dir.join(SWEEP_JSON);
        let text = serde_json::to_string_pretty(self)? + "\n";
        std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))?;
        Ok(path)
    }
}

/// The study of `spec` at `value` of the sweep's key: its text edited and checked as a scenario.
pub fn spec_at(spec: &StudySpec, key: &str, value: f64) -> anyhow::Result<StudySpec> {
    let mut edit = ScenarioEdit::new(&spec.scenario_text, &spec.origin)?;
    edit.set_number(key, value)?;
    let origin = format!("{} with {key} = {value:e}", spec.origin);
    let (text, _) = edit.finish(None, &origin)?;
    Ok(StudySpec { scenario_text: text, origin, ..spec.clone() })
}

/// Runs the study at every value (each checked first, so a bad key or value stops the sweep before any day),
/// writes `out/point-K/montecarlo.json` and `out/sweep.json`. A stop keeps the points done.
pub fn run_sweep(spec: &StudySpec, sweep: &Sweep, out: &Path, stop: &AtomicBool) -> anyhow::Result<SweepFile> {
    let specs: Vec<StudySpec> = sweep.values.iter().map(|&v| spec_at(spec, &sweep.key, v)).collect::<Result<_, _>>()?;
    let mut file = SweepFile {
        version: 1,
        key: sweep.key.clone(),
        runs_per_point: spec.seeds().len() as u64,
        seed_base: spec.seed_base,
        points: Vec::new(),
    };
    for (k, (point, &value)) in specs.iter().zip(&sweep.values).enumerate() {
        if stop.load(std::sync::atomic::Ordering::Relaxed) {
            break;
        }
        eprintln!("montecarlo: {} = {value:.3e} ({} of {})", sweep.key, k + 1, sweep.values.len());
        let scenario = point.scenario_with_seed(point.seed_base)?;
        let requested = point.seeds().len() as u64;
        let study = StudyFile::new(point, &scenario, run_days(point, stop)?, requested);
        let dir = format!("point-{k}");
        study.write(&out.join(&dir))?;
        file.points.push(SweepPoint { value, dir, complete: study.complete, figures: study.figures });
    }
    if file.points.is_empty() {
        bail!("stopped before the first value of the sweep");
    }
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    file.write(out)?;
    crate::picture::write_sweep_picture(&file, out)?;
    Ok(file)
}

/// The sweep as a table, one row per value: each fault's detection with its 95 % interval and median time to
/// detect, each meter fault's catch, and the false switches and false meter events per 1 000 h.
pub fn table(file: &SweepFile) -> String {
    let Some(first) = file.points.first() else { return String::new() };
    let mut header = vec![file.key.clone()];
    header.extend(first.figures.faults.iter().map(|f| format!("detect {} [95 %] (ttd p50)", f.param)));
    header.extend(first.figures.meter_faults.iter().map(|m| format!("catch {} {} [95 %]", m.meter, m.kind)));
    header.extend(["false switches /1000 h [≤ 95 %]".to_string(), "false meter events /1000 h".to_string()]);
    let mut lines = vec![header.join(" | ")];
    for p in &file.points {
        let f = &p.figures;
        let mut row = vec![format!("{:.3e}", p.value)];
        row.extend(f.faults.iter().map(|d| {
            let t = &d.time_to_detect_cycles;
            let ttd = if t.count > 0 { format!("{:.0}", t.p50) } else { "-".to_string() };
            format!("{:.3} [{:.3}, {:.3}] ({ttd})", d.detection.estimate, d.detection.lower_95, d.detection.upper_95)
        }));
        row.extend(
            f.meter_faults
                .iter()
                .map(|m| format!("{:.3} [{:.3}, {:.3}]", m.caught.estimate, m.caught.lower_95, m.caught.upper_95)),
        );
        row.push(format!("{:.3} [≤ {:.3}]", f.false_switches.per_1000_h, f.false_switches.per_1000_h_upper_95));
        row.push(format!("{:.3}", f.false_meter_events.per_1000_h));
        lines.push(row.join(" | "));
    }
    lines.join("\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_parse_linear_and_log() {
        let lin: Sweep = "sprt.alpha=0.001:0.01:4".parse().unwrap();
        assert_eq!(lin.key, "sprt.alpha");
        assert_eq!(lin.values.len(), 4);
        assert!((lin.values[3] - 0.01).abs() < 1e-15 && (lin.values[1] - 0.004).abs() < 1e-15);
        let log: Sweep = "fault.0.step=1e-10:1e-7:4:log".parse().unwrap();
        for (got, want) in log.values.iter().zip([1e-10, 1e-9, 1e-8, 1e-7]) {
            assert!((got / want - 1.0).abs() < 1e-12, "{got} vs {want}");
        }
        for bad in ["x=1:2", "x", "x=1:2:1", "x=0:1:3:log", "x=1:nan:3", "x=1:2:3:lin"] {
            assert!(bad.parse::<Sweep>().is_err(), "{bad}");
        }
    }
}
