//! The summary at the end of `recorder run`: what the [`Recorder`] kept, handed to the analysis
//! (`analysis::summary`, which builds `summary.json` from it and the other processes' files), and written.

pub use analysis::summary::{SummaryContext, write};
pub use records::summary::{EndReason, Summary};

use crate::recorder::Recorder;
use crate::sink::Sink;

/// The summary of `recorder` in the context `cx` (see `analysis::summary::build`).
pub fn build<S: Sink>(recorder: &Recorder<S>, cx: &SummaryContext<'_>) -> Summary {
    analysis::summary::build(&recorder.recorded(), cx)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recorder::Expected;
    use crate::recorder::tests::{estimate, nav, raw, truth};
    use crate::sink::NullSink;
    use analysis::summary::switches;
    use model::{Mode, Param};
    use protocol::payloads::{Estimate, ModeCommand, PARAM_COUNT};
    use records::Decision;
    use records::{DECISIONS_JSONL, DecisionRecord, Hop};
    use runtime::{LatencyHistogram, RunDir};
    use serde_json::Value;
    use std::collections::BTreeMap;
    use std::path::Path;

    fn temp_dir(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("recorder-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("records")).unwrap();
        std::fs::create_dir_all(dir.join("latency")).unwrap();
        dir
    }

    /// A decision record with only the fields the summary reads set.
    fn decision(cycle: u64, decision: Decision, reason: &str) -> DecisionRecord {
        DecisionRecord {
            cycle,
            mode_used: Mode::Full,
            decision,
            command: decision.target().unwrap_or(Mode::Full),
            forget_carried_prior: false,
            parameter: None,
            statistic: None,
            lower_threshold: None,
            upper_threshold: None,
            reason: reason.to_string(),
        }
    }

    fn command(seq: u64, mode: Mode, decided_at_cycle: u64) -> ModeCommand {
        ModeCommand {
            seq,
            mode: mode.wire(),
            decided_at_cycle,
            monitored_param: 1,
            statistic: 5.2,
            threshold_low: -4.6,
            threshold_high: 4.6,
            ..ModeCommand::default()
        }
    }

    #[test]
    fn switches_from_consecutive_estimates_with_reasons() {
        let estimates: BTreeMap<u64, Estimate> = [
            estimate(0, Mode::Full, 0),
            estimate(1, Mode::Reduced, 1),
            estimate(2, Mode::Reduced, 1),
            estimate(3, Mode::Full, 2),
            estimate(4, Mode::Reduced, 3),
        ]
        .into_iter()
        .map(|e| (e.cycle, e))
        .collect();
        let commands: BTreeMap<u64, ModeCommand> =
            [command(1, Mode::Reduced, 0), command(2, Mode::Full, 2)].into_iter().map(|c| (c.seq, c)).collect();
        let decisions = vec![
            decision(0, Decision::SwitchToReduced, "all |f/σ| < 3"),
            decision(1, Decision::Stay, "Λ inside"),
            decision(2, Decision::Stay, "a stay on the same cycle"),
            decision(2, Decision::SwitchToFull, "Λ above ln A for f2"),
        ];
        let s = switches(&estimates, &commands, &decisions);
        assert_eq!(s.len(), 3);
        assert_eq!((s[0].cycle, s[0].from.as_str(), s[0].to.as_str()), (1, "full", "reduced"));
        assert_eq!(s[0].reason, "all |f/σ| < 3");
        assert_eq!(s[0].decided_at_cycle, Some(0));
        assert_eq!(s[0].t_s, 10.0);
        assert_eq!((s[1].cycle, s[1].to.as_str()), (3, "full"));
        assert_eq!(s[1].reason, "Λ above ln A for f2");
        // Command 3 was never received and no decision names cycle 3 or later.
        assert_eq!(s[2].command_seq, Some(3));
        assert_eq!(s[2].reason, "mode command 3 (not received by the recorder)");

        // A pending command repeated on "stay" cycles: the reason is the switch decision that started it.
        let pending_estimates: BTreeMap<u64, Estimate> = [
            estimate(0, Mode::Full, 0),
            estimate(1, Mode::Full, 1),
            estimate(2, Mode::Full, 1),
            estimate(3, Mode::Reduced, 3),
        ]
        .into_iter()
        .map(|e| (e.cycle, e))
        .collect();
        let pending_commands: BTreeMap<u64, ModeCommand> =
            [command(1, Mode::Reduced, 0), command(2, Mode::Reduced, 1), command(3, Mode::Reduced, 2)]
                .into_iter()
                .map(|c| (c.seq, c))
                .collect();
        let pending = vec![
            decision(0, Decision::SwitchToReduced, "compensated"),
            decision(1, Decision::Stay, "pending"),
            decision(2, Decision::Stay, "pending"),
        ];
        let s = switches(&pending_estimates, &pending_commands, &pending);
        assert_eq!((s.len(), s[0].cycle, s[0].decided_at_cycle), (1, 3, Some(2)));
        assert_eq!(s[0].reason, "compensated");

        // Without decisions.jsonl the command's fields give the reason.
        let s = switches(&estimates, &commands, &[]);
        assert!(
            s[1].reason.starts_with("mode command 2 decided at cycle 2: gyro_drift_radps to full"),
            "{}",
            s[1].reason
        );
    }

    #[test]
    fn decisions_file_is_read_tolerantly() {
        let dir = temp_dir("decisions");
        let path = dir.join("records").join(DECISIONS_JSONL);
        // A record with the extra keys the supervisor appends, a blank line, then three lines that are not records:
        // not JSON, a record cut short, a decision the format does not have.
        let record = serde_json::to_string(&decision(3, Decision::SwitchToFull, "r")).unwrap();
        let with_extra =
            format!("{},\"t1_s\":40.0,\"from\":\"reduced\",\"to\":\"full\"}}", record.trim_end_matches('}'));
        let unknown = record.replace("switch_to_full", "switch_to_sideways");
        std::fs::write(&path, format!("{with_extra}\n\nnot json\n{{\"cycle\":4}}\n{unknown}\n")).unwrap();
        let (entries, warnings) = records::read_decisions(&path);
        assert_eq!(entries, [decision(3, Decision::SwitchToFull, "r")]);
        assert_eq!(warnings.len(), 3, "{warnings:?}");
        assert!(warnings[0].contains(":3: not a decision record"), "{warnings:?}");
        assert!(warnings[2].contains(":5:") && warnings[2].contains("switch_to_sideways"), "{warnings:?}");
        assert_eq!(records::read_decisions(&dir.join("absent.jsonl")), (vec![], vec![]));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn summary_has_every_documented_key() {
        let dir = temp_dir("summary");
        let run_dir = RunDir::new(&dir);
        let mut estimator = LatencyHistogram::new();
        estimator.record_since(0, 250_000);
        estimator.save(&run_dir.latency(Hop::RawToEstimator.stem())).unwrap();
        let mut other = LatencyHistogram::new();
        other.record_since(0, 1_000);
        other.save(&run_dir.latency("estimate_to_compensator")).unwrap();
        std::fs::write(
            run_dir.file("restarts.json"),
            r#"[{"time":"t","process":"estimator","exit_code":137,"restart":1,"delay_s":0.0,"pid":7}]"#,
        )
        .unwrap();
        let kill = r#"{"kind":"kill","fault":0,"time":"t","process":"estimator","pid":6,"at":"2.5","sim_t_s":null}"#;
        std::fs::write(run_dir.file("faults.jsonl"), format!("{kill}\n")).unwrap();

        let mut r = Recorder::new(Expected { samples: 4, cycles: 2, duration_s: 4.0 }, NullSink);
        for seq in 0..4 {
            r.on_raw(&raw(seq), 1_000_000 * seq + 10_000).unwrap();
            r.on_truth(&truth(seq)).unwrap();
            r.on_nav(&nav(seq), 1_000_000 * seq + 400_000).unwrap();
        }
        r.on_estimate(&estimate(0, Mode::Full, 0)).unwrap();
        r.on_mode(&command(1, Mode::Reduced, 0)).unwrap();
        r.on_estimate(&estimate(1, Mode::Reduced, 1)).unwrap();
        r.finish().unwrap();

        let scenario_path = Path::new("scenarios/short.toml");
        let faults =
            [scenario::Fault { at_s: 3600.0, param: Param::GyroDrift, step: 5e-8, ramp_per_s: 0.0, until_s: None }];
        let cx = SummaryContext {
            scenario_path,
            scenario_faults: &faults,
            run_dir: &run_dir,
            wall_s: 1.25,
            end: EndReason::Complete,
            recorder_starts: 1,
        };
        let summary = build(&r, &cx);
        write(&summary, &run_dir.summary()).unwrap();
        let json: Value = serde_json::from_slice(&std::fs::read(run_dir.summary()).unwrap()).unwrap();

        let keys: Vec<&str> = json.as_object().unwrap().keys().map(String::as_str).collect();
        assert_eq!(
            keys,
            [
                "scenario",
                "complete",
                "end",
                "expected",
                "wall_s",
                "recorder_starts",
                "loop_warnings",
                "prior_resets",
                "cycles",
                "switches",
                "meter_events",
                "nav_error",
                "samples",
                "latency_us",
                "restarts",
                "faults",
                "injected_faults",
                "scenario_faults",
                "warnings"
            ]
        );
        assert_eq!(json["scenario"], "scenarios/short.toml");
        assert_eq!(json["complete"], true);
        assert_eq!(json["end"], "complete");
        let cycle = &json["cycles"][1];
        for key in [
            "index",
            "t0_s",
            "t1_s",
            "mode",
            "estimate",
            "sigma",
            "compensation",
            "rank",
            "n_measurements",
            "residual_chi2",
            "dof",
            "compensation_id",
            "mode_command_seq",
        ] {
            assert!(cycle.get(key).is_some(), "cycles[1].{key} missing: {cycle}");
        }
        assert_eq!(cycle["mode"], "reduced");
        let names: Vec<&String> = cycle["estimate"].as_object().unwrap().keys().collect();
        assert_eq!(names, ["initial_velocity_mps", "initial_tilt_rad", "initial_position_m"]);
        assert_eq!(json["cycles"][0]["estimate"].as_object().unwrap().len(), 8);
        assert_eq!(cycle["compensation"].as_object().unwrap().len(), 8);

        let switch = &json["switches"][0];
        for key in ["cycle", "t_s", "from", "to", "command_seq", "decided_at_cycle", "reason"] {
            assert!(switch.get(key).is_some(), "switches[0].{key} missing: {switch}");
        }
        assert_eq!((switch["from"].as_str(), switch["to"].as_str()), (Some("full"), Some("reduced")));

        for side in ["uncompensated", "compensated", "compensated_nominal"] {
            for key in [
                "position_rms_m",
                "horizontal_position_rms_m",
                "position_max_m",
                "velocity_rms_mps",
                "velocity_max_mps",
                "samples",
            ] {
                assert!(json["nav_error"][side].get(key).is_some(), "nav_error.{side}.{key}");
            }
            assert_eq!(
                json["nav_error"][side]["horizontal_position_rms_m"], json["nav_error"][side]["position_rms_m"],
                "the Schuler channel's horizontal error is its position error"
            );
        }
        assert_eq!(json["nav_error"]["uncompensated"]["position_max_m"], 100.0);
        for key in ["raw", "truth", "nav", "lost", "degraded", "nav_without_truth", "estimates", "mode_commands"] {
            assert!(json["samples"].get(key).is_some(), "samples.{key}");
        }
        assert_eq!(json["samples"]["raw"], 4);
        assert_eq!(json["samples"]["lost"], 0);
        assert_eq!(json["samples"]["degraded"], 2);

        let latency = json["latency_us"].as_object().unwrap();
        let stems: Vec<&str> = latency.keys().map(String::as_str).collect();
        assert_eq!(
            stems,
            [
                "raw_to_nav",
                "raw_to_nav_intended",
                "raw_to_recorder",
                "nav_to_recorder",
                "raw_to_estimator",
                "estimate_to_compensator"
            ]
        );
        for (stem, value) in latency {
            for key in ["p50", "p90", "p99", "p999", "max", "count"] {
                assert!(value.get(key).is_some(), "latency_us.{stem}.{key}");
            }
        }
        assert_eq!(latency["raw_to_nav"]["count"], 4);
        assert_eq!(latency["raw_to_nav"]["expected_count"], 4);
        assert_eq!(latency["raw_to_nav"]["negative"], 0);
        assert_eq!(latency["estimate_to_compensator"]["expected_count"], 2);
        assert!((latency["raw_to_nav"]["p50"].as_f64().unwrap() - 400.0).abs() < 1.0);
        assert_eq!(latency["raw_to_estimator"]["count"], 1);
        assert!((latency["raw_to_estimator"]["max"].as_f64().unwrap() - 250.0).abs() < 0.5);

        assert_eq!(json["restarts"][0]["process"], "estimator");
        assert_eq!(json["faults"], serde_json::json!({"injected": [], "recoveries": [], "stalled": []}));
        assert_eq!(json["injected_faults"][0]["kind"], "kill");
        assert_eq!(json["scenario_faults"][0]["param"], "gyro_drift_radps");
        assert_eq!(json["wall_s"], 1.25);
        assert_eq!(json["warnings"], serde_json::json!([]));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A run whose estimator solved no cycle: `loop_warnings` counts them with the first one's reason, the
    /// lines open `warnings`, and the terminal report says the loop did not close and prints each line.
    #[test]
    fn a_run_without_solutions_has_loop_warnings_and_warning_lines() {
        let dir = temp_dir("loop-warnings");
        let run_dir = RunDir::new(&dir);
        let mut r = Recorder::new(Expected { samples: 1, cycles: 3, duration_s: 30.0 }, NullSink);
        for cycle in 0..3 {
            let e = Estimate {
                solve_status: protocol::payloads::SOLVE_STATUS_NO_MEASUREMENTS,
                sigma: [f64::INFINITY; PARAM_COUNT],
                prior_reset: u8::from(cycle == 1),
                ..estimate(cycle, Mode::Full, cycle)
            };
            r.on_estimate(&e).unwrap();
            if cycle != 1 {
                r.on_mode(&ModeCommand { seq: cycle + 1, decided_at_cycle: cycle, ..ModeCommand::default() }).unwrap();
            }
        }
        let cx = SummaryContext {
            scenario_path: Path::new("s.toml"),
            scenario_faults: &[],
            run_dir: &run_dir,
            wall_s: 0.5,
            end: EndReason::Complete,
            recorder_starts: 1,
        };
        let summary = build(&r, &cx);
        assert!(summary.loop_warnings.never_closed());
        let json = serde_json::to_value(&summary).unwrap();
        let w = &json["loop_warnings"];
        assert_eq!((w["cycles"].as_u64(), w["cycles_solved"].as_u64()), (Some(3), Some(0)));
        assert_eq!(w["without_solution"]["count"], 3);
        assert_eq!(w["without_solution"]["first"]["cycle"], 0);
        assert_eq!(w["without_solution"]["first"]["reason"], "no measurement was accepted in the cycle");
        assert_eq!((w["unanswered"]["count"].as_u64(), w["unanswered"]["first"]["cycle"].as_u64()), (Some(1), Some(1)));
        assert_eq!(w["decided_without_solution"]["count"], 2);
        assert_eq!((w["mode_refused"]["count"].as_u64(), w["mode_refused"]["first"].is_null()), (Some(0), true));
        assert_eq!(json["prior_resets"], serde_json::json!({"count": 1, "first_cycle": 1}));
        let warnings: Vec<&str> = json["warnings"].as_array().unwrap().iter().filter_map(Value::as_str).collect();
        assert_eq!(warnings.len(), 3, "{warnings:?}");
        assert!(warnings[0].starts_with("3 of 3 cycles without a solution, compensation unchanged (first: cycle 0: "));
        let report = analysis::report::report(&summary);
        assert!(report.contains("warnings: 3"), "{report}");
        assert!(report.contains("loop: NOT CLOSED: 0 of 3 cycles solved"), "{report}");
        assert!(report.contains("warning: 3 of 3 cycles without a solution"), "{report}");
        assert!(report.contains("prior resets: 1 (first cycle 1)"), "{report}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn raw_to_estimator_is_reported_with_count_zero_when_absent() {
        let dir = temp_dir("latency-absent");
        let run_dir = RunDir::new(&dir);
        std::fs::write(run_dir.file("faults.json"), "{not json").unwrap();
        let r = Recorder::new(Expected { samples: 1, cycles: 1, duration_s: 1.0 }, NullSink);
        let cx = SummaryContext {
            scenario_path: Path::new("s.toml"),
            scenario_faults: &[],
            run_dir: &run_dir,
            wall_s: 0.0,
            end: EndReason::Stopped,
            recorder_starts: 1,
        };
        let s = build(&r, &cx);
        assert_eq!(s.latency_us.get(Hop::RawToEstimator.stem()).unwrap().quantiles.count, 0);
        assert!(!s.complete);
        assert_eq!(s.faults, records::launcher::Faults::default());
        assert!(s.restarts.is_empty());
        assert_eq!(s.warnings.len(), 1, "{:?}", s.warnings);
        let json = serde_json::to_value(&s).unwrap();
        assert_eq!(json["end"], "stopped");
        assert!(json["nav_error"]["compensated"]["position_rms_m"].is_null(), "no sample: null, not NaN");
        assert!(json.get("nav_error_absent").is_none(), "only without truth");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Without truth: `nav_error` is null with its reason, every nav sample is recorded and none counts as
    /// "without truth", nothing is lost.
    #[test]
    fn a_run_without_truth_has_no_nav_error() {
        let dir = temp_dir("no-truth");
        let run_dir = RunDir::new(&dir);
        let mut r = Recorder::new(
            Expected { samples: 4, cycles: 1, duration_s: 4.0 },
            crate::recorder::tests::MemorySink::default(),
        )
        .without_truth();
        for seq in 0..4 {
            r.on_raw(&raw(seq), 1_000_000 * seq + 10_000).unwrap();
            r.on_nav(&nav(seq), 1_000_000 * seq + 400_000).unwrap();
            assert_eq!(r.sink().navs.len() as u64, seq + 1, "written at once, not parked for a truth sample");
        }
        r.on_estimate(&estimate(0, Mode::Full, 0)).unwrap();
        assert!(r.is_complete());
        assert_eq!(r.navs_waiting_for_truth(), 0);
        r.finish().unwrap();
        let cx = SummaryContext {
            scenario_path: Path::new("s.toml"),
            scenario_faults: &[],
            run_dir: &run_dir,
            wall_s: 0.5,
            end: EndReason::Complete,
            recorder_starts: 1,
        };
        let json = serde_json::to_value(build(&r, &cx)).unwrap();
        assert!(json["nav_error"].is_null(), "{}", json["nav_error"]);
        assert!(json["nav_error_absent"].as_str().unwrap().contains("no truth"));
        let samples = &json["samples"];
        assert_eq!(
            (samples["raw"].as_u64(), samples["nav"].as_u64(), samples["truth"].as_u64()),
            (Some(4), Some(4), Some(0))
        );
        assert_eq!((samples["lost"].as_u64(), samples["nav_without_truth"].as_u64()), (Some(0), Some(0)));
        assert_eq!(json["latency_us"]["raw_to_nav"]["count"], 4);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
