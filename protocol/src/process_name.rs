//! The names of selforg's processes, [`ProcessName`]: each one's iceoryx2 node name, the publisher named in
//! [`services`](crate::services), its log prefix, and the stem of its files in the run directory
//! (`logs/NAME.log`, `status/NAME.json`, `checkpoints/NAME.json`, …). A pipeline file may run a process under
//! another command, or another process under another name (`pipelines/replay.toml`'s `replay`); the launcher
//! knows the processes it treats specially by these names.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// One of selforg's processes (serde: its name, as [`ProcessName::as_str`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ProcessName {
    SensorSim,
    Estimator,
    Supervisor,
    Compensator,
    Recorder,
    Bridge,
}

/// A name that is not one of [`ProcessName::ALL`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown process '{0}' (expected sensor-sim, estimator, supervisor, compensator, recorder or bridge)")]
pub struct UnknownProcess(pub String);

impl ProcessName {
    /// All of them, in data-flow order.
    pub const ALL: [ProcessName; 6] = [
        ProcessName::SensorSim,
        ProcessName::Estimator,
        ProcessName::Supervisor,
        ProcessName::Compensator,
        ProcessName::Recorder,
        ProcessName::Bridge,
    ];

    /// The name as spelled everywhere: `sensor-sim`, `estimator`, `supervisor`, `compensator`, `recorder`,
    /// `bridge`.
    pub const fn as_str(self) -> &'static str {
        match self {
            ProcessName::SensorSim => "sensor-sim",
            ProcessName::Estimator => "estimator",
            ProcessName::Supervisor => "supervisor",
            ProcessName::Compensator => "compensator",
            ProcessName::Recorder => "recorder",
            ProcessName::Bridge => "bridge",
        }
    }
}

impl fmt::Display for ProcessName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(self.as_str())
    }
}

impl FromStr for ProcessName {
    type Err = UnknownProcess;

    fn from_str(text: &str) -> Result<ProcessName, UnknownProcess> {
        ProcessName::ALL.into_iter().find(|p| p.as_str() == text).ok_or_else(|| UnknownProcess(text.to_string()))
    }
}

impl PartialEq<str> for ProcessName {
    fn eq(&self, other: &str) -> bool {
        self.as_str() == other
    }
}

impl PartialEq<ProcessName> for str {
    fn eq(&self, other: &ProcessName) -> bool {
        self == other.as_str()
    }
}

impl PartialEq<ProcessName> for String {
    fn eq(&self, other: &ProcessName) -> bool {
        self.as_str() == other.as_str()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for p in ProcessName::ALL {
            assert_eq!(p.as_str().parse::<ProcessName>(), Ok(p));
            assert_eq!(p.to_string(), p.as_str());
            assert_eq!(serde_json::to_string(&p).unwrap(), format!("\"{p}\""));
        }
        assert!("replay".parse::<ProcessName>().is_err());
        let spec_name = "sensor-sim".to_string();
        assert!(spec_name == ProcessName::SensorSim && *"recorder" == ProcessName::Recorder);
    }
}
