//! Scheduling of background threads: work that must never delay the data path.
//!
//! [`make_current_thread_low_priority`] gives a thread nice 19: it gets about 1.5 % of a contended CPU, and a
//! nice-0 thread waking on its CPU preempts it. Used for the compensator's upstream-liveness listing (0.5–0.9 ms
//! of CPU every 50 ms) and for saving latency histograms (≈ 0.5 ms each).
//!
//! Not `SCHED_IDLE`, though it looks like the better fit: a `SCHED_IDLE` thread runs only while its CPU is
//! otherwise idle, so under load it can be off the CPU for a long time while holding a lock the data path needs
//! (the allocator's, when it frees the histogram copy it was handed; stderr's): a priority inversion that
//! lasts until the CPU goes idle. Measured with the histogram saver under `SCHED_IDLE`: a 137 ms recorder stall
//! at 10 kHz that lost 99 nav samples; and the liveness thread starved in as-fast runs. A nice-19 thread holding
//! a lock gets the CPU back within a scheduling period.
//!
//! No privilege is needed to lower one's own priority.

/// Gives the calling thread (only it: Linux applies nice values per thread) the lowest normal priority, nice 19.
pub fn make_current_thread_low_priority() -> std::io::Result<()> {
    // SAFETY: gettid has no preconditions.
    let tid = unsafe { libc::gettid() };
    // SAFETY: setpriority on our own thread id; no memory is passed.
    let rc = unsafe { libc::setpriority(libc::PRIO_PROCESS, tid as libc::id_t, 19) };
    if rc == 0 { Ok(()) } else { Err(std::io::Error::last_os_error()) }
}

/// The calling thread's nice value.
pub fn current_thread_nice() -> i32 {
    // SAFETY: gettid has no preconditions; getpriority on our own thread id passes no memory.
    unsafe { libc::getpriority(libc::PRIO_PROCESS, libc::gettid() as libc::id_t) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_low_priority_thread_gets_nice_19_and_leaves_the_others_alone() {
        let before = current_thread_nice();
        let nice = std::thread::spawn(|| {
            make_current_thread_low_priority().unwrap();
            current_thread_nice()
        })
        .join()
        .unwrap();
        assert_eq!(nice, 19);
        assert_eq!(current_thread_nice(), before, "only the calling thread changes priority");
    }
}
