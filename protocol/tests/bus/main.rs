//! Integration tests of the bus, built into one binary. Every test runs under its own prefix
//! (so tests run in parallel, under `cargo test` threads or nextest processes) and ends by
//! asserting that its prefix left nothing in shared memory.

mod util;

mod crash;
mod cross_process;
mod errors;
mod iceoryx2_race;
mod roundtrip;
mod stress;
