//! The stop latch, in a process of its own (a stop cannot be undone): a SIGINT followed at once by
//! another signal that iceoryx2 catches still reads as a stop. iceoryx2 remembers only the last
//! caught signal (SIGCONT from a launcher resuming a stopped process, SIGUSR1 …); the latch
//! remembers the SIGINT.

#[test]
fn a_sigint_followed_by_another_caught_signal_still_stops() {
    protocol::install_signal_handler();
    assert!(!protocol::stop_requested());
    // SAFETY: raise(3) delivers each signal to this thread before it returns; both are caught.
    unsafe {
        assert_eq!(libc::raise(libc::SIGINT), 0);
        assert_eq!(libc::raise(libc::SIGUSR1), 0);
    }
    assert!(protocol::stop_requested(), "the SIGINT was forgotten");
}
