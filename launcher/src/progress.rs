//! Progress while a run goes on: simulated time, samples per second, cycle, mode and the time left.
//!
//! Read from what the processes publish for it: sensor-sim's status ([`SensorStatus`]: `next_seq`, `next_t_s`,
//! every 100 ms of wall time) and the estimator's ([`EstimatorStatus`]: `cycle`, `active_mask`); the recorder's
//! `DIR/progress.json` ([`records::progress::Progress`]), if there is one, is preferred (`samples`, `sim_t_s`,
//! `cycles`, `mode`: what has been recorded). Samples per second is the rate since the previous line; the time
//! left is (samples left) / (that rate). On a terminal the line is rewritten in place a few times a second;
//! otherwise a line is printed every few seconds.

use runtime::{EstimatorStatus, RunDir, SensorStatus};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// How often a line is shown.
pub const TERMINAL_EVERY: Duration = Duration::from_millis(250);
pub const LOG_EVERY: Duration = Duration::from_secs(5);

/// The process whose [`SensorStatus`] is the run's progress in samples and simulated time.
const SENSOR: &str = "sensor-sim";

/// What the run's files say right now.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Snapshot {
    pub samples: Option<u64>,
    pub t_s: Option<f64>,
    pub cycle: Option<u64>,
    /// True: the full mode (all eight parameters active).
    pub full: Option<bool>,
}

/// sensor-sim's progress ([`SensorStatus`]), if it has written one.
pub fn sensor_progress(run_dir: &Path) -> Option<SensorStatus> {
    SensorStatus::read(&RunDir::new(run_dir), SENSOR).ok()?
}

/// The estimator's progress ([`EstimatorStatus`]), if it has written one.
pub fn estimator_progress(run_dir: &Path) -> Option<EstimatorStatus> {
    EstimatorStatus::read(&RunDir::new(run_dir)).ok()?
}

impl Snapshot {
    pub fn read(run_dir: &Path) -> Snapshot {
        let mut s = Snapshot::default();
        if let Some(sensor) = sensor_progress(run_dir) {
            s.samples = Some(sensor.next_seq);
            s.t_s = Some(sensor.next_t_s);
        }
        if let Some(estimator) = estimator_progress(run_dir) {
            s.cycle = Some(estimator.cycle);
            s.full = Some(estimator.full());
        }
        if let Ok(Some(p)) = records::progress::read_progress(run_dir) {
            s.samples = Some(p.samples);
            s.t_s = p.sim_t_s.or(s.t_s);
            s.cycle = Some(p.cycles);
            s.full = p.mode.map(|m| m == "full").or(s.full);
        }
        s
    }
}

/// The progress display of one run.
pub struct Progress {
    run_dir: PathBuf,
    total_samples: u64,
    duration_s: f64,
    terminal: bool,
    every: Duration,
    last: Option<(Instant, u64)>,
    next_at: Instant,
    shown: bool,
}

impl Progress {
    /// `terminal`: rewrite one line in place (stderr is a terminal) rather than print a line every few seconds.
    pub fn new(run_dir: &Path, total_samples: u64, duration_s: f64, terminal: bool) -> Progress {
        let every = if terminal { TERMINAL_EVERY } else { LOG_EVERY };
        Progress {
            run_dir: run_dir.to_path_buf(),
            total_samples,
            duration_s,
            terminal,
            every,
            last: None,
            next_at: Instant::now() + every,
            shown: false,
        }
    }

    pub fn due(&self) -> Instant {
        self.next_at
    }

    /// Shows a line if one is due.
    pub fn tick(&mut self, now: Instant) {
        if now < self.next_at {
            return;
        }
        self.next_at = now + self.every;
        let snap = Snapshot::read(&self.run_dir);
        let Some(samples) = snap.samples else { return };
        let rate =
            self.last.map(|(at, n)| samples.saturating_sub(n) as f64 / now.duration_since(at).as_secs_f64().max(1e-3));
        self.last = Some((now, samples));
        let line = format_line(&snap, rate, self.total_samples, self.duration_s);
        if self.terminal {
            eprint!("\r\x1b[K{line}");
        } else {
            eprintln!("selforg: {line}");
        }
        self.shown = true;
    }

    /// Clears the rewritten line before the final output.
    pub fn finish(&mut self) {
        if self.terminal && self.shown {
            eprint!("\r\x1b[K");
        }
        self.shown = false;
    }
}

/// `sim 3.50 h of 24.00 h (14.6 %), 12 345 samples/s, cycle 3 (full), 1 m 12 s left`.
pub fn format_line(s: &Snapshot, rate: Option<f64>, total_samples: u64, duration_s: f64) -> String {
    let t_h = s.t_s.unwrap_or(0.0) / 3600.0;
    let done = s.samples.unwrap_or(0);
    let pct = if total_samples > 0 { 100.0 * done as f64 / total_samples as f64 } else { 0.0 };
    let mut line = format!("sim {t_h:.2} h of {:.2} h ({pct:.1} %)", duration_s / 3600.0);
    if let Some(r) = rate {
        line.push_str(&format!(", {r:.0} samples/s"));
    }
    if let Some(c) = s.cycle {
        let mode = match s.full {
            Some(true) => "full",
            Some(false) => "reduced",
            None => "?",
        };
        line.push_str(&format!(", cycle {c} ({mode})"));
    }
    match rate {
        Some(r) if r > 0.0 => {
            let left_s = total_samples.saturating_sub(done) as f64 / r;
            line.push_str(&format!(", {} left", duration_text(left_s)));
        }
        _ => {}
    }
    line
}

/// 75 → "1 m 15 s", 7300 → "2 h 01 m".
pub fn duration_text(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    match s {
        0..60 => format!("{s} s"),
        60..3600 => format!("{} m {:02} s", s / 60, s % 60),
        _ => format!("{} h {:02} m", s / 3600, s / 60 % 60),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_line() {
        let s = Snapshot { samples: Some(43_200), t_s: Some(43_200.0), cycle: Some(12), full: Some(false) };
        assert_eq!(
            format_line(&s, Some(100_000.0), 86_400, 86_400.0),
            "sim 12.00 h of 24.00 h (50.0 %), 100000 samples/s, cycle 12 (reduced), 0 s left"
        );
        assert_eq!(format_line(&s, None, 86_400, 86_400.0), "sim 12.00 h of 24.00 h (50.0 %), cycle 12 (reduced)");
        assert_eq!(duration_text(75.0), "1 m 15 s");
        assert_eq!(duration_text(7300.0), "2 h 01 m");
    }
}
