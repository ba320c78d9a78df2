//! The whole loop in one process, without IPC: sensor-sim's simulator → the estimator's runner → the
//! supervisor's policy, with the same lockstep as the pipeline (the decision on cycle j governs cycle j + 1).
//! Prints one line per cycle: mode, and for each parameter the estimate over its (consider) σ and the true
//! remaining error of the compensation over its compensation σ. A tool for looking at the loop's statistics.
//!
//!     cargo run --release -p tests --example closed_loop -- scenarios/default.toml

use model::Param;
use montecarlo::InProcessLoop;
use sensor_sim::Simulator;

fn main() -> anyhow::Result<()> {
    let path = std::env::args().nth(1).unwrap_or_else(|| "scenarios/default.toml".into());
    let scenario = scenario::Scenario::from_file(&path)?;
    let mut lp = InProcessLoop::new(&scenario)?;
    for sample in Simulator::new(&scenario) {
        for (r, record) in lp.on_sample(&sample)? {
            let (Ok(s), Some(record)) = (&r.solution, record) else {
                println!("cycle {}: no solution", r.cycle);
                continue;
            };
            let sigma: [f64; 8] = std::array::from_fn(|i| r.test_covariance[i][i].sqrt());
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
        }
    }
    Ok(())
}
