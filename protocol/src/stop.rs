//! Stop requests: SIGINT / SIGTERM, a call to [`request_stop`], or a [`Stop`] handle.
//!
//! iceoryx2 installs a process-wide handler for SIGINT and SIGTERM the first time anything asks
//! for a termination request (`SignalHandler::termination_requested()` in `iceoryx2-bb-posix`,
//! which its `WaitSet` and `Node::wait` call). From then on the signals no longer kill the
//! process: they interrupt a blocked `WaitSet` wait (`WaitSetRunResult::Interrupt`) and are
//! reported as `WaitSetRunResult::TerminationRequest` on the next wait. That query *consumes*
//! the signal, so this module keeps a sticky flag: once a stop was seen, [`stop_requested`]
//! stays true for the rest of the process.
//!
//! [`Bus::open`](crate::Bus::open) installs the handler before it creates the node (and
//! [`install_signal_handler`] can be called earlier still), so a process that has begun to open
//! its bus can be stopped cleanly with SIGINT or SIGTERM; its loops end and its ports are dropped.
//!
//! A [`Stop`] is the per-bus view of this: it is requested when its own flag is set (by
//! [`Stop::request`], which stops only the loops that use this handle) or when the process-wide
//! flag is. Every [`BusConfig`](crate::BusConfig) carries one, so a test can run a process loop
//! in a thread and end it without ending the other loops of the test binary.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use iceoryx2_bb_posix::signal::SignalHandler;

static STOP: AtomicBool = AtomicBool::new(false);

/// Set once [`install_signal_handler`] chained the latch in front of iceoryx2's handler: from then on
/// every SIGINT/SIGTERM sets [`STOP`] itself, so [`stop_requested`] need not ask iceoryx2 (whose query
/// takes a process-wide lock, on every send and wait of every thread).
static LATCHED: AtomicBool = AtomicBool::new(false);

/// A cheap, cloneable stop handle: the clones share one flag.
///
/// `is_requested() = own flag ∨ stop_requested()`: a signal or [`request_stop`] still stops
/// every handle; [`Stop::request`] stops only this one and its clones.
#[derive(Debug, Clone, Default)]
pub struct Stop {
    requested: Arc<AtomicBool>,
}

impl Stop {
    /// A fresh handle, not requested (unless the process already got a stop).
    pub fn new() -> Self {
        Self::default()
    }

    /// Asks the loops that use this handle (or a clone of it) to end. It cannot be undone.
    pub fn request(&self) {
        self.requested.store(true, Ordering::Relaxed);
    }

    /// True once [`Stop::request`] was called on this handle or a clone, or the process got
    /// SIGINT/SIGTERM or [`request_stop`] (see [`stop_requested`]). Cheap enough for every loop
    /// turn.
    pub fn is_requested(&self) -> bool {
        self.requested.load(Ordering::Relaxed) || stop_requested()
    }
}

/// Two handles are equal when they share one flag (one is a clone of the other).
impl PartialEq for Stop {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.requested, &other.requested)
    }
}

impl Eq for Stop {}

/// True once SIGINT or SIGTERM was received or [`request_stop`] was called. Cheap enough to
/// call on every loop turn; [`Waiter::wait`](crate::Waiter::wait) checks it too and returns
/// [`WaitOutcome::Stop`](crate::WaitOutcome::Stop).
pub fn stop_requested() -> bool {
    if STOP.load(Ordering::Relaxed) {
        return true;
    }
    if LATCHED.load(Ordering::Acquire) {
        return false;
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

/// Installs the SIGINT/SIGTERM handling now rather than at the first wait, so a signal that
/// arrives early (even while the node is being created) does not kill the process with its
/// node half made or its shared memory still mapped. Idempotent.
///
/// Two handlers are chained: iceoryx2's (installed first, through
/// `SignalHandler::termination_requested()`), which its `WaitSet` and `Node` consult, and ours
/// in front of it, which latches [`STOP`] before calling iceoryx2's. iceoryx2 keeps only the
/// *last* caught signal, so a SIGINT followed at once by any other caught signal (SIGCONT,
/// SIGCHLD, SIGUSR1 …) would otherwise be forgotten; the latch cannot be overwritten.
pub fn install_signal_handler() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = stop_requested();
        let chained = [libc::SIGINT, libc::SIGTERM].map(chain_latch);
        if chained.iter().all(|&ok| ok) {
            LATCHED.store(true, Ordering::Release);
        }
    });
}

/// iceoryx2's handler of SIGINT (index 0) and SIGTERM (index 1), called after the latch.
static CHAINED: [std::sync::atomic::AtomicUsize; 2] =
    [std::sync::atomic::AtomicUsize::new(0), std::sync::atomic::AtomicUsize::new(0)];
static CHAINED_SIGINFO: [AtomicBool; 2] = [AtomicBool::new(false), AtomicBool::new(false)];

fn slot(signal: libc::c_int) -> usize {
    usize::from(signal == libc::SIGTERM)
}

extern "C" fn latch(signal: libc::c_int, info: *mut libc::siginfo_t, context: *mut libc::c_void) {
    STOP.store(true, Ordering::Relaxed);
    let i = slot(signal);
    let previous = CHAINED[i].load(Ordering::Relaxed);
    if previous == libc::SIG_DFL || previous == libc::SIG_IGN {
        return;
    }
    // SAFETY: `previous` is the handler that sigaction reported for this signal, with the
    // signature its SA_SIGINFO flag says.
    unsafe {
        if CHAINED_SIGINFO[i].load(Ordering::Relaxed) {
            let f: extern "C" fn(libc::c_int, *mut libc::siginfo_t, *mut libc::c_void) = std::mem::transmute(previous);
            f(signal, info, context);
        } else {
            let f: extern "C" fn(libc::c_int) = std::mem::transmute(previous);
            f(signal);
        }
    }
}

/// Puts [`latch`] in front of the handler of `signal`; false when sigaction failed (then
/// [`stop_requested`] keeps asking iceoryx2).
fn chain_latch(signal: libc::c_int) -> bool {
    // SAFETY: plain sigaction calls on zeroed structs; the handler only stores atomics and
    // calls the previous handler.
    unsafe {
        let mut old: libc::sigaction = std::mem::zeroed();
        if libc::sigaction(signal, std::ptr::null(), &mut old) != 0 {
            return false;
        }
        let i = slot(signal);
        CHAINED[i].store(old.sa_sigaction, Ordering::Relaxed);
        CHAINED_SIGINFO[i].store(old.sa_flags & libc::SA_SIGINFO != 0, Ordering::Relaxed);
        let mut new = old;
        new.sa_sigaction = latch as *const () as libc::sighandler_t;
        new.sa_flags = old.sa_flags | libc::SA_SIGINFO;
        libc::sigaction(signal, &new, std::ptr::null_mut()) == 0
    }
}
