//! What the service takes in and what it says about it: an implausible hand load is
//! refused wherever it comes from, a second service on a served subject refuses to
//! start, and frames lost while the service was stopped are counted and logged.

mod common;

use std::time::Duration;

use common::procs::{ergostream, wait_exit, Prefix};
use common::scenario::Scenario;
use ergostream::ipc::{IpcSettings, StreamPublisher};
use ergostream_proto::{HandLoad, Topic};

#[test]
fn send_refuses_a_hand_load_of_1e30_kg() {
    let prefix = Prefix::new("trust_send");
    let out = ergostream(&prefix, &["send", "--subject", "3", "hand-load", "1e30"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("hand load 1e30 kg is not a mass from 0 to 500 kg"),
        "{err}"
    );
    let out = ergostream(&prefix, &["send", "--subject", "3", "hand-load", "12.5"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn the_service_refuses_an_implausible_hand_load_from_any_publisher() {
    let prefix = Prefix::new("trust_hand_load");
    let mut s = Scenario::run(&prefix, &["--subject-id", "3"]);
    // As a peer over Zenoh or any local process would publish it, past `send`'s check.
    let settings = IpcSettings::new(None, Some(&prefix.0)).unwrap();
    let node = settings.node("trust-hand-load").unwrap();
    let publisher = StreamPublisher::<HandLoad>::new(&node, Topic::HandLoad, 3).unwrap();
    for kg in [1e30, -5.0, f64::NAN, 10.0] {
        publisher
            .send(&HandLoad {
                timestamp_ns: 1,
                subject_id: 3,
                reserved: 0,
                kg,
            })
            .unwrap();
    }
    // The service reads hand loads as IMU frames arrive (they are stamped in sensor time).
    let frames = s.stand(3, 1, 100);
    s.wait_done(frames);
    s.wait_log("hand load refused", 2);
    let log = s.stop();
    assert!(
        log.contains("hand load refused: hand load 1e30 kg is not a mass from 0 to 500 kg"),
        "{log}"
    );
    assert!(log.contains("3 hand loads refused"), "{log}");
}

#[test]
fn a_second_service_on_a_served_subject_refuses_to_start_unless_allowed() {
    let prefix = Prefix::new("trust_second_run");
    let mut first = Scenario::run(&prefix, &["--subject-id", "8"]);
    let out = ergostream(&prefix, &["run", "--subject-id", "8"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("subject 8 is already served by another running service (1 publishers of its loads)"),
        "{err}"
    );
    // Another subject is free; the same subject with the flag runs and says so.
    let mut other = Scenario::run(&prefix, &["--subject-id", "9"]);
    let mut allowed = Scenario::run(&prefix, &["--subject-id", "8", "--allow-second-service"]);
    let log = allowed.stop();
    assert!(
        log.contains("subject 8 is already served by another running service"),
        "{log}"
    );
    assert!(log.contains("every load and alert comes out twice"), "{log}");
    other.stop();
    first.stop();
    // Once the first has stopped, the subject is free again.
    let mut again = Scenario::run(&prefix, &["--subject-id", "8"]);
    again.stop();
}

#[test]
fn frames_lost_while_the_service_was_stopped_are_counted_and_logged() {
    let prefix = Prefix::new("trust_sigstop");
    let mut s = Scenario::run(&prefix, &["--subject-id", "6"]);
    let source = s.start(&[
        "simulate",
        "--first-subject",
        "6",
        "--task",
        "stand",
        "--count",
        "1200",
    ]);
    s.wait_log("not calibrated yet", 0);
    let pid = s.service().proc.0.id() as libc::pid_t;
    // SAFETY: signals to our own child.
    unsafe { libc::kill(pid, libc::SIGSTOP) };
    std::thread::sleep(Duration::from_secs(5));
    unsafe { libc::kill(pid, libc::SIGCONT) };
    s.wait_done(source);
    let log = s.stop();
    assert!(log.contains("frames lost before this one"), "{log}");
    let summary = log
        .lines()
        .find(|l| l.starts_with("subject 6: ") && l.contains("frames received"))
        .unwrap_or_else(|| panic!("no summary in {log}"));
    let number_before = |what: &str| -> u64 {
        let head = &summary[..summary.find(what).unwrap()];
        head.split_whitespace().last().unwrap().parse().unwrap()
    };
    let (received, lost) = (number_before(" frames received"), number_before(" lost in"));
    eprintln!("{summary}");
    // 5 s at 100 Hz did not fit the subscriber's buffer: most of it is lost, and every
    // frame sent is either received or counted lost.
    assert!(lost > 300, "{summary}");
    assert!(received + lost >= 1190 && received + lost <= 1200, "{summary}");
}

#[test]
fn a_number_far_out_of_range_is_shown_in_scientific_notation() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("service.toml");
    std::fs::write(&config, "subjects = [1]\ncumulative_period_s = -1e308\n").unwrap();
    let prefix = Prefix::new("trust_sci");
    let mut run = common::procs::Proc(
        ergostream(&prefix, &["run", "--config"])
            .arg(&config)
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let status = wait_exit(&mut run, Duration::from_secs(20));
    assert!(!status.success());
    let mut err = String::new();
    std::io::Read::read_to_string(&mut run.0.stderr.take().unwrap(), &mut err).unwrap();
    assert!(
        err.contains("cumulative_period_s: -1e308: must be a positive number"),
        "{err}"
    );
    assert!(err.len() < 400, "{err}");
}

#[test]
fn a_second_publisher_of_a_gateway_subject_is_reported_and_refused() {
    let prefix = Prefix::new("trust_gateway_second");
    let mut s = Scenario::run(
        &prefix,
        &["--gateway", "g2", "--subject-id", "1", "--workers", "1"],
    );
    let real = s.start(&[
        "simulate",
        "--gateway",
        "g2",
        "--subjects",
        "1",
        "--task",
        "stand",
        "--count",
        "400",
    ]);
    s.wait_log("IMU source", 0);
    let rogue = s.start(&[
        "simulate",
        "--gateway",
        "g2",
        "--subjects",
        "1",
        "--task",
        "stand",
        "--count",
        "100",
    ]);
    s.wait_done(rogue);
    s.wait_done(real);
    let log = s.stop();
    assert_eq!(
        log.matches("second publisher on the IMU service").count(),
        1,
        "reported once: {log}"
    );
    let sources = log
        .lines()
        .find(|l| l.starts_with("subject 1: sources:"))
        .unwrap_or_else(|| panic!("{log}"));
    assert!(
        sources.contains("second publisher 1, its frames dropped 100"),
        "{sources}"
    );
}
