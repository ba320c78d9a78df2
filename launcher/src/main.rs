//! `selforg`: `selforg launch …` runs a pipeline (see the crate docs and `./launch.sh --help`);
//! `selforg montecarlo …` runs the Monte Carlo study (`selforg-montecarlo`, beside this binary).

use clap::{Parser, Subcommand};
use launcher::{LaunchArgs, Locations, Plan, StopRequest};
use runtime::status::Exit;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "selforg", about = "Runs the selforg pipeline: the processes, their restarts, faults and progress")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run one pipeline: start its processes, wait for the scenario to end, stop them, print the summary.
    Launch(Box<LaunchArgs>),
    /// Integrity figures by Monte Carlo: runs `selforg-montecarlo` (beside this binary) with these arguments.
    #[command(disable_help_flag = true)]
    Montecarlo {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<std::ffi::OsString>,
    },
}

/// Replaces this process by `selforg-montecarlo ARGS` from the directory of this binary.
fn exec_montecarlo(args: &[std::ffi::OsString]) -> ExitCode {
    use std::os::unix::process::CommandExt;
    let bin = std::env::current_exe().ok().and_then(|p| p.parent().map(|d| d.join("selforg-montecarlo")));
    let Some(bin) = bin else {
        eprintln!("selforg: cannot tell where selforg-montecarlo is (no path of this binary)");
        return ExitCode::from(1);
    };
    let e = std::process::Command::new(&bin).args(args).exec();
    eprintln!("selforg: cannot run {}: {e}", bin.display());
    ExitCode::from(1)
}

/// SIGINT and SIGTERM become a [`StopRequest`]: both get a handler (which overrides an ignored disposition
/// inherited from a script that started us in the background), are blocked in every thread, and are taken by
/// one thread with `sigwait`.
fn stop_on_signals() -> crossbeam_channel::Receiver<StopRequest> {
    extern "C" fn nothing(_: libc::c_int) {}
    let (tx, rx) = crossbeam_channel::bounded(4);
    // SAFETY: installing a handler that does nothing and blocking two signals, before any thread exists.
    let mut set: libc::sigset_t = unsafe { std::mem::zeroed() };
    unsafe {
        libc::sigemptyset(&mut set);
        for sig in [libc::SIGINT, libc::SIGTERM] {
            libc::signal(sig, nothing as *const () as libc::sighandler_t);
            libc::sigaddset(&mut set, sig);
        }
        libc::pthread_sigmask(libc::SIG_BLOCK, &set, std::ptr::null_mut());
    }
    std::thread::spawn(move || {
        loop {
            let mut sig: libc::c_int = 0;
            // SAFETY: waits for one of the blocked signals of `set`.
            if unsafe { libc::sigwait(&set, &mut sig) } == 0 && tx.send(StopRequest { signal: Some(sig) }).is_err() {
                return;
            }
        }
    });
    rx
}

fn main() -> ExitCode {
    let stop = stop_on_signals();
    let args = match Cli::parse().command {
        Command::Launch(args) => *args,
        Command::Montecarlo { args } => return exec_montecarlo(&args),
    };
    let plan = match Plan::new(&args, &Locations::from_env()) {
        Ok(plan) => plan,
        Err(e) => {
            eprintln!("selforg: {e}");
            return Exit::Config.into();
        }
    };
    match launcher::run(&plan, stop) {
        Ok(outcome) => {
            if outcome.summary_written {
                let printed = plan.report.as_ref().is_some_and(|recorder| {
                    std::process::Command::new(recorder)
                        .args(["report", "--run-dir"])
                        .arg(&outcome.run_dir)
                        .status()
                        .is_ok_and(|s| s.success())
                });
                if !printed && let Ok(text) = std::fs::read_to_string(outcome.run_dir.join("summary.json")) {
                    println!("{text}");
                }
            }
            for line in outcome.loop_lines() {
                eprintln!("selforg: {line}");
            }
            eprintln!("{}", outcome.final_line());
            ExitCode::from(outcome.exit_code())
        }
        Err(e) => {
            eprintln!("selforg: {e}");
            Exit::Failure.into()
        }
    }
}
