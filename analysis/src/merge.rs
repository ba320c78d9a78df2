//! `bridge merge`: one `summary.json` for a run split over hosts (the bridge binary's subcommand calls [`merge`]
//! with where its histograms are, [`BridgeHistograms`]). The recorder on the host that ends the run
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

use records::summary::{BridgeLatency, BridgeSection, HopLatency, Quantiles, Summary, summary_path};
use records::{Hop, Keyed, RecordError};
use runtime::latency::LatencyHistogram;

/// One bridged service's latency histograms in a host's run directory (the bridge names the files).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BridgeHistograms {
    /// The service's short name (`raw`, `estimate`, …).
    pub service: String,
    /// Sending bridge → the receiving bridge's publication.
    pub link: PathBuf,
    /// The payload's own send stamp → that publication.
    pub origin: PathBuf,
}

#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// `summary.json` or a `stats/bridge.json` could not be read.
    #[error(transparent)]
    Record(#[from] RecordError),
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> MergeError + '_ {
    move |source| MergeError::Io { path: path.to_path_buf(), source }
}

fn load_hdr(path: &Path) -> Result<Option<LatencyHistogram>, MergeError> {
    LatencyHistogram::load(path).map_err(io(path))
}

/// Merges and rewrites `run_dir/summary.json`; returns its path. `histograms` gives, for a host's run directory,
/// its bridge's histograms per service.
pub fn merge(
    run_dir: &Path,
    host: &str,
    peers: &[(String, PathBuf)],
    histograms: &dyn Fn(&Path) -> Vec<BridgeHistograms>,
) -> Result<PathBuf, MergeError> {
    let path = summary_path(run_dir);
    if !path.exists() {
        return Err(io(&path)(std::io::Error::new(
            std::io::ErrorKind::NotFound,
            "no summary.json (did the recorder run here?)",
        )));
    }
    let mut summary = records::read_summary(run_dir)?;
    let all: Vec<(String, PathBuf)> =
        std::iter::once((host.to_string(), run_dir.to_path_buf())).chain(peers.iter().cloned()).collect();
    let bridge = bridge_section(&all, histograms)?;
    add_peer_hops(&mut summary, peers)?;
    copy_peer_records(run_dir, peers)?;
    summary.bridge = Some(bridge);
    // As before the merge: pretty JSON without a final newline.
    let text = serde_json::to_string_pretty(&summary).expect("json");
    runtime::checkpoint::write_atomic(&path, text.as_bytes())
        .map_err(|e| io(&path)(std::io::Error::other(e.to_string())))?;
    Ok(path)
}

/// `bridge`: every host's counters, the bridges' latency per service and direction, `lost` and `refused` summed.
fn bridge_section(
    all: &[(String, PathBuf)],
    histograms: &dyn Fn(&Path) -> Vec<BridgeHistograms>,
) -> Result<BridgeSection, MergeError> {
    let mut section = BridgeSection { hosts: Keyed::default(), latency_us: Keyed::default(), lost: 0, refused: 0 };
    for (name, dir) in all {
        let stats = records::summary::read_bridge_stats(dir)?;
        for counters in stats.iter().flat_map(|s| s.services.iter().map(|(_, c)| c)) {
            section.lost += counters.lost;
            section.refused += counters.refused;
        }
        let from = stats.as_ref().map_or("?", |s| s.identity.peer.as_str()).to_string();
        section.hosts.insert(name.clone(), stats);
        for service in histograms(dir) {
            let quantiles = |path: PathBuf| -> Result<Option<Quantiles>, MergeError> {
                Ok(load_hdr(&path)?.map(|h| Quantiles::of(h.histogram())))
            };
            let entry = BridgeLatency { link: quantiles(service.link)?, origin: quantiles(service.origin)? };
            if entry.link.is_some() || entry.origin.is_some() {
                section.latency_us.insert(format!("{} {from}->{name}", service.service), entry);
            }
        }
    }
    Ok(section)
}

/// The other hosts' hops the recorder could not read (`DIR/latency/*.hdr` of each peer), each with `host`.
fn add_peer_hops(summary: &mut Summary, peers: &[(String, PathBuf)]) -> Result<(), MergeError> {
    let (expected, mode_commands) = (summary.expected, summary.samples.mode_commands);
    for (name, dir) in peers {
        let Ok(entries) = std::fs::read_dir(dir.join("latency")) else { continue };
        let mut files: Vec<PathBuf> =
            entries.flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|x| x == "hdr")).collect();
        files.sort();
        for path in files {
            let Some(stem) = path.file_stem().and_then(|s| s.to_str()).map(str::to_string) else { continue };
            if summary.latency_us.contains_key(&stem) {
                continue;
            }
            if let Some(h) = load_hdr(&path)? {
                let expected_count = Hop::from_stem(&stem)
                    .map(|hop| hop.expected_count(expected.samples, expected.cycles, mode_commands));
                let hop = HopLatency {
                    quantiles: Quantiles::of(h.histogram()),
                    expected_count,
                    negative: None,
                    host: Some(name.clone()),
                };
                summary.latency_us.insert(stem, hop);
            }
        }
    }
    Ok(())
}

/// The other hosts' `records/decisions.jsonl` and `records/sprt.csv`, copied into this run's `records/` when it
/// has none.
fn copy_peer_records(run_dir: &Path, peers: &[(String, PathBuf)]) -> Result<(), MergeError> {
    for (_, dir) in peers {
        for file in [records::DECISIONS_JSONL, records::SPRT_CSV] {
            let (from, to) = (dir.join("records").join(file), run_dir.join("records").join(file));
            if from.exists() && !to.exists() {
                std::fs::copy(&from, &to).map_err(io(&to))?;
            }
        }
    }
    Ok(())
}
