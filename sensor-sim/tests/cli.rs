//! The `sensor-sim` binary: `check` and `dump`, their output and their exit codes.

use std::path::PathBuf;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sensor-sim"))
}

fn scenario(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios").join(name)
}

/// A fresh directory for one test, removed first if a previous run left it.
fn temp_dir(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sensor-sim-cli-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn check_accepts_a_shipped_scenario() {
    let out = bin().args(["check", "--scenario"]).arg(scenario("default.toml")).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert!(stdout.contains("ok: 86400 samples"), "{stdout}");
    assert!(stdout.contains("24 cycles of 3600 s"), "{stdout}");
}

#[test]
fn check_rejects_an_unknown_key_with_one_line_and_exit_code_2() {
    let dir = temp_dir("unknown-key");
    let text = std::fs::read_to_string(scenario("short.toml")).unwrap().replace("duration_s =", "durration_s =");
    let file = dir.join("x.toml");
    std::fs::write(&file, text).unwrap();
    let out = bin().args(["check", "--scenario"]).arg(&file).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    let expected = format!("{}:5:1: unknown key 'durration_s' in [run] (expected duration_s, rate_hz", file.display());
    assert!(stderr.contains(&expected), "{stderr}");
}

#[test]
fn check_of_a_missing_file_fails_with_exit_code_2() {
    let out = bin().args(["check", "--scenario", "/nonexistent/s.toml"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/s.toml: cannot read scenario"));
}

#[test]
fn dump_writes_one_row_per_sample_and_resumes() {
    let dir = temp_dir("dump");
    let csv = dir.join("short.csv");
    let out = bin().args(["dump", "--scenario"]).arg(scenario("short.toml")).arg("--out").arg(&csv).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 7201);
    assert!(lines[0].starts_with("seq,t_s,ins_velocity_mps"), "{}", lines[0]);
    assert!(lines[1].starts_with("0,0.0,"), "{}", lines[1]);
    assert!(lines[7200].starts_with("7199,7199.0,"), "{}", lines[7200]);

    let tail = dir.join("tail.csv");
    let out = bin()
        .args(["dump", "--start-seq", "7000", "--scenario"])
        .arg(scenario("short.toml"))
        .arg("--out")
        .arg(&tail)
        .output()
        .unwrap();
    assert!(out.status.success());
    let tail_text = std::fs::read_to_string(&tail).unwrap();
    let tail_lines: Vec<&str> = tail_text.lines().collect();
    assert_eq!(tail_lines.len(), 201);
    assert_eq!(tail_lines[1..], lines[7001..], "a dump resumed at 7000 must equal the tail of the full dump");
    let _ = std::fs::remove_dir_all(&dir);
}
