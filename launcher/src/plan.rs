//! `selforg launch`'s options and the [`Plan`] they make: everything a run needs, checked as a whole before
//! anything is written or started (see [`crate::config`]).

use std::path::{Path, PathBuf};
use std::time::Duration;

use protocol::ProcessName;

use crate::child::{cpu_count, resolve_program};
use crate::config::{self, CheckedScenario, ConfigError, Overrides};
use crate::pipeline::{PinGroup, Pipeline, ProcessSpec};
use crate::policy::OnStall;
use crate::spec::{DriftSpec, KillSpec, MeterFaultSpec, StallSpec};

/// The options of `selforg launch` (`./launch.sh` passes its arguments on unchanged).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct LaunchArgs {
    /// Scenario file (default: scenarios/default.toml under the repository root).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Run directory (default: runs/SCENARIO-DATE under the repository root).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// iceoryx2 prefix of the run (default: selforg-PID).
    #[arg(long)]
    pub prefix: Option<String>,
    /// Pipeline file: which processes run, with which command, CPUs and restart policy (default: the
    /// built-in pipelines/default.toml).
    #[arg(long)]
    pub pipeline: Option<PathBuf>,
    /// Every process spins on its inputs instead of blocking (SELFORG_BUSY_POLL=true).
    #[arg(long)]
    pub busy_poll: bool,
    /// The low-latency layout for paced runs: "path" processes on CPU 0, the others on CPUs 1.. (2+ CPUs).
    #[arg(long)]
    pub pin: bool,
    /// Simulated seconds per wall second (0 = as fast as possible), written into the run's scenario.
    #[arg(long)]
    pub speed: Option<f64>,
    /// Leave processes that fail down.
    #[arg(long)]
    pub no_respawn: bool,
    /// Restarts per process at most (overrides the pipeline file).
    #[arg(long)]
    pub max_restarts: Option<u32>,
    /// A process that ran this long [s] starts its backoff over (overrides the pipeline file).
    #[arg(long)]
    pub stable_s: Option<f64>,
    /// Every process's heartbeat timeout [s]: no beat for this long is a stall (overrides the pipeline file).
    #[arg(long, value_name = "SECONDS")]
    pub heartbeat_timeout_s: Option<f64>,
    /// What a stalled process gets: restart (SIGKILL, respawned by the restart policy) or report (overrides
    /// the pipeline file; default restart).
    #[arg(long, value_parser = ["restart", "report"])]
    pub on_stall: Option<String>,
    /// Handled by launch.sh (do not build first); accepted and ignored here.
    #[arg(long, hide = true)]
    pub no_build: bool,
    /// Continue the run in --out from its checkpoints instead of clearing it.
    #[arg(long)]
    pub resume: bool,
    /// SIGKILL NAME at WHEN (SECONDS after sensor-sim's first sample, sim=SECONDS, cycle-end=N).
    #[arg(long, value_name = "NAME@WHEN")]
    pub kill: Vec<KillSpec>,
    /// SIGSTOP NAME at WHEN, SIGCONT DURATION_S later.
    #[arg(long, value_name = "NAME@WHEN:DURATION_S")]
    pub stall: Vec<StallSpec>,
    /// A drift of one parameter (a [[fault]] of the run's scenario).
    #[arg(long, value_name = "PARAM@AT_S:STEP[:RAMP_PER_S[:UNTIL_S]]")]
    pub fault: Vec<DriftSpec>,
    /// A meter going bad (a [[meter_fault]] of the run's scenario).
    #[arg(long, value_name = "METER@AT_S:KIND[:FACTOR[:UNTIL_S]][:rate=RATE]")]
    pub meter_fault: Vec<MeterFaultSpec>,
    /// Progress display: auto (a line rewritten on a terminal, a line every 5 s otherwise), never.
    #[arg(long, default_value = "auto", value_parser = ["auto", "never"])]
    pub progress: String,
}

/// Where things are found: the repository root (default scenario, default run directory) and the binaries.
#[derive(Debug, Clone)]
pub struct Locations {
    pub root: PathBuf,
    pub bin_dir: PathBuf,
}

impl Locations {
    /// `SELFORG_ROOT` (set by launch.sh) or the current directory; `SELFORG_BIN_DIR` or the directory of the
    /// running executable.
    pub fn from_env() -> Locations {
        let root = std::env::var_os("SELFORG_ROOT").map(PathBuf::from).unwrap_or_else(|| PathBuf::from("."));
        let bin_dir = std::env::var_os("SELFORG_BIN_DIR").map(PathBuf::from).unwrap_or_else(|| {
            std::env::current_exe()
                .ok()
                .and_then(|p| p.parent().map(Path::to_path_buf))
                .unwrap_or_else(|| PathBuf::from("."))
        });
        Locations { root, bin_dir }
    }
}

/// One process of the run, ready to start.
#[derive(Debug, Clone)]
pub struct ProcessPlan {
    pub spec: crate::pipeline::ProcessSpec,
    pub program: PathBuf,
    pub cpus: Option<Vec<usize>>,
}

/// Everything one run needs, checked.
#[derive(Debug, Clone)]
pub struct Plan {
    pub run_dir: PathBuf,
    pub prefix: String,
    /// The user's scenario file (for messages).
    pub scenario_file: PathBuf,
    /// The run's scenario (the user's with the overrides), written to DIR/scenario.toml.
    pub scenario: CheckedScenario,
    pub pipeline_origin: String,
    pub processes: Vec<ProcessPlan>,
    pub escalation: Duration,
    pub busy_poll: bool,
    pub resume: bool,
    pub kills: Vec<KillSpec>,
    pub stalls: Vec<StallSpec>,
    pub drifts: Vec<DriftSpec>,
    pub meter_faults: Vec<MeterFaultSpec>,
    pub bin_dir: PathBuf,
    /// Show progress (on stderr).
    pub progress: bool,
    /// The recorder's `report` program, if the binary directory has one (printed at the end).
    pub report: Option<PathBuf>,
}

impl Plan {
    /// Checks the options, the scenario (all of it), the overrides and the pipeline file; reads files, writes
    /// nothing.
    pub fn new(args: &LaunchArgs, at: &Locations) -> Result<Plan, ConfigError> {
        let scenario_file = args.scenario.clone().unwrap_or_else(|| at.root.join("scenarios/default.toml"));
        let user = config::check_scenario_file(&scenario_file)?;
        let run_dir = args.out.clone().unwrap_or_else(|| default_run_dir(&at.root, &scenario_file));
        let prefix = args.prefix.clone().unwrap_or_else(|| format!("selforg-{}", std::process::id()));
        protocol::validate_prefix(&prefix).map_err(|e| ConfigError::Option(format!("--prefix: {e}")))?;
        let policy = PolicyOptions::check(args)?;
        let overrides =
            Overrides { speed: args.speed, drifts: args.fault.clone(), meter_faults: args.meter_fault.clone() };
        let run_scenario_path = config::run_scenario_path(&run_dir);
        let scenario = config::apply_overrides(&user, &overrides, &run_scenario_path.display().to_string())?;
        let pipeline = match &args.pipeline {
            Some(path) => Pipeline::from_file(path)?,
            None => Pipeline::default_pipeline(),
        };
        check_fault_targets(args, &pipeline)?;
        let processes = process_plans(args, &pipeline, &policy, &at.bin_dir)?;
        check_no_other_launch(&run_dir)?;
        let report = Some(at.bin_dir.join(ProcessName::Recorder.as_str())).filter(|p| is_executable(p));
        Ok(Plan {
            run_dir,
            prefix,
            scenario_file,
            scenario,
            pipeline_origin: pipeline.origin.clone(),
            processes,
            escalation: pipeline.escalation,
            busy_poll: args.busy_poll,
            resume: args.resume,
            kills: args.kill.clone(),
            stalls: args.stall.clone(),
            drifts: args.fault.clone(),
            meter_faults: args.meter_fault.clone(),
            bin_dir: at.bin_dir.clone(),
            progress: args.progress != "never",
            report,
        })
    }
}

/// `runs/SCENARIO-YYYYMMDD-HHMMSS` under the repository root.
fn default_run_dir(root: &Path, scenario_file: &Path) -> PathBuf {
    let stem = scenario_file.file_stem().map_or("run".into(), |s| s.to_string_lossy().to_string());
    let stamp: String = runtime::log::utc_now().chars().filter(|c| c.is_ascii_digit()).take(14).collect();
    root.join("runs").join(format!("{stem}-{}-{}", &stamp[..8], &stamp[8..]))
}

/// The command line's overrides of every process's restart and heartbeat policy, checked.
struct PolicyOptions {
    no_respawn: bool,
    max_restarts: Option<u32>,
    stable: Option<Duration>,
    heartbeat_timeout: Option<Duration>,
    on_stall: Option<OnStall>,
}

impl PolicyOptions {
    /// `--stable-s` finite and ≥ 0, `--heartbeat-timeout-s` finite and ≥ the heartbeat's minimum, `--on-stall`
    /// restart or report.
    fn check(args: &LaunchArgs) -> Result<PolicyOptions, ConfigError> {
        if let Some(s) = args.stable_s
            && !(s.is_finite() && s >= 0.0)
        {
            return Err(ConfigError::Option(format!("--stable-s {s}: must be finite and >= 0")));
        }
        let min = runtime::heartbeat::MIN_TIMEOUT.as_secs_f64();
        if let Some(s) = args.heartbeat_timeout_s
            && !(s.is_finite() && s >= min)
        {
            return Err(ConfigError::Option(format!(
                "--heartbeat-timeout-s {s}: must be finite and >= {min} (a waiting loop beats up to 0.2 s apart and its heartbeat writer looks every timeout/16)"
            )));
        }
        let on_stall = args
            .on_stall
            .as_deref()
            .map(str::parse::<OnStall>)
            .transpose()
            .map_err(|e| ConfigError::Option(format!("--on-stall: {e}")))?;
        Ok(PolicyOptions {
            no_respawn: args.no_respawn,
            max_restarts: args.max_restarts,
            stable: args.stable_s.map(Duration::from_secs_f64),
            heartbeat_timeout: args.heartbeat_timeout_s.map(Duration::from_secs_f64),
            on_stall,
        })
    }

    /// `spec` with these overrides.
    fn apply(&self, spec: &mut ProcessSpec) {
        spec.restart.respawn &= !self.no_respawn;
        if let Some(n) = self.max_restarts {
            spec.restart.max_restarts = n;
        }
        if let Some(s) = self.stable {
            spec.restart.stable = s;
        }
        if let Some(t) = self.heartbeat_timeout {
            spec.heartbeat.timeout = t;
        }
        if let Some(o) = self.on_stall {
            spec.heartbeat.on_stall = o;
        }
    }
}

/// Every `--kill` and `--stall` names a process of the pipeline.
fn check_fault_targets(args: &LaunchArgs, pipeline: &Pipeline) -> Result<(), ConfigError> {
    let targets = args
        .kill
        .iter()
        .map(|k| ("--kill", k.to_string(), &k.process))
        .chain(args.stall.iter().map(|s| ("--stall", s.to_string(), &s.process)));
    for (option, spec, name) in targets {
        if pipeline.process(name).is_none() {
            return Err(ConfigError::UnknownProcess {
                option,
                spec,
                name: name.clone(),
                pipeline: pipeline.origin.clone(),
                known: pipeline.names(),
            });
        }
    }
    Ok(())
}

/// The pipeline's processes with the command line's policy overrides, their programs found and their CPUs
/// chosen (the pipeline's list, else `--pin`'s layout) and checked against the machine.
fn process_plans(
    args: &LaunchArgs,
    pipeline: &Pipeline,
    policy: &PolicyOptions,
    bin_dir: &Path,
) -> Result<Vec<ProcessPlan>, ConfigError> {
    let cpus = cpu_count();
    if args.pin && cpus < 2 {
        return Err(ConfigError::Option(format!("--pin needs 2 or more CPUs; this machine offers {cpus}")));
    }
    let mut processes = Vec::new();
    for spec in &pipeline.processes {
        let mut spec = spec.clone();
        policy.apply(&mut spec);
        let program = resolve_program(&spec.program, bin_dir);
        if !is_executable(&program) {
            return Err(ConfigError::Option(format!(
                "{}: process '{}': program '{}' not found (looked in {} and PATH); build with 'cargo build --release' or drop --no-build",
                pipeline.origin,
                spec.name,
                spec.program,
                bin_dir.display()
            )));
        }
        let chosen = match (&spec.cpus, args.pin) {
            (Some(list), _) => Some(list.clone()),
            (None, true) => Some(match spec.pin {
                PinGroup::Path => vec![0],
                PinGroup::Other => (1..cpus).collect(),
            }),
            (None, false) => None,
        };
        if let Some(bad) = chosen.iter().flatten().find(|&&c| c >= cpus) {
            return Err(ConfigError::Option(format!(
                "{}: process '{}': CPU {bad} does not exist (this machine has {cpus})",
                pipeline.origin, spec.name
            )));
        }
        processes.push(ProcessPlan { spec, program, cpus: chosen });
    }
    Ok(processes)
}

/// No pid file of a live process in the run directory: another launch may be running there. Stale files
/// (their processes ended with a killed launcher) are not in the way; [`crate::run`] removes them.
fn check_no_other_launch(run_dir: &Path) -> Result<(), ConfigError> {
    let live: Vec<String> = crate::pid_files::read(run_dir)
        .into_iter()
        .filter(|f| f.is_live())
        .map(|f| format!("{} (pid {})", f.name, f.pid.unwrap_or_default()))
        .collect();
    if !live.is_empty() {
        return Err(ConfigError::Option(format!(
            "'{}' has pid files of running processes in {}: {}; another launch is running there",
            run_dir.display(),
            run_dir.join("pids").display(),
            live.join(", ")
        )));
    }
    Ok(())
}

/// An executable file at `program`, or (a bare name) in PATH.
fn is_executable(program: &Path) -> bool {
    use std::os::unix::fs::PermissionsExt;
    let ok = |p: &Path| p.metadata().is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0);
    if program.components().count() > 1 || program.is_absolute() {
        return ok(program);
    }
    std::env::var_os("PATH").is_some_and(|path| std::env::split_paths(&path).any(|d| ok(&d.join(program))))
}
