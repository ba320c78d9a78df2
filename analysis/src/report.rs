//! `recorder report`: `summary.json` as a short text for people (the launcher prints it at the end of a run).
//!
//! It reads the file through its type ([`records::read_summary_file`]); a number that is not finite (`null` in
//! the file) prints as `-`.

use std::fmt::Write as _;
use std::path::Path;

use records::Summary;
use records::summary::NavErrorReport;

use crate::error::AnalysisError;

/// Reads `path` (a `summary.json`) and returns the report text.
pub fn report_file(path: &Path) -> Result<String, AnalysisError> {
    Ok(report(&records::read_summary_file(path)?))
}

/// `x` with `digits` decimals, in exponent form when very small or large; `-` when not finite.
fn real(x: f64, digits: usize) -> String {
    match x {
        x if !x.is_finite() => "-".to_string(),
        x if x != 0.0 && (x.abs() < 1e-3 || x.abs() >= 1e6) => format!("{x:.3e}"),
        x => format!("{x:.digits$}"),
    }
}

/// The report of a summary.
pub fn report(s: &Summary) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "recorder: {} ({}) in {} s wall; scenario {}",
        if s.complete { "complete" } else { "INCOMPLETE" },
        end_name(s),
        real(s.wall_s, 1),
        s.scenario
    );
    let n = &s.samples;
    let _ = writeln!(
        out,
        "samples: raw {}, truth {}, nav {} of {}, lost {}, degraded {}, nav without truth {}",
        n.raw,
        n.truth,
        n.nav - n.nav_duplicates,
        s.expected.samples,
        n.lost,
        n.degraded,
        n.nav_without_truth
    );
    let full = s.cycles.iter().filter(|c| c.mode == "full").count();
    let _ = writeln!(
        out,
        "cycles: {} of {} ({} full, {} reduced); mode commands {}",
        s.cycles.len(),
        s.expected.cycles,
        full,
        s.cycles.len() - full,
        n.mode_commands
    );
    let _ = writeln!(out, "{}", loop_line(s));
    switch_lines(&mut out, s);
    meter_event_lines(&mut out, s);
    nav_error_lines(&mut out, s);
    latency_lines(&mut out, s);
    let _ = writeln!(
        out,
        "restarts: {}; injected faults: {}; warnings: {}",
        s.restart_count(),
        s.injected_faults.len(),
        s.warnings.len()
    );
    for w in &s.warnings {
        let _ = writeln!(out, "warning: {w}");
    }
    out
}

/// `end` as written in the file (`grace_timeout`).
fn end_name(s: &Summary) -> String {
    serde_json::to_value(s.end).ok().and_then(|v| v.as_str().map(str::to_string)).unwrap_or_default()
}

/// `switch: cycle 3 at 1.00 h: full -> reduced: REASON` per switch, or `switches: none`.
fn switch_lines(out: &mut String, s: &Summary) {
    if s.switches.is_empty() {
        let _ = writeln!(out, "switches: none");
    }
    for sw in &s.switches {
        let hours = if sw.t_s.is_finite() { format!("{:.2} h", sw.t_s / 3600.0) } else { "-".to_string() };
        let _ = writeln!(out, "switch: cycle {} at {}: {} -> {}: {}", sw.cycle, hours, sw.from, sw.to, sw.reason);
    }
}

/// `meter: cycle 4 at 5.00 h: angle excluded (dead), statistic 3600.000` per meter event; nothing without events.
fn meter_event_lines(out: &mut String, s: &Summary) {
    for e in &s.meter_events {
        let hours = if e.t_s.is_finite() { format!("{:.2} h", e.t_s / 3600.0) } else { "-".to_string() };
        let _ = writeln!(
            out,
            "meter: cycle {} at {}: {} {} ({}), statistic {}",
            e.cycle,
            hours,
            e.meter,
            e.event,
            e.reason,
            real(e.statistic, 3)
        );
    }
}

/// The table of the errors against truth, or why there is none.
fn nav_error_lines(out: &mut String, s: &Summary) {
    let Some(e) = &s.nav_error else {
        let why = s.nav_error_absent.as_deref().unwrap_or("not in the summary");
        let _ = writeln!(out, "error against truth: none ({why})");
        return;
    };
    let _ = writeln!(
        out,
        "{:<22}{:>14}{:>14}{:>16}{:>10}",
        "error against truth", "pos rms [m]", "pos max [m]", "vel rms [m/s]", "samples"
    );
    let sides: [(&str, &NavErrorReport); 3] = [
        ("uncompensated", &e.uncompensated),
        ("compensated", &e.compensated),
        ("compensated_nominal", &e.compensated_nominal),
    ];
    for (side, e) in sides {
        let _ = writeln!(
            out,
            "  {:<20}{:>14}{:>14}{:>16}{:>10}",
            side,
            real(e.position_rms_m, 2),
            real(e.position_max_m, 2),
            real(e.velocity_rms_mps, 4),
            e.samples
        );
    }
}

/// The latency table, a line per hop.
fn latency_lines(out: &mut String, s: &Summary) {
    let _ = writeln!(
        out,
        "{:<22}{:>10}{:>10}{:>10}{:>10}{:>12}{:>10}",
        "latency [us]", "p50", "p90", "p99", "p99.9", "max", "count"
    );
    for (hop, h) in s.latency_us.iter() {
        let q = &h.quantiles;
        let _ = writeln!(
            out,
            "  {:<20}{:>10}{:>10}{:>10}{:>10}{:>12}{:>10}",
            hop,
            real(q.p50, 1),
            real(q.p90, 1),
            real(q.p99, 1),
            real(q.p999, 1),
            real(q.max, 1),
            q.count
        );
    }
}

/// `loop: 12 of 12 cycles solved; loop warnings: 0; prior resets: 1 (first cycle 7)`, with `NOT CLOSED:` when no
/// cycle was solved. The warnings themselves are `warning:` lines.
fn loop_line(s: &Summary) -> String {
    let (w, resets) = (&s.loop_warnings, &s.prior_resets);
    format!(
        "loop: {}{} of {} cycles solved; loop warnings: {}; prior resets: {}{}",
        if w.never_closed() { "NOT CLOSED: " } else { "" },
        w.cycles_solved,
        w.cycles,
        w.lines().len(),
        resets.count,
        resets.first_cycle.map_or_else(String::new, |c| format!(" (first cycle {c})"))
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use records::summary::{
        EndReason, Expected, HopLatency, MeterEventRecord, Quantiles, SampleCounts, Samples, Switch,
    };
    use records::{Keyed, LoopWarnings, PriorResets};

    fn summary() -> Summary {
        let counts = SampleCounts {
            raw: 10,
            truth: 10,
            nav: 11,
            nav_duplicates: 1,
            degraded: 2,
            mode_commands: 1,
            ..SampleCounts::default()
        };
        let hop = HopLatency {
            quantiles: Quantiles { p50: 40.5, p90: 50.0, p99: 60.0, p999: 70.0, max: 80.0, count: 10 },
            expected_count: Some(10),
            negative: Some(0),
            host: None,
        };
        Summary {
            scenario: "s.toml".into(),
            complete: true,
            end: EndReason::Complete,
            expected: Expected { samples: 10, cycles: 2, duration_s: 0.0 },
            wall_s: 3.25,
            recorder_starts: 1,
            loop_warnings: LoopWarnings { cycles: 2, cycles_solved: 2, ..LoopWarnings::default() },
            prior_resets: PriorResets::default(),
            cycles: Vec::new(),
            switches: vec![Switch {
                cycle: 1,
                t_s: 3600.0,
                from: "full".into(),
                to: "reduced".into(),
                command_seq: Some(1),
                decided_at_cycle: Some(0),
                reason: "compensated".into(),
            }],
            meter_events: vec![MeterEventRecord {
                cycle: 1,
                t_s: 7200.0,
                meter: "angle".into(),
                event: "excluded".into(),
                reason: "dead".into(),
                statistic: 3600.0,
                sigma_nominal: 2.4e-5,
                sigma_estimated: f64::NAN,
            }],
            nav_error: None,
            nav_error_absent: Some("no truth".into()),
            samples: Samples { counts, gated: Default::default() },
            latency_us: Keyed(vec![("raw_to_nav".into(), hop)]),
            restarts: Vec::new(),
            faults: records::launcher::Faults::default(),
            injected_faults: Vec::new(),
            scenario_faults: Vec::new(),
            warnings: vec!["x: bad".into()],
            bridge: None,
        }
    }

    #[test]
    fn reports_a_summary() {
        let r = report(&summary());
        assert!(r.starts_with("recorder: complete (complete) in 3.2 s wall; scenario s.toml"), "{r}");
        assert!(r.contains("nav 10 of 10"), "{r}");
        assert!(r.contains("cycles: 0 of 2 (0 full, 0 reduced)"), "{r}");
        assert!(r.contains("loop: 2 of 2 cycles solved; loop warnings: 0; prior resets: 0"), "{r}");
        assert!(r.contains("switch: cycle 1 at 1.00 h: full -> reduced: compensated"), "{r}");
        assert!(r.contains("meter: cycle 1 at 2.00 h: angle excluded (dead), statistic 3600.000"), "{r}");
        assert!(r.contains("error against truth: none (no truth)"), "{r}");
        assert!(r.contains("raw_to_nav"), "{r}");
        assert!(r.contains("warning: x: bad"), "{r}");
        let stopped = Summary { complete: false, end: EndReason::GraceTimeout, wall_s: f64::NAN, ..summary() };
        let r = report(&stopped);
        assert!(r.starts_with("recorder: INCOMPLETE (grace_timeout) in - s wall"), "{r}");
    }
}
