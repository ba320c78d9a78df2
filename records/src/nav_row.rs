//! [`NavRow`]: one row of the nav record — a nav sample joined with its truth sample (if any) and its raw → nav
//! latency — and the error definitions of its columns.

use protocol::payloads::{NavSample, TruthSample};

/// One nav sample with its truth (if any) and its raw → nav latency: a row of the nav record.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavRow {
    /// The nav sample as received.
    pub nav: NavSample,
    /// The truth sample of the same `seq`, `None` if it never arrived.
    pub truth: Option<TruthSample>,
    /// `monotonic_ns()` at reception − `nav.origin_ns`, in µs: raw → nav, end to end.
    pub latency_us: f64,
}

impl NavRow {
    /// Uncompensated (INS) position error = true `error_position_m` \[m\]; `NaN` without truth.
    pub fn uncompensated_error_position_m(&self) -> f64 {
        self.truth.map_or(f64::NAN, |t| t.error_position_m)
    }

    /// Uncompensated (INS) velocity error = true `error_velocity_mps` \[m/s\]; `NaN` without truth.
    pub fn uncompensated_error_velocity_mps(&self) -> f64 {
        self.truth.map_or(f64::NAN, |t| t.error_velocity_mps)
    }

    /// Compensated position error = nav position − true vehicle position \[m\]; `NaN` without truth.
    pub fn compensated_error_position_m(&self) -> f64 {
        self.truth.map_or(f64::NAN, |t| self.nav.position_m - t.vehicle_position_m)
    }

    /// Compensated velocity error = nav velocity − true vehicle velocity \[m/s\]; `NaN` without truth.
    pub fn compensated_error_velocity_mps(&self) -> f64 {
        self.truth.map_or(f64::NAN, |t| self.nav.velocity_mps - t.vehicle_velocity_mps)
    }

    /// Compensated angle error = nav angle − true vehicle angle \[rad\]; `NaN` without truth.
    pub fn compensated_error_angle_rad(&self) -> f64 {
        self.truth.map_or(f64::NAN, |t| self.nav.angle_rad - t.vehicle_angle_rad)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn row_errors() {
        let truth = TruthSample {
            seq: 3,
            error_velocity_mps: 0.5,
            error_position_m: 103.0,
            vehicle_velocity_mps: 10.0,
            vehicle_position_m: 30.0,
            ..TruthSample::zeroed()
        };
        let nav = NavSample { seq: 3, velocity_mps: 10.1, position_m: 32.0, ..NavSample::zeroed() };
        let row = NavRow { nav, truth: Some(truth), latency_us: 1.0 };
        assert_eq!(row.uncompensated_error_position_m(), 103.0);
        assert_eq!(row.uncompensated_error_velocity_mps(), 0.5);
        assert!((row.compensated_error_position_m() - 2.0).abs() < 1e-12);
        assert!((row.compensated_error_velocity_mps() - 0.1).abs() < 1e-12);
        let row = NavRow { truth: None, ..row };
        assert!(row.compensated_error_position_m().is_nan());
    }
}
