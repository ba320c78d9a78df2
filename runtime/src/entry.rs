//! The entry of a process: what every `main` does around its own run call.
//!
//! A pipeline process's `main` parses its options (clap) and hands its run call to [`run`] (or
//! [`run_scenario`], which reads the scenario first), which
//! - [`start`]s it: fixes its status file and start stamp ([`crate::status::init`]), starts its heartbeat
//!   ([`crate::heartbeat::init`]) and makes every wait of the bus beat it (`protocol::set_alive_hook`);
//! - runs it;
//! - [`finish`]es it: an error is one line on stderr, `NAME: error: cause: …` (the whole chain), and the exit
//!   code says what kind of failure it was ([`Exit::for_error`]: 2 for a configuration error, which a
//!   launcher does not respawn, 1 for any other).
//!
//! The other subcommands of a process (`check`, `plot`, `report`, …) only [`finish`].

use std::path::Path;
use std::process::ExitCode;

use crate::status::Exit;
use crate::{ProcessArgs, RunDir};

/// Starts, runs and finishes the pipeline process `process` (see the module docs).
pub fn run(process: &str, args: &ProcessArgs, body: impl FnOnce() -> anyhow::Result<()>) -> ExitCode {
    start(process, &args.run_dir);
    finish(process, body())
}

/// [`run`] for a process whose run call takes the scenario (`--scenario`), the bus (`--prefix`, `--busy-poll`)
/// and the run directory (`--run-dir`): `process::run(&scenario, bus, &run_dir)`.
pub fn run_scenario(
    process: &str,
    args: &ProcessArgs,
    body: impl FnOnce(&scenario::Scenario, protocol::BusConfig, &RunDir) -> anyhow::Result<()>,
) -> ExitCode {
    run(process, args, || body(&args.load_scenario()?, args.bus(), &args.run_directory()))
}

/// Fixes this process's identity in `run_dir` (status file, heartbeat) and hooks the heartbeat to the bus's
/// waits. Call first thing, before the scenario is read, so that its start stamp is the process's own.
pub fn start(process: &str, run_dir: &Path) {
    crate::status::init(run_dir, process);
    crate::heartbeat::init(run_dir, process);
    protocol::set_alive_hook(crate::heartbeat::beat);
}

/// The exit code of `result`; an error is printed first, with its chain, as `process: error: cause`.
pub fn finish(process: &str, result: anyhow::Result<()>) -> ExitCode {
    match result {
        Ok(()) => Exit::Ok.into(),
        Err(error) => {
            eprintln!("{process}: {error:#}");
            Exit::for_error(&error).into()
        }
    }
}

/// What a pipeline process builds from its common options.
impl ProcessArgs {
    /// The scenario of `--scenario`.
    pub fn load_scenario(&self) -> Result<scenario::Scenario, scenario::ScenarioError> {
        scenario::Scenario::from_file(&self.scenario)
    }

    /// The bus of `--prefix`, spinning with `--busy-poll`.
    pub fn bus(&self) -> protocol::BusConfig {
        protocol::BusConfig::new(self.prefix.clone()).with_busy_poll(self.busy_poll)
    }

    /// The run directory of `--run-dir`.
    pub fn run_directory(&self) -> RunDir {
        RunDir::new(&self.run_dir)
    }
}
