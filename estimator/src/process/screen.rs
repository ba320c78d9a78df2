//! The estimator's screen of a raw sample: the shared one ([`RawSample::screen`]: a finite time, a `seq`
//! after the last accepted one of the same sensor instance) with the estimator's own check of the meters it
//! uses in between (finite INS indication, reading and σ, σ > 0, for each meter marked present). A rejected
//! sample is rejected whole; the runner never sees it.

use crate::runner::EpochRejection;
use protocol::payloads::RawSample;
use protocol::screen::{Reason, Rejection};

/// A raw sample the estimator rejects, with the values that were wrong (Display: the log's description).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum SampleRejection {
    /// By the shared screen.
    Shared(Rejection),
    /// The INS indication or the reading of a meter marked present is not finite.
    NonFiniteValue {
        seq: u64,
        t_s: f64,
        meter: &'static str,
        ins: f64,
        reading: f64,
    },
    NonFiniteSigma {
        seq: u64,
        t_s: f64,
        meter: &'static str,
        sigma: f64,
    },
    NonPositiveSigma {
        seq: u64,
        t_s: f64,
        meter: &'static str,
        sigma: f64,
    },
}

impl From<Rejection> for SampleRejection {
    fn from(rejection: Rejection) -> Self {
        SampleRejection::Shared(rejection)
    }
}

impl SampleRejection {
    pub(super) fn reason(&self) -> Reason {
        match self {
            SampleRejection::Shared(rejection) => rejection.reason(),
            SampleRejection::NonFiniteValue { .. } => Reason::NonFiniteValue,
            SampleRejection::NonFiniteSigma { .. } => Reason::NonFiniteSigma,
            SampleRejection::NonPositiveSigma { .. } => Reason::NonPositiveSigma,
        }
    }
}

impl std::fmt::Display for SampleRejection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            // The estimator names the sensor instance of a duplicate.
            SampleRejection::Shared(Rejection::SeqNotAfter { seq, t_s, last_seq, instance }) => write!(
                f,
                "sample seq {seq} at t = {t_s} s is not after the last accepted seq {last_seq} of sensor instance {instance:016x}"
            ),
            SampleRejection::Shared(rejection) => rejection.fmt(f),
            SampleRejection::NonFiniteValue { seq, t_s, meter, ins, reading } => {
                write!(f, "sample seq {seq} at t = {t_s} s: {meter}: INS {ins}, meter {reading}")
            }
            SampleRejection::NonFiniteSigma { seq, t_s, meter, sigma } => {
                write!(f, "sample seq {seq} at t = {t_s} s: {meter} σ {sigma} is not finite")
            }
            SampleRejection::NonPositiveSigma { seq, t_s, meter, sigma } => {
                write!(f, "sample seq {seq} at t = {t_s} s: {meter} σ {sigma} ≤ 0")
            }
        }
    }
}

/// Screens one raw sample as a whole (module docs). `last` is the sensor instance and seq of the last
/// accepted sample.
pub(super) fn screen(raw: &RawSample, last: Option<(u64, u64)>) -> Result<(), SampleRejection> {
    raw.screen(last, meters)
}

/// Each meter marked present: finite INS indication and reading, finite σ > 0.
fn meters(raw: &RawSample) -> Result<(), SampleRejection> {
    const NAMES: [&str; 3] = ["velocity", "angle", "position"];
    let (seq, t_s) = (raw.seq, raw.t_s);
    let ins = [raw.ins_velocity_mps, raw.ins_angle_rad, raw.ins_position_m];
    let readings = [raw.meter_velocity_mps, raw.meter_angle_rad, raw.meter_position_m];
    let sigmas = [raw.sigma_velocity_mps, raw.sigma_angle_rad, raw.sigma_position_m];
    for (k, meter) in NAMES.into_iter().enumerate() {
        if !raw.has_meter(1 << k) {
            continue;
        }
        let (ins, reading, sigma) = (ins[k], readings[k], sigmas[k]);
        if !ins.is_finite() || !reading.is_finite() {
            return Err(SampleRejection::NonFiniteValue { seq, t_s, meter, ins, reading });
        }
        if !sigma.is_finite() {
            return Err(SampleRejection::NonFiniteSigma { seq, t_s, meter, sigma });
        }
        if sigma <= 0.0 {
            return Err(SampleRejection::NonPositiveSigma { seq, t_s, meter, sigma });
        }
    }
    Ok(())
}

/// The reason under which the runner's rejection of an epoch is counted.
pub(super) fn epoch_reason(rejection: &EpochRejection) -> Reason {
    use crate::MeasurementError as E;
    match rejection {
        EpochRejection::NotAfterLast { .. } => Reason::OutOfOrderOrDuplicate,
        EpochRejection::BadMeasurement { error, .. } => match error {
            E::NonFiniteTime { .. } => Reason::NonFiniteTime,
            E::NonFiniteValue { .. } => Reason::NonFiniteValue,
            E::NonFiniteSigma { .. } => Reason::NonFiniteSigma,
            E::NonPositiveSigma { .. } => Reason::NonPositiveSigma,
            E::TimeWentBackwards { .. } => Reason::TimeWentBackwards,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(seq: u64, t_s: f64) -> RawSample {
        let mut s = RawSample::zeroed();
        (s.seq, s.t_s, s.sensor_instance, s.meters_present) = (seq, t_s, 7, protocol::payloads::METERS_ALL);
        (s.sigma_velocity_mps, s.sigma_angle_rad, s.sigma_position_m) = (0.05, 2.4e-5, 30.0);
        s
    }

    /// Each kind of bad sample is rejected whole under its reason; a good one after the last passes.
    #[test]
    fn screening_rejects_whole_samples_by_reason() {
        let last = Some((7, 10));
        assert_eq!(screen(&sample(11, 11.0), last), Ok(()));
        let reason = |s: RawSample| screen(&s, last).unwrap_err().reason().as_str();
        assert_eq!(reason(RawSample { t_s: f64::NAN, ..sample(11, 11.0) }), "non_finite_time");
        assert_eq!(reason(RawSample { ins_position_m: f64::INFINITY, ..sample(11, 11.0) }), "non_finite_value");
        assert_eq!(reason(RawSample { meter_angle_rad: f64::NAN, ..sample(11, 11.0) }), "non_finite_value");
        assert_eq!(reason(RawSample { sigma_velocity_mps: f64::INFINITY, ..sample(11, 11.0) }), "non_finite_sigma");
        assert_eq!(reason(RawSample { sigma_position_m: 0.0, ..sample(11, 11.0) }), "non_positive_sigma");
        assert_eq!(reason(sample(10, 10.5)), "out_of_order_or_duplicate");
        assert_eq!(reason(sample(3, 3.0)), "out_of_order_or_duplicate");
        // A bad meter is judged before the order.
        assert_eq!(reason(RawSample { sigma_angle_rad: -1.0, ..sample(3, 3.0) }), "non_positive_sigma");
        // A meter marked absent is not judged; another sensor instance may start its seq anew.
        assert_eq!(
            screen(&RawSample { meters_present: 0b011, sigma_position_m: f64::NAN, ..sample(11, 11.0) }, last),
            Ok(())
        );
        assert_eq!(screen(&RawSample { sensor_instance: 8, ..sample(0, 12.0) }, last), Ok(()));
    }

    /// The log's descriptions, as the estimator has always written them.
    #[test]
    fn descriptions() {
        let text = |s: RawSample| screen(&s, Some((7, 10))).unwrap_err().to_string();
        assert_eq!(text(RawSample { t_s: f64::NAN, ..sample(11, 0.0) }), "sample seq 11: time NaN is not finite");
        assert_eq!(
            text(RawSample { meter_angle_rad: f64::NAN, ..sample(11, 1.5) }),
            "sample seq 11 at t = 1.5 s: angle: INS 0, meter NaN"
        );
        assert_eq!(
            text(RawSample { sigma_velocity_mps: f64::INFINITY, ..sample(11, 1.5) }),
            "sample seq 11 at t = 1.5 s: velocity σ inf is not finite"
        );
        assert_eq!(
            text(RawSample { sigma_position_m: 0.0, ..sample(11, 1.5) }),
            "sample seq 11 at t = 1.5 s: position σ 0 ≤ 0"
        );
        assert_eq!(
            text(sample(10, 1.5)),
            "sample seq 10 at t = 1.5 s is not after the last accepted seq 10 of sensor instance 0000000000000007"
        );
    }
}
