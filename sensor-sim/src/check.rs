//! What `sensor-sim check` prints about a valid scenario.

use scenario::Scenario;

/// One line: file, samples, rate, cycles, faults, mode.
pub fn summary(scenario: &Scenario) -> String {
    let run = scenario.run();
    let faults: Vec<String> = scenario
        .faults()
        .iter()
        .map(|f| {
            let mut text = format!("{} at {} s", f.param.seed_name(), f.at_s);
            if f.step != 0.0 {
                text += &format!(" step {:e}", f.step);
            }
            if f.ramp_per_s != 0.0 {
                text += &format!(" ramp {:e}/s", f.ramp_per_s);
            }
            if let Some(until) = f.until_s {
                text += &format!(" until {until} s");
            }
            text
        })
        .collect();
    let faults = if faults.is_empty() { "no fault".to_string() } else { format!("faults: {}", faults.join("; ")) };
    format!(
        "{}: ok: {} samples over {} s at {} Hz, {} cycles of {} s, mode {}, {}",
        scenario.origin(),
        scenario.sample_count(),
        run.duration_s,
        run.rate_hz,
        scenario.cycle_count(),
        run.cycle_s,
        run.mode,
        faults
    )
}
