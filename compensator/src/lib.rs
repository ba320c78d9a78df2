//! The compensator: applies the newest cumulative compensation to every raw sample and publishes the
//! compensated navigation solution (`architecture.md`, "Cycles and compensation").
//!
//! # Layout
//! - [`compensate`]: corrected indication = INS indication − predicted INS error, with its σ (no IPC).
//! - [`process`]: `compensator run`: subscribes `raw` and `estimate`, publishes `nav`; restart, bad input.
//! - [`upstream`]: whether the estimator and the supervisor are running (nav is flagged degraded while not).

pub mod compensate;
pub mod process;
pub mod upstream;
