//! The raw intake: where the estimator's next raw sample comes from. Samples queued while the estimator
//! waited for a decision come first, then the subscriber; what the state already holds is skipped (raw's
//! history after a restart, the overlap of the handoff); a resumed estimator moves from its history-sized
//! subscriber back to a normal one ([`Handoff`]). Each sample's latency (`raw_to_estimator`, origin → taken
//! out of a subscriber's buffer) is recorded when it is handled, so the histogram a checkpoint holds counts
//! exactly the samples its raw position covers.

use super::{Counters, PROCESS};
use protocol::payloads::RawSample;
use protocol::{Bus, Receiver, monotonic_ns, services};
use runtime::{HopLatency, log};
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// What [`RawIntake::next`] found.
pub(super) enum Intake {
    /// The next sample to handle.
    Sample(RawSample),
    /// Nothing more for now.
    Drained,
    /// A resumed estimator has used every sample before the normal subscriber's first:
    /// [`RawIntake::finish_handoff`] is due.
    CaughtUp,
}

/// A raw sample taken out of a subscriber's buffer before it is handled, and when.
struct Received {
    sample: RawSample,
    received_ns: u64,
}

impl Received {
    fn now(sample: RawSample) -> Received {
        Received { sample, received_ns: monotonic_ns() }
    }
}

/// The state of the raw intake; the subscriber itself is passed in (a waiter borrows it meanwhile).
pub(super) struct RawIntake {
    /// Raw samples received while waiting for a decision at a boundary from a paced sensor: taken out of the
    /// subscriber's buffer (which the sensor would overflow, losing samples, while the supervisor is slow or
    /// down) but used only after the decision. From an as-fast-as-possible sensor (`intended_ns` =
    /// `origin_ns`, see `RawSample`) they stay in the buffer: the sensor waits for room, nothing is lost, and
    /// the other consumers do not run further ahead of the estimator.
    queued: VecDeque<Received>,
    /// What the next samples may hold that the state has already.
    skip: Option<Skip>,
    /// A resumed estimator's move back to a normal buffer, until it is done.
    handoff: Option<Handoff>,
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
            paced: false,
            latency,
        }
    }

    /// The normal subscriber ([`services::RAW`]), opened at once (for a resumed estimator too: the sensor waits
    /// for it before it publishes on).
    pub(super) fn subscribe(bus: &Bus) -> anyhow::Result<Receiver<RawSample>> {
        // Off the latency path: woken once per batch of raw samples (`protocol::Wake`).
        Ok(bus.subscriber_with(services::RAW, protocol::Wake::Batch)?)
    }

    /// A resumed estimator, right before its loop: what the normal subscriber `raw` holds is dropped (it may
    /// have overflowed meanwhile; raw's history holds it), then the subscriber with raw's history
    /// ([`services::RAW_RESUME`]) replaces `raw`, and the normal one waits in the [`Handoff`].
    pub(super) fn open_history(&mut self, bus: &Bus, raw: &mut Receiver<RawSample>) -> anyhow::Result<()> {
        raw.drain(drop)?;
        let resume = bus.subscriber_with(services::RAW_RESUME, protocol::Wake::Batch)?;
        let next = std::mem::replace(raw, resume);
        self.handoff = Some(Handoff { next, queue: VecDeque::new(), short_since: None });
        Ok(())
    }

    /// A handoff is in progress: the normal subscriber must be drained at least every [`HANDOFF_POLL`].
    pub(super) fn in_handoff(&self) -> bool {
        self.handoff.is_some()
    }

    /// Samples are queued: the next [`RawIntake::next`] has one without waiting.
    pub(super) fn has_queued(&self) -> bool {
        !self.queued.is_empty()
    }

    /// The next sample to handle: the queued ones first, then `raw`'s; what the state holds is skipped and
    /// counted (`last_raw`: the last sample handled). During a handoff the normal subscriber is drained first,
    /// and its first sample ends the reading of `raw` (the resume subscriber) once `raw` has reached it.
    pub(super) fn next(
        &mut self,
        raw: &Receiver<RawSample>,
        counters: &mut Counters,
        last_raw: Option<(u64, u64)>,
    ) -> anyhow::Result<Intake> {
        let through = last_raw.map(|(_, seq)| seq);
        loop {
            if let Some(handoff) = &mut self.handoff {
                handoff.poll()?;
            }
            let received = match self.queued.pop_front() {
                Some(received) => received,
                None => match raw.try_recv()? {
                    Some(sample) => Received::now(sample),
                    None if self.handoff.as_mut().is_some_and(|h| h.drained_done(through)) => {
                        return Ok(Intake::CaughtUp);
                    }
                    None => return Ok(Intake::Drained),
                },
            };
            if self.handoff.as_mut().is_some_and(|h| h.reached(received.sample.seq)) {
                // The normal subscriber holds this sample and every later one.
                return Ok(Intake::CaughtUp);
            }
            let Received { sample, received_ns } = received;
            if self.skipped(&sample, counters, last_raw) {
                continue;
            }
            self.latency.record_since(sample.origin_ns, received_ns);
            self.paced = sample.intended_ns != sample.origin_ns;
            return Ok(Intake::Sample(sample));
        }
    }

    /// While waiting for a decision: during a handoff the normal subscriber is drained into the handoff's
    /// queue; with `paced` (a paced sensor's samples) `raw` is drained into the queue.
    pub(super) fn queue_from(&mut self, raw: &Receiver<RawSample>, paced: bool) -> anyhow::Result<()> {
        if let Some(handoff) = &mut self.handoff {
            handoff.poll()?;
        }
        if paced {
            let queued = &mut self.queued;
            raw.drain(|sample| queued.push_back(Received::now(sample)))?;
        }
        Ok(())
    }

    /// Every sample before the normal subscriber's first is used (up to `through`, the last seq handled): on
    /// with the normal subscriber (it replaces `raw`) and what it queued; what the resume subscriber still held
    /// is dropped (the normal one has it), what the normal one holds that was used already is skipped. A hole
    /// between `through` and its first sample (samples neither held) is counted and logged as lost.
    pub(super) fn finish_handoff(&mut self, raw: &mut Receiver<RawSample>, through: u64, counters: &mut Counters) {
        let Handoff { next, queue, .. } = self.handoff.take().expect("a handoff in progress");
        let first = queue.front().map_or(through + 1, |r| r.sample.seq);
        let used = queue.iter().filter(|r| r.sample.seq <= through).count();
        log!(
            PROCESS,
            "caught up after the restart at raw seq {through}: back to raw's normal buffer of {} (its first {used} samples were already used)",
            services::RAW.subscriber_buffer_size,
        );
        let history = self.skip.filter(|s| s.kind == SkipKind::History);
        if history.is_none() && first > through + 1 {
            // Within one sensor instance: the sequence tracker counts them in `raw_gaps`.
            counters.raw_lost_at_restart += first - through - 1;
            log!(
                PROCESS,
                "raw seq {}..={} were in neither raw's history nor the normal buffer: lost to the open cycle (raw_lost_at_restart, raw_gaps)",
                through + 1,
                first - 1
            );
        }
        self.queued = queue;
        *raw = next;
        self.skip = Some(history.unwrap_or(Skip { through, kind: SkipKind::Handoff }));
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
/// one ([`services::RAW`]), without a gap at any rate.
///
/// The resume subscriber's buffer is exactly raw's history, so the history fills it: what a paced sensor
/// (which drops a sample for a full buffer) publishes before the estimator has made room is lost to it. So
/// the normal subscriber is emptied right before the resume one is opened, before the estimator's loop, and
/// drained into the queue here from then on whenever the intake looks for a sample or waits for a decision:
/// it holds every sample from its first on, and the resume subscriber's history holds every sample before
/// that first (the publisher connects both in one pass, or the normal one earlier). The resume subscriber is read until it
/// reaches that first sample; the queue is used after it.
pub(super) struct Handoff {
    next: Receiver<RawSample>,
    queue: VecDeque<Received>,
    /// Since when the resume subscriber has been drained short of the normal one's first sample.
    short_since: Option<Instant>,
}

/// The longest wait between two drains of the normal subscriber during a handoff (its buffer of 1024 lasts
/// 50 ms at 20 000 samples/s).
pub(super) const HANDOFF_POLL: Duration = Duration::from_millis(20);

/// How long a drained resume subscriber may stay short of the normal subscriber's first sample (it has not
/// been connected yet: the publisher connects it, with the history, at its next send) before the handoff
/// ends anyway, with the hole counted as lost.
const HANDOFF_PATIENCE: Duration = Duration::from_secs(2);

impl Handoff {
    /// Queues what the normal subscriber holds.
    fn poll(&mut self) -> Result<(), protocol::BusError> {
        let queue = &mut self.queue;
        self.next.drain(|sample| queue.push_back(Received::now(sample)))?;
        Ok(())
    }

    /// The normal subscriber's first sample.
    fn first(&self) -> Option<u64> {
        self.queue.front().map(|r| r.sample.seq)
    }

    /// Whether the resume subscriber's next sample, `seq`, is the normal subscriber's first or later.
    fn reached(&mut self, seq: u64) -> bool {
        self.short_since = None;
        self.first().is_some_and(|first| seq >= first)
    }

    /// The resume subscriber is drained: whether it is done, having delivered everything before the normal
    /// subscriber's first sample (`through`: the last seq handled), or given up after [`HANDOFF_PATIENCE`].
    fn drained_done(&mut self, through: Option<u64>) -> bool {
        let Some(first) = self.first() else { return false };
        if through.is_some_and(|t| t + 1 >= first) {
            return true;
        }
        self.short_since.get_or_insert_with(Instant::now).elapsed() > HANDOFF_PATIENCE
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
