//! The supervisor's library: Wald's sequential test on the per-cycle estimates and the policy that switches the
//! estimator between its full and reduced forms (seed, "Sequential analysis"; `shared/design/model.md`, "The
//! sequential test" and "Closing the loop").
//!
//! # Layout
//! - [`sprt`]: one test on one parameter, one- or two-sided, with d in SI or in units of σ; its state is serde.
//! - [`wald`]: Wald's OC and ASN approximations for that test.
//! - [`oc`]: the test alone on simulated normal sequences, empirical OC/ASN next to Wald's (`supervisor oc`).
//! - [`config`]: the scenario's `[sprt]` settings (`scenario::SprtSettings`) as each parameter's test constants.
//! - [`policy`]: per-parameter tests and the full ↔ reduced mode policy as a pure state machine; its output is
//!   the decision-log entry of crate `records` ([`DecisionRecord`]).
//! - [`process`]: `supervisor run`: subscribes `estimate`, runs the policy, publishes `mode`, checkpoints and
//!   writes the decision log.

pub mod config;
pub mod oc;
pub mod policy;
pub mod process;
pub mod sprt;
pub mod wald;

pub use config::ConfigError;
pub use oc::{OcInput, OcReport, run_oc};
pub use policy::{CycleResult, Decision, DecisionRecord, Mode, ParamEstimate, Policy, PolicyError};
pub use sprt::{Form, Separation, Side, Sprt, SprtSpec, Thresholds, Verdict};
