//! `DIR/summary.json`: the run in one file — completeness, whether the estimation loop closed, cycles, mode
//! switches with their reasons, navigation error against truth, sample counts, latency per hop, wall time,
//! restarts and faults, and (after `bridge merge`) the bridges of a run split over hosts.
//!
//! [`Summary`] is the file's one type: the recorder writes it ([`write_summary`]), `recorder report`, `bridge
//! merge`, the benchmarks and the tests read it ([`read_summary`]). Numbers that are not finite are written as
//! `null` and read back as NaN (or `None` where the field is an `Option`).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::RecordError;
use crate::keyed::{Keyed, nan_if_null};
use crate::launcher::{Faults, Injected, Restart};
use crate::loop_warnings::{LoopWarnings, PriorResets};

/// The file name in the run directory.
pub const SUMMARY_JSON: &str = "summary.json";

/// Why the recorder stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EndReason {
    /// Nav for every sample and an estimate for every cycle arrived.
    Complete,
    /// The last sample had arrived, then nothing new for the grace period.
    GraceTimeout,
    /// Before the last sample, nothing at all arrived for the idle timeout.
    IdleTimeout,
    /// SIGINT / SIGTERM (or `protocol::request_stop`).
    Stopped,
}

/// What a complete run delivers: nav for every sample `0..samples` and an estimate for every cycle
/// `0..cycles`, over `duration_s` of simulated time (the pictures' time axis, not in the file).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Expected {
    /// `Scenario::sample_count()`.
    pub samples: u64,
    /// `Scenario::cycle_count()`.
    pub cycles: u64,
    /// The scenario's `duration_s` \[s\].
    #[serde(skip)]
    pub duration_s: f64,
}

/// The recorder's counts in `samples`: what arrived and what was lost.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SampleCounts {
    /// Raw samples received (duplicates included).
    pub raw: u64,
    /// Truth samples received.
    pub truth: u64,
    /// Nav samples received (duplicates included).
    pub nav: u64,
    /// Estimates received (duplicates included).
    pub estimates: u64,
    /// Mode commands received (duplicates included).
    pub mode_commands: u64,
    /// `raw_gaps + raw_without_nav`.
    pub lost: u64,
    /// Sequence numbers below the largest raw `seq` never received as raw.
    pub raw_gaps: u64,
    /// Raw samples received for which no nav sample arrived.
    pub raw_without_nav: u64,
    /// Samples `0..expected.samples` without a nav sample.
    pub nav_missing: u64,
    /// Nav samples flagged degraded (duplicates not counted).
    pub degraded: u64,
    /// Nav samples recorded without a matching truth sample.
    pub nav_without_truth: u64,
    /// Truth samples that matched no nav sample.
    pub truth_without_nav: u64,
    /// Raw samples received again with a `seq` already seen.
    pub raw_duplicates: u64,
    /// Nav samples received again with a `seq` already seen (ignored).
    pub nav_duplicates: u64,
    /// Estimates received again for a cycle already seen (the later one is kept).
    pub estimate_duplicates: u64,
    /// Latency stamps in the future of the recorder's clock (counted, not recorded).
    pub negative_latency: u64,
}

/// `samples.gated`: readings rejected by the meters' per-sample gate over the run, per meter.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Gated {
    pub velocity: u64,
    pub angle: u64,
    pub position: u64,
}

/// `samples`: the recorder's counts with `gated` added (the counts' keys stay at the top).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Samples {
    #[serde(flatten)]
    pub counts: SampleCounts,
    pub gated: Gated,
}

impl std::ops::Deref for Samples {
    type Target = SampleCounts;
    fn deref(&self) -> &SampleCounts {
        &self.counts
    }
}

/// One meter's part of `cycles[].meters`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeterCycle {
    /// `nominal`, `reweighted`, `excluded` (`unknown` for another code).
    pub state: String,
    #[serde(deserialize_with = "nan_if_null")]
    pub sigma_used: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub sigma_nominal: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub sigma_estimated: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub nu: f64,
    /// The expected χ² of the meter's residuals.
    #[serde(deserialize_with = "nan_if_null")]
    pub dof: f64,
    /// Λ of the noise test.
    #[serde(deserialize_with = "nan_if_null")]
    pub llr_noise: f64,
    /// Λ of the collapse test.
    #[serde(deserialize_with = "nan_if_null")]
    pub llr_collapse: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub threshold_low: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub threshold_high: f64,
    pub rows_used: u64,
    pub samples_gated: u64,
    pub samples_seen: u64,
    /// `excluded`, `reweighted` or `readmitted`, when the cycle decided one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub event: Option<String>,
    /// Its reason (see [`MeterEventRecord::reason`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

/// `cycles[].meters`: in use, re-formed parameters, degraded, and per meter its state, σ and tests.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CycleMeters {
    /// Names of the meters in use.
    pub in_use: Vec<String>,
    /// SI names of the parameters the re-formed problem dropped.
    pub reformed_dropped: Vec<String>,
    pub degraded: bool,
    pub velocity: MeterCycle,
    pub angle: MeterCycle,
    pub position: MeterCycle,
}

impl CycleMeters {
    /// The meters in `velocity`, `angle`, `position` order, with their names.
    pub fn by_name(&self) -> [(&'static str, &MeterCycle); 3] {
        [("velocity", &self.velocity), ("angle", &self.angle), ("position", &self.position)]
    }
}

/// One entry of `cycles`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CycleSummary {
    /// `Estimate::cycle`.
    pub index: u64,
    /// Cycle start \[s\].
    pub t0_s: f64,
    /// Cycle end \[s\].
    pub t1_s: f64,
    /// `full` or `reduced`.
    pub mode: String,
    /// ΔF of the active parameters, relative to t0, by SI name (SI units of each parameter); `None`: not finite.
    pub estimate: Keyed<Option<f64>>,
    /// 1σ of ΔF of the active parameters, by SI name; `None`: not finite (no solution).
    pub sigma: Keyed<Option<f64>>,
    /// The cumulative compensation after the cycle, all eight parameters by SI name.
    pub compensation: Keyed<Option<f64>>,
    /// Rank of the information matrix.
    pub rank: u8,
    /// Scalar measurements in the cycle.
    pub n_measurements: u64,
    /// Weighted residual sum of squares (dimensionless).
    #[serde(deserialize_with = "nan_if_null")]
    pub residual_chi2: f64,
    /// Its degrees of freedom.
    #[serde(deserialize_with = "nan_if_null")]
    pub dof: f64,
    /// Id of the compensation state after the cycle.
    pub compensation_id: u64,
    /// Last mode command applied (0 = none).
    pub mode_command_seq: u64,
    /// The meters.
    pub meters: CycleMeters,
}

/// A mode switch seen in the estimates: cycle `cycle` was the first one estimated in mode `to`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Switch {
    /// The first cycle in the new mode.
    pub cycle: u64,
    /// Its start t0 \[s\] (simulated): the switch takes effect there.
    pub t_s: f64,
    /// Mode of the cycle before (`full` / `reduced`).
    pub from: String,
    /// Mode of this cycle.
    pub to: String,
    /// `seq` of the mode command the estimator says it applied (`Estimate::mode_command_seq`), if any.
    pub command_seq: Option<u64>,
    /// Cycle whose estimate triggered the command, if the command was received.
    pub decided_at_cycle: Option<u64>,
    /// Why: the supervisor's `reason` from `decisions.jsonl` if it is there, else a text made of the command's
    /// fields, else a note that no command is known.
    pub reason: String,
}

/// One entry of `meter_events`: a meter's exclusion, re-weighting or re-admission.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeterEventRecord {
    pub cycle: u64,
    /// End of the cycle the event was decided at \[s\].
    pub t_s: f64,
    pub meter: String,
    /// "excluded", "reweighted" or "readmitted".
    pub event: String,
    /// "noise", "noise_excessive", "collapse", "dead", "gated" or "passed".
    pub reason: String,
    /// Λ of the deciding variance test (noise, collapse; passed: the noise test's); dead: seconds from the last
    /// reading to the cycle end (∞ never read: JSON null); gated: the rejected fraction.
    #[serde(deserialize_with = "nan_if_null")]
    pub statistic: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub sigma_nominal: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub sigma_estimated: f64,
}

/// RMS and max of the position and velocity error over a run (NaN, `null` in the file, without samples).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NavErrorReport {
    /// √(mean of the squared position error) \[m\].
    #[serde(deserialize_with = "nan_if_null")]
    pub position_rms_m: f64,
    /// √(mean of δr_N² + δr_E²) \[m\]: the horizontal position error, the figure to compare across models
    /// (the Schuler channel is the north axis with no east error, so there it equals `position_rms_m`).
    #[serde(deserialize_with = "nan_if_null")]
    pub horizontal_position_rms_m: f64,
    /// Largest |position error| \[m\].
    #[serde(deserialize_with = "nan_if_null")]
    pub position_max_m: f64,
    /// √(mean of the squared velocity error) \[m/s\].
    #[serde(deserialize_with = "nan_if_null")]
    pub velocity_rms_mps: f64,
    /// Largest |velocity error| \[m/s\].
    #[serde(deserialize_with = "nan_if_null")]
    pub velocity_max_mps: f64,
    /// Samples these are computed over (nav samples with a matching truth sample).
    pub samples: u64,
}

/// `nav_error`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NavErrorSection {
    /// The INS alone: truth `error_position_m` / `error_velocity_mps`.
    pub uncompensated: NavErrorReport,
    /// The compensated solution: nav − true vehicle motion, all samples.
    pub compensated: NavErrorReport,
    /// The compensated solution over the samples not flagged degraded.
    pub compensated_nominal: NavErrorReport,
}

/// One histogram's quantiles \[µs\] and count.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quantiles {
    pub p50: f64,
    pub p90: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
    pub count: u64,
}

impl Quantiles {
    /// p50, p90, p99, p99.9 and max of `h` (recorded in ns) in µs, and its count.
    pub fn of(h: &hdrhistogram::Histogram<u64>) -> Quantiles {
        let us = |ns: u64| ns as f64 / 1000.0;
        Quantiles {
            p50: us(h.value_at_quantile(0.5)),
            p90: us(h.value_at_quantile(0.9)),
            p99: us(h.value_at_quantile(0.99)),
            p999: us(h.value_at_quantile(0.999)),
            max: us(h.max()),
            count: h.len(),
        }
    }
}

/// One entry of `latency_us`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HopLatency {
    #[serde(flatten)]
    pub quantiles: Quantiles,
    /// What crosses the hop in a complete run ([`crate::Hop::expected_count`]); `None` for a hop not known.
    pub expected_count: Option<u64>,
    /// The recorder's own hops: stamps after the reception time, counted, not recorded (`count + negative` is
    /// what crossed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub negative: Option<u64>,
    /// Added by `bridge merge`: the host whose histogram it is, when not the recorder's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub host: Option<String>,
}

/// Counters of one service on one bridge (`stats/bridge.json` → `services`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ServiceCounts {
    /// Exported: samples taken from iceoryx2 and put on zenoh.
    pub sent: u64,
    /// Exported: frames served again to a peer's replay query.
    pub replayed_to_peer: u64,
    /// Exported: waits of a lossless service for an absent peer.
    pub held_back: u64,
    /// Imported: frames received (live and replayed).
    pub received: u64,
    /// Imported: frames received through a replay query.
    pub replayed_from_peer: u64,
    /// Imported: samples published into iceoryx2.
    pub published: u64,
    /// Imported: frames already published, dropped.
    pub duplicates: u64,
    /// Imported: sequence numbers the peer no longer had when asked: lost.
    pub lost: u64,
    /// Imported: samples skipped when joining a peer instance.
    pub skipped_at_join: u64,
    /// Imported: frames refused.
    pub refused: u64,
}

/// Who wrote a `stats/bridge.json`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct BridgeIdentity {
    /// This host's name.
    pub host: String,
    /// The peer host's name.
    pub peer: String,
    /// This bridge's instance id (16 hex digits).
    pub instance: String,
    /// Interval ticks of its bus that found a sample waiting without a wake-up.
    pub tick_found_data: u64,
}

/// `DIR/stats/bridge.json`: a bridge's counters (services with any traffic only).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BridgeStats {
    /// Per service (its short name).
    pub services: Keyed<ServiceCounts>,
    /// Times the peer host's liveliness token appeared.
    pub peer_up: u64,
    /// Times it disappeared.
    pub peer_down: u64,
    /// Wall time the peer was absent after it was first seen \[s\].
    pub peer_absent_s: f64,
    /// The first refusal's message (the rest are counted).
    pub first_refusal: Option<String>,
    /// The bridge's peak resident memory \[KiB\].
    pub max_rss_kib: u64,
    #[serde(flatten)]
    pub identity: BridgeIdentity,
}

/// The file name of a bridge's counters in `DIR/stats/`.
pub const BRIDGE_STATS_JSON: &str = "bridge.json";

/// `dir/stats/bridge.json` read; `None` when absent.
pub fn read_bridge_stats(dir: &Path) -> Result<Option<BridgeStats>, RecordError> {
    let path = dir.join("stats").join(BRIDGE_STATS_JSON);
    match std::fs::read(&path) {
        Ok(bytes) => serde_json::from_slice(&bytes).map(Some).map_err(|source| RecordError::Json { path, source }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(RecordError::io(path)(e)),
    }
}

/// One direction of a service in `bridge.latency_us`: the bridge's latency \[µs\].
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct BridgeLatency {
    /// Sending bridge → receiving bridge's publication.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub link: Option<Quantiles>,
    /// The payload's own send stamp → that publication.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub origin: Option<Quantiles>,
}

/// `bridge` in a merged summary ([`Summary::bridge`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BridgeSection {
    /// Per host its `stats/bridge.json` as written by its bridge (`null` if absent).
    pub hosts: Keyed<Option<BridgeStats>>,
    /// Per service and direction (`"estimate a->b"`).
    pub latency_us: Keyed<BridgeLatency>,
    /// `lost` summed over hosts and services.
    pub lost: u64,
    /// `refused` summed over hosts and services.
    pub refused: u64,
}

/// A fault of the scenario, as written to `scenario_faults`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScenarioFault {
    /// Start \[s\].
    pub at_s: f64,
    /// SI name of the parameter.
    pub param: String,
    /// Step \[SI unit of the parameter\].
    pub step: f64,
    /// Ramp \[SI unit per s\].
    pub ramp_per_s: f64,
    /// End of the ramp \[s\], null if none.
    pub until_s: Option<f64>,
}

/// The whole `summary.json` (key order as written).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// The scenario file.
    pub scenario: String,
    /// Nav for every sample and an estimate for every cycle arrived.
    pub complete: bool,
    /// Why the recorder stopped.
    pub end: EndReason,
    /// What a complete run delivers.
    pub expected: Expected,
    /// Wall time from the recorder's (latest) start to the summary \[s\].
    pub wall_s: f64,
    /// Starts of the recorder in this run (> 1: it was restarted and continued its records).
    pub recorder_starts: u32,
    /// Whether the estimation loop closed: cycles without a solution, mode commands refused, cycles the
    /// supervisor did not answer, decisions taken on an estimate without a solution, each with its count and
    /// first occurrence; each kind with a count is a line of `warnings` too.
    pub loop_warnings: LoopWarnings,
    /// Cycles solved with the scenario's prior because their data contradicted the carried one (information).
    pub prior_resets: PriorResets,
    /// Per cycle, in cycle order.
    pub cycles: Vec<CycleSummary>,
    /// Mode switches.
    pub switches: Vec<Switch>,
    /// The meters' exclusions, re-weightings and re-admissions.
    pub meter_events: Vec<MeterEventRecord>,
    /// Navigation error against truth; `null` in a run without truth (a replayed record or real data), with
    /// the reason in `nav_error_absent`.
    pub nav_error: Option<NavErrorSection>,
    /// Why `nav_error` is `null` (absent from the file when there is truth).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nav_error_absent: Option<String>,
    /// Counts, with the readings the meters' gate rejected (`gated`).
    pub samples: Samples,
    /// Latency per hop \[µs\] by file stem.
    pub latency_us: Keyed<HopLatency>,
    /// `DIR/restarts.json` as written by the launcher, else `[]`.
    pub restarts: Vec<Restart>,
    /// `DIR/faults.json` as written by the launcher, else empty.
    pub faults: Faults,
    /// The lines of `DIR/faults.jsonl` (the launcher's injected faults, in the order they happened), else `[]`.
    pub injected_faults: Vec<Injected>,
    /// The faults of the scenario file.
    pub scenario_faults: Vec<ScenarioFault>,
    /// The loop warnings as lines, then files that could not be read or parsed (their defaults were used) and a
    /// restarted recorder's limits.
    pub warnings: Vec<String>,
    /// The bridges of a run split over hosts, added by `bridge merge`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bridge: Option<BridgeSection>,
}

impl Summary {
    /// The restarts in `restarts`.
    pub fn restart_count(&self) -> usize {
        self.restarts.len()
    }
}

/// `path` (a `summary.json`) read.
pub fn read_summary_file(path: &Path) -> Result<Summary, RecordError> {
    let bytes = std::fs::read(path).map_err(RecordError::io(path))?;
    serde_json::from_slice(&bytes).map_err(|source| RecordError::Json { path: path.to_path_buf(), source })
}

/// `dir/summary.json` read.
pub fn read_summary(dir: &Path) -> Result<Summary, RecordError> {
    read_summary_file(&summary_path(dir))
}

/// `dir/summary.json`.
pub fn summary_path(dir: &Path) -> PathBuf {
    dir.join(SUMMARY_JSON)
}

/// `summary` as `summary.json`'s bytes: pretty JSON and a newline.
pub fn summary_bytes(summary: &Summary) -> Vec<u8> {
    let mut bytes = serde_json::to_vec_pretty(summary).expect("the summary serializes");
    bytes.push(b'\n');
    bytes
}
