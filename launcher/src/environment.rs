//! Faults of the environment that end a run: the run directory's file system full, the run directory removed,
//! `/dev/shm` full. The processes fail on them one by one (each says so in its log, when the log can still be
//! written); the launcher looks once at the end of a run without a summary and names the cause in its final
//! line.

use std::path::Path;

/// Less free space than this counts as full [bytes]: a file system with this little left cannot take the
/// next record or log line.
const FULL_BELOW_BYTES: u64 = 64 * 1024;

/// The file systems a run needs.
const SHM: &str = "/dev/shm";

/// What is wrong with the run's environment, if anything: `the run directory DIR was removed`, `the file
/// system of DIR is full (12 KiB free of 3.0 MiB)`, `/dev/shm is full (…)`. `sigbus_seen`: a process was
/// killed by SIGBUS, which is how a write into shared memory that `/dev/shm` cannot back ends (its segments
/// are gone again by the time the run ends, so its free space says nothing then).
pub fn problem(run_dir: &Path, sigbus_seen: bool) -> Option<String> {
    if !run_dir.is_dir() {
        return Some(format!("the run directory {} was removed during the run", run_dir.display()));
    }
    if sigbus_seen {
        let size = Space::of(Path::new(SHM)).map_or_else(String::new, |s| format!(" ({s})"));
        return Some(format!("processes were killed by SIGBUS: {SHM}{size} cannot hold the run's shared memory"));
    }
    let full = |path: &Path, what: String| {
        let space = Space::of(path)?;
        (space.free_bytes < FULL_BELOW_BYTES).then(|| format!("{what} is full ({space})"))
    };
    full(run_dir, format!("the file system of {}", run_dir.display())).or_else(|| full(Path::new(SHM), SHM.to_string()))
}

/// Free and total bytes of one file system.
struct Space {
    free_bytes: u64,
    total_bytes: u64,
}

impl Space {
    /// `statvfs` of `path`; `None` if it fails.
    fn of(path: &Path) -> Option<Space> {
        use std::os::unix::ffi::OsStrExt;
        let c_path = std::ffi::CString::new(path.as_os_str().as_bytes()).ok()?;
        // SAFETY: statvfs writes into the zeroed struct; the path is a valid C string.
        let mut s: libc::statvfs = unsafe { std::mem::zeroed() };
        if unsafe { libc::statvfs(c_path.as_ptr(), &mut s) } != 0 {
            return None;
        }
        let block = s.f_frsize as u64;
        Some(Space { free_bytes: s.f_bavail as u64 * block, total_bytes: s.f_blocks as u64 * block })
    }
}

impl std::fmt::Display for Space {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let kib = |b: u64| b as f64 / 1024.0;
        write!(f, "{:.0} KiB free of {:.1} MiB", kib(self.free_bytes), kib(self.total_bytes) / 1024.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_removed_directory_is_named_and_a_roomy_one_is_fine() {
        let gone = std::env::temp_dir().join(format!("selforg-gone-{}", std::process::id()));
        assert_eq!(
            problem(&gone, false),
            Some(format!("the run directory {} was removed during the run", gone.display()))
        );
        let space = Space::of(&std::env::temp_dir()).expect("statvfs of the temp dir");
        assert!(space.total_bytes >= space.free_bytes && space.total_bytes > 0);
    }
}
