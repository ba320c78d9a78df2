//! The meters' self-organization: per-meter sums, the gate, the variance tests, exclusion, re-weighting and
//! re-admission (`model.md`, "Meters: failures and unstable operation"; `docs/estimator.md`, "Meters").
//!
//! **Per-meter sums.** Each meter m keeps its own information-form sums N_m, b_m, c_m, n_m at its nominal σ,
//! split into [`BLOCKS`] equal spans of the cycle. The cycle's sums are Σ_m Σ_b w_{m,b}·(N, b, c)_{m,b} with
//! w = σ_nominal²/σ_used² (1 nominal, 1/r² re-weighted by σ_used = r·σ_nominal, 0 excluded): excluding is
//! leaving a meter out, re-weighting is a scaling, and nothing is read again.
//!
//! **Per sample** ([`crate::gate`]): each reading is judged against a local predictor of the raw INS − meter
//! difference; a rejected reading is counted (`samples_gated`), not accumulated. An accepted one adds its row
//! and, with its two accepted predecessors, a squared second difference to its block's noise sum.
//!
//! **Per cycle, per meter** — decided at the cycle end, *before* the cycle is solved, so the estimate published
//! for the cycle already rests on the meters' honest σ (the variance statistic does not depend on the
//! solution, so nothing has to be solved twice; weights applied "from the next cycle" would publish one more
//! estimate, and one more σ for the supervisor's mean test, built on a σ known to be wrong):
//! 1. The blocks' noise ratios ν_b locate a change inside the cycle: the split into an earlier and a current
//!    part that maximizes the likelihood of two noise levels is taken when its log-likelihood ratio against
//!    one level exceeds ln A. The *current* part (the whole cycle without a split) is what is tested, and its
//!    σ̂ = σ_nominal·√ν is what the meter is re-weighted with: a noise increase in the middle of a cycle is
//!    estimated from the samples after it, not diluted by those before.
//! 2. Dead: no reading for `dead_timeout_s` (never less than 3 sample periods) by the cycle's last sample.
//!    Gated: more than `rejected_fraction_limit` of the cycle's readings rejected.
//! 3. Two Wald tests on (k, ν) of the current part ([`crate::variance`]): noise (λ_noise > 1) and collapse
//!    (λ_collapse < 1), each restarted after a decision.
//! 4. The state machine (nominal, re-weighted, excluded):
//!    - nominal or re-weighted → excluded when dead, gated, collapsed, or when the noise test accepts a σ̂
//!      beyond `exclude_sigma_ratio`·σ; nominal → re-weighted (σ_used = σ̂) when the noise test accepts H1;
//!      a re-weighted meter follows its σ̂ every cycle (never below nominal);
//!    - re-weighted or excluded → nominal ("readmitted") after `probation_cycles` passing cycles in a row: a
//!      reading within the timeout, at most half the gated-fraction limit, and both tests accepting H0 at the
//!      nominal σ; any other cycle resets the count (hysteresis: leaving takes one bad cycle, coming back
//!      several good ones, judged at a stricter gate fraction).
//!
//! An excluded meter contributes no row to the cycle it is excluded in (its rows of that cycle are the
//! suspect ones) nor to any later one until readmitted, but it stays gated and tested.
//!
//! **Re-forming** ([`reform`]): without a meter the requested parameter set may not be observable; parameters
//! no remaining row touches are dropped (each excluded meter's own bias, f6, f7, f8), and without a prior the
//! set is reduced further, one parameter at a time in [`DROP_ORDER`], as long as the rank analysis says it is
//! not determined.

use crate::accumulator::Accumulator;
use crate::gate::{Gate, GateOutcome};
use crate::measurement::{Measurement, MeasurementError};
use crate::observability::analyse;
use crate::variance::{VarianceSprt, Verdict, second_difference_dof};
use model::{MeasurementKind, Param, ParamSet};
use nalgebra::DMatrix;
use scenario::MeterSettings;
use serde::{Deserialize, Serialize};

/// Spans per cycle of each meter's sums (where a change inside a cycle can be located).
pub const BLOCKS: usize = 8;
/// Fewer second differences than this in a part of a cycle: no split there.
const MIN_SPLIT_TERMS: u64 = 30;

/// The order in which [`reform`] drops parameters the meters left cannot determine: the meter biases, then
/// the accelerometer bias, then the initial errors, the gyro drift last.
pub const DROP_ORDER: [Param; 8] = [
    Param::PositionMeterBias,
    Param::AngleMeterBias,
    Param::VelocityMeterBias,
    Param::AccelBias,
    Param::InitialPosition,
    Param::InitialTilt,
    Param::InitialVelocity,
    Param::GyroDrift,
];

/// A meter's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MeterStatus {
    Nominal,
    Reweighted,
    Excluded,
}

/// A change of state in a cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MeterEvent {
    Excluded,
    Reweighted,
    Readmitted,
}

/// Why.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MeterReason {
    /// The noise test accepted λ_noise·σ².
    Noise,
    /// The noise test accepted a σ̂ beyond `exclude_sigma_ratio`·σ.
    NoiseExcessive,
    /// The collapse test accepted λ_collapse·σ² (a stuck meter).
    Collapse,
    /// No reading for the dead timeout.
    Dead,
    /// The gate rejected more than the limit.
    Gated,
    /// Passed the probation cycles.
    Passed,
}

/// What a meter keeps from cycle to cycle (checkpointed with the runner's state).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeterState {
    pub status: MeterStatus,
    /// σ_used / σ_nominal (1 when nominal).
    pub sigma_ratio: f64,
    pub noise: VarianceSprt,
    pub collapse: VarianceSprt,
    pub passing_cycles: u32,
    pub last_reading_t_s: Option<f64>,
    /// The σ its last reading claimed.
    #[serde(default)]
    pub sigma_nominal: Option<f64>,
}

impl MeterState {
    pub fn new(settings: &MeterSettings) -> MeterState {
        MeterState {
            status: MeterStatus::Nominal,
            sigma_ratio: 1.0,
            noise: VarianceSprt::new(settings.lambda_noise, settings.alpha, settings.beta),
            collapse: VarianceSprt::new(settings.lambda_collapse, settings.alpha, settings.beta),
            passing_cycles: 0,
            last_reading_t_s: None,
            sigma_nominal: None,
        }
    }
}

/// One meter in one closed cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeterCycleReport {
    pub kind: MeasurementKind,
    /// The state its rows were used in, in this cycle (after this cycle's decision).
    pub status: MeterStatus,
    pub event: Option<(MeterEvent, MeterReason)>,
    /// The number the event was decided on: Λ of the deciding test (noise, collapse; passed: the noise test's),
    /// the seconds without a reading (dead), the rejected fraction (gated).
    pub statistic: f64,
    pub sigma_nominal: f64,
    /// σ its current rows were weighted with (∞ when excluded).
    pub sigma_used: f64,
    /// σ_nominal·√ν of the current part of the cycle (NaN without second differences).
    pub sigma_estimated: f64,
    pub rows_used: u64,
    pub samples_gated: u64,
    pub samples_seen: u64,
    pub nu: f64,
    pub dof: f64,
    pub llr_noise: f64,
    pub llr_collapse: f64,
    pub ln_lower: f64,
    pub ln_upper: f64,
    pub passing_cycles: u32,
    pub last_reading_t_s: Option<f64>,
    /// First block of the current part (0 without a split inside the cycle).
    pub change_block: usize,
}

/// One meter's open cycle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct MeterCycle {
    blocks: Vec<Accumulator>,
    squares: [f64; BLOCKS],
    terms: [u64; BLOCKS],
    seen: u64,
    gated: u64,
    /// NaN until the first reading of the cycle (JSON: null).
    #[serde(with = "nan_as_null")]
    sigma_nominal: f64,
}

/// An f64 that may be NaN, as a JSON number or null (serde_json writes a NaN as null and cannot read it back).
mod nan_as_null {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_nan() { s.serialize_none() } else { s.serialize_some(v) }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Option::<f64>::deserialize(d).map(|v| v.unwrap_or(f64::NAN))
    }
}

/// Everything of [`Meters`] that changes sample by sample (the gates, the open cycle's per-meter sums, the
/// live meter states): with the settings, what a restarted estimator needs to go on mid-cycle exactly as
/// if it had not stopped. Opaque; serializable exactly (JSON with `float_roundtrip`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetersSnapshot {
    origin_s: f64,
    gates: [Gate; 3],
    open: [MeterCycle; 3],
    states: [MeterState; 3],
    last_epoch_t_s: Option<f64>,
}

impl MeterCycle {
    fn new(origin_s: f64) -> MeterCycle {
        MeterCycle {
            blocks: (0..BLOCKS).map(|_| Accumulator::new(origin_s, ParamSet::FULL)).collect(),
            squares: [0.0; BLOCKS],
            terms: [0; BLOCKS],
            seen: 0,
            gated: 0,
            sigma_nominal: f64::NAN,
        }
    }
}

/// All three meters: gates, open sums, persistent states.
#[derive(Debug, Clone)]
pub struct Meters {
    settings: MeterSettings,
    cycle_s: f64,
    dead_timeout_s: f64,
    origin_s: f64,
    gates: [Gate; 3],
    open: [MeterCycle; 3],
    states: [MeterState; 3],
    last_epoch_t_s: Option<f64>,
}

impl Meters {
    /// Meters for cycles of `cycle_s`, sampled every `sample_period_s` (if known), starting a cycle at
    /// `origin_s`, in `states` (fresh ones when `None`).
    pub fn new(
        settings: MeterSettings,
        cycle_s: f64,
        sample_period_s: Option<f64>,
        origin_s: f64,
        states: Option<[MeterState; 3]>,
    ) -> Meters {
        let dead_timeout_s = settings.dead_timeout_s.max(3.0 * sample_period_s.unwrap_or(0.0));
        Meters {
            gates: std::array::from_fn(|_| Gate::new(settings.gate_sigma, dead_timeout_s)),
            open: std::array::from_fn(|_| MeterCycle::new(origin_s)),
            states: states.unwrap_or_else(|| [MeterState::new(&settings); 3]),
            settings,
            cycle_s,
            dead_timeout_s,
            origin_s,
            last_epoch_t_s: None,
        }
    }

    pub fn states(&self) -> &[MeterState; 3] {
        &self.states
    }

    /// The sample-by-sample state ([`MetersSnapshot`]).
    pub fn snapshot(&self) -> MetersSnapshot {
        MetersSnapshot {
            origin_s: self.origin_s,
            gates: self.gates.clone(),
            open: self.open.clone(),
            states: self.states,
            last_epoch_t_s: self.last_epoch_t_s,
        }
    }

    /// Meters as [`Meters::new`] with the same settings would be after the samples that led to `snapshot`.
    pub fn from_snapshot(
        settings: MeterSettings,
        cycle_s: f64,
        sample_period_s: Option<f64>,
        snapshot: MetersSnapshot,
    ) -> Meters {
        let mut meters = Meters::new(settings, cycle_s, sample_period_s, snapshot.origin_s, Some(snapshot.states));
        meters.gates = snapshot.gates;
        meters.open = snapshot.open;
        meters.last_epoch_t_s = snapshot.last_epoch_t_s;
        meters
    }

    /// Accepted rows in the open cycle, all meters (excluded ones included).
    pub fn count(&self) -> u64 {
        self.open.iter().flat_map(|m| &m.blocks).map(Accumulator::count).sum()
    }

    /// Marks that an epoch at `t_s` was processed (the dead check looks back from the last one).
    pub fn saw_epoch(&mut self, t_s: f64) {
        self.last_epoch_t_s = Some(t_s);
    }

    /// One reading: `raw` is the measurement (INS − meter, nominal σ) for the gate, `residual` the same against
    /// the compensation for the sums. Returns whether the gate accepted it; a bad measurement changes nothing.
    pub fn add(&mut self, raw: &Measurement, residual: &Measurement) -> Result<GateOutcome, MeasurementError> {
        residual.validate()?;
        let k = raw.kind.index();
        let state = &mut self.states[k];
        let open = &mut self.open[k];
        let sigma_gate = raw.sigma * if state.status == MeterStatus::Reweighted { state.sigma_ratio } else { 1.0 };
        let block =
            (((raw.t_s - self.origin_s) / self.cycle_s * BLOCKS as f64).floor().max(0.0) as usize).min(BLOCKS - 1);
        let (outcome, d2) = self.gates[k].judge(raw.t_s, raw.value, sigma_gate, raw.sigma);
        if outcome == GateOutcome::Accepted {
            open.blocks[block].add(residual)?;
            if let Some(d2) = d2 {
                open.squares[block] += d2;
                open.terms[block] += 1;
            }
        } else {
            open.gated += 1;
        }
        open.seen += 1;
        open.sigma_nominal = raw.sigma;
        state.last_reading_t_s = Some(raw.t_s);
        Ok(outcome)
    }

    /// Closes the open cycle: decides each meter's state (module doc), returns the cycle's combined sums with
    /// the decided weights and the per-meter reports, and opens the next cycle at `next_origin_s`.
    pub fn close(&mut self, next_origin_s: f64) -> (Accumulator, [MeterCycleReport; 3]) {
        let mut combined = Accumulator::new(self.origin_s, ParamSet::FULL);
        let end_s = self.last_epoch_t_s.unwrap_or(self.origin_s);
        let reports = std::array::from_fn(|k| self.close_meter(k, end_s, &mut combined));
        self.origin_s = next_origin_s;
        self.open = std::array::from_fn(|_| MeterCycle::new(next_origin_s));
        (combined, reports)
    }

    /// Meter `k` at the cycle end: what the cycle showed, the state it leads to (module doc, steps 1–4), its
    /// rows into `combined` with the weights just decided, and its report.
    fn close_meter(&mut self, k: usize, end_s: f64, combined: &mut Accumulator) -> MeterCycleReport {
        let before = self.states[k].status;
        let evidence = self.evidence(k, end_s);
        let settings = &self.settings;
        let state = &mut self.states[k];
        let change = match before {
            MeterStatus::Nominal | MeterStatus::Reweighted => decide_in_use(state, before, &evidence, settings),
            MeterStatus::Excluded => probation(state, evidence.passes, settings),
        };
        let open = &self.open[k];
        let rows_used = add_rows(open, state, before, &evidence, combined);
        evidence.report(k, state, open, change, rows_used)
    }

    /// Steps 1–3 of the module doc for meter `k`: the change point, the current part's noise ratio, whether the
    /// meter was dead or gated, and the variance tests' verdicts (the tests take the current part).
    fn evidence(&mut self, k: usize, end_s: f64) -> CycleEvidence {
        let settings = self.settings;
        let open = &self.open[k];
        let state = &mut self.states[k];
        if open.sigma_nominal.is_finite() {
            state.sigma_nominal = Some(open.sigma_nominal);
        }
        let split = change_point(&open.squares, &open.terms, state.noise.ln_upper);
        let part = |range: std::ops::Range<usize>| {
            let n: u64 = open.terms[range.clone()].iter().sum();
            let s: f64 = open.squares[range].iter().sum();
            (second_difference_dof(n as f64), if n > 0 { s / n as f64 } else { f64::NAN })
        };
        let (dof, nu) = part(split..BLOCKS);
        let (_, nu_earlier) = part(0..split);
        let silent_s = state.last_reading_t_s.map_or(f64::INFINITY, |t| end_s - t);
        let dead = open.seen == 0 || silent_s > self.dead_timeout_s;
        let fraction = if open.seen > 0 { open.gated as f64 / open.seen as f64 } else { 0.0 };
        let enough = open.seen >= 10;
        let (noise, collapse) = if dead {
            (Verdict::Continue, Verdict::Continue)
        } else {
            (state.noise.update(dof, nu), state.collapse.update(dof, nu))
        };
        let passes = !(dead || (enough && fraction > 0.5 * settings.rejected_fraction_limit))
            && noise == Verdict::AcceptH0
            && collapse == Verdict::AcceptH0;
        CycleEvidence {
            sigma_nominal: state.sigma_nominal.unwrap_or(f64::NAN),
            split,
            dof,
            nu,
            nu_earlier,
            estimated_ratio: nu.sqrt(),
            silent_s,
            dead,
            fraction,
            enough,
            noise,
            collapse,
            passes,
        }
    }
}

/// What one closed cycle showed of one meter (module doc, steps 1–3).
struct CycleEvidence {
    sigma_nominal: f64,
    /// The first block of the current part (0: no change inside the cycle).
    split: usize,
    /// Degrees of freedom and noise ratio ν of the current part …
    dof: f64,
    nu: f64,
    /// … and ν of the earlier part (NaN without one).
    nu_earlier: f64,
    /// σ̂ / σ_nominal = √ν.
    estimated_ratio: f64,
    /// Time from its last reading to the cycle's last sample.
    silent_s: f64,
    dead: bool,
    /// Fraction of its readings the gate rejected, judged only with `enough` readings.
    fraction: f64,
    enough: bool,
    /// The noise and collapse tests' verdicts (`Continue` when dead: not tested).
    noise: Verdict,
    collapse: Verdict,
    /// A passing cycle for probation: alive, at most half the gated-fraction limit, both tests at H0.
    passes: bool,
}

/// The event a cycle end brings a meter, with the statistic that decided it (NaN without an event).
#[derive(Debug, Clone, Copy)]
struct StateChange {
    event: Option<(MeterEvent, MeterReason)>,
    statistic: f64,
}

impl StateChange {
    const NONE: StateChange = StateChange { event: None, statistic: f64::NAN };

    fn new(event: MeterEvent, reason: MeterReason, statistic: f64) -> StateChange {
        StateChange { event: Some((event, reason)), statistic }
    }
}

/// Step 4 for a meter in use (nominal or re-weighted): excluded when dead, gated, collapsed or far too noisy;
/// re-weighted when the noise test accepts H1; a re-weighted meter follows its σ̂ and is on probation.
fn decide_in_use(
    state: &mut MeterState,
    before: MeterStatus,
    evidence: &CycleEvidence,
    settings: &MeterSettings,
) -> StateChange {
    let excluded = |reason, statistic| StateChange::new(MeterEvent::Excluded, reason, statistic);
    let change = if evidence.dead {
        excluded(MeterReason::Dead, evidence.silent_s)
    } else if evidence.enough && evidence.fraction > settings.rejected_fraction_limit {
        excluded(MeterReason::Gated, evidence.fraction)
    } else if evidence.collapse == Verdict::AcceptH1 {
        excluded(MeterReason::Collapse, state.collapse.llr)
    } else if evidence.noise == Verdict::AcceptH1 && evidence.estimated_ratio >= settings.exclude_sigma_ratio {
        excluded(MeterReason::NoiseExcessive, state.noise.llr)
    } else if evidence.noise == Verdict::AcceptH1 {
        state.passing_cycles = 0;
        state.sigma_ratio = evidence.estimated_ratio.max(1.0);
        if before != MeterStatus::Nominal {
            return StateChange::NONE;
        }
        state.status = MeterStatus::Reweighted;
        return StateChange::new(MeterEvent::Reweighted, MeterReason::Noise, state.noise.llr);
    } else if before == MeterStatus::Reweighted {
        if evidence.nu.is_finite() {
            state.sigma_ratio = evidence.estimated_ratio.max(1.0);
        }
        return probation(state, evidence.passes, settings);
    } else {
        return StateChange::NONE;
    };
    state.status = MeterStatus::Excluded;
    state.passing_cycles = 0;
    change
}

/// A re-weighted or excluded meter's probation: readmitted (nominal) after `probation_cycles` passing cycles
/// in a row; any other cycle resets the count.
fn probation(state: &mut MeterState, passes: bool, settings: &MeterSettings) -> StateChange {
    state.passing_cycles = if passes { state.passing_cycles + 1 } else { 0 };
    if state.passing_cycles < settings.probation_cycles {
        return StateChange::NONE;
    }
    state.status = MeterStatus::Nominal;
    state.sigma_ratio = 1.0;
    state.passing_cycles = 0;
    StateChange::new(MeterEvent::Readmitted, MeterReason::Passed, state.noise.llr)
}

/// The meter's rows into `combined`, with the weights just decided: the current part with the meter's σ now,
/// an earlier part (before a change inside the cycle) with the σ it showed then; none when excluded. Returns
/// the rows added.
fn add_rows(
    open: &MeterCycle,
    state: &MeterState,
    before: MeterStatus,
    evidence: &CycleEvidence,
    combined: &mut Accumulator,
) -> u64 {
    if state.status == MeterStatus::Excluded {
        return 0;
    }
    let current = 1.0 / (state.sigma_ratio * state.sigma_ratio);
    let earlier = match before {
        MeterStatus::Nominal => 1.0,
        _ => 1.0 / evidence.nu_earlier.max(1.0),
    };
    let mut rows_used = 0;
    for (b, block) in open.blocks.iter().enumerate() {
        let w = if b < evidence.split && evidence.nu_earlier.is_finite() { earlier } else { current };
        combined.add_scaled(block, w);
        rows_used += block.count();
    }
    rows_used
}

impl CycleEvidence {
    /// Meter `k`'s report of the cycle, in the state it is left in.
    fn report(
        &self,
        k: usize,
        state: &MeterState,
        open: &MeterCycle,
        change: StateChange,
        rows_used: u64,
    ) -> MeterCycleReport {
        let excluded = state.status == MeterStatus::Excluded;
        MeterCycleReport {
            kind: MeasurementKind::ALL[k],
            status: state.status,
            event: change.event,
            statistic: change.statistic,
            sigma_nominal: self.sigma_nominal,
            sigma_used: if excluded { f64::INFINITY } else { self.sigma_nominal * state.sigma_ratio },
            sigma_estimated: self.sigma_nominal * self.estimated_ratio,
            rows_used,
            samples_gated: open.gated,
            samples_seen: open.seen,
            nu: self.nu,
            dof: self.dof,
            llr_noise: state.noise.llr,
            llr_collapse: state.collapse.llr,
            ln_lower: state.noise.ln_lower,
            ln_upper: state.noise.ln_upper,
            passing_cycles: state.passing_cycles,
            last_reading_t_s: state.last_reading_t_s,
            change_block: self.split,
        }
    }
}

/// The first block of the current part: the split j ∈ 1..BLOCKS maximizing the two-level likelihood of the
/// blocks' noise sums, taken when its log-likelihood ratio against one level, ½·(k ln ν − k₁ ln ν₁ − k₂ ln ν₂),
/// exceeds `threshold`; 0 (no split) otherwise.
fn change_point(squares: &[f64; BLOCKS], terms: &[u64; BLOCKS], threshold: f64) -> usize {
    let stats = |range: std::ops::Range<usize>| {
        let n: u64 = terms[range.clone()].iter().sum();
        let s: f64 = squares[range].iter().sum();
        (n, s)
    };
    let loglik = |(n, s): (u64, f64)| {
        if n == 0 || s <= 0.0 {
            return 0.0;
        }
        // ν floored at 1e-6: below that (a stuck meter) the level is "none" whatever its digits.
        let k = second_difference_dof(n as f64);
        k * (s / n as f64).max(1e-6).ln()
    };
    let whole = loglik(stats(0..BLOCKS));
    let mut best = (0.0, 0);
    for j in 1..BLOCKS {
        let (a, b) = (stats(0..j), stats(j..BLOCKS));
        if a.0 < MIN_SPLIT_TERMS || b.0 < MIN_SPLIT_TERMS || a.1 <= 0.0 || b.1 <= 0.0 {
            continue;
        }
        let gain = 0.5 * (whole - loglik(a) - loglik(b));
        if gain > best.0 {
            best = (gain, j);
        }
    }
    if best.0 > threshold { best.1 } else { 0 }
}

/// The largest subset of `requested` the sums determine (module doc): drop what no row touches, then — without
/// a prior — one parameter at a time in [`DROP_ORDER`] while the rank of N over the set is below its size.
pub fn reform(requested: ParamSet, sums: &Accumulator, with_prior: bool) -> ParamSet {
    let info = sums.information();
    let mut set = ParamSet::EMPTY;
    for p in requested.iter() {
        if info[p.index()][p.index()] > 0.0 {
            set = set.with(p);
        }
    }
    if with_prior {
        return set;
    }
    let rank = |set: ParamSet| {
        let params: Vec<Param> = set.iter().collect();
        if params.is_empty() {
            return 0;
        }
        let m = DMatrix::from_fn(params.len(), params.len(), |a, b| info[params[a].index()][params[b].index()]);
        analyse(&m, &params).rank
    };
    loop {
        let r = rank(set);
        if r == set.len() {
            return set;
        }
        match DROP_ORDER
            .iter()
            .copied()
            .filter(|p| set.contains(*p))
            .find(|p| rank(set.minus(ParamSet::EMPTY.with(*p))) == r)
        {
            Some(p) => set = set.minus(ParamSet::EMPTY.with(p)),
            None => return ParamSet::EMPTY,
        }
    }
}

/// Mask bit of a meter ([`protocol`]'s `METER_*` bits): 1 << kind index.
pub fn meter_bit(kind: MeasurementKind) -> u8 {
    1 << kind.index()
}
