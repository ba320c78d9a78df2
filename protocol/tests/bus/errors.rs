//! Refusals with clear errors: incompatible payload types, a second publisher, bad prefixes.

use iceoryx2::prelude::ZeroCopySend;
use protocol::payloads::RawSample;
use protocol::{Backpressure, Bus, BusConfig, BusError, services};

use crate::util::{assert_no_leftovers, unique_prefix};

/// Claims to be the raw sample but is 8 bytes longer (a build with an extra field).
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("selforg.RawSample.v1")]
struct LongerRaw {
    raw: RawSample,
    extra: u64,
}

/// Same layout as the raw sample, but a newer version.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("selforg.RawSample.v2")]
struct RawV2 {
    raw: RawSample,
}

/// Opening `selforg/raw` with another type name, or the same name and another size, fails
/// with an error that names the service and the expected and found types.
#[test]
fn incompatible_payload_type_is_refused_with_a_clear_error() {
    let prefix = unique_prefix("types");
    {
        let bus = Bus::open(BusConfig::new(&prefix), "sensor-sim").unwrap();
        let _raw = bus.publisher(services::RAW, Backpressure::Block).unwrap();

        let other = Bus::open(BusConfig::new(&prefix), "old-estimator").unwrap();
        let err = other.subscriber(services::RAW.with_payload::<LongerRaw>()).unwrap_err();
        assert!(matches!(err, BusError::IncompatiblePayload { .. }), "{err:?}");
        let text = err.to_string();
        assert!(
            text.starts_with(
                "service 'selforg/raw' exists with an incompatible payload type \
                 (expected selforg.RawSample.v1, 128 bytes; found selforg.RawSample.v1, 120 bytes"
            ),
            "{text}"
        );

        let err = other.publisher(services::RAW.with_payload::<RawV2>(), Backpressure::Block).unwrap_err();
        let text = err.to_string();
        assert!(
            text.starts_with(
                "service 'selforg/raw' exists with an incompatible payload type \
                 (expected selforg.RawSample.v2, 120 bytes; found selforg.RawSample.v1, 120 bytes"
            ),
            "{text}"
        );
    }
    assert_no_leftovers(&prefix);
}

/// The raw service admits one publisher: a second one, from another node, is refused with a
/// message that points at a second sensor-sim under the same prefix. Once the first publisher
/// is gone, publishing is possible again.
#[test]
fn second_raw_publisher_is_refused() {
    let prefix = unique_prefix("twopub");
    {
        let first_bus = Bus::open(BusConfig::new(&prefix), "sensor-sim").unwrap();
        let first = first_bus.publisher(services::RAW, Backpressure::Block).unwrap();

        let second_bus = Bus::open(BusConfig::new(&prefix), "sensor-sim").unwrap();
        let err = second_bus.publisher(services::RAW, Backpressure::Block).unwrap_err();
        assert!(matches!(err, BusError::PublisherExists { .. }), "{err:?}");
        assert_eq!(
            err.to_string(),
            format!(
                "a publisher for 'selforg/raw' already exists \
                 (another sensor-sim running under prefix {prefix}?)"
            )
        );

        drop(first);
        second_bus.publisher(services::RAW, Backpressure::Block).unwrap();
    }
    assert_no_leftovers(&prefix);
}

/// Prefixes that cannot name iceoryx2's files are refused, and the error quotes them.
#[test]
fn bad_prefix_is_refused_naming_the_value() {
    for bad in ["", "has_underscore", "has/slash", "has space"] {
        let err = Bus::open(BusConfig::new(bad), "x").unwrap_err();
        assert!(matches!(err, BusError::InvalidPrefix { .. }), "{err:?}");
        assert!(err.to_string().contains(&format!("{bad:?}")), "{err}");
    }
}

/// Prefixes isolate: a publisher under one prefix does not block a publisher of the same
/// service under another prefix.
#[test]
fn prefixes_isolate_pipelines() {
    let a = unique_prefix("iso-a");
    let b = unique_prefix("iso-b");
    {
        let bus_a = Bus::open(BusConfig::new(&a), "sensor-sim").unwrap();
        let bus_b = Bus::open(BusConfig::new(&b), "sensor-sim").unwrap();
        let rx_b = bus_b.subscriber(services::RAW).unwrap();
        let tx_a = bus_a.publisher(services::RAW, Backpressure::Block).unwrap();
        let _tx_b = bus_b.publisher(services::RAW, Backpressure::Block).unwrap();
        assert_eq!(tx_a.send(RawSample::zeroed()).unwrap(), 0, "nobody under prefix a");
        assert_eq!(rx_b.try_recv().unwrap(), None);
    }
    assert_no_leftovers(&a);
    assert_no_leftovers(&b);
}

/// A process whose spec asks for more than the existing service offers (a bigger buffer, or
/// another overflow behaviour) is refused with the settings it asked for.
#[test]
fn incompatible_settings_are_refused_naming_them() {
    let prefix = unique_prefix("settings");
    {
        let bus = Bus::open(BusConfig::new(&prefix), "sensor-sim").unwrap();
        let _raw = bus.publisher(services::RAW, Backpressure::Block).unwrap();

        let err = bus.subscriber(services::RAW.subscriber_buffer_size(2 * services::RAW_HISTORY)).unwrap_err();
        assert!(matches!(err, BusError::IncompatibleSettings { .. }), "{err:?}");
        let asked = format!("buffer {}", 2 * services::RAW_HISTORY);
        assert!(err.to_string().contains(&asked), "{err}");

        let err = bus.subscriber(services::RAW.safe_overflow(true)).unwrap_err();
        assert!(err.to_string().contains("safe overflow on"), "{err}");
    }
    assert_no_leftovers(&prefix);
}
