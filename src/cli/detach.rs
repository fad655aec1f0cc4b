//! The command returns as soon as its work is done, before its memory is given back.
//!
//! A process's exit waits for the kernel to release its memory, ~0.1 ms a MB on these machines,
//! and a command that detected people holds ~0.5 GB by its end (libtorch, the detector's working
//! set, the photo): 30–55 ms of `bench_command`'s `exit` column at 1080p, on the critical path of
//! every photo. So on Linux the process the shell started forks first thing: the child (the
//! worker) does the whole command, and when every output is written and renamed it sends its
//! exit code through a pipe, and sends its standard output and error to `/dev/null` so that a
//! reader of them sees their end. The parent, which holds next to no memory, then exits with that
//! code, while the worker's memory is released behind it. mold, the linker, returns early the
//! same way.
//!
//! # Conventions
//! - The parent exits with the worker's code; with 128 + the signal's number if the worker was
//!   killed by one before it reported (a shell's `$?` for a killed command).
//! - The worker dies with its parent (`PR_SET_PDEATHSIG`): a supervisor that kills the command
//!   (`timeout`, `kill PID`) stops the work too; outputs are only ever renamed into place whole
//!   (`crate::io::write_atomic`), so nothing half-written is left.
//! - [`NO_FORK_ENV`] set to `1` runs the command in one process (for debuggers and profilers, and
//!   for `time`/`getrusage`, which otherwise count only the parent's CPU time: the worker is not
//!   a child the parent reaps).

use std::io::Write;

/// The environment variable that, set to `1`, keeps the command in one process.
pub const NO_FORK_ENV: &str = "SVM_INSERT_NO_FORK";

/// Shell convention for a command killed by a signal: its exit status is 128 + the signal.
const SIGNALLED_BASE: i32 = 128;

/// The worker's end of the pipe to its waiting parent ([`detach`]).
#[derive(Debug)]
pub struct Reporter {
    #[cfg(target_os = "linux")]
    fd: std::ffi::c_int,
}

/// Forks the process ([module docs](self)). Returns in the worker, with the [`Reporter`] to call
/// when the command is done; the parent never returns. `None`, in this same process, where the
/// command runs unforked: not Linux, [`NO_FORK_ENV`] set, or no pipe or fork to be had. Call it
/// before any thread starts.
pub fn detach() -> Option<Reporter> {
    if std::env::var_os(NO_FORK_ENV).is_some_and(|v| v == "1") {
        return None;
    }
    detach_linux()
}

#[cfg(target_os = "linux")]
fn detach_linux() -> Option<Reporter> {
    let mut fds: [std::ffi::c_int; 2] = [-1; 2];
    // SAFETY: `pipe2` writes two descriptors into the array it is given, which has room for them.
    if unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC) } != 0 {
        return None;
    }
    let [read_end, write_end] = fds;
    // SAFETY: getpid has no preconditions. fork is called before any thread of this process
    // starts (main's first step), so the child is a whole copy of a single-threaded process.
    let parent = unsafe { libc::getpid() };
    match unsafe { libc::fork() } {
        -1 => {
            // SAFETY: closing the two descriptors just made, which nothing else holds.
            unsafe {
                libc::close(read_end);
                libc::close(write_end);
            }
            None
        }
        0 => {
            // SAFETY: closing this process's copy of the read end; prctl and getppid only read
            // their integer arguments.
            unsafe {
                libc::close(read_end);
                // The worker dies with its parent; if the parent is gone already, now.
                // (prctl's second argument is an unsigned long: passed as one through the `...`.)
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL as libc::c_ulong) != 0
                    || libc::getppid() != parent
                {
                    libc::_exit(1);
                }
            }
            Some(Reporter { fd: write_end })
        }
        worker => {
            // SAFETY: closing the parent's copy of the write end, so that the read end sees EOF
            // when the worker ends without reporting.
            unsafe { libc::close(write_end) };
            wait_for(worker, read_end)
        }
    }
}

#[cfg(not(target_os = "linux"))]
fn detach_linux() -> Option<Reporter> {
    None
}

/// The parent: exits with the code the worker reports, or with the worker's own status.
#[cfg(target_os = "linux")]
fn wait_for(worker: libc::pid_t, read_end: std::ffi::c_int) -> ! {
    let mut code = [0u8; 1];
    loop {
        // SAFETY: reads at most one byte into a one-byte buffer.
        let n = unsafe { libc::read(read_end, code.as_mut_ptr().cast(), 1) };
        if n == 1 {
            // SAFETY: ends this process, which has nothing left to do.
            unsafe { libc::_exit(i32::from(code[0])) }
        }
        if n == 0 || std::io::Error::last_os_error().raw_os_error() != Some(libc::EINTR) {
            break;
        }
    }
    // The worker ended without reporting (killed, or it left through another exit): its status.
    let mut status: std::ffi::c_int = 0;
    let code = loop {
        // SAFETY: waits for this process's own child, writing its status into `status`.
        let r = unsafe { libc::waitpid(worker, &mut status, 0) };
        if r == worker {
            break if libc::WIFEXITED(status) {
                libc::WEXITSTATUS(status)
            } else if libc::WIFSIGNALED(status) {
                SIGNALLED_BASE + libc::WTERMSIG(status)
            } else {
                1
            };
        }
        if std::io::Error::last_os_error().raw_os_error() != Some(libc::EINTR) {
            break 1;
        }
    };
    // SAFETY: ends this process.
    unsafe { libc::_exit(code) }
}

impl Reporter {
    /// The command is done and every output written: flushes standard output and error, points
    /// them at `/dev/null` (their readers see the end now) and sends `code` to the parent, which
    /// exits with it.
    pub fn report(self, code: i32) {
        let _ = std::io::stdout().flush();
        let _ = std::io::stderr().flush();
        #[cfg(target_os = "linux")]
        // SAFETY: opens /dev/null and puts it in place of descriptors 1 and 2 (this process's
        // own; Rust's handles to them write through the same numbers), then writes one byte from
        // a one-byte buffer to the pipe and closes it.
        unsafe {
            let null = libc::open(c"/dev/null".as_ptr(), libc::O_WRONLY | libc::O_CLOEXEC);
            if null >= 0 {
                libc::dup2(null, 1);
                libc::dup2(null, 2);
                libc::close(null);
            }
            // An exit status is its low 8 bits.
            let byte = [(code & 0xFF) as u8];
            libc::write(self.fd, byte.as_ptr().cast(), 1);
            libc::close(self.fd);
        }
        #[cfg(not(target_os = "linux"))]
        let _ = code;
    }
}
