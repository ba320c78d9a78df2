//! One hop's latency: an HDR histogram in nanoseconds (1 ns to 60 s, 3 significant digits), saved in the
//! V2-deflate serialization so another process can merge it.

use hdrhistogram::Histogram;
use hdrhistogram::serialization::{Deserializer, Serializer, V2DeflateSerializer};
use std::path::Path;

/// Latency of one hop, in nanoseconds.
#[derive(Clone)]
pub struct LatencyHistogram {
    histogram: Histogram<u64>,
    /// Samples whose stamp lay in the future (clock mix-up): counted, not recorded.
    pub negative: u64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        LatencyHistogram::new()
    }
}

impl LatencyHistogram {
    pub fn new() -> LatencyHistogram {
        LatencyHistogram {
            histogram: Histogram::new_with_bounds(1, 60_000_000_000, 3).expect("valid bounds"),
            negative: 0,
        }
    }

    /// Records `now_ns − stamp_ns` (saturating at the upper bound).
    #[inline]
    pub fn record_since(&mut self, stamp_ns: u64, now_ns: u64) {
        match now_ns.checked_sub(stamp_ns) {
            Some(dt) => self.histogram.saturating_record(dt.max(1)),
            None => self.negative += 1,
        }
    }

    pub fn histogram(&self) -> &Histogram<u64> {
        &self.histogram
    }

    pub fn count(&self) -> u64 {
        self.histogram.len()
    }

    pub fn add(&mut self, other: &LatencyHistogram) {
        self.histogram.add(&other.histogram).expect("same bounds");
        self.negative += other.negative;
    }

    /// Saves atomically to `path`.
    pub fn save(&self, path: &Path) -> std::io::Result<()> {
        let mut bytes = Vec::new();
        V2DeflateSerializer::new().serialize(&self.histogram, &mut bytes).map_err(std::io::Error::other)?;
        crate::checkpoint::write_atomic(path, &bytes).map_err(std::io::Error::other)
    }

    /// Loads from `path`; `Ok(None)` when absent.
    pub fn load(path: &Path) -> std::io::Result<Option<LatencyHistogram>> {
        let bytes = match std::fs::read(path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(e),
        };
        let histogram: Histogram<u64> = Deserializer::new()
            .deserialize(&mut bytes.as_slice())
            .map_err(|e| std::io::Error::other(format!("{}: {e:?}", path.display())))?;
        let mut out = LatencyHistogram::new();
        out.histogram.add(&histogram).map_err(|e| std::io::Error::other(format!("{e:?}")))?;
        Ok(Some(out))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn save_load_merge() {
        let mut a = LatencyHistogram::new();
        for i in 1..=1000u64 {
            a.record_since(0, i * 1000);
        }
        a.record_since(10, 5);
        let path = std::env::temp_dir().join(format!("selforg-hdr-{}.hdr", std::process::id()));
        a.save(&path).unwrap();
        let mut b = LatencyHistogram::load(&path).unwrap().unwrap();
        std::fs::remove_file(&path).unwrap();
        assert_eq!(b.count(), 1000);
        b.add(&a);
        assert_eq!(b.count(), 2000);
        let p50_us = a.histogram().value_at_quantile(0.5) as f64 / 1000.0;
        assert!((p50_us - 500.0).abs() < 1.0, "{p50_us}");
        assert_eq!(a.negative, 1);
    }
}

/// Saves latency histograms on a background thread, so the process's own thread never pays for it.
///
/// A save serializes the histogram (V2 + deflate) and writes it: ≈ 0.5 ms per histogram,
/// which on the data path's CPU delayed nav samples at every cycle end. [`save`](Self::save) only clones the
/// histogram (≈ 10 µs) and queues it; the saver thread runs at nice 19 ([`crate::sched`]), so the data path
/// preempts it. Of the saves of one file queued meanwhile only the newest is
/// written (in an as-fast run the recorder queues four every 17 ms).
/// A failed save is logged naming the file and counted ([`finish`](Self::finish) returns the count); it never
/// stops the process (a histogram is a measurement, not state).
///
/// [`save_now`](Self::save_now) writes at once, on the caller's thread, for the saves that must be on disk
/// before the process publishes something (the run's last sample, estimate or command). Both paths write a
/// file only with more entries than the newest this saver wrote to it: histograms only grow, so a queued copy
/// older than a synchronous save can never overwrite it afterwards.
pub struct HistogramSaver {
    queue: Option<crossbeam_channel::Sender<(std::path::PathBuf, LatencyHistogram)>>,
    thread: Option<std::thread::JoinHandle<u64>>,
    written: Written,
}

/// Entries (`count + negative`) of the newest copy written per file, shared by the caller and the saver thread;
/// the lock is held across the write, so the check and the write are one step.
type Written = std::sync::Arc<std::sync::Mutex<std::collections::HashMap<std::path::PathBuf, u64>>>;

impl LatencyHistogram {
    /// Entries recorded, the negative ones included: what only grows.
    fn entries(&self) -> u64 {
        self.histogram.len() + self.negative
    }
}

/// Writes `histogram` to `path` unless a copy with at least as many entries was written already.
fn save_if_newer(written: &Written, path: &Path, histogram: &LatencyHistogram) -> std::io::Result<()> {
    let mut written = written.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    if written.get(path).is_some_and(|&n| n >= histogram.entries() && n > 0) {
        return Ok(());
    }
    histogram.save(path)?;
    written.insert(path.to_path_buf(), histogram.entries());
    Ok(())
}

impl HistogramSaver {
    /// Starts the saver thread; `process` names the process in its log lines.
    pub fn start(process: &'static str) -> HistogramSaver {
        let (queue, saves) = crossbeam_channel::unbounded::<(std::path::PathBuf, LatencyHistogram)>();
        let written = Written::default();
        let shared = written.clone();
        let thread = std::thread::Builder::new()
            .name("histogram-saver".into())
            .spawn(move || {
                if let Err(e) = crate::sched::make_current_thread_low_priority() {
                    crate::log!(process, "warning: the histogram saver stays at normal priority: {e}");
                }
                let mut failed = 0;
                while let Ok(first) = saves.recv() {
                    // Only the newest copy of each file is worth writing: coalesce what queued up meanwhile.
                    let mut newest = std::collections::BTreeMap::from([first]);
                    newest.extend(saves.try_iter());
                    for (path, histogram) in newest {
                        if let Err(e) = save_if_newer(&shared, &path, &histogram) {
                            failed += 1;
                            crate::log!(process, "warning: {}: {e}", path.display());
                        }
                    }
                }
                failed
            })
            .expect("spawning the histogram-saver thread");
        HistogramSaver { queue: Some(queue), thread: Some(thread), written }
    }

    /// Writes `histogram` to `path` now, on this thread; a copy of it queued earlier is not written after it.
    pub fn save_now(&self, path: &Path, histogram: &LatencyHistogram) -> std::io::Result<()> {
        save_if_newer(&self.written, path, histogram)
    }

    /// A handle for [`save_now`](Self::save_now) to keep where the saver itself is not at hand.
    pub fn immediate(&self) -> ImmediateSaves {
        ImmediateSaves { written: self.written.clone() }
    }

    /// Queues a copy of `histogram` to be saved to `path`.
    pub fn save(&self, path: &Path, histogram: &LatencyHistogram) {
        let copy = histogram.clone();
        if let Some(queue) = &self.queue {
            // The receiver lives as long as the thread, which ends only after `finish` dropped the sender.
            let _ = queue.send((path.to_path_buf(), copy));
        }
    }

    /// Writes everything queued, stops the thread and returns how many saves failed.
    pub fn finish(mut self) -> u64 {
        self.stop()
    }

    /// The end of a process's hops: the queued saves first (they write the same files), then each hop's final
    /// save, synchronously.
    pub fn finish_hops(self, hops: &[&HopLatency]) -> std::io::Result<()> {
        self.finish();
        hops.iter().try_for_each(|hop| hop.histogram.save(&hop.path))
    }

    fn stop(&mut self) -> u64 {
        drop(self.queue.take());
        self.thread.take().map_or(0, |t| t.join().unwrap_or(1))
    }
}

/// [`HistogramSaver::save_now`] from anywhere: the same guard against older queued copies.
#[derive(Clone)]
pub struct ImmediateSaves {
    written: Written,
}

impl ImmediateSaves {
    /// See [`HistogramSaver::save_now`].
    pub fn save(&self, path: &Path, histogram: &LatencyHistogram) -> std::io::Result<()> {
        save_if_newer(&self.written, path, histogram)
    }
}

impl Drop for HistogramSaver {
    fn drop(&mut self) {
        self.stop();
    }
}

/// One hop's histogram with its file `DIR/latency/HOP.hdr`, through its whole life in a process: loaded at
/// the start (a restarted process continues its predecessor's histogram), recorded on the data path, queued
/// for the [`HistogramSaver`] periodically, saved at once where the file must be complete before the process
/// publishes something (the run's last sample, estimate or command), and saved one last time at the end
/// ([`HistogramSaver::finish_hops`]).
pub struct HopLatency {
    histogram: LatencyHistogram,
    path: std::path::PathBuf,
}

impl HopLatency {
    /// The histogram saved at `path`, or an empty one when there is none.
    pub fn load(path: std::path::PathBuf) -> std::io::Result<HopLatency> {
        Ok(HopLatency { histogram: LatencyHistogram::load(&path)?.unwrap_or_default(), path })
    }

    /// Records `now_ns − stamp_ns` ([`LatencyHistogram::record_since`]).
    #[inline]
    pub fn record_since(&mut self, stamp_ns: u64, now_ns: u64) {
        self.histogram.record_since(stamp_ns, now_ns);
    }

    pub fn histogram(&self) -> &LatencyHistogram {
        &self.histogram
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Queues a copy for the saver thread (the periodic save, off the data path).
    pub fn queue(&self, saver: &HistogramSaver) {
        saver.save(&self.path, &self.histogram);
    }

    /// Saves now, on this thread ([`ImmediateSaves::save`]); a failure is logged as `warning: PATH: ERROR`
    /// for `process`, never returned (a histogram is a measurement, not state).
    pub fn save_now(&self, saves: &ImmediateSaves, process: &str) {
        if let Err(error) = saves.save(&self.path, &self.histogram) {
            crate::log!(process, "warning: {}: {error}", self.path.display());
        }
    }
}

#[cfg(test)]
mod saver_tests {
    use super::*;

    #[test]
    fn the_newest_queued_save_is_the_file_and_finish_waits_for_it() {
        let dir = std::env::temp_dir().join(format!("selforg-saver-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("hop.hdr");
        let saver = HistogramSaver::start("test");
        let mut h = LatencyHistogram::new();
        for n in 1..=50u64 {
            h.record_since(0, 1000 * n);
            saver.save(&path, &h);
        }
        assert_eq!(saver.finish(), 0);
        assert_eq!(LatencyHistogram::load(&path).unwrap().unwrap().count(), 50, "the last save queued is the file");
        // A copy queued before a synchronous save of a newer one never overwrites it.
        let saver = HistogramSaver::start("test");
        let older = h.clone();
        h.record_since(0, 1);
        saver.save(&path, &older);
        saver.save_now(&path, &h).unwrap();
        saver.save(&path, &older);
        assert_eq!(saver.finish(), 0);
        assert_eq!(LatencyHistogram::load(&path).unwrap().unwrap().count(), 51, "the synchronous save stays the file");
        let bad = HistogramSaver::start("test");
        bad.save(&dir.join("missing-dir").join("x.hdr"), &h);
        assert_eq!(bad.finish(), 1, "a failed save is counted");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A hop continues the file it finds, and its final save holds everything recorded, the queued saves
    /// notwithstanding.
    #[test]
    fn a_hop_is_loaded_continued_and_saved_at_the_end() {
        let dir = std::env::temp_dir().join(format!("selforg-hop-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("hop.hdr");
        let mut hop = HopLatency::load(path.clone()).unwrap();
        assert_eq!(hop.histogram().count(), 0, "no file: empty");
        hop.record_since(0, 1000);
        let saver = HistogramSaver::start("test");
        hop.save_now(&saver.immediate(), "test");
        assert_eq!(LatencyHistogram::load(&path).unwrap().unwrap().count(), 1);
        saver.finish_hops(&[&hop]).unwrap();
        let mut hop = HopLatency::load(path.clone()).unwrap();
        assert_eq!(hop.histogram().count(), 1, "a restart continues the file");
        hop.record_since(0, 2000);
        let saver = HistogramSaver::start("test");
        hop.queue(&saver);
        hop.record_since(0, 3000);
        saver.finish_hops(&[&hop]).unwrap();
        assert_eq!(LatencyHistogram::load(&path).unwrap().unwrap().count(), 3, "the final save is the file");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
