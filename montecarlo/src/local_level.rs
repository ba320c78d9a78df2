//! The self-organizing loop on the local-level INS model, in one thread (`model.md`, "Beyond the seed: a
//! local-level INS", "Closing the loop"): sensor-sim's truth (RK4 of the error ODE) with white meter noise, the
//! estimator's local-level cycle ([`LocalLevelCycle`]), Wald's test of the supervisor ([`Sprt`]) on the seven
//! initial errors, the compensation and the nav error.
//!
//! Per cycle [t0, t1) with the compensation c re-based to t0 (its initial errors propagated there, its
//! covariance P through the same transition):
//!
//! ```text
//! residual  r(t) = (INS − meter)(t) − A(t; t0)·c                      (A: the rows from t0, model.md)
//! full      ΔF̂ = MAP of the 19 on r, prior P (carried) or the scenario's (first cycle, after a switch)
//!           c ← c + ΔF̂,  P ← Ψ_ΔF̂
//! reduced   Δx̂ = GLS of the 7 initial errors on r, no prior;  K = N_rr⁻¹ N_rc
//!           σ² of the test = diag([I K] P [I K]ᵀ + N_rr⁻¹)   (the consider σ: the compensation's errors
//!           seen through the reduced form)
//!           c_r ← c_r + Δx̂,  P_rr ← K P_cc Kᵀ + N_rr⁻¹,  P_rc ← −K P_cc
//! ```
//!
//! Switching as the supervisor's policy: reduced → full when a test (two-sided, α/7 each, d = d_sigma·σ)
//! accepts a bias; full → reduced from the second consecutive full cycle when every dropped disturbance has
//! |ΔF̂| ≤ return_k_sigma·σ. The nav error at t is the INS error minus the compensation's predicted INS error
//! (the rows without the meter-bias columns).

use estimator::model_solve::{LocalLevelCycle, ModelPrior, ModelSolveError, Reading};
use model::Mode;
use model::local_level::{Channel, DISTURBANCE_COUNT, Disturbance, DisturbanceSet, LocalLevel, RowStepper};
use nalgebra::{DMatrix, SMatrix};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use scenario::{LocalLevelScenario, Scenario};
use sensor_sim::ins_errors::TruthIntegrator;
use supervisor::sprt::{Form, Separation, Sprt, SprtSpec, Verdict};

const N: usize = DISTURBANCE_COUNT;
/// The seven initial errors (the reduced form) by column.
const REDUCED: [Disturbance; 7] = Disturbance::INITIAL;

/// One cycle of the loop.
#[derive(Debug, Clone, PartialEq)]
pub struct CycleOutcome {
    pub index: u64,
    pub mode: Mode,
    /// Estimates of the seven initial errors relative to the compensation, and their test σ (reduced
    /// cycles: the consider σ; full cycles: the posterior σ).
    pub initial_estimates: [f64; 7],
    pub initial_sigmas: [f64; 7],
    /// The mode commanded for the next cycle, and why when it differs from this cycle's.
    pub next_mode: Mode,
    pub reason: Option<String>,
}

/// What one day of the loop gives.
#[derive(Debug, Clone, PartialEq)]
pub struct LocalLevelDay {
    pub cycles: Vec<CycleOutcome>,
    /// √mean(δr_N² + δr_E²) of the INS and of the compensated nav [m].
    pub uncompensated_horizontal_rms_m: f64,
    pub compensated_horizontal_rms_m: f64,
    pub final_compensation: [f64; N],
}

/// Why a day could not run.
#[derive(Debug, thiserror::Error)]
pub enum LoopError {
    #[error("the scenario's model is not local-level")]
    NotLocalLevel,
    #[error("cycle {cycle}: {source}")]
    Solve { cycle: u64, source: ModelSolveError<Disturbance> },
    #[error("the [sprt] settings: {0}")]
    Sprt(String),
    #[error("{0} [[meter_fault]] entries: the local-level loop has no meter tests yet (remove them)")]
    MeterFaults(usize),
}

/// The compensation c and its covariance P at an origin.
#[derive(Debug, Clone, Copy)]
struct Compensation {
    values: [f64; N],
    covariance: [[f64; N]; N],
}

/// Runs the scenario's whole day with noise seed `seed`.
pub fn run_day(scenario: &Scenario, seed: u64) -> Result<LocalLevelDay, LoopError> {
    let ll = scenario.model().local_level().ok_or(LoopError::NotLocalLevel)?.clone();
    if !scenario.meter_faults().is_empty() {
        return Err(LoopError::MeterFaults(scenario.meter_faults().len()));
    }
    let mut day = Day::new(scenario, &ll, seed)?;
    let cycles = scenario.cycle_count();
    let mut outcomes = Vec::with_capacity(cycles as usize);
    for index in 0..cycles {
        outcomes.push(day.cycle(index)?);
    }
    let n = day.samples.max(1) as f64;
    Ok(LocalLevelDay {
        cycles: outcomes,
        uncompensated_horizontal_rms_m: (day.uncompensated_sq / n).sqrt(),
        compensated_horizontal_rms_m: (day.compensated_sq / n).sqrt(),
        final_compensation: day.compensation.values,
    })
}

/// The loop's state between cycles.
struct Day<'a> {
    scenario: &'a Scenario,
    model: LocalLevel,
    truth: TruthIntegrator<'a>,
    true_meter_bias: [f64; 7],
    sigmas: [f64; 7],
    scenario_prior: ModelPrior<N>,
    rng: rand::rngs::StdRng,
    compensation: Compensation,
    mode: Mode,
    /// The next full cycle uses the scenario's prior instead of the carried P.
    forget_prior: bool,
    consecutive_full: u32,
    tests: Vec<Sprt>,
    return_k_sigma: f64,
    samples: u64,
    uncompensated_sq: f64,
    compensated_sq: f64,
}

impl<'a> Day<'a> {
    fn new(scenario: &'a Scenario, ll: &LocalLevelScenario, seed: u64) -> Result<Day<'a>, LoopError> {
        let settings = scenario.sprt();
        let spec = SprtSpec {
            alpha: settings.alpha / REDUCED.len() as f64,
            beta: settings.beta,
            separation: Separation::Sigma(settings.d_sigma),
            form: if settings.one_sided { Form::OneSided } else { Form::TwoSided },
        };
        let tests = (0..REDUCED.len())
            .map(|_| Sprt::new(spec).map_err(|e| LoopError::Sprt(e.to_string())))
            .collect::<Result<Vec<_>, _>>()?;
        let scenario_prior = ModelPrior::from_sigmas(&ll.prior_sigma().map(Some)).expect("checked by the scenario");
        let truth = ll.truth();
        Ok(Day {
            scenario,
            model: LocalLevel::new(ll.trajectory()),
            truth: TruthIntegrator::new(scenario),
            true_meter_bias: Channel::ALL.map(|c| truth[c.meter_bias().index()]),
            sigmas: ll.noise.sigmas(),
            compensation: Compensation { values: [0.0; N], covariance: scenario_prior.covariance },
            scenario_prior,
            rng: rand::rngs::StdRng::seed_from_u64(seed),
            mode: Mode::Full,
            forget_prior: true,
            consecutive_full: 0,
            tests,
            return_k_sigma: settings.return_k_sigma,
            samples: 0,
            uncompensated_sq: 0.0,
            compensated_sq: 0.0,
        })
    }

    /// One cycle: accumulate the residuals, solve in the cycle's mode, compensate, decide the next mode.
    fn cycle(&mut self, index: u64) -> Result<CycleOutcome, LoopError> {
        let run = self.scenario.run();
        let (t0_s, dt_s) = (index as f64 * run.cycle_s, 1.0 / run.rate_hz);
        let t1_s = (t0_s + run.cycle_s).min(run.duration_s);
        // Every column is accumulated in both modes: the reduced form's consider terms need N_rc.
        let mut cycle = LocalLevelCycle::new(&self.model, t0_s, dt_s, DisturbanceSet::FULL);
        let mut prediction = self.model.row_stepper(t0_s, dt_s);
        let first = (t0_s * run.rate_hz - 1e-9).ceil() as u64;
        let end = ((t1_s * run.rate_hz) - 1e-9).ceil() as u64;
        for (k, seq) in (first..end).enumerate() {
            if k > 0 {
                prediction.step();
            }
            self.sample(seq as f64 * dt_s, &prediction, &mut cycle);
        }
        let outcome = match self.mode {
            Mode::Full => self.full(index, &cycle)?,
            Mode::Reduced => self.reduced(index, &cycle)?,
        };
        self.rebase_to(t1_s, t0_s, dt_s);
        Ok(outcome)
    }

    /// One sample at `t_s`: the truth, the meters' readings, the residual into the cycle, the nav error.
    fn sample(&mut self, t_s: f64, prediction: &RowStepper, cycle: &mut LocalLevelCycle) {
        self.truth.advance_to(t_s);
        let errors = self.truth.ins_errors();
        let rows = prediction.rows();
        let mut readings = [None; 7];
        for c in Channel::ALL {
            let i = c.index();
            let noise: f64 = StandardNormal.sample(&mut self.rng);
            let measured = errors[i] - self.true_meter_bias[i] + self.sigmas[i] * noise;
            let predicted: f64 = rows[i].iter().zip(&self.compensation.values).map(|(a, v)| a * v).sum();
            readings[i] = Some(Reading { value: measured - predicted, sigma: self.sigmas[i] });
        }
        cycle.add_sample(t_s, &readings).expect("finite readings on the cycle's grid");
        let ins_position = |c: Channel| {
            let bias = c.meter_bias().index();
            let row = &rows[c.index()];
            (0..N).filter(|&j| j != bias).map(|j| row[j] * self.compensation.values[j]).sum::<f64>()
        };
        let (n, e) = (errors[Channel::PositionN.index()], errors[Channel::PositionE.index()]);
        let (cn, ce) = (n - ins_position(Channel::PositionN), e - ins_position(Channel::PositionE));
        self.uncompensated_sq += n * n + e * e;
        self.compensated_sq += cn * cn + ce * ce;
        self.samples += 1;
    }

    /// A full cycle: the 19 with the carried prior (or the scenario's), compensated; the return rule.
    fn full(&mut self, index: u64, cycle: &LocalLevelCycle) -> Result<CycleOutcome, LoopError> {
        let prior = if self.forget_prior {
            self.scenario_prior
        } else {
            ModelPrior {
                covered: DisturbanceSet::FULL.mask(),
                covariance: self.compensation.covariance,
                mean: [0.0; N],
            }
        };
        let solution =
            cycle.solve(DisturbanceSet::FULL, &prior).map_err(|source| LoopError::Solve { cycle: index, source })?;
        let sigma = solution.sigma();
        for i in 0..N {
            self.compensation.values[i] += solution.estimate[i];
        }
        self.compensation.covariance = solution.covariance;
        self.consecutive_full += 1;
        let dropped_quiet = Disturbance::ALL
            .iter()
            .filter(|d| !d.is_initial_error())
            .all(|d| solution.estimate[d.index()].abs() <= self.return_k_sigma * sigma[d.index()]);
        let next_mode = if self.consecutive_full >= 2 && dropped_quiet { Mode::Reduced } else { Mode::Full };
        self.forget_prior = self.consecutive_full >= 2 && !dropped_quiet;
        let reason = (next_mode == Mode::Reduced).then(|| {
            format!(
                "after a compensated full cycle every dropped estimate is within {}σ of zero; switch to reduced with fresh tests",
                self.return_k_sigma
            )
        });
        if next_mode == Mode::Reduced {
            self.tests.iter_mut().for_each(Sprt::restart);
        }
        self.mode = next_mode;
        Ok(CycleOutcome {
            index,
            mode: Mode::Full,
            initial_estimates: REDUCED.map(|d| solution.estimate[d.index()]),
            initial_sigmas: REDUCED.map(|d| sigma[d.index()]),
            next_mode,
            reason,
        })
    }

    /// A reduced cycle: the 7 initial errors without a prior, their consider σ, the tests; compensated.
    fn reduced(&mut self, index: u64, cycle: &LocalLevelCycle) -> Result<CycleOutcome, LoopError> {
        let solution = cycle
            .solve(DisturbanceSet::REDUCED, &ModelPrior::none())
            .map_err(|source| LoopError::Solve { cycle: index, source })?;
        let consider =
            ConsiderTerms::new(&cycle.sums().information(), &solution.covariance, &self.compensation.covariance);
        let estimates = REDUCED.map(|d| solution.estimate[d.index()]);
        let sigmas: [f64; 7] = std::array::from_fn(|a| consider.test_covariance[(a, a)].max(0.0).sqrt());
        let mut alarms = Vec::new();
        for (((test, &estimate), &sigma), d) in self.tests.iter_mut().zip(&estimates).zip(&sigmas).zip(REDUCED) {
            match test.update(estimate, sigma).expect("finite estimate and σ") {
                Verdict::AcceptH1(_) => alarms.push(format!("{d} (f̃/σ = {:.2})", estimate / sigma)),
                Verdict::AcceptH0 => test.restart(),
                Verdict::Continue => {}
            }
        }
        for (a, d) in REDUCED.iter().enumerate() {
            self.compensation.values[d.index()] += estimates[a];
        }
        consider.update(&mut self.compensation.covariance);
        let alarm = !alarms.is_empty();
        let next_mode = if alarm { Mode::Full } else { Mode::Reduced };
        let reason = alarm.then(|| format!("Wald's test accepted a systematic error of {}", alarms.join(", ")));
        if alarm {
            self.tests.iter_mut().for_each(Sprt::restart);
            self.forget_prior = true;
            self.consecutive_full = 0;
        }
        self.mode = next_mode;
        Ok(CycleOutcome {
            index,
            mode: Mode::Reduced,
            initial_estimates: estimates,
            initial_sigmas: sigmas,
            next_mode,
            reason,
        })
    }

    /// Re-bases the compensation from the cycle origin `t0_s` to the next one `t1_s`: its initial errors
    /// propagated through the transition M = [Φ Γ], its covariance P ← T P Tᵀ.
    fn rebase_to(&mut self, t1_s: f64, t0_s: f64, dt_s: f64) {
        let mut stepper = self.model.row_stepper(t0_s, dt_s);
        stepper.step_by(t1_s - t0_s);
        let response = stepper.response();
        let t = transition(response);
        let values = DMatrix::from_fn(N, 1, |i, _| self.compensation.values[i]);
        let moved = &t * values;
        let p = DMatrix::from_fn(N, N, |i, j| self.compensation.covariance[i][j]);
        let moved_p = &t * p * t.transpose();
        self.compensation.values = std::array::from_fn(|i| moved[i]);
        self.compensation.covariance =
            std::array::from_fn(|i| std::array::from_fn(|j| 0.5 * (moved_p[(i, j)] + moved_p[(j, i)])));
    }
}

/// T over the 19 columns: the initial errors' rows from the response M = [Φ Γ] (7 initial errors, then the 5
/// sensor constants), identity elsewhere.
fn transition(response: &SMatrix<f64, 7, 12>) -> DMatrix<f64> {
    let mut t = DMatrix::identity(N, N);
    for (a, row) in Disturbance::INITIAL.iter().enumerate() {
        for (b, col) in Disturbance::INITIAL.iter().enumerate() {
            t[(row.index(), col.index())] = response[(a, b)];
        }
        for (b, col) in Disturbance::SENSORS.iter().enumerate() {
            t[(row.index(), col.index())] = response[(a, 7 + b)];
        }
    }
    t
}

/// The reduced form's view of the compensation's errors: K = N_rr⁻¹ N_rc over the dropped columns c and G = [I K]
/// over all 19 (the solved ones with gain 1).
struct ConsiderTerms {
    /// G P Gᵀ + N_rr⁻¹ (7×7): the test covariance.
    test_covariance: DMatrix<f64>,
    /// K (7×12) over the dropped columns, in `dropped` order.
    gain: DMatrix<f64>,
    /// N_rr⁻¹ (7×7).
    noise: DMatrix<f64>,
    dropped: Vec<usize>,
}

impl ConsiderTerms {
    fn new(information: &[[f64; N]; N], reduced_covariance: &[[f64; N]; N], p: &[[f64; N]; N]) -> ConsiderTerms {
        let r: Vec<usize> = REDUCED.iter().map(|d| d.index()).collect();
        let dropped: Vec<usize> = (0..N).filter(|i| !r.contains(i)).collect();
        let noise = DMatrix::from_fn(7, 7, |a, b| reduced_covariance[r[a]][r[b]]);
        let n_rc = DMatrix::from_fn(7, dropped.len(), |a, b| information[r[a]][dropped[b]]);
        let gain = &noise * n_rc;
        let mut g = DMatrix::zeros(7, N);
        for a in 0..7 {
            g[(a, r[a])] = 1.0;
            for (b, &j) in dropped.iter().enumerate() {
                g[(a, j)] = gain[(a, b)];
            }
        }
        let p_full = DMatrix::from_fn(N, N, |i, j| p[i][j]);
        let test_covariance = &g * p_full * g.transpose() + &noise;
        ConsiderTerms { test_covariance, gain, noise, dropped }
    }

    /// P after the reduced compensation: P_rr ← K P_cc Kᵀ + N_rr⁻¹, P_rc ← −K P_cc (P_cc unchanged).
    fn update(&self, p: &mut [[f64; N]; N]) {
        let r: Vec<usize> = REDUCED.iter().map(|d| d.index()).collect();
        let p_cc = DMatrix::from_fn(self.dropped.len(), self.dropped.len(), |a, b| p[self.dropped[a]][self.dropped[b]]);
        let p_rr = &self.gain * &p_cc * self.gain.transpose() + &self.noise;
        let p_rc = -(&self.gain * &p_cc);
        for a in 0..7 {
            for b in 0..7 {
                p[r[a]][r[b]] = p_rr[(a, b)];
            }
            for (b, &j) in self.dropped.iter().enumerate() {
                p[r[a]][j] = p_rc[(a, b)];
                p[j][r[a]] = p_rc[(a, b)];
            }
        }
    }
}
