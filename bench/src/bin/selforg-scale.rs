//! `selforg-scale`: the scale benchmark (see the `bench` crate's `scale` module and `bench/scale.sh`): the
//! reference day at 1, 10 and 100 Hz (and 1 kHz with `--rates-hz 1,10,100,1000`) as fast as possible; writes
//! `--json` (default bench/scale.json) and prints a table. The 1 Hz run always runs, first: it is the reference
//! the other runs' mode switches are judged against. Exit code 0: every run closed the loop; 1: the JSON is
//! written but some run did not close the loop (each one named on stderr, with why); 2: an error (one line on
//! stderr).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use bench::machine::Machine;
use bench::pipeline::Env;
use bench::scale::{self, ScaleSpec};
use clap::Parser;

#[derive(Parser)]
#[command(
    name = "selforg-scale",
    about = "Wall time, samples/s and max RSS of the selforg pipeline from 86 400 to 8.64 M samples"
)]
struct Cli {
    /// Repository root (launch.sh, scenarios/default.toml).
    #[arg(long, default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/.."))]
    root: PathBuf,
    /// Directory of the pipeline's binaries; default: the directory of this binary.
    #[arg(long, env = "SELFORG_BIN_DIR")]
    bin_dir: Option<PathBuf>,
    /// Scratch directory: scenarios and run directories (each run's directory is cleared first).
    #[arg(long, default_value = "bench/out-scale")]
    work: PathBuf,
    #[arg(long, default_value = "bench/scale.json")]
    json: PathBuf,
    /// Sample rates of the reference day [Hz], comma-separated (1 Hz = 86 400 samples); 1 Hz runs in any case.
    #[arg(long, value_delimiter = ',', default_value = "1,10,100")]
    rates_hz: Vec<f64>,
    /// Simulated seconds of each run (the reference day by default).
    #[arg(long, default_value_t = 86_400.0)]
    duration_s: f64,
    /// Cap of each run [wall s] (then the run is stopped and the benchmark fails).
    #[arg(long, default_value_t = 1800.0)]
    cap_s: f64,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(&cli) {
        Ok(open) if open.is_empty() => ExitCode::SUCCESS,
        Ok(open) => {
            for line in open {
                eprintln!("selforg-scale: the loop did not close: {line}");
            }
            ExitCode::from(1)
        }
        Err(e) => {
            eprintln!("selforg-scale: {e:#}");
            ExitCode::from(2)
        }
    }
}

/// The rates to run: 1 Hz first (the loop's reference), then the others in the order given.
fn rates(cli: &Cli) -> Vec<f64> {
    std::iter::once(1.0).chain(cli.rates_hz.iter().copied().filter(|&r| r != 1.0)).collect()
}

/// Runs every rate, writes the JSON, returns one line per run whose loop did not close.
fn run(cli: &Cli) -> anyhow::Result<Vec<String>> {
    let bin_dir = match &cli.bin_dir {
        Some(d) => d.clone(),
        None => std::env::current_exe()?.parent().map(PathBuf::from).unwrap_or_default(),
    };
    let env = Env { root: cli.root.clone(), bin_dir, work: cli.work.clone() };
    std::fs::create_dir_all(&env.work)?;
    let mut machine = Machine::read();
    let mut results: Vec<scale::ScaleResult> = Vec::new();
    for (i, rate_hz) in rates(cli).into_iter().enumerate() {
        let spec = ScaleSpec { rate_hz, duration_s: cli.duration_s };
        eprintln!("selforg-scale: {} samples at {rate_hz} Hz ...", spec.samples());
        let prefix = format!("scale-{}-{i}", std::process::id());
        let reference = results.first().map(|r| r.outcome.switches.as_slice());
        let r = scale::run(&env, &spec, &prefix, Duration::from_secs_f64(cli.cap_s), reference)?;
        eprintln!("  {}", describe(&r));
        results.push(r);
    }
    machine.finish();
    let report = scale::report(machine, &results);
    if let Some(parent) = cli.json.parent() {
        std::fs::create_dir_all(parent)?;
    }
    std::fs::write(&cli.json, serde_json::to_string_pretty(&report)? + "\n")?;
    eprintln!("selforg-scale: wrote {}", cli.json.display());
    Ok(report
        .open_loops()
        .map(|(run, outcome)| format!("{} Hz ({} samples): {}", run.rate_hz, run.samples, outcome.problems.join("; ")))
        .collect())
}

/// One line about a run: times, rate, loss, worst hop, record size, memory, and the loop.
fn describe(r: &scale::ScaleResult) -> String {
    let o = &r.outcome;
    format!(
        "launch {:.1} s, publishing {:.1} s, {:.0} samples/s, {:.0} ns/sample, lost {}, worst hop {} {:.0} µs, records {:.1} B/sample, max RSS MiB {}; loop {}: compensated {:.1} m vs {:.1} m uncompensated, switches {}, cycles without solution {}",
        r.launch_wall_s,
        r.publish_wall_s,
        r.samples_per_s(),
        r.ns_per_sample(),
        r.lost,
        r.worst_hop.0,
        r.worst_hop.1,
        r.record_bytes as f64 / r.spec.samples().max(1) as f64,
        r.max_rss_kib
            .iter()
            .map(|(p, k)| format!("{p} {}", k.map_or("?".into(), |k| format!("{:.1}", k as f64 / 1024.0))))
            .collect::<Vec<_>>()
            .join(", "),
        if o.loop_closed { "closed" } else { "NOT closed" },
        o.compensated_rms_m,
        o.uncompensated_rms_m,
        o.switches.iter().map(|s| format!("{}:{:?}", s.cycle, s.direction)).collect::<Vec<_>>().join(" "),
        o.cycles_without_solution
    )
}
