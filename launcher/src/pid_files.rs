//! `DIR/pids/NAME.pid`: the pid of each running process of a run, written when the launcher starts it and
//! removed when it ends.
//!
//! A pid file outlives its process when the launcher itself was killed. Such a file is *stale*, recognized as
//! iceoryx2 recognizes a dead node: the pid is not running, or it is running but was started after the file
//! was written (the pid was reused by an unrelated process). A file whose process is running and older than
//! the file belongs to a launch that may still be running: the run directory is refused. A new launch removes
//! the stale files with a line saying so.

use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// A pid file and what it says.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PidFile {
    pub path: PathBuf,
    /// The process's name (the file name without `.pid`).
    pub name: String,
    /// The pid in the file, if it holds one.
    pub pid: Option<u32>,
}

impl PidFile {
    /// Whether the process the file names is running, and is the one started when the file was written.
    pub fn is_live(&self) -> bool {
        let Some(pid) = self.pid else { return false };
        if !runtime::resources::running(pid) {
            return false;
        }
        let written = std::fs::metadata(&self.path).and_then(|m| m.modified()).ok();
        match (process_start(pid), written) {
            // The launcher writes the file just after the start; a process started later reused the pid.
            (Some(started), Some(written)) => started <= written + Duration::from_secs(1),
            _ => true,
        }
    }
}

/// The pid files of the run directory `run_dir` (none when it has no `pids` directory).
pub fn read(run_dir: &Path) -> Vec<PidFile> {
    let Ok(entries) = std::fs::read_dir(run_dir.join("pids")) else { return Vec::new() };
    let mut files: Vec<PidFile> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "pid"))
        .map(|path| {
            let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            let pid = std::fs::read_to_string(&path).ok().and_then(|t| t.trim().parse().ok());
            PidFile { path, name, pid }
        })
        .collect();
    files.sort_by(|a, b| a.name.cmp(&b.name));
    files
}

/// When process `pid` started (`/proc/PID/stat` field 22, clock ticks after boot, and `/proc/stat` `btime`).
fn process_start(pid: u32) -> Option<SystemTime> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let after_name = &stat[stat.rfind(')')? + 2..];
    // Field 3 (state) is the first after the name; field 22 is the 20th after it.
    let ticks: u64 = after_name.split_whitespace().nth(19)?.parse().ok()?;
    let boot_s: u64 = std::fs::read_to_string("/proc/stat")
        .ok()?
        .lines()
        .find_map(|l| l.strip_prefix("btime ").and_then(|v| v.trim().parse().ok()))?;
    // SAFETY: sysconf has no preconditions.
    let ticks_per_s = u64::try_from(unsafe { libc::sysconf(libc::_SC_CLK_TCK) }).ok().filter(|&t| t > 0)?;
    let started_ns = boot_s * 1_000_000_000 + ticks * (1_000_000_000 / ticks_per_s);
    Some(UNIX_EPOCH + Duration::from_nanos(started_ns))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// This test's own process is live for a file written now; a dead pid, a pid started after the file and
    /// a file without a pid are stale.
    #[test]
    fn live_and_stale() {
        let dir = std::env::temp_dir().join(format!("selforg-pid-files-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("pids")).unwrap();
        let write =
            |name: &str, text: &str| std::fs::write(dir.join("pids").join(format!("{name}.pid")), text).unwrap();
        write("a-self", &format!("{}\n", std::process::id()));
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let dead = child.id();
        child.wait().unwrap();
        write("b-dead", &format!("{dead}\n"));
        write("c-garbage", "not a pid\n");
        let files = read(&dir);
        let live: Vec<(&str, bool)> = files.iter().map(|f| (f.name.as_str(), f.is_live())).collect();
        assert_eq!(live, [("a-self", true), ("b-dead", false), ("c-garbage", false)]);

        let old = std::fs::File::options().write(true).open(dir.join("pids/a-self.pid")).unwrap();
        old.set_modified(SystemTime::now() - Duration::from_secs(24 * 3600)).unwrap();
        assert!(!read(&dir)[0].is_live(), "a process started after its pid file was written reused the pid");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
