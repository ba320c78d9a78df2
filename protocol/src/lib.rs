//! The IPC contract of selforg: what the processes sensor-sim, estimator, supervisor,
//! compensator and recorder exchange over iceoryx2 0.10, and a small safe API to do it.
//!
//! # Layout
//!
//! | module | what lives there |
//! |---|---|
//! | [`payloads`] | the five `#[repr(C)]` payload types, their bit constants (the `mode` byte is `model::Mode::wire`), layout checks |
//! | [`services`] | the service names (the only place they are spelled) and each one's settings |
//! | [`process_name`] | [`ProcessName`]: the processes' names (node, publisher, log prefix, run-directory files) |
//! | [`screen`] | the screening of a raw sample before use, and the rejection reasons counted in the stats |
//! | `bus` | [`Bus`]/[`BusConfig`]: one iceoryx2 node per process under a prefix; port factory |
//! | `port` | [`Sender`] (publisher + notifiers), [`Receiver`] (subscriber + listener), [`Wake`], [`Backpressure`] |
//! | `wakeups` | the sender side of waking: per-sample and batch notifications, [`flush_batches_due_by`] |
//! | `waiter` | [`Waiter`]: block on several receivers (WaitSet) or busy-poll; the lost wake-up guard; stop handling |
//! | `stamp` | [`Stamped`]: each payload's send stamp |
//! | [`attach`] | the attach handshake of the lossless services and its [`AttachAck`](attach::AttachAck) |
//! | `stop` | [`Stop`] (per bus), [`stop_requested`] / [`request_stop`]: SIGINT, SIGTERM |
//! | `alive` | [`set_alive_hook`]: what waits call to prove the loop turns (a process's heartbeat) |
//! | `prefix` | prefix validation, [`prefix_from_env_or`], dead-node cleanup, [`shm_entries_for_prefix`] |
//! | `clock` | [`monotonic_ns`] |
//! | `error` | [`BusError`] |
//! | `bin/selforg-bus` | a tool: `cleanup`, `entries`, `release`, and probe roles used by the tests |
//!
//! # Using it from a process
//!
//! ```no_run
//! use protocol::{Backpressure, Bus, BusConfig, WaitOutcome, services};
//! # fn main() -> Result<(), protocol::BusError> {
//! let bus = Bus::open(BusConfig::from_env("selforg"), "compensator")?;
//! let raw = bus.subscriber(services::RAW)?;
//! let estimates = bus.subscriber(services::ESTIMATE)?;
//! let nav = bus.publisher(services::NAV, Backpressure::Block)?;
//! let mut waiter = bus.waiter(&[&raw, &estimates])?;
//! while waiter.wait()? != WaitOutcome::Stop {
//!     estimates.drain(|e| { /* take e.compensation */ })?;
//!     while let Some(sample) = raw.try_recv()? {
//!         let mut out = protocol::payloads::NavSample::zeroed();
//!         out.seq = sample.seq;
//!         out.origin_ns = sample.origin_ns;
//!         out.published_ns = protocol::monotonic_ns();
//!         nav.send(out)?;
//!     }
//! }
//! # Ok(())
//! # }
//! ```
//!
//! Dropping the ports and the bus at the end of the loop leaves nothing behind in shared memory.
//!
//! # The protocol, for a process written without this crate
//!
//! ## Isolation: the prefix
//!
//! All processes of one pipeline use the same prefix (`--prefix`, else `SELFORG_PREFIX`, else
//! `selforg`): ASCII letters, digits and `-`. Each process clones iceoryx2's global config
//! (`Config::global_config()`), sets `config.global.prefix` to `<prefix>_` and creates its node
//! with that config, named after the process (`sensor-sim`, `estimator`, …). Processes with
//! different prefixes never see each other.
//!
//! ## Services
//!
//! Every data service is a publish-subscribe service (`ipc::Service`) plus an event service
//! named `<name>/event` (and, for `raw`, `truth`, `nav`, the `<name>/attached` service of the
//! attach handshake below and a second event service `<name>/batch`, see "Sending and waking").
//! Each has exactly one publisher; a second one is refused. All processes open them with the
//! settings below (`open_or_create`; the settings are requirements when the service exists, so
//! they must match). Each event service has `max_notifiers` 1 and `max_listeners` 8.
//!
//! | service | payload (type name) | publisher | subscribers | history | subscriber buffer | safe overflow | max subscribers |
//! |---|---|---|---|---|---|---|---|
//! | `selforg/raw` | `selforg.RawSample.v1` | sensor-sim | estimator, compensator, recorder | 0 | 1024 | off | 8 |
//! | `selforg/truth` | `selforg.TruthSample.v1` | sensor-sim | recorder | 0 | 1024 | off | 8 |
//! | `selforg/estimate` | `selforg.Estimate.v3` | estimator | supervisor, compensator, recorder | 1 | 64 | on | 8 |
//! | `selforg/mode` | `selforg.ModeCommand.v1` | supervisor | estimator, recorder | 1 | 16 | on | 8 |
//! | `selforg/nav` | `selforg.NavSample.v2` | compensator | recorder | 0 | 1024 | off | 8 |
//!
//! - Subscribers request a buffer of the "subscriber buffer" size and a history of the
//!   "history" size.
//! - `raw`, `truth`, `nav`: safe overflow off, so the publisher chooses. An as-fast-as-possible
//!   run publishes with `RetryUntilDelivered` and a backpressure handler that yields, then
//!   sleeps 50 µs per retry: nothing is lost, and a blocked publisher leaves the CPU to its
//!   consumer. A paced run may use `DiscardData`: a full subscriber then misses samples and
//!   sees a gap in `seq`.
//! - `estimate`, `mode`: history 1, so a process that (re)starts receives the latest estimate
//!   or command at once. iceoryx2 delivers history when the *publisher* updates its
//!   connections, which a send does implicitly; a publisher that sends rarely must call
//!   `update_connections()` on every loop turn (upstream issue #1641) and notify when a new
//!   subscriber appeared ([`Sender::update_connections`] does both).
//!
//! ## The attach handshake (`raw`, `truth`, `nav`)
//!
//! iceoryx2 0.10 opens a connection lazily at both ends. A subscriber that existed before the
//! publisher opens its end only the next time it polls; until then the publisher can fill the
//! 1024-deep buffer, and after that even a `RetryUntilDelivered` send drops the sample for that
//! subscriber instead of waiting. So, for each lossless service `<name>`:
//!
//! - Every receiver also publishes on `<name>/attached` (payload `selforg.AttachAck.v1`: the
//!   receiver's subscriber id and the data publisher's id, each as `[u64; 2]` = low, high 64
//!   bits; 32 bytes; history 0, buffer 16, safe overflow on, 8 publishers, 1 subscriber).
//!   Whenever the set of publishers of `<name>` changes, it calls `update_connections()` on its
//!   subscriber and then publishes one `AttachAck` per publisher. [`Receiver::try_recv`] does
//!   this when it finds the buffer empty, and [`Waiter`] on every wake-up.
//! - A blocking sender subscribes to `<name>/attached` *before* creating its data publisher,
//!   notes the subscribers of other nodes that already exist, and before its first sample
//!   notifies `<name>/event` every millisecond until each of them has acknowledged it (or has
//!   gone), for at most [`ATTACH_TIMEOUT`] (10 s; then it warns and goes on).
//! - Subscribers created after the publisher are connected at creation and need nothing.
//!
//! ## Sending and waking: per sample or per batch, and the rules that lose no wake-up
//!
//! A receiver chooses at subscription how it is woken ([`Wake`]): its listener is on
//! `<name>/event` (every sample: the compensator's `raw`, the recorder's `nav` — its receipt ends
//! the raw → nav path the recorder measures — and every receiver of `estimate` and `mode`) or on
//! `<name>/batch` (once per batch: the estimator's `raw`, the recorder's `raw` and `truth`). So
//! each hop of the latency path (raw → compensator → nav) wakes exactly one process.
//!
//! - Sender: loan a sample, write the payload, send it, then `notify()` `<name>/event`
//!   (skipped when the sample reached no subscriber; iceoryx2 coalesces notifications: a
//!   notify costs a system call only when the listener has consumed the previous one). Count
//!   the sample towards the open batch; at [`services::BATCH_EVERY`] (128) samples notify
//!   `<name>/batch` and start a new batch. Never leave a delivered sample un-notified on
//!   `<name>/batch` for more than [`services::BATCH_MAX_AGE`] (5 ms): before sleeping (pacing) or
//!   blocking in a wait, notify every batch that would be older by then (a waiting process wakes
//!   up when its oldest open batch becomes due); while a send is blocked on a full subscriber,
//!   notify both event services at the first retry and every 256th retry after it (the full
//!   subscriber may be a batch receiver); notify the open batch when the sender stops.
//! - Receiver: attach the listener to a `WaitSet`. After each wake-up receive from the
//!   subscriber **until it is empty** (also once right after creating the ports: samples may
//!   have arrived before the listener existed). **Before every block**, call `try_wait` on the
//!   listener **until it reports no notification**, then look at the subscriber once more and
//!   do not block if a sample is pending. iceoryx2 0.10's `ipc` event can lose a wake-up when a
//!   notify races a `try_wait` (the listener is left NOTIFIED with an empty socket and never
//!   becomes readable again; `iceoryx2-cal-0.10.0/src/event/common.rs`); the repeated
//!   `try_wait` repairs that state, because the call that lost the race reports the racing
//!   notification. [`Waiter`] does all of this; the caller drains the receivers.
//!
//! ## Payloads
//!
//! `#[repr(C)]`, little-endian as the machine, SI units, f64 unless noted, no implicit
//! padding (explicit `_pad` fields, always zero). iceoryx2 compares the type name, size and
//! alignment (8) when a service is opened; the `.v1` in the type name is bumped on every
//! incompatible change, so mismatched builds refuse to connect instead of misreading bytes.
//! Disturbance vectors are indexed f1..f8 → 0..7 (f1 accelerometer bias m/s², f2 gyro drift
//! rad/s, f3 initial velocity error m/s, f4 initial tilt rad, f5 initial position error m,
//! f6 velocity-meter bias m/s, f7 angle-meter bias rad, f8 position-meter bias m); matrices
//! are 8×8 row-major. Every `*_ns` field is `CLOCK_MONOTONIC` in nanoseconds
//! ([`monotonic_ns`]); every `*_s` field is simulated time in seconds.
//!
//! [`RawSample`](payloads::RawSample), 120 bytes:
//!
//! | offset | field | type | unit / meaning |
//! |---|---|---|---|
//! | 0 | `seq` | u64 | 0, 1, 2, … per sensor-sim run |
//! | 8 | `t_s` | f64 | simulated time, s |
//! | 16 | `ins_velocity_mps` | f64 | INS velocity, m/s |
//! | 24 | `ins_angle_rad` | f64 | INS angle, rad |
//! | 32 | `ins_position_m` | f64 | INS position, m |
//! | 40 | `meter_velocity_mps` | f64 | velocity meter, m/s |
//! | 48 | `meter_angle_rad` | f64 | angle meter, rad |
//! | 56 | `meter_position_m` | f64 | position meter, m |
//! | 64 | `sigma_velocity_mps` | f64 | 1σ velocity meter, m/s |
//! | 72 | `sigma_angle_rad` | f64 | 1σ angle meter, rad |
//! | 80 | `sigma_position_m` | f64 | 1σ position meter, m |
//! | 88 | `meters_present` | u8 | bit0 velocity, bit1 angle, bit2 position |
//! | 89 | `_pad` | \[u8; 7\] | zero |
//! | 96 | `sensor_instance` | u64 | random id per sensor-sim start |
//! | 104 | `origin_ns` | u64 | ns, just before publishing |
//! | 112 | `intended_ns` | u64 | ns, intended send time (paced runs), else `origin_ns` |
//!
//! [`TruthSample`](payloads::TruthSample), 136 bytes: `seq` u64 @0, `t_s` @8,
//! `error_velocity_mps` @16, `error_tilt_rad` @24, `error_position_m` @32 (true INS error),
//! `vehicle_velocity_mps` @40, `vehicle_angle_rad` @48, `vehicle_position_m` @56 (true motion),
//! `params` \[f64; 8\] @64 (true f1..f8, SI), `origin_ns` u64 @128.
//!
//! [`Estimate`](payloads::Estimate), 1856 bytes:
//!
//! | offset | field | type | unit / meaning |
//! |---|---|---|---|
//! | 0 | `cycle` | u64 | estimator cycle counter |
//! | 8 | `mode` | u8 | 0 full, 1 reduced |
//! | 9 | `active_mask` | u8 | bit i = f(i+1) estimated |
//! | 10 | `rank` | u8 | rank of the information matrix |
//! | 11 | `n_unobservable` | u8 | valid rows of `unobservable` (0..2) |
//! | 12 | `solve_status` | u8 | 0 solved; 1 no measurements, 2 unobservable, 3 nothing observable with the meters in use, 4 other |
//! | 13 | `mode_refused` | u8 | 1 = a mode command was refused at the cycle's start |
//! | 14 | `prior_reset` | u8 | 1 = the carried prior failed its test against the cycle's data |
//! | 15 | `_pad` | \[u8; 1\] | zero |
//! | 16 | `t0_s` | f64 | cycle start, s |
//! | 24 | `t1_s` | f64 | cycle end, s |
//! | 32 | `n_measurements` | u64 | scalar measurements in the cycle |
//! | 40 | `delta` | \[f64; 8\] | ΔF relative to t0, SI, 0 where inactive |
//! | 104 | `sigma` | \[f64; 8\] | 1σ of ΔF |
//! | 168 | `covariance` | \[f64; 64\] | cov(ΔF), row-major |
//! | 680 | `consider_sigma` | \[f64; 8\] | 1σ including the dropped parameters |
//! | 744 | `unobservable` | \[f64; 16\] | two null-space combinations, 8 weights each |
//! | 872 | `residual_chi2` | f64 | weighted residual sum of squares |
//! | 880 | `dof` | f64 | its degrees of freedom |
//! | 888 | `compensation_origin_s` | f64 | time the compensation refers to, s |
//! | 896 | `compensation` | \[f64; 8\] | cumulative compensation C ⊕ ΔF, SI |
//! | 960 | `compensation_covariance` | \[f64; 64\] | its covariance, row-major |
//! | 1472 | `compensation_id` | u64 | id of that compensation state |
//! | 1480 | `mode_command_seq` | u64 | last `ModeCommand::seq` applied (0 none) |
//! | 1488 | `last_raw_seq` | u64 | last raw `seq` in the cycle |
//! | 1496 | `last_raw_origin_ns` | u64 | its `origin_ns` |
//! | 1504 | `published_ns` | u64 | ns, just before publishing |
//! | 1512 | `meters_in_use` | u8 | meters the estimate rests on (bits as `meters_present`) |
//! | 1513 | `reformed_dropped_mask` | u8 | parameters dropped because the meters in use cannot determine them |
//! | 1514 | `meters_degraded` | u8 | 1 = no observable set with the meters in use: no estimate, compensation kept |
//! | 1515 | `_pad_meters` | \[u8; 5\] | zero |
//! | 1520 | `meters` | \[`MeterReport`; 3\] | velocity, angle, position (112 bytes each, below) |
//!
//! [`MeterReport`](payloads::MeterReport), 112 bytes (σ in the meter's unit: m/s, rad, m): `state` u8 @0
//! (0 nominal, 1 re-weighted, 2 excluded), `event` u8 @1 (0 none, 1 excluded, 2 re-weighted, 3 readmitted),
//! `reason` u8 @2 (0 none, 1 noise, 2 collapse, 3 dead, 4 gated, 5 passed, 6 noise excessive),
//! `passing_cycles` u8 @3, `_pad` \[u8; 4\] @4, `sigma_nominal_si` @8, `sigma_used_si` @16 (∞ when
//! excluded), `sigma_estimated_si` @24 (σ·√ν), `rows_used` u64 @32, `samples_gated` u64 @40, `samples_seen`
//! u64 @48, `nu` @56 (χ²_m/E\[χ²_m\]), `expected_chi2` @64, `llr_noise` @72, `llr_collapse` @80,
//! `threshold_low` @88, `threshold_high` @96 (Wald's ln B, ln A), `last_reading_t_s` @104.
//!
//! [`ModeCommand`](payloads::ModeCommand), 64 bytes: `seq` u64 @0 (from 1), `mode` u8 @8,
//! `active_mask` u8 @9, `forget_prior` u8 @10 (1 = drop priors of re-activated parameters),
//! `_pad` \[u8; 5\] @11, `decided_at_cycle` u64 @16, `monitored_param` i32 @24 (0..7, -1 none),
//! `reason_code` u32 @28, `statistic` @32, `threshold_low` @40, `threshold_high` @48,
//! `decided_ns` u64 @56.
//!
//! [`NavSample`](payloads::NavSample), 104 bytes: `seq` u64 @0 (the raw `seq`), `t_s` @8,
//! `velocity_mps` @16, `angle_rad` @24, `position_m` @32 (compensated), `sigma_velocity_mps`
//! @40, `sigma_angle_rad` @48, `sigma_position_m` @56, `compensation_id` u64 @64, `degraded` u8
//! @72, `meters_mask` u8 @73 (meters the compensation rests on), `_pad` \[u8; 6\] @74, `origin_ns` u64 @80 (of the raw sample), `received_ns` u64 @88,
//! `published_ns` u64 @96.
//!
//! ## Stopping, crashing, restarting
//!
//! - SIGINT/SIGTERM: iceoryx2's handler (installed by [`Bus::open`]) turns them into a stop
//!   request; [`Waiter::wait`] returns [`WaitOutcome::Stop`], the loop ends and the ports drop.
//!   A clean exit leaves no file of the prefix, except iceoryx2's by-design
//!   `<prefix>_…global_mgmt` node counter in `/dev/shm`.
//! - A process killed with SIGKILL leaves its node and ports behind, including its publisher
//!   slot. The next [`Bus::open`] under the prefix removes them (`Node::list` → `NodeState::Dead`
//!   → `try_remove_stale_resources`), so the restarted process can publish again.
//!   `selforg-bus cleanup --prefix P` does the same from a script. Never delete files in
//!   `/dev/shm` by hand.
//! - Throwaway prefixes (one per test) would each leave their `global_mgmt` counter forever;
//!   [`release_prefix`] (`selforg-bus release --prefix P`) removes it once no node of the prefix
//!   exists. [`shm_entries_for_prefix`] lists what a prefix holds, for leak checks.

pub mod payloads;
pub mod process_name;
pub mod screen;
pub mod services;

mod alive;
pub mod attach;
mod bus;
mod clock;
mod error;
mod port;
mod prefix;
mod stamp;
mod stop;
mod waiter;
mod wakeups;

pub use alive::set_alive_hook;
pub use attach::ATTACH_TIMEOUT;
pub use bus::{Bus, BusConfig};
pub use clock::monotonic_ns;
pub use error::BusError;
pub use port::{BLOCK_SLEEP, BLOCK_YIELDS, Backpressure, Payload, Receiver, SendStats, Sender, Wake, Wakeable};
pub use prefix::{
    CleanupReport, DEFAULT_PREFIX, MAX_PREFIX_LEN, PREFIX_ENV, cleanup_dead_nodes, iceoryx2_config, prefix_from_env_or,
    release_prefix, shm_entries_for_prefix, validate_prefix,
};
pub use process_name::{ProcessName, UnknownProcess};
pub use services::ServiceSpec;
pub use stamp::Stamped;
pub use stop::{Stop, install_signal_handler, request_stop, stop_requested};
pub use waiter::{TICK_FOUND_DATA_AGE, WaitOutcome, Waiter};
pub use wakeups::flush_batches_due_by;
