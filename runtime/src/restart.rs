//! What a restarted process publishes first. A process that checkpoints write-ahead (the estimator, the
//! supervisor) saves the payload it is about to publish in its checkpoint; restarted, it publishes that
//! payload again, unchanged, stamps included: a kill between checkpoint and publication then loses nothing,
//! and the new publisher's history holds the payload again for late joiners (who recognize it as seen).

use crate::Publishing;
use protocol::payloads::{HexError, from_hex};
use protocol::{BusError, Payload, Sender};
use std::path::{Path, PathBuf};

/// A checkpoint's saved payload is not a payload of its type.
#[derive(Debug, thiserror::Error)]
#[error("{}: {field}: {source}", path.display())]
pub struct LastPayloadError {
    /// The checkpoint file.
    pub path: PathBuf,
    /// Its key holding the payload's hex.
    pub field: &'static str,
    #[source]
    pub source: HexError,
}

/// The payload saved in the checkpoint at `path` under `field` (its bytes in hex,
/// [`protocol::payloads::to_hex`]), if there is one.
pub fn last_payload<T: bytemuck::Pod>(
    hex: Option<&str>,
    path: &Path,
    field: &'static str,
) -> Result<Option<T>, LastPayloadError> {
    hex.map(from_hex::<T>).transpose().map_err(|source| LastPayloadError { path: path.to_path_buf(), field, source })
}

/// Publishes `last` (the payload the checkpoint holds, if any) again after a restart and logs it as
/// "published WHAT again after the restart", `what` describing the payload.
pub fn republish_last<T: Payload>(
    sender: &Sender<T>,
    last: Option<T>,
    publishing: &mut Publishing,
    what: impl FnOnce(&T) -> String,
) -> Result<(), BusError> {
    if let Some(payload) = last {
        sender.send(payload)?;
        crate::log!(publishing.process(), "published {} again after the restart", what(&payload));
        publishing.published();
    }
    Ok(())
}
