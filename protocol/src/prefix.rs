//! The bus prefix: what isolates one pipeline (or one test) from every other on the machine.
//!
//! iceoryx2 starts the name of every file it creates (shared memory in `/dev/shm`, service and
//! node records and event sockets under `/tmp/iceoryx2`) with `config.global.prefix`. The bus
//! sets that prefix to `<prefix>_`: `selforg` gives files like
//! `/dev/shm/selforg_112437a1…_7922….dynamic` and `/tmp/iceoryx2/services/selforg_4fb8….service`.
//! Because `_` is not allowed inside a prefix, `<prefix>_` is never the start of another
//! prefix's files, so [`shm_entries_for_prefix`] is exact.
//!
//! One file stays after every process of a prefix has exited, by design:
//! `/dev/shm/<prefix>_<hash>_node.<version>.global_mgmt` (iceoryx2's node counter). It is not a
//! leak and is excluded from [`shm_entries_for_prefix`].

use std::path::{Path, PathBuf};

use iceoryx2::config::Config;
use iceoryx2::prelude::{CallbackProgression, FileName, LogLevel, Node, NodeState, SemanticString, ipc};

use crate::error::BusError;

/// Prefix used when neither `--prefix` nor [`PREFIX_ENV`] is given.
pub const DEFAULT_PREFIX: &str = "selforg";

/// Environment variable that selects the prefix (a `--prefix` option takes precedence).
pub const PREFIX_ENV: &str = "SELFORG_PREFIX";

/// Longest prefix accepted, leaving room in iceoryx2's 255-byte file names.
pub const MAX_PREFIX_LEN: usize = 64;

/// The suffix of iceoryx2's per-prefix node counter, which outlives all processes by design.
const GLOBAL_MGMT_SUFFIX: &str = ".global_mgmt";

/// Where POSIX shared memory lives on Linux.
const SHM_DIR: &str = "/dev/shm";

/// The prefix from [`PREFIX_ENV`] if it is set (even if invalid, so that [`validate_prefix`]
/// reports it), else `default`. Use it as the default of a `--prefix` option.
pub fn prefix_from_env_or(default: &str) -> String {
    match std::env::var(PREFIX_ENV) {
        Ok(value) => value,
        Err(_) => default.to_string(),
    }
}

/// Checks that `prefix` is 1..=[`MAX_PREFIX_LEN`] ASCII letters, digits or `-`.
pub fn validate_prefix(prefix: &str) -> Result<(), BusError> {
    let invalid = |reason| Err(BusError::InvalidPrefix { value: prefix.to_string(), reason });
    if prefix.is_empty() {
        return invalid("it is empty");
    }
    if prefix.len() > MAX_PREFIX_LEN {
        return invalid("it is longer than 64 characters");
    }
    if !prefix.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-') {
        return invalid(
            "only ASCII letters, digits and '-' are allowed \
             ('_' separates the prefix from iceoryx2's file names)",
        );
    }
    Ok(())
}

/// The iceoryx2 configuration of a prefix: the global config (from the usual config files, or
/// defaults) with `global.prefix` set to `<prefix>_`.
pub fn iceoryx2_config(prefix: &str) -> Result<Config, BusError> {
    validate_prefix(prefix)?;
    quiet_iceoryx2_logs();
    let mut config = Config::global_config().clone();
    config.global.prefix = FileName::new(file_prefix(prefix).as_bytes()).map_err(|_| BusError::InvalidPrefix {
        value: prefix.to_string(),
        reason: "iceoryx2 does not accept it as a file name",
    })?;
    Ok(config)
}

/// iceoryx2 logs every failure it reports to us (which we turn into [`BusError`]s) and warns
/// when no config file exists; keep only its errors unless `IOX2_LOG_LEVEL` asks for more.
fn quiet_iceoryx2_logs() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| iceoryx2::prelude::set_log_level_from_env_or(LogLevel::Error));
}

/// What iceoryx2 puts in front of every file name of the prefix.
fn file_prefix(prefix: &str) -> String {
    format!("{prefix}_")
}

/// Outcome of [`cleanup_dead_nodes`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CleanupReport {
    /// Dead nodes whose stale resources were removed.
    pub removed: u64,
    /// Dead nodes that could not be cleaned (permissions, or another process is cleaning).
    pub failed: u64,
    /// Nodes still alive under the prefix (including the caller's own, if it has one).
    pub alive: u64,
}

/// Removes the stale resources (ports, connections, services nobody holds any more) of every
/// node of `prefix` whose process has died, e.g. after a SIGKILL. Live nodes are not touched,
/// so this is safe to run while a pipeline is running. [`Bus::open`](crate::Bus::open) calls it.
pub fn cleanup_dead_nodes(prefix: &str) -> Result<CleanupReport, BusError> {
    let config = iceoryx2_config(prefix)?;
    cleanup_dead_nodes_with(&config, prefix)
}

pub(crate) fn cleanup_dead_nodes_with(config: &Config, prefix: &str) -> Result<CleanupReport, BusError> {
    let mut report = CleanupReport::default();
    Node::<ipc::Service>::list(config, |state| {
        match state {
            NodeState::Alive(_) => report.alive += 1,
            NodeState::Dead(view) => match view.try_remove_stale_resources() {
                Ok(()) => report.removed += 1,
                Err(iceoryx2::node::NodeCleanupFailure::ResourcesAlreadyCleanedUp) => {}
                Err(_) => report.failed += 1,
            },
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => report.failed += 1,
        }
        CallbackProgression::Continue
    })
    .map_err(|e| BusError::NodeList { prefix: prefix.to_string(), source: e.into() })?;
    Ok(report)
}

/// Removes iceoryx2's per-prefix node counter (`/dev/shm/<prefix>_…global_mgmt`, the one file
/// a clean shutdown leaves by design) if no node of `prefix` exists, alive or dead. Returns
/// whether a file was removed.
///
/// For throwaway prefixes (tests make one per test): without it every such prefix leaves a
/// 16-byte file in `/dev/shm` forever. Do not call it for a prefix a pipeline may be starting
/// under at the same moment; iceoryx2 requires that no process uses the prefix.
pub fn release_prefix(prefix: &str) -> Result<bool, BusError> {
    let config = iceoryx2_config(prefix)?;
    let mut nodes = 0u64;
    Node::<ipc::Service>::list(&config, |_| {
        nodes += 1;
        CallbackProgression::Continue
    })
    .map_err(|e| BusError::NodeList { prefix: prefix.to_string(), source: e.into() })?;
    if nodes > 0 {
        return Ok(false);
    }
    // SAFETY: no node, alive or dead, exists under this prefix, so no process uses it; the
    // caller promises that none is about to start (see above).
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&config) }
        .map_err(|e| BusError::NodeCounter { prefix: prefix.to_string(), source: e.into() })
}

/// Every file iceoryx2 holds for `prefix` in `/dev/shm` and under its root directory
/// (`/tmp/iceoryx2` by default), except the by-design `…global_mgmt` node counter. Empty after a
/// clean shutdown of every process of the prefix; tests assert exactly that.
pub fn shm_entries_for_prefix(prefix: &str) -> Vec<PathBuf> {
    let start = file_prefix(prefix);
    let root = PathBuf::from(Config::global_config().global.root_path().to_string());
    let mut found = Vec::new();
    collect_entries(Path::new(SHM_DIR), &start, false, &mut found);
    collect_entries(&root, &start, true, &mut found);
    found.sort();
    found
}

fn collect_entries(dir: &Path, start: &str, recurse: bool, found: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if name.starts_with(start) && !name.ends_with(GLOBAL_MGMT_SUFFIX) {
            found.push(path.clone());
        }
        if recurse && entry.file_type().is_ok_and(|t| t.is_dir()) {
            collect_entries(&path, start, true, found);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_letters_digits_dashes() {
        assert!(validate_prefix("selforg").is_ok());
        assert!(validate_prefix("t-1234-7").is_ok());
        assert!(validate_prefix(&"a".repeat(MAX_PREFIX_LEN)).is_ok());
    }

    #[test]
    fn rejects_bad_prefixes_naming_the_value() {
        for bad in ["", "a_b", "a/b", "a b", "ü", ".."] {
            let err = validate_prefix(bad).unwrap_err().to_string();
            assert!(err.contains(&format!("{bad:?}")), "{err}");
        }
        assert!(validate_prefix(&"a".repeat(MAX_PREFIX_LEN + 1)).is_err());
    }

    #[test]
    fn config_prefix_ends_with_separator() {
        let config = iceoryx2_config("abc").unwrap();
        assert_eq!(config.global.prefix.as_str(), "abc_");
    }
}
