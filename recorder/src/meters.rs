//! The meters' part of the records (`docs/estimator.md`, "Meters"): `meter_events`, each cycle's `meters`,
//! `samples.gated` in `summary.json`, and `meters.svg`. Everything comes from the estimates (`Estimate::meters`,
//! one small record per meter per cycle), so memory grows with the number of cycles only.
//!
//! `meters.svg` is drawn from `summary.json` (its `cycles[].meters`), so `recorder plot` can redraw it after a
//! run: one panel per meter with the two variance tests' Λ after each cycle (clamped to three times the
//! thresholds, which are drawn dashed) and the meter's state as a band under the x axis (grey nominal, orange
//! re-weighted, red excluded).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use plotters::prelude::*;
use protocol::payloads::{self as p, Estimate, MeterReport};
use serde::Serialize;
use serde_json::{Map, Value};

use crate::error::RecorderError;
use crate::plot::{DrawError, draw_error};

/// The picture's file name in the run directory.
pub const METERS_SVG: &str = "meters.svg";

const NAMES: [&str; 3] = ["velocity", "angle", "position"];

/// One entry of `meter_events`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MeterEventRecord {
    pub cycle: u64,
    /// End of the cycle the event was decided at \[s\].
    pub t_s: f64,
    pub meter: String,
    /// "excluded", "reweighted" or "readmitted".
    pub event: String,
    /// "noise", "noise_excessive", "collapse", "dead", "gated" or "passed".
    pub reason: String,
    /// Λ of the deciding variance test (noise, collapse; passed: the noise test's); dead: seconds from the last
    /// reading to the cycle end (∞ never read: JSON null); gated: the rejected fraction.
    pub statistic: f64,
    pub sigma_nominal: f64,
    pub sigma_estimated: f64,
}

/// `samples.gated`: readings rejected by the per-sample gate over the run, per meter.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Gated {
    pub velocity: u64,
    pub angle: u64,
    pub position: u64,
}

/// `samples` in `summary.json`: the recorder's counts with `gated` added (the counts' keys stay at the top).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SamplesWithGated<C: Serialize> {
    #[serde(flatten)]
    pub counts: C,
    pub gated: Gated,
}

impl<C: Serialize> std::ops::Deref for SamplesWithGated<C> {
    type Target = C;
    fn deref(&self) -> &C {
        &self.counts
    }
}

fn state_name(state: u8) -> &'static str {
    match state {
        p::METER_STATE_NOMINAL => "nominal",
        p::METER_STATE_REWEIGHTED => "reweighted",
        p::METER_STATE_EXCLUDED => "excluded",
        _ => "unknown",
    }
}

fn event_name(event: u8) -> Option<&'static str> {
    match event {
        p::METER_EVENT_EXCLUDED => Some("excluded"),
        p::METER_EVENT_REWEIGHTED => Some("reweighted"),
        p::METER_EVENT_READMITTED => Some("readmitted"),
        _ => None,
    }
}

fn reason_name(reason: u8) -> &'static str {
    match reason {
        p::METER_REASON_NOISE => "noise",
        p::METER_REASON_COLLAPSE => "collapse",
        p::METER_REASON_DEAD => "dead",
        p::METER_REASON_GATED => "gated",
        p::METER_REASON_PASSED => "passed",
        p::METER_REASON_NOISE_EXCESSIVE => "noise_excessive",
        _ => "none",
    }
}

fn number(v: f64) -> Value {
    serde_json::Number::from_f64(v).map_or(Value::Null, Value::Number)
}

/// `cycles[].meters` of one estimate: `in_use` (names), `reformed_dropped` (parameter names), `degraded`, and
/// per meter its state, σ used, σ nominal, σ estimated, ν, k, both Λ and their thresholds, rows, gated, seen.
pub fn cycle_meters(e: &Estimate) -> Value {
    let mut out = Map::new();
    let in_use: Vec<Value> =
        (0..3).filter(|k| e.meters_in_use & (1 << k) != 0).map(|k| Value::from(NAMES[k])).collect();
    out.insert("in_use".into(), Value::Array(in_use));
    let dropped: Vec<Value> = model::Param::ALL
        .iter()
        .filter(|q| e.reformed_dropped_mask & (1 << q.index()) != 0)
        .map(|q| Value::from(q.name()))
        .collect();
    out.insert("reformed_dropped".into(), Value::Array(dropped));
    out.insert("degraded".into(), Value::Bool(e.meters_degraded != 0));
    for (k, m) in e.meters.iter().enumerate() {
        out.insert(NAMES[k].into(), meter_value(m));
    }
    Value::Object(out)
}

fn meter_value(m: &MeterReport) -> Value {
    let mut o = Map::new();
    o.insert("state".into(), Value::from(state_name(m.state)));
    o.insert("sigma_used".into(), number(m.sigma_used_si));
    o.insert("sigma_nominal".into(), number(m.sigma_nominal_si));
    o.insert("sigma_estimated".into(), number(m.sigma_estimated_si));
    o.insert("nu".into(), number(m.nu));
    o.insert("dof".into(), number(m.expected_chi2));
    o.insert("llr_noise".into(), number(m.llr_noise));
    o.insert("llr_collapse".into(), number(m.llr_collapse));
    o.insert("threshold_low".into(), number(m.threshold_low));
    o.insert("threshold_high".into(), number(m.threshold_high));
    o.insert("rows_used".into(), Value::from(m.rows_used));
    o.insert("samples_gated".into(), Value::from(m.samples_gated));
    o.insert("samples_seen".into(), Value::from(m.samples_seen));
    if let Some(event) = event_name(m.event) {
        o.insert("event".into(), Value::from(event));
        o.insert("reason".into(), Value::from(reason_name(m.reason)));
    }
    Value::Object(o)
}

/// `meter_events`, in cycle order (within a cycle: velocity, angle, position).
pub fn meter_events(estimates: &BTreeMap<u64, Estimate>) -> Vec<MeterEventRecord> {
    let mut events = Vec::new();
    for e in estimates.values() {
        for (k, m) in e.meters.iter().enumerate() {
            let Some(event) = event_name(m.event) else { continue };
            let statistic = match m.reason {
                p::METER_REASON_COLLAPSE => m.llr_collapse,
                p::METER_REASON_DEAD => e.t1_s - m.last_reading_t_s,
                p::METER_REASON_GATED => m.samples_gated as f64 / m.samples_seen.max(1) as f64,
                _ => m.llr_noise,
            };
            events.push(MeterEventRecord {
                cycle: e.cycle,
                t_s: e.t1_s,
                meter: NAMES[k].into(),
                event: event.into(),
                reason: reason_name(m.reason).into(),
                statistic,
                sigma_nominal: m.sigma_nominal_si,
                sigma_estimated: m.sigma_estimated_si,
            });
        }
    }
    events
}

/// `samples.gated`: Σ over the cycles of each meter's `samples_gated`.
pub fn gated(estimates: &BTreeMap<u64, Estimate>) -> Gated {
    let sum = |k: usize| estimates.values().map(|e| e.meters[k].samples_gated).sum();
    Gated { velocity: sum(0), angle: sum(1), position: sum(2) }
}

/// Draws `meters.svg` from `summary` (the written `summary.json`); `None` when no cycle has meter data.
pub fn plot(run_dir_file: &Path, summary_path: &Path) -> Result<Option<PathBuf>, RecorderError> {
    let text = match std::fs::read_to_string(summary_path) {
        Ok(t) => t,
        Err(_) => return Ok(None),
    };
    let summary: Value = serde_json::from_str(&text)
        .map_err(|e| RecorderError::Plot { path: summary_path.to_path_buf(), source: Box::new(e) })?;
    let cycles = summary["cycles"].as_array().cloned().unwrap_or_default();
    if cycles.iter().all(|c| c.get("meters").is_none()) {
        return Ok(None);
    }
    draw(run_dir_file, &cycles).map_err(|source| RecorderError::Plot { path: run_dir_file.to_path_buf(), source })?;
    Ok(Some(run_dir_file.to_path_buf()))
}

fn draw(path: &Path, cycles: &[Value]) -> Result<(), DrawError> {
    let root = SVGBackend::new(path, (1200, 40 + 3 * 300)).into_drawing_area();
    root.fill(&WHITE).map_err(draw_error)?;
    let root = root
        .titled("Meters: variance tests per cycle (Λ noise blue, Λ collapse green) and state", ("sans-serif", 22))
        .map_err(draw_error)?;
    let end_h = cycles.iter().filter_map(|c| c["t1_s"].as_f64()).fold(1.0_f64, f64::max) / 3600.0;
    for (k, area) in root.split_evenly((3, 1)).iter().enumerate() {
        let meter = |c: &Value, key: &str| c["meters"][NAMES[k]][key].as_f64();
        let high = cycles.iter().find_map(|c| meter(c, "threshold_high")).unwrap_or(6.9);
        let low = cycles.iter().find_map(|c| meter(c, "threshold_low")).unwrap_or(-4.6);
        let (lo, hi) = (3.0 * low, 3.0 * high);
        let mut chart = ChartBuilder::on(area)
            .caption(format!("{} meter", NAMES[k]), ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..end_h, (lo - 0.15 * (hi - lo))..hi)
            .map_err(draw_error)?;
        chart.configure_mesh().x_desc("simulated time [h]").y_desc("Λ (clamped)").draw().map_err(draw_error)?;
        // State band under the axis, per cycle.
        let band_top = lo - 0.02 * (hi - lo);
        let band_bottom = lo - 0.13 * (hi - lo);
        for c in cycles {
            let (Some(t0), Some(t1)) = (c["t0_s"].as_f64(), c["t1_s"].as_f64()) else { continue };
            let color = match c["meters"][NAMES[k]]["state"].as_str() {
                Some("reweighted") => RGBColor(240, 160, 40),
                Some("excluded") => RGBColor(210, 40, 40),
                _ => RGBColor(200, 200, 200),
            };
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(t0 / 3600.0, band_bottom), (t1 / 3600.0, band_top)],
                    color.filled(),
                )))
                .map_err(draw_error)?;
        }
        for (y, color) in [(high, RED), (low, BLACK)] {
            chart
                .draw_series(DashedLineSeries::new(vec![(0.0, y), (end_h, y)], 6, 4, color.stroke_width(1)))
                .map_err(draw_error)?;
        }
        for (key, color) in [("llr_noise", BLUE), ("llr_collapse", GREEN)] {
            let points: Vec<(f64, f64)> = cycles
                .iter()
                .filter_map(|c| Some((c["t1_s"].as_f64()? / 3600.0, meter(c, key)?.clamp(lo, hi))))
                .collect();
            chart.draw_series(LineSeries::new(points.clone(), color.stroke_width(2))).map_err(draw_error)?;
            chart.draw_series(points.iter().map(|&pt| Circle::new(pt, 3, color.filled()))).map_err(draw_error)?;
        }
        // Events as triangles on the upper edge.
        let marks: Vec<(f64, f64)> = cycles
            .iter()
            .filter(|c| c["meters"][NAMES[k]].get("event").is_some())
            .filter_map(|c| Some((c["t1_s"].as_f64()? / 3600.0, hi * 0.92)))
            .collect();
        chart.draw_series(marks.iter().map(|&pt| TriangleMarker::new(pt, 7, BLACK.filled()))).map_err(draw_error)?;
    }
    root.present().map_err(draw_error)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn events_and_gated_come_from_the_estimates() {
        let mut estimates = BTreeMap::new();
        for cycle in 0..3u64 {
            let mut e = Estimate::zeroed();
            (e.cycle, e.t1_s, e.meters_in_use) = (cycle, 3600.0 * (cycle + 1) as f64, 0b111);
            e.meters[0].samples_gated = 10 * cycle;
            if cycle == 1 {
                e.meters[0].event = p::METER_EVENT_REWEIGHTED;
                e.meters[0].reason = p::METER_REASON_NOISE;
                e.meters[0].state = p::METER_STATE_REWEIGHTED;
                (e.meters[0].llr_noise, e.meters[0].sigma_nominal_si, e.meters[0].sigma_estimated_si) =
                    (99.0, 0.05, 0.25);
            }
            estimates.insert(cycle, e);
        }
        let events = meter_events(&estimates);
        assert_eq!(events.len(), 1);
        assert_eq!((events[0].cycle, events[0].event.as_str(), events[0].reason.as_str()), (1, "reweighted", "noise"));
        assert_eq!((events[0].statistic, events[0].sigma_estimated), (99.0, 0.25));
        assert_eq!(gated(&estimates), Gated { velocity: 30, angle: 0, position: 0 });
        let meters = cycle_meters(&estimates[&1]);
        assert_eq!(meters["velocity"]["state"], "reweighted");
        assert_eq!(meters["in_use"].as_array().unwrap().len(), 3);
    }
}
