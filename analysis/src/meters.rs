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
use records::summary::CycleSummary;
pub use records::summary::{CycleMeters, Gated, MeterCycle, MeterEventRecord};
use records::{Summary, read_summary_file};

use crate::error::AnalysisError;
use crate::plot::{DrawError, draw_error};

/// The picture's file name in the run directory.
pub const METERS_SVG: &str = "meters.svg";

const NAMES: [&str; 3] = ["velocity", "angle", "position"];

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

/// `cycles[].meters` of one estimate: `in_use` (names), `reformed_dropped` (parameter names), `degraded`, and
/// per meter its state, σ used, σ nominal, σ estimated, ν, k, both Λ and their thresholds, rows, gated, seen.
pub fn cycle_meters(e: &Estimate) -> CycleMeters {
    let in_use = (0..3).filter(|k| e.meters_in_use & (1 << k) != 0).map(|k| NAMES[k].to_string()).collect();
    let reformed_dropped = model::Param::ALL
        .iter()
        .filter(|q| e.reformed_dropped_mask & (1 << q.index()) != 0)
        .map(|q| q.name().to_string())
        .collect();
    let [velocity, angle, position] = e.meters.each_ref().map(meter_cycle);
    CycleMeters { in_use, reformed_dropped, degraded: e.meters_degraded != 0, velocity, angle, position }
}

fn meter_cycle(m: &MeterReport) -> MeterCycle {
    let event = event_name(m.event);
    MeterCycle {
        state: state_name(m.state).to_string(),
        sigma_used: m.sigma_used_si,
        sigma_nominal: m.sigma_nominal_si,
        sigma_estimated: m.sigma_estimated_si,
        nu: m.nu,
        dof: m.expected_chi2,
        llr_noise: m.llr_noise,
        llr_collapse: m.llr_collapse,
        threshold_low: m.threshold_low,
        threshold_high: m.threshold_high,
        rows_used: m.rows_used,
        samples_gated: m.samples_gated,
        samples_seen: m.samples_seen,
        event: event.map(str::to_string),
        reason: event.map(|_| reason_name(m.reason).to_string()),
    }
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

/// Draws `meters.svg` from `summary` (the written `summary.json`); `None` when there is no summary or no cycle.
pub fn plot(run_dir_file: &Path, summary_path: &Path) -> Result<Option<PathBuf>, AnalysisError> {
    if !summary_path.exists() {
        return Ok(None);
    }
    let summary: Summary = read_summary_file(summary_path)
        .map_err(|e| AnalysisError::Plot { path: summary_path.to_path_buf(), source: Box::new(e) })?;
    if summary.cycles.is_empty() {
        return Ok(None);
    }
    draw(run_dir_file, &summary.cycles)
        .map_err(|source| AnalysisError::Plot { path: run_dir_file.to_path_buf(), source })?;
    Ok(Some(run_dir_file.to_path_buf()))
}

/// Meter `k` (velocity, angle, position) of cycle `c`.
fn meter_of(c: &CycleSummary, k: usize) -> &MeterCycle {
    c.meters.by_name()[k].1
}

fn draw(path: &Path, cycles: &[CycleSummary]) -> Result<(), DrawError> {
    let root = SVGBackend::new(path, (1200, 40 + 3 * 300)).into_drawing_area();
    root.fill(&WHITE).map_err(draw_error)?;
    let root = root
        .titled("Meters: variance tests per cycle (Λ noise blue, Λ collapse green) and state", ("sans-serif", 22))
        .map_err(draw_error)?;
    let end_h = cycles.iter().map(|c| c.t1_s).filter(|t| t.is_finite()).fold(1.0_f64, f64::max) / 3600.0;
    for (k, area) in root.split_evenly((3, 1)).iter().enumerate() {
        let finite = |x: f64| Some(x).filter(|x| x.is_finite());
        let high = cycles.iter().find_map(|c| finite(meter_of(c, k).threshold_high)).unwrap_or(6.9);
        let low = cycles.iter().find_map(|c| finite(meter_of(c, k).threshold_low)).unwrap_or(-4.6);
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
            let (Some(t0), Some(t1)) = (finite(c.t0_s), finite(c.t1_s)) else { continue };
            let color = match meter_of(c, k).state.as_str() {
                "reweighted" => RGBColor(240, 160, 40),
                "excluded" => RGBColor(210, 40, 40),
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
        let noise = |m: &MeterCycle| m.llr_noise;
        let collapse = |m: &MeterCycle| m.llr_collapse;
        for (llr, color) in [(&noise as &dyn Fn(&MeterCycle) -> f64, BLUE), (&collapse, GREEN)] {
            let points: Vec<(f64, f64)> = cycles
                .iter()
                .filter_map(|c| Some((finite(c.t1_s)? / 3600.0, finite(llr(meter_of(c, k)))?.clamp(lo, hi))))
                .collect();
            chart.draw_series(LineSeries::new(points.clone(), color.stroke_width(2))).map_err(draw_error)?;
            chart.draw_series(points.iter().map(|&pt| Circle::new(pt, 3, color.filled()))).map_err(draw_error)?;
        }
        // Events as triangles on the upper edge.
        let marks: Vec<(f64, f64)> = cycles
            .iter()
            .filter(|c| meter_of(c, k).event.is_some())
            .filter_map(|c| Some((finite(c.t1_s)? / 3600.0, hi * 0.92)))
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
        assert_eq!(meters.velocity.state, "reweighted");
        assert_eq!(meters.in_use.len(), 3);
    }
}
