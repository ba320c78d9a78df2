//! The local-level INS error model (`model.md`, "Beyond the seed: a local-level INS"): two horizontal
//! channels, the azimuth error and the Earth's rotation, at known altitude, in SI units.
//!
//! # Layout
//! - [`earth`]: WGS84 constants, Somigliana gravity, the radii of curvature.
//! - [`trajectory`]: the reference motion ([`Trajectory`], [`Point`]): at rest or a constant NED velocity.
//! - [`dynamics`]: F, B_g, B_a ([`system_matrices`]) and the output matrix H ([`output_matrix`]).
//! - [`disturbance`]: the 19 disturbances ([`Disturbance`], [`DisturbanceSet`]) and the 7 channels
//!   ([`Channel`], [`Meter`]).
//! - [`design`]: the rows of A from a cycle origin, stepped sample by sample ([`RowStepper`]).

pub mod design;
pub mod disturbance;
pub mod dynamics;
pub mod earth;
pub mod trajectory;

#[cfg(test)]
mod tests;

pub use design::{DesignRows, RowStepper, SENSOR_COUNT, rows_at};
pub use disturbance::{Channel, DISTURBANCE_COUNT, Disturbance, DisturbanceParseError, DisturbanceSet, Meter};
pub use dynamics::{OUTPUT_COUNT, STATE_COUNT, SystemMatrices, output_matrix, system_matrices};
pub use trajectory::{Point, Trajectory};

/// The error state x = (δr_N, δr_E, δv_N, δv_E, φ_N, φ_E, φ_D) [m, m, m/s, m/s, rad, rad, rad].
pub type ErrorVector = [f64; STATE_COUNT];

/// The sensor constants u = (ε_x, ε_y, ε_z [rad/s], ∇_x, ∇_y [m/s²]).
pub type SensorVector = [f64; SENSOR_COUNT];

/// The local-level model on one reference trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalLevel {
    pub trajectory: Trajectory,
}

impl LocalLevel {
    pub fn new(trajectory: Trajectory) -> LocalLevel {
        LocalLevel { trajectory }
    }

    /// The rows of A from the cycle origin `t0_s`, stepped by `dt_s`.
    pub fn row_stepper(&self, t0_s: f64, dt_s: f64) -> RowStepper {
        RowStepper::new(&self.trajectory, t0_s, dt_s)
    }
}

/// x' = F x + B_g ε + B_a ∇ at `point` (`dynamics`).
pub fn error_rate(point: &Point, x: &ErrorVector, sensors: &SensorVector) -> ErrorVector {
    let m = system_matrices(point);
    let x = nalgebra::SVector::<f64, STATE_COUNT>::from_column_slice(x);
    let gyro = nalgebra::Vector3::new(sensors[0], sensors[1], sensors[2]);
    let accel = nalgebra::Vector2::new(sensors[3], sensors[4]);
    (m.f * x + m.b_gyro * gyro + m.b_accel * accel).into()
}

/// The outputs y = H x at `point`: δr_N, δr_E, δv_N, δv_E, roll, pitch, heading errors (`Channel` order).
pub fn outputs(point: &Point, x: &ErrorVector) -> [f64; OUTPUT_COUNT] {
    (output_matrix(point) * nalgebra::SVector::<f64, STATE_COUNT>::from_column_slice(x)).into()
}
