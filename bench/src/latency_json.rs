//! `bench/latency.json`: one type, written by [`crate::suite`] and read back by [`crate::tables`] (the
//! layout is in the crate docs). Objects keep the order the benchmark wrote them in ([`Ordered`]); a key the
//! reader does not need may be missing from an older file (`#[serde(default)]`).

use std::fmt;
use std::marker::PhantomData;

use serde::de::{Deserializer, MapAccess, Visitor};
use serde::ser::{SerializeMap, Serializer};
use serde::{Deserialize, Serialize};

use crate::machine::Machine;
use crate::pipeline::Loss;
use crate::stats::Quantiles;

/// A JSON object's entries in the order of the file (the benchmarks write them in the order they ran).
#[derive(Debug, Clone, PartialEq)]
pub struct Ordered<V>(pub Vec<(String, V)>);

impl<V> Default for Ordered<V> {
    fn default() -> Self {
        Ordered(Vec::new())
    }
}

impl<V> Ordered<V> {
    pub fn get(&self, key: &str) -> Option<&V> {
        self.0.iter().find(|(k, _)| k == key).map(|(_, v)| v)
    }

    pub fn iter(&self) -> impl Iterator<Item = (&str, &V)> {
        self.0.iter().map(|(k, v)| (k.as_str(), v))
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// Sets `key` to `value`: in its place when it is there, at the end otherwise.
    pub fn insert(&mut self, key: impl Into<String>, value: V) {
        let key = key.into();
        match self.0.iter_mut().find(|(k, _)| *k == key) {
            Some((_, v)) => *v = value,
            None => self.0.push((key, value)),
        }
    }

    /// The value of `key`, inserted at the end as `make()` when it is not there yet.
    pub fn entry_or_insert_with(&mut self, key: &str, make: impl FnOnce() -> V) -> &mut V {
        let at = match self.0.iter().position(|(k, _)| k == key) {
            Some(at) => at,
            None => {
                self.0.push((key.to_string(), make()));
                self.0.len() - 1
            }
        };
        &mut self.0[at].1
    }
}

impl<V> FromIterator<(String, V)> for Ordered<V> {
    fn from_iter<I: IntoIterator<Item = (String, V)>>(iter: I) -> Self {
        let mut out = Ordered::default();
        for (k, v) in iter {
            out.insert(k, v);
        }
        out
    }
}

impl<V: Serialize> Serialize for Ordered<V> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut map = serializer.serialize_map(Some(self.0.len()))?;
        for (k, v) in &self.0 {
            map.serialize_entry(k, v)?;
        }
        map.end()
    }
}

impl<'de, V: Deserialize<'de>> Deserialize<'de> for Ordered<V> {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct Entries<V>(PhantomData<V>);
        impl<'de, V: Deserialize<'de>> Visitor<'de> for Entries<V> {
            type Value = Ordered<V>;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("an object")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Ordered<V>, A::Error> {
                let mut entries = Vec::new();
                while let Some(entry) = map.next_entry()? {
                    entries.push(entry);
                }
                Ok(Ordered(entries))
            }
        }
        deserializer.deserialize_map(Entries(PhantomData))
    }
}

/// `bench/latency.json` (written by `selforg-bench`; its layout is in the crate docs).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LatencyReport {
    #[serde(default)]
    pub version: u32,
    #[serde(default)]
    pub generated_unix_s: u64,
    #[serde(default)]
    pub duration_s: f64,
    pub machine: Machine,
    pub settings: LatencySettings,
    /// Transport → wait → the back-to-back limit.
    pub limits: Ordered<Ordered<Limit>>,
    /// Transport → wait → the same with ping and pong on one CPU.
    #[serde(default)]
    pub limits_same_core: Ordered<Ordered<Limit>>,
    /// Transport → wait → load → the same, one round trip per period.
    #[serde(default)]
    pub limits_paced: Ordered<Ordered<Ordered<Limit>>>,
    #[serde(default)]
    pub limits_fanout: Option<Fanout>,
    /// Limit → why it could not be measured.
    #[serde(default)]
    pub limit_errors: Ordered<String>,
    /// Wait setting → load → the run.
    pub pipeline: Ordered<Ordered<PipelineEntry>>,
    pub throughput: Throughput,
    #[serde(default)]
    pub comparison: Comparison,
    #[serde(default)]
    pub targets: Vec<Target>,
}

/// What was run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LatencySettings {
    pub payload_bytes: u64,
    /// Where ping and pong of the back-to-back limits ran (e.g. `cpu0-cpu1`).
    pub limit_placement: String,
    #[serde(default)]
    pub rates_hz: Vec<f64>,
    #[serde(default)]
    pub samples: u64,
    #[serde(default)]
    pub max_seconds: f64,
    #[serde(default)]
    pub afap_samples: u64,
    #[serde(default)]
    pub waits: Vec<String>,
    #[serde(default)]
    pub busy_all_rates_hz: Vec<f64>,
    #[serde(default)]
    pub pingpong_samples: u64,
    #[serde(default)]
    pub pingpong_warmup: u64,
    #[serde(default)]
    pub paced_limit_seconds: f64,
    #[serde(default)]
    pub warmup_s: f64,
    #[serde(default)]
    pub throughput_rates_hz: Vec<f64>,
    #[serde(default)]
    pub throughput_seconds: f64,
}

/// A bare ping-pong: the one-way latency is RTT / 2.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Limit {
    pub one_way_us: Quantiles,
    #[serde(default)]
    pub forward_us: Option<Quantiles>,
    #[serde(default)]
    pub back_us: Option<Quantiles>,
    #[serde(default)]
    pub rtt_us: Option<Quantiles>,
    #[serde(default)]
    pub round_trips_per_s: Option<f64>,
}

/// The limit with raw's fan-out: the pong is the last of `subscribers` receivers of each ping.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Fanout {
    pub transport: String,
    pub wait: String,
    pub subscribers: u64,
    /// Null when it could not be measured.
    pub back_to_back: Option<Limit>,
    #[serde(default)]
    pub paced: Ordered<Limit>,
}

/// One pipeline run, or why it failed.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(untagged)]
pub enum PipelineEntry {
    Run(Box<PipelineRun>),
    Failed { error: String },
}

/// One pipeline run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PipelineRun {
    /// `open-loop` or `as-fast-as-possible`.
    #[serde(default)]
    pub load: String,
    #[serde(default)]
    pub rate_hz: Option<f64>,
    pub samples: u64,
    /// The processes that busy-poll.
    #[serde(default)]
    pub busy_poll: Vec<String>,
    #[serde(default)]
    pub published: u64,
    #[serde(default)]
    pub published_s: f64,
    pub published_rate_hz: f64,
    pub complete: bool,
    pub zero_loss: bool,
    /// Written for people; the tables do not read it back.
    #[serde(skip_deserializing)]
    pub loss: Loss,
    pub wall_s: f64,
    #[serde(default)]
    pub load_1min_before: f64,
    #[serde(default)]
    pub machine_timer_lateness_us: Option<Quantiles>,
    #[serde(default)]
    pub run_dir: String,
    /// Path → its latency.
    pub paths_us: Ordered<Quantiles>,
    /// Path → p50 over the sum of its hops' back-to-back limits.
    #[serde(default)]
    pub p50_over_hop_limit: Ordered<Option<f64>>,
    #[serde(default)]
    pub raw_to_nav_vs_limit: Option<VsLimit>,
    /// Process → its CPU time (user + kernel) per published sample \[µs\], and `total`, the five together.
    #[serde(default)]
    pub cpu_us_per_sample: Ordered<f64>,
}

/// raw → nav's p50 against the limits of its two hops.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct VsLimit {
    pub hops: Option<u64>,
    pub limit_p50_us: Option<f64>,
    pub ratio_p50: Option<f64>,
    pub adds_pct: Option<f64>,
    pub uds_limit_p50_us: Option<f64>,
    pub paced_limit_p50_us: Option<f64>,
    pub ratio_p50_paced: Option<f64>,
    pub fanout_limit_p50_us: Option<f64>,
    pub ratio_p50_fanout: Option<f64>,
    pub paced_two_hop_p999_us: Option<f64>,
    pub steady_p999_over_paced_two_hop_p999: Option<f64>,
    pub same_core_limit_p50_us: Option<f64>,
    pub ratio_p50_same_core: Option<f64>,
}

/// The throughput: the as-fast run and the open-loop ladder.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Throughput {
    pub max_zero_loss_samples_per_s: Option<f64>,
    pub afap_samples_per_s: Option<f64>,
    pub afap_zero_loss: Option<bool>,
    pub open_loop_max_sustained_hz: Option<f64>,
    #[serde(default)]
    pub open_loop: Vec<OpenLoopEntry>,
}

/// One rung of the open-loop ladder, or why it failed.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(untagged)]
pub enum OpenLoopEntry {
    Run(OpenLoop),
    Failed { rate_hz: f64, error: String, sustained: bool },
}

impl OpenLoopEntry {
    /// The rung's run, unless it failed.
    pub fn run(&self) -> Option<&OpenLoop> {
        match self {
            OpenLoopEntry::Run(o) => Some(o),
            OpenLoopEntry::Failed { .. } => None,
        }
    }
}

/// One open-loop run of the ladder.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct OpenLoop {
    pub rate_hz: f64,
    pub samples: u64,
    pub published_rate_hz: f64,
    pub zero_loss: bool,
    /// Written for people; the tables do not read it back.
    #[serde(skip_deserializing)]
    pub loss: Loss,
    pub sustained: bool,
    pub raw_to_nav_intended_us: Option<Quantiles>,
}

/// The bare transports against each other, and what the pipeline adds.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct Comparison {
    /// Wait → iceoryx2 against the Unix socket.
    pub iceoryx2_vs_uds: Ordered<UdsComparison>,
    /// Wait → the `protocol` bus's one-way p50 over raw iceoryx2's.
    pub bus_over_iceoryx2_one_way_p50: Ordered<f64>,
    /// WAIT/LOAD → how much raw → nav's p50 is above its limit \[%\].
    pub pipeline_adds_pct_raw_to_nav_p50: Ordered<f64>,
}

/// iceoryx2 against the Unix socket, one wait.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct UdsComparison {
    pub iceoryx2_one_way_p50_us: f64,
    pub uds_one_way_p50_us: f64,
    pub uds_over_iceoryx2: f64,
}

/// One target and whether the run met it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Target {
    pub target: String,
    pub setting: String,
    pub measured: Option<f64>,
    pub bound: f64,
    pub met: bool,
}
