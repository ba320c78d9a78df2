//! `selforg-montecarlo` (also `selforg montecarlo`): N independent days of a scenario through the pipeline's own
//! code, in-process, on every CPU; writes `OUT/montecarlo.json` and prints the figures. Ctrl-C keeps the
//! finished days (`complete: false`). `merge DIR…` combines shards into the file one run would have written.
//! Exit codes: 0 done, 1 failure, 2 usage or configuration error, 130 stopped by SIGINT (the file written).

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};

use clap::{Args, Parser, Subcommand};
use montecarlo::{Shard, StudyFile, StudySpec, Sweep, merge, run_days, run_sweep};

#[derive(Parser)]
#[command(name = "selforg montecarlo", about = "Integrity figures of the closed loop by Monte Carlo")]
#[command(args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    run: Option<RunArgs>,
}

#[derive(Subcommand)]
enum Command {
    /// Merge the montecarlo.json of shards of one study into OUT/montecarlo.json.
    Merge {
        /// Directories (or montecarlo.json files) of the shards.
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(Args)]
struct RunArgs {
    /// The scenario file (its seed is replaced by each day's).
    #[arg(long)]
    scenario: PathBuf,
    /// Days to run (seeds seed-base .. seed-base + runs − 1).
    #[arg(long)]
    runs: u64,
    /// Worker threads (default: every online CPU).
    #[arg(long)]
    jobs: Option<usize>,
    #[arg(long, default_value_t = 1)]
    seed_base: u64,
    /// Run only the seeds i with i mod M = K (K/M), for a batch scheduler; merge the shards afterwards.
    #[arg(long)]
    shard: Option<Shard>,
    /// Output directory (montecarlo.json; with --sweep, point-K/montecarlo.json and sweep.json).
    #[arg(long)]
    out: PathBuf,
    /// Run the study at each value of one scenario number, KEY=START:STOP:STEPS[:log] (KEY: TABLE.KEY or
    /// fault.N.KEY / meter_fault.N.KEY, e.g. fault.0.step=1e-10:1e-7:7:log), with the same seeds at each.
    #[arg(long)]
    sweep: Option<Sweep>,
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_sigint(_: libc::c_int) {
    STOP.store(true, Ordering::Relaxed);
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match (cli.command, cli.run) {
        (Some(Command::Merge { inputs, out }), _) => merge_shards(&inputs, &out),
        (None, Some(run)) => run_study(run),
        (None, None) => {
            eprintln!("selforg montecarlo: give --scenario FILE --runs N --out DIR, or merge DIR… --out DIR");
            return ExitCode::from(2);
        }
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("selforg montecarlo: {e:#}");
            ExitCode::from(if e.is::<ConfigError>() { 2 } else { 1 })
        }
    }
}

/// A usage or configuration error (exit code 2).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct ConfigError(String);

fn run_study(args: RunArgs) -> anyhow::Result<ExitCode> {
    let text = std::fs::read_to_string(&args.scenario)
        .map_err(|e| ConfigError(format!("cannot read {}: {e}", args.scenario.display())))?;
    let jobs = args.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let spec = StudySpec {
        scenario_text: text,
        origin: args.scenario.display().to_string(),
        runs: args.runs,
        seed_base: args.seed_base,
        shard: args.shard,
        jobs,
    };
    let scenario = spec.scenario_with_seed(spec.seed_base).map_err(|e| ConfigError(format!("{e:#}")))?;
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe { libc::signal(libc::SIGINT, on_sigint as *const () as libc::sighandler_t) };
    if let Some(sweep) = &args.sweep {
        return sweep_study(&spec, sweep, &args.out);
    }
    let requested = spec.seeds().len() as u64;
    let started = std::time::Instant::now();
    let days = run_days(&spec, &STOP)?;
    let wall_s = started.elapsed().as_secs_f64();
    let file = StudyFile::new(&spec, &scenario, days, requested);
    let path = file.write(&args.out)?;
    let samples = file.runs * scenario.sample_count();
    eprintln!(
        "selforg montecarlo: {} of {} days in {wall_s:.1} s on {jobs} threads, {:.0} ns of CPU per sample; {}",
        file.runs,
        requested,
        cpu_s() * 1e9 / samples.max(1) as f64,
        path.display()
    );
    println!("{}", montecarlo::figures::text(&file.figures));
    Ok(if STOP.load(Ordering::Relaxed) { ExitCode::from(130) } else { ExitCode::SUCCESS })
}

/// The study at each value of `sweep`; prints the curves as a table.
fn sweep_study(spec: &StudySpec, sweep: &Sweep, out: &std::path::Path) -> anyhow::Result<ExitCode> {
    for &value in &sweep.values {
        montecarlo::sweep::spec_at(spec, &sweep.key, value).map_err(|e| ConfigError(format!("{e:#}")))?;
    }
    let started = std::time::Instant::now();
    let file = run_sweep(spec, sweep, out, &STOP)?;
    eprintln!(
        "selforg montecarlo: {} of {} values × {} days in {:.1} s; {}",
        file.points.len(),
        sweep.values.len(),
        file.runs_per_point,
        started.elapsed().as_secs_f64(),
        out.join(montecarlo::SWEEP_JSON).display()
    );
    println!("{}", montecarlo::sweep::table(&file));
    Ok(if STOP.load(Ordering::Relaxed) { ExitCode::from(130) } else { ExitCode::SUCCESS })
}

/// User + system CPU time of this process so far [s].
fn cpu_s() -> f64 {
    // SAFETY: getrusage writes the struct it is given and nothing else.
    let usage = unsafe {
        let mut usage: libc::rusage = std::mem::zeroed();
        libc::getrusage(libc::RUSAGE_SELF, &mut usage);
        usage
    };
    let s = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    s(usage.ru_utime) + s(usage.ru_stime)
}

fn merge_shards(inputs: &[PathBuf], out: &std::path::Path) -> anyhow::Result<ExitCode> {
    let files = inputs
        .iter()
        .map(|p| StudyFile::read(&if p.is_dir() { p.join(montecarlo::MONTECARLO_JSON) } else { p.clone() }))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let merged = merge(&files)?;
    let path = merged.write(out)?;
    eprintln!("selforg montecarlo: merged {} days of {} files into {}", merged.runs, files.len(), path.display());
    println!("{}", montecarlo::figures::text(&merged.figures));
    Ok(ExitCode::SUCCESS)
}
