//! Scheduling of background threads: work that must never delay the data path.
//!
//! - [`make_current_thread_background`]: Linux's `SCHED_IDLE` policy runs a thread only when its CPU has nothing
//!   else to run, and any normal thread that wakes up on that CPU preempts it at once: for housekeeping without
//!   a deadline of its own (saving latency histograms, ≈ 0.5 ms each).
//! - [`make_current_thread_low_priority`]: nice 19, for background work that must keep running under full load
//!   (listing the iceoryx2 nodes every 50 ms to notice a dead upstream process, 0.5–0.9 ms of CPU on the 2-vCPU
//!   VM): `SCHED_IDLE` could starve it for as long as the CPUs stay busy.
//!
//! No privilege is needed to lower one's own priority.

/// Puts the calling thread (only it: Linux applies the policy per thread) under `SCHED_IDLE`.
pub fn make_current_thread_background() -> std::io::Result<()> {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: pid 0 names the calling thread; `param` is a valid sched_param for SCHED_IDLE (priority 0).
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) };
    if rc == 0 { Ok(()) } else { Err(std::io::Error::last_os_error()) }
}

/// Gives the calling thread (only it: Linux applies nice values per thread) the lowest normal priority, nice 19.
///
/// For background work that must still run under full load (a `SCHED_IDLE` thread can starve while the CPUs
/// are busy, as in an as-fast-as-possible run): a nice-19 thread gets about 1.5 % of a contended CPU, and a
/// nice-0 thread waking on its CPU preempts it.
pub fn make_current_thread_low_priority() -> std::io::Result<()> {
    // SAFETY: gettid has no preconditions.
    let tid = unsafe { libc::gettid() };
    // SAFETY: setpriority on our own thread id; no memory is passed.
    let rc = unsafe { libc::setpriority(libc::PRIO_PROCESS, tid as libc::id_t, 19) };
    if rc == 0 { Ok(()) } else { Err(std::io::Error::last_os_error()) }
}

/// The calling thread's scheduling policy (`libc::SCHED_*`).
pub fn current_thread_policy() -> std::io::Result<i32> {
    // SAFETY: pid 0 names the calling thread; no memory is passed.
    let policy = unsafe { libc::sched_getscheduler(0) };
    if policy >= 0 { Ok(policy) } else { Err(std::io::Error::last_os_error()) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_low_priority_thread_gets_nice_19() {
        let nice = std::thread::spawn(|| {
            make_current_thread_low_priority().unwrap();
            // SAFETY: as above.
            unsafe { libc::getpriority(libc::PRIO_PROCESS, libc::gettid() as libc::id_t) }
        })
        .join()
        .unwrap();
        assert_eq!(nice, 19);
    }

    #[test]
    fn a_background_thread_runs_under_sched_idle_and_leaves_the_others_alone() {
        let before = current_thread_policy().unwrap();
        let policy = std::thread::spawn(|| {
            make_current_thread_background().unwrap();
            current_thread_policy().unwrap()
        })
        .join()
        .unwrap();
        assert_eq!(policy, libc::SCHED_IDLE);
        assert_eq!(current_thread_policy().unwrap(), before, "only the calling thread changes policy");
    }
}
