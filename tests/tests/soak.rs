//! Soak: the whole pipeline through `launch.sh` over 2.4 million samples (the default scenario at
//! 100 Hz, shortened to 24 000 s with 20-minute cycles; about 15 s on the 2-CPU machine, capped at 5
//! minutes). Long enough for iceoryx2's lost wake-up (`protocol/src/waiter.rs`) to have stalled the
//! pipeline before the waiter guarded against it, and for any memory that grows with the run to show.
//!
//! Expected: the run completes with zero loss; no interval tick of any process found a sample waiting
//! without a wake-up (`tick_found_data` 0 in every `stats/NAME.json`); every latency histogram counts
//! exactly what crossed its hop (samples, estimates, commands) once the processes have stopped; the
//! histograms the recorder's summary can rely on (those saved before the run's last sample or estimate)
//! count the same in `summary.json`; each process's peak memory stays ≤ 100 MB; and the loop closed (every
//! cycle solved, no loop warning): fast and lossless is not enough.

use std::time::Duration;
use tests::*;

const CAP: Duration = Duration::from_secs(300);

/// Peak resident memory allowed to any process [KiB] (≤ 100 MB at any run length).
const MAX_RSS_KIB: u64 = 100 * 1024;

const PROCESSES: [&str; 5] = ["sensor-sim", "estimator", "compensator", "supervisor", "recorder"];

fn soak_scenario(dir: &std::path::Path) -> std::path::PathBuf {
    let text = std::fs::read_to_string(scenario("default.toml")).unwrap();
    let mut out = String::new();
    for line in text.lines() {
        let key = line.split('=').next().unwrap_or("").trim();
        out.push_str(match key {
            "duration_s" => "duration_s = 24000.0",
            "rate_hz" => "rate_hz = 100.0",
            "cycle_s" => "cycle_s = 1200.0",
            // The gyro step inside the shortened run (cycle 10), so the soak also switches modes.
            "at_s" => "at_s = 12000.0",
            _ => line,
        });
        out.push('\n');
    }
    write_scenario(dir, "soak.toml", &out)
}

#[test]
fn millions_of_samples_without_a_lost_wake_up_in_bounded_memory() {
    let run = Run::new("soak");
    std::fs::create_dir_all(&run.dir).unwrap();
    let scenario_path = soak_scenario(&run.dir);
    let parsed = scenario::Scenario::from_file(&scenario_path).unwrap();
    let (samples, cycles) = (parsed.sample_count(), parsed.cycle_count());
    assert_eq!((samples, cycles), (2_400_000, 20));
    let out = run.launch(&scenario_path, &[], CAP);
    assert!(out.status.success(), "launch.sh failed: {}\n{}", String::from_utf8_lossy(&out.stderr), run.logs());

    let s = run.summary();
    assert_eq!(s["complete"], true, "{}", run.logs());
    assert_eq!(s["samples"]["nav"].as_u64(), Some(samples));
    assert_eq!(s["samples"]["lost"].as_u64(), Some(0));
    assert_eq!(s["cycles"].as_array().unwrap().len() as u64, cycles);
    run.assert_loop_closed(cycles);

    for name in PROCESSES {
        let path = run.dir.join("stats").join(format!("{name}.json"));
        let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let stats: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(stats["tick_found_data"].as_u64(), Some(0), "{name}: a tick found data waiting: {text}");
        let rss = stats["max_rss_kib"].as_u64().unwrap_or_else(|| panic!("{name}: no max_rss_kib: {text}"));
        assert!(rss > 0 && rss <= MAX_RSS_KIB, "{name}: max RSS {rss} KiB");
    }

    // Every hop's file, after every process stopped with its final save.
    let hops: [(&str, u64); 9] = [
        ("raw_to_nav", samples),
        ("raw_to_recorder", samples),
        ("nav_to_recorder", samples),
        ("raw_to_estimator", samples),
        ("raw_to_compensator", samples),
        ("estimate_to_compensator", cycles),
        ("estimate_to_supervisor", cycles),
        ("mode_to_estimator", cycles),
        ("raw_to_nav_intended", samples),
    ];
    for (hop, expected) in hops {
        let path = run.dir.join("latency").join(format!("{hop}.hdr"));
        let Some(histogram) = runtime::LatencyHistogram::load(&path).unwrap() else {
            // The recorder may keep a hop in its summary only.
            assert!(s["latency_us"].get(hop).is_some(), "{hop}: neither a file nor in the summary");
            continue;
        };
        assert_eq!(histogram.count(), expected, "{}: count", path.display());
    }
    // What the summary, written as soon as the recorder has everything, can count in full: the hops whose
    // histograms are saved before the run's last nav sample or last estimate is published.
    for hop in ["raw_to_nav", "raw_to_recorder", "nav_to_recorder", "raw_to_estimator", "raw_to_compensator"] {
        assert_eq!(s["latency_us"][hop]["count"].as_u64(), Some(samples), "summary latency_us.{hop}");
    }
    let left = run.leftovers();
    assert!(left.is_empty(), "shared memory left for prefix {}: {left:?}", run.prefix);
}
