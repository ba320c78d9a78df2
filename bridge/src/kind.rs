//! The services a bridge can forward, by their short names (`raw`, `truth`, `estimate`, `mode`, `nav`), with
//! the settings the bridge takes from `protocol::services` so that its side of each service matches the local
//! processes' (history, buffer, lossless or not).

use std::fmt;
use std::str::FromStr;

/// One forwardable service.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Kind {
    Raw,
    Truth,
    Estimate,
    Mode,
    Nav,
}

/// Every kind, in data-flow order.
pub const ALL: [Kind; 5] = [Kind::Raw, Kind::Truth, Kind::Estimate, Kind::Mode, Kind::Nav];

impl Kind {
    /// The short name used on the command line and in zenoh key expressions.
    pub fn short(self) -> &'static str {
        match self {
            Kind::Raw => "raw",
            Kind::Truth => "truth",
            Kind::Estimate => "estimate",
            Kind::Mode => "mode",
            Kind::Nav => "nav",
        }
    }

    /// The iceoryx2 service name (`selforg/estimate`, …).
    pub fn service(self) -> &'static str {
        use protocol::services as s;
        match self {
            Kind::Raw => s::RAW.name,
            Kind::Truth => s::TRUTH.name,
            Kind::Estimate => s::ESTIMATE.name,
            Kind::Mode => s::MODE.name,
            Kind::Nav => s::NAV.name,
        }
    }

    /// Samples a late joiner receives (the local service's history).
    pub fn history(self) -> usize {
        use protocol::services as s;
        match self {
            Kind::Raw => s::RAW.history_size,
            Kind::Truth => s::TRUTH.history_size,
            Kind::Estimate => s::ESTIMATE.history_size,
            Kind::Mode => s::MODE.history_size,
            Kind::Nav => s::NAV.history_size,
        }
    }

    /// The local subscriber buffer: the default depth of the bridge's replay ring.
    pub fn buffer(self) -> usize {
        use protocol::services as s;
        match self {
            Kind::Raw => s::RAW.subscriber_buffer_size,
            Kind::Truth => s::TRUTH.subscriber_buffer_size,
            Kind::Estimate => s::ESTIMATE.subscriber_buffer_size,
            Kind::Mode => s::MODE.subscriber_buffer_size,
            Kind::Nav => s::NAV.subscriber_buffer_size,
        }
    }

    /// Lossless locally (safe overflow off: the publisher blocks rather than lose a sample): across the link
    /// the bridge then holds the sender back while the peer is away (backpressure) instead of dropping.
    pub fn lossless(self) -> bool {
        use protocol::services as s;
        !match self {
            Kind::Raw => s::RAW.safe_overflow,
            Kind::Truth => s::TRUTH.safe_overflow,
            Kind::Estimate => s::ESTIMATE.safe_overflow,
            Kind::Mode => s::MODE.safe_overflow,
            Kind::Nav => s::NAV.safe_overflow,
        }
    }
}

impl fmt::Display for Kind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.short())
    }
}

impl FromStr for Kind {
    type Err = String;
    fn from_str(s: &str) -> Result<Kind, String> {
        ALL.into_iter()
            .find(|k| k.short() == s || k.service() == s)
            .ok_or_else(|| format!("'{s}' is not a selforg service (expected one of raw, truth, estimate, mode, nav)"))
    }
}

/// Runs `$body` with `$T` bound to the payload type and `$spec` to the `ServiceSpec` of `$kind`.
#[macro_export]
macro_rules! with_kind {
    ($kind:expr, |$spec:ident : $T:ident| $body:expr) => {{
        use protocol::payloads as p;
        use protocol::services as s;
        match $kind {
            $crate::kind::Kind::Raw => {
                type $T = p::RawSample;
                let $spec = s::RAW;
                $body
            }
            $crate::kind::Kind::Truth => {
                type $T = p::TruthSample;
                let $spec = s::TRUTH;
                $body
            }
            $crate::kind::Kind::Estimate => {
                type $T = p::Estimate;
                let $spec = s::ESTIMATE;
                $body
            }
            $crate::kind::Kind::Mode => {
                type $T = p::ModeCommand;
                let $spec = s::MODE;
                $body
            }
            $crate::kind::Kind::Nav => {
                type $T = p::NavSample;
                let $spec = s::NAV;
                $body
            }
        }
    }};
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_follow_the_protocol() {
        assert_eq!(Kind::Estimate.history(), 1);
        assert_eq!(Kind::Mode.history(), 1);
        assert_eq!(Kind::Raw.history(), protocol::services::RAW.history_size);
        assert!(Kind::Raw.lossless() && Kind::Nav.lossless() && !Kind::Estimate.lossless());
        assert_eq!("selforg/mode".parse::<Kind>(), Ok(Kind::Mode));
        assert!("modes".parse::<Kind>().unwrap_err().contains("'modes'"));
    }
}
