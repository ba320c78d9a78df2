//! The heartbeat of a process: proof that its main loop still turns, for its launcher (stall detection) and
//! for the processes downstream of it (the compensator flags nav degraded while an upstream one is stalled).
//!
//! # The file
//! `DIR/status/NAME.beat`, 64 bytes, rewritten in place with one `pwrite` on a file descriptor opened at
//! [`init`] (no allocation, no open, no rename per beat; `DIR/status/` is watched by the launcher for renames
//! and closed writes only, so a beat wakes nobody). Little-endian:
//!
//! | offset | field | meaning |
//! |---|---|---|
//! | 0 | `magic` | `b"SOHBEAT1"` (the layout's version) |
//! | 8 | `pid` u32 | the instance that writes it |
//! | 12 | `state` u32 | 0 running, 1 **finishing**: its main loop is over, it does its bounded end work and exits ([`finishing`]) |
//! | 16 | `beats` u64 | beats so far; **0 = not beaten yet since this instance started** |
//! | 24 | `last_beat_mono_ns` u64 | CLOCK_MONOTONIC of the last beat (of the start while `beats` = 0) |
//! | 32 | `timeout_ns` u64 | the heartbeat timeout this process was given (`SELFORG_HEARTBEAT_TIMEOUT_S`) |
//! | 40 | `period_ns` u64 | how often its writer looks at the loop's beats: [`look_every`]`(timeout)` |
//! | 48 | `started_mono_ns` u64 | CLOCK_MONOTONIC at [`init`] |
//! | 56 | `check` u64 | FNV-1a 64 of bytes 0..56 (a reader that races a write sees a mismatch and reads again) |
//!
//! The file describes itself: a reader judges a stall by the file's own timeout, so a process that reads
//! another's heartbeat needs no configuration (`age = now − last_beat_mono_ns > timeout_ns` ⇒ stalled, for
//! `beats` ≥ 1; CLOCK_MONOTONIC is one clock for every process of the machine).
//!
//! # Beating
//! [`beat`] is called from the main loop of each process: through `protocol::set_alive_hook` by every
//! `protocol::Waiter` wait (at its start and at least every 100 ms while it blocks), every send and a
//! blocked sender's retries, and directly by loops that wait without a Waiter (sensor-sim's pacing and its
//! subscriber wait). It only bumps a counter (a relaxed load and store, ≈ 1–2 ns): no clock, no system call on
//! the data path. A writer thread (normal priority, asleep in between) looks at the counter every
//! [`look_every`] (timeout / 16, at most 50 ms): if it moved since the previous look, the loop beat after that
//! look, and the writer writes the file with **the previous look's time** as `last_beat_mono_ns` — a lower
//! bound of the loop's last beat, so the file never says more than the loop did (a deadlocked or stopped loop
//! leaves it where it was while the writer goes on) and a stall is reported no later than its timeout after
//! the loop stopped. A look more than two look intervals + 100 ms after the previous one (the writer was
//! stopped with its process, or starved) credits nothing and starts over, so a change that may predate a
//! SIGSTOP is never taken for a beat after the SIGCONT. A write that blocks (ext4 updates the file's mtime in
//! its journal, which can wait on a commit under heavy I/O) never delays the loop.
//!
//! So for a loop that beats at least every `gap` (≤ 100 ms inside a Waiter; a few ms while samples flow) and
//! looks `l` apart: the age a reader sees is under `gap` + 2`l`; a stall is reported between timeout − `gap` −
//! 2`l` and the timeout after the loop stopped; and a stop shorter than timeout − 2`gap` − 3`l` is never
//! reported (0.2 s at the 0.5 s minimum timeout; 1.65 s at the default 2 s in the worst case, ≈ 1.85 s with
//! samples flowing) — a timeout ≥ [`MIN_TIMEOUT`] leaves room for that.
//!
//! A write that fails is logged (the first one and then every 1000th) and counted ([`write_errors`]); the
//! process goes on (its launcher then sees no beat and reports it stalled, which is the truth it can see).
//!
//! # Finishing
//! A process whose main loop is over and that does only its bounded end work before it exits (the recorder
//! writing the summary and the pictures) calls [`finishing`]: the writer writes the file once more with
//! `state` = 1 and the time of that call as `last_beat_mono_ns`, and writes nothing after. A reader then
//! does not count the missing beats as a stall ([`Beat::is_stalled_at`]); the launcher gives such a process
//! its start-up grace to exit.

use std::fs::File;
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::Duration;

/// The environment variable that carries a process's heartbeat timeout [s] (set by the launcher per process).
pub const TIMEOUT_ENV: &str = "SELFORG_HEARTBEAT_TIMEOUT_S";

/// The timeout of a process started without [`TIMEOUT_ENV`] (and the launcher's default).
pub const DEFAULT_TIMEOUT: Duration = Duration::from_secs(2);

/// How often the writer looks at the loop's beats: timeout / 16, at most 50 ms (a look costs an atomic load;
/// a write, one `pwrite`, only when the loop beat).
pub fn look_every(timeout: Duration) -> Duration {
    (timeout / 16).min(Duration::from_millis(50)).max(Duration::from_millis(1))
}

/// The smallest timeout that makes sense: two looks plus the longest wait between two beats of
/// an idle loop (a Waiter blocks ≤ 100 ms at a time) must stay well under it.
pub const MIN_TIMEOUT: Duration = Duration::from_millis(500);

/// The file's size [bytes].
pub const FILE_LEN: usize = 64;

const MAGIC: &[u8; 8] = b"SOHBEAT1";

/// Where a run directory keeps the heartbeat of `process`.
pub fn beat_path(run_dir: &Path, process: &str) -> PathBuf {
    run_dir.join("status").join(format!("{process}.beat"))
}

/// What goes wrong with a heartbeat file.
#[derive(Debug, thiserror::Error)]
pub enum HeartbeatError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not a heartbeat file: {why}")]
    Corrupt { path: PathBuf, why: String },
    #[error("{TIMEOUT_ENV}='{value}': {why}")]
    Env { value: String, why: String },
}

/// One reading of a heartbeat file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Beat {
    pub pid: u32,
    /// 0: the instance has not beaten yet since it started.
    pub beats: u64,
    pub last_beat_mono_ns: u64,
    pub timeout_ns: u64,
    pub period_ns: u64,
    pub started_mono_ns: u64,
    /// Its main loop is over ([`finishing`]); `last_beat_mono_ns` is when it said so.
    pub finishing: bool,
}

impl Beat {
    /// How long ago the last beat was [ns] at `now_mono_ns`.
    pub fn age_ns(&self, now_mono_ns: u64) -> u64 {
        now_mono_ns.saturating_sub(self.last_beat_mono_ns)
    }

    /// Beaten at least once, not finishing, and not within its own timeout before `now_mono_ns`.
    pub fn is_stalled_at(&self, now_mono_ns: u64) -> bool {
        self.beats > 0 && !self.finishing && self.age_ns(now_mono_ns) > self.timeout_ns
    }

    fn encode(&self) -> [u8; FILE_LEN] {
        let mut b = [0u8; FILE_LEN];
        b[0..8].copy_from_slice(MAGIC);
        b[8..12].copy_from_slice(&self.pid.to_le_bytes());
        b[12..16].copy_from_slice(&u32::from(self.finishing).to_le_bytes());
        for (at, v) in [
            (16, self.beats),
            (24, self.last_beat_mono_ns),
            (32, self.timeout_ns),
            (40, self.period_ns),
            (48, self.started_mono_ns),
        ] {
            b[at..at + 8].copy_from_slice(&v.to_le_bytes());
        }
        let check = fnv1a(&b[..56]);
        b[56..64].copy_from_slice(&check.to_le_bytes());
        b
    }

    fn decode(b: &[u8]) -> Result<Beat, String> {
        if b.len() != FILE_LEN {
            return Err(format!("{} bytes, not {FILE_LEN}", b.len()));
        }
        if &b[0..8] != MAGIC {
            return Err(format!("magic {:?}, not {:?}", &b[0..8], MAGIC));
        }
        let u64_at = |at: usize| u64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"));
        if u64_at(56) != fnv1a(&b[..56]) {
            return Err("check sum mismatch".into());
        }
        let finishing = match u32::from_le_bytes(b[12..16].try_into().expect("4 bytes")) {
            0 => false,
            1 => true,
            other => return Err(format!("state {other}, not 0 (running) or 1 (finishing)")),
        };
        Ok(Beat {
            finishing,
            pid: u32::from_le_bytes(b[8..12].try_into().expect("4 bytes")),
            beats: u64_at(16),
            last_beat_mono_ns: u64_at(24),
            timeout_ns: u64_at(32),
            period_ns: u64_at(40),
            started_mono_ns: u64_at(48),
        })
    }
}

fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
}

/// Reads `DIR/status/NAME.beat`: `Ok(None)` when there is none. A read that raced a write (check sum
/// mismatch) is read again, up to 3 times.
pub fn read_beat(run_dir: &Path, process: &str) -> Result<Option<Beat>, HeartbeatError> {
    read_beat_file(&beat_path(run_dir, process))
}

/// [`read_beat`] of a path.
pub fn read_beat_file(path: &Path) -> Result<Option<Beat>, HeartbeatError> {
    let mut why = String::new();
    for _ in 0..3 {
        let bytes = match std::fs::read(path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(source) => return Err(HeartbeatError::Io { path: path.to_path_buf(), source }),
        };
        match Beat::decode(&bytes) {
            Ok(beat) => return Ok(Some(beat)),
            Err(w) => why = w,
        }
    }
    Err(HeartbeatError::Corrupt { path: path.to_path_buf(), why })
}

/// The timeout in [`TIMEOUT_ENV`], or [`DEFAULT_TIMEOUT`] when it is not set.
pub fn timeout_from_env() -> Result<Duration, HeartbeatError> {
    match std::env::var(TIMEOUT_ENV) {
        Err(_) => Ok(DEFAULT_TIMEOUT),
        Ok(value) => {
            let err = |why: String| HeartbeatError::Env { value: value.clone(), why };
            let s: f64 = value.trim().parse().map_err(|_| err("not a number".into()))?;
            if !(s.is_finite() && s >= MIN_TIMEOUT.as_secs_f64()) {
                return Err(err(format!("must be finite and >= {} s", MIN_TIMEOUT.as_secs_f64())));
            }
            Ok(Duration::from_secs_f64(s))
        }
    }
}

/// What the loop and the writer thread share.
#[derive(Debug)]
struct Shared {
    /// Bumped by every [`Heartbeat::beat`] (wrapping; only its changes mean anything).
    calls: AtomicU64,
    /// Set by [`Heartbeat::finishing`].
    finishing: AtomicBool,
    beats_written: AtomicU64,
    write_errors: AtomicU64,
    stop: AtomicBool,
}

/// One process's heartbeat: [`Heartbeat::beat`] for its loop, and the writer thread that keeps the file
/// (stopped and joined on drop).
#[derive(Debug)]
pub struct Heartbeat {
    shared: Arc<Shared>,
    period: Duration,
    writer: Option<std::thread::JoinHandle<()>>,
}

/// The file and what it says besides the beats.
struct BeatFile {
    process: String,
    path: PathBuf,
    file: File,
    pid: u32,
    timeout_ns: u64,
    period_ns: u64,
    started_mono_ns: u64,
}

impl BeatFile {
    fn write(&self, beats: u64, at_ns: u64, finishing: bool) -> std::io::Result<()> {
        let bytes = Beat {
            finishing,
            pid: self.pid,
            beats,
            last_beat_mono_ns: at_ns,
            timeout_ns: self.timeout_ns,
            period_ns: self.period_ns,
            started_mono_ns: self.started_mono_ns,
        }
        .encode();
        // SAFETY: a valid fd we own and a buffer of FILE_LEN bytes.
        let n = unsafe { libc::pwrite(self.file.as_raw_fd(), bytes.as_ptr().cast(), FILE_LEN, 0) };
        match n {
            n if n == FILE_LEN as isize => Ok(()),
            n if n < 0 => Err(std::io::Error::last_os_error()),
            n => Err(std::io::Error::other(format!("short write: {n} of {FILE_LEN} bytes"))),
        }
    }
}

impl Heartbeat {
    /// Creates (or replaces) `path` with `beats` = 0 (not beaten yet) and starts the writer thread.
    pub fn start(path: &Path, process: &str, timeout: Duration) -> Result<Heartbeat, HeartbeatError> {
        let io = |source| HeartbeatError::Io { path: path.to_path_buf(), source };
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).map_err(io)?;
        }
        let file = std::fs::OpenOptions::new().create(true).write(true).truncate(true).open(path).map_err(io)?;
        let timeout_ns = timeout.as_nanos().min(u128::from(u64::MAX)) as u64;
        let out = BeatFile {
            process: process.to_string(),
            path: path.to_path_buf(),
            file,
            pid: std::process::id(),
            timeout_ns,
            period_ns: look_every(timeout).as_nanos() as u64,
            started_mono_ns: crate::status::monotonic_ns(),
        };
        out.write(0, out.started_mono_ns, false).map_err(io)?;
        let period = Duration::from_nanos(out.period_ns);
        let shared = Arc::new(Shared {
            calls: AtomicU64::new(0),
            finishing: AtomicBool::new(false),
            beats_written: AtomicU64::new(0),
            write_errors: AtomicU64::new(0),
            stop: AtomicBool::new(false),
        });
        let seen = Arc::clone(&shared);
        let writer = std::thread::Builder::new()
            .name("heartbeat".into())
            .spawn(move || {
                let mut calls_seen = seen.calls.load(Ordering::Relaxed);
                let mut look_ns = out.started_mono_ns;
                while !seen.stop.load(Ordering::Acquire) {
                    std::thread::park_timeout(period);
                    let now_ns = crate::status::monotonic_ns();
                    if seen.finishing.load(Ordering::Acquire) {
                        let beats = seen.beats_written.load(Ordering::Relaxed) + 1;
                        if let Err(e) = out.write(beats, now_ns, true) {
                            crate::log::line(
                                &out.process,
                                &format!("warning: cannot write the heartbeat {}: {e}", out.path.display()),
                            );
                        }
                        seen.beats_written.store(beats, Ordering::Relaxed);
                        return;
                    }
                    let calls = seen.calls.load(Ordering::Relaxed);
                    // A look this late: the writer itself was stopped (with its process) or starved.
                    let fresh = now_ns.saturating_sub(look_ns) <= 2 * out.period_ns + 100_000_000;
                    if calls != calls_seen && fresh {
                        // The loop beat after the previous look (see the module docs).
                        let beats = seen.beats_written.load(Ordering::Relaxed) + 1;
                        match out.write(beats, look_ns, false) {
                            Ok(()) => seen.beats_written.store(beats, Ordering::Relaxed),
                            Err(e) => {
                                let n = seen.write_errors.fetch_add(1, Ordering::Relaxed) + 1;
                                if n == 1 || n.is_multiple_of(1000) {
                                    crate::log::line(
                                        &out.process,
                                        &format!(
                                            "warning: cannot write the heartbeat {} ({n} failures): {e}",
                                            out.path.display()
                                        ),
                                    );
                                }
                            }
                        }
                    }
                    calls_seen = calls;
                    look_ns = now_ns;
                }
            })
            .map_err(io)?;
        Ok(Heartbeat { shared, period, writer: Some(writer) })
    }

    /// How often the writer looks ([`look_every`]): the file is rewritten at most this often.
    pub fn period(&self) -> Duration {
        self.period
    }

    /// Beats: bumps the counter the writer looks at (see the module docs). A lost increment when two threads
    /// beat at once does not matter: any change is a beat.
    #[inline]
    pub fn beat(&self) {
        let calls = &self.shared.calls;
        calls.store(calls.load(Ordering::Relaxed).wrapping_add(1), Ordering::Relaxed);
    }

    /// The main loop is over: the file says so once more and is not written after (see the module docs).
    pub fn finishing(&self) {
        self.shared.finishing.store(true, Ordering::Release);
        if let Some(writer) = &self.writer {
            writer.thread().unpark();
        }
    }

    /// Beats written to the file so far.
    pub fn beats_written(&self) -> u64 {
        self.shared.beats_written.load(Ordering::Relaxed)
    }

    /// Failed writes so far.
    pub fn write_errors(&self) -> u64 {
        self.shared.write_errors.load(Ordering::Relaxed)
    }
}

impl Drop for Heartbeat {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Release);
        if let Some(writer) = self.writer.take() {
            writer.thread().unpark();
            let _ = writer.join();
        }
    }
}

static GLOBAL: OnceLock<Heartbeat> = OnceLock::new();

/// Creates this process's heartbeat `DIR/status/NAME.beat` with the timeout in [`TIMEOUT_ENV`] and starts its
/// writer. Call once, first thing in `main` (beside `runtime::status::init`); later calls are ignored. Never
/// fails the process: an error is logged and the process runs without a heartbeat (its launcher then does not
/// watch it).
pub fn init(run_dir: &Path, process: &str) {
    if GLOBAL.get().is_some() {
        return;
    }
    let timeout = timeout_from_env().unwrap_or_else(|e| {
        crate::log::line(process, &format!("warning: {e}; heartbeat timeout {} s", DEFAULT_TIMEOUT.as_secs_f64()));
        DEFAULT_TIMEOUT
    });
    match Heartbeat::start(&beat_path(run_dir, process), process, timeout) {
        Ok(hb) => {
            let _ = GLOBAL.set(hb);
        }
        Err(e) => crate::log::line(process, &format!("warning: no heartbeat: {e}")),
    }
}

/// This process's beat ([`Heartbeat::beat`] of the one [`init`] created; nothing before [`init`]).
#[inline]
pub fn beat() {
    if let Some(hb) = GLOBAL.get() {
        hb.beat();
    }
}

/// This process's main loop is over; it only finishes its bounded end work and exits
/// ([`Heartbeat::finishing`]).
pub fn finishing() {
    if let Some(hb) = GLOBAL.get() {
        hb.finishing();
    }
}

/// Failed writes of this process's heartbeat so far.
pub fn write_errors() -> u64 {
    GLOBAL.get().map_or(0, Heartbeat::write_errors)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("selforg-heartbeat-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    /// Waits (≤ 2 s) until the file says `beats`.
    fn wait_for(dir: &Path, beats: u64) -> Beat {
        let until = std::time::Instant::now() + Duration::from_secs(2);
        loop {
            let b = read_beat(dir, "probe").unwrap().unwrap();
            if b.beats >= beats || std::time::Instant::now() > until {
                return b;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    #[test]
    fn the_file_says_what_the_loop_did() {
        let dir = temp("period");
        let hb = Heartbeat::start(&beat_path(&dir, "probe"), "probe", Duration::from_millis(400)).unwrap();
        assert_eq!(hb.period(), Duration::from_millis(25));
        let b0 = read_beat(&dir, "probe").unwrap().unwrap();
        assert_eq!((b0.pid, b0.beats, b0.timeout_ns, b0.period_ns), (std::process::id(), 0, 400_000_000, 25_000_000));
        assert_eq!(look_every(Duration::from_secs(2)), Duration::from_millis(50));
        assert_eq!(b0.last_beat_mono_ns, b0.started_mono_ns);
        assert!(
            !b0.is_stalled_at(b0.started_mono_ns + 10_000_000_000),
            "not beaten yet: never 'stalled' by the file alone"
        );
        // No beat: the writer writes nothing, however long it runs.
        std::thread::sleep(Duration::from_millis(250));
        assert_eq!(read_beat(&dir, "probe").unwrap().unwrap().beats, 0);
        // Many beats within one period: one write, stamped with the writer's look before them (≤ 1 period,
        // plus scheduling, before the beats).
        for _ in 0..100_000 {
            hb.beat();
        }
        let beaten = crate::status::monotonic_ns();
        let b1 = wait_for(&dir, 1);
        assert_eq!(b1.beats, 1, "{b1:?}");
        assert!(b1.last_beat_mono_ns <= beaten && beaten - b1.last_beat_mono_ns < 150_000_000, "{b1:?} vs {beaten}");
        // The loop stops beating: the file stays where the loop left it, and is stalled by its own timeout.
        std::thread::sleep(Duration::from_millis(300));
        let b = read_beat(&dir, "probe").unwrap().unwrap();
        assert_eq!(b, b1);
        assert!(!b.is_stalled_at(b.last_beat_mono_ns + 400_000_000));
        assert!(b.is_stalled_at(b.last_beat_mono_ns + 400_000_001));
        hb.beat();
        let before = crate::status::monotonic_ns();
        let b2 = wait_for(&dir, 2);
        assert_eq!(b2.beats, 2);
        assert!(b2.last_beat_mono_ns <= before && before - b2.last_beat_mono_ns < 150_000_000, "{b2:?} vs {before}");
        assert_eq!(hb.write_errors(), 0);
        // Finishing: said at once, never stalled after, never written again.
        let said = crate::status::monotonic_ns();
        hb.finishing();
        let b3 = wait_for(&dir, 3);
        assert!(b3.finishing && b3.last_beat_mono_ns >= said, "{b3:?}");
        assert!(!b3.is_stalled_at(b3.last_beat_mono_ns + 10_000_000_000));
        hb.beat();
        std::thread::sleep(Duration::from_millis(250));
        assert_eq!(read_beat(&dir, "probe").unwrap().unwrap(), b3);
        drop(hb);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_call_costs_little() {
        let dir = temp("cost");
        let hb = Heartbeat::start(&beat_path(&dir, "probe"), "probe", Duration::from_secs(2)).unwrap();
        let n = 2_000_000u32;
        let t = std::time::Instant::now();
        for _ in 0..n {
            std::hint::black_box(&hb).beat();
        }
        let per_call_ns = t.elapsed().as_nanos() as f64 / f64::from(n);
        eprintln!("beat(): {per_call_ns:.1} ns per call");
        // The bound leaves room for a debug build and a loaded machine.
        assert!(per_call_ns < 500.0, "{per_call_ns} ns per beat() call");
        drop(hb);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn absent_torn_and_foreign_files() {
        let dir = temp("bad");
        assert!(read_beat(&dir, "none").unwrap().is_none());
        std::fs::create_dir_all(dir.join("status")).unwrap();
        std::fs::write(beat_path(&dir, "short"), b"SOHBEAT1").unwrap();
        let e = read_beat(&dir, "short").unwrap_err().to_string();
        assert!(e.contains("short.beat") && e.contains("8 bytes"), "{e}");
        let mut bytes = Beat {
            pid: 1,
            beats: 2,
            last_beat_mono_ns: 3,
            timeout_ns: 4,
            period_ns: 1,
            started_mono_ns: 0,
            finishing: false,
        }
        .encode();
        bytes[20] ^= 1;
        std::fs::write(beat_path(&dir, "torn"), bytes).unwrap();
        let e = read_beat(&dir, "torn").unwrap_err().to_string();
        assert!(e.contains("check sum"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn round_trip() {
        let b = Beat {
            pid: 42,
            beats: 7,
            last_beat_mono_ns: 123,
            timeout_ns: 2_000_000_000,
            period_ns: 500_000_000,
            started_mono_ns: 100,
            finishing: false,
        };
        assert_eq!(Beat::decode(&b.encode()), Ok(b));
        let f = Beat { finishing: true, ..b };
        assert_eq!(Beat::decode(&f.encode()), Ok(f));
    }
}
