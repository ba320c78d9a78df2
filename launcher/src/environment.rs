//! Faults of the environment that end a run: the run directory's file system full, the run directory removed,
//! `/dev/shm` full. The processes fail on them one by one (each says so in its log, when the log can still be
//! written); the launcher looks once at the end of a run without a summary and names the cause in its final
//! line.

use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

/// Less free space than this counts as full [bytes]: a file system with this little left cannot take the
/// next record or log line.
const FULL_BELOW_BYTES: u64 = 64 * 1024;

/// The file systems a run needs.
const SHM: &str = "/dev/shm";

/// The run directory the launcher prepared, held open: a directory of the same name made again after the
/// run's was removed (a process writing its files into it) is not the run's. The open handle keeps the
/// removed directory's inode from being reused, so the comparison of device and inode cannot be fooled.
#[derive(Debug)]
pub struct RunDirectory {
    pub path: PathBuf,
    handle: Option<std::fs::File>,
}

impl RunDirectory {
    /// The directory at `path` as it is now.
    pub fn at(path: &Path) -> RunDirectory {
        RunDirectory { path: path.to_path_buf(), handle: std::fs::File::open(path).ok() }
    }

    /// Whether the directory is gone (removed, or another one stands at its path).
    pub fn removed(&self) -> bool {
        let Some(held) = self.handle.as_ref().and_then(|h| h.metadata().ok()) else { return true };
        let now = std::fs::metadata(&self.path).ok();
        held.nlink() == 0 || now.is_none_or(|m| (m.dev(), m.ino()) != (held.dev(), held.ino()))
    }

    /// `the run directory DIR was removed during the run`.
    pub fn removed_message(&self) -> String {
        crate::run::RunError::RunDirRemoved { path: self.path.clone() }.to_string()
    }
}

/// What is wrong with the run's environment, if anything: `the run directory DIR was removed`, `the file
/// system of DIR is full (12 KiB free of 3.0 MiB)`, `/dev/shm is full (…)`. `sigbus_seen`: a process was
/// killed by SIGBUS, which is how a write into shared memory that `/dev/shm` cannot back ends (its segments
/// are gone again by the time the run ends, so its free space says nothing then).
pub fn problem(run_dir: &RunDirectory, sigbus_seen: bool) -> Option<String> {
    if run_dir.removed() {
        return Some(run_dir.removed_message());
    }
    let run_dir = run_dir.path.as_path();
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
        let expected = Some(format!("the run directory {} was removed during the run", gone.display()));
        assert_eq!(problem(&RunDirectory::at(&gone), false), expected);
        std::fs::create_dir_all(&gone).unwrap();
        let run_dir = RunDirectory::at(&gone);
        assert!(!run_dir.removed());
        std::fs::remove_dir(&gone).unwrap();
        std::fs::create_dir(&gone).unwrap();
        assert!(run_dir.removed(), "a directory made again at the path is not the run's");
        assert_eq!(problem(&run_dir, false), expected);
        std::fs::remove_dir(&gone).unwrap();
        let space = Space::of(&std::env::temp_dir()).expect("statvfs of the temp dir");
        assert!(space.total_bytes >= space.free_bytes && space.total_bytes > 0);
    }
}
