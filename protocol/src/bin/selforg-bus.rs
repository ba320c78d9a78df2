//! `selforg-bus`: small tool around the selforg bus.
//!
//! ```text
//! selforg-bus cleanup [--prefix P]       remove what dead processes of P left behind
//! selforg-bus entries [--prefix P]       list P's files in /dev/shm and /tmp/iceoryx2
//! selforg-bus release [--prefix P]       remove P's node counter if no node of P exists
//! ```
//!
//! The prefix defaults to `SELFORG_PREFIX`, else `selforg`. The probe roles the tests spawn are
//! another binary, `selforg-bus-probe`. Exit status: 0 success, 1 failure, 2 usage error (clap's).

use std::process::ExitCode;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

#[derive(Parser)]
#[command(name = "selforg-bus", about = "Small tool around the selforg bus")]
struct Cli {
    /// The iceoryx2 prefix (default: SELFORG_PREFIX, else selforg).
    #[arg(long, global = true)]
    prefix: Option<String>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Remove what dead processes of the prefix left behind.
    Cleanup,
    /// List the prefix's files in /dev/shm and /tmp/iceoryx2.
    Entries,
    /// Remove the prefix's node counter if no node of the prefix exists.
    Release,
}

fn main() -> ExitCode {
    let matches = Cli::command().get_matches();
    let name = matches.subcommand_name().unwrap_or_default().to_string();
    let cli = match Cli::from_arg_matches(&matches) {
        Ok(cli) => cli,
        Err(e) => e.exit(),
    };
    let prefix = cli.prefix.unwrap_or_else(|| protocol::prefix_from_env_or(protocol::DEFAULT_PREFIX));
    match run(&prefix, cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let mut line = format!("selforg-bus {name}: {e}");
            let mut source = e.source();
            while let Some(cause) = source {
                line.push_str(&format!(": {cause}"));
                source = cause.source();
            }
            eprintln!("{line}");
            ExitCode::FAILURE
        }
    }
}

fn run(prefix: &str, command: Command) -> Result<(), Box<dyn std::error::Error>> {
    match command {
        Command::Cleanup => {
            let report = protocol::cleanup_dead_nodes(prefix)?;
            println!(
                "prefix {prefix}: removed {} dead node(s), {} could not be cleaned, {} alive",
                report.removed, report.failed, report.alive
            );
        }
        Command::Entries => {
            protocol::validate_prefix(prefix)?;
            for path in protocol::shm_entries_for_prefix(prefix) {
                println!("{}", path.display());
            }
        }
        Command::Release => {
            let removed = protocol::release_prefix(prefix)?;
            println!(
                "prefix {prefix}: node counter {}",
                if removed { "removed" } else { "kept (nodes exist, or none was there)" }
            );
        }
    }
    Ok(())
}
