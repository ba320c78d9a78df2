//! iceoryx2 → zenoh: the exported services, drained by one thread that blocks in a [`protocol::Waiter`].
//!
//! Each sample taken from iceoryx2 gets the next sequence number of its service, goes into the service's
//! replay ring ([`Ring`]) and is put on zenoh (reliable, congestion control `block`: a full zenoh queue holds
//! this thread, and so, through the local subscriber buffer, the local publisher). While the peer host is
//! absent (its liveliness token gone), the lossless services (`raw`, `truth`, `nav`) are not drained at all:
//! their local publisher blocks on the full buffer (backpressure, as for a slow local consumer) instead of
//! sending into a link nobody listens to; the others (`estimate`, `mode`, whose local publishers never block)
//! keep going into the ring, from which the peer takes what it missed when it is back. Every second the
//! thread puts its heads ([`crate::heads`]).

use std::cell::Cell;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};

use anyhow::Context;
use protocol::{Bus, Payload, Receiver, Stamped, Wakeable, monotonic_ns};
use zenoh::Wait;
use zenoh::qos::CongestionControl;

use crate::kind::Kind;
use crate::link::Keys;
use crate::ring::{Range, Ring};
use crate::stats::Stats;
use crate::wire::{self, Meta};

/// What every exported frame carries besides its payload.
#[derive(Debug, Clone, Copy)]
pub struct Origin {
    pub instance: u64,
    pub clock_domain: u64,
}

/// One exported service (type-erased, so the thread holds a list of them).
pub trait Outlet {
    fn kind(&self) -> Kind;
    fn wakeable(&self) -> &dyn Wakeable;
    /// Takes every pending sample and sends it; returns how many.
    fn drain(&self) -> anyhow::Result<usize>;
    fn has_pending(&self) -> anyhow::Result<bool>;
    /// The sequence number of the last frame sent (0: none yet).
    fn newest(&self) -> u64;
}

struct Typed<T: Payload + Stamped> {
    kind: Kind,
    rx: Receiver<T>,
    publisher: zenoh::pubsub::Publisher<'static>,
    ring: Arc<Mutex<Ring>>,
    _queryable: zenoh::query::Queryable<()>,
    seq: Cell<u64>,
    origin: Origin,
    stats: Arc<Stats>,
}

impl<T: Payload + Stamped> Outlet for Typed<T> {
    fn kind(&self) -> Kind {
        self.kind
    }

    fn wakeable(&self) -> &dyn Wakeable {
        &self.rx
    }

    fn drain(&self) -> anyhow::Result<usize> {
        let mut n = 0;
        while let Some(value) = self.rx.try_recv()? {
            let seq = self.seq.get() + 1;
            self.seq.set(seq);
            let meta = Meta {
                instance: self.origin.instance,
                seq,
                sent_mono_ns: monotonic_ns(),
                sent_real_ns: crate::realtime_ns(),
                clock_domain: self.origin.clock_domain,
            };
            let frame = wire::encode(&meta, &value);
            // Into the ring first: a replay query racing this put finds it (the peer drops the duplicate).
            self.ring.lock().expect("ring lock").push(seq, frame.clone());
            self.publisher
                .put(frame)
                .wait()
                .map_err(|e| anyhow::anyhow!("zenoh put on {}: {e}", self.kind.service()))?;
            self.stats.of(self.kind).sent.fetch_add(1, Ordering::Relaxed);
            n += 1;
        }
        Ok(n)
    }

    fn has_pending(&self) -> anyhow::Result<bool> {
        Ok(self.rx.has_pending()?)
    }

    fn newest(&self) -> u64 {
        self.seq.get()
    }
}

/// Opens the local subscriber, the zenoh publisher and the replay queryable of `kind`.
#[allow(clippy::too_many_arguments)]
pub fn open(
    bus: &Bus,
    session: &zenoh::Session,
    keys: &Keys,
    host: &str,
    kind: Kind,
    depth: usize,
    origin: Origin,
    stats: Arc<Stats>,
) -> anyhow::Result<Box<dyn Outlet>> {
    crate::with_kind!(kind, |spec: T| {
        let rx = bus.subscriber(spec)?;
        open_typed::<T>(rx, session, keys, host, kind, depth, origin, stats)
    })
}

#[allow(clippy::too_many_arguments)]
fn open_typed<T: Payload + Stamped>(
    rx: Receiver<T>,
    session: &zenoh::Session,
    keys: &Keys,
    host: &str,
    kind: Kind,
    depth: usize,
    origin: Origin,
    stats: Arc<Stats>,
) -> anyhow::Result<Box<dyn Outlet>> {
    let data_key = keys.data(host, kind.short());
    let publisher = session
        .declare_publisher(data_key.clone())
        .congestion_control(CongestionControl::Block)
        // The rare services go out at once; the streams are batched by zenoh (throughput).
        .express(!kind.lossless())
        .wait()
        .map_err(|e| anyhow::anyhow!("zenoh publisher {data_key}: {e}"))?;
    let ring = Arc::new(Mutex::new(Ring::new(depth)));
    let served = Arc::clone(&ring);
    let replay_stats = Arc::clone(&stats);
    let replay_key = keys.replay(host, kind.short());
    let queryable = session
        .declare_queryable(replay_key.clone())
        .callback(move |query| {
            let range = Range::from_lookup(|k| query.parameters().get(k).map(str::to_string));
            match range {
                Ok(range) => {
                    let frames = served.lock().expect("ring lock").select(range);
                    for (_, frame) in frames {
                        if let Err(e) = query.reply(query.key_expr().clone(), frame).wait() {
                            runtime::log!(crate::PROCESS, "warning: replay of {kind}: {e}");
                            break;
                        }
                        replay_stats.of(kind).replayed_to_peer.fetch_add(1, Ordering::Relaxed);
                    }
                }
                Err(message) => {
                    let _ = query.reply_err(message).wait();
                }
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("zenoh queryable {replay_key}: {e}"))
        .context("declaring the replay ring")?;
    Ok(Box::new(Typed { kind, rx, publisher, ring, _queryable: queryable, seq: Cell::new(0), origin, stats }))
}
