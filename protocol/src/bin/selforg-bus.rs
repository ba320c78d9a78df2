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

use clap::Subcommand;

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
    protocol::tool::tool_main("selforg-bus", "Small tool around the selforg bus", run)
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
