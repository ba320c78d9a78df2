//! Checkpoints: JSON written to a temporary file, then renamed over the old one, so a process killed at any
//! instant leaves either the previous or the new checkpoint, never a torn one.
//!
//! Durability is the restart contract's (architecture.md): a checkpoint survives the death of the process that
//! wrote it — the written pages belong to the kernel once `write` returns. It is not synced to the disk
//! (`docs/decisions/002-no-fsync-of-checkpoints-and-records.md`): an fsync costs milliseconds on a virtual disk
//! and the sensor checkpoints every 100 ms on its publishing thread (measured: the fsyncs were a 1–2 ms
//! raw → nav delay ten times a second). A machine crash can lose the last checkpoints (or, on file systems
//! without rename ordering, leave an empty file, which [`load_checkpoint`] reports as corrupt, naming the
//! file): a run does not survive its machine anyway, its shared memory does not.

use serde::{Serialize, de::DeserializeOwned};
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: corrupt checkpoint: {source}")]
    Corrupt { path: PathBuf, source: serde_json::Error },
}

/// Writes `bytes` to `path` atomically with respect to process death (temporary file in the same directory,
/// then rename; no fsync, see the module docs).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), CheckpointError> {
    let io = |source| CheckpointError::Io { path: path.to_path_buf(), source };
    let tmp = path.with_extension(format!("tmp.{}", std::process::id()));
    let mut file = std::fs::File::create(&tmp).map_err(io)?;
    file.write_all(bytes).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

pub fn save_checkpoint<T: Serialize>(path: &Path, state: &T) -> Result<(), CheckpointError> {
    let bytes = serde_json::to_vec_pretty(state).expect("checkpoint state serializes");
    write_atomic(path, &bytes)
}

/// [`save_checkpoint`] without the indentation: for large states written often (the estimator's open cycle,
/// ≈ 40 KB compact), where pretty-printing would double the size and the time.
pub fn save_checkpoint_compact<T: Serialize>(path: &Path, state: &T) -> Result<(), CheckpointError> {
    let bytes = serde_json::to_vec(state).expect("checkpoint state serializes");
    write_atomic(path, &bytes)
}

/// `Ok(None)` when there is no checkpoint; an unreadable or corrupt one is an error, never ignored.
pub fn load_checkpoint<T: DeserializeOwned>(path: &Path) -> Result<Option<T>, CheckpointError> {
    match std::fs::read(path) {
        Ok(bytes) => serde_json::from_slice(&bytes)
            .map(Some)
            .map_err(|source| CheckpointError::Corrupt { path: path.to_path_buf(), source }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(source) => Err(CheckpointError::Io { path: path.to_path_buf(), source }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_missing_and_corrupt() {
        let dir = std::env::temp_dir().join(format!("selforg-checkpoint-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("x.json");
        let _ = std::fs::remove_file(&path);
        assert_eq!(load_checkpoint::<Vec<u32>>(&path).unwrap(), None);
        save_checkpoint(&path, &vec![1u32, 2, 3]).unwrap();
        assert_eq!(load_checkpoint::<Vec<u32>>(&path).unwrap(), Some(vec![1, 2, 3]));
        std::fs::write(&path, b"{not json").unwrap();
        let err = load_checkpoint::<Vec<u32>>(&path).unwrap_err();
        assert!(err.to_string().contains("corrupt checkpoint"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
