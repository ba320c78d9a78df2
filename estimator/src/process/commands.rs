//! What the estimator takes from the `mode` service: the supervisor's commands (and restatements of the current mode), taken into
//! the runner, with their latency hop (decision → received here) and the last cycle decided on, which the
//! lockstep at each cycle boundary waits for.

use super::{Counters, PROCESS};
use crate::runner::{ModeRequest, Runner};
use protocol::payloads::ModeCommand;
use runtime::latency::ImmediateSaves;
use runtime::{HopLatency, log};
use scenario::RunMode;

/// What the estimator keeps of the `mode` service.
pub(super) struct ModeInput {
    /// Supervisor decision (`ModeCommand::decided_ns`) → received here: `DIR/latency/mode_to_estimator.hdr`.
    pub(super) latency: HopLatency,
    /// Commands up to this seq were seen before (a restart's history replay is no latency sample).
    seq_seen: u64,
    /// The run's last cycle: the hop's file is saved at once when the decision on it arrives.
    last_cycle: u64,
    /// The mode the scenario pins (`[run] mode`), if it does: commands are then counted, not taken.
    pinned: Option<RunMode>,
    /// The cycle of the last command received.
    pub(super) last_decided_cycle: Option<u64>,
    /// Drained commands (reused: no allocation per command).
    drained: Vec<ModeCommand>,
}

impl ModeInput {
    pub(super) fn new(latency: HopLatency, seq_seen: u64, last_cycle: u64, pinned: Option<RunMode>) -> ModeInput {
        ModeInput { latency, seq_seen, last_cycle, pinned, last_decided_cycle: None, drained: Vec::new() }
    }

    /// Takes every command waiting on `receiver` (the `mode` service) into `runner`.
    pub(super) fn drain(
        &mut self,
        receiver: &protocol::Receiver<ModeCommand>,
        runner: &mut Runner,
        counters: &mut Counters,
        saves: &ImmediateSaves,
    ) -> Result<(), protocol::BusError> {
        let ModeInput { latency, seq_seen, last_cycle, drained, .. } = self;
        receiver.drain(|c| {
            if c.seq > *seq_seen {
                *seq_seen = c.seq;
                latency.record_since(c.decided_ns, protocol::monotonic_ns());
                if c.decided_at_cycle == *last_cycle {
                    latency.save_now(saves, PROCESS);
                }
            }
            drained.push(c)
        })?;
        let mut drained = std::mem::take(&mut self.drained);
        for command in drained.drain(..) {
            self.take(runner, counters, &command);
        }
        self.drained = drained;
        Ok(())
    }

    /// One command: the runner's next mode, or counted as ignored when the scenario pins the mode.
    fn take(&mut self, runner: &mut Runner, counters: &mut Counters, command: &ModeCommand) {
        counters.mode_commands += 1;
        self.last_decided_cycle = Some(command.decided_at_cycle);
        match self.pinned {
            Some(pinned) => {
                if command.active_mask != runner.active().mask() {
                    counters.mode_commands_ignored_fixed_mode += 1;
                    log!(
                        PROCESS,
                        "mode command {} ignored: the scenario pins the mode to {}",
                        command.seq,
                        pinned.name()
                    );
                }
            }
            None => runner.request_mode(ModeRequest {
                seq: command.seq,
                active_mask: command.active_mask,
                forget_prior: command.forget_prior != 0,
            }),
        }
    }
}
