//! `DIR/progress.json`: how far the run is, for the launcher's progress line, rewritten at most every
//! [`PROGRESS_EVERY`] while data flows, by a background thread at nice 19 (the recorder's own thread only hands
//! it a copy of [`Progress`], ≈ 100 ns), and once more, with `finished: true`, when the recorder ends.
//!
//! The file is replaced atomically (written, then renamed), so a reader never sees half of it. Its fields are
//! those of [`Progress`] (`records::progress`, the file's one type); `null` where a value is not known yet.

use std::path::PathBuf;
use std::sync::mpsc::{SyncSender, TrySendError};
use std::time::Duration;

pub use records::progress::{PROGRESS_JSON, Progress};

/// Shortest wall time between two writes of the progress file.
pub const PROGRESS_EVERY: Duration = Duration::from_millis(250);

/// The background writer of the progress file.
pub struct ProgressWriter {
    path: PathBuf,
    queue: Option<SyncSender<Progress>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl ProgressWriter {
    /// Starts the writer thread for `path` (`DIR/progress.json`).
    pub fn start(path: PathBuf) -> ProgressWriter {
        // One slot: a copy handed over while the thread still writes the previous one is dropped (the next
        // one comes ≤ 250 ms later); the data path never waits.
        let (queue, copies) = std::sync::mpsc::sync_channel::<Progress>(1);
        let target = path.clone();
        let thread = std::thread::Builder::new()
            .name("progress".into())
            .spawn(move || {
                let _ = runtime::sched::make_current_thread_low_priority();
                let mut warned = false;
                while let Ok(progress) = copies.recv() {
                    if let Err(e) = write(&target, &progress)
                        && !warned
                    {
                        runtime::log!(crate::run::PROCESS, "warning: {}: {e}", target.display());
                        warned = true;
                    }
                }
            })
            .expect("spawning the progress thread");
        ProgressWriter { path, queue: Some(queue), thread: Some(thread) }
    }

    /// Hands `progress` to the thread (dropped if it is still busy with the previous one).
    pub fn offer(&self, progress: Progress) {
        if let Some(queue) = &self.queue {
            match queue.try_send(progress) {
                Ok(()) | Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {}
            }
        }
    }

    /// Stops the thread and writes `last` (the final state) on the calling thread.
    pub fn finish(mut self, last: &Progress) {
        self.stop();
        if let Err(e) = write(&self.path, last) {
            runtime::log!(crate::run::PROCESS, "warning: {}: {e}", self.path.display());
        }
    }

    fn stop(&mut self) {
        drop(self.queue.take());
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

impl Drop for ProgressWriter {
    fn drop(&mut self) {
        self.stop();
    }
}

fn write(path: &std::path::Path, progress: &Progress) -> Result<(), runtime::CheckpointError> {
    let mut bytes = serde_json::to_vec(progress).expect("progress serializes");
    bytes.push(b'\n');
    runtime::write_atomic(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_the_last_offer_and_the_final_state() {
        let dir = std::env::temp_dir().join(format!("recorder-progress-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(PROGRESS_JSON);
        let writer = ProgressWriter::start(path.clone());
        let p = Progress {
            wall_s: 1.0,
            samples: 10,
            samples_expected: 100,
            samples_per_s: 10.0,
            sim_t_s: Some(9.0),
            duration_s: 100.0,
            cycles: 0,
            cycles_expected: 2,
            mode: None,
            lost: 0,
            eta_s: Some(9.0),
            finished: false,
        };
        for k in 0..100 {
            writer.offer(Progress { samples: k, ..p.clone() });
        }
        writer.finish(&Progress { finished: true, samples: 100, ..p.clone() });
        let json: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
        assert_eq!((json["finished"].as_bool(), json["samples"].as_u64()), (Some(true), Some(100)));
        assert!(json["mode"].is_null());
        for key in [
            "wall_s",
            "samples_expected",
            "samples_per_s",
            "sim_t_s",
            "duration_s",
            "cycles",
            "cycles_expected",
            "lost",
            "eta_s",
        ] {
            assert!(json.get(key).is_some(), "{key}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
