//! The wire format of one bridged sample: a fixed header, the payload's type name, the payload's bytes.
//!
//! All integers little-endian; the payload is the `#[repr(C)]` value byte for byte (both hosts run the same
//! architecture; the type name and the size refuse anything else).
//!
//! | offset | field | type | meaning |
//! |---|---|---|---|
//! | 0 | `magic` | \[u8; 4\] | `SOBR` |
//! | 4 | `wire_version` | u16 | [`WIRE_VERSION`] (this layout) |
//! | 6 | `type_name_len` | u16 | bytes of the type name |
//! | 8 | `payload_len` | u32 | bytes of the payload (`size_of::<T>()`) |
//! | 12 | `_pad` | u32 | zero |
//! | 16 | `instance` | u64 | random id of the sending bridge's start (its sequence restarts with it) |
//! | 24 | `seq` | u64 | 1, 2, 3, … per service and instance: the receiver finds gaps and duplicates by it |
//! | 32 | `sent_mono_ns` | u64 | sender's `CLOCK_MONOTONIC` when it took the sample from iceoryx2 |
//! | 40 | `sent_real_ns` | u64 | sender's `CLOCK_REALTIME` at the same moment (one-way latency across machines) |
//! | 48 | `clock_domain` | u64 | hash of the sender's boot id: equal on both ends = one monotonic clock |
//! | 56 | `type_name` | bytes | e.g. `selforg.Estimate.v3`: the payload type and its layout version |
//! | 56 + n | `payload` | bytes | the sample |
//!
//! A frame whose type name or size differs from what the receiving host's protocol says for the service is
//! refused ([`WireError::TypeMismatch`]), so two builds with different layouts never misread each other's bytes.

use protocol::Payload;

/// First four bytes of every frame.
pub const MAGIC: [u8; 4] = *b"SOBR";
/// Version of this header layout; a frame of another version is refused.
pub const WIRE_VERSION: u16 = 1;
/// Bytes before the type name.
pub const HEADER_LEN: usize = 56;

/// What travels with each sample besides its bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Meta {
    pub instance: u64,
    pub seq: u64,
    pub sent_mono_ns: u64,
    pub sent_real_ns: u64,
    pub clock_domain: u64,
}

/// A decoded frame; the payload is still bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame<'a> {
    pub meta: Meta,
    pub type_name: &'a str,
    pub payload: &'a [u8],
}

/// Why a frame was refused.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum WireError {
    #[error("frame of {len} bytes is shorter than its header ({need} bytes)")]
    TooShort { len: usize, need: usize },
    #[error("frame does not start with the magic 'SOBR' (found {found:02x?})")]
    BadMagic { found: [u8; 4] },
    #[error("frame has wire version {found}, this bridge speaks version {WIRE_VERSION}")]
    UnsupportedVersion { found: u16 },
    #[error("type name is not UTF-8")]
    BadTypeName,
    #[error(
        "sample on '{service}' carries payload type '{found_type}' ({found_len} bytes), this host's protocol \
         expects '{expected_type}' ({expected_len} bytes): refused (build both hosts from the same protocol)"
    )]
    TypeMismatch {
        service: &'static str,
        found_type: String,
        found_len: usize,
        expected_type: String,
        expected_len: usize,
    },
}

/// The iceoryx2 type name of `T` (e.g. `selforg.Estimate.v3`).
pub fn type_name_of<T: Payload>() -> &'static str {
    // SAFETY: `type_name` is unsafe to implement, not to call.
    unsafe { <T as iceoryx2::prelude::ZeroCopySend>::type_name() }
}

/// The bytes of a plain `#[repr(C)]` value (explicitly padded: every byte is initialised).
fn bytes_of<T: Payload>(value: &T) -> &[u8] {
    // SAFETY: the payloads are `#[repr(C)]` with explicit padding fields (protocol::payloads), so all
    // `size_of::<T>()` bytes are initialised; the slice lives no longer than `value`.
    unsafe { std::slice::from_raw_parts((value as *const T).cast::<u8>(), size_of::<T>()) }
}

/// One frame for `value`.
pub fn encode<T: Payload>(meta: &Meta, value: &T) -> Vec<u8> {
    let name = type_name_of::<T>().as_bytes();
    let payload = bytes_of(value);
    let mut out = Vec::with_capacity(HEADER_LEN + name.len() + payload.len());
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&WIRE_VERSION.to_le_bytes());
    out.extend_from_slice(&(name.len() as u16).to_le_bytes());
    out.extend_from_slice(&(payload.len() as u32).to_le_bytes());
    out.extend_from_slice(&0u32.to_le_bytes());
    for v in [meta.instance, meta.seq, meta.sent_mono_ns, meta.sent_real_ns, meta.clock_domain] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.extend_from_slice(name);
    out.extend_from_slice(payload);
    out
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}

/// Splits a frame into its header fields, type name and payload bytes.
pub fn decode(bytes: &[u8]) -> Result<Frame<'_>, WireError> {
    if bytes.len() < HEADER_LEN {
        return Err(WireError::TooShort { len: bytes.len(), need: HEADER_LEN });
    }
    let magic: [u8; 4] = bytes[0..4].try_into().expect("4 bytes");
    if magic != MAGIC {
        return Err(WireError::BadMagic { found: magic });
    }
    let version = u16::from_le_bytes([bytes[4], bytes[5]]);
    if version != WIRE_VERSION {
        return Err(WireError::UnsupportedVersion { found: version });
    }
    let name_len = usize::from(u16::from_le_bytes([bytes[6], bytes[7]]));
    let payload_len = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes")) as usize;
    let need = HEADER_LEN + name_len + payload_len;
    if bytes.len() != need {
        return Err(WireError::TooShort { len: bytes.len(), need });
    }
    let type_name =
        std::str::from_utf8(&bytes[HEADER_LEN..HEADER_LEN + name_len]).map_err(|_| WireError::BadTypeName)?;
    Ok(Frame {
        meta: Meta {
            instance: u64_at(bytes, 16),
            seq: u64_at(bytes, 24),
            sent_mono_ns: u64_at(bytes, 32),
            sent_real_ns: u64_at(bytes, 40),
            clock_domain: u64_at(bytes, 48),
        },
        type_name,
        payload: &bytes[HEADER_LEN + name_len..],
    })
}

/// The payload of `frame` as a `T`, refused unless its type name and size are `T`'s.
pub fn payload<T: Payload>(frame: &Frame<'_>, service: &'static str) -> Result<T, WireError> {
    let expected = type_name_of::<T>();
    if frame.type_name != expected || frame.payload.len() != size_of::<T>() {
        return Err(WireError::TypeMismatch {
            service,
            found_type: frame.type_name.to_string(),
            found_len: frame.payload.len(),
            expected_type: expected.to_string(),
            expected_len: size_of::<T>(),
        });
    }
    // SAFETY: the payloads hold only integers, floats and arrays of them (protocol::payloads: no bool, no
    // enum, no pointer), so every bit pattern of the right size is a valid `T`; the read is unaligned.
    Ok(unsafe { std::ptr::read_unaligned(frame.payload.as_ptr().cast::<T>()) })
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::payloads::{Estimate, ModeCommand};

    fn meta() -> Meta {
        Meta { instance: 7, seq: 42, sent_mono_ns: 1, sent_real_ns: 2, clock_domain: 3 }
    }

    #[test]
    fn round_trip_keeps_every_byte() {
        let mut mode = ModeCommand::zeroed();
        mode.seq = 5;
        mode.mode = 1;
        mode.statistic = 462.5;
        let bytes = encode(&meta(), &mode);
        let frame = decode(&bytes).unwrap();
        assert_eq!(frame.meta, meta());
        assert_eq!(frame.type_name, "selforg.ModeCommand.v1");
        assert_eq!(payload::<ModeCommand>(&frame, "selforg/mode").unwrap(), mode);
    }

    #[test]
    fn another_type_is_refused_naming_both() {
        let bytes = encode(&meta(), &ModeCommand::zeroed());
        let frame = decode(&bytes).unwrap();
        let err = payload::<Estimate>(&frame, "selforg/estimate").unwrap_err().to_string();
        assert!(err.contains("'selforg/estimate'") && err.contains("selforg.ModeCommand.v1"), "{err}");
        assert!(err.contains("selforg.Estimate.v3") && err.contains("1856 bytes"), "{err}");
    }

    #[test]
    fn another_layout_version_is_refused() {
        let mut bytes = encode(&meta(), &ModeCommand::zeroed());
        // Same size, another version in the type name.
        let at = HEADER_LEN + "selforg.ModeCommand.v".len();
        bytes[at] = b'9';
        let err = payload::<ModeCommand>(&decode(&bytes).unwrap(), "selforg/mode").unwrap_err();
        assert!(
            matches!(err, WireError::TypeMismatch { ref found_type, .. } if found_type == "selforg.ModeCommand.v9")
        );
    }

    #[test]
    fn bad_frames_are_refused() {
        let good = encode(&meta(), &ModeCommand::zeroed());
        assert!(matches!(decode(&good[..10]), Err(WireError::TooShort { .. })));
        assert!(matches!(decode(&good[..good.len() - 1]), Err(WireError::TooShort { .. })));
        let mut bad = good.clone();
        bad[0] = b'X';
        assert!(matches!(decode(&bad), Err(WireError::BadMagic { .. })));
        let mut bad = good;
        bad[4] = 9;
        assert_eq!(decode(&bad), Err(WireError::UnsupportedVersion { found: 9 }));
    }
}
