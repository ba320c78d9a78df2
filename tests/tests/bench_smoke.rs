//! The latency benchmark (`selforg-bench`, crate `bench`) runs end to end on a tiny setting and writes a
//! well-formed `latency.json` and a picture.
//!
//! This is not a benchmark and asserts nothing about time: a few hundred samples per run, every number only
//! checked for presence and type. It builds the pipeline's binaries of its own profile first, as the
//! integration tests do (`tests::bin_dir`: the same build, a no-op when they are up to date), and runs under a
//! hard cap so a hung pipeline fails the test instead of hanging it.

use std::process::Command;
use std::time::Duration;

use serde_json::Value;
use tests::{bin_dir, root};

#[test]
fn tiny_benchmark_writes_well_formed_json_and_svg() {
    let bins = bin_dir();
    let dir = std::env::temp_dir().join(format!("selforg-bench-smoke-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let json_path = dir.join("latency.json");
    let svg_path = dir.join("latency.svg");

    let mut cmd = Command::new(bins.join("selforg-bench"));
    cmd.arg("--root").arg(root()).arg("--bin-dir").arg(bins);
    cmd.arg("--work").arg(dir.join("work")).arg("--json").arg(&json_path).arg("--svg").arg(&svg_path);
    cmd.args(["--rates-hz", "1000", "--samples", "300", "--min-samples", "300", "--afap-samples", "400"]);
    let pinned = std::thread::available_parallelism().map_or(1, |n| n.get()) >= 2;
    let waits = if pinned { "blocking,blocking-pinned,busy-poll-path" } else { "blocking,busy-poll-path" };
    cmd.args(["--waits", waits, "--pingpong-samples", "200", "--pingpong-warmup", "20", "--warmup-s", "0.05"]);
    cmd.args(["--paced-limit-seconds", "0.1", "--throughput-rates-hz", "2000", "--throughput-seconds", "0.2"]);
    let (ok, stderr) = run_capped(cmd, Duration::from_secs(240));
    assert!(ok, "selforg-bench failed:\n{stderr}");

    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(&json_path).unwrap()).expect("latency.json is JSON");
    for key in
        ["version", "machine", "settings", "limits", "limits_paced", "pipeline", "throughput", "comparison", "targets"]
    {
        assert!(report.get(key).is_some(), "latency.json has no '{key}':\n{report:#}");
    }
    assert!(report["machine"]["cpus"].as_u64().is_some_and(|n| n >= 1));
    for transport in ["iceoryx2", "bus", "uds"] {
        for wait in ["blocking", "busy-poll"] {
            let limit = &report["limits"][transport][wait];
            for leg in ["one_way_us", "forward_us", "back_us", "rtt_us"] {
                assert_percentiles(&limit[leg], 200, &format!("limits.{transport}.{wait}.{leg}"));
            }
        }
    }
    assert_percentiles(&report["limits_paced"]["iceoryx2"]["blocking"]["1000hz"]["one_way_us"], 50, "limits_paced");
    assert_percentiles(&report["limits_fanout"]["back_to_back"]["forward_us"], 200, "limits_fanout.back_to_back");
    if report["machine"]["cpus"].as_u64() >= Some(2) {
        assert_percentiles(&report["limits_same_core"]["iceoryx2"]["blocking"]["one_way_us"], 200, "limits_same_core");
    }
    assert_percentiles(&report["limits_fanout"]["paced"]["1000hz"]["forward_us"], 50, "limits_fanout.paced");
    let mut runs = vec![("blocking", "1000hz", 300), ("blocking", "afap", 400), ("busy-poll-path", "1000hz", 300)];
    if pinned {
        runs.push(("blocking-pinned", "1000hz", 300));
        assert!(report["pipeline"]["blocking-pinned"].get("afap").is_none(), "pinning is for open-loop runs");
    }
    for (wait, load, samples) in runs {
        let run = &report["pipeline"][wait][load];
        assert!(run.get("error").is_none(), "pipeline.{wait}.{load} failed: {run:#}");
        assert_eq!(run["samples"], samples);
        assert!(run["zero_loss"].is_boolean() && run["published_rate_hz"].is_number());
        let paths = &run["paths_us"];
        assert_percentiles(&paths["raw_to_nav"], samples, &format!("pipeline.{wait}.{load}.raw_to_nav"));
        for path in
            ["raw_to_nav_intended", "raw_to_compensator", "nav_to_recorder", "raw_to_estimator", "mode_to_estimator"]
        {
            assert_percentiles(&paths[path], 1, &format!("pipeline.{wait}.{load}.{path}"));
        }
        assert!(run["raw_to_nav_vs_limit"]["ratio_p50"].is_number(), "{run:#}");
        // Every process's CPU per sample, and the five together: their sum (each rounded to 1e-3 µs).
        let cpu = &run["cpu_us_per_sample"];
        let processes = ["sensor-sim", "estimator", "supervisor", "compensator", "recorder"];
        let each: Vec<f64> = processes.iter().map(|p| cpu[p].as_f64().unwrap_or(-1.0)).collect();
        assert!(each.iter().all(|&x| x > 0.0), "pipeline.{wait}.{load}.cpu_us_per_sample: {cpu:#}");
        let total = cpu["total"].as_f64().unwrap_or(-1.0);
        assert!((total - each.iter().sum::<f64>()).abs() <= 5e-3, "{cpu:#}");
        assert_percentiles(
            &run["machine_timer_lateness_us"],
            1,
            &format!("pipeline.{wait}.{load}.machine_timer_lateness_us"),
        );
        if load != "afap" {
            // 0.05 s at 1 kHz: the first 50 samples are the warm-up.
            assert_percentiles(
                &paths["raw_to_nav_steady"],
                samples - 50,
                &format!("pipeline.{wait}.{load}.raw_to_nav_steady"),
            );
            assert!(paths["raw_to_nav_steady"]["count"].as_u64() <= Some(samples - 50), "{paths:#}");
        }
    }
    assert!(report["throughput"]["max_zero_loss_samples_per_s"].is_number());
    assert!(report["throughput"]["open_loop"].as_array().is_some_and(|a| !a.is_empty()));
    assert!(report["comparison"]["iceoryx2_vs_uds"]["blocking"]["uds_over_iceoryx2"].is_number());
    let targets = report["targets"].as_array().expect("targets is a list");
    assert!(targets.len() >= 4, "{targets:#?}");
    assert!(targets.iter().all(|t| t["met"].is_boolean() && t["measured"].is_number() && t["bound"].is_number()));

    let svg = std::fs::read_to_string(&svg_path).expect("latency.svg written");
    assert!(svg.contains("<svg") && svg.contains("raw → nav"), "not the expected picture");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `value` is a percentile object with at least `min_count` samples.
fn assert_percentiles(value: &Value, min_count: u64, what: &str) {
    for key in ["p50", "p90", "p99", "p999", "max"] {
        assert!(value[key].is_number(), "{what}.{key} missing: {value}");
    }
    let count = value["count"].as_u64().unwrap_or(0);
    assert!(count >= min_count, "{what}.count = {count}, expected at least {min_count}");
}

/// Runs `cmd` under the hard cap `cap` ([`runtime::capped`]); returns (success, stderr).
fn run_capped(mut cmd: Command, cap: Duration) -> (bool, String) {
    let run = runtime::capped::run_capped(&mut cmd, cap, Duration::from_secs(15)).expect("start selforg-bench");
    let text = String::from_utf8_lossy(&run.output.stderr).to_string();
    if run.exceeded {
        return (false, format!("stopped after the hard cap of {cap:?}\n{text}"));
    }
    (run.output.status.success(), text)
}
