//! The estimator's form, [`Mode`]: one type for the supervisor's policy, the scenario's pinned mode, the
//! estimator's cycle report and the `mode` byte of the bus payloads (`protocol::payloads::Estimate::mode`,
//! `ModeCommand::mode`). Seed, "Full and reduced algorithm".
//!
//! Files, JSON and logs spell it `full` / `reduced` ([`Mode::name`], serde); the payloads carry it as one byte
//! ([`Mode::wire`], [`Mode::from_wire`]), never as a Rust enum in shared memory.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// The estimator's form. The discriminant is the payload byte.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum Mode {
    /// All eight disturbances f1..f8 estimated, with priors.
    Full = 0,
    /// Only the parameters of the active set (by default f3, f4, f5).
    Reduced = 1,
}

/// A payload `mode` byte that is neither [`Mode::Full`] (0) nor [`Mode::Reduced`] (1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("mode byte {0}: expected 0 (full) or 1 (reduced)")]
pub struct UnknownWireMode(pub u8);

/// A mode name that is neither `full` nor `reduced`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown mode '{0}' (expected full or reduced)")]
pub struct ModeParseError(pub String);

impl Mode {
    /// Both, in wire order.
    pub const ALL: [Mode; 2] = [Mode::Full, Mode::Reduced];

    /// The name used in files, JSON and logs: `full` or `reduced`.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Full => "full",
            Mode::Reduced => "reduced",
        }
    }

    /// The payload byte: 0 full, 1 reduced.
    pub const fn wire(self) -> u8 {
        self as u8
    }

    /// The mode of a payload byte, checked.
    pub fn from_wire(byte: u8) -> Result<Mode, UnknownWireMode> {
        Mode::ALL.into_iter().find(|m| m.wire() == byte).ok_or(UnknownWireMode(byte))
    }
}

impl fmt::Display for Mode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(self.name())
    }
}

impl FromStr for Mode {
    type Err = ModeParseError;

    fn from_str(text: &str) -> Result<Mode, ModeParseError> {
        Mode::ALL.into_iter().find(|m| m.name() == text).ok_or_else(|| ModeParseError(text.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_wire_bytes_and_serde_agree() {
        for mode in Mode::ALL {
            assert_eq!(Mode::from_wire(mode.wire()), Ok(mode));
            assert_eq!(mode.name().parse::<Mode>(), Ok(mode));
            assert_eq!(mode.to_string(), mode.name());
        }
        assert_eq!((Mode::Full.wire(), Mode::Reduced.wire()), (0, 1));
        assert_eq!(Mode::from_wire(2), Err(UnknownWireMode(2)));
        assert!("auto".parse::<Mode>().is_err());
    }
}
