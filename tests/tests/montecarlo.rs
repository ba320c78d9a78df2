//! The Monte Carlo study is the pipeline, not a model of it: for several seeds, a scenario with both directions
//! of switching (`scenarios/rate_sweep.toml` at 1 Hz: full → reduced, the gyro step declared, back to reduced)
//! and the same with a dead meter, the in-process loop of `montecarlo` gives each cycle's mode, estimate
//! covariance, compensation and compensation covariance of `./launch.sh` with that seed to 1e-12 relative, and
//! the same switches and meter events as its `summary.json`. Then `selforg-montecarlo` runs a small study twice,
//! whole and as two shards merged, and the two files are equal.

use std::time::Duration;

use montecarlo::{RunRecord, StudyFile, run_loop};
use records::{ESTIMATES_JSONL, read_estimates};
use scenario::{Scenario, ScenarioEdit};
use tests::*;

const CAP: Duration = Duration::from_secs(180);

const DEAD_ANGLE_METER: &str = "\n[[meter_fault]]\nmeter = \"angle\"\nkind = \"dead\"\nat_s = 500\nuntil_s = 1500\n";

fn with_seed(text: &str, seed: u64) -> String {
    let mut edit = ScenarioEdit::new(text, "rate_sweep.toml").unwrap();
    edit.set_seed(seed).unwrap();
    edit.finish(None, "rate_sweep.toml, seed changed").unwrap().0
}

/// |a − b| ≤ 1e-12·max(|a|, |b|) (or both below 1e-300).
fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * a.abs().max(b.abs()).max(1e-300)
}

fn assert_close_all(what: &str, a: &[f64], b: &[f64]) {
    assert_eq!(a.len(), b.len(), "{what}");
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(close(*x, *y), "{what}[{i}]: pipeline {x:e}, in-process {y:e}");
    }
}

/// One seed: the pipeline's run against the in-process loop's.
fn compare(text: &str, seed: u64, name: &str) -> RunRecord {
    let text = with_seed(text, seed);
    let scenario = Scenario::from_str(&text, name).unwrap();
    let run = Run::new(&format!("mc{name}{seed}"));
    let path = write_scenario(&run.dir, "mc.toml", &text);
    let out = run.launch(&path, &[], CAP);
    assert!(out.status.success(), "seed {seed}: {}\n{}", String::from_utf8_lossy(&out.stderr), run.logs());
    let estimates = read_estimates(&run.dir.join("records").join(ESTIMATES_JSONL)).unwrap();
    let in_process = run_loop(&scenario).unwrap();
    assert_eq!(estimates.len(), in_process.cycles.len(), "seed {seed}: cycles");
    for (e, (r, _)) in estimates.iter().zip(&in_process.cycles) {
        let at = format!("seed {seed} cycle {}", e.cycle);
        assert_eq!((e.cycle, e.mode), (r.cycle, Some(r.mode)), "{at}");
        assert_close_all(&format!("{at} compensation"), &e.compensation, &r.compensation.values);
        let flat = |m: &[[f64; 8]; 8]| m.iter().flatten().copied().collect::<Vec<_>>();
        assert_close_all(
            &format!("{at} compensation covariance"),
            &flat(&e.compensation_covariance),
            &flat(&r.compensation_covariance),
        );
        if let Ok(solution) = &r.solution {
            assert_close_all(&format!("{at} covariance"), &flat(&e.covariance), &flat(&solution.covariance));
        }
    }
    let record = RunRecord::of(seed, &in_process);
    let summary = run.summary();
    let switches: Vec<(u64, String, String)> = summary["switches"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| (s["cycle"].as_u64().unwrap(), s["from"].as_str().unwrap().into(), s["to"].as_str().unwrap().into()))
        .collect();
    let mine: Vec<(u64, String, String)> =
        record.switches.iter().map(|s| (s.cycle, s.from.clone(), s.to.clone())).collect();
    assert_eq!(switches, mine, "seed {seed}: switches");
    let events: Vec<(u64, String, String)> = summary["meter_events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            (e["cycle"].as_u64().unwrap(), e["meter"].as_str().unwrap().into(), e["event"].as_str().unwrap().into())
        })
        .collect();
    let mine: Vec<(u64, String, String)> =
        record.meter_events.iter().map(|e| (e.cycle, e.meter.clone(), e.event.clone())).collect();
    assert_eq!(events, mine, "seed {seed}: meter events");
    run.assert_no_leftovers();
    record
}

#[test]
fn the_in_process_loop_is_the_pipeline() {
    let text = std::fs::read_to_string(scenario("rate_sweep.toml")).unwrap();
    for seed in [1, 2, 3] {
        let record = compare(&text, seed, "sweep");
        let directions: Vec<(&str, &str)> = record.switches.iter().map(|s| (s.from.as_str(), s.to.as_str())).collect();
        assert!(directions.contains(&("reduced", "full")) && directions.contains(&("full", "reduced")));
    }
    let with_meter = format!("{text}{DEAD_ANGLE_METER}");
    for seed in [4, 5] {
        let record = compare(&with_meter, seed, "dead");
        assert!(!record.meter_events.is_empty(), "seed {seed}: the dead meter made no event");
    }
}

#[test]
fn shards_merge_into_the_whole_study() {
    let run = Run::new("mcshards");
    let bin = bin_dir().join("selforg-montecarlo");
    let study = |out: &str, shard: Option<&str>| {
        let mut cmd = std::process::Command::new(&bin);
        cmd.arg("--scenario").arg(scenario("rate_sweep.toml")).args(["--runs", "7", "--jobs", "2", "--out"]);
        cmd.arg(run.dir.join(out));
        if let Some(shard) = shard {
            cmd.args(["--shard", shard]);
        }
        let out = cmd.output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    };
    study("whole", None);
    study("a", Some("0/2"));
    study("b", Some("1/2"));
    let out = std::process::Command::new(&bin)
        .arg("merge")
        .arg(run.dir.join("a"))
        .arg(run.dir.join("b"))
        .arg("--out")
        .arg(run.dir.join("merged"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let read = |d: &str| std::fs::read_to_string(run.dir.join(d).join("montecarlo.json")).unwrap();
    assert_eq!(read("whole"), read("merged"), "a merge of the shards is the whole study");
    let whole = StudyFile::read(&run.dir.join("whole").join("montecarlo.json")).unwrap();
    assert_eq!((whole.runs, whole.complete), (7, true));
    assert_eq!(whole.per_run.iter().map(|r| r.seed).collect::<Vec<_>>(), (1..=7).collect::<Vec<_>>());
    let overlap = std::process::Command::new(&bin)
        .arg("merge")
        .arg(run.dir.join("a"))
        .arg(run.dir.join("a"))
        .arg("--out")
        .arg(run.dir.join("bad"))
        .output()
        .unwrap();
    assert!(!overlap.status.success());
    assert!(String::from_utf8_lossy(&overlap.stderr).contains("in two of the files"));
}

/// `--sweep fault.0.step=…:log` runs the study at each value with the same seeds: each point's file is the
/// study of the scenario with that value written in, and detection grows from none to every day; a key the
/// scenario does not have is refused before any day runs (exit code 2, naming it).
#[test]
fn a_sweep_is_the_study_at_each_value() {
    let run = Run::new("mcsweep");
    let bin = bin_dir().join("selforg-montecarlo");
    let base = ["--runs", "4", "--jobs", "2", "--out"];
    let out = std::process::Command::new(&bin)
        .arg("--scenario")
        .arg(scenario("rate_sweep.toml"))
        .args(base)
        .arg(run.dir.join("sweep"))
        .args(["--sweep", "fault.0.step=1e-10:4e-7:2:log"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let sweep = montecarlo::SweepFile::read(&run.dir.join("sweep/sweep.json")).unwrap();
    let detection: Vec<f64> = sweep.points.iter().map(|p| p.figures.faults[0].detection.estimate).collect();
    assert_eq!(detection, [0.0, 1.0], "a 1e-10 rad/s step goes unseen, a 4e-7 one is seen every day");
    let svg = std::fs::read_to_string(run.dir.join("sweep/montecarlo.svg")).unwrap();
    for text in ["detection probability", "time to detect", "false switches per 1000 h", "fault.0.step"] {
        assert!(svg.contains(text), "montecarlo.svg has no '{text}'");
    }

    let mut edit =
        scenario::ScenarioEdit::new(&std::fs::read_to_string(scenario("rate_sweep.toml")).unwrap(), "s").unwrap();
    edit.set_number("fault.0.step", 4e-7).unwrap();
    let single = write_scenario(&run.dir, "step.toml", &edit.text(None).unwrap());
    let out = std::process::Command::new(&bin)
        .arg("--scenario")
        .arg(&single)
        .args(base)
        .arg(run.dir.join("one"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let one = StudyFile::read(&run.dir.join("one/montecarlo.json")).unwrap();
    let point = StudyFile::read(&run.dir.join("sweep/point-1/montecarlo.json")).unwrap();
    assert_eq!(point.per_run, one.per_run, "the point is the study of the scenario with its value");

    let bad = std::process::Command::new(&bin)
        .arg("--scenario")
        .arg(scenario("rate_sweep.toml"))
        .args(base)
        .arg(run.dir.join("bad"))
        .args(["--sweep", "fault.0.stepp=1:2:2"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("fault.0.stepp"), "{}", String::from_utf8_lossy(&bad.stderr));
    assert!(!run.dir.join("bad/point-0").exists(), "nothing ran");
}
