//! The recorder's own resource use, from `getrusage(RUSAGE_SELF)`: peak memory and CPU time, written into
//! `DIR/stats/recorder.json` at exit ([`RecorderStats`]).

use serde::Serialize;

/// Peak resident memory and CPU time of this process so far.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Usage {
    /// Largest resident set size \[KiB\] (`ru_maxrss`).
    pub max_rss_kib: u64,
    /// CPU time in user mode \[s\].
    pub cpu_user_s: f64,
    /// CPU time in the kernel \[s\].
    pub cpu_system_s: f64,
}

impl Usage {
    /// This process's usage now.
    pub fn now() -> Usage {
        // SAFETY: getrusage only writes into the zeroed struct it is given.
        let mut u: libc::rusage = unsafe { std::mem::zeroed() };
        let rc = unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) };
        if rc != 0 {
            return Usage { max_rss_kib: 0, cpu_user_s: f64::NAN, cpu_system_s: f64::NAN };
        }
        let s = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
        Usage { max_rss_kib: u.ru_maxrss.max(0) as u64, cpu_user_s: s(u.ru_utime), cpu_system_s: s(u.ru_stime) }
    }

    /// User + system CPU time \[s\].
    pub fn cpu_s(&self) -> f64 {
        self.cpu_user_s + self.cpu_system_s
    }
}

/// `DIR/stats/recorder.json`, written when the recorder ends.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecorderStats {
    /// Peak resident memory of the recorder process \[KiB\].
    pub max_rss_kib: u64,
    /// CPU time of the recorder process, user + system \[s\].
    pub cpu_s: f64,
    /// `cpu_s` per nav sample received by this start \[ns\] (`null` without samples).
    pub cpu_ns_per_sample: Option<f64>,
    /// Nav samples received by this start (duplicates included).
    pub nav_received: u64,
    /// Rows this start wrote to the nav record.
    pub nav_rows_written: u64,
    /// The nav record file of this start (`null` with `[record] nav = "none"`).
    pub nav_record: Option<String>,
    /// Rows this start wrote to the raw record (0 without `[record] raw = "all"`).
    pub raw_rows_written: u64,
    /// The raw record file of this start (`null` without `[record] raw = "all"`).
    pub raw_record: Option<String>,
    /// Interval ticks that found a sample waiting without a wake-up (`protocol::Bus::tick_found_data`; 0 in a
    /// fault-free run).
    pub tick_found_data: u64,
    /// Ranges held by the raw and nav sequence sets at the end (1 each for a run without gaps).
    pub seq_ranges_raw: usize,
    /// See `seq_ranges_raw`.
    pub seq_ranges_nav: usize,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn usage_is_measured() {
        let u = Usage::now();
        assert!(u.max_rss_kib > 100, "{u:?}");
        assert!(u.cpu_s() >= 0.0);
    }
}
