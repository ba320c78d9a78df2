//! What `sensor-sim check` prints about a valid scenario.

use scenario::{Fault, ModelSpec, Scenario};

/// One fault as `NAME at T s step S ramp R/s until U s`.
fn describe<P>(fault: &Fault<P>, name: &str) -> String {
    let mut text = format!("{name} at {} s", fault.at_s);
    if fault.step != 0.0 {
        text += &format!(" step {:e}", fault.step);
    }
    if fault.ramp_per_s != 0.0 {
        text += &format!(" ramp {:e}/s", fault.ramp_per_s);
    }
    if let Some(until) = fault.until_s {
        text += &format!(" until {until} s");
    }
    text
}

/// One line: file, samples, rate, cycles, mode, the model when it is not the Schuler channel, faults.
pub fn summary(scenario: &Scenario) -> String {
    let run = scenario.run();
    let (model, faults): (String, Vec<String>) = match scenario.model() {
        ModelSpec::Schuler => {
            (String::new(), scenario.faults().iter().map(|f| describe(f, f.param.seed_name())).collect())
        }
        ModelSpec::LocalLevel(m) => (
            format!(
                "model local-level at {} deg, {} deg, velocity ({}, {}) m/s, ",
                m.latitude_deg, m.longitude_deg, m.velocity_n_mps, m.velocity_e_mps
            ),
            m.faults().iter().map(|f| describe(f, f.param.name())).collect(),
        ),
    };
    let faults = if faults.is_empty() { "no fault".to_string() } else { format!("faults: {}", faults.join("; ")) };
    format!(
        "{}: ok: {} samples over {} s at {} Hz, {} cycles of {} s, mode {}, {model}{faults}",
        scenario.origin(),
        scenario.sample_count(),
        run.duration_s,
        run.rate_hz,
        scenario.cycle_count(),
        run.cycle_s,
        run.mode,
    )
}
