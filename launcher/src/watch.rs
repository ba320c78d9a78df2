//! Blocking on the run directory: an inotify watch of `DIR/checkpoints/` and `DIR/status/` that wakes the
//! launcher when a process renames a new checkpoint or status file into place (sensor-sim's progress every
//! 100 ms, the estimator's cycle ends, first publications), so fault triggers (`sim=`, `cycle-end=`) and
//! recoveries are seen when they happen, without polling.

use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::path::Path;

/// The watcher thread; dropping it ends the thread.
pub struct Watcher {
    wake: OwnedFd,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// Watches `dirs` (which must exist) and calls `changed` once per batch of renames or closed writes.
pub fn watch(dirs: &[&Path], changed: impl Fn() + Send + 'static) -> std::io::Result<Watcher> {
    // SAFETY: plain syscalls; every fd is checked and owned right away.
    let inotify = unsafe { libc::inotify_init1(libc::IN_CLOEXEC | libc::IN_NONBLOCK) };
    if inotify < 0 {
        return Err(std::io::Error::last_os_error());
    }
    let inotify = unsafe { OwnedFd::from_raw_fd(inotify) };
    for dir in dirs {
        let c = std::ffi::CString::new(dir.as_os_str().as_encoded_bytes()).map_err(std::io::Error::other)?;
        let mask = libc::IN_MOVED_TO | libc::IN_CLOSE_WRITE;
        if unsafe { libc::inotify_add_watch(inotify.as_raw_fd(), c.as_ptr(), mask) } < 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    let mut fds = [0; 2];
    if unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    let (read_end, wake) = unsafe { (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1])) };
    let thread = std::thread::Builder::new().name("run-dir-watch".into()).spawn(move || {
        let mut buf = [0u8; 4096];
        loop {
            let mut polls = [
                libc::pollfd { fd: inotify.as_raw_fd(), events: libc::POLLIN, revents: 0 },
                libc::pollfd { fd: read_end.as_raw_fd(), events: libc::POLLIN, revents: 0 },
            ];
            // SAFETY: two valid pollfds; blocks until a file changes or the watcher is dropped.
            let n = unsafe { libc::poll(polls.as_mut_ptr(), 2, -1) };
            if n < 0 {
                if std::io::Error::last_os_error().kind() == std::io::ErrorKind::Interrupted {
                    continue;
                }
                return;
            }
            if polls[1].revents != 0 {
                return;
            }
            // Drain the queue (the fd is non-blocking), then report once.
            while unsafe { libc::read(inotify.as_raw_fd(), buf.as_mut_ptr().cast(), buf.len()) } > 0 {}
            changed();
        }
    })?;
    Ok(Watcher { wake, thread: Some(thread) })
}

impl Drop for Watcher {
    fn drop(&mut self) {
        // SAFETY: writing one byte to our own pipe; the thread sees POLLIN (or POLLHUP) and returns.
        unsafe { libc::write(self.wake.as_raw_fd(), [1u8].as_ptr().cast(), 1) };
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
