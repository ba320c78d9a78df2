//! The whole loop in one process, without IPC: sensor-sim's simulator → the estimator's runner → the
//! supervisor's policy, with the same lockstep as the pipeline (the decision on cycle j governs cycle j + 1).
//! Prints one line per cycle: mode, and for each parameter the estimate over its (consider) σ and the true
//! remaining error of the compensation over its compensation σ. A tool for looking at the loop's statistics.
//!
//!     cargo run --release -p tests --example closed_loop -- scenarios/default.toml

use estimator::process::runner_config;
use estimator::runner::{Epoch, ModeRequest, Runner};
use model::{Param, ParamSet};
use sensor_sim::Simulator;
use supervisor::policy::{CycleResult, Mode, ParamEstimate, Policy};

fn main() -> anyhow::Result<()> {
    let path = std::env::args().nth(1).unwrap_or_else(|| "scenarios/default.toml".into());
    let scenario = scenario::Scenario::from_file(&path)?;
    let mut runner = Runner::new(runner_config(&scenario));
    let mut policy = Policy::new(supervisor::process::sprt_config(&scenario)?, ParamSet::REDUCED_DEFAULT, Mode::Full)?;
    let mut seq = 0;
    for sample in Simulator::new(&scenario) {
        let epoch = Epoch {
            seq: sample.seq,
            t_s: sample.t_s,
            ins: sample.ins,
            meter: sample.meter,
            sigma: sample.sigma,
            present: sample.present,
        };
        let (reports, _) = runner.on_epoch(&epoch);
        for r in reports {
            let Ok(s) = &r.solution else {
                println!("cycle {}: no solution", r.cycle);
                continue;
            };
            let mode = r.mode;
            let sigma: [f64; 8] = std::array::from_fn(|i| r.test_covariance[i][i].sqrt());
            let estimates = r
                .active
                .iter()
                .map(|p| ParamEstimate { param: p, estimate: s.estimate_of(p), sigma: sigma[p.index()] })
                .collect();
            let record = policy.step(&CycleResult { cycle: r.cycle, mode, estimates })?;
            // True remaining error of the compensation at its origin t1.
            let truth_params = scenario.true_params_at(r.t1_s - 1e-9);
            let truth_state = sensor_sim::integrate::propagate(
                &scenario,
                &scenario.breakpoints_s(),
                &scenario.initial_state(),
                0.0,
                r.t1_s,
            );
            let mut truth = truth_params;
            truth[2] = truth_state.velocity_mps;
            truth[3] = truth_state.tilt_rad;
            truth[4] = truth_state.position_m;
            let mut line = format!("{:>3} {:7} ", r.cycle, r.mode.name());
            for p in Param::ALL {
                let i = p.index();
                let est =
                    if r.active.contains(p) { format!("{:+6.1}", s.estimate[i] / sigma[i]) } else { "     .".into() };
                let err = (truth[i] - r.compensation.values[i]) / r.compensation_covariance[i][i].sqrt();
                line.push_str(&format!(" {}:{est}/{:+5.1}", p.seed_name(), err));
            }
            println!("{line}  -> {:?}", record.decision);
            let full = record.command == Mode::Full;
            seq += 1;
            runner.request_mode(ModeRequest {
                seq,
                active_mask: if full { 0xFF } else { ParamSet::REDUCED_DEFAULT.mask() },
                forget_prior: record.forget_carried_prior,
            });
        }
    }
    Ok(())
}
