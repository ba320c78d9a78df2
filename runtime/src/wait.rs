//! Waiting for something a process needs before it goes on, with a deadline: the estimator's lockstep at a
//! cycle boundary, the compensator's wait for an estimate, the recorder's grace at the end. The thread blocks
//! in the bus's iceoryx2 WaitSet between wake-ups; it never spins.

use protocol::{BusError, WaitOutcome, Waiter};
use std::time::Instant;

/// How [`wait_until`] ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Waited {
    /// The condition held.
    Met,
    /// The deadline passed first.
    TimedOut,
    /// A stop was requested: end the process's loop.
    Stopped,
}

/// Blocks on `waiter` until `condition` holds, `deadline` passes or a stop is requested. `condition` runs
/// before the first block and after every wake-up: it takes what arrived (drains the receivers) and says
/// whether what is waited for is there. A waiter built with an interval also wakes at its ticks, so a
/// condition that looks at something other than the receivers is looked at that often.
pub fn wait_until<E: From<BusError>>(
    waiter: &mut Waiter<'_>,
    deadline: Instant,
    mut condition: impl FnMut() -> Result<bool, E>,
) -> Result<Waited, E> {
    loop {
        if condition()? {
            return Ok(Waited::Met);
        }
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Ok(Waited::TimedOut);
        }
        if waiter.wait_timeout(left)? == WaitOutcome::Stop {
            return Ok(Waited::Stopped);
        }
    }
}
