//! Starting one process: its program resolved, its environment, its log file, default signal dispositions
//! and its CPUs.
//!
//! A process inherits ignored signals across `exec`: a launcher started in the background of a script has
//! SIGINT ignored, and so would every process it starts, which then cannot be stopped with SIGINT (the
//! recorder ran through it until SIGKILL). So each child resets SIGINT, SIGTERM, SIGHUP, SIGQUIT and SIGPIPE to
//! their defaults and unblocks every signal (the launcher blocks SIGINT and SIGTERM in its own threads) before
//! `exec`, and is pinned with `sched_setaffinity` when it has CPUs.
//!
//! No process outlives its launcher: each child asks the kernel for SIGTERM when the launcher's thread that
//! started it ends (`PR_SET_PDEATHSIG`; the run loop, which starts every process, runs on the launcher's main
//! thread), so a launcher killed with SIGKILL takes its processes with it, and they end as on a stop (the
//! recorder writes the summary of the incomplete run). A launcher that died between the fork and the `prctl`
//! is caught by comparing the parent pid with the launcher's: the child then exits before `exec`.

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

/// The program of a pipeline entry: a name with a '/' is a path (relative to the current directory); a bare
/// name is the binary directory's file of that name if there is one, otherwise looked up in PATH.
pub fn resolve_program(program: &str, bin_dir: &Path) -> PathBuf {
    if program.contains('/') {
        return PathBuf::from(program);
    }
    let local = bin_dir.join(program);
    if local.is_file() { local } else { PathBuf::from(program) }
}

/// What one start of a process needs.
#[derive(Debug, Clone)]
pub struct StartSpec {
    pub program: PathBuf,
    pub args: Vec<String>,
    pub env: Vec<(String, String)>,
    /// stdout and stderr are appended to this file.
    pub log: PathBuf,
    pub cpus: Option<Vec<usize>>,
}

/// Exit status of a child whose launcher died before it could `exec` (the pipeline is gone with it).
const LAUNCHER_GONE_EXIT: i32 = 125;

/// Why a process could not be started.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    #[error("cannot open its log file {path}: {source}")]
    Log {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Spawn(#[from] std::io::Error),
}

/// Starts the process (see the module docs for what the child does before `exec`).
pub fn start(spec: &StartSpec) -> Result<Child, StartError> {
    // SAFETY: getpid has no preconditions.
    let launcher_pid = unsafe { libc::getpid() };
    let log_error = |source| StartError::Log { path: spec.log.clone(), source };
    let log = std::fs::OpenOptions::new().create(true).append(true).open(&spec.log).map_err(log_error)?;
    let mut cmd = Command::new(&spec.program);
    cmd.args(&spec.args).envs(spec.env.iter().map(|(k, v)| (k, v))).stdin(Stdio::null());
    cmd.stdout(log.try_clone().map_err(log_error)?).stderr(log);
    // SAFETY: cpu_set_t is plain data; CPU_ZERO/CPU_SET only write into it.
    let cpu_set = spec.cpus.as_ref().map(|cpus| unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_ZERO(&mut set);
        for &cpu in cpus {
            libc::CPU_SET(cpu, &mut set);
        }
        set
    });
    // SAFETY: between fork and exec the closure calls only async-signal-safe functions (signal, sigprocmask,
    // prctl, getppid, _exit, sched_setaffinity) on data prepared before the fork.
    unsafe {
        cmd.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM as libc::c_ulong) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            if libc::getppid() != launcher_pid {
                libc::_exit(LAUNCHER_GONE_EXIT);
            }
            for sig in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP, libc::SIGQUIT, libc::SIGPIPE] {
                libc::signal(sig, libc::SIG_DFL);
            }
            let mut none: libc::sigset_t = std::mem::zeroed();
            libc::sigemptyset(&mut none);
            libc::sigprocmask(libc::SIG_SETMASK, &none, std::ptr::null_mut());
            if let Some(set) = &cpu_set
                && libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), set) != 0
            {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    Ok(cmd.spawn()?)
}

/// The CPUs this machine has online.
pub fn cpu_count() -> usize {
    // SAFETY: sysconf has no preconditions.
    let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
    usize::try_from(n).unwrap_or(1).max(1)
}

/// Sends `signal` to `pid`; false if the process is gone.
pub fn signal(pid: u32, signal: i32) -> bool {
    // SAFETY: kill has no memory preconditions; pid is a child of this launcher.
    unsafe { libc::kill(pid as libc::pid_t, signal) == 0 }
}

/// "SIGINT" for messages.
pub fn signal_name(signal: i32) -> &'static str {
    match signal {
        libc::SIGINT => "SIGINT",
        libc::SIGTERM => "SIGTERM",
        libc::SIGKILL => "SIGKILL",
        libc::SIGSTOP => "SIGSTOP",
        libc::SIGCONT => "SIGCONT",
        _ => "a signal",
    }
}
