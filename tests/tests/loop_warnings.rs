//! Runs whose estimation loop cannot close must never look like success: the real pipeline through `launch.sh`,
//! each run under its own prefix and run directory, capped at [`CAP`]. The summary's `loop_warnings` counts
//! what went wrong with the first occurrence's reason, its lines are in `warnings` (so the report's `warnings:
//! N` is not 0), the launcher prints them, and a run in which no cycle was solved exits with
//! `launcher::LOOP_NOT_CLOSED_CODE`. Each test's doc comment states the outcome it expects.

use std::path::Path;
use std::process::Output;
use std::time::Duration;
use tests::*;

const CAP: Duration = Duration::from_secs(90);

/// `short.toml` (12 cycles of 600 s) with `[run] mode` set to `mode` and the named meters dead from t = 0.
fn short_with_dead_meters(dir: &Path, name: &str, mode: &str, meters: &[&str]) -> std::path::PathBuf {
    let mut text = std::fs::read_to_string(scenario("short.toml")).unwrap();
    assert!(text.contains("mode = \"auto\""), "short.toml sets [run] mode");
    text = text.replace("mode = \"auto\"", &format!("mode = \"{mode}\""));
    for meter in meters {
        text.push_str(&format!("\n[[meter_fault]]\nmeter = \"{meter}\"\nkind = \"dead\"\nat_s = 0\n"));
    }
    write_scenario(dir, name, &text)
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// N of the report's `restarts: …; warnings: N` line.
fn reported_warnings(out: &Output) -> usize {
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout
        .lines()
        .find(|l| l.starts_with("restarts: ") && l.contains("; warnings: "))
        .unwrap_or_else(|| panic!("no warnings count: {stdout}"));
    line.rsplit("warnings: ").next().unwrap().trim().parse().unwrap_or_else(|e| panic!("{line}: {e}"))
}

/// Every meter dead from the start: no measurement ever reaches the estimator, so no cycle can be solved and
/// nothing is compensated, whether the supervisor chooses the mode or the scenario pins it to reduced. The run
/// is complete, yet it fails: exit code 3, `selforg: the loop did not close: 12 of 12 cycles without a
/// solution, compensation unchanged (first: cycle 0: no measurement was accepted in the cycle)` on stderr, the
/// summary counts 12 cycles without a solution and every decision the supervisor took on them (it answers in
/// a pinned mode too, so no cycle goes unanswered), and the report's warnings count is not 0.
#[test]
fn a_run_without_measurements_fails_and_says_why() {
    for mode in ["auto", "reduced"] {
        let run = Run::new(&format!("no_measurements_{mode}"));
        let path = short_with_dead_meters(&run.dir, "dead.toml", mode, &["velocity", "angle", "position"]);
        let out = run.launch(&path, &[], CAP);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(i32::from(launcher::LOOP_NOT_CLOSED_CODE)), "{mode}: {err}\n{}", run.logs());
        assert!(
            err.contains(
                "selforg: the loop did not close: 12 of 12 cycles without a solution, compensation unchanged (first: \
                 cycle 0: no measurement was accepted in the cycle)"
            ),
            "{mode}: {err}"
        );
        assert!(err.contains("but the loop never closed (no cycle was solved)"), "{mode}: {err}");
        let summary = run.summary();
        assert_eq!(summary["complete"], true, "{mode}: {}", run.logs());
        let w = run.loop_warnings();
        assert!(w.never_closed(), "{mode}: {w:#?}");
        assert_eq!((w.cycles, w.cycles_solved, w.without_solution.count), (12, 0, 12), "{mode}: {w:#?}");
        assert_eq!(w.unanswered.count, 0, "{mode}: the supervisor answers every estimate: {w:#?}");
        assert!(w.decided_without_solution.count >= 11, "{mode}: {w:#?}");
        assert_eq!(w.mode_refused.count, 0, "{mode}: {w:#?}");
        let warnings: Vec<&str> = summary["warnings"].as_array().unwrap().iter().filter_map(|v| v.as_str()).collect();
        assert!(warnings[0].starts_with("12 of 12 cycles without a solution"), "{mode}: {warnings:?}");
        assert!(reported_warnings(&out) >= 2, "{mode}: {}", String::from_utf8_lossy(&out.stdout));
        run.assert_no_leftovers();
    }
}

/// Only the angle meter works: the full form is solved every cycle (its prior determines what the angle meter
/// cannot), but the reduced set is unobservable with it (initial tilt and initial position enter its row as
/// one constant), so every switch to reduced the supervisor commands is refused. The run succeeds (exit 0,
/// every cycle solved), and the summary and the launcher name the refusals: count, first cycle, the command.
#[test]
fn a_refused_mode_command_is_a_loop_warning() {
    let run = Run::new("mode_refused");
    let path = short_with_dead_meters(&run.dir, "angle_only.toml", "auto", &["velocity", "position"]);
    let out = run.launch(&path, &[], CAP);
    let err = stderr(&out);
    assert!(out.status.success(), "{err}\n{}", run.logs());
    let w = run.loop_warnings();
    assert_eq!((w.cycles, w.cycles_solved), (12, 12), "{w:#?}");
    let first = w.mode_refused.first.clone().unwrap_or_else(|| panic!("no refusal: {w:#?}\n{}", run.logs()));
    assert!(w.mode_refused.count >= 1);
    assert!(
        first
            .reason
            .contains("(reduced mode: initial_velocity_mps, initial_tilt_rad, initial_position_m; decided at cycle")
            && first.reason.contains("refused: the cycle was estimated in full mode"),
        "{first:?}"
    );
    assert!(
        err.contains(&format!(
            "selforg: loop warning: {} mode commands refused by the estimator (first: cycle {}",
            w.mode_refused.count, first.cycle
        )),
        "{err}"
    );
    let estimator = std::fs::read_to_string(run.dir.join("logs/estimator.log")).unwrap();
    assert!(estimator.contains("would be unobservable"), "the estimator's log names why: {estimator}");
    assert!(reported_warnings(&out) >= 1);
    run.assert_no_leftovers();
}

/// The supervisor killed at t = 2700 s and not respawned: the estimator waits for the decision on the next
/// cycle (4), then goes on without it; cycles 4 to 10 get no answer (11, the newest, is not judged). The run
/// succeeds (every cycle solved), and the summary and the launcher count the cycles without an answer.
#[test]
fn cycles_the_supervisor_did_not_answer_are_loop_warnings() {
    let run = Run::new("unanswered");
    let out =
        run.launch(&scenario("short.toml"), &["--speed", "1200", "--no-respawn", "--kill", "supervisor@sim=2700"], CAP);
    let err = stderr(&out);
    assert!(out.status.success(), "{err}\n{}", run.logs());
    let w = run.loop_warnings();
    assert_eq!((w.cycles, w.cycles_solved), (12, 12), "{w:#?}");
    let first = w.unanswered.first.clone().unwrap_or_else(|| panic!("every cycle answered: {w:#?}\n{}", run.logs()));
    // The kill lands up to 120 simulated seconds after 2700 s, so within cycle 4 (3000 s boundary) or 5.
    assert!((4..=5).contains(&first.cycle) && w.unanswered.count == 11 - first.cycle, "{w:#?}");
    assert!(first.reason.starts_with("no mode command was decided on the estimate of this cycle"), "{first:?}");
    assert!(err.contains("selforg: loop warning: ") && err.contains("cycles the supervisor did not answer"), "{err}");
    run.assert_no_leftovers();
}
