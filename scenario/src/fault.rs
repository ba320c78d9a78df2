//! Faults: changes of a true disturbance during the run.
//!
//! A fault on parameter f adds to f's `[truth]` value, for t ≥ at_s,
//!
//! ```text
//! Δf(t) = step + ramp_per_s · (min(t, until_s) − at_s)        (until_s = ∞ when absent)
//! ```
//!
//! and nothing before at_s. Only constants can change: f1 (accelerometer bias), f2 (gyro drift ε) and f6, f7,
//! f8 (meter biases). The initial errors f3, f4, f5 are the error state at t = 0 (`model.md`, "State and
//! dynamics") and the simulator integrates the state from there, so a "fault" on them has no meaning and the
//! scenario rejects it.

use model::Param;

/// One validated `[[fault]]` entry (SI units), on a parameter of the Schuler channel ([`Param`], the default)
/// or of the local-level model (`model::local_level::Disturbance`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fault<P = Param> {
    /// Start time [s].
    pub at_s: f64,
    /// The disturbance it changes (never an initial error).
    pub param: P,
    /// Step added from `at_s` on [SI unit of `param`].
    pub step: f64,
    /// Ramp rate after `at_s` [SI unit of `param` per second].
    pub ramp_per_s: f64,
    /// End of the ramp [s] (`None`: the ramp never stops).
    pub until_s: Option<f64>,
}

impl<P> Fault<P> {
    /// The change Δf(t) this fault adds to its parameter at `t_s` (0 before `at_s`, the step included at `at_s`).
    pub fn offset_at(&self, t_s: f64) -> f64 {
        if t_s < self.at_s {
            return 0.0;
        }
        let ramp_end_s = self.until_s.map_or(t_s, |until| t_s.min(until));
        self.step + self.ramp_per_s * (ramp_end_s - self.at_s)
    }

    /// dΔf/dt at `t_s`: `ramp_per_s` while the ramp grows (at_s ≤ t < until_s), else 0. At a breakpoint this
    /// is the rate just after it.
    pub fn rate_at(&self, t_s: f64) -> f64 {
        let growing = t_s >= self.at_s && self.until_s.is_none_or(|until| t_s < until);
        if growing { self.ramp_per_s } else { 0.0 }
    }

    /// The times where Δf(t) or its rate jumps: `at_s`, and `until_s` if the ramp stops.
    pub fn breakpoints_s(&self) -> impl Iterator<Item = f64> {
        std::iter::once(self.at_s).chain(self.until_s)
    }
}

/// The true disturbances at `t_s`: `truth` plus every fault's Δf(t) on its column (`column` of its parameter).
pub(crate) fn params_at<P: Copy, const N: usize>(
    truth: &[f64; N],
    faults: &[Fault<P>],
    column: impl Fn(P) -> usize,
    t_s: f64,
) -> [f64; N] {
    let mut params = *truth;
    for fault in faults {
        params[column(fault.param)] += fault.offset_at(t_s);
    }
    params
}

/// d/dt of [`params_at`] at `t_s` (the sum of the growing ramps; at a breakpoint, the rate just after it).
pub(crate) fn param_rates_at<P: Copy, const N: usize>(
    faults: &[Fault<P>],
    column: impl Fn(P) -> usize,
    t_s: f64,
) -> [f64; N] {
    let mut rates = [0.0; N];
    for fault in faults {
        rates[column(fault.param)] += fault.rate_at(t_s);
    }
    rates
}

/// The sorted, distinct times where a true disturbance or its rate jumps (every at_s and until_s).
pub(crate) fn breakpoints_s<P>(faults: &[Fault<P>]) -> Vec<f64> {
    let mut times: Vec<f64> = faults.iter().flat_map(Fault::breakpoints_s).collect();
    times.sort_by(f64::total_cmp);
    times.dedup();
    times
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp() -> Fault {
        Fault { at_s: 100.0, param: Param::GyroDrift, step: 1e-8, ramp_per_s: 2e-10, until_s: Some(200.0) }
    }

    #[test]
    fn step_starts_at_at_s_and_ramp_stops_at_until_s() {
        let f = ramp();
        assert_eq!(f.offset_at(99.999), 0.0);
        assert_eq!(f.offset_at(100.0), 1e-8);
        assert!((f.offset_at(150.0) - (1e-8 + 50.0 * 2e-10)).abs() < 1e-22);
        assert_eq!(f.offset_at(200.0), f.offset_at(10_000.0));
        assert_eq!(f.rate_at(99.0), 0.0);
        assert_eq!(f.rate_at(100.0), 2e-10);
        assert_eq!(f.rate_at(200.0), 0.0);
        assert_eq!(f.breakpoints_s().collect::<Vec<_>>(), [100.0, 200.0]);
    }

    #[test]
    fn ramp_without_end_keeps_growing() {
        let f = Fault { until_s: None, ..ramp() };
        assert!((f.offset_at(1e5) - (1e-8 + (1e5 - 100.0) * 2e-10)).abs() < 1e-20);
        assert_eq!(f.rate_at(1e6), 2e-10);
        assert_eq!(f.breakpoints_s().count(), 1);
    }
}
