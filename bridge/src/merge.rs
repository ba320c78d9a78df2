//! `bridge merge`: one `summary.json` for a run split over hosts. The recorder on the host that ends the run
//! wrote it from what it received; the other hosts' files come from their run directories (copied back at
//! the end of the run, as `scripts/two-hosts.sh` does):
//!
//! - `bridge`: per host its `stats/bridge.json` (counters: sent, received, published, duplicates, lost,
//!   refused, …), and per service and direction (`"estimate a->b"`) the bridge's latency (`link`: sending
//!   bridge → receiving bridge's publication; `origin`: the payload's own send stamp → that publication), in
//!   µs as the recorder's hops (p50, p90, p99, p999, max, count); `lost`, `refused` summed over everything.
//! - `latency_us`: the other hosts' hops the recorder could not read (the supervisor's
//!   `estimate_to_supervisor` on host B), each with `"host"`.
//! - the other hosts' `records/decisions.jsonl` and `records/sprt.csv` copied into this run's `records/` when
//!   it has none (so `recorder plot` draws the test statistics).

use std::path::{Path, PathBuf};

use runtime::latency::LatencyHistogram;
use serde_json::{Value, json};

use crate::kind::ALL;
use crate::stats;

#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not JSON: {source}")]
    Json {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> MergeError + '_ {
    move |source| MergeError::Io { path: path.to_path_buf(), source }
}

fn read_json(path: &Path) -> Result<Option<Value>, MergeError> {
    match std::fs::read(path) {
        Ok(bytes) => serde_json::from_slice(&bytes)
            .map(Some)
            .map_err(|source| MergeError::Json { path: path.to_path_buf(), source }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(io(path)(e)),
    }
}

fn load_hdr(path: &Path) -> Result<Option<LatencyHistogram>, MergeError> {
    LatencyHistogram::load(path).map_err(io(path))
}

/// Merges and rewrites `run_dir/summary.json`; returns its path.
pub fn merge(run_dir: &Path, host: &str, peers: &[(String, PathBuf)]) -> Result<PathBuf, MergeError> {
    let summary_path = run_dir.join("summary.json");
    let mut summary = read_json(&summary_path)?.ok_or_else(|| {
        io(&summary_path)(std::io::Error::new(
            std::io::ErrorKind::NotFound,
            "no summary.json (did the recorder run here?)",
        ))
    })?;
    let mut hosts = serde_json::Map::new();
    let mut latency = serde_json::Map::new();
    let (mut lost, mut refused) = (0u64, 0u64);
    let all: Vec<(String, PathBuf)> =
        std::iter::once((host.to_string(), run_dir.to_path_buf())).chain(peers.iter().cloned()).collect();
    for (name, dir) in &all {
        let stats_json = read_json(&dir.join("stats").join("bridge.json"))?.unwrap_or(Value::Null);
        if let Some(services) = stats_json["services"].as_object() {
            for counters in services.values() {
                lost += counters["lost"].as_u64().unwrap_or(0);
                refused += counters["refused"].as_u64().unwrap_or(0);
            }
        }
        let from = stats_json["peer"].as_str().unwrap_or("?").to_string();
        hosts.insert(name.clone(), stats_json);
        for kind in ALL {
            let mut entry = serde_json::Map::new();
            for (label, path) in [("link", stats::link_hdr(dir, kind)), ("origin", stats::origin_hdr(dir, kind))] {
                if let Some(h) = load_hdr(&path)? {
                    entry.insert(label.to_string(), h.summary_us());
                }
            }
            if !entry.is_empty() {
                latency.insert(format!("{} {from}->{name}", kind.short()), Value::Object(entry));
            }
        }
    }
    let expected = summary["expected"].clone();
    if let Value::Object(hops) = &mut summary["latency_us"] {
        for (name, dir) in peers {
            let latency_dir = dir.join("latency");
            let Ok(entries) = std::fs::read_dir(&latency_dir) else { continue };
            let mut files: Vec<PathBuf> =
                entries.flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|x| x == "hdr")).collect();
            files.sort();
            for path in files {
                let Some(stem) = path.file_stem().and_then(|s| s.to_str()).map(str::to_string) else { continue };
                if hops.contains_key(&stem) {
                    continue;
                }
                if let Some(h) = load_hdr(&path)? {
                    let mut hop = h.summary_us();
                    let expected_count = if stem.starts_with("estimate_to_") {
                        expected["cycles"].clone()
                    } else if stem.starts_with("raw_to_") || stem.starts_with("nav_to_") {
                        expected["samples"].clone()
                    } else {
                        Value::Null
                    };
                    if let Value::Object(o) = &mut hop {
                        o.insert("expected_count".into(), expected_count);
                        o.insert("host".into(), json!(name));
                    }
                    hops.insert(stem, hop);
                }
            }
        }
    }
    for (_, dir) in peers {
        for file in ["decisions.jsonl", "sprt.csv"] {
            let (from, to) = (dir.join("records").join(file), run_dir.join("records").join(file));
            if from.exists() && !to.exists() {
                std::fs::copy(&from, &to).map_err(io(&to))?;
            }
        }
    }
    if let Value::Object(o) = &mut summary {
        o.insert("bridge".into(), json!({ "hosts": hosts, "latency_us": latency, "lost": lost, "refused": refused }));
    }
    let text = serde_json::to_string_pretty(&summary).expect("json");
    runtime::checkpoint::write_atomic(&summary_path, text.as_bytes())
        .map_err(|e| io(&summary_path)(std::io::Error::other(e.to_string())))?;
    Ok(summary_path)
}
