//! The attach handshake of the lossless services (`raw`, `truth`, `nav`).
//!
//! Why it exists (iceoryx2 0.10 behaviour, found by experiment): a publisher-subscriber
//! connection is opened lazily by both ends. A subscriber created *after* the publisher opens
//! its end at once; a subscriber that existed *before* the publisher opens its end only the
//! next time it polls (`receive`, `has_samples`, `update_connections`). Until then the
//! publisher can fill its buffer (1024 samples), and once the buffer is full a
//! `RetryUntilDelivered` send does not wait but drops the sample for that subscriber
//! (`NoConnectedReceiverAndBufferIsFull`). A consumer that is scheduled late after sensor-sim
//! starts would silently lose data.
//!
//! The handshake closes that window. Each receiver of a lossless service holds a publisher on
//! `<name>/attached` ([`AttachAck`], history 0, buffer 16, safe overflow on); whenever the set
//! of publishers of the data service changes, it opens its ends of the connections and then
//! publishes one `AttachAck` per data publisher. A blocking sender subscribes to
//! `<name>/attached` *before* creating its data publisher, notes the subscribers that already
//! exist, and before its first sample waits (wakes them with a notification, then polls every
//! millisecond, up to [`ATTACH_TIMEOUT`]) until each of them has acknowledged it or has gone.

use std::cell::Cell;
use std::time::{Duration, Instant};

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::{CallbackProgression, ZeroCopySend, ipc};
use iceoryx2::service::port_factory::PortFactory as _;
use iceoryx2::service::port_factory::publish_subscribe;

use crate::port::Payload;

/// Longest a blocking sender waits for pre-existing subscribers to acknowledge it before its
/// first sample; after that it warns and sends anyway.
pub const ATTACH_TIMEOUT: Duration = Duration::from_secs(10);

/// Buffer of each acknowledgement subscriber (acknowledgements are rare).
pub(crate) const ACK_BUFFER: usize = 16;

/// "Subscriber `subscriber_id` has opened its connection to publisher `publisher_id`."
/// Payload of `<name>/attached`; the ids are iceoryx2's 128-bit port ids, split into
/// little halves (`[low 64 bits, high 64 bits]`) to keep the alignment at 8.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("selforg.AttachAck.v1")]
pub struct AttachAck {
    /// `UniqueSubscriberId` of the acknowledging subscriber of the data service.
    pub subscriber_id: [u64; 2],
    /// `UniquePublisherId` of the data publisher it has connected to.
    pub publisher_id: [u64; 2],
}

const _: () = assert!(size_of::<AttachAck>() == 32);

fn split(id: u128) -> [u64; 2] {
    [id as u64, (id >> 64) as u64]
}

fn join(halves: [u64; 2]) -> u128 {
    u128::from(halves[0]) | (u128::from(halves[1]) << 64)
}

/// Why a subscriber could not acknowledge a new publisher; the iceoryx2 error is kept as the source.
#[derive(Debug, thiserror::Error)]
pub(crate) enum AckError {
    #[error("cannot connect to the new publisher")]
    Connect(#[source] crate::error::Iceoryx2Error),
    #[error("cannot acknowledge publisher")]
    Send(#[source] crate::error::Iceoryx2Error),
}

/// Receiver side: acknowledges every new publisher of the data service.
pub(crate) struct AckSender {
    pub(crate) publisher: Publisher<ipc::Service, AttachAck, ()>,
    pub(crate) _factory: publish_subscribe::PortFactory<ipc::Service, AttachAck, ()>,
    pub(crate) publishers_seen: Cell<u128>,
}

impl AckSender {
    /// If the data service's publishers changed since the last call: open the subscriber's
    /// ends of the connections, then acknowledge each publisher.
    pub(crate) fn acknowledge<T: Payload>(
        &self,
        subscriber: &Subscriber<ipc::Service, T, ()>,
        data: &publish_subscribe::PortFactory<ipc::Service, T, ()>,
    ) -> Result<(), AckError> {
        // Cheap check first (this runs at the end of every drain): no allocation.
        let mut fingerprint = 0u128;
        data.dynamic_config().list_publishers(|details| {
            fingerprint = fingerprint.wrapping_mul(31).wrapping_add(details.publisher_id.value());
            CallbackProgression::Continue
        });
        if fingerprint == self.publishers_seen.get() {
            return Ok(());
        }
        let mut publishers = Vec::new();
        data.dynamic_config().list_publishers(|details| {
            publishers.push(details.publisher_id.value());
            CallbackProgression::Continue
        });
        subscriber.update_connections().map_err(|e| AckError::Connect(Box::new(e)))?;
        let subscriber_id = split(subscriber.id().value());
        for publisher_id in publishers {
            let ack = AttachAck { subscriber_id, publisher_id: split(publisher_id) };
            self.publisher.send_copy(ack).map_err(|e| AckError::Send(Box::new(e)))?;
        }
        self.publishers_seen.set(fingerprint);
        Ok(())
    }
}

/// Sender side: the subscribers that predate the publisher and have not acknowledged it yet.
pub(crate) struct AttachWait {
    pub(crate) acks: Subscriber<ipc::Service, AttachAck, ()>,
    pub(crate) _factory: publish_subscribe::PortFactory<ipc::Service, AttachAck, ()>,
    pub(crate) pending: Vec<u128>,
}

impl AttachWait {
    /// Takes the acknowledgements that arrived and forgets subscribers that are gone; true
    /// when nobody is pending any more.
    pub(crate) fn poll(&mut self, publisher_id: u128, current_subscribers: &[u128]) -> bool {
        self.pending.retain(|id| current_subscribers.contains(id));
        while let Ok(Some(ack)) = self.acks.receive() {
            if join(ack.publisher_id) == publisher_id {
                let subscriber = join(ack.subscriber_id);
                self.pending.retain(|id| *id != subscriber);
            }
        }
        self.pending.is_empty()
    }

    /// Deadline of the wait that starts now.
    pub(crate) fn deadline() -> Instant {
        Instant::now() + ATTACH_TIMEOUT
    }
}

#[cfg(test)]
mod tests {
    use super::{join, split};

    #[test]
    fn ids_split_and_join() {
        for id in [0u128, 1, u128::from(u64::MAX), u128::MAX, 0x0123_4567_89ab_cdef_0011_2233_4455_6677] {
            assert_eq!(join(split(id)), id);
        }
    }
}
