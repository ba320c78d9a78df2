//! The sensor simulator: the truth of a scenario, integrated numerically, and what the INS and the external
//! meters indicate.
//!
//! The estimator predicts the INS error with the closed form of `shared/design/model.md` ("Rows of A"); the
//! simulator deliberately does not use it: it integrates the dynamics ("State and dynamics") with RK4, so the
//! two check each other (`tests/simulator.rs` compares them to 1e-9).
//!
//! # Layout
//! - [`integrate`]: one RK4 step of the error dynamics, and the truth propagated between two times through the
//!   scenario's fault breakpoints.
//! - [`ins_errors`]: `sensor-sim ins-errors`: the truth INS errors of either model without meter noise, as CSV,
//!   integrated from the model's error ODE ([`ins_errors::TruthIntegrator`]).
//! - [`noise`]: counter-based meter noise: sample k's noise depends only on (seed, k).
//! - [`simulate`]: [`Simulator`] (the sample iterator, resumable at any sample) and [`SimSample`].
//! - [`csv`]: the `dump` format, one row per sample.
//! - [`check`]: the one-line summary printed by `sensor-sim check`.
//! - [`paced`]: the paced publisher of `raw` (and `truth`) both sources share: start, pacing, stamps, mid-run
//!   rejoin, checkpoints, the wait for the last estimate ([`paced::PacedPublisher`]).
//! - [`publish`]: `sensor-sim run`: the simulator's samples on `raw` and `truth`, resumable.
//! - [`replay`]: `sensor-sim replay`: a recorded raw stream, checked against the scenario, on `raw`.

pub mod check;
pub mod csv;
pub mod ins_errors;
pub mod integrate;
pub mod noise;
pub mod paced;
pub mod publish;
pub mod replay;
pub mod simulate;

pub use simulate::{SimSample, Simulator};
