//! A process-wide "still alive" hook: called from the waits of this crate, so a process whose main loop
//! waits here keeps proving that the loop turns (its heartbeat, `runtime::heartbeat`).
//!
//! [`Waiter::wait`](crate::Waiter::wait) calls it at the start of every wait and at least every 100 ms
//! while it blocks (or spins); [`Sender::send`](crate::Sender::send) at every send, and a
//! [`Backpressure::Block`](crate::Backpressure::Block) sender at every retry while a subscriber's buffer is
//! full. Unset (the default), it costs one atomic load.

use std::sync::OnceLock;

static HOOK: OnceLock<fn()> = OnceLock::new();

/// Installs `hook` (once per process; later calls are ignored). It must be cheap: it runs on the data
/// path (`runtime::heartbeat::beat` returns at once unless its period has passed).
pub fn set_alive_hook(hook: fn()) {
    let _ = HOOK.set(hook);
}

/// Calls the hook, if one is installed.
#[inline]
pub(crate) fn alive() {
    if let Some(hook) = HOOK.get() {
        hook();
    }
}
