//! What the two bus tools (`selforg-bus`, `selforg-bus-probe`) share around their subcommands: the command
//! line with its global `--prefix`, the prefix's default, the error line and the exit status.

use std::error::Error;
use std::process::ExitCode;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

/// A bus tool's command line: the prefix and one subcommand `C`.
#[derive(Parser)]
pub struct ToolCli<C: Subcommand> {
    /// The iceoryx2 prefix (default: SELFORG_PREFIX, else selforg).
    #[arg(long, global = true)]
    pub prefix: Option<String>,
    #[command(subcommand)]
    pub command: C,
}

/// The `main` of tool `name`: parses its command line (a usage error exits with 2, clap's), runs `run` with
/// the prefix (`--prefix`, else `SELFORG_PREFIX`, else `selforg`) and the subcommand; a failure is one line
/// on stderr, `NAME SUBCOMMAND: error: cause: …`, and exit status 1.
pub fn tool_main<C: Subcommand>(
    name: &'static str,
    about: &'static str,
    run: impl FnOnce(&str, C) -> Result<(), Box<dyn Error>>,
) -> ExitCode {
    let matches = ToolCli::<C>::command().name(name).about(about).get_matches();
    let subcommand = matches.subcommand_name().unwrap_or_default().to_string();
    let cli = ToolCli::<C>::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    let prefix = cli.prefix.unwrap_or_else(|| crate::prefix_from_env_or(crate::DEFAULT_PREFIX));
    match run(&prefix, cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let mut line = format!("{name} {subcommand}: {e}");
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
