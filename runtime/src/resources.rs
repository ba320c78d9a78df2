//! What a process has used of the machine, for its `DIR/stats/NAME.json`.

/// The process's peak resident set size so far [KiB] (`getrusage(RUSAGE_SELF).ru_maxrss`, which
/// Linux reports in KiB); 0 if the call fails.
pub fn max_rss_kib() -> u64 {
    // SAFETY: getrusage writes into the zeroed struct we pass; RUSAGE_SELF is valid.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let rc = unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) };
    if rc == 0 { u64::try_from(usage.ru_maxrss).unwrap_or(0) } else { 0 }
}

#[cfg(test)]
mod tests {
    /// A running test process has touched at least a megabyte and less than the machine.
    #[test]
    fn max_rss_is_plausible() {
        let kib = super::max_rss_kib();
        assert!((1024..64 * 1024 * 1024).contains(&kib), "{kib} KiB");
    }
}
