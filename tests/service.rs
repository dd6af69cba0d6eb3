//! The service as a separate process: simulator → `run` → subscribers, every frame
//! accounted for, a source that stops and comes back, clean shutdown on SIGTERM.

mod common;

use std::process::Stdio;
use std::time::Duration;

use common::procs::{
    ergostream, sigterm, spawn_collecting, start_service, subscribed, wait_exit, wait_for, Prefix, Proc,
};
use ergostream_proto::LoadFrame;

fn simulate(prefix: &Prefix, frames: u32) -> Proc {
    let frames = frames.to_string();
    let args = [
        "simulate",
        "--first-subject",
        "5",
        "--task",
        "squat-symmetric-close",
        "--noise",
        "none",
        "--count",
        &frames,
        "--speed",
        "4",
    ];
    Proc(ergostream(prefix, &args).stderr(Stdio::null()).spawn().unwrap())
}

#[test]
fn simulator_service_subscriber_every_frame_accounted_for() {
    let prefix = Prefix::new("service");
    let (mut run, run_log) = start_service(&prefix, 5);
    // 800 outputs: frames 100..600 of the first source (the first second calibrates),
    // all 300 of the second (calibration is kept).
    let (mut loads, loads_out, loads_err) = spawn_collecting(&mut ergostream(
        &prefix,
        &[
            "subscribe",
            "loads",
            "--subject",
            "5",
            "--format",
            "jsonl",
            "--count",
            "800",
        ],
    ));
    let (mut alerts, alerts_out, alerts_err) = spawn_collecting(&mut ergostream(
        &prefix,
        &["subscribe", "alerts", "--subject", "5", "--format", "jsonl"],
    ));
    wait_for("subscribers", Duration::from_secs(20), || {
        subscribed(&loads_err) && subscribed(&alerts_err)
    });

    let mut first = simulate(&prefix, 600);
    assert!(wait_exit(&mut first, Duration::from_secs(30)).success());
    wait_for("the first source's outputs", Duration::from_secs(20), || {
        loads_out.lock().unwrap().len() >= 500
    });
    // A supervisor asks for a new calibration while no source runs; the next source
    // starts in the N-pose.
    let mut sent = Proc(
        ergostream(&prefix, &["send", "--subject", "5", "--linger", "2", "calibrate"])
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    // The source stops for longer than the loss timeout, then a new one starts.
    std::thread::sleep(Duration::from_millis(400));
    let mut second = simulate(&prefix, 300);
    assert!(wait_exit(&mut second, Duration::from_secs(30)).success());
    assert!(wait_exit(&mut sent, Duration::from_secs(10)).success());
    assert!(wait_exit(&mut loads, Duration::from_secs(20)).success());

    let frames: Vec<LoadFrame> = loads_out
        .lock()
        .unwrap()
        .iter()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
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

    sigterm(&run);
    assert!(wait_exit(&mut run, Duration::from_secs(10)).success());
    let log = run_log.lock().unwrap().join("\n");
    assert!(
        log.contains("900 frames received, 0 skipped, 800 outputs, 2 calibrations"),
        "{log}"
    );
    assert!(log.contains("warning L5/S1 compression above 3400 N"), "{log}");
    assert!(log.contains("calibration requested"), "{log}");
    let starts = alerts_out
        .lock()
        .unwrap()
        .iter()
        .filter(|l| l.contains("\"phase\":1"))
        .count();
    assert!(starts >= 2, "alert starts seen by a subscriber: {starts}");
    sigterm(&alerts);
    assert!(wait_exit(&mut alerts, Duration::from_secs(10)).success());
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

/// A Python process reads the service's loads from proto/README.md's layout and sees
/// what a Rust subscriber sees.
#[test]
fn a_python_client_reads_the_loads() {
    let prefix = Prefix::new("pyloads");
    let (mut run, _run_log) = start_service(&prefix, 5);
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/python/subscribe_loads.py");
    let (mut py, py_out, py_err) = spawn_collecting(common::python::python().arg(&script).args([
        "--subject",
        "5",
        "--count",
        "200",
        "--prefix",
        &prefix.0,
    ]));
    let (mut rust, rust_out, rust_err) = spawn_collecting(&mut ergostream(
        &prefix,
        &[
            "subscribe",
            "loads",
            "--subject",
            "5",
            "--format",
            "jsonl",
            "--count",
            "200",
        ],
    ));
    wait_for("both subscribers", Duration::from_secs(20), || {
        subscribed(&py_err) && subscribed(&rust_err)
    });
    let mut sim = simulate(&prefix, 320);
    assert!(wait_exit(&mut sim, Duration::from_secs(30)).success());
    assert!(
        wait_exit(&mut py, Duration::from_secs(10)).success(),
        "{:?}",
        py_err.lock().unwrap()
    );
    assert!(wait_exit(&mut rust, Duration::from_secs(10)).success());
    sigterm(&run);
    assert!(wait_exit(&mut run, Duration::from_secs(10)).success());
    std::thread::sleep(Duration::from_millis(100));
    let rust: Vec<LoadFrame> = rust_out
        .lock()
        .unwrap()
        .iter()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let py_lines = py_out.lock().unwrap().clone();
    assert_eq!(py_lines.len(), 200);
    assert_eq!(rust.len(), 200);
    for (line, f) in py_lines.iter().zip(&rust) {
        let v: Vec<f64> = line.split_whitespace().map(|x| x.parse().unwrap()).collect();
        assert_eq!(v[0] as u64, f.sequence);
        assert_eq!(v[1] as u64, f.estimate_time_ns);
        assert!((v[3] - f.named[0]).abs() < 1e-5 && (v[6] - f.l5s1_compression_n).abs() < 1e-2);
    }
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
    let mut sim = simulate(&prefix, 300);
    assert!(wait_exit(&mut sim, Duration::from_secs(30)).success());
    std::thread::sleep(Duration::from_millis(300));
    shutdown.send(()).unwrap();
    let reports = runtime.block_on(service).unwrap().unwrap();
    assert_eq!(reports.len(), 1);
    let r = reports[0];
    assert_eq!((r.subject, r.received, r.rejected), (5, 300, 0));
    // The first second calibrates; every later frame gives an output.
    assert_eq!((r.calibrations, r.outputs), (1, 200));
}
