//! The command's work runs in a forked worker that reports its exit code to the process the
//! shell started (`svm_insert::cli::detach`): the code comes through, a killed worker is a
//! killed command (128 + the signal), a killed command takes its worker with it, and
//! `SVM_INSERT_NO_FORK=1` runs it in one process with the same output.
#![cfg(target_os = "linux")]

mod common;

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::{bin, root};
use svm_insert::cli::detach::NO_FORK_ENV;

/// The children of process `pid` (from `/proc/*/stat`: the parent's id is its fourth field).
fn children(pid: u32) -> Vec<u32> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Some(id) = entry
            .file_name()
            .to_str()
            .and_then(|s| s.parse::<u32>().ok())
        else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(entry.path().join("stat")) else {
            continue;
        };
        // "pid (comm) state ppid …": the command name may hold spaces, so after its ')'.
        let ppid = stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().nth(1))
            .and_then(|p| p.parse::<u32>().ok());
        if ppid == Some(pid) {
            out.push(id);
        }
    }
    out
}

/// The number of threads of process `pid` (`Threads:` of `/proc/PID/status`; 0 if gone).
fn threads(pid: u32) -> usize {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("Threads:"))
                .and_then(|n| n.trim().parse().ok())
        })
        .unwrap_or(0)
}

/// A command that runs long enough to be caught working: the demo photo's estimate with the
/// built-in detector, its worker stopped (SIGSTOP) as soon as it is found working. "Working":
/// it has started a second thread, which it does only after it has set its death signal (right
/// after the fork, single-threaded); stopped before that, a worker would not die with its
/// command until it was continued.
fn caught_working() -> (Child, u32) {
    let mut child = bin()
        .arg("estimate")
        .arg(root().join("assets/demo/vtest.jpg"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    loop {
        if let Some(&worker) = children(child.id()).iter().find(|&&w| threads(w) > 1) {
            // SAFETY: sends a signal to a process this test started (through the command).
            assert_eq!(unsafe { libc::kill(worker as i32, libc::SIGSTOP) }, 0);
            return (child, worker);
        }
        assert!(
            child.try_wait().unwrap().is_none(),
            "the command ended before its worker was seen"
        );
        assert!(t0.elapsed() < Duration::from_secs(30), "no worker process");
        std::thread::sleep(Duration::from_millis(1));
    }
}

fn signal(pid: u32, sig: i32) {
    // SAFETY: sends a signal to a process this test started.
    assert_eq!(unsafe { libc::kill(pid as i32, sig) }, 0);
}

fn gone(pid: u32) -> bool {
    // A killed worker whose parent has gone is reaped by init; a zombie counts as gone too.
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Err(_) => true,
        Ok(stat) => stat
            .rsplit_once(')')
            .is_some_and(|(_, rest)| rest.trim_start().starts_with('Z')),
    }
}

#[test]
fn a_killed_worker_is_a_killed_command() {
    let (mut child, worker) = caught_working();
    signal(worker, libc::SIGKILL);
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(128 + libc::SIGKILL), "{status:?}");
}

#[test]
fn a_killed_command_takes_its_worker_with_it() {
    let (mut child, worker) = caught_working();
    signal(child.id(), libc::SIGKILL);
    child.wait().unwrap();
    let t0 = Instant::now();
    while !gone(worker) {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "the worker outlived its command"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn the_exit_code_and_output_are_the_same_in_one_process() {
    let run = |one_process: bool| {
        let mut c: Command = bin();
        c.arg("estimate")
            .arg(root().join("assets/demo/vtest.jpg"))
            .arg("--objects")
            .arg(root().join("assets/demo/vtest.objects.json"))
            .args(["--method", "map", "--json", "-"]);
        if one_process {
            c.env(NO_FORK_ENV, "1");
        }
        c.output().unwrap()
    };
    let (forked, single) = (run(false), run(true));
    assert!(forked.status.success(), "{forked:?}");
    assert_eq!(forked.status.code(), single.status.code());
    assert_eq!(forked.stdout, single.stdout);
    assert!(!forked.stdout.is_empty());
    // A refusal: the same one-line error and exit code either way.
    let refuse = |one_process: bool| {
        let mut c = bin();
        c.args(["estimate", "/nonexistent/photo.jpg"]);
        if one_process {
            c.env(NO_FORK_ENV, "1");
        }
        c.output().unwrap()
    };
    let (forked, single) = (refuse(false), refuse(true));
    assert!(!forked.status.success());
    assert_eq!(forked.status.code(), single.status.code());
    assert_eq!(forked.stderr, single.stderr);
    assert_eq!(String::from_utf8_lossy(&forked.stderr).lines().count(), 1);
}
