//! Stop requests: SIGINT / SIGTERM, or a call to [`request_stop`].
//!
//! iceoryx2 installs a process-wide handler for SIGINT and SIGTERM the first time anything asks
//! for a termination request (`SignalHandler::termination_requested()` in `iceoryx2-bb-posix`,
//! which its `WaitSet` and `Node::wait` call). From then on the signals no longer kill the
//! process: they interrupt a blocked `WaitSet` wait (`WaitSetRunResult::Interrupt`) and are
//! reported as `WaitSetRunResult::TerminationRequest` on the next wait. That query *consumes*
//! the signal, so this module keeps a sticky flag: once a stop was seen, [`stop_requested`]
//! stays true for the rest of the process.
//!
//! [`Bus::open`](crate::Bus::open) installs the handler, so a process that has opened its bus
//! can be stopped cleanly with SIGINT or SIGTERM; its loops end and its ports are dropped.

use std::sync::atomic::{AtomicBool, Ordering};

use iceoryx2_bb_posix::signal::SignalHandler;

static STOP: AtomicBool = AtomicBool::new(false);

/// True once SIGINT or SIGTERM was received or [`request_stop`] was called. Cheap enough to
/// call on every loop turn; [`Waiter::wait`](crate::Waiter::wait) checks it too and returns
/// [`WaitOutcome::Stop`](crate::WaitOutcome::Stop).
pub fn stop_requested() -> bool {
    if STOP.load(Ordering::Relaxed) {
        return true;
    }
    if SignalHandler::termination_requested() {
        STOP.store(true, Ordering::Relaxed);
        return true;
    }
    false
}

/// Asks every loop of this process to end, as SIGTERM would. It cannot be undone.
pub fn request_stop() {
    STOP.store(true, Ordering::Relaxed);
}

/// Records a termination request that iceoryx2 reported (and thereby consumed).
pub(crate) fn note_termination_request() {
    STOP.store(true, Ordering::Relaxed);
}

/// Installs iceoryx2's SIGINT/SIGTERM handler now rather than at the first wait, so a signal
/// that arrives early does not kill the process with shared memory still mapped.
pub(crate) fn install_signal_handler() {
    let _ = stop_requested();
}
