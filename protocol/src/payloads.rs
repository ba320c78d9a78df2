//! The payload types that travel over the bus, one `#[repr(C)]` struct per service.
//!
//! Rules every type here follows, so that a process written in another language (or another
//! Rust crate) can share them byte for byte:
//!
//! - `#[repr(C)]`, only fixed-size numbers and arrays of numbers, no pointers, no `bool`.
//! - Every implicit gap is filled by an explicit `_pad` field (always written as zero), so
//!   `size_of` equals the sum of the field sizes and the layout is pinned by the `const`
//!   assertions at the end of this file.
//! - The iceoryx2 type name carries a version (`selforg.<Name>.v1`). iceoryx2 compares the
//!   type name, size and alignment when a service is opened, so a process built against an
//!   incompatible layout is refused instead of misreading bytes. Bump the version whenever a
//!   field is added, removed, reordered or changes its meaning.
//! - All quantities are SI and every field name ends in its unit: `_s` seconds of simulated
//!   time, `_ns` nanoseconds of `CLOCK_MONOTONIC`, `_mps` m/s, `_rad` radians, `_m` metres.
//!
//! The eight disturbances f1..f8 are always in this order (index 0..7), in SI:
//! f1 accelerometer bias \[m/s²\], f2 gyro drift \[rad/s\], f3 initial velocity error \[m/s\],
//! f4 initial tilt \[rad\], f5 initial position error \[m\], f6 velocity-meter bias \[m/s\],
//! f7 angle-meter bias \[rad\], f8 position-meter bias \[m\].

use core::mem::{offset_of, size_of};

use iceoryx2::prelude::ZeroCopySend;
use model::Mode;

/// Number of disturbance parameters f1..f8 carried in every vector: the model's.
pub use model::PARAM_COUNT;

/// Bit of [`RawSample::meters_present`]: the velocity meter reading is valid.
pub const METER_VELOCITY: u8 = 1 << 0;
/// Bit of [`RawSample::meters_present`]: the angle meter reading is valid.
pub const METER_ANGLE: u8 = 1 << 1;
/// Bit of [`RawSample::meters_present`]: the position meter reading is valid.
pub const METER_POSITION: u8 = 1 << 2;
/// All three meter bits.
pub const METERS_ALL: u8 = METER_VELOCITY | METER_ANGLE | METER_POSITION;

/// Active mask with all eight parameters f1..f8 (bit i = f(i+1)).
pub const ACTIVE_ALL: u8 = 0xff;

/// Value of [`ModeCommand::monitored_param`] when no single parameter is monitored.
pub const NO_MONITORED_PARAM: i32 = -1;

/// One sensor epoch: the INS indications and the external meter readings at simulated time
/// `t_s`. Published by sensor-sim on [`RAW`](crate::services::RAW), one per simulation step.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("selforg.RawSample.v1")]
pub struct RawSample {
    /// Sample counter, 0, 1, 2, … within one sensor-sim run (restarts with `sensor_instance`).
    pub seq: u64,
    /// Simulated time of the epoch \[s\].
    pub t_s: f64,
    /// INS velocity indication \[m/s\].
    pub ins_velocity_mps: f64,
    /// INS angle (heading/track) indication \[rad\].
    pub ins_angle_rad: f64,
    /// INS position indication \[m\].
    pub ins_position_m: f64,
    /// External velocity meter reading \[m/s\]; valid when bit 0 of `meters_present` is set.
    pub meter_velocity_mps: f64,
    /// External angle meter reading \[rad\]; valid when bit 1 of `meters_present` is set.
    pub meter_angle_rad: f64,
    /// External position meter reading \[m\]; valid when bit 2 of `meters_present` is set.
    pub meter_position_m: f64,
    /// 1σ noise of the velocity meter \[m/s\].
    pub sigma_velocity_mps: f64,
    /// 1σ noise of the angle meter \[rad\].
    pub sigma_angle_rad: f64,
    /// 1σ noise of the position meter \[m\].
    pub sigma_position_m: f64,
    /// Which meter readings are valid: bit 0 velocity, bit 1 angle, bit 2 position
    /// ([`METER_VELOCITY`], [`METER_ANGLE`], [`METER_POSITION`]).
    pub meters_present: u8,
    /// Explicit padding to the next 8-byte boundary; always zero.
    pub _pad: [u8; 7],
    /// Random id drawn once per sensor-sim process start; a change means `seq` restarted.
    pub sensor_instance: u64,
    /// `CLOCK_MONOTONIC` \[ns\] taken just before publishing (see [`crate::monotonic_ns`]).
    pub origin_ns: u64,
    /// Intended send time \[ns, `CLOCK_MONOTONIC`\] in paced/open-loop runs; equals `origin_ns`
    /// otherwise. `origin_ns - intended_ns` is the sender's own lateness.
    pub intended_ns: u64,
}

/// The true state behind one [`RawSample`] (same `seq` and `t_s`), for evaluation only.
/// Published by sensor-sim on [`TRUTH`](crate::services::TRUTH); no estimating process may read it.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("selforg.TruthSample.v1")]
pub struct TruthSample {
    /// The `seq` of the raw sample this truth belongs to.
    pub seq: u64,
    /// Simulated time \[s\].
    pub t_s: f64,
    /// True INS velocity error δv \[m/s\].
    pub error_velocity_mps: f64,
    /// True INS platform tilt φ \[rad\].
    pub error_tilt_rad: f64,
    /// True INS position error δs \[m\].
    pub error_position_m: f64,
    /// True vehicle velocity \[m/s\].
    pub vehicle_velocity_mps: f64,
    /// True vehicle angle \[rad\].
    pub vehicle_angle_rad: f64,
    /// True vehicle position \[m\].
    pub vehicle_position_m: f64,
    /// True disturbances f1..f8 in SI (units in the module doc).
    pub params: [f64; PARAM_COUNT],
    /// `CLOCK_MONOTONIC` \[ns\] taken just before publishing.
    pub origin_ns: u64,
}

/// The result of one estimator cycle. Published by the estimator on
/// [`ESTIMATE`](crate::services::ESTIMATE) once per cycle (service history 1: a late joiner
/// gets the latest one).
///
/// Vectors are indexed by parameter (0 = f1 … 7 = f8); matrices are 8×8 row-major
/// (`m[row * 8 + col]`). Entries of inactive parameters are 0.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("selforg.Estimate.v3")]
pub struct Estimate {
    /// Cycle counter of the estimator, 0, 1, 2, … (survives estimator restarts via checkpoint).
    pub cycle: u64,
    /// Mode used for this cycle: [`Mode::wire`] of full (0) or reduced (1); read it with [`Mode::from_wire`].
    pub mode: u8,
    /// Parameters estimated in this cycle: bit i set = f(i+1) active.
    pub active_mask: u8,
    /// Numerical rank of the information matrix of the active parameters.
    pub rank: u8,
    /// Number of valid null-space combinations in `unobservable` (0, 1 or 2).
    pub n_unobservable: u8,
    /// Why the cycle has no estimate: [`SOLVE_STATUS_SOLVED`] (it has one) or another `SOLVE_STATUS_*` code;
    /// without an estimate the compensation is unchanged and `sigma` is ∞.
    pub solve_status: u8,
    /// 1 = a mode command was refused at this cycle's start (its seq and reason are in the estimator's log);
    /// 0 = none was.
    pub mode_refused: u8,
    /// 1 = the carried prior failed its test against this cycle's data and the cycle was solved with the
    /// scenario's prior (the full form re-learned by itself); 0 = it did not.
    pub prior_reset: u8,
    /// Explicit padding to the next 8-byte boundary; always zero.
    pub _pad: [u8; 1],
    /// Simulated start of the cycle t0 \[s\]; `delta` is relative to this origin.
    pub t0_s: f64,
    /// Simulated end of the cycle t1 \[s\].
    pub t1_s: f64,
    /// Number of scalar measurements accumulated in the cycle.
    pub n_measurements: u64,
    /// ΔF: the correction of f1..f8 estimated in this cycle, relative to t0 (SI; 0 where inactive).
    pub delta: [f64; PARAM_COUNT],
    /// 1σ of each ΔF component (SI; 0 where inactive).
    pub sigma: [f64; PARAM_COUNT],
    /// Covariance of ΔF, 8×8 row-major (SI², 0 in inactive rows/columns).
    pub covariance: [f64; PARAM_COUNT * PARAM_COUNT],
    /// 1σ of each ΔF component including the uncertainty of the dropped (inactive) parameters
    /// (consider covariance); equals `sigma` in full mode.
    pub consider_sigma: [f64; PARAM_COUNT],
    /// Up to two unobservable combinations (null-space vectors), 8 weights each:
    /// `[0..8]` first, `[8..16]` second; only the first `n_unobservable` are valid.
    pub unobservable: [f64; 2 * PARAM_COUNT],
    /// Weighted residual sum of squares χ² of the cycle (dimensionless).
    pub residual_chi2: f64,
    /// Degrees of freedom of `residual_chi2` (measurements minus rank).
    pub dof: f64,
    /// Simulated time the cumulative compensation refers to \[s\].
    pub compensation_origin_s: f64,
    /// Cumulative compensation C ⊕ ΔF after this cycle, f1..f8 in SI.
    pub compensation: [f64; PARAM_COUNT],
    /// Covariance of the cumulative compensation, 8×8 row-major (SI²).
    pub compensation_covariance: [f64; PARAM_COUNT * PARAM_COUNT],
    /// Id of the compensation state after this cycle; consumers tag what they compute with it.
    pub compensation_id: u64,
    /// `seq` of the last [`ModeCommand`] applied (0 when none was ever applied).
    pub mode_command_seq: u64,
    /// `seq` of the last raw sample accumulated in this cycle.
    pub last_raw_seq: u64,
    /// `origin_ns` of that raw sample \[ns\].
    pub last_raw_origin_ns: u64,
    /// `CLOCK_MONOTONIC` \[ns\] taken just before publishing this estimate.
    pub published_ns: u64,
    /// Meters the estimate of this cycle rests on (bits as [`RawSample::meters_present`]): not excluded,
    /// possibly re-weighted.
    pub meters_in_use: u8,
    /// Parameters left out of the active set because the meters in use cannot determine them (bit i =
    /// f(i+1)); they keep their compensation, and their uncertainty stays in `compensation_covariance`.
    pub reformed_dropped_mask: u8,
    /// 1 = no observable parameter set remains with the meters in use: no estimate, the compensation is
    /// the previous one (consumers flag what rests on it degraded); 0 = normal.
    pub meters_degraded: u8,
    /// Explicit padding to the next 8-byte boundary; always zero.
    pub _pad_meters: [u8; 5],
    /// Per meter (0 velocity, 1 angle, 2 position): its state, σ, gate and variance-test statistics in
    /// this cycle.
    pub meters: [MeterReport; METER_COUNT],
}

/// Value of [`Estimate::solve_status`]: the cycle has an estimate.
pub const SOLVE_STATUS_SOLVED: u8 = 0;
/// Value of [`Estimate::solve_status`]: no measurement was accepted in the cycle.
pub const SOLVE_STATUS_NO_MEASUREMENTS: u8 = 1;
/// Value of [`Estimate::solve_status`]: the requested set is not determined by the data (rank in `rank`, the
/// combinations in `unobservable`).
pub const SOLVE_STATUS_UNOBSERVABLE: u8 = 2;
/// Value of [`Estimate::solve_status`]: the meters in use determine none of the requested set.
pub const SOLVE_STATUS_NOTHING_OBSERVABLE: u8 = 3;
/// Value of [`Estimate::solve_status`]: any other reason (the estimator's log names it).
pub const SOLVE_STATUS_OTHER: u8 = 4;

/// Number of external meters (velocity, angle, position), the order of [`Estimate::meters`].
pub const METER_COUNT: usize = 3;

/// Value of [`MeterReport::state`]: the meter is used with its nominal σ.
pub const METER_STATE_NOMINAL: u8 = 0;
/// Value of [`MeterReport::state`]: the meter is used with a re-estimated σ (`sigma_used_si`).
pub const METER_STATE_REWEIGHTED: u8 = 1;
/// Value of [`MeterReport::state`]: the meter is not used (still watched for re-admission).
pub const METER_STATE_EXCLUDED: u8 = 2;

/// Value of [`MeterReport::event`]: nothing changed in this cycle.
pub const METER_EVENT_NONE: u8 = 0;
/// Value of [`MeterReport::event`]: the meter was excluded in this cycle.
pub const METER_EVENT_EXCLUDED: u8 = 1;
/// Value of [`MeterReport::event`]: the meter's σ was re-estimated and its rows re-weighted in this cycle.
pub const METER_EVENT_REWEIGHTED: u8 = 2;
/// Value of [`MeterReport::event`]: the meter returned to its nominal σ in this cycle.
pub const METER_EVENT_READMITTED: u8 = 3;

/// Value of [`MeterReport::reason`]: no event.
pub const METER_REASON_NONE: u8 = 0;
/// Value of [`MeterReport::reason`]: the variance test accepted λσ² (a noise increase).
pub const METER_REASON_NOISE: u8 = 1;
/// Value of [`MeterReport::reason`]: the lower-tail variance test accepted a collapse (a stuck meter).
pub const METER_REASON_COLLAPSE: u8 = 2;
/// Value of [`MeterReport::reason`]: no reading for longer than the dead timeout.
pub const METER_REASON_DEAD: u8 = 3;
/// Value of [`MeterReport::reason`]: the gate rejected far more than its nominal rate.
pub const METER_REASON_GATED: u8 = 4;
/// Value of [`MeterReport::reason`]: the residuals passed for the probation cycles (re-admission).
pub const METER_REASON_PASSED: u8 = 5;
/// Value of [`MeterReport::reason`]: the variance test accepted a noise level too high to be believed
/// (σ̂ beyond the exclusion ratio): the meter is excluded rather than re-weighted.
pub const METER_REASON_NOISE_EXCESSIVE: u8 = 6;

/// One meter's part of an [`Estimate`]: state, σ, gate and variance-test statistics of one cycle. σ fields
/// are in the meter's unit (velocity m/s, angle rad, position m), hence the `_si` suffix.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct MeterReport {
    /// [`METER_STATE_NOMINAL`], [`METER_STATE_REWEIGHTED`] or [`METER_STATE_EXCLUDED`], as used in this cycle.
    pub state: u8,
    /// [`METER_EVENT_NONE`], [`METER_EVENT_EXCLUDED`], [`METER_EVENT_REWEIGHTED`] or [`METER_EVENT_READMITTED`].
    pub event: u8,
    /// Why (`METER_REASON_*`).
    pub reason: u8,
    /// Consecutive passing cycles counted towards re-admission (saturates at 255).
    pub passing_cycles: u8,
    /// Explicit padding to the next 8-byte boundary; always zero.
    pub _pad: [u8; 4],
    /// The σ the meter claims (its raw samples' σ) \[meter unit\].
    pub sigma_nominal_si: f64,
    /// The σ its rows were weighted with in this cycle's solution (∞ when excluded) \[meter unit\].
    pub sigma_used_si: f64,
    /// σ̂ estimated from this cycle's post-fit residuals, σ_nominal·√ν (NaN without readings) \[meter unit\].
    pub sigma_estimated_si: f64,
    /// Readings that entered this cycle's solution.
    pub rows_used: u64,
    /// Readings rejected by the per-sample gate in this cycle.
    pub samples_gated: u64,
    /// Readings present in this cycle (the meter's bit set in the raw samples).
    pub samples_seen: u64,
    /// ν: the variance ratio of the cycle's current part, the mean of d²/6σ² over its second differences at the
    /// nominal σ (`estimator::variance`; NaN without readings).
    pub nu: f64,
    /// k = 18n/35 for n second differences, the degrees of freedom of the variance test's increment.
    pub expected_chi2: f64,
    /// Wald's log-likelihood ratio of the noise test (H1: λ_up·σ²) after this cycle.
    pub llr_noise: f64,
    /// Wald's log-likelihood ratio of the collapse test (H1: λ_down·σ²) after this cycle.
    pub llr_collapse: f64,
    /// ln(β/(1−α)): accept H0 at or below.
    pub threshold_low: f64,
    /// ln((1−β)/α): accept H1 at or above.
    pub threshold_high: f64,
    /// Simulated time of the meter's last reading \[s\] (NaN: none yet).
    pub last_reading_t_s: f64,
}

/// A mode switch decided by the supervisor. Published on [`MODE`](crate::services::MODE)
/// (service history 1: a restarted estimator gets the latest command). The estimator applies it
/// at the next cycle boundary and echoes `seq` in [`Estimate::mode_command_seq`].
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("selforg.ModeCommand.v1")]
pub struct ModeCommand {
    /// Command counter of the supervisor, starting at 1 (0 means "no command" in an Estimate).
    pub seq: u64,
    /// Commanded mode: [`Mode::wire`] of full (0) or reduced (1); read it with [`Mode::from_wire`].
    pub mode: u8,
    /// Parameters to estimate: bit i set = f(i+1) active ([`ACTIVE_ALL`] in full mode).
    pub active_mask: u8,
    /// 1 = the estimator shall drop its prior for the newly activated parameters, 0 = keep it.
    pub forget_prior: u8,
    /// Explicit padding to the next 8-byte boundary; always zero.
    pub _pad: [u8; 5],
    /// `Estimate::cycle` of the estimate that triggered the decision.
    pub decided_at_cycle: u64,
    /// Index 0..7 of the parameter whose test triggered the decision, or -1
    /// ([`NO_MONITORED_PARAM`]).
    pub monitored_param: i32,
    /// Supervisor-defined reason of the decision (documented by the supervisor; 0 = unspecified).
    pub reason_code: u32,
    /// Value of the test statistic at the decision (dimensionless).
    pub statistic: f64,
    /// Lower decision threshold of the test (dimensionless).
    pub threshold_low: f64,
    /// Upper decision threshold of the test (dimensionless).
    pub threshold_high: f64,
    /// `CLOCK_MONOTONIC` \[ns\] when the decision was taken (just before publishing).
    pub decided_ns: u64,
}

/// The compensated navigation solution for one raw sample. Published by the compensator on
/// [`NAV`](crate::services::NAV), one per [`RawSample`].
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("selforg.NavSample.v2")]
pub struct NavSample {
    /// The `seq` of the raw sample this solution was computed from.
    pub seq: u64,
    /// Simulated time \[s\].
    pub t_s: f64,
    /// Compensated velocity (INS indication − predicted INS error) \[m/s\].
    pub velocity_mps: f64,
    /// Compensated angle \[rad\].
    pub angle_rad: f64,
    /// Compensated position \[m\].
    pub position_m: f64,
    /// 1σ of the compensated velocity \[m/s\].
    pub sigma_velocity_mps: f64,
    /// 1σ of the compensated angle \[rad\].
    pub sigma_angle_rad: f64,
    /// 1σ of the compensated position \[m\].
    pub sigma_position_m: f64,
    /// `Estimate::compensation_id` of the compensation applied (0 = none yet).
    pub compensation_id: u64,
    /// 1 = degraded (no compensation yet, or it is stale, or the estimator could not re-form around the
    /// meters left); 0 = nominal.
    pub degraded: u8,
    /// Meters the applied compensation rests on (bits as [`RawSample::meters_present`];
    /// [`Estimate::meters_in_use`] of the estimate applied; 0 = no compensation yet).
    pub meters_mask: u8,
    /// Explicit padding to the next 8-byte boundary; always zero.
    pub _pad: [u8; 6],
    /// `origin_ns` of the raw sample \[ns\] (end-to-end latency = `published_ns - origin_ns`).
    pub origin_ns: u64,
    /// `CLOCK_MONOTONIC` \[ns\] when the compensator received the raw sample.
    pub received_ns: u64,
    /// `CLOCK_MONOTONIC` \[ns\] taken just before publishing this sample.
    pub published_ns: u64,
}

/// Every payload type starts as all zeros: counters 0, values 0.0, flags cleared, padding zero.
macro_rules! zeroed_default {
    ($($ty:ty),* $(,)?) => {$(
        impl $ty {
            /// All fields zero (numbers 0, flags cleared, padding zero).
            pub const fn zeroed() -> Self {
                // SAFETY: the type is `repr(C)` and consists only of integers, floats and arrays
                // of them, for which the all-zero bit pattern is a valid value.
                unsafe { core::mem::zeroed() }
            }
        }

        impl Default for $ty {
            fn default() -> Self {
                Self::zeroed()
            }
        }
    )*};
}

zeroed_default!(RawSample, TruthSample, Estimate, NavSample, MeterReport);

// SAFETY (both impls): `repr(C)`, numbers and arrays of numbers only, every gap an explicit `_pad` field (the
// layout assertions at the end of this file), so every byte is initialized, every bit pattern is a valid value
// and all zeros is one: what `bytemuck::Pod` and `Zeroable` ask. They let the write-ahead checkpoints store
// these payloads as their bytes ([`to_hex`]).
unsafe impl bytemuck::Zeroable for Estimate {}
unsafe impl bytemuck::Pod for Estimate {}
// SAFETY: as for `Estimate`.
unsafe impl bytemuck::Zeroable for ModeCommand {}
unsafe impl bytemuck::Pod for ModeCommand {}

/// Why a checkpoint's hex text is not a payload ([`from_hex`]).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum HexError {
    /// Not two ASCII characters per byte of the payload.
    #[error("expected {expected} hex digits, found {found} characters")]
    Length {
        /// Twice the payload's size.
        expected: usize,
        /// The length of the text, in bytes.
        found: usize,
    },
    /// The two characters at `offset` are not a hex byte.
    #[error("not hex at {offset}")]
    Digit {
        /// Offset of the byte's first character in the text.
        offset: usize,
    },
}

/// The payload's bytes in hex (two lower-case digits per byte, in memory order): how the write-ahead
/// checkpoints store the last published estimate or command.
pub fn to_hex<T: bytemuck::Pod>(value: &T) -> String {
    bytemuck::bytes_of(value).iter().map(|b| format!("{b:02x}")).collect()
}

/// The inverse of [`to_hex`].
pub fn from_hex<T: bytemuck::Pod>(hex: &str) -> Result<T, HexError> {
    let size = size_of::<T>();
    if hex.len() != 2 * size || !hex.is_ascii() {
        return Err(HexError::Length { expected: 2 * size, found: hex.len() });
    }
    let mut value = T::zeroed();
    for (k, byte) in bytemuck::bytes_of_mut(&mut value).iter_mut().enumerate() {
        let offset = 2 * k;
        *byte = u8::from_str_radix(&hex[offset..offset + 2], 16).map_err(|_| HexError::Digit { offset })?;
    }
    Ok(value)
}

impl ModeCommand {
    /// All fields zero (numbers 0, flags cleared, padding zero). Note that `monitored_param` 0
    /// means f1; [`ModeCommand::default`] sets it to [`NO_MONITORED_PARAM`] instead.
    pub const fn zeroed() -> Self {
        // SAFETY: as for the other payloads: only integers and floats, all-zero is valid.
        unsafe { core::mem::zeroed() }
    }
}

impl Default for ModeCommand {
    /// A full-mode command with all parameters active and no monitored parameter.
    fn default() -> Self {
        Self { mode: Mode::Full.wire(), active_mask: ACTIVE_ALL, monitored_param: NO_MONITORED_PARAM, ..Self::zeroed() }
    }
}

impl RawSample {
    /// Whether the meter bit(s) in `bit` ([`METER_VELOCITY`], …) are all set.
    pub fn has_meter(&self, bit: u8) -> bool {
        self.meters_present & bit == bit
    }
}

impl Estimate {
    /// The report of meter `k` (0 velocity, 1 angle, 2 position).
    pub fn meter(&self, k: usize) -> &MeterReport {
        &self.meters[k]
    }

    /// Whether parameter index `param` (0 = f1 … 7 = f8) was active in this cycle.
    pub fn is_active(&self, param: usize) -> bool {
        param < PARAM_COUNT && self.active_mask & (1 << param) != 0
    }

    /// The valid null-space combinations (0, 1 or 2 slices of 8 weights).
    pub fn unobservable_combinations(&self) -> impl Iterator<Item = &[f64]> {
        self.unobservable.chunks_exact(PARAM_COUNT).take(usize::from(self.n_unobservable.min(2)))
    }
}

// Compile-time layout checks: sizes are pinned, and a few offsets on either side of each
// explicit padding prove that no implicit padding crept in. A failing assertion here means the
// layout changed: bump the `type_name` version and update the numbers and the crate docs.
const _: () = assert!(size_of::<RawSample>() == 120);
const _: () = assert!(offset_of!(RawSample, meters_present) == 88);
const _: () = assert!(offset_of!(RawSample, sensor_instance) == 96);
const _: () = assert!(offset_of!(RawSample, intended_ns) == 112);

const _: () = assert!(size_of::<TruthSample>() == 136);
const _: () = assert!(offset_of!(TruthSample, params) == 64);
const _: () = assert!(offset_of!(TruthSample, origin_ns) == 128);

const _: () = assert!(offset_of!(Estimate, mode) == 8);
const _: () = assert!(offset_of!(Estimate, solve_status) == 12);
const _: () = assert!(offset_of!(Estimate, t0_s) == 16);
const _: () = assert!(offset_of!(Estimate, delta) == 40);
const _: () = assert!(offset_of!(Estimate, covariance) == 168);
const _: () = assert!(offset_of!(Estimate, residual_chi2) == 872);
const _: () = assert!(offset_of!(Estimate, compensation) == 896);
const _: () = assert!(offset_of!(Estimate, compensation_id) == 1472);
const _: () = assert!(offset_of!(Estimate, published_ns) == 1504);
const _: () = assert!(offset_of!(Estimate, meters_in_use) == 1512);
const _: () = assert!(offset_of!(Estimate, meters) == 1520);
const _: () = assert!(size_of::<Estimate>() == 1520 + 3 * 112);

const _: () = assert!(size_of::<MeterReport>() == 112);
const _: () = assert!(offset_of!(MeterReport, _pad) == 4);
const _: () = assert!(offset_of!(MeterReport, sigma_nominal_si) == 8);
const _: () = assert!(offset_of!(MeterReport, rows_used) == 32);
const _: () = assert!(offset_of!(MeterReport, nu) == 56);
const _: () = assert!(offset_of!(MeterReport, last_reading_t_s) == 104);

const _: () = assert!(size_of::<ModeCommand>() == 64);
const _: () = assert!(offset_of!(ModeCommand, decided_at_cycle) == 16);
const _: () = assert!(offset_of!(ModeCommand, monitored_param) == 24);
const _: () = assert!(offset_of!(ModeCommand, statistic) == 32);
const _: () = assert!(offset_of!(ModeCommand, decided_ns) == 56);

const _: () = assert!(size_of::<NavSample>() == 104);
const _: () = assert!(offset_of!(NavSample, degraded) == 72);
const _: () = assert!(offset_of!(NavSample, meters_mask) == 73);
const _: () = assert!(offset_of!(NavSample, _pad) == 74);
const _: () = assert!(offset_of!(NavSample, origin_ns) == 80);
const _: () = assert!(offset_of!(NavSample, published_ns) == 96);
