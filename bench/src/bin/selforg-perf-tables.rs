//! `selforg-perf-tables`: writes `docs/performance.md` from `bench/scale.json`, `bench/scale-1khz.json` and
//! `bench/latency.json` (the `bench` crate's `tables` module); `--check` only compares. Errors are one line on
//! stderr and exit code 2; a page that differs under `--check` exits 1.

use std::path::PathBuf;
use std::process::ExitCode;

use bench::tables;
use clap::Parser;

#[derive(Parser)]
#[command(name = "selforg-perf-tables", about = "docs/performance.md from the benchmarks' JSON")]
struct Cli {
    /// Repository root (bench/*.json are read and docs/performance.md is written under it).
    #[arg(long, default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/.."))]
    root: PathBuf,
    /// Compare the page with what the JSON gives instead of writing it.
    #[arg(long)]
    check: bool,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let page = match tables::generate(&cli.root) {
        Ok(page) => page,
        Err(e) => {
            eprintln!("selforg-perf-tables: {e}");
            return ExitCode::from(2);
        }
    };
    let path = cli.root.join(tables::PERFORMANCE_MD);
    if cli.check {
        return match std::fs::read_to_string(&path) {
            Ok(committed) if committed == page => ExitCode::SUCCESS,
            Ok(_) => {
                eprintln!("selforg-perf-tables: {} is out of date: run selforg-perf-tables", path.display());
                ExitCode::from(1)
            }
            Err(e) => {
                eprintln!("selforg-perf-tables: cannot read {}: {e}", path.display());
                ExitCode::from(2)
            }
        };
    }
    if let Err(e) = std::fs::write(&path, page) {
        eprintln!("selforg-perf-tables: cannot write {}: {e}", path.display());
        return ExitCode::from(2);
    }
    println!("selforg-perf-tables: wrote {}", path.display());
    ExitCode::SUCCESS
}
