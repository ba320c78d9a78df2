//! One hop's latency: an HDR histogram in nanoseconds (1 ns to 60 s, 3 significant digits), saved in the
//! V2-deflate serialization so another process can merge it.

use hdrhistogram::Histogram;
use hdrhistogram::serialization::{Deserializer, Serializer, V2DeflateSerializer};
use std::path::Path;

/// Latency of one hop, in nanoseconds.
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
        LatencyHistogram { histogram: Histogram::new_with_bounds(1, 60_000_000_000, 3).expect("valid bounds"), negative: 0 }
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
        let histogram: Histogram<u64> =
            Deserializer::new().deserialize(&mut bytes.as_slice()).map_err(|e| std::io::Error::other(format!("{}: {e:?}", path.display())))?;
        let mut out = LatencyHistogram::new();
        out.histogram.add(&histogram).map_err(|e| std::io::Error::other(format!("{e:?}")))?;
        Ok(Some(out))
    }

    /// p50, p90, p99, p99.9, max (µs) and count, as JSON.
    pub fn summary_us(&self) -> serde_json::Value {
        let h = &self.histogram;
        let us = |ns: u64| ns as f64 / 1000.0;
        serde_json::json!({
            "p50": us(h.value_at_quantile(0.5)),
            "p90": us(h.value_at_quantile(0.9)),
            "p99": us(h.value_at_quantile(0.99)),
            "p999": us(h.value_at_quantile(0.999)),
            "max": us(h.max()),
            "count": h.len(),
        })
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
        let s = a.summary_us();
        assert!((s["p50"].as_f64().unwrap() - 500.0).abs() < 1.0, "{s}");
        assert_eq!(a.negative, 1);
    }
}
