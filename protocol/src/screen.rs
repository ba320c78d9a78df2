//! Screening of a raw sample before a consumer uses it: what every consumer rejects (a non-finite time, a
//! `seq` not after the last accepted one of the same sensor instance), the checks of the values a consumer
//! uses, and the reasons under which rejections are counted (the keys of the stats files' `rejected` maps).
//!
//! A consumer composes its screen from these checks ([`RawSample::screen`] with its own value check): the
//! compensator judges the INS indications and the time order ([`RawSample::screen_ins`],
//! [`RawSample::screen_time_after`]), the estimator the meters it uses (its own extension). All checks are
//! comparisons on the sample's fields: no allocation, nothing dynamic.

use crate::payloads::RawSample;

/// Why a raw sample was not used: one key of a stats file's `rejected` map each ([`as_str`](Self::as_str)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Reason {
    /// `t_s` is not finite.
    NonFiniteTime,
    /// An INS indication is not finite (compensator).
    NonFiniteIns,
    /// An INS indication or meter reading of a meter marked present is not finite (estimator).
    NonFiniteValue,
    /// The σ of a meter marked present is not finite (estimator).
    NonFiniteSigma,
    /// The σ of a meter marked present is ≤ 0 (estimator).
    NonPositiveSigma,
    /// `seq` not after the last accepted one of the same sensor instance, or the time not after the last
    /// accepted time: a duplicate (a restarted sensor publishes again) or out of order.
    OutOfOrderOrDuplicate,
    /// A meter's time before its last reading (the estimator's runner).
    TimeWentBackwards,
}

impl Reason {
    /// The reason's key in the stats files (`non_finite_time`, …).
    pub const fn as_str(self) -> &'static str {
        match self {
            Reason::NonFiniteTime => "non_finite_time",
            Reason::NonFiniteIns => "non_finite_ins",
            Reason::NonFiniteValue => "non_finite_value",
            Reason::NonFiniteSigma => "non_finite_sigma",
            Reason::NonPositiveSigma => "non_positive_sigma",
            Reason::OutOfOrderOrDuplicate => "out_of_order_or_duplicate",
            Reason::TimeWentBackwards => "time_went_backwards",
        }
    }
}

impl std::fmt::Display for Reason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A raw sample rejected by the shared checks, with the values that were wrong (Display: the log's
/// description of it).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum Rejection {
    #[error("sample seq {seq}: time {t_s} is not finite")]
    NonFiniteTime { seq: u64, t_s: f64 },
    /// Velocity, angle, position.
    #[error("sample seq {seq} at t = {t_s} s: INS indication {ins:?} is not finite")]
    NonFiniteIns { seq: u64, t_s: f64, ins: [f64; 3] },
    /// Of the same sensor instance as the last accepted sample.
    #[error("sample seq {seq} at t = {t_s} s: not after the last accepted seq {last_seq}")]
    SeqNotAfter { seq: u64, t_s: f64, last_seq: u64, instance: u64 },
    #[error("sample seq {seq} at t = {t_s} s: not after the last accepted t = {last_t_s} s")]
    TimeNotAfter { seq: u64, t_s: f64, last_t_s: f64 },
}

impl Rejection {
    pub fn reason(&self) -> Reason {
        match self {
            Rejection::NonFiniteTime { .. } => Reason::NonFiniteTime,
            Rejection::NonFiniteIns { .. } => Reason::NonFiniteIns,
            Rejection::SeqNotAfter { .. } | Rejection::TimeNotAfter { .. } => Reason::OutOfOrderOrDuplicate,
        }
    }
}

impl RawSample {
    /// The screen every consumer applies, in this order: a finite time; then `values`, the consumer's own
    /// check of the values it uses; then a `seq` after that of `last` (sensor instance, seq of the last
    /// accepted sample) when the sample is of the same sensor instance (another instance may start anew).
    #[inline]
    pub fn screen<E: From<Rejection>>(
        &self,
        last: Option<(u64, u64)>,
        values: impl FnOnce(&RawSample) -> Result<(), E>,
    ) -> Result<(), E> {
        let (seq, t_s) = (self.seq, self.t_s);
        if !t_s.is_finite() {
            return Err(Rejection::NonFiniteTime { seq, t_s }.into());
        }
        values(self)?;
        match last {
            Some((instance, last_seq)) if instance == self.sensor_instance && seq <= last_seq => {
                Err(Rejection::SeqNotAfter { seq, t_s, last_seq, instance }.into())
            }
            _ => Ok(()),
        }
    }

    /// All three INS indications finite (whatever meters are present).
    #[inline]
    pub fn screen_ins(&self) -> Result<(), Rejection> {
        let ins = [self.ins_velocity_mps, self.ins_angle_rad, self.ins_position_m];
        match ins.iter().all(|v| v.is_finite()) {
            true => Ok(()),
            false => Err(Rejection::NonFiniteIns { seq: self.seq, t_s: self.t_s, ins }),
        }
    }

    /// The time after `last_t_s`, the last accepted sample's (of any sensor instance).
    #[inline]
    pub fn screen_time_after(&self, last_t_s: f64) -> Result<(), Rejection> {
        match self.t_s > last_t_s {
            true => Ok(()),
            false => Err(Rejection::TimeNotAfter { seq: self.seq, t_s: self.t_s, last_t_s }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(instance: u64, seq: u64, t_s: f64) -> RawSample {
        let mut s = RawSample::zeroed();
        (s.sensor_instance, s.seq, s.t_s) = (instance, seq, t_s);
        s
    }

    fn no_values(_: &RawSample) -> Result<(), Rejection> {
        Ok(())
    }

    /// Time first, then the consumer's values, then the order within one sensor instance.
    #[test]
    fn the_shared_screen_in_order() {
        let last = Some((1, 10));
        assert_eq!(sample(1, 11, 11.0).screen(last, no_values), Ok(()));
        assert_eq!(sample(2, 3, 11.0).screen(last, no_values), Ok(()), "another instance starts anew");
        let bad_ins = RawSample { ins_angle_rad: f64::NAN, ..sample(1, 10, f64::INFINITY) };
        let reason = |s: RawSample| s.screen(last, RawSample::screen_ins).unwrap_err().reason();
        assert_eq!(reason(bad_ins), Reason::NonFiniteTime);
        assert_eq!(reason(RawSample { t_s: 5.0, ..bad_ins }), Reason::NonFiniteIns);
        assert_eq!(reason(sample(1, 10, 12.0)), Reason::OutOfOrderOrDuplicate);
        assert_eq!(sample(1, 12, 12.0).screen_time_after(12.0).unwrap_err().reason(), Reason::OutOfOrderOrDuplicate);
        assert_eq!(sample(1, 12, 12.0).screen_time_after(11.5), Ok(()));
    }

    /// The stats keys and the log's descriptions, as the processes have always written them.
    #[test]
    fn keys_and_descriptions() {
        let keys = [
            Reason::NonFiniteTime,
            Reason::NonFiniteIns,
            Reason::NonFiniteValue,
            Reason::NonFiniteSigma,
            Reason::NonPositiveSigma,
            Reason::OutOfOrderOrDuplicate,
            Reason::TimeWentBackwards,
        ]
        .map(Reason::as_str);
        assert_eq!(
            keys,
            [
                "non_finite_time",
                "non_finite_ins",
                "non_finite_value",
                "non_finite_sigma",
                "non_positive_sigma",
                "out_of_order_or_duplicate",
                "time_went_backwards"
            ]
        );
        let s = sample(1, 7, 2.5);
        assert_eq!(
            RawSample { t_s: f64::NAN, ..s }.screen(None, no_values).unwrap_err().to_string(),
            "sample seq 7: time NaN is not finite"
        );
        assert_eq!(
            RawSample { ins_velocity_mps: f64::INFINITY, ..s }.screen_ins().unwrap_err().to_string(),
            "sample seq 7 at t = 2.5 s: INS indication [inf, 0.0, 0.0] is not finite"
        );
        assert_eq!(
            s.screen(Some((1, 7)), no_values).unwrap_err().to_string(),
            "sample seq 7 at t = 2.5 s: not after the last accepted seq 7"
        );
        assert_eq!(
            s.screen_time_after(3.0).unwrap_err().to_string(),
            "sample seq 7 at t = 2.5 s: not after the last accepted t = 3 s"
        );
    }
}
