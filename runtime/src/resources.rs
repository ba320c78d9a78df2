//! What a process has used of the machine (the one `getrusage` reader, [`Usage`]), for its
//! `DIR/stats/NAME.json`, and whether another one runs.

/// Peak resident memory and CPU time of this process so far (`getrusage(RUSAGE_SELF)`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Usage {
    /// Largest resident set size [KiB] (`ru_maxrss`, which Linux reports in KiB).
    pub max_rss_kib: u64,
    /// CPU time in user mode [s].
    pub cpu_user_s: f64,
    /// CPU time in the kernel [s].
    pub cpu_system_s: f64,
}

impl Usage {
    /// This process's usage now; if the call fails, 0 KiB and NaN seconds.
    pub fn now() -> Usage {
        // SAFETY: getrusage only writes into the zeroed struct it is given; RUSAGE_SELF is valid.
        let mut u: libc::rusage = unsafe { std::mem::zeroed() };
        let rc = unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) };
        if rc != 0 {
            return Usage { max_rss_kib: 0, cpu_user_s: f64::NAN, cpu_system_s: f64::NAN };
        }
        let s = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
        Usage {
            max_rss_kib: u64::try_from(u.ru_maxrss).unwrap_or(0),
            cpu_user_s: s(u.ru_utime),
            cpu_system_s: s(u.ru_stime),
        }
    }

    /// User + system CPU time [s].
    pub fn cpu_s(&self) -> f64 {
        self.cpu_user_s + self.cpu_system_s
    }
}

/// The process's peak resident set size so far [KiB] ([`Usage::max_rss_kib`]); 0 if the call fails.
pub fn max_rss_kib() -> u64 {
    Usage::now().max_rss_kib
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
