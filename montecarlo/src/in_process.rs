//! The loop in one process, without IPC: sensor-sim's simulator → the estimator's runner → the supervisor's
//! policy, in the pipeline's lockstep (the decision on cycle j governs cycle j + 1), and the compensated
//! position error the compensator would produce. It gives the pipeline's numbers (modes, estimates, covariances,
//! compensations, switches, meter events) to 1e-12 relative, meter faults included (`tests/tests/montecarlo.rs`
//! compares it with `./launch.sh` runs; `lockstep.rs` checks the lockstep itself), in about 0.1 s of CPU per
//! simulated day at 1 Hz: cheap enough to run one scenario over thousands of seeds.

use estimator::process::runner_config;
use estimator::runner::{CycleReport, Epoch, ModeRequest, Runner};
use model::{Mode, ParamSet};
use records::DecisionRecord;
use scenario::Scenario;
use sensor_sim::simulate::SimSample;
use supervisor::policy::{CycleResult, ParamEstimate, Policy};

/// The runner's input for one simulated sample: what the estimator takes from a raw sample.
pub fn epoch(sample: &SimSample) -> Epoch {
    Epoch {
        seq: sample.seq,
        t_s: sample.t_s,
        ins: sample.ins,
        meter: sample.meter,
        sigma: sample.sigma,
        present: sample.present,
    }
}

/// The runner and the policy, joined as the pipeline joins them.
pub struct InProcessLoop {
    runner: Runner,
    policy: Policy,
    /// The last mode command's seq.
    seq: u64,
}

impl InProcessLoop {
    pub fn new(scenario: &Scenario) -> anyhow::Result<InProcessLoop> {
        let runner = Runner::new(runner_config(scenario));
        let policy = Policy::new(scenario.sprt().clone(), ParamSet::REDUCED_DEFAULT, Mode::Full)?;
        Ok(InProcessLoop { runner, policy, seq: 0 })
    }

    /// The compensation in force: what the compensator applies to the next sample.
    pub fn compensation(&self) -> model::Compensation {
        self.runner.compensation()
    }

    /// Feeds one sample to the runner; each cycle it closes goes to the policy, whose command is queued for
    /// the next cycle boundary. Returns the closed cycles with the policy's decision on each (`None` for a
    /// cycle without a solution, which the supervisor does not judge).
    pub fn on_sample(&mut self, sample: &SimSample) -> anyhow::Result<Vec<(CycleReport, Option<DecisionRecord>)>> {
        let (reports, _) = self.runner.on_epoch(&epoch(sample));
        let mut out = Vec::with_capacity(reports.len());
        for report in reports {
            let record = match &report.solution {
                Ok(solution) => {
                    let estimates = report
                        .active
                        .iter()
                        .map(|p| ParamEstimate {
                            param: p,
                            estimate: solution.estimate_of(p),
                            sigma: report.test_covariance[p.index()][p.index()].sqrt(),
                        })
                        .collect();
                    // As the supervisor: parameters the meters in use cannot determine are not tested.
                    let not_estimable =
                        if report.meters_degraded() { ParamSet::FULL } else { report.reformed_dropped() };
                    let result = CycleResult { cycle: report.cycle, mode: report.mode, estimates };
                    let record = self.policy.step_reformed(&result, not_estimable)?;
                    self.seq += 1;
                    let full = record.command == Mode::Full;
                    self.runner.request_mode(ModeRequest {
                        seq: self.seq,
                        active_mask: if full { ParamSet::FULL.mask() } else { ParamSet::REDUCED_DEFAULT.mask() },
                        forget_prior: record.forget_carried_prior,
                    });
                    Some(record)
                }
                Err(_) => None,
            };
            out.push((report, record));
        }
        Ok(out)
    }
}

/// What one in-process run of a scenario gave.
#[derive(Debug, Clone, PartialEq)]
pub struct InProcessRun {
    /// RMS over every sample of the compensated position error (true INS error − the compensation's prediction,
    /// as `nav_error.compensated.position_rms_m` of a pipeline run) \[m\].
    pub compensated_rms_m: f64,
    /// RMS over every sample of the true INS position error \[m\].
    pub uncompensated_rms_m: f64,
    /// Every closed cycle with the policy's decision on it (`None` without a solution).
    pub cycles: Vec<(CycleReport, Option<DecisionRecord>)>,
}

impl InProcessRun {
    /// The mode of each cycle.
    pub fn modes(&self) -> Vec<Mode> {
        self.cycles.iter().map(|(report, _)| report.mode).collect()
    }
}

/// Runs `scenario` through the in-process loop.
pub fn run_loop(scenario: &Scenario) -> anyhow::Result<InProcessRun> {
    let mut lp = InProcessLoop::new(scenario)?;
    let (mut compensated_sq, mut uncompensated_sq, mut n) = (0.0, 0.0, 0u64);
    let mut cycles = Vec::new();
    for sample in sensor_sim::Simulator::new(scenario) {
        let predicted = lp.compensation().predicted_error(sample.t_s).position_m;
        let error = sample.truth_error.position_m - predicted;
        compensated_sq += error * error;
        uncompensated_sq += sample.truth_error.position_m * sample.truth_error.position_m;
        n += 1;
        cycles.extend(lp.on_sample(&sample)?);
    }
    let rms = |sum_sq: f64| (sum_sq / n.max(1) as f64).sqrt();
    Ok(InProcessRun { compensated_rms_m: rms(compensated_sq), uncompensated_rms_m: rms(uncompensated_sq), cycles })
}
