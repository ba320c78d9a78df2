//! The estimator process's logic without IPC: cycles, modes, residuals against the cumulative compensation,
//! the carried prior and the consider covariance (`architecture.md`, "Cycles and compensation" and "Modes";
//! `model.md`, "Closing the loop").
//!
//! - Cycle j spans simulated time [t0, t1) with t0 = j·cycle_s. It closes (solve, apply ΔF to the
//!   compensation, report) on its last sample when the sample period is known, else when a sample with
//!   t ≥ t1 arrives (which then goes into the next cycle). When the source has ended and the run's last
//!   samples never arrived, the process closes what is left with the samples it has
//!   ([`Runner::close_remaining`]).
//! - Every measurement is accumulated as the residual l' = (INS − meter) − A(t − t_c)·C against the
//!   cumulative compensation C, over all eight parameters, so any mode can be solved and the reduced mode
//!   can add the consider covariance of the dropped parameters.
//! - full: all eight with a prior. The first full cycle (and the first after a new systematic error was
//!   declared) uses the scenario's prior σ; later full cycles use the previous full cycle's posterior
//!   covariance, propagated to the new origin (the constants stay, the initial errors become the state at t0),
//!   unless the cycle's data contradict it ([`prior_consistency`]): then the disturbances have changed, and
//!   the cycle is solved with the scenario's prior as after a declared systematic error.
//! - reduced: the reduced set without prior; its σ for the supervisor includes K·P_c·Kᵀ, P_c the compensation
//!   covariance of the dropped parameters.
//! - A mode command is applied at the next cycle boundary: a command that arrives before the first sample of
//!   a cycle governs that cycle (so the supervisor's decision on cycle j, taken while the estimator waits at
//!   the boundary, applies to cycle j + 1); one that arrives later waits for the cycle after. A command that
//!   would make the active set unobservable (judged on the last closed cycle's information) is refused with
//!   a reason, reported with the next estimate.

use crate::meters::{MeterCycleReport, MeterState, MeterStatus, Meters, MetersSnapshot, meter_bit, reform};
use crate::{
    Accumulator, Consider, Matrix8, Measurement, MeasurementError, Prior, PriorConsistency, Solution, SolveError,
    prior_consistency, solve_with_consider,
};
use model::{Compensation, ErrorState, MeasurementKind, Mode, PARAM_COUNT, ParamSet, closed_form_state};
use serde::{Deserialize, Serialize};

/// What the runner needs from the scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct RunnerConfig {
    pub cycle_s: f64,
    /// The scenario's a priori 1σ of f1..f8 (SI) for the full mode.
    pub prior_sigmas: [f64; PARAM_COUNT],
    /// The reduced set (default f3, f4, f5).
    pub reduced: ParamSet,
    /// The set of the first cycle.
    pub initial_active: ParamSet,
    /// Time between samples [s], if known: a cycle then closes on its last sample (the next is due at t + period ≥ t1 − period/2)
    /// instead of waiting for the first sample of the next one, so the last cycle of a run is solved too.
    pub sample_period_s: Option<f64>,
    /// End of the run [s], if known: with the sample period, a last cycle cut short by the end of the run
    /// closes on the run's last sample, so a duration that is not a whole number of cycles loses no estimate.
    pub run_end_s: Option<f64>,
    /// The meters' gate and variance tests (`crate::meters`).
    pub meters: scenario::MeterSettings,
}

/// One epoch of INS indications and meter readings, as the process receives it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Epoch {
    pub seq: u64,
    pub t_s: f64,
    /// INS indications (velocity m/s, angle rad, position m).
    pub ins: [f64; 3],
    /// Meter readings, same order and units.
    pub meter: [f64; 3],
    /// Meter 1σ, same order and units.
    pub sigma: [f64; 3],
    /// Bit k set: meter k present.
    pub present: u8,
}

/// A mode command as the runner sees it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ModeRequest {
    pub seq: u64,
    pub active_mask: u8,
    pub forget_prior: bool,
}

/// Why an epoch or one of its measurements was not used.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum EpochRejection {
    #[error(
        "sample seq {seq} at t = {t_s} s is not after the last accepted sample (t = {last_t_s} s): out of order or duplicate"
    )]
    NotAfterLast { seq: u64, t_s: f64, last_t_s: f64 },
    #[error("sample seq {seq}: {error}")]
    BadMeasurement { seq: u64, error: MeasurementError },
}

/// The persistent state from cycle to cycle. With [`OpenCycle`] (the open cycle's working state) it is all a
/// restarted runner needs to go on exactly where it stopped ([`Runner::resume`]); alone, the open cycle
/// restarts empty ([`Runner::restore`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunnerState {
    /// Index of the open cycle.
    pub cycle: u64,
    pub active_mask: u8,
    pub pending: Option<ModeRequest>,
    pub last_mode_seq: u64,
    pub compensation_origin_s: f64,
    pub compensation: [f64; PARAM_COUNT],
    pub compensation_covariance: Matrix8,
    pub compensation_id: u64,
    /// Posterior covariance of the last full cycle, propagated to the open cycle's origin; `None` = use the
    /// scenario's prior.
    pub carried_prior: Option<Matrix8>,
    pub last_t_s: Option<f64>,
    /// The meters' states (velocity, angle, position); `None` in a checkpoint from before meters were tested.
    #[serde(default)]
    pub meters: Option<[MeterState; 3]>,
}

/// The open cycle's working state, beyond [`RunnerState`]: the meters' gates and per-meter sums
/// ([`MetersSnapshot`]), the last closed cycle's sums (a pending mode command is judged on them), a refusal
/// not yet reported and the last sample's seq. Checkpointed mid-cycle with the state, it lets a restarted
/// estimator continue the cycle with the samples after the checkpoint and close it exactly as an
/// uninterrupted run would.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OpenCycle {
    pub meters: MetersSnapshot,
    pub last_closed: Option<Accumulator>,
    pub refused: Option<(ModeRequest, String)>,
    pub last_seq: u64,
}

/// The outcome of one closed cycle.
#[derive(Debug, Clone, PartialEq)]
pub struct CycleReport {
    pub cycle: u64,
    pub active: ParamSet,
    /// Full when all eight were requested, else reduced.
    pub mode: Mode,
    pub t0_s: f64,
    pub t1_s: f64,
    /// The solution, or why there is none (then the compensation is unchanged).
    pub solution: Result<Solution, SolveError>,
    /// The covariance against which the supervisor judges the estimate (see [`Runner`]'s `test_covariance`).
    pub test_covariance: Matrix8,
    /// The compensation after the cycle.
    pub compensation: Compensation,
    pub compensation_covariance: Matrix8,
    pub compensation_id: u64,
    pub mode_command_seq: u64,
    pub last_seq: u64,
    /// A mode command refused at this boundary, with the reason.
    pub refused: Option<(ModeRequest, String)>,
    /// The carried prior's test against this cycle's data when it failed: the cycle was solved with the
    /// scenario's prior instead (the full form re-learns by itself after a change of the disturbances).
    pub prior_reset: Option<PriorConsistency>,
    /// The parameter set the mode asked for; `active` is what the meters in use could determine of it.
    pub requested: ParamSet,
    /// Meters whose rows entered the cycle (bit k = meter k).
    pub meters_in_use: u8,
    /// Velocity, angle, position.
    pub meters: [MeterCycleReport; 3],
}

impl CycleReport {
    /// Parameters left out because the meters in use cannot determine them.
    pub fn reformed_dropped(&self) -> ParamSet {
        self.requested.minus(self.active)
    }

    /// Whether the cycle has no estimate because nothing is observable with the meters in use.
    pub fn meters_degraded(&self) -> bool {
        self.active.is_empty()
    }
}

/// The estimator's logic.
pub struct Runner {
    config: RunnerConfig,
    state: RunnerState,
    meters: Meters,
    /// The closing cycle's sums as used (combined from the meters' at close).
    accumulator: Accumulator,
    /// The last closed cycle's sums, to judge whether a commanded set is observable.
    last_closed: Option<Accumulator>,
    /// A refusal not yet reported.
    refused: Option<(ModeRequest, String)>,
    last_seq: u64,
}

impl Runner {
    pub fn new(config: RunnerConfig) -> Runner {
        let state = RunnerState {
            cycle: 0,
            active_mask: config.initial_active.mask(),
            pending: None,
            last_mode_seq: 0,
            compensation_origin_s: 0.0,
            compensation: [0.0; PARAM_COUNT],
            compensation_covariance: diagonal(config.prior_sigmas.map(|s| s * s)),
            compensation_id: 0,
            carried_prior: None,
            last_t_s: None,
            meters: None,
        };
        Runner::restore(config, state)
    }

    /// Continues from a checkpoint; the open cycle starts empty.
    pub fn restore(config: RunnerConfig, state: RunnerState) -> Runner {
        let origin = state.cycle as f64 * config.cycle_s;
        let meters = Meters::new(config.meters, config.cycle_s, config.sample_period_s, origin, state.meters);
        Runner {
            accumulator: Accumulator::new(origin, ParamSet::FULL),
            meters,
            config,
            state,
            last_closed: None,
            refused: None,
            last_seq: 0,
        }
    }

    /// Continues from a checkpoint mid-cycle: the state and the open cycle's working state as
    /// [`Runner::open_cycle`] returned them; the next epochs give exactly what they would have given the
    /// runner that was checkpointed.
    pub fn resume(config: RunnerConfig, state: RunnerState, open: OpenCycle) -> Runner {
        let origin = state.cycle as f64 * config.cycle_s;
        let meters = Meters::from_snapshot(config.meters, config.cycle_s, config.sample_period_s, open.meters);
        Runner {
            accumulator: Accumulator::new(origin, ParamSet::FULL),
            meters,
            config,
            state,
            last_closed: open.last_closed,
            refused: open.refused,
            last_seq: open.last_seq,
        }
    }

    /// Readings accepted into the open cycle so far (all meters).
    pub fn open_readings(&self) -> u64 {
        self.meters.count()
    }

    /// The open cycle's working state (with [`Runner::state`], a checkpoint [`Runner::resume`] continues from).
    pub fn open_cycle(&self) -> OpenCycle {
        OpenCycle {
            meters: self.meters.snapshot(),
            last_closed: self.last_closed.clone(),
            refused: self.refused.clone(),
            last_seq: self.last_seq,
        }
    }

    pub fn state(&self) -> &RunnerState {
        &self.state
    }

    pub fn compensation(&self) -> Compensation {
        Compensation { origin_s: self.state.compensation_origin_s, values: self.state.compensation }
    }

    pub fn active(&self) -> ParamSet {
        ParamSet::from_mask(self.state.active_mask)
    }

    /// Queues a mode command for the next cycle boundary (a newer command replaces an older pending one).
    pub fn request_mode(&mut self, request: ModeRequest) {
        if request.seq > self.state.last_mode_seq && self.state.pending.is_none_or(|p| request.seq > p.seq) {
            self.state.pending = Some(request);
        }
    }

    /// Accepts one epoch: closes every cycle that ends at or before its time, then accumulates its
    /// measurements. Returns the closed cycles and the rejections (the rest of the epoch is still used when
    /// one measurement is bad).
    pub fn on_epoch(&mut self, epoch: &Epoch) -> (Vec<CycleReport>, Vec<EpochRejection>) {
        let mut rejections = Vec::new();
        if !epoch.t_s.is_finite() {
            rejections.push(EpochRejection::BadMeasurement {
                seq: epoch.seq,
                error: MeasurementError::NonFiniteTime { t_s: epoch.t_s },
            });
            return (Vec::new(), rejections);
        }
        if let Some(last_t_s) = self.state.last_t_s
            && epoch.t_s <= last_t_s
        {
            rejections.push(EpochRejection::NotAfterLast { seq: epoch.seq, t_s: epoch.t_s, last_t_s });
            return (Vec::new(), rejections);
        }
        // Validate everything before any state changes, so a bad epoch cannot close a cycle.
        let compensation = self.compensation();
        let mut measurements = Vec::with_capacity(3);
        for kind in MeasurementKind::ALL {
            let k = kind.index();
            if epoch.present & (1 << k) == 0 {
                continue;
            }
            let raw = Measurement { t_s: epoch.t_s, kind, value: epoch.ins[k] - epoch.meter[k], sigma: epoch.sigma[k] };
            match raw.validate() {
                Ok(()) => measurements.push(raw),
                Err(error) => rejections.push(EpochRejection::BadMeasurement { seq: epoch.seq, error }),
            }
        }
        let mut reports = Vec::new();
        while epoch.t_s >= self.cycle_end_s() {
            reports.push(self.close_cycle());
        }
        if self.meters.count() == 0 {
            self.apply_pending_mode();
        }
        let compensation = if reports.is_empty() { compensation } else { self.compensation() };
        for m in measurements {
            let residual = Measurement { value: m.value - compensation.predicted_measurement(m.kind, m.t_s), ..m };
            if let Err(error) = self.meters.add(&m, &residual) {
                rejections.push(EpochRejection::BadMeasurement { seq: epoch.seq, error });
            }
        }
        self.meters.saw_epoch(epoch.t_s);
        self.state.last_t_s = Some(epoch.t_s);
        self.last_seq = epoch.seq;
        let end_s = self.config.run_end_s.map_or(self.cycle_end_s(), |run_end| run_end.min(self.cycle_end_s()));
        if let Some(period) = self.config.sample_period_s
            && epoch.t_s + 1.5 * period >= end_s
        {
            reports.push(self.close_cycle());
        }
        (reports, rejections)
    }

    /// The source has ended without the samples that would close the open cycle (a paced run whose last raw
    /// samples never arrived): closes the open cycle with what it holds, and every later cycle of the run,
    /// empty, as the first sample after them would have. Nothing without a known run end, or once the run's
    /// last cycle is closed.
    pub fn close_remaining(&mut self) -> Vec<CycleReport> {
        let Some(run_end_s) = self.config.run_end_s else { return Vec::new() };
        let mut reports = Vec::new();
        while self.cycle_open_in(run_end_s) {
            reports.push(self.close_cycle());
        }
        reports
    }

    /// Whether the open cycle starts before `run_end_s` (the run still has it).
    fn cycle_open_in(&self, run_end_s: f64) -> bool {
        let cycle_s = self.config.cycle_s;
        (self.state.cycle as f64) * cycle_s < run_end_s - 1e-9 * cycle_s
    }

    fn cycle_end_s(&self) -> f64 {
        (self.state.cycle + 1) as f64 * self.config.cycle_s
    }

    /// Solves the open cycle in the current mode, applies ΔF, applies a pending mode command, and opens the
    /// next cycle.
    fn close_cycle(&mut self) -> CycleReport {
        let t1_s = self.cycle_end_s();
        let (sums, meter_reports) = self.meters.close(t1_s);
        self.accumulator = sums;
        self.state.meters = Some(*self.meters.states());
        let t0_s = self.accumulator.origin_s();
        let requested = self.active();
        let full = requested == ParamSet::FULL;
        let meters_in_use = meter_reports
            .iter()
            .filter(|m| m.status != MeterStatus::Excluded && m.rows_used > 0)
            .fold(0, |mask, m| mask | meter_bit(m.kind));
        // With every meter in use the set is the commanded one (a command is judged before it is applied);
        // without one, what the remaining meters cannot determine is dropped.
        let all_in_use = meter_reports.iter().all(|m| m.status != MeterStatus::Excluded);
        let active = reform(requested, &self.accumulator, full || all_in_use);
        let (solution, prior_reset) = if active.is_empty() && self.accumulator.count() > 0 {
            let error =
                SolveError::NothingObservable { requested: requested.names(), meters: meter_names(meters_in_use) };
            (Err(error), None)
        } else {
            self.solve(if active.is_empty() { requested } else { active }, full)
        };
        let mut test_covariance = [[0.0; PARAM_COUNT]; PARAM_COUNT];
        if let Ok(s) = &solution {
            test_covariance = self.test_covariance(s, full);
            self.apply(s, full, t1_s);
        }
        let refused = self.refused.take();
        let report = CycleReport {
            cycle: self.state.cycle,
            active,
            mode: if full { Mode::Full } else { Mode::Reduced },
            t0_s,
            t1_s,
            solution,
            test_covariance,
            compensation: self.compensation(),
            compensation_covariance: self.state.compensation_covariance,
            compensation_id: self.state.compensation_id,
            mode_command_seq: self.state.last_mode_seq,
            last_seq: self.last_seq,
            refused,
            prior_reset,
            requested,
            meters_in_use,
            meters: meter_reports,
        };
        self.state.cycle += 1;
        self.last_closed = Some(std::mem::replace(&mut self.accumulator, Accumulator::new(t1_s, ParamSet::FULL)));
        report
    }

    fn full_prior(&self) -> Prior {
        match &self.state.carried_prior {
            Some(covariance) => {
                Prior::from_covariance(&(0..PARAM_COUNT).collect::<Vec<_>>(), covariance, [0.0; PARAM_COUNT])
                    .unwrap_or_else(|_| self.scenario_prior())
            }
            None => self.scenario_prior(),
        }
    }

    fn scenario_prior(&self) -> Prior {
        Prior::from_sigmas(&self.config.prior_sigmas.map(Some)).unwrap_or_default()
    }

    /// The cycle's solution; in the full form, with the carried prior unless the cycle's data contradict it
    /// ([`prior_consistency`]), in which case the scenario's prior is used and the test is returned.
    fn solve(&self, active: ParamSet, full: bool) -> (Result<Solution, SolveError>, Option<PriorConsistency>) {
        if full {
            // Re-formed around fewer meters: what is left out is considered, as in the reduced form.
            let consider = (active != ParamSet::FULL).then(|| Consider {
                params: ParamSet::FULL.minus(active),
                covariance: self.state.compensation_covariance,
            });
            let mut prior = self.full_prior();
            let test = self.state.carried_prior.and_then(|_| prior_consistency(&self.accumulator, active, &prior));
            let reset = test.filter(PriorConsistency::contradicted);
            if reset.is_some() {
                prior = self.scenario_prior();
            }
            (solve_with_consider(&self.accumulator, active, &prior, consider.as_ref()), reset)
        } else {
            let consider =
                Consider { params: ParamSet::FULL.minus(active), covariance: self.state.compensation_covariance };
            (solve_with_consider(&self.accumulator, active, &Prior::none(), Some(&consider)), None)
        }
    }

    /// The covariance a test of "f̃ = 0" must use for a reduced estimate: Ψ_F̃ plus the whole compensation's
    /// uncertainty at the cycle origin propagated into the estimate (the dropped constants through
    /// M_rr⁻¹ N_rc, the solved initial errors directly: the previous cycle's estimation error, propagated to
    /// this origin, is part of what this cycle estimates). For a full estimate (with its prior) Ψ_F̃ itself.
    fn test_covariance(&self, solution: &Solution, full: bool) -> Matrix8 {
        if full {
            return solution.covariance;
        }
        let consider = Consider { params: ParamSet::FULL, covariance: self.state.compensation_covariance };
        match solve_with_consider(&self.accumulator, solution.params, &Prior::none(), Some(&consider)) {
            Ok(with_all) => add(&with_all.covariance, &with_all.consider_covariance),
            Err(_) => add(&solution.covariance, &solution.consider_covariance),
        }
    }

    /// C ← C ⊕ ΔF at t0; the compensation covariance and the carried prior move to the next origin t1.
    ///
    /// The compensation error e = truth − C after the cycle, at t0: after a full cycle its covariance is the
    /// posterior Ψ_F̃. After a reduced cycle (solved set r, dropped set c, K = M_rr⁻¹ N_rc) the estimate is
    /// f̃_r = δx_r + K δc + ν, so e_r = −K δc − ν and e_c = δc: P_rr = Ψ_F̃ + K P_cc Kᵀ, P_rc = −K P_cc, P_cc
    /// unchanged. Keeping the cross terms matters: along the unobservable combinations the constants are known
    /// only to their prior, and only the correlations make those directions cancel in what the meters see.
    fn apply(&mut self, solution: &Solution, full: bool, t1_s: f64) {
        let next = self.compensation().applied(&solution.estimate, solution.origin_s);
        let covariance = if full && solution.params == ParamSet::FULL {
            solution.covariance
        } else {
            self.reduced_posterior(solution)
        };
        let transition = transition_matrix(t1_s - solution.origin_s);
        let propagated = congruence(&transition, &covariance);
        let rebased = next.rebased(t1_s);
        self.state.compensation_origin_s = rebased.origin_s;
        self.state.compensation = rebased.values;
        self.state.compensation_covariance = propagated;
        self.state.compensation_id += 1;
        self.state.carried_prior = if full { Some(propagated) } else { self.state.carried_prior.map(|_| propagated) };
    }

    /// The compensation covariance at t0 after a reduced cycle (see [`Runner::apply`]).
    fn reduced_posterior(&self, solution: &Solution) -> Matrix8 {
        let r: Vec<usize> = solution.params.iter().map(|p| p.index()).collect();
        let c: Vec<usize> = ParamSet::FULL.minus(solution.params).iter().map(|p| p.index()).collect();
        let info = self.accumulator.information();
        let p = &self.state.compensation_covariance;
        // K = Ψ_rr N_rc (Ψ_rr = M_rr⁻¹ without prior), then K P_cc.
        let mut gain = [[0.0; PARAM_COUNT]; PARAM_COUNT];
        for &i in &r {
            for &j in &c {
                gain[i][j] = r.iter().map(|&k| solution.covariance[i][k] * info[k][j]).sum();
            }
        }
        let mut out = *p;
        for &i in &r {
            for &j in &c {
                let kp: f64 = c.iter().map(|&k| gain[i][k] * p[k][j]).sum();
                out[i][j] = -kp;
                out[j][i] = -kp;
            }
            for &j in &r {
                out[i][j] = solution.covariance[i][j] + solution.consider_covariance[i][j];
            }
        }
        out
    }

    /// Applies a pending mode command if the requested set is solvable; keeps the refusal reason otherwise.
    fn apply_pending_mode(&mut self) {
        let Some(request) = self.state.pending else { return };
        // Without a closed cycle there is nothing to judge observability on: the command waits for one.
        let Some(last) = self.last_closed.as_ref().filter(|a| a.count() > 0) else { return };
        self.state.pending = None;
        self.state.last_mode_seq = request.seq;
        let requested = ParamSet::from_mask(request.active_mask);
        if requested == self.active() {
            // A restatement of the current mode (the supervisor answers every cycle).
            if request.forget_prior {
                self.state.carried_prior = None;
            }
            return;
        }
        if requested.is_empty() {
            self.refused = Some((request, "refused: the requested parameter set is empty".to_string()));
            return;
        }
        let full = requested == ParamSet::FULL;
        let prior = if full { self.scenario_prior() } else { Prior::none() };
        // Judged on what the meters in use can determine of it (the cycle re-forms it the same way).
        let effective = reform(requested, last, true);
        if effective.is_empty() {
            self.refused = Some((
                request,
                format!(
                    "refused: {:?} would be unobservable: the meters in use determine none of it",
                    requested.names()
                ),
            ));
            return;
        }
        if let Err(SolveError::Unobservable { rank, need, combinations }) =
            solve_with_consider(last, effective, &prior, None)
        {
            let names: Vec<String> = combinations.iter().map(|c| format!("({})", c.describe())).collect();
            self.refused = Some((
                request,
                format!(
                    "refused: {:?} would be unobservable (rank {rank} of {need}; {})",
                    requested.names(),
                    names.join("; ")
                ),
            ));
            return;
        }
        self.state.active_mask = requested.mask();
        if request.forget_prior {
            self.state.carried_prior = None;
        }
    }
}

/// The names of the meters in `mask`.
pub fn meter_names(mask: u8) -> Vec<&'static str> {
    MeasurementKind::ALL.into_iter().filter(|k| mask & meter_bit(*k) != 0).map(MeasurementKind::name).collect()
}

fn add(a: &Matrix8, b: &Matrix8) -> Matrix8 {
    std::array::from_fn(|i| std::array::from_fn(|j| a[i][j] + b[i][j]))
}

fn diagonal(values: [f64; PARAM_COUNT]) -> Matrix8 {
    let mut m = [[0.0; PARAM_COUNT]; PARAM_COUNT];
    for i in 0..PARAM_COUNT {
        m[i][i] = values[i];
    }
    m
}

/// The linear map T(Δt) from the parameters at an origin to the parameters at origin + Δt: the constants
/// (f1, ε, f6, f7, f8) stay, the initial errors (f3, f4, f5) become the closed-form state at Δt.
pub fn transition_matrix(dt_s: f64) -> Matrix8 {
    let mut t = diagonal([1.0; PARAM_COUNT]);
    for column in 0..5 {
        let mut unit = [0.0; 5];
        unit[column] = 1.0;
        let initial = ErrorState { velocity_mps: unit[2], tilt_rad: unit[3], position_m: unit[4] };
        let state = closed_form_state(dt_s, unit[0], unit[1], &initial);
        t[2][column] = state.velocity_mps;
        t[3][column] = state.tilt_rad;
        t[4][column] = state.position_m;
    }
    t
}

/// T P Tᵀ.
fn congruence(t: &Matrix8, p: &Matrix8) -> Matrix8 {
    let mut tp = [[0.0; PARAM_COUNT]; PARAM_COUNT];
    for i in 0..PARAM_COUNT {
        for j in 0..PARAM_COUNT {
            tp[i][j] = (0..PARAM_COUNT).map(|k| t[i][k] * p[k][j]).sum();
        }
    }
    let mut out = [[0.0; PARAM_COUNT]; PARAM_COUNT];
    for i in 0..PARAM_COUNT {
        for j in 0..PARAM_COUNT {
            out[i][j] = (0..PARAM_COUNT).map(|k| tp[i][k] * t[j][k]).sum();
        }
    }
    out
}
