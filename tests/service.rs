//! The service as a separate process: simulator → `run` → subscribers, every frame
//! accounted for, a source that stops and comes back, clean shutdown on SIGTERM.

mod common;

use std::time::Duration;

use common::procs::{ergostream, wait_for, Prefix};
use common::scenario::{Loads, Scenario};
use ergostream_proto::LoadFrame;

/// `simulate` of subject 5 squatting, noise-free, for `frames` frames at twice real time.
fn squat(frames: &str) -> [&str; 10] {
    [
        "--first-subject",
        "5",
        "--task",
        "squat-symmetric-close",
        "--noise",
        "none",
        "--count",
        frames,
        "--speed",
        "2",
    ]
}

#[test]
fn simulator_service_subscriber_every_frame_accounted_for() {
    let prefix = Prefix::new("service");
    let mut s = Scenario::run(&prefix, &["--subject-id", "5"]);
    // 800 outputs: frames 100..600 of the first source (the first second calibrates),
    // all 300 of the second (calibration is kept).
    let loads = s.subscribe(&["loads", "--subject", "5", "--format", "jsonl", "--count", "800"]);
    let alerts = s.subscribe(&["alerts", "--subject", "5", "--format", "jsonl"]);
    s.wait_ready();
    s.simulate(&squat("600"));
    wait_for("the first source's outputs", Duration::from_secs(20), || {
        s[loads].out.lock().unwrap().len() >= 500
    });
    // A supervisor asks for a new calibration while no source runs; the next source
    // starts in the N-pose.
    let sent = s.start(&["send", "--subject", "5", "--linger", "2", "calibrate"]);
    // The source stops for longer than the loss timeout, then a new one starts.
    std::thread::sleep(Duration::from_millis(400));
    s.simulate(&squat("300"));
    s.wait_done(sent);
    s.wait_done(loads);

    let frames: Vec<LoadFrame> = s[loads].json();
    assert_eq!(frames.len(), 800);
    let sequences: Vec<u64> = frames.iter().map(|f| f.sequence).collect();
    let expected: Vec<u64> = (100..600).chain(0..300).collect();
    assert_eq!(sequences, expected, "every frame once, in order");
    assert!(frames
        .iter()
        .all(|f| f.subject_id == 5 && f.l5s1_compression_n.is_finite()));
    // The true 10 kg load reached the service over the hand-load topic.
    assert!(frames.iter().any(|f| f.hand_load_kg == 10.0));
    let peak = frames.iter().map(|f| f.named[0]).fold(f64::MIN, f64::max);
    assert!((200.0..260.0).contains(&peak), "peak extension {peak}");

    let log = s.stop();
    assert!(
        log.contains(
            "900 frames received, 0 skipped, 0 lost in 0 sequence gaps, 800 outputs, 2 calibrations"
        ),
        "{log}"
    );
    assert!(log.contains("warning L5/S1 compression above 3400 N"), "{log}");
    assert!(log.contains("calibration requested"), "{log}");
    let starts = s[alerts]
        .lines()
        .iter()
        .filter(|l| l.contains("\"phase\":1"))
        .count();
    assert!(starts >= 2, "alert starts seen by a subscriber: {starts}");
}

#[test]
fn a_bad_service_configuration_names_the_field() {
    let prefix = Prefix::new("badconfig");
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("service.toml");
    std::fs::write(
        &path,
        "filter = \"sg-gyro\"\n[limits]\ncompression_n = { warning = -3 }\n",
    )
    .unwrap();
    let out = ergostream(&prefix, &["run", "--config", path.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("service.toml") && err.contains("compression.warning"),
        "{err}"
    );
    std::fs::write(&path, "filtr = \"paper\"\n").unwrap();
    let out = ergostream(&prefix, &["run", "--config", path.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("service.toml") && err.contains("filtr"), "{err}");
}

#[test]
fn the_shipped_configuration_loads() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/ergostream.toml");
    let c = ergostream::service::ServiceConfig::load(&path).unwrap();
    assert_eq!(c.subjects, vec![1, 2]);
    assert_eq!(c.limits_for(1).compression_n.warning, Some(3400.0));
    assert_eq!(c.limits_for(2).compression_n.warning, Some(2700.0));
    assert_eq!(c.limits_for(2).extension_nm.critical, Some(220.0));
}

/// The service started inside the test process, as a library: a simulator process
/// feeds it, the test's shutdown future stops it, and its report counts every frame.
#[test]
fn the_service_runs_in_process_and_stops_on_request() {
    use std::sync::atomic::AtomicBool;
    use std::sync::Arc;

    let prefix = Prefix::new("inproc");
    let mut settings = ergostream::ipc::IpcSettings::new(None, Some(&prefix.0)).unwrap();
    settings.handle_signals = false;
    let model = Arc::new(ergostream::model::spec::BodySpec::default().build().unwrap());
    let config = ergostream::service::ServiceConfig {
        subjects: vec![5],
        ..Default::default()
    };
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    let (shutdown, stopped) = tokio::sync::oneshot::channel::<()>();
    let stop = Arc::new(AtomicBool::new(false));
    let service = runtime.spawn(ergostream::service::supervise(
        settings,
        model,
        config,
        stop.clone(),
        async move {
            let _ = stopped.await;
        },
    ));
    // The subject's IMU service exists once its task is subscribing.
    let imu = iceoryx2::prelude::ServiceName::new(&ergostream_proto::Topic::Imu.service_name(5)).unwrap();
    let ipc_config = ergostream::ipc::IpcSettings::new(None, Some(&prefix.0))
        .unwrap()
        .config;
    wait_for("the in-process service", Duration::from_secs(20), || {
        <iceoryx2::prelude::ipc::Service as iceoryx2::service::Service>::does_exist(
            &imu,
            &ipc_config,
            iceoryx2::prelude::MessagingPattern::PublishSubscribe,
        )
        .unwrap_or(false)
    });
    std::thread::sleep(Duration::from_millis(300));
    Scenario::new(&prefix).simulate(&squat("300"));
    std::thread::sleep(Duration::from_millis(300));
    shutdown.send(()).unwrap();
    let reports = runtime.block_on(service).unwrap().unwrap();
    assert_eq!(reports.len(), 1);
    let r = reports[0];
    assert_eq!((r.subject, r.received, r.rejected), (5, 300, 0));
    // The first second calibrates; every later frame gives an output.
    assert_eq!((r.calibrations, r.outputs), (1, 200));
}

/// Two simulators publishing one subject's IMU frames at once: the service says so,
/// naming both, stays with the source it had and drops the other's frames.
#[test]
fn two_publishers_on_one_subject_are_reported() {
    let prefix = Prefix::new("twopub");
    let mut s = Scenario::run(&prefix, &["--subject-id", "7"]);
    let loads = Loads::receive(&prefix, 7);
    let first = s.stand(7, 1, 1000);
    s.wait_log("calibrated from the N-pose", 0);
    let second = s.stand(7, 2, 200);
    let (first_pid, second_pid) = (s[first].proc.0.id(), s[second].proc.0.id());
    s.wait_done(second);
    let lost = s.log_count("IMU source lost");
    s.wait_done(first);
    s.wait_log("IMU source lost", lost);
    let frames = loads.finish();
    let log = s.stop();
    let backward: Vec<(u64, u64)> = frames
        .windows(2)
        .filter(|w| w[1].sequence <= w[0].sequence)
        .map(|w| (w[0].sequence, w[1].sequence))
        .collect();
    assert!(
        frames.len() > 500 && backward.is_empty(),
        "{} outputs of the first source only, in order: {backward:?}\n{log}",
        frames.len()
    );
    let warning = log
        .lines()
        .find(|l| l.contains("second publisher"))
        .unwrap_or_else(|| panic!("no warning: {log}"));
    assert!(
        warning.contains("subject 7:")
            && warning.contains(&format!("pid {first_pid}"))
            && warning.contains(&format!("pid {second_pid}")),
        "{warning}"
    );
    assert!(log.contains("sources: 1 started"), "{log}");
    assert!(log.contains("second publisher 1, its frames dropped"), "{log}");
}
