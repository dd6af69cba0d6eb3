//! Signals other than SIGINT/SIGTERM do not end a process: SIGSTOP then SIGCONT (what a
//! job-control shell, strace or a debugger does) resumes every long-running command.

mod common;

use std::process::Stdio;
use std::time::Duration;

use common::procs::{ergostream, sigterm, spawn_collecting, wait_exit, wait_for, Lines, Prefix, Proc};
use common::scenario::Scenario;

fn signal(p: &Proc, sig: libc::c_int) {
    // SAFETY: kill(2) on our own child's pid.
    unsafe {
        libc::kill(p.0.id() as libc::pid_t, sig);
    }
}

/// Stops and continues `p` twice; it must still be running afterwards.
fn stop_and_continue(what: &str, p: &mut Proc) {
    for _ in 0..2 {
        signal(p, libc::SIGSTOP);
        std::thread::sleep(Duration::from_millis(300));
        signal(p, libc::SIGCONT);
        std::thread::sleep(Duration::from_millis(300));
    }
    assert!(
        p.0.try_wait().unwrap().is_none(),
        "{what} ended after SIGSTOP and SIGCONT"
    );
}

fn ended_by_sigterm(what: &str, p: &mut Proc, log: &Lines) {
    sigterm(p);
    let status = wait_exit(p, Duration::from_secs(10));
    assert!(
        status.success(),
        "{what}: {status}\n{}",
        log.lock().unwrap().join("\n")
    );
}

#[test]
fn stop_and_continue_resumes_every_long_running_command() {
    let prefix = Prefix::new("sigcont");
    let mut s = Scenario::run(&prefix, &["--subject-id", "3"]);
    let sub = s.subscribe(&["loads", "--subject", "3"]);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r.ergo");
    let rec = s.client(&mut ergostream(
        &prefix,
        &["record", "--subject", "3", "--out", out.to_str().unwrap()],
    ));
    s.wait_ready();
    let sim = s.start(&[
        "simulate",
        "--first-subject",
        "3",
        "--task",
        "stand",
        "--noise",
        "none",
    ]);
    s.wait_log("calibrated from the N-pose", 0);

    stop_and_continue("run", &mut s.service_mut().proc);
    for (what, c) in [("subscribe", sub), ("record", rec), ("simulate", sim)] {
        stop_and_continue(what, &mut s[c].proc);
    }
    // SIGSTOP and SIGCONT did not end any of them: they stop on SIGTERM, cleanly.
    let log = s.stop();
    let log: Vec<&str> = log.lines().collect();
    // Nor the subject's loop: it stopped on SIGTERM.
    let sigterm = log
        .iter()
        .position(|l| l.contains("SIGTERM: stopping"))
        .unwrap_or_else(|| panic!("{log:?}"));
    assert!(!log[..sigterm].iter().any(|l| l.contains("stopped")), "{log:?}");
}

/// A simulator behind its deadlines (here: asked for 1000 times real time, more than it
/// can compute) still hears SIGTERM at every frame.
#[test]
fn a_simulator_behind_its_deadlines_stops_on_sigterm() {
    let prefix = Prefix::new("sigterm_late");
    let (mut sim, _, sim_err) = spawn_collecting(
        ergostream(
            &prefix,
            &[
                "simulate",
                "--subjects",
                "20",
                "--speed",
                "1000",
                "--count",
                "100000000",
                "--noise",
                "none",
            ],
        )
        .stdout(Stdio::null()),
    );
    wait_for("the simulator to start", Duration::from_secs(20), || {
        sim_err.lock().unwrap().iter().any(|l| l.contains("simulating"))
    });
    std::thread::sleep(Duration::from_millis(500));
    ended_by_sigterm("simulate", &mut sim, &sim_err);
}
