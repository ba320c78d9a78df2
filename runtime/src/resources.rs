//! What a process has used of the machine, for its `DIR/stats/NAME.json`, and whether another one runs.

/// The process's peak resident set size so far [KiB] (`getrusage(RUSAGE_SELF).ru_maxrss`, which
/// Linux reports in KiB); 0 if the call fails.
pub fn max_rss_kib() -> u64 {
    // SAFETY: getrusage writes into the zeroed struct we pass; RUSAGE_SELF is valid.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let rc = unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) };
    if rc == 0 { u64::try_from(usage.ru_maxrss).unwrap_or(0) } else { 0 }
}

/// Whether process `pid` is running: it exists and is not a zombie waiting for its parent to reap it
/// (`/proc/PID/stat`'s state, the field after the last `)`; a process name may contain `)`). One small read.
pub fn running(pid: u32) -> bool {
    std::fs::read(format!("/proc/{pid}/stat")).ok().is_some_and(|stat| {
        stat.iter()
            .rposition(|&b| b == b')')
            .and_then(|close| stat.get(close + 2))
            .is_some_and(|&state| state != b'Z' && state != b'X')
    })
}

#[cfg(test)]
mod tests {
    /// A running process is running; one that exited is not, already while it is a zombie nobody reaped.
    #[test]
    fn running_by_proc_stat() {
        use std::time::{Duration, Instant};
        assert!(super::running(std::process::id()));
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let deadline = Instant::now() + Duration::from_secs(10);
        while super::running(child.id()) {
            assert!(Instant::now() < deadline, "the exited child still counts as running");
            std::thread::sleep(Duration::from_millis(5));
        }
        let pid = child.id();
        child.wait().unwrap();
        assert!(!super::running(pid));
    }

    /// A running test process has touched at least a megabyte and less than the machine.
    #[test]
    fn max_rss_is_plausible() {
        let kib = super::max_rss_kib();
        assert!((1024..64 * 1024 * 1024).contains(&kib), "{kib} KiB");
    }
}
