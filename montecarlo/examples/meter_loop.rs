//! The estimator's meter logic on a scenario without IPC: sensor-sim's simulator → the runner, in the mode the
//! runner starts in, with a crude full → reduced step after two cycles (no supervisor). Prints one line per
//! cycle with each meter's state, ν, Λ of both variance tests, gated count and events. For looking at the
//! meters' statistics quickly:
//!
//!     cargo run --release -p montecarlo --example meter_loop -- scenarios/meter_velocity_noise.toml

use estimator::meters::MeterStatus;
use estimator::process::runner_config;
use estimator::runner::{ModeRequest, Runner};
use model::ParamSet;
use montecarlo::in_process::epoch;
use sensor_sim::Simulator;

fn main() -> anyhow::Result<()> {
    let path = std::env::args().nth(1).unwrap_or_else(|| "scenarios/default.toml".into());
    let scenario = scenario::Scenario::from_file(&path)?;
    let mut runner = Runner::new(runner_config(&scenario));
    let mut seq = 0;
    for sample in Simulator::new(&scenario) {
        let (reports, _) = runner.on_epoch(&epoch(&sample));
        for r in reports {
            let mut line = format!(
                "{:>3} {:7} rank {:?} active {:?}",
                r.cycle,
                r.mode,
                r.solution.as_ref().map(|s| s.observability.rank).ok(),
                r.active.names()
            );
            for m in &r.meters {
                let state = match m.status {
                    MeterStatus::Nominal => "N",
                    MeterStatus::Reweighted => "R",
                    MeterStatus::Excluded => "X",
                };
                line.push_str(&format!(
                    " | {} {state} ν {:.3} k {:.0} Λn {:.1} Λc {:.1} g {} cb {} σu/σ {:.2}",
                    &m.kind.name()[..3],
                    m.nu,
                    m.dof,
                    m.llr_noise,
                    m.llr_collapse,
                    m.samples_gated,
                    m.change_block,
                    m.sigma_used / m.sigma_nominal
                ));
                if let Some((e, why)) = m.event {
                    line.push_str(&format!(" **{e:?}/{why:?} σ̂/σ {:.3}**", m.sigma_estimated / m.sigma_nominal));
                }
            }
            println!("{line}");
            if r.cycle == 1 {
                seq += 1;
                runner.request_mode(ModeRequest {
                    seq,
                    active_mask: ParamSet::REDUCED_DEFAULT.mask(),
                    forget_prior: false,
                });
            }
        }
    }
    Ok(())
}
