//! A subscriber that stops reading (SIGSTOP for 10 s) loses frames itself and
//! nothing else: the service keeps every frame and output, and another subscriber of the
//! same topic receives them all: on a subject's own topics and through a gateway. Its
//! own test binary, so only these two light tests share the CPU while the subscribers
//! keep up with the stream.

mod common;

use std::time::Duration;

use common::procs::{wait_for, Prefix};
use common::scenario::Scenario;
use ergostream::ipc::{BUFFER_FRAMES, GATEWAY_BUFFER_SLICES};

/// User + system CPU time of process `pid` so far, s.
fn cpu_s(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    // Fields after the command name (which is in parentheses): utime is the 12th, stime the 13th.
    let rest = &stat[stat.rfind(')').unwrap() + 2..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = fields[11].parse::<f64>().unwrap() + fields[12].parse::<f64>().unwrap();
    // SAFETY: sysconf with a valid name.
    ticks / unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64
}

fn sequences(frames: Vec<serde_json::Value>) -> Vec<u64> {
    frames.iter().map(|f| f["sequence"].as_u64().unwrap()).collect()
}

#[test]
fn a_stopped_subscriber_loses_frames_only_for_itself() {
    stopped_subscriber(&Prefix::new("slowsub"), &[], BUFFER_FRAMES);
}

/// The same through a gateway: the service serves its subject from gateway `g`'s
/// stream, the subscribers read the subject from the gateway's loads (one slice per
/// frame period with a single subject, so the buffer holds as many frames as slices).
#[test]
fn a_stopped_gateway_subscriber_loses_frames_only_for_itself() {
    stopped_subscriber(&Prefix::new("slowgw"), &["--gateway", "g"], GATEWAY_BUFFER_SLICES);
}

/// Subject 1 served by `run` (with `extra` arguments, as every process here), two
/// subscribers of its loads, one stopped for 10 s; `buffer`: the frames a subscriber's
/// buffer holds.
fn stopped_subscriber(prefix: &Prefix, extra: &[&str], buffer: usize) {
    let with = |args: &[&'static str]| -> Vec<&str> { args.iter().chain(extra).copied().collect() };
    let mut s = Scenario::run(prefix, &with(&["--subject-id", "1"]));
    let loads = with(&["loads", "--subject", "1", "--format", "jsonl"]);
    let (steady, stopped) = (s.subscribe(&loads), s.subscribe(&loads));
    s.wait_ready();
    // 20 s of frames at 100 Hz (2 s still N-pose first).
    let sim = s.start(&with(&[
        "simulate",
        "--task",
        "stoop-symmetric-far",
        "--count",
        "2000",
        "--noise",
        "none",
    ]));
    wait_for("outputs", Duration::from_secs(20), || {
        s[steady].out.lock().unwrap().len() >= 300
    });
    let pid = s.service().proc.0.id();
    let (before, t_before) = (cpu_s(pid), std::time::Instant::now());
    std::thread::sleep(Duration::from_secs(2));
    let running = (cpu_s(pid) - before) / t_before.elapsed().as_secs_f64();
    // SAFETY: kill(2) on our own child's pid.
    unsafe { libc::kill(s[stopped].proc.0.id() as libc::pid_t, libc::SIGSTOP) };
    let (during, t_during) = (cpu_s(pid), std::time::Instant::now());
    std::thread::sleep(Duration::from_secs(10));
    let while_stopped = (cpu_s(pid) - during) / t_during.elapsed().as_secs_f64();
    // SAFETY: as above.
    unsafe { libc::kill(s[stopped].proc.0.id() as libc::pid_t, libc::SIGCONT) };
    s.wait_done(sim);
    std::thread::sleep(Duration::from_millis(500));
    let log = s.stop();
    eprintln!(
        "service CPU: {:.1} % of a core before, {:.1} % while a subscriber was stopped",
        100.0 * running,
        100.0 * while_stopped
    );

    let outputs: u64 = log
        .split(" outputs")
        .next()
        .and_then(|s| s.rsplit(", ").next())
        .and_then(|n| n.trim().parse().ok())
        .unwrap_or_else(|| panic!("no output count in the log: {log}"));
    assert!(log.contains("2000 frames received, 0 skipped"), "{log}");
    let steady = sequences(s[steady].json());
    let stopped = sequences(s[stopped].json());
    // The steady subscriber has every output, in order, without a gap.
    assert_eq!(steady.len() as u64, outputs, "{log}");
    assert!(steady.windows(2).all(|w| w[1] == w[0] + 1));
    // The stopped one lost what outran its buffer during the 10 s (1 000 outputs at
    // 100 Hz against the buffer, less up to 36 for the stop's timing), and nothing
    // before or after.
    let lost = outputs - stopped.len() as u64;
    assert!(lost + 36 >= 1000 - buffer as u64, "lost {lost} of {outputs}");
    let gaps: Vec<(u64, u64)> = stopped
        .windows(2)
        .filter(|w| w[1] != w[0] + 1)
        .map(|w| (w[0], w[1]))
        .collect();
    assert_eq!(gaps.len(), 1, "{gaps:?}");
    assert_eq!(gaps[0].1 - gaps[0].0 - 1, lost);
}
