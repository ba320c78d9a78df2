//! The end of a run: every process gets SIGINT; those still running after the pipeline's `escalation_s` get
//! SIGTERM, then SIGKILL.
//!
//! No SIGCONT goes beside the SIGINT (the processes the launcher stopped get theirs 100 ms before it, see
//! [`Shutdown::begin`]): iceoryx2 keeps only the last signal a process caught, and two pending signals are
//! delivered lowest number first, so a SIGCONT that lands with the SIGINT overwrites it and the stop is lost
//! (seen under load: the compensator ran on until the SIGTERM). A process stopped by someone else is still
//! ended by the SIGKILL.

use std::time::{Duration, Instant};

use crate::child::{signal, signal_name};
use crate::run::say;

/// How long after the SIGCONTs to the stopped processes their SIGINT comes.
pub const AFTER_SIGCONT: Duration = Duration::from_millis(100);

/// A shutdown under way: the signal sent last and when the next one is due.
#[derive(Debug, Clone, Copy)]
pub struct Shutdown {
    /// The last signal sent to every process still running (`None`: none yet).
    sent: Option<i32>,
    next_at: Instant,
}

/// One running process as the shutdown sees it.
pub struct Alive<'a> {
    pub name: &'a str,
    pub pid: u32,
}

impl Shutdown {
    /// A shutdown whose SIGINT is due at `now`, or [`AFTER_SIGCONT`] later when `continued` (the launcher has
    /// just sent SIGCONT to the processes it had stopped).
    pub fn begin(now: Instant, continued: bool) -> Shutdown {
        Shutdown { sent: None, next_at: if continued { now + AFTER_SIGCONT } else { now } }
    }

    /// When the next signal is due.
    pub fn due(&self) -> Instant {
        self.next_at
    }

    /// Sends the next signal (SIGINT, SIGTERM, SIGKILL) to every process in `alive` if it is due at `now`;
    /// `escalation` is the wait between two signals.
    pub fn escalate(&mut self, alive: &[Alive<'_>], now: Instant, escalation: Duration) {
        if now < self.next_at {
            return;
        }
        let next = match self.sent {
            None => libc::SIGINT,
            Some(libc::SIGINT) => libc::SIGTERM,
            Some(_) => libc::SIGKILL,
        };
        if let Some(sent) = self.sent {
            let names: Vec<&str> = alive.iter().map(|a| a.name).collect();
            say(&format!(
                "still running after {}: {}; sending {}",
                signal_name(sent),
                names.join(" "),
                signal_name(next)
            ));
        }
        for a in alive {
            signal(a.pid, next);
        }
        self.sent = Some(next);
        self.next_at = if next == libc::SIGKILL { now + Duration::from_secs(3600) } else { now + escalation };
    }
}
