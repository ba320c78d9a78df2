//! `recorder report`: `summary.json` as a short text for people (the launcher prints it at the end of a run).
//!
//! It reads the JSON generically, so it also reports a summary written by an older recorder; a key that is
//! missing prints as `-` (the loop line, read through its type `records::LoopWarnings`, is left out).

use std::fmt::Write as _;
use std::path::Path;

use records::{LoopWarnings, PriorResets};
use serde_json::Value;

use crate::error::RecorderError;

/// Reads `path` (a `summary.json`) and returns the report text.
pub fn report_file(path: &Path) -> Result<String, RecorderError> {
    let bytes = std::fs::read(path).map_err(RecorderError::io(path))?;
    let summary: Value =
        serde_json::from_slice(&bytes).map_err(|e| RecorderError::csv(path, e.line(), format!("not JSON: {e}")))?;
    Ok(report(&summary))
}

fn num(v: &Value, digits: usize) -> String {
    match v.as_f64() {
        Some(x) if v.is_u64() || v.is_i64() => format!("{}", x as i64),
        Some(x) if x != 0.0 && (x.abs() < 1e-3 || x.abs() >= 1e6) => format!("{x:.3e}"),
        Some(x) => format!("{x:.digits$}"),
        None => "-".to_string(),
    }
}

fn text(v: &Value) -> String {
    v.as_str().map_or_else(|| if v.is_null() { "-".to_string() } else { v.to_string() }, str::to_string)
}

/// The report of a parsed `summary.json`.
pub fn report(s: &Value) -> String {
    let mut out = String::new();
    let samples = &s["samples"];
    let _ = writeln!(
        out,
        "recorder: {} ({}) in {} s wall; scenario {}",
        if s["complete"].as_bool() == Some(true) { "complete" } else { "INCOMPLETE" },
        text(&s["end"]),
        num(&s["wall_s"], 1),
        text(&s["scenario"])
    );
    let nav_unique = samples["nav"].as_u64().zip(samples["nav_duplicates"].as_u64()).map(|(n, d)| n - d);
    let _ = writeln!(
        out,
        "samples: raw {}, truth {}, nav {} of {}, lost {}, degraded {}, nav without truth {}",
        num(&samples["raw"], 0),
        num(&samples["truth"], 0),
        nav_unique.map_or("-".to_string(), |n| n.to_string()),
        num(&s["expected"]["samples"], 0),
        num(&samples["lost"], 0),
        num(&samples["degraded"], 0),
        num(&samples["nav_without_truth"], 0)
    );
    let cycles = s["cycles"].as_array().cloned().unwrap_or_default();
    let full = cycles.iter().filter(|c| c["mode"] == "full").count();
    let _ = writeln!(
        out,
        "cycles: {} of {} ({} full, {} reduced); mode commands {}",
        cycles.len(),
        num(&s["expected"]["cycles"], 0),
        full,
        cycles.len() - full,
        num(&samples["mode_commands"], 0)
    );
    if let Some(line) = loop_line(s) {
        let _ = writeln!(out, "{line}");
    }
    let switches = s["switches"].as_array().cloned().unwrap_or_default();
    if switches.is_empty() {
        let _ = writeln!(out, "switches: none");
    }
    for sw in &switches {
        let hours = sw["t_s"].as_f64().map_or("-".to_string(), |t| format!("{:.2} h", t / 3600.0));
        let _ = writeln!(
            out,
            "switch: cycle {} at {}: {} -> {}: {}",
            num(&sw["cycle"], 0),
            hours,
            text(&sw["from"]),
            text(&sw["to"]),
            text(&sw["reason"])
        );
    }
    if s["nav_error"].is_null() {
        let why = s["nav_error_absent"].as_str().unwrap_or("not in the summary");
        let _ = writeln!(out, "error against truth: none ({why})");
    } else {
        let _ = writeln!(
            out,
            "{:<22}{:>14}{:>14}{:>16}{:>10}",
            "error against truth", "pos rms [m]", "pos max [m]", "vel rms [m/s]", "samples"
        );
    }
    for side in
        ["uncompensated", "compensated", "compensated_nominal"].into_iter().filter(|_| !s["nav_error"].is_null())
    {
        let e = &s["nav_error"][side];
        let _ = writeln!(
            out,
            "  {:<20}{:>14}{:>14}{:>16}{:>10}",
            side,
            num(&e["position_rms_m"], 2),
            num(&e["position_max_m"], 2),
            num(&e["velocity_rms_mps"], 4),
            num(&e["samples"], 0)
        );
    }
    let _ = writeln!(
        out,
        "{:<22}{:>10}{:>10}{:>10}{:>10}{:>12}{:>10}",
        "latency [us]", "p50", "p90", "p99", "p99.9", "max", "count"
    );
    if let Some(latency) = s["latency_us"].as_object() {
        for (hop, h) in latency {
            let _ = writeln!(
                out,
                "  {:<20}{:>10}{:>10}{:>10}{:>10}{:>12}{:>10}",
                hop,
                num(&h["p50"], 1),
                num(&h["p90"], 1),
                num(&h["p99"], 1),
                num(&h["p999"], 1),
                num(&h["max"], 1),
                num(&h["count"], 0)
            );
        }
    }
    let count = |v: &Value| v.as_array().map_or(0, Vec::len);
    let _ = writeln!(
        out,
        "restarts: {}; injected faults: {}; warnings: {}",
        count(&s["restarts"]),
        count(&s["injected_faults"]),
        count(&s["warnings"])
    );
    for w in s["warnings"].as_array().into_iter().flatten() {
        let _ = writeln!(out, "warning: {}", text(w));
    }
    out
}

/// `loop: 12 of 12 cycles solved; loop warnings: 0; prior resets: 1 (first cycle 7)`, with `NOT CLOSED:` when no
/// cycle was solved; `None` for a summary without `loop_warnings`. The warnings themselves are `warning:` lines.
fn loop_line(s: &Value) -> Option<String> {
    let w: LoopWarnings = serde_json::from_value(s.get("loop_warnings")?.clone()).ok()?;
    let resets: PriorResets =
        s.get("prior_resets").and_then(|v| serde_json::from_value(v.clone()).ok()).unwrap_or_default();
    Some(format!(
        "loop: {}{} of {} cycles solved; loop warnings: {}; prior resets: {}{}",
        if w.never_closed() { "NOT CLOSED: " } else { "" },
        w.cycles_solved,
        w.cycles,
        w.lines().len(),
        resets.count,
        resets.first_cycle.map_or_else(String::new, |c| format!(" (first cycle {c})"))
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reports_a_summary_and_tolerates_missing_keys() {
        let s = serde_json::json!({
            "scenario": "s.toml", "complete": true, "end": "complete", "wall_s": 3.25,
            "expected": {"samples": 10, "cycles": 2},
            "samples": {"raw": 10, "truth": 10, "nav": 11, "nav_duplicates": 1, "lost": 0, "degraded": 2,
                        "nav_without_truth": 0, "mode_commands": 1},
            "cycles": [{"mode": "full"}, {"mode": "reduced"}],
            "switches": [{"cycle": 1, "t_s": 3600.0, "from": "full", "to": "reduced", "reason": "compensated"}],
            "nav_error": {"compensated": {"position_rms_m": 3.5, "position_max_m": 9.0, "velocity_rms_mps": 0.01, "samples": 10}},
            "latency_us": {"raw_to_nav": {"p50": 40.5, "p90": 50.0, "p99": 60.0, "p999": 70.0, "max": 80.0, "count": 10}},
            "restarts": [], "warnings": ["x: bad"]
        });
        let r = report(&s);
        assert!(r.starts_with("recorder: complete (complete) in 3.2 s wall; scenario s.toml"), "{r}");
        assert!(r.contains("nav 10 of 10"), "{r}");
        assert!(r.contains("cycles: 2 of 2 (1 full, 1 reduced)"), "{r}");
        assert!(r.contains("switch: cycle 1 at 1.00 h: full -> reduced: compensated"), "{r}");
        assert!(r.contains("raw_to_nav"), "{r}");
        assert!(r.contains("warning: x: bad"), "{r}");
        let empty = report(&serde_json::json!({}));
        assert!(empty.starts_with("recorder: INCOMPLETE"), "{empty}");
    }
}
