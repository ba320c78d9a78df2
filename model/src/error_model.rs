//! [`ErrorModel`]: one interface to the error model a scenario uses, so that every process asks the model
//! rather than the model's kind — the seed's Schuler channel (`model.md`, "State and dynamics") or the
//! local-level INS (`model.md`, "Beyond the seed: a local-level INS").
//!
//! Sizes differ (8 or 19 parameters, 3 or 7 measurement channels); values are carried in fixed arrays of the
//! largest size ([`MAX_PARAMS`], [`MAX_CHANNELS`]) with the model's count alongside, so nothing allocates on the
//! per-sample path.

use crate::local_level::{self, Channel, DISTURBANCE_COUNT, Disturbance, DisturbanceSet, LocalLevel, Point};
use crate::measurement::{MeasurementKind, measurement_rows};
use crate::params::{PARAM_COUNT, Param, ParamSet};
use crate::state::{ErrorState, derivative};

/// The most parameters a model has (local-level: 19).
pub const MAX_PARAMS: usize = DISTURBANCE_COUNT;
/// The most measurement channels a model has (local-level: 7).
pub const MAX_CHANNELS: usize = 7;
/// The longest truth state (local-level: 7 errors, latitude, longitude).
pub const TRUTH_STATE_LEN: usize = 9;

/// The truth integrator's state: the model's error state, then what the model carries beside it (local-level:
/// the latitude and longitude of the reference trajectory [rad]); unused entries stay 0.
pub type TruthState = [f64; TRUTH_STATE_LEN];

/// The INS errors in the order of `sensor-sim ins-errors`: position N, E [m], velocity N, E [m/s], roll, pitch,
/// heading [rad].
pub type InsErrors = [f64; 7];

/// One measurement channel: which meter, which axis, in which unit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MeasurementChannel {
    /// The meter's name, as in `[meters]` and `[[meter_fault]]`.
    pub meter: &'static str,
    /// The axis within the meter ("" for the Schuler channel's single axis).
    pub axis: &'static str,
    /// SI unit.
    pub unit: &'static str,
}

/// The rows of A at one time: `values[channel][column]`, the first `channels` × `params` entries used.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rows {
    pub channels: usize,
    pub params: usize,
    pub values: [[f64; MAX_PARAMS]; MAX_CHANNELS],
}

/// The error model of a scenario.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ErrorModel {
    /// The seed's single channel, 8 parameters, 3 measurements.
    Schuler,
    /// The local-level INS on a reference trajectory, 19 parameters, 7 measurement channels.
    LocalLevel(LocalLevel),
}

impl ErrorModel {
    /// The kind's name in the scenario's `[model] kind`.
    pub fn kind_name(&self) -> &'static str {
        match self {
            ErrorModel::Schuler => "schuler",
            ErrorModel::LocalLevel(_) => "local-level",
        }
    }

    /// Number of parameters (columns of A).
    pub fn param_count(&self) -> usize {
        match self {
            ErrorModel::Schuler => PARAM_COUNT,
            ErrorModel::LocalLevel(_) => DISTURBANCE_COUNT,
        }
    }

    /// The parameters' names in column order.
    pub fn param_names(&self) -> Vec<&'static str> {
        match self {
            ErrorModel::Schuler => Param::ALL.iter().map(|p| p.name()).collect(),
            ErrorModel::LocalLevel(_) => Disturbance::ALL.iter().map(|d| d.name()).collect(),
        }
    }

    /// The measurement channels in row order.
    pub fn channels(&self) -> Vec<MeasurementChannel> {
        match self {
            ErrorModel::Schuler => MeasurementKind::ALL
                .iter()
                .map(|k| MeasurementChannel { meter: k.name(), axis: "", unit: ["m/s", "rad", "m"][k.index()] })
                .collect(),
            ErrorModel::LocalLevel(_) => Channel::ALL
                .iter()
                .map(|c| MeasurementChannel { meter: c.meter().name(), axis: c.axis(), unit: c.unit() })
                .collect(),
        }
    }

    /// The columns of the reduced form (the initial errors).
    pub fn reduced_columns(&self) -> Vec<usize> {
        match self {
            ErrorModel::Schuler => ParamSet::REDUCED_DEFAULT.iter().map(Param::index).collect(),
            ErrorModel::LocalLevel(_) => DisturbanceSet::REDUCED.iter().map(Disturbance::index).collect(),
        }
    }

    /// The rows of A at `t_s` for a cycle starting at `t0_s` (random access; the local-level model's
    /// per-sample path is [`LocalLevel::row_stepper`]).
    pub fn rows_at(&self, t0_s: f64, t_s: f64) -> Rows {
        let mut values = [[0.0; MAX_PARAMS]; MAX_CHANNELS];
        match self {
            ErrorModel::Schuler => {
                for (slot, row) in values.iter_mut().zip(measurement_rows(t_s - t0_s)) {
                    slot[..PARAM_COUNT].copy_from_slice(&row);
                }
            }
            ErrorModel::LocalLevel(m) => values = local_level::rows_at(&m.trajectory, t0_s, t_s),
        }
        Rows { channels: self.channels().len(), params: self.param_count(), values }
    }

    /// The truth state at t = 0 for the true parameters `params` (column order): the initial errors, and the
    /// trajectory's start for the local-level model.
    pub fn initial_truth(&self, params: &[f64]) -> TruthState {
        let mut state = [0.0; TRUTH_STATE_LEN];
        match self {
            ErrorModel::Schuler => {
                let p = |param: Param| params[param.index()];
                state[..3].copy_from_slice(&[
                    p(Param::InitialVelocity),
                    p(Param::InitialTilt),
                    p(Param::InitialPosition),
                ]);
            }
            ErrorModel::LocalLevel(m) => {
                for (slot, d) in state.iter_mut().zip(Disturbance::INITIAL) {
                    *slot = params[d.index()];
                }
                let start = m.trajectory.start();
                state[7] = start.latitude_rad;
                state[8] = start.longitude_rad;
            }
        }
        state
    }

    /// d/dt of the truth state for the true parameters `params` (column order) at that moment.
    pub fn truth_derivative(&self, state: &TruthState, params: &[f64]) -> TruthState {
        let mut rate = [0.0; TRUTH_STATE_LEN];
        match self {
            ErrorModel::Schuler => {
                let s = schuler_state(state);
                let d = derivative(&s, params[Param::AccelBias.index()], params[Param::GyroDrift.index()]);
                rate[..3].copy_from_slice(&d.to_array());
            }
            ErrorModel::LocalLevel(m) => {
                let point = truth_point(m, state);
                let x: local_level::ErrorVector = std::array::from_fn(|i| state[i]);
                let u: local_level::SensorVector = std::array::from_fn(|i| params[Disturbance::SENSORS[i].index()]);
                rate[..7].copy_from_slice(&local_level::error_rate(&point, &x, &u));
                rate[7..].copy_from_slice(&point.position_rate_radps());
            }
        }
        rate
    }

    /// The INS errors of a truth state (`sensor-sim ins-errors`'s columns). For the Schuler channel: north is
    /// the channel (δs, δv), pitch its angle indication error θ − φ (what its angle meter compares), the rest 0.
    pub fn ins_errors(&self, state: &TruthState) -> InsErrors {
        match self {
            ErrorModel::Schuler => {
                let s = schuler_state(state);
                [s.position_m, 0.0, s.velocity_mps, 0.0, 0.0, s.angle_error_rad(), 0.0]
            }
            ErrorModel::LocalLevel(m) => {
                let x: local_level::ErrorVector = std::array::from_fn(|i| state[i]);
                local_level::outputs(&truth_point(m, state), &x)
            }
        }
    }
}

fn schuler_state(state: &TruthState) -> ErrorState {
    ErrorState { velocity_mps: state[0], tilt_rad: state[1], position_m: state[2] }
}

/// The trajectory point at the truth state's latitude and longitude.
fn truth_point(model: &LocalLevel, state: &TruthState) -> Point {
    Point { latitude_rad: state[7], longitude_rad: state[8], ..model.trajectory.start() }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::local_level::Trajectory;

    #[test]
    fn schuler_wraps_the_seed_functions() {
        let m = ErrorModel::Schuler;
        assert_eq!((m.param_count(), m.channels().len(), m.reduced_columns()), (8, 3, vec![2, 3, 4]));
        let rows = m.rows_at(100.0, 700.0);
        assert_eq!(rows.values[2][..8], crate::measurement_row(MeasurementKind::Position, 600.0));
        let params = [1e-4, 2e-8, 0.1, 1e-5, 10.0, 0.0, 0.0, 0.0];
        let state = m.initial_truth(&params);
        let expected = derivative(&schuler_state(&state), 1e-4, 2e-8).to_array();
        assert_eq!(m.truth_derivative(&state, &params)[..3], expected);
    }

    #[test]
    fn local_level_names_channels_and_reduced_set() {
        let m = ErrorModel::LocalLevel(LocalLevel::new(Trajectory::at_rest(1.0, 0.0)));
        assert_eq!((m.param_count(), m.channels().len(), m.reduced_columns().len()), (19, 7, 7));
        assert_eq!(m.param_names()[2], "gyro_drift_z_radps");
        assert_eq!(m.channels()[6], MeasurementChannel { meter: "attitude", axis: "heading", unit: "rad" });
    }
}
