//! `selforg-bench`: the whole latency benchmark (see the `bench` crate docs and `./bench.sh`). Writes
//! `--json` (default bench/latency.json) and `--svg` (bench/latency.svg); progress goes to stderr. Errors are
//! one line on stderr and exit code 2.

use std::path::PathBuf;
use std::process::ExitCode;

use bench::pipeline::{Env, WaitSetting};
use bench::suite::{self, SuiteConfig};
use clap::Parser;

#[derive(Parser)]
#[command(
    name = "selforg-bench",
    about = "Latency of the selforg pipeline per hop and end to end, against the bare transport"
)]
struct Cli {
    /// Repository root (launch.sh, scenarios/default.toml).
    #[arg(long, default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/.."))]
    root: PathBuf,
    /// Directory of the pipeline's binaries; default: the directory of this binary.
    #[arg(long, env = "SELFORG_BIN_DIR")]
    bin_dir: Option<PathBuf>,
    /// Scratch directory: scenarios, run directories, limit histograms (cleared first).
    #[arg(long, default_value = "bench/out")]
    work: PathBuf,
    #[arg(long, default_value = "bench/latency.json")]
    json: PathBuf,
    #[arg(long, default_value = "bench/latency.svg")]
    svg: PathBuf,
    /// Open-loop loads of the pipeline [Hz], comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "100,1000,10000")]
    rates_hz: Vec<f64>,
    /// Samples per open-loop run, at most --max-seconds worth, at least --min-samples. (100 Hz gets 6000 in
    /// 60 s: its p99.9 is then the 6th largest sample, not the 2nd.)
    #[arg(long, default_value_t = 20_000)]
    samples: u64,
    #[arg(long, default_value_t = 60.0)]
    max_seconds: f64,
    #[arg(long, default_value_t = 2_000)]
    min_samples: u64,
    /// Samples of the as-fast-as-possible run (per wait setting; rounded up to whole 3600-sample cycles).
    #[arg(long, default_value_t = 201_600)]
    afap_samples: u64,
    /// Wait settings: blocking, blocking-pinned (launch.sh --pin: the raw → nav path on CPU 0; open loop only),
    /// busy-poll-path (compensator and recorder spin), busy-poll-all.
    #[arg(long, value_delimiter = ',', default_value = "blocking,blocking-pinned,busy-poll-path,busy-poll-all")]
    waits: Vec<String>,
    /// Loads of busy-poll-all [Hz] (five spinning processes; no as-fast-as-possible run).
    #[arg(long, value_delimiter = ',', default_value = "1000")]
    busy_all_rates_hz: Vec<f64>,
    /// Round trips of each bare ping-pong.
    #[arg(long, default_value_t = 50_000)]
    pingpong_samples: u64,
    #[arg(long, default_value_t = 1_000)]
    pingpong_warmup: u64,
    /// Wall seconds of each paced blocking ping-pong at the pipeline's loads (0 = none).
    #[arg(long, default_value_t = 5.0)]
    paced_limit_seconds: f64,
    /// Wall seconds at the start of each open-loop run left out of raw_to_nav_steady (start-up transients).
    #[arg(long, default_value_t = 0.25)]
    warmup_s: f64,
    /// Open-loop rates tried for the zero-loss throughput [Hz], increasing; stops at the first not sustained twice.
    #[arg(long, value_delimiter = ',', default_value = "25000,50000,75000,100000,150000,200000,250000")]
    throughput_rates_hz: Vec<f64>,
    #[arg(long, default_value_t = 2.0)]
    throughput_seconds: f64,
    /// Print the percentiles of every DIR/latency/*.hdr of a run directory and exit (nothing is run).
    #[arg(long, value_name = "RUN_DIR")]
    show: Option<PathBuf>,
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("selforg-bench: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    if let Some(dir) = &cli.show {
        println!(
            "{:<26}{:>10}{:>10}{:>10}{:>10}{:>12}{:>10}",
            "latency [us]", "p50", "p90", "p99", "p99.9", "max", "count"
        );
        for (stem, h) in bench::pipeline::load_hops(&dir.join("latency"))? {
            let p = bench::stats::quantiles(&h);
            println!(
                "  {stem:<24}{:>10.1}{:>10.1}{:>10.1}{:>10.1}{:>12.1}{:>10}",
                p.p50, p.p90, p.p99, p.p999, p.max, p.count
            );
        }
        return Ok(());
    }
    let exe = std::env::current_exe()?;
    let own_dir = exe.parent().map(PathBuf::from).unwrap_or_default();
    let bin_dir = cli.bin_dir.unwrap_or_else(|| own_dir.clone());
    let waits = cli
        .waits
        .iter()
        .map(|w| WaitSetting::from_name(w).ok_or_else(|| anyhow::anyhow!("--waits: unknown setting '{w}'")))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let pingpong_exe = own_dir.join("selforg-pingpong");
    anyhow::ensure!(pingpong_exe.is_file(), "{} is missing: build the bench crate", pingpong_exe.display());
    for name in bench::pipeline::PROCESSES.iter().chain(&["selforg-bus"]) {
        let path = bin_dir.join(name);
        anyhow::ensure!(path.is_file(), "{} is missing: build with 'cargo build --release --bins'", path.display());
    }
    if cli.work.exists() {
        std::fs::remove_dir_all(&cli.work)?;
    }
    std::fs::create_dir_all(&cli.work)?;
    let config = SuiteConfig {
        env: Env { root: std::fs::canonicalize(&cli.root)?, bin_dir, work: std::fs::canonicalize(&cli.work)? },
        pingpong_exe,
        json_path: cli.json,
        svg_path: cli.svg,
        rates_hz: cli.rates_hz,
        samples: cli.samples,
        max_seconds: cli.max_seconds,
        min_samples: cli.min_samples,
        afap_samples: cli.afap_samples,
        waits,
        busy_all_rates_hz: cli.busy_all_rates_hz,
        pingpong_samples: cli.pingpong_samples,
        pingpong_warmup: cli.pingpong_warmup,
        paced_limit_seconds: cli.paced_limit_seconds,
        warmup_s: cli.warmup_s,
        throughput_rates_hz: cli.throughput_rates_hz,
        throughput_seconds: cli.throughput_seconds,
    };
    let report = suite::run(&config)?;
    for t in &report.targets {
        eprintln!(
            "selforg-bench: {} {}: {} (bound {}): {}",
            t.target,
            t.setting,
            json_number(t.measured),
            json_number(Some(t.bound)),
            if t.met { "met" } else { "NOT met" }
        );
    }
    eprintln!("selforg-bench: wrote {} and {}", config.json_path.display(), config.svg_path.display());
    Ok(())
}

/// `x` as latency.json spells it (`null` for none or a non-finite value).
fn json_number(x: Option<f64>) -> String {
    x.and_then(serde_json::Number::from_f64).map_or("null".to_string(), |n| n.to_string())
}
