//! The maximum-likelihood estimator of the eight systematic disturbances (seed: "Maximum likelihood";
//! `shared/design/model.md`).
//!
//! # Layout
//! - [`measurement`]: one INS − meter difference and its validation.
//! - [`accumulator`]: per-measurement information-form sums Aᵀ Ψ⁻¹ A, Aᵀ Ψ⁻¹ L (O(n²) memory).
//! - [`gate`]: one meter's per-sample gate (a local predictor that follows slow change) and its noise
//!   statistic (second differences).
//! - [`variance`]: Wald's variance test of a meter (noise and collapse), its OC/ASN, `estimator variance-oc`.
//! - [`meters`]: per-meter sums, the per-cycle decisions (exclude, re-weight, readmit) and re-forming.
//! - [`prior`]: a priori σ or covariance (MAP).
//! - [`observability`]: numerical rank and the unobservable combinations named in parameter terms.
//! - [`solve`]: the once-per-cycle solve: F̃, Ψ_F̃, χ², consider covariance.
//! - [`model_solve`]: the same solve for a model of any size ([`accumulator::RowAccumulator`] of its rows); one
//!   cycle of the local-level model sample by sample ([`model_solve::LocalLevelCycle`]).
//! - [`runner`]: the estimator process's logic without IPC: cycles, modes, compensation, carried prior.
//! - [`offline`]: the `estimator offline` command (CSV in, JSON out); [`offline_local_level`]: the same with
//!   `--scenario` for a local-level scenario's 19 disturbances.
//! - [`process`]: `estimator run`, the pipeline process (IPC glue around the runner): its loop
//!   (accumulate a cycle, lockstep at the boundary), the raw intake (history, handoff, queue: `process/intake.rs`),
//!   the mode commands, the checkpoint and the status file beside it, the screen, the published estimate, and
//!   the end of a paced run whose last raw samples never arrive (the final cycle closed with what it has).

pub mod accumulator;
pub mod gate;
pub mod measurement;
pub mod meters;
pub mod model_solve;
pub mod observability;
pub mod offline;
pub mod offline_local_level;
pub mod prior;
pub mod process;
pub mod runner;
pub mod solve;
pub mod variance;

pub use accumulator::{Accumulator, RowAccumulator};
pub use measurement::{Measurement, MeasurementError};
pub use observability::{Combination, Observability};
pub use prior::{Prior, PriorError};
pub use solve::{
    Consider, Matrix8, PriorConsistency, Solution, SolveError, prior_consistency, solve, solve_with_consider,
};
