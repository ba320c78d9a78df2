//! Shared test helpers: unique prefixes, the leftover check, and capped child processes.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// Hard cap on anything a test waits for (a child's line, a child's exit, a message): a hang detector, not a
/// speed limit. The stress test's publisher takes ~15 s alone on 2 vCPUs and 40–60 s beside the rest of the suite
/// (or a parallel build), so the cap leaves it room.
pub const CAP: Duration = Duration::from_secs(180);

/// A prefix no other test (in this or any concurrent run) uses: pid, counter, clock, tag.
pub fn unique_prefix(tag: &str) -> String {
    static COUNTER: AtomicU32 = AtomicU32::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let micros = (protocol::monotonic_ns() / 1_000) % 1_000_000;
    let prefix = format!("t{}-{n}-{micros}-{tag}", std::process::id());
    protocol::validate_prefix(&prefix).expect("test prefixes are valid");
    prefix
}

/// Panics if `prefix` still has files in /dev/shm or /tmp/iceoryx2 (other than the by-design
/// global_mgmt node counter). Then removes that counter too, so test runs do not pile up files
/// in /dev/shm.
pub fn assert_no_leftovers(prefix: &str) {
    let left = protocol::shm_entries_for_prefix(prefix);
    assert!(left.is_empty(), "prefix {prefix} left files behind: {left:#?}");
    assert!(protocol::release_prefix(prefix).unwrap(), "prefix {prefix} had no node counter to release");
    assert!(!global_mgmt_exists(prefix), "prefix {prefix} still has its node counter");
}

fn global_mgmt_exists(prefix: &str) -> bool {
    std::fs::read_dir("/dev/shm").unwrap().flatten().any(|e| {
        let name = e.file_name().to_string_lossy().into_owned();
        name.starts_with(&format!("{prefix}_")) && name.ends_with(".global_mgmt")
    })
}

/// A child process of the `selforg-bus-probe` test tool (or of the `selforg-bus` tool), killed when
/// dropped, with its stdout lines delivered through a channel so that reading never blocks past [`CAP`].
pub struct Probe {
    child: Child,
    lines: mpsc::Receiver<String>,
}

impl Probe {
    /// Starts `selforg-bus-probe <args>` (a probe role).
    pub fn spawn(args: &[&str]) -> Probe {
        Probe::start(env!("CARGO_BIN_EXE_selforg-bus-probe"), args)
    }

    /// Starts `selforg-bus <args>` (the tool: `cleanup`, `entries`, `release`).
    pub fn tool(args: &[&str]) -> Probe {
        Probe::start(env!("CARGO_BIN_EXE_selforg-bus"), args)
    }

    fn start(exe: &str, args: &[&str]) -> Probe {
        let mut child = Command::new(exe)
            .args(args)
            .env("IOX2_LOG_LEVEL", "error")
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap_or_else(|e| panic!("spawn {exe}: {e}"));
        let stdout = child.stdout.take().expect("piped stdout");
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Probe { child, lines }
    }

    pub fn pid(&self) -> i32 {
        self.child.id() as i32
    }

    /// The next line of stdout; panics after [`CAP`] or when stdout closed.
    pub fn line(&self) -> String {
        self.lines.recv_timeout(CAP).unwrap_or_else(|e| panic!("no line from the probe within {CAP:?}: {e}"))
    }

    /// Waits for the child to print `ready`.
    pub fn wait_ready(&self) {
        assert_eq!(self.line(), "ready");
    }

    /// Sends `signal` to the child.
    pub fn signal(&self, signal: i32) {
        // SAFETY: kill(2) with a pid we own and a valid signal number.
        let rc = unsafe { libc::kill(self.pid(), signal) };
        assert_eq!(rc, 0, "kill({}, {signal}) failed", self.pid());
    }

    /// Whether the child has exited (the status stays available to [`Probe::wait_exit`]).
    pub fn has_exited(&mut self) -> bool {
        self.child.try_wait().expect("try_wait").is_some()
    }

    /// Waits for the child to exit; kills it and panics after [`CAP`].
    pub fn wait_exit(&mut self) -> ExitStatus {
        let start = Instant::now();
        loop {
            if let Some(status) = self.child.try_wait().expect("try_wait") {
                return status;
            }
            if start.elapsed() > CAP {
                let _ = self.child.kill();
                panic!("the probe did not exit within {CAP:?}");
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

impl Drop for Probe {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}
