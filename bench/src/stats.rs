//! Quantiles of a latency histogram in microseconds, and its percentile curve for the picture.

pub use records::summary::Quantiles;
use runtime::LatencyHistogram;

/// The quantiles of `h` in µs as every process reports them ([`Quantiles::of`], summary.json's); all zero
/// when it is empty.
pub fn quantiles(h: &LatencyHistogram) -> Quantiles {
    Quantiles::of(h.histogram())
}

/// `x` rounded to 3 decimals (ns resolution for µs values), so the JSON stays readable.
pub fn round3(x: f64) -> f64 {
    (x * 1000.0).round() / 1000.0
}

/// Deepest point of a percentile curve: 1 − q = 10^−CURVE_NINES.
pub const CURVE_NINES: f64 = 5.0;

/// The percentile curve of `h`, its values multiplied by `scale`: points (x, µs) with x = log10(1 / (1 − q)),
/// so x = 0, 1, 2, 3 are the quantiles q = 0 (the minimum), 0.9, 0.99, 0.999. It stops at the deepest quantile
/// the sample count supports (10^x ≤ count) or at [`CURVE_NINES`].
pub fn curve(h: &LatencyHistogram, scale: f64) -> Vec<(f64, f64)> {
    let h = h.histogram();
    if h.is_empty() {
        return Vec::new();
    }
    let deepest = (h.len() as f64).log10().min(CURVE_NINES);
    let steps = 200;
    (0..=steps)
        .map(|i| {
            let x = deepest * f64::from(i) / f64::from(steps);
            let q = 1.0 - 10f64.powf(-x);
            (x, scale * h.value_at_quantile(q) as f64 / 1000.0)
        })
        .collect()
}
