//! The scenario file: what is simulated, how fast, with which errors and faults (TOML, SI units).
//!
//! A scenario fixes the true disturbances f1..f8 of `shared/design/model.md` ("State and dynamics",
//! "Measurements") at t = 0, the faults that change them later, the meters' noise, the estimator's priors and
//! the run's clock. Every process of the pipeline reads the same file; this crate parses and validates it once,
//! so every consumer sees the same, checked numbers.
//!
//! # Layout
//! - [`file`]: the file format as serde structs; each key's doc comment is its documentation.
//! - [`scenario`]: the validated [`Scenario`] (parsing, validation rules, accessors in column order).
//! - [`model_kind`]: `[model]`, the error model ([`ModelSpec`]): the Schuler channel (default) or the local-level
//!   INS with its trajectory, per-axis noise and 19 disturbances ([`LocalLevelScenario`]).
//! - [`fault`]: [`Fault`] and the true parameters at a time t (steps and ramps).
//! - [`meters`]: [`MeterFault`] (dead, stuck, noisy, outliers) and the `[meters]` settings of the gate and the
//!   variance tests.
//! - [`sprt`]: [`SprtSettings`], the `[sprt]` table of the supervisor's sequential test (rules and defaults).
//! - [`edit`]: [`ScenarioEdit`], a scenario's text changed through its typed form (run keys, fault rows) and
//!   checked again.
//! - [`error`]: [`ScenarioError`], one line naming the file, line, column, table, key and value.
//!
//! # Example
//! ```
//! let text = r#"
//! [run]
//! duration_s = 7200
//! rate_hz = 1
//! cycle_s = 600
//! seed = 7
//! [noise]
//! velocity_mps = 0.05
//! angle_rad = 2.4e-5
//! position_m = 30
//! [truth]
//! gyro_drift_radps = 4.8e-8
//! [prior]
//! f1 = 4.9e-4
//! f2 = 4.85e-8
//! f3 = 0.5
//! f4 = 1e-4
//! f5 = 100
//! f6 = 0.1
//! f7 = 5e-5
//! f8 = 50
//! [[fault]]
//! at_s = 3600
//! param = "f2"
//! step = 2.4e-8
//! "#;
//! let scenario = scenario::Scenario::from_str(text, "example.toml").unwrap();
//! assert_eq!(scenario.sample_count(), 7200);
//! assert_eq!(scenario.true_params_at(4000.0)[1], 4.8e-8 + 2.4e-8);
//! ```

pub mod edit;
pub mod error;
pub mod fault;
pub mod file;
mod locate;
pub mod meters;
pub mod model_kind;
pub mod record;
pub mod scenario;
pub mod sprt;

pub use edit::{EditError, FaultRow, MeterFaultRow, RunKey, ScenarioEdit};
pub use error::{Location, ScenarioError};
pub use fault::Fault;
pub use meters::{MeterCondition, MeterFault, MeterFaultKind, MeterSettings, condition_at};
pub use model_kind::{LocalLevelNoise, LocalLevelScenario, ModelSpec};
pub use record::{NavSelection, RawSelection, Record, RecordFormat};
pub use scenario::{Noise, Run, RunMode, Scenario, Vehicle};
pub use sprt::SprtSettings;
