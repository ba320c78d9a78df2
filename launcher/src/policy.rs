//! The restart policy: whether and when a process that ended is started again.
//!
//! - An exit with code 0 is the process's normal end; code 2 is a configuration error
//!   (`runtime::status::Exit::Config`), which a restart would only repeat: neither is respawned.
//! - Any other end (code 1, or killed by a signal) is a failure. The first failure after a stable run is
//!   respawned **at once**: the restart contract (checkpoints, the services' history) makes an immediate
//!   restart safe, and every millisecond of delay is downtime. Only a failure that repeats (the process died
//!   again before it ran `stable` long) backs off: delay_k = initial · 2^(k − 2) for the k-th consecutive failure
//!   (k ≥ 2), at most `max`: 0, 0.2, 0.4, 0.8, … 5 s with the defaults. A run of `stable` or longer starts
//!   the count over.
//! - At most `max_restarts` restarts per process in a run; `respawn = false` leaves every failure down.
//!
//! # Stalls ([`HeartbeatPolicy`])
//! A process whose heartbeat (`runtime::heartbeat`) is older than its `timeout` is **stalled** (one that has
//! not beaten at all since its start gets `startup` instead). `on_stall = "restart"` (the default) SIGKILLs it
//! when it is reported, and the restart policy above respawns it like any other failure (a first failure at
//! once); `"report"` only reports it (and its recovery when it beats again). Why restart by default: a main
//! loop that has not turned for a timeout several times its beat period is deadlocked, hung or stopped, not
//! slow (every loop beats at least every 100 ms while it waits); it rarely comes back by itself, and the
//! restart contract (checkpoints, the services' history) makes a respawn safe and fast (≈ 0.1 s), where
//! every second of a stall loses data (a paced run's subscriber buffer holds 1024 samples) or blocks the
//! sensor (as fast as possible). `"report"` is for a process under a debugger, or an operator's own SIGSTOP.
//! A stall is restarted only if the restart policy would respawn the process (`respawn`, `max_restarts`);
//! otherwise it is reported, with the reason.

use std::time::Duration;

pub use records::launcher::OnStall;

/// How one process's heartbeat is watched (the pipeline file's `heartbeat` keys, overridden by the command
/// line).
#[derive(Debug, Clone, PartialEq)]
pub struct HeartbeatPolicy {
    /// No beat for this long: stalled (≥ `runtime::heartbeat::MIN_TIMEOUT`).
    pub timeout: Duration,
    /// How long after its (re)start a process may take to beat for the first time.
    pub startup: Duration,
    pub on_stall: OnStall,
}

impl Default for HeartbeatPolicy {
    fn default() -> Self {
        HeartbeatPolicy {
            timeout: runtime::heartbeat::DEFAULT_TIMEOUT,
            startup: Duration::from_secs(10),
            on_stall: OnStall::Restart,
        }
    }
}

/// How one process is restarted (the pipeline file's `restart` keys, overridden by the command line).
#[derive(Debug, Clone, PartialEq)]
pub struct RestartPolicy {
    pub respawn: bool,
    pub max_restarts: u32,
    /// A run at least this long ends a series of failures.
    pub stable: Duration,
    /// The delay before the second consecutive restart; it doubles with each further one.
    pub backoff_initial: Duration,
    pub backoff_max: Duration,
}

impl Default for RestartPolicy {
    fn default() -> Self {
        RestartPolicy {
            respawn: true,
            max_restarts: 5,
            stable: Duration::from_secs(10),
            backoff_initial: Duration::from_millis(200),
            backoff_max: Duration::from_secs(5),
        }
    }
}

/// How a process ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    Exited(i32),
    Signaled(i32),
}

impl Ending {
    pub fn of(status: std::process::ExitStatus) -> Ending {
        use std::os::unix::process::ExitStatusExt;
        match (status.code(), status.signal()) {
            (Some(code), _) => Ending::Exited(code),
            (None, Some(signal)) => Ending::Signaled(signal),
            (None, None) => Ending::Exited(-1),
        }
    }

    /// The exit code as a shell reports it: the code, or 128 + the signal number.
    pub fn code(self) -> i32 {
        match self {
            Ending::Exited(code) => code,
            Ending::Signaled(signal) => 128 + signal,
        }
    }
}

/// Why a process is not started again.
#[derive(Debug, Clone, PartialEq)]
pub enum NoRestart {
    /// Exit code 0.
    Finished,
    /// Exit code 2.
    ConfigError,
    /// `respawn = false` (`--no-respawn`).
    Disabled,
    /// `max_restarts` restarts already.
    MaxRestarts(u32),
}

impl std::fmt::Display for NoRestart {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            NoRestart::Finished => write!(f, "it finished"),
            NoRestart::ConfigError => write!(f, "a configuration error, a restart would fail the same way"),
            NoRestart::Disabled => write!(f, "--no-respawn"),
            NoRestart::MaxRestarts(n) => write!(f, "--max-restarts {n}"),
        }
    }
}

/// The decision after a process ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Decision {
    /// Start it again after `delay`; this is restart number `restart` (1-based) of the run.
    Respawn {
        delay: Duration,
        restart: u32,
    },
    Stay(NoRestart),
}

/// One process's restart history in a run.
#[derive(Debug, Clone, Default)]
pub struct Restarts {
    /// Restarts so far.
    pub count: u32,
    /// Failures since the last stable run.
    consecutive: u32,
}

impl Restarts {
    /// Whether a failure now would be respawned (for a stall: restart it, or only report it). `None`: yes;
    /// else why not.
    pub fn would_respawn(&self, policy: &RestartPolicy) -> Option<NoRestart> {
        if !policy.respawn {
            Some(NoRestart::Disabled)
        } else if self.count >= policy.max_restarts {
            Some(NoRestart::MaxRestarts(policy.max_restarts))
        } else {
            None
        }
    }

    /// Decides what follows the end `ending` of an instance that ran `ran_for`.
    pub fn on_end(&mut self, policy: &RestartPolicy, ending: Ending, ran_for: Duration) -> Decision {
        match ending {
            Ending::Exited(0) => return Decision::Stay(NoRestart::Finished),
            Ending::Exited(code) if runtime::status::Exit::of_code(code) == runtime::status::Exit::Config => {
                return Decision::Stay(NoRestart::ConfigError);
            }
            _ => {}
        }
        if !policy.respawn {
            return Decision::Stay(NoRestart::Disabled);
        }
        if self.count >= policy.max_restarts {
            return Decision::Stay(NoRestart::MaxRestarts(policy.max_restarts));
        }
        if ran_for >= policy.stable {
            self.consecutive = 0;
        }
        self.consecutive += 1;
        self.count += 1;
        Decision::Respawn { delay: backoff(policy, self.consecutive), restart: self.count }
    }
}

/// The delay before the k-th consecutive restart (k ≥ 1): 0, then initial · 2^(k − 2), at most `max`.
pub fn backoff(policy: &RestartPolicy, k: u32) -> Duration {
    if k <= 1 {
        return Duration::ZERO;
    }
    let factor = 2f64.powi((k - 2).min(30) as i32);
    policy.backoff_initial.mul_f64(factor).min(policy.backoff_max)
}

#[cfg(test)]
mod tests {
    use super::*;

    const SHORT: Duration = Duration::from_millis(500);
    const LONG: Duration = Duration::from_secs(60);

    fn delays(policy: &RestartPolicy, runs: &[Duration]) -> Vec<Decision> {
        let mut r = Restarts::default();
        runs.iter().map(|&ran| r.on_end(policy, Ending::Signaled(9), ran)).collect()
    }

    fn respawn(ms: u64, restart: u32) -> Decision {
        Decision::Respawn { delay: Duration::from_millis(ms), restart }
    }

    #[test]
    fn first_restart_at_once_then_backoff_on_repeated_failure() {
        let p = RestartPolicy { max_restarts: 10, ..RestartPolicy::default() };
        assert_eq!(
            delays(&p, &[SHORT; 8]),
            vec![
                respawn(0, 1),
                respawn(200, 2),
                respawn(400, 3),
                respawn(800, 4),
                respawn(1600, 5),
                respawn(3200, 6),
                respawn(5000, 7),
                respawn(5000, 8)
            ]
        );
    }

    #[test]
    fn a_stable_run_starts_the_backoff_over() {
        let p = RestartPolicy::default();
        assert_eq!(
            delays(&p, &[SHORT, SHORT, LONG, SHORT]),
            vec![respawn(0, 1), respawn(200, 2), respawn(0, 3), respawn(200, 4)]
        );
        // Every kill after a stable run: always at once (scripts/restart_times.sh measures this case).
        assert_eq!(delays(&p, &[LONG, LONG, LONG]), vec![respawn(0, 1), respawn(0, 2), respawn(0, 3)]);
    }

    #[test]
    fn max_restarts_and_disabled() {
        let p = RestartPolicy { max_restarts: 1, ..RestartPolicy::default() };
        assert_eq!(delays(&p, &[LONG, LONG]), vec![respawn(0, 1), Decision::Stay(NoRestart::MaxRestarts(1))]);
        let off = RestartPolicy { respawn: false, ..RestartPolicy::default() };
        assert_eq!(delays(&off, &[LONG]), vec![Decision::Stay(NoRestart::Disabled)]);
    }

    #[test]
    fn normal_end_and_configuration_errors_are_not_restarted() {
        let p = RestartPolicy::default();
        let mut r = Restarts::default();
        assert_eq!(r.on_end(&p, Ending::Exited(0), SHORT), Decision::Stay(NoRestart::Finished));
        assert_eq!(r.on_end(&p, Ending::Exited(2), SHORT), Decision::Stay(NoRestart::ConfigError));
        assert_eq!(r.on_end(&p, Ending::Exited(1), SHORT), respawn(0, 1));
        assert_eq!(r.count, 1);
    }

    #[test]
    fn a_stall_is_restarted_only_if_a_failure_would_be() {
        let p = RestartPolicy { max_restarts: 1, ..RestartPolicy::default() };
        let mut r = Restarts::default();
        assert_eq!(r.would_respawn(&p), None);
        r.on_end(&p, Ending::Signaled(9), LONG);
        assert_eq!(r.would_respawn(&p), Some(NoRestart::MaxRestarts(1)));
        let off = RestartPolicy { respawn: false, ..RestartPolicy::default() };
        assert_eq!(Restarts::default().would_respawn(&off), Some(NoRestart::Disabled));
        assert_eq!("report".parse::<OnStall>(), Ok(OnStall::Report));
        assert!("kill".parse::<OnStall>().is_err());
        assert_eq!(OnStall::default().to_string(), "restart");
    }

    #[test]
    fn shell_style_codes() {
        assert_eq!(Ending::Signaled(9).code(), 137);
        assert_eq!(Ending::Exited(2).code(), 2);
    }
}
