//! The supervisor's integration tests, one binary (ripgrep's layout): the test, Wald's approximations against
//! simulation, the mode policy, the `[sprt]` config and the `supervisor oc` command line.

mod cli;
mod config;
mod oc_statistics;
mod policy;
mod sprt;
