//! Faults of the launcher and of its environment, with the real binaries: a SIGKILLed launcher takes its
//! processes with it and its stale pid files do not block `--resume`; a full file system and a removed run
//! directory end the run with one final line naming the cause, no process left and nothing in shared memory.

use scenario::RunKey;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};
use tests::*;

fn wait_for(what: &str, cap: Duration, mut ready: impl FnMut() -> bool) {
    let start = Instant::now();
    while !ready() {
        assert!(start.elapsed() < cap, "{what} within {cap:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The default day paced at 2 400 samples/s (light on a loaded machine): 36 s, so a fault lands mid-run.
fn paced_day(run: &Run) -> PathBuf {
    let text = scenario_with_run("default.toml", &[(RunKey::Speed, 2400.0)]);
    write_scenario(&run.dir, "paced.toml", &text)
}

/// `launch.sh` started without waiting (stdout and stderr captured); launch.sh execs the launcher, so the
/// child's pid is the launcher's.
fn spawn_launch(run: &Run, scenario: &Path, out: &Path, extra: &[&str]) -> Child {
    bin_dir();
    let mut cmd = Command::new(root().join("launch.sh"));
    cmd.args(["--no-build", "--scenario"]).arg(scenario).arg("--out").arg(out).args(["--prefix", &run.prefix]);
    cmd.args(extra).env("SELFORG_BIN_DIR", bin_dir()).stdout(Stdio::piped()).stderr(Stdio::piped());
    cmd.spawn().expect("launch.sh")
}

/// The pids in `out/pids`, once all five processes have one.
fn five_pids(out: &Path) -> Vec<u32> {
    let mut pids = Vec::new();
    wait_for("five pid files", Duration::from_secs(30), || {
        pids = std::fs::read_dir(out.join("pids"))
            .map(|d| d.flatten().filter_map(|e| std::fs::read_to_string(e.path()).ok()?.trim().parse().ok()).collect())
            .unwrap_or_default();
        pids.len() == 5
    });
    pids
}

fn all_gone(pids: &[u32]) -> bool {
    pids.iter().all(|p| !runtime::resources::running(*p))
}

/// The launcher's final lines (the one with the run directory and the shared-memory count).
fn final_lines(stderr: &str) -> Vec<&str> {
    stderr.lines().filter(|l| l.contains("run directory") && l.contains("shared-memory entries left")).collect()
}

/// The launcher's output once it exits; past `cap` it gets SIGINT and the test fails with what it said.
fn wait_capped(child: Child, cap: Duration, run: &Run) -> Output {
    let start = Instant::now();
    let mut child = child;
    while child.try_wait().expect("try_wait").is_none() {
        if start.elapsed() > cap {
            unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
            let output = child.wait_with_output().expect("output");
            panic!(
                "the launcher did not exit within {cap:?}: {}\n{}",
                String::from_utf8_lossy(&output.stderr),
                run.logs()
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    child.wait_with_output().expect("output")
}

/// SIGKILL of the launcher mid-run: every process gets SIGTERM from the kernel and ends within seconds (the
/// recorder writes the summary of the incomplete run); the pid files left behind are recognized as stale by
/// `--resume`, which removes them with a line each and runs.
#[test]
fn a_sigkilled_launcher_takes_its_processes_and_leaves_only_stale_pid_files() {
    let run = Run::new("sigkill_launcher");
    let scenario = paced_day(&run);
    let out = run.dir.join("out");
    let mut launcher = spawn_launch(&run, &scenario, &out, &[]);
    let pids = five_pids(&out);
    wait_for("sensor-sim publishing", Duration::from_secs(30), || out.join("status/sensor-sim.json").exists());
    launcher.kill().expect("SIGKILL the launcher");
    launcher.wait().unwrap();
    let killed = Instant::now();
    wait_for("every process gone after the launcher's SIGKILL", Duration::from_secs(15), || all_gone(&pids));
    eprintln!("all five processes gone {:?} after the launcher's SIGKILL", killed.elapsed());
    let summary = records::read_summary(&out).unwrap_or_else(|e| panic!("{e}\n{}", run.logs()));
    assert!(!summary.complete, "the summary of an incomplete run");
    assert_eq!(std::fs::read_dir(out.join("pids")).unwrap().count(), 5, "the killed launcher's pid files stay");

    let resumed = wait_capped(spawn_launch(&run, &scenario, &out, &["--resume"]), Duration::from_secs(120), &run);
    let err = String::from_utf8_lossy(&resumed.stderr);
    assert_eq!(resumed.status.code(), Some(0), "{err}");
    assert_eq!(err.matches("removed the stale pid file").count(), 5, "{err}");
    assert_eq!(final_lines(&err).len(), 1, "{err}");
    run.assert_no_leftovers();
}

/// A tmpfs of `size` mounted at `at` for one test, unmounted on drop.
struct SmallFileSystem {
    at: PathBuf,
}

impl SmallFileSystem {
    fn mount(at: &Path, size: &str) -> SmallFileSystem {
        std::fs::create_dir_all(at).unwrap();
        let status = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(at)
            .status()
            .expect("run mount");
        assert!(status.success(), "mount a {size} tmpfs at {} (the test needs root)", at.display());
        SmallFileSystem { at: at.to_path_buf() }
    }
}

impl Drop for SmallFileSystem {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.at).status();
    }
}

/// The run directory on a 3 MB file system and a 1 kHz day (about 12 MB of nav record an hour): the recorder
/// fails on its record, the launcher's own files fail too; the run ends with one final line that names the full
/// file system, exit code 1, no process left (the pids seen while it ran), nothing in shared memory.
#[test]
fn a_full_file_system_ends_the_run_with_one_line_naming_it() {
    let run = Run::new("full_disk");
    let text = scenario_with_run("default.toml", &[(RunKey::RateHz, 1000.0)]);
    let scenario = write_scenario(&run.dir, "fast.toml", &text);
    let small = SmallFileSystem::mount(&run.dir.join("small"), "3m");
    let out = small.at.join("out");
    let launcher = spawn_launch(&run, &scenario, &out, &[]);
    let mut seen = Vec::new();
    let output = {
        let start = Instant::now();
        let mut launcher = launcher;
        while launcher.try_wait().unwrap().is_none() {
            assert!(start.elapsed() < Duration::from_secs(120), "the launcher did not end the run");
            for p in std::fs::read_dir(out.join("pids")).into_iter().flatten().flatten() {
                if let Some(pid) = std::fs::read_to_string(p.path()).ok().and_then(|t| t.trim().parse::<u32>().ok())
                    && !seen.contains(&pid)
                {
                    seen.push(pid);
                }
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        launcher.wait_with_output().unwrap()
    };
    let err = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{err}");
    let finals = final_lines(&err);
    assert_eq!(finals.len(), 1, "{err}");
    assert!(finals[0].contains(&format!("the file system of {} is full", out.display())), "{err}");
    assert!(!seen.is_empty(), "pids seen while the run lasted");
    wait_for("no process left", Duration::from_secs(5), || all_gone(&seen));
    run.assert_no_leftovers();
}

/// The run directory removed mid-run: the processes fail on their files, the launcher cannot start them again
/// and stops the rest; one final line names the removed directory, no process is left.
#[test]
fn a_removed_run_directory_ends_the_run_with_one_line_naming_it() {
    let run = Run::new("removed_dir");
    let scenario = paced_day(&run);
    let out = run.dir.join("out");
    let launcher = spawn_launch(&run, &scenario, &out, &[]);
    let pids = five_pids(&out);
    wait_for("sensor-sim publishing", Duration::from_secs(30), || out.join("status/sensor-sim.json").exists());
    std::fs::remove_dir_all(&out).expect("remove the run directory");
    let output = wait_capped(launcher, Duration::from_secs(60), &run);
    let err = String::from_utf8_lossy(&output.stderr);
    let finals = final_lines(&err);
    assert_eq!(finals.len(), 1, "{err}");
    assert!(finals[0].contains(&format!("the run directory {} was removed", out.display())), "{err}");
    assert_ne!(output.status.code(), Some(0), "{err}");
    wait_for("no process left", Duration::from_secs(5), || all_gone(&pids));
    run.assert_no_leftovers();
}

/// `/dev/shm` too small for the run (a 256 KiB tmpfs over it in a mount namespace of the run's own, so no
/// other test sees it): the processes die of SIGBUS on their shared memory; once sensor-sim is down for good
/// (its restarts used up) the launcher stops the run, and its one final line names `/dev/shm`; no process is
/// left.
#[test]
fn a_full_dev_shm_ends_the_run_with_one_line_naming_it() {
    let run = Run::new("full_shm");
    bin_dir();
    let script = format!(
        "mount -t tmpfs -o size=256k tmpfs /dev/shm && exec '{}' --no-build --scenario '{}' --out '{}' --prefix {}",
        root().join("launch.sh").display(),
        scenario("short.toml").display(),
        run.dir.join("out").display(),
        run.prefix
    );
    let mut cmd = Command::new("unshare");
    cmd.args(["-m", "sh", "-c", &script]).env("SELFORG_BIN_DIR", bin_dir());
    let output = run_capped(cmd, Duration::from_secs(120));
    let err = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{err}");
    let finals = final_lines(&err);
    assert_eq!(finals.len(), 1, "{err}");
    assert!(finals[0].contains("processes were killed by SIGBUS: /dev/shm"), "{err}");
    let left = std::fs::read_dir(run.dir.join("out/pids")).map(|d| d.count()).unwrap_or(0);
    assert_eq!(left, 0, "pid files of processes still running: {err}");
}

/// A paced run stopped by SIGINT and continued with `--resume` on the same run directory: the records and
/// the summary cover both parts — every cycle's estimate, and nav for the whole run but the few samples
/// published in the moment of the stop (the source resumes after its checkpoint, which is past them).
#[test]
fn a_resumed_run_keeps_the_records_of_its_first_part() {
    let run = Run::new("resume_keeps");
    let scenario = paced_day(&run);
    let out = run.dir.join("out");
    let launcher = spawn_launch(&run, &scenario, &out, &[]);
    wait_for("sensor-sim publishing", Duration::from_secs(30), || out.join("status/sensor-sim.json").exists());
    std::thread::sleep(Duration::from_secs(8));
    unsafe { libc::kill(launcher.id() as i32, libc::SIGINT) };
    let first = wait_capped(launcher, Duration::from_secs(60), &run);
    assert_eq!(first.status.code(), Some(130), "{}", String::from_utf8_lossy(&first.stderr));
    let stopped = records::read_summary(&out).expect("the summary of the stopped run");
    assert!(!stopped.complete && stopped.samples.nav > 1000, "{:?}", stopped.samples);

    let resumed = wait_capped(spawn_launch(&run, &scenario, &out, &["--resume"]), Duration::from_secs(120), &run);
    assert_eq!(resumed.status.code(), Some(0), "{}", String::from_utf8_lossy(&resumed.stderr));
    let summary = records::read_summary(&out).expect("the summary of the resumed run");
    let samples = &summary.samples;
    assert_eq!(samples.nav + samples.nav_missing, 86_400, "{samples:?}");
    assert!(samples.nav >= stopped.samples.nav, "the first part's nav rows are kept: {samples:?}");
    assert!(samples.nav_missing <= 100, "only the moment of the stop is missing: {samples:?}");
    assert_eq!(summary.cycles.len(), 24, "every cycle in the summary");
    run.assert_no_leftovers();
}
