//! Scheduling of background threads: work that must never delay the data path.
//!
//! A thread under Linux's `SCHED_IDLE` policy runs only when its CPU has nothing else to run, and any normal
//! thread that wakes up on that CPU preempts it at once. That is the right place for housekeeping that takes
//! a noticeable time but has no deadline of its own (listing the iceoryx2 nodes every 50 ms costs 0.5–0.9 ms
//! of CPU on the 2-vCPU VM). No privilege is needed to lower one's own policy.

/// Puts the calling thread (only it: Linux applies the policy per thread) under `SCHED_IDLE`.
pub fn make_current_thread_background() -> std::io::Result<()> {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: pid 0 names the calling thread; `param` is a valid sched_param for SCHED_IDLE (priority 0).
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) };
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
