//! What the benchmark ran on, read from /proc and uname, and the commit of the code it measured.

use serde::{Deserialize, Serialize};

/// The machine of a run: the header block of `bench/latency.json` and `bench/scale.json`, written by the
/// benchmarks and read back by [`crate::tables`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Machine {
    /// `git rev-parse --short HEAD` of the source tree the benchmark was built from, or "unknown" (no git,
    /// not a checkout). `None` in a file written before the benchmarks recorded it.
    #[serde(default)]
    pub commit: Option<String>,
    /// Online CPUs.
    pub cpus: usize,
    /// `model name` of /proc/cpuinfo.
    pub cpu_model: String,
    /// Whether the CPU flags say a hypervisor runs underneath.
    pub virtualized: bool,
    /// `uname -sr`.
    pub kernel: String,
    /// MemTotal of /proc/meminfo \[GiB\].
    pub memory_gib: f64,
    /// /proc/loadavg (1, 5, 15 min) when the benchmark started: other work on the machine adds noise.
    pub load_at_start: [f64; 3],
    /// The same at the end.
    pub load_at_end: [f64; 3],
}

impl Machine {
    /// Reads the machine now (`load_at_end` is filled in by [`Machine::finish`]).
    pub fn read() -> Machine {
        let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
        let field = |name: &str| {
            cpuinfo
                .lines()
                .find(|l| l.starts_with(name))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
                .unwrap_or_default()
        };
        let meminfo = std::fs::read_to_string("/proc/meminfo").unwrap_or_default();
        let mem_kib: f64 = meminfo
            .lines()
            .find(|l| l.starts_with("MemTotal:"))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse().ok())
            .unwrap_or(0.0);
        Machine {
            commit: Some(commit()),
            cpus: std::thread::available_parallelism().map_or(1, |n| n.get()),
            cpu_model: field("model name"),
            virtualized: field("flags").split_whitespace().any(|f| f == "hypervisor"),
            kernel: uname(),
            memory_gib: (mem_kib / 1024.0 / 1024.0 * 10.0).round() / 10.0,
            load_at_start: loadavg(),
            load_at_end: [0.0; 3],
        }
    }

    /// Notes the load at the end.
    pub fn finish(&mut self) {
        self.load_at_end = loadavg();
    }
}

/// /proc/loadavg: the 1, 5 and 15 minute load averages.
pub fn loadavg() -> [f64; 3] {
    let text = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let mut v = text.split_whitespace().map(|x| x.parse().unwrap_or(0.0));
    [v.next().unwrap_or(0.0), v.next().unwrap_or(0.0), v.next().unwrap_or(0.0)]
}

/// The short hash of HEAD of the tree this crate was built from, or "unknown".
fn commit() -> String {
    std::process::Command::new("git")
        .args(["rev-parse", "--short", "HEAD"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stderr(std::process::Stdio::null())
        .output()
        .ok()
        .filter(|o| o.status.success())
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown".to_string())
}

fn uname() -> String {
    // SAFETY: utsname is plain old data; uname fills it with NUL-terminated strings.
    unsafe {
        let mut u: libc::utsname = std::mem::zeroed();
        if libc::uname(&mut u) != 0 {
            return String::new();
        }
        let s = |f: &[libc::c_char]| std::ffi::CStr::from_ptr(f.as_ptr()).to_string_lossy().into_owned();
        format!("{} {}", s(&u.sysname), s(&u.release))
    }
}
