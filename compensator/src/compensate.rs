//! Corrected indication = INS indication − predicted INS error of the cumulative compensation
//! (`architecture.md`, "Cycles and compensation"; `model.md`, "Rows of A").
//!
//! The predicted error at t is the closed form propagated from the compensation's origin t_c. Its σ comes
//! from the compensation covariance P (at t_c): σ² = a P aᵀ with a the row of A at t − t_c for the INS part
//! of the indication (the meter-bias columns f6, f7, f8 set to zero, since a meter bias is not an INS error).
//! What the meters in use no longer determine keeps its (growing) uncertainty in P — the estimator leaves
//! those parameters' covariance as it was — so the σ stays honest when a meter is excluded. Each nav sample
//! carries the meters its compensation rests on (`meters_mask`, the estimate's `meters_in_use`) and is
//! flagged degraded when the estimator could not re-form around the meters left (`meters_degraded`).

use model::{Compensation, MeasurementKind, PARAM_COUNT, measurement_row};
use protocol::payloads::{Estimate, NavSample, RawSample};
use std::collections::VecDeque;

/// The compensation a nav sample is computed with, taken from the newest estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActiveCompensation {
    pub compensation: Compensation,
    /// Covariance of the compensation at its origin, 8×8 row-major.
    pub covariance: [f64; PARAM_COUNT * PARAM_COUNT],
    pub id: u64,
    /// End of the cycle that produced it [s] and that cycle's length [s].
    pub cycle_end_s: f64,
    pub cycle_s: f64,
    /// Meters the compensation rests on (`Estimate::meters_in_use`).
    pub meters_mask: u8,
    /// The estimator had nothing observable with the meters in use: the compensation is an old one.
    pub meters_degraded: bool,
}

impl ActiveCompensation {
    pub fn from_estimate(e: &Estimate) -> ActiveCompensation {
        ActiveCompensation {
            compensation: Compensation { origin_s: e.compensation_origin_s, values: e.compensation },
            covariance: e.compensation_covariance,
            id: e.compensation_id,
            cycle_end_s: e.t1_s,
            cycle_s: e.t1_s - e.t0_s,
            meters_mask: e.meters_in_use,
            meters_degraded: e.meters_degraded != 0,
        }
    }

    /// Whether a sample at `t_s` is two cycles past the end of the cycle that produced this compensation: the
    /// next estimate is more than a cycle overdue, so the estimator is down, stalled or far behind. (One cycle
    /// of slack is not enough: in as-fast-as-possible runs the compensator may run up to a subscriber buffer,
    /// 1024 samples, ahead of the estimator.)
    pub fn is_stale_at(&self, t_s: f64) -> bool {
        t_s >= self.cycle_end_s + 2.0 * self.cycle_s
    }
}

/// The compensations of the estimates received whose cycles the samples have not reached yet, and the one in
/// force: a sample at t is compensated with the estimate of the latest cycle that ended at or before t.
///
/// In real time that is automatic (the estimate of a cycle exists only after its last sample); in an
/// as-fast-as-possible run the estimator may publish one or several estimates while the compensator still has
/// samples of their cycles waiting (it runs up to a raw subscriber buffer ahead), and applying them to those
/// samples would make nav depend on the processes' timing.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Compensations {
    /// By cycle end, ascending; the front is the one in force for the last sample asked about.
    received: VecDeque<ActiveCompensation>,
    before_first: Before,
}

/// The most estimates kept ahead of the samples; beyond it the oldest is dropped (then what was before it is
/// [`Before::Unknown`]). The estimator can be at most a raw subscriber buffer ahead, a few cycles.
const KEPT_AHEAD: usize = 64;

/// What was in force before the first compensation kept.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
enum Before {
    /// Not known: the first came from the service's history (a restarted compensator) or an older one was
    /// dropped; the first kept stands for it.
    #[default]
    Unknown,
    /// No compensation (the first is the run's first).
    Uncompensated,
}

impl Compensations {
    /// The compensation of the newest estimate received.
    pub fn newest(&self) -> Option<&ActiveCompensation> {
        self.received.back()
    }

    /// Adds the compensation of the next estimate; one of the newest's cycle again replaces it, one of an
    /// older cycle changes nothing. `from_history`: `next` was published before this process started.
    pub fn receive(&mut self, next: ActiveCompensation, from_history: bool) {
        match self.received.back_mut() {
            None => {
                self.before_first = if from_history { Before::Unknown } else { Before::Uncompensated };
                self.received.push_back(next);
            }
            Some(newest) if next.cycle_end_s == newest.cycle_end_s => *newest = next,
            Some(newest) if next.cycle_end_s < newest.cycle_end_s => {}
            Some(_) => self.received.push_back(next),
        }
        if self.received.len() > KEPT_AHEAD {
            self.received.pop_front();
            self.before_first = Before::Unknown;
        }
    }

    /// The compensation for a sample at `t_s` (`None`: uncompensated): the latest whose cycle ended at or
    /// before `t_s`; before the first one's end nothing, or that first one when what preceded it is not known.
    /// Samples come in time order: the ones passed are dropped.
    pub fn for_sample(&mut self, t_s: f64) -> Option<&ActiveCompensation> {
        let reached = |a: &ActiveCompensation| t_s >= a.cycle_end_s - 1e-9 * a.cycle_s;
        let in_force = self.received.iter().rposition(reached);
        match in_force {
            Some(k) => {
                self.received.drain(..k);
                self.before_first = Before::Unknown;
                self.received.front()
            }
            None if self.before_first == Before::Uncompensated => None,
            None => self.received.front(),
        }
    }
}

/// The nav sample for `raw` with `active` (none yet: the INS indication unchanged, flagged degraded).
/// Stamps (`received_ns`, `published_ns`) are left to the caller.
pub fn compensate(raw: &RawSample, active: Option<&ActiveCompensation>) -> NavSample {
    let mut nav = NavSample::zeroed();
    nav.seq = raw.seq;
    nav.t_s = raw.t_s;
    nav.origin_ns = raw.origin_ns;
    let Some(active) = active else {
        nav.velocity_mps = raw.ins_velocity_mps;
        nav.angle_rad = raw.ins_angle_rad;
        nav.position_m = raw.ins_position_m;
        nav.sigma_velocity_mps = f64::INFINITY;
        nav.sigma_angle_rad = f64::INFINITY;
        nav.sigma_position_m = f64::INFINITY;
        nav.degraded = 1;
        return nav;
    };
    let error = active.compensation.predicted_error(raw.t_s);
    nav.velocity_mps = raw.ins_velocity_mps - error.velocity_mps;
    nav.angle_rad = raw.ins_angle_rad - error.angle_error_rad();
    nav.position_m = raw.ins_position_m - error.position_m;
    let dt = raw.t_s - active.compensation.origin_s;
    nav.sigma_velocity_mps = ins_sigma(MeasurementKind::Velocity, dt, &active.covariance);
    nav.sigma_angle_rad = ins_sigma(MeasurementKind::Angle, dt, &active.covariance);
    nav.sigma_position_m = ins_sigma(MeasurementKind::Position, dt, &active.covariance);
    nav.compensation_id = active.id;
    nav.meters_mask = active.meters_mask;
    nav.degraded = u8::from(active.is_stale_at(raw.t_s) || active.meters_degraded);
    nav
}

/// √(a P aᵀ) for the INS part of the row of `kind` at `dt_s` after the compensation origin.
fn ins_sigma(kind: MeasurementKind, dt_s: f64, covariance: &[f64; PARAM_COUNT * PARAM_COUNT]) -> f64 {
    let mut row = measurement_row(kind, dt_s);
    row[5..].fill(0.0);
    let mut variance = 0.0;
    for i in 0..PARAM_COUNT {
        for j in 0..PARAM_COUNT {
            variance += row[i] * covariance[i * PARAM_COUNT + j] * row[j];
        }
    }
    variance.max(0.0).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::{ErrorState, closed_form_state};

    /// A compensation equal to the truth removes the INS error exactly.
    #[test]
    fn exact_compensation_recovers_the_vehicle() {
        let truth = [2e-4, 4.8e-8, 0.2, 5e-5, 50.0, 0.0, 0.0, 0.0];
        let mut e = Estimate::zeroed();
        e.compensation_origin_s = 0.0;
        e.compensation = truth;
        e.compensation_id = 3;
        e.t0_s = 0.0;
        e.t1_s = 3600.0;
        for i in 0..PARAM_COUNT {
            e.compensation_covariance[i * PARAM_COUNT + i] = 1e-12;
        }
        let active = ActiveCompensation::from_estimate(&e);
        let t = 5000.0;
        let err = closed_form_state(
            t,
            truth[0],
            truth[1],
            &ErrorState { velocity_mps: 0.2, tilt_rad: 5e-5, position_m: 50.0 },
        );
        let mut raw = RawSample::zeroed();
        raw.t_s = t;
        raw.seq = 9;
        raw.ins_velocity_mps = 10.0 + err.velocity_mps;
        raw.ins_position_m = 1000.0 + err.position_m;
        raw.ins_angle_rad = 1000.0 / model::EARTH_RADIUS_M + err.angle_error_rad();
        let nav = compensate(&raw, Some(&active));
        assert!((nav.velocity_mps - 10.0).abs() < 1e-9);
        assert!((nav.position_m - 1000.0).abs() < 1e-6);
        assert!((nav.angle_rad - 1000.0 / model::EARTH_RADIUS_M).abs() < 1e-12);
        assert_eq!((nav.seq, nav.compensation_id, nav.degraded), (9, 3, 0));
        assert!(nav.sigma_position_m > 0.0 && nav.sigma_position_m.is_finite());
        assert!(active.is_stale_at(3600.0 + 2.0 * 3600.0));
        assert!(!active.is_stale_at(3600.0 + 2.0 * 3600.0 - 1.0));
        let none = compensate(&raw, None);
        assert_eq!((none.degraded, none.compensation_id), (1, 0));
        assert_eq!(none.position_m, raw.ins_position_m);
    }

    /// A compensation applies from the end of its cycle on, however many newer estimates arrived before the
    /// samples of their cycles.
    #[test]
    fn a_compensation_applies_from_the_end_of_its_cycle() {
        let of = |id: u64, t1_s: f64| {
            let mut e = Estimate::zeroed();
            (e.compensation_id, e.t0_s, e.t1_s) = (id, t1_s - 3600.0, t1_s);
            ActiveCompensation::from_estimate(&e)
        };
        let mut c = Compensations::default();
        assert_eq!(c.for_sample(10.0), None);
        c.receive(of(1, 3600.0), false);
        c.receive(of(2, 7200.0), false);
        c.receive(of(2, 7200.0), false);
        c.receive(of(2, 10800.0), false);
        assert_eq!(c.for_sample(3599.0), None, "the run's first cycle stays uncompensated, three estimates ahead");
        assert_eq!(c.for_sample(3600.0).map(|a| a.id), Some(1));
        assert_eq!(c.for_sample(7199.0).map(|a| a.id), Some(1), "a sample of cycle 2 itself");
        assert_eq!(c.for_sample(7200.0).map(|a| (a.id, a.cycle_end_s)), Some((2, 7200.0)));
        assert_eq!(c.for_sample(9000.0).map(|a| (a.id, a.cycle_end_s)), Some((2, 7200.0)), "the same id again");
        assert_eq!(c.for_sample(10800.0).map(|a| (a.id, a.cycle_end_s)), Some((2, 10800.0)));
        c.receive(of(1, 3600.0), false);
        assert_eq!(c.newest().map(|a| a.cycle_end_s), Some(10800.0), "an older cycle changes nothing");
        let mut restarted = Compensations::default();
        restarted.receive(of(5, 18000.0), true);
        assert_eq!(restarted.for_sample(17999.0).map(|a| a.id), Some(5), "from the history: nothing older known");
    }
}
