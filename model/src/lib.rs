//! The single-channel Schuler error model of `shared/design/model.md`, in SI units.
//!
//! # Layout
//! - [`constants`]: g, R and the Schuler frequency ω = √(g/R).
//! - [`params`]: the eight systematic disturbances ([`Param`]), their SI names and the seed's aliases f1..f8,
//!   and subsets of them ([`ParamSet`]); serde writes a parameter as its SI name.
//! - [`mode`]: the estimator's form [`Mode`] (full / reduced), its names and its payload byte.
//! - [`measurement`]: the three measurement kinds and the rows of A at a time t ([`measurement_row`]).
//! - [`state`]: the closed-form error state (δv, φ, δs) at t and the dynamics' right-hand side (for numerical
//!   integration by the simulator and by the tests).
//! - [`compensation`]: the cumulative compensation state and the rule "ΔF relative to a cycle origin t0 changes
//!   the prediction at t by A(t − t0)·ΔF".
//! - [`local_level`]: the local-level INS error model (two horizontal channels, azimuth, Earth rate; 19
//!   disturbances, 7 channels) on a reference trajectory, and its rows of A stepped sample by sample.
//! - [`error_model`]: [`ErrorModel`], one interface to either model (Schuler channel or local-level):
//!   parameters, channels, the reduced set, rows at t, the truth's derivative.
//!
//! # Units at the interface
//! Every value that crosses this crate is SI: velocity m/s, angles rad, positions m, accelerometer bias m/s²,
//! gyro drift ε rad/s. `model.md` writes the model with the position as an angle θ = δs/R and the gyro drift
//! as a velocity f2 = R·ε; the rows here are that table rescaled (position row × R, f2 column × R, f5 and f8 in
//! metres), which is checked against a numerical integration of the dynamics in the tests.

pub mod compensation;
pub mod constants;
pub mod error_model;
pub mod local_level;
pub mod measurement;
pub mod mode;
pub mod params;
pub mod state;

pub use compensation::Compensation;
pub use constants::{EARTH_RADIUS_M, GRAVITY_MPS2, SCHULER_RADPS};
pub use error_model::{ErrorModel, MeasurementChannel};
pub use local_level::LocalLevel;
pub use measurement::{MeasurementKind, measurement_row, measurement_rows};
pub use mode::{Mode, ModeParseError, UnknownWireMode};
pub use params::{PARAM_COUNT, Param, ParamParseError, ParamSet};
pub use state::{ErrorState, closed_form_state, derivative};
