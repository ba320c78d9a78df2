//! `bridge merge`: one `summary.json` for a run split over hosts. The comparison and the summary are
//! `analysis::merge`'s; this module tells it where the bridge keeps its latency histograms.

use std::path::{Path, PathBuf};

use analysis::merge::{BridgeHistograms, MergeError};

use crate::kind::ALL;
use crate::stats;

/// Merges and rewrites `run_dir/summary.json` (see `analysis::merge::merge`); returns its path.
pub fn merge(run_dir: &Path, host: &str, peers: &[(String, PathBuf)]) -> Result<PathBuf, MergeError> {
    analysis::merge::merge(run_dir, host, peers, &histograms)
}

/// Each service's link and origin histograms in the run directory `dir`.
fn histograms(dir: &Path) -> Vec<BridgeHistograms> {
    ALL.iter()
        .map(|&kind| BridgeHistograms {
            service: kind.short().to_string(),
            link: stats::link_hdr(dir, kind),
            origin: stats::origin_hdr(dir, kind),
        })
        .collect()
}
