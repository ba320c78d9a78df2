//! A child program run under a hard wall-clock cap, as the tests and the benchmarks run the real binaries: in
//! its own process group with its output captured; at the cap the group gets SIGINT (so `launch.sh` stops its
//! processes cleanly), and SIGKILL once a grace period later if it is still there.

use std::io::Read;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// How often [`run_capped`] looks whether the child has ended.
const POLL: Duration = Duration::from_millis(20);

/// What [`run_capped`] saw.
#[derive(Debug)]
pub struct Capped {
    /// The child's exit status and its captured stdout and stderr.
    pub output: Output,
    /// Wall time from the start to the child's end.
    pub elapsed: Duration,
    /// Whether the cap was reached: the group got SIGINT (and SIGKILL `grace` later, and once more when the
    /// child had ended, for what it left behind in its group).
    pub exceeded: bool,
}

/// Runs `cmd` (stdin null, stdout and stderr captured, drained while it runs so a chatty child never blocks on
/// a full pipe) in a process group of its own, capped at `cap` (see the module docs). Fails only when it cannot
/// be started or waited for.
pub fn run_capped(cmd: &mut Command, cap: Duration, grace: Duration) -> std::io::Result<Capped> {
    use std::os::unix::process::CommandExt;
    cmd.process_group(0).stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped());
    let mut child = cmd.spawn()?;
    let group = -(child.id() as i32);
    let drain = |pipe: Option<Box<dyn Read + Send>>| {
        std::thread::spawn(move || {
            let mut bytes = Vec::new();
            if let Some(mut pipe) = pipe {
                let _ = pipe.read_to_end(&mut bytes);
            }
            bytes
        })
    };
    let stdout = drain(child.stdout.take().map(|p| Box::new(p) as Box<dyn Read + Send>));
    let stderr = drain(child.stderr.take().map(|p| Box::new(p) as Box<dyn Read + Send>));
    let started = Instant::now();
    let mut signalled: Option<Duration> = None;
    let status = loop {
        if let Some(status) = child.try_wait()? {
            break status;
        }
        let elapsed = started.elapsed();
        match signalled {
            None if elapsed > cap => {
                // SAFETY: signalling the process group of our own child.
                unsafe { libc::kill(group, libc::SIGINT) };
                signalled = Some(elapsed);
            }
            Some(at) if elapsed > at + grace => {
                // SAFETY: as above.
                unsafe { libc::kill(group, libc::SIGKILL) };
            }
            _ => {}
        }
        std::thread::sleep(POLL);
    };
    let elapsed = started.elapsed();
    if signalled.is_some() {
        // SAFETY: as above; whatever the child left in its group goes too.
        unsafe { libc::kill(group, libc::SIGKILL) };
    }
    let output =
        Output { status, stdout: stdout.join().unwrap_or_default(), stderr: stderr.join().unwrap_or_default() };
    Ok(Capped { output, elapsed, exceeded: signalled.is_some() })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A quick child's output and status come back; a child that outlives its cap is stopped by the SIGINT.
    #[test]
    fn captures_and_caps() {
        let run = run_capped(
            Command::new("sh").args(["-c", "echo out; echo err >&2; exit 3"]),
            Duration::from_secs(10),
            Duration::from_secs(1),
        )
        .unwrap();
        assert_eq!((run.output.status.code(), run.exceeded), (Some(3), false));
        assert_eq!((run.output.stdout.as_slice(), run.output.stderr.as_slice()), (&b"out\n"[..], &b"err\n"[..]));

        let run =
            run_capped(Command::new("sleep").arg("30"), Duration::from_millis(200), Duration::from_secs(5)).unwrap();
        assert!(run.exceeded && !run.output.status.success());
    }
}
