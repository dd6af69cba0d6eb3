//! A gateway: one replay fanning a session out as many subjects on a gateway's stream,
//! the service serving them from it with its worker pool, and a subscriber of the
//! gateway's loads, each its own process (the subscriber is this test), with their own
//! prefix.

mod common;

use std::collections::BTreeMap;
use std::process::Stdio;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use common::procs::{ergostream, wait_for, Lines, Prefix, Proc};
use common::scenario::Scenario;
use ergostream::ipc::{GatewaySubscriber, IpcSettings};
use ergostream_proto::{LoadFrame, Topic};

const SUBJECTS: u32 = 40;

fn count(log: &Lines, needle: &str) -> usize {
    log.lock().unwrap().iter().filter(|l| l.contains(needle)).count()
}

/// The subjects (`subject=N`) of the lines from line `from` on that contain `needle`.
fn subjects_from(log: &Lines, from: usize, needle: &str) -> std::collections::BTreeSet<u32> {
    log.lock().unwrap()[from..]
        .iter()
        .filter(|l| l.contains(needle))
        .filter_map(|l| l.split("subject=").nth(1)?.split(' ').next()?.parse().ok())
        .collect()
}

/// Every subject's loads per subject id: (sequence numbers in arrival order).
type Received = BTreeMap<u32, Vec<u64>>;

fn subscribe(prefix: &str, ready: &AtomicBool, stop: &AtomicBool) -> Received {
    let settings = IpcSettings::new(None, Some(prefix)).unwrap();
    let node = settings.node("gateway-test").unwrap();
    let sub = GatewaySubscriber::<LoadFrame>::new(&node, Topic::Loads, "floor-1").unwrap();
    ready.store(true, Ordering::Relaxed);
    let mut got = Received::new();
    while !stop.load(Ordering::Relaxed) {
        match sub.receive().unwrap() {
            Some(slice) => {
                for l in slice.values() {
                    got.entry(l.subject_id).or_default().push(l.sequence);
                }
            }
            None => std::thread::sleep(Duration::from_millis(2)),
        }
    }
    got
}

/// The simulator's paper tasks for `seconds`, noise-free, written to `dir`/s.ergo.
fn simulated_session(prefix: &Prefix, dir: &std::path::Path, seconds: &str) -> std::path::PathBuf {
    let session = dir.join("s.ergo");
    let made = ergostream(
        prefix,
        &[
            "simulate",
            "--task",
            "paper-tasks",
            "--duration",
            seconds,
            "--noise",
            "none",
            "--fast",
            "--out",
            session.to_str().unwrap(),
        ],
    )
    .stderr(Stdio::null())
    .status()
    .unwrap();
    assert!(made.success());
    session
}

/// `args` (with `--gateway no/slash`) fail, naming the bad name.
fn refuses_a_bad_gateway_name(prefix: &Prefix, args: &[&str]) {
    let bad = ergostream(prefix, args).output().unwrap();
    assert!(!bad.status.success());
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("--gateway `no/slash`: not a gateway name"),
        "{}",
        String::from_utf8_lossy(&bad.stderr)
    );
}

/// `replay` of `session` in a loop as `subjects` subjects (1 on) on gateway `gateway`.
fn fan_out(prefix: &Prefix, session: &str, subjects: &str, gateway: &str) -> Proc {
    Proc(
        ergostream(
            prefix,
            &[
                "replay",
                session,
                "--fan-out",
                subjects,
                "--subject",
                "1",
                "--gateway",
                gateway,
                "--loop",
            ],
        )
        .stderr(Stdio::null())
        .spawn()
        .unwrap(),
    )
}

#[test]
fn a_gateway_service_serves_every_subject_and_reports_a_killed_generator() {
    let prefix = Prefix::new("gateway");
    let dir = tempfile::tempdir().unwrap();
    let session = simulated_session(&prefix, dir.path(), "6");
    let s = session.to_str().unwrap();
    let config = dir.path().join("service.toml");
    let list: Vec<String> = (1..=SUBJECTS).map(|s| s.to_string()).collect();
    std::fs::write(
        &config,
        format!(
            "subjects = [{}]\ngateway = \"floor-1\"\nworkers = 2\n",
            list.join(", ")
        ),
    )
    .unwrap();
    let mut sc = Scenario::run(&prefix, &["--config", config.to_str().unwrap()]);
    let log = sc.service().err.clone();
    wait_for("the service's subjects", Duration::from_secs(30), || {
        count(&log, "waiting for a still N-pose to calibrate") == SUBJECTS as usize
    });
    assert_eq!(count(&log, "worker serving"), 2);

    let (ready, stop) = (Arc::new(AtomicBool::new(false)), Arc::new(AtomicBool::new(false)));
    let subscriber = {
        let (prefix, ready, stop) = (prefix.0.clone(), ready.clone(), stop.clone());
        std::thread::spawn(move || subscribe(&prefix, &ready, &stop))
    };
    wait_for("the subscriber", Duration::from_secs(10), || {
        ready.load(Ordering::Relaxed)
    });
    // One subject more than the service serves: its frames are reported, not served.
    let fan = (SUBJECTS + 1).to_string();
    let mut replay = fan_out(&prefix, s, &fan, "floor-1");
    // Each subject starts at another point of the session and calibrates at its still
    // N-pose, at the latest one pass (6 s) later.
    wait_for("every subject calibrated", Duration::from_secs(60), || {
        subjects_from(&log, 0, "calibrated from the N-pose").len() == SUBJECTS as usize
    });
    std::thread::sleep(Duration::from_secs(1));
    replay.0.kill().unwrap(); // SIGKILL: no chance to clean up
    replay.0.wait().unwrap();
    let killed = log.lock().unwrap().len();
    // Each subject reports its dead source (and its loss first when the 250 ms pass
    // before the next sweep for dead nodes).
    wait_for("every subject's dead source", Duration::from_secs(20), || {
        subjects_from(&log, killed, "IMU source died").len() == SUBJECTS as usize
    });
    assert_eq!(count(&log, "frames for a subject this service does not serve"), 1);
    assert_eq!(count(&log, "subject=41"), 1);
    stop.store(true, Ordering::Relaxed);
    let got = subscriber.join().unwrap();
    sc.stop();

    assert_eq!(
        got.len(),
        SUBJECTS as usize,
        "loads of every served subject, no other"
    );
    for (subject, sequences) in &got {
        assert!((1..=SUBJECTS).contains(subject));
        assert!(
            sequences.len() > 50,
            "subject {subject}: {} loads",
            sequences.len()
        );
        // In order, none twice (none lost on the way: the counts below); a stall of the
        // service past 250 ms restarts the subject's filters, so the outputs may skip.
        for w in sequences.windows(2) {
            assert!(
                w[1] > w[0],
                "subject {subject}: loads of frame {} after {}",
                w[1],
                w[0]
            );
        }
    }
    let log = log.lock().unwrap().join("\n");
    for subject in 1..=SUBJECTS {
        let line = log
            .lines()
            .find(|l| l.starts_with(&format!("subject {subject}: ")) && l.contains("frames received"))
            .unwrap_or_else(|| panic!("subject {subject}'s report: {log}"));
        assert!(line.contains(" 0 skipped"), "{line}");
        let outputs: u64 = line
            .split(" outputs")
            .next()
            .and_then(|b| b.rsplit(' ').next())
            .and_then(|n| n.parse().ok())
            .unwrap();
        assert_eq!(outputs, got[&subject].len() as u64, "{line}");
    }
}

#[test]
fn simulated_suits_and_calibration_requests_reach_their_subjects_through_the_gateway() {
    let prefix = Prefix::new("gwsend");
    let mut sc = Scenario::run(
        &prefix,
        &["--subject-id", "7", "--subject-id", "8", "--gateway", "g"],
    );
    let log = sc.service().err.clone();
    wait_for("the service", Duration::from_secs(30), || {
        count(&log, "worker serving") == 2
    });
    let sent = ergostream(
        &prefix,
        &["send", "--subject", "8", "--gateway", "g", "calibrate"],
    )
    .stderr(Stdio::null())
    .status()
    .unwrap();
    assert!(sent.success());
    refuses_a_bad_gateway_name(&prefix, &["send", "--gateway", "no/slash", "calibrate"]);
    wait_for("the request", Duration::from_secs(10), || {
        log.lock()
            .unwrap()
            .iter()
            .any(|l| l.contains("calibration requested") && l.contains("subject=8"))
    });
    assert!(!log
        .lock()
        .unwrap()
        .iter()
        .any(|l| l.contains("calibration requested") && l.contains("subject=7")));
    // The simulator's suits on the gateway: both subjects calibrate.
    let sim = ergostream(
        &prefix,
        &[
            "simulate",
            "--subjects",
            "2",
            "--first-subject",
            "7",
            "--count",
            "400",
            "--speed",
            "4",
            "--noise",
            "none",
            "--gateway",
            "g",
        ],
    )
    .output()
    .unwrap();
    assert!(sim.status.success(), "{}", String::from_utf8_lossy(&sim.stderr));
    assert!(
        String::from_utf8_lossy(&sim.stderr).contains("of them sending"),
        "{}",
        String::from_utf8_lossy(&sim.stderr)
    );
    wait_for("both subjects calibrated", Duration::from_secs(20), || {
        subjects_from(&log, 0, "calibrated from the N-pose").len() == 2
    });
    let log = sc.stop();
    for subject in [7, 8] {
        let line = log
            .lines()
            .find(|l| l.starts_with(&format!("subject {subject}: ")) && l.contains("frames received"))
            .unwrap_or_else(|| panic!("subject {subject}'s report: {log}"));
        assert!(line.contains("400 frames received, 0 skipped"), "{line}");
    }
}

#[test]
fn subscribe_reads_one_subject_of_a_gateway_and_reports_its_source_lost_and_died() {
    let prefix = Prefix::new("gwsub");
    let dir = tempfile::tempdir().unwrap();
    let session = simulated_session(&prefix, dir.path(), "3");
    let s = session.to_str().unwrap();
    refuses_a_bad_gateway_name(&prefix, &["subscribe", "imu", "--gateway", "no/slash"]);
    let mut sc = Scenario::new(&prefix);
    let sub = sc.subscribe(&["imu", "--gateway", "g", "--subject", "2", "--format", "jsonl"]);
    let (out, err) = (sc[sub].out.clone(), sc[sub].err.clone());
    wait_for("the subscriber", Duration::from_secs(20), || {
        count(&err, "subscribed, waiting for frames on gateway `g`") == 1
    });
    let mut replay = fan_out(&prefix, s, "3", "g");
    wait_for("200 frames of subject 2", Duration::from_secs(30), || {
        out.lock().unwrap().len() >= 200
    });
    replay.0.kill().unwrap(); // SIGKILL: the subscriber finds the dead node itself
    replay.0.wait().unwrap();
    wait_for("source lost and died", Duration::from_secs(20), || {
        count(&err, "source died (publisher process gone)") == 1
    });
    sc[sub].stop();
    let err = err.lock().unwrap().join("\n");
    let (live, lost) = (
        err.find("imu source live").expect(&err),
        err.find("imu source lost").expect(&err),
    );
    assert!(
        live < lost && lost < err.find("imu source died").unwrap(),
        "{err}"
    );
    let frames: Vec<serde_json::Value> = out
        .lock()
        .unwrap()
        .iter()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(
        frames.iter().all(|f| f["subject_id"] == 2),
        "only subject 2's frames"
    );
    let seq: Vec<u64> = frames.iter().map(|f| f["sequence"].as_u64().unwrap()).collect();
    assert!(
        seq.windows(2).all(|w| w[1] == w[0] + 1),
        "in order, none lost: {seq:?}"
    );
    assert!(err.contains(&format!("{} frames received", seq.len())), "{err}");
}
