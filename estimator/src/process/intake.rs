//! The raw intake: where the estimator's next raw sample comes from. Samples queued while the estimator
//! waited for a decision come first, then the subscriber; what the state already holds is skipped (raw's
//! history after a restart, the overlap of the handoff); a resumed estimator moves from its history-sized
//! subscriber back to a normal one ([`Handoff`]). Each fresh sample's latency (`raw_to_estimator`) is
//! recorded here.

use super::{Counters, PROCESS};
use protocol::payloads::RawSample;
use protocol::{Bus, Receiver, monotonic_ns, services};
use runtime::{HopLatency, log};
use std::collections::VecDeque;

/// What [`RawIntake::next`] found.
pub(super) enum Intake {
    /// The next sample to handle.
    Sample(RawSample),
    /// Nothing more for now.
    Drained,
    /// A resumed estimator has caught up from raw's history: [`RawIntake::finish_handoff`] is due.
    CaughtUp,
}

/// The state of the raw intake; the subscriber itself is passed in (a waiter borrows it meanwhile).
pub(super) struct RawIntake {
    /// Raw samples received while waiting for a decision at a boundary from a paced sensor: taken out of the
    /// subscriber's buffer (which the sensor would overflow, losing samples, while the supervisor is slow or
    /// down) but used only after the decision. From an as-fast-as-possible sensor (`intended_ns` =
    /// `origin_ns`, see `RawSample`) they stay in the buffer: the sensor waits for room, nothing is lost, and
    /// the other consumers do not run further ahead of the estimator.
    queued: VecDeque<RawSample>,
    /// What the next samples may hold that the state has already.
    skip: Option<Skip>,
    /// The move back to a normal buffer, once the resume subscriber is drained.
    handoff: Option<Handoff>,
    /// Resumed and not yet back on the normal buffer.
    needs_handoff: bool,
    /// The last sample came from a paced sensor (set by every sample before a boundary is reached).
    pub(super) paced: bool,
    /// Sample origin → received here: `DIR/latency/raw_to_estimator.hdr`.
    pub(super) latency: HopLatency,
}

impl RawIntake {
    /// A fresh start, or (with `resumed_through`, the checkpoint's last raw seq) a resumed one whose
    /// subscriber delivers raw's history first.
    pub(super) fn new(latency: HopLatency, resumed_through: Option<u64>) -> RawIntake {
        RawIntake {
            queued: VecDeque::new(),
            skip: resumed_through.map(|through| Skip { through, kind: SkipKind::History }),
            handoff: None,
            needs_handoff: resumed_through.is_some(),
            paced: false,
            latency,
        }
    }

    /// The subscriber to start with: one that holds raw's history when resumed.
    pub(super) fn subscribe(bus: &Bus, resuming: bool) -> anyhow::Result<Receiver<RawSample>> {
        // Off the latency path: woken once per batch of raw samples (`protocol::Wake`).
        Ok(bus.subscriber_with(if resuming { services::RAW_RESUME } else { services::RAW }, protocol::Wake::Batch)?)
    }

    /// Samples are queued: the next [`RawIntake::next`] has one without waiting.
    pub(super) fn has_queued(&self) -> bool {
        !self.queued.is_empty()
    }

    /// The next sample to handle: the queued ones first, then `raw`'s; what the state holds is skipped and
    /// counted (`last_raw`: the last sample handled). When `raw` is drained, the handoff takes its steps.
    pub(super) fn next(
        &mut self,
        raw: &Receiver<RawSample>,
        bus: &Bus,
        counters: &mut Counters,
        last_raw: Option<(u64, u64)>,
    ) -> anyhow::Result<Intake> {
        loop {
            let (sample, fresh) = match self.queued.pop_front() {
                Some(sample) => (sample, false),
                None => match raw.try_recv()? {
                    Some(sample) => (sample, true),
                    None => match self.handoff_step(bus)? {
                        HandoffStep::Again => continue,
                        HandoffStep::Waiting => return Ok(Intake::Drained),
                        HandoffStep::CaughtUp => return Ok(Intake::CaughtUp),
                    },
                },
            };
            if self.skipped(&sample, counters, last_raw) {
                continue;
            }
            if fresh {
                self.latency.record_since(sample.origin_ns, monotonic_ns());
            }
            self.paced = sample.intended_ns != sample.origin_ns;
            return Ok(Intake::Sample(sample));
        }
    }

    /// While waiting for a decision: a paced sensor's samples move from `raw` into the queue.
    pub(super) fn queue_from(&mut self, raw: &Receiver<RawSample>) -> Result<(), protocol::BusError> {
        let RawIntake { queued, latency, .. } = self;
        raw.drain(|sample| {
            latency.record_since(sample.origin_ns, monotonic_ns());
            queued.push_back(sample);
        })?;
        Ok(())
    }

    /// At a boundary: a handoff not finished by then starts again after it (the lockstep drains only `raw`).
    pub(super) fn restart_handoff(&mut self) {
        self.handoff = None;
    }

    /// Caught up from the history: on with the normal subscriber (it replaces `raw`); what it holds that the
    /// resume subscriber delivered already (up to `through`, the last seq used) is skipped.
    pub(super) fn finish_handoff(&mut self, raw: &mut Receiver<RawSample>, through: u64) {
        let handoff = self.handoff.take().expect("a handoff in progress");
        log!(
            PROCESS,
            "caught up after the restart at raw seq {through}: back to raw's normal buffer of {} (its first {} samples were already used)",
            services::RAW.subscriber_buffer_size,
            handoff.queue.iter().filter(|s| s.seq <= through).count()
        );
        self.queued.extend(handoff.queue);
        *raw = handoff.next;
        self.needs_handoff = false;
        self.skip = Some(Skip { through, kind: SkipKind::Handoff });
    }

    /// `raw` is drained: the handoff's next step, if one is due (resumed, raw's history used up).
    fn handoff_step(&mut self, bus: &Bus) -> anyhow::Result<HandoffStep> {
        if !self.needs_handoff || self.skip.is_some() {
            return Ok(HandoffStep::Waiting);
        }
        let Some(handoff) = &mut self.handoff else {
            self.handoff = Some(Handoff::start(bus)?);
            return Ok(HandoffStep::Waiting);
        };
        if !handoff.poll()? {
            return Ok(HandoffStep::Waiting);
        }
        if handoff.observed {
            return Ok(HandoffStep::CaughtUp);
        }
        // Everything sent before the normal subscriber's first sample is in the resume subscriber once it is
        // drained again.
        handoff.observed = true;
        Ok(HandoffStep::Again)
    }

    /// Whether `sample` is one the state already holds (counted); the first after raw's history is logged.
    fn skipped(&mut self, sample: &RawSample, counters: &mut Counters, last_raw: Option<(u64, u64)>) -> bool {
        let Some(skip) = self.skip else { return false };
        if sample.seq <= skip.through {
            match skip.kind {
                SkipKind::History => counters.raw_history_skipped += 1,
                SkipKind::Handoff => counters.raw_handoff_duplicates += 1,
            }
            return true;
        }
        self.skip = None;
        if skip.kind == SkipKind::History {
            resumed_at(counters, skip.through, last_raw, sample);
        }
        false
    }
}

/// The handoff's step when `raw` is drained.
enum HandoffStep {
    /// Nothing to do now.
    Waiting,
    /// Drain the resume subscriber once more.
    Again,
    /// Done: switch subscribers.
    CaughtUp,
}

/// Samples a (re)subscribed raw receiver delivers that the state already holds: from raw's history after a
/// restart (up to the checkpoint's last seq) or twice during the handoff (up to the last seq used).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Skip {
    through: u64,
    kind: SkipKind,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum SkipKind {
    History,
    Handoff,
}

/// A resumed estimator's move from its history-sized raw subscriber ([`services::RAW_RESUME`]: its buffer
/// would otherwise let an as-fast sensor run 16384 samples ahead, all lost to a second kill) back to a normal
/// one ([`services::RAW`]), without a gap: the normal subscriber is opened once the resume subscriber is
/// drained; its samples are queued; when it has delivered one and the resume subscriber has been drained
/// again after that (so everything sent before that sample has been used), the resume subscriber is dropped
/// and the queue is used, without what was already used.
struct Handoff {
    next: Receiver<RawSample>,
    queue: VecDeque<RawSample>,
    observed: bool,
}

impl Handoff {
    fn start(bus: &Bus) -> anyhow::Result<Handoff> {
        Ok(Handoff {
            next: bus.subscriber_with(services::RAW, protocol::Wake::Batch)?,
            queue: VecDeque::new(),
            observed: false,
        })
    }

    /// Queues what the normal subscriber holds; whether it has delivered anything yet.
    fn poll(&mut self) -> anyhow::Result<bool> {
        self.next.drain(|s| self.queue.push_back(s))?;
        Ok(!self.queue.is_empty())
    }
}

/// The first sample after a restart that the checkpoint does not hold: a hole before it is the samples
/// raw's history no longer had (counted and logged; `raw_gaps` too when the sensor instance changed
/// meanwhile, which the sequence tracker does not count as a gap).
fn resumed_at(counters: &mut Counters, through: u64, last_raw: Option<(u64, u64)>, sample: &RawSample) {
    if sample.seq > through + 1 {
        let lost = sample.seq - through - 1;
        counters.raw_lost_at_restart += lost;
        if last_raw.is_none_or(|(instance, _)| instance != sample.sensor_instance) {
            counters.raw_gaps += lost;
        }
        log!(
            PROCESS,
            "resumed at raw seq {}: {lost} samples published after the checkpoint (seq {}..={}) were no longer in raw's history of {}: lost to the open cycle (raw_lost_at_restart, raw_gaps)",
            sample.seq,
            through + 1,
            sample.seq - 1,
            services::RAW_HISTORY
        );
    } else {
        log!(
            PROCESS,
            "resumed at raw seq {} from raw's history: no sample lost ({} samples the checkpoint held skipped)",
            sample.seq,
            counters.raw_history_skipped
        );
    }
}
