//! The pipeline file: which processes run, in which order, with which command line, CPUs and restart policy.
//!
//! TOML; the default is `pipelines/default.toml`, built into the binary; `--pipeline FILE` takes another
//! (`examples/python/pipeline.toml` replaces the compensator by a Python one). Every key:
//!
//! ```toml
//! [stop]
//! escalation_s = 5.0          # at the end: SIGINT, then SIGTERM, then SIGKILL, this far apart
//!
//! [heartbeat]                 # all optional: every process's defaults; --heartbeat-timeout-s, --on-stall override
//! timeout_s = 2.0             # no heartbeat for this long: stalled (>= 0.5: a waiting loop beats up to 0.2 s apart)
//! startup_s = 10.0            # a (re)started process may take this long to beat for the first time
//! on_stall = "restart"        # "restart": SIGKILL, respawned by the restart policy; "report": only report it
//!
//! [[process]]                 # started in file order
//! name = "compensator"        # DIR/logs/NAME.log, DIR/pids/NAME.pid, DIR/status/NAME.json; --kill NAME@…
//! command = ["compensator", "run"]   # a bare program name is looked up in the binary directory, then PATH
//! pin = "path"                # with --pin: "path" = CPU 0 (the raw → nav path), "other" = CPUs 1.. (default)
//! cpus = [0]                  # optional: always these CPUs (sched_setaffinity), whatever --pin says
//! ends_run = false            # exactly one process ends the run when it has finished (the recorder)
//! [process.restart]           # all optional; --no-respawn, --max-restarts, --stable-s override them
//! respawn = true
//! max_restarts = 5
//! stable_s = 10.0             # a run this long starts the backoff over
//! backoff_initial_s = 0.2     # delay of the second consecutive restart (the first is immediate)
//! backoff_max_s = 5.0
//! [process.heartbeat]         # optional: this process's own timeout_s, startup_s, on_stall
//! timeout_s = 5.0
//! ```
//!
//! Every process gets `SELFORG_PREFIX`, `SELFORG_RUN_DIR`, `SELFORG_SCENARIO` (the run's copy of the scenario),
//! `SELFORG_HEARTBEAT_TIMEOUT_S` (its heartbeat timeout; `runtime::heartbeat`) and, with `--busy-poll`,
//! `SELFORG_BUSY_POLL=true` in its environment. A process that writes no heartbeat (`DIR/status/NAME.beat`)
//! within `startup_s` of its start is not watched for stalls (logged). A mistake is one line naming the file,
//! line, column and key.

use std::path::Path;
use std::time::Duration;

use serde::Deserialize;
use toml::Spanned;

use crate::policy::{HeartbeatPolicy, OnStall, RestartPolicy};

/// The built-in pipeline (the same text as `pipelines/default.toml`).
pub const DEFAULT_TEXT: &str = include_str!("../../pipelines/default.toml");
/// How the built-in pipeline is named in messages.
pub const DEFAULT_ORIGIN: &str = "pipelines/default.toml (built in)";

/// Which CPUs `--pin` gives a process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PinGroup {
    /// CPU 0: the raw → nav path (sensor-sim, compensator, recorder).
    Path,
    /// CPUs 1 to n − 1.
    #[default]
    Other,
}

/// One process of the pipeline, validated.
#[derive(Debug, Clone, PartialEq)]
pub struct ProcessSpec {
    pub name: String,
    /// The program as written (a bare name is resolved against the binary directory, then PATH).
    pub program: String,
    pub args: Vec<String>,
    pub pin: PinGroup,
    pub cpus: Option<Vec<usize>>,
    pub ends_run: bool,
    pub restart: RestartPolicy,
    pub heartbeat: HeartbeatPolicy,
}

/// A validated pipeline file.
#[derive(Debug, Clone, PartialEq)]
pub struct Pipeline {
    /// The file (or [`DEFAULT_ORIGIN`]).
    pub origin: String,
    pub escalation: Duration,
    pub processes: Vec<ProcessSpec>,
}

/// A pipeline file that cannot be used: `FILE:LINE:COLUMN: what` (or `FILE: what`).
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error("{origin}: cannot read the pipeline file: {source}")]
    Read {
        origin: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{origin}:{location}: {message}")]
    Invalid { origin: String, location: scenario::Location, message: String },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileForm {
    #[serde(default)]
    stop: StopForm,
    #[serde(default)]
    heartbeat: HeartbeatForm,
    process: Vec<ProcessForm>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct StopForm {
    #[serde(default = "default_escalation_s")]
    escalation_s: Spanned<f64>,
}

impl Default for StopForm {
    fn default() -> Self {
        StopForm { escalation_s: Spanned::new(0..0, default_escalation_s_value()) }
    }
}

fn default_escalation_s_value() -> f64 {
    5.0
}

fn default_escalation_s() -> Spanned<f64> {
    Spanned::new(0..0, default_escalation_s_value())
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ProcessForm {
    name: Spanned<String>,
    command: Spanned<Vec<String>>,
    #[serde(default)]
    pin: PinGroup,
    #[serde(default)]
    cpus: Option<Vec<usize>>,
    #[serde(default)]
    ends_run: bool,
    #[serde(default)]
    restart: RestartForm,
    #[serde(default)]
    heartbeat: HeartbeatForm,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct HeartbeatForm {
    timeout_s: Option<Spanned<f64>>,
    startup_s: Option<Spanned<f64>>,
    on_stall: Option<OnStall>,
}

/// `base` with the keys of `form` applied; `table` names the table in messages (`[heartbeat]`,
/// `[[process]] 'x' heartbeat.`). Err: (offset, message).
fn heartbeat_policy(
    base: &HeartbeatPolicy,
    form: &HeartbeatForm,
    table: &str,
) -> Result<HeartbeatPolicy, (usize, String)> {
    let mut policy = base.clone();
    if let Some(v) = &form.timeout_s {
        let s = *v.get_ref();
        let min = runtime::heartbeat::MIN_TIMEOUT.as_secs_f64();
        if !(s.is_finite() && s >= min) {
            return Err((
                v.span().start,
                format!(
                    "{table}timeout_s = {s}: must be finite and >= {min} (a waiting loop beats up to 0.2 s apart and its heartbeat writer looks every timeout/16)"
                ),
            ));
        }
        policy.timeout = Duration::from_secs_f64(s);
    }
    if let Some(v) = &form.startup_s {
        let s = *v.get_ref();
        if !(s.is_finite() && s > 0.0) {
            return Err((v.span().start, format!("{table}startup_s = {s}: must be finite and > 0")));
        }
        policy.startup = Duration::from_secs_f64(s);
    }
    if let Some(on_stall) = form.on_stall {
        policy.on_stall = on_stall;
    }
    Ok(policy)
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RestartForm {
    respawn: Option<bool>,
    max_restarts: Option<u32>,
    stable_s: Option<Spanned<f64>>,
    backoff_initial_s: Option<Spanned<f64>>,
    backoff_max_s: Option<Spanned<f64>>,
}

impl Pipeline {
    /// The built-in default pipeline.
    pub fn default_pipeline() -> Pipeline {
        Pipeline::from_str(DEFAULT_TEXT, DEFAULT_ORIGIN).expect("the built-in pipeline is valid")
    }

    pub fn from_file(path: &Path) -> Result<Pipeline, PipelineError> {
        let origin = path.display().to_string();
        let text =
            std::fs::read_to_string(path).map_err(|source| PipelineError::Read { origin: origin.clone(), source })?;
        Pipeline::from_str(&text, &origin)
    }

    pub fn from_str(text: &str, origin: &str) -> Result<Pipeline, PipelineError> {
        let at = |offset: usize, message: String| PipelineError::Invalid {
            origin: origin.to_string(),
            location: scenario::Location::of_offset(text, offset),
            message,
        };
        let form: FileForm =
            toml::from_str(text).map_err(|e| at(e.span().map_or(0, |s| s.start), e.message().to_string()))?;
        let escalation_s = *form.stop.escalation_s.get_ref();
        if !(escalation_s.is_finite() && escalation_s > 0.0) {
            return Err(at(
                form.stop.escalation_s.span().start,
                format!("[stop] escalation_s = {escalation_s}: must be finite and > 0"),
            ));
        }
        let heartbeat = heartbeat_policy(&HeartbeatPolicy::default(), &form.heartbeat, "[heartbeat] ")
            .map_err(|(o, m)| at(o, m))?;
        if form.process.is_empty() {
            return Err(at(0, "no [[process]]".into()));
        }
        let mut processes: Vec<ProcessSpec> = Vec::new();
        for p in form.process {
            let (name, name_at) = (p.name.get_ref().clone(), p.name.span().start);
            let table = format!("[[process]] '{name}'");
            if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_') {
                return Err(at(name_at, format!("{table}: name must be letters, digits, '-' or '_'")));
            }
            if processes.iter().any(|q| q.name == name) {
                return Err(at(name_at, format!("{table}: a second process of that name")));
            }
            let mut command = p.command.get_ref().clone();
            if command.is_empty() || command[0].is_empty() {
                return Err(at(p.command.span().start, format!("{table} command: must name a program")));
            }
            let program = command.remove(0);
            if let Some(cpus) = &p.cpus
                && cpus.is_empty()
            {
                return Err(at(name_at, format!("{table} cpus: must name at least one CPU (or leave it out)")));
            }
            let mut restart = RestartPolicy::default();
            if let Some(r) = p.restart.respawn {
                restart.respawn = r;
            }
            if let Some(n) = p.restart.max_restarts {
                restart.max_restarts = n;
            }
            for (key, value, slot) in [
                ("stable_s", &p.restart.stable_s, &mut restart.stable),
                ("backoff_initial_s", &p.restart.backoff_initial_s, &mut restart.backoff_initial),
                ("backoff_max_s", &p.restart.backoff_max_s, &mut restart.backoff_max),
            ] {
                if let Some(v) = value {
                    let s = *v.get_ref();
                    if !(s.is_finite() && s >= 0.0) {
                        return Err(at(
                            v.span().start,
                            format!("{table} restart.{key} = {s}: must be finite and >= 0"),
                        ));
                    }
                    *slot = Duration::from_secs_f64(s);
                }
            }
            let heartbeat = heartbeat_policy(&heartbeat, &p.heartbeat, &format!("{table} heartbeat."))
                .map_err(|(o, m)| at(o, m))?;
            processes.push(ProcessSpec {
                name,
                program,
                args: command,
                pin: p.pin,
                cpus: p.cpus,
                ends_run: p.ends_run,
                restart,
                heartbeat,
            });
        }
        match processes.iter().filter(|p| p.ends_run).count() {
            1 => {}
            n => {
                return Err(at(
                    0,
                    format!("exactly one [[process]] must have ends_run = true (the recorder), {n} have"),
                ));
            }
        }
        Ok(Pipeline { origin: origin.to_string(), escalation: Duration::from_secs_f64(escalation_s), processes })
    }

    pub fn process(&self, name: &str) -> Option<&ProcessSpec> {
        self.processes.iter().find(|p| p.name == name)
    }

    /// The names, in start order, for messages.
    pub fn names(&self) -> String {
        self.processes.iter().map(|p| p.name.as_str()).collect::<Vec<_>>().join(", ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_pipeline() {
        let p = Pipeline::default_pipeline();
        assert_eq!(p.names(), "compensator, estimator, recorder, supervisor, sensor-sim");
        assert_eq!(p.escalation, Duration::from_secs(5));
        let rec = p.process("recorder").unwrap();
        assert!(rec.ends_run && rec.pin == PinGroup::Path);
        assert_eq!((rec.program.as_str(), rec.args.as_slice()), ("recorder", &["run".to_string()][..]));
        assert_eq!(p.process("estimator").unwrap().pin, PinGroup::Other);
        assert_eq!(p.process("sensor-sim").unwrap().restart, RestartPolicy::default());
        assert!(p.processes.iter().all(|q| q.heartbeat == HeartbeatPolicy::default()));
        assert_eq!(
            (HeartbeatPolicy::default().timeout, HeartbeatPolicy::default().on_stall),
            (Duration::from_secs(2), OnStall::Restart)
        );
    }

    #[test]
    fn heartbeat_defaults_and_per_process_keys() {
        let text = "[heartbeat]\ntimeout_s = 3.0\non_stall = \"report\"\n[[process]]\nname = \"a\"\ncommand = [\"a\"]\nends_run = true\n\
                    [process.heartbeat]\ntimeout_s = 1.5\n[[process]]\nname = \"b\"\ncommand = [\"b\"]\n";
        let p = Pipeline::from_str(text, "p.toml").unwrap();
        let (a, b) = (&p.process("a").unwrap().heartbeat, &p.process("b").unwrap().heartbeat);
        assert_eq!(
            (a.timeout, a.on_stall, a.startup),
            (Duration::from_secs_f64(1.5), OnStall::Report, Duration::from_secs(10))
        );
        assert_eq!((b.timeout, b.on_stall), (Duration::from_secs(3), OnStall::Report));
        let e = error(&text.replace("timeout_s = 1.5", "timeout_s = 0.1"));
        assert!(
            e.starts_with("p.toml:9:13: ")
                && e.contains("[[process]] 'a' heartbeat.timeout_s = 0.1: must be finite and >= 0.5"),
            "{e}"
        );
        let e = error(&text.replace("timeout_s = 3.0", "timeout_s = -1"));
        assert!(e.starts_with("p.toml:2:13: ") && e.contains("[heartbeat] timeout_s = -1"), "{e}");
        let e = error(&text.replace("\"report\"", "\"kill\""));
        assert!(e.starts_with("p.toml:3:") && e.contains("kill"), "{e}");
        let e = error(&text.replace("timeout_s = 1.5", "timeout = 1.5"));
        assert!(e.starts_with("p.toml:9:1: ") && e.contains("timeout"), "{e}");
        let e = error(&format!("{text}[process.heartbeat]\nstartup_s = 0\n"));
        assert!(e.contains("[[process]] 'b' heartbeat.startup_s = 0: must be finite and > 0"), "{e}");
    }

    fn error(text: &str) -> String {
        Pipeline::from_str(text, "p.toml").unwrap_err().to_string()
    }

    #[test]
    fn mistakes_name_file_line_and_key() {
        let one = "[[process]]\nname = \"a\"\ncommand = [\"a\"]\nends_run = true\n";
        assert!(Pipeline::from_str(one, "p.toml").is_ok());
        let e = error(&one.replace("ends_run", "end_run"));
        assert!(e.starts_with("p.toml:4:1: ") && e.contains("end_run"), "{e}");
        let e = error(&one.replace("[\"a\"]", "[]"));
        assert!(e.starts_with("p.toml:3:11: ") && e.contains("command"), "{e}");
        let e = error(&format!("{one}[[process]]\nname = \"a\"\ncommand = [\"b\"]\n"));
        assert!(e.starts_with("p.toml:6:8: ") && e.contains("second process"), "{e}");
        let e = error(&one.replace("ends_run = true", "ends_run = false"));
        assert!(e.contains("ends_run = true") && e.contains("0 have"), "{e}");
        let e = error(&format!("{one}[process.restart]\nstable_s = -1\n"));
        assert!(e.starts_with("p.toml:6:12: ") && e.contains("restart.stable_s = -1"), "{e}");
        let e = error(&format!("[stop]\nescalation_s = 0\n{one}"));
        assert!(e.starts_with("p.toml:2:16: ") && e.contains("escalation_s"), "{e}");
        let e = error(&one.replace("\"a\"\ncommand", "\"a b\"\ncommand"));
        assert!(e.contains("name must be"), "{e}");
    }
}
