//! Sessions across processes: record a live run, replay it into a fresh service, get
//! the same loads. Its own test binary, so no other test competes for the CPU while
//! its subscribers keep up with the stream.

mod common;

use std::process::Stdio;
use std::time::Duration;

use common::procs::{collect, ergostream, wait_exit, Prefix, Proc};
use common::scenario::{Client, Scenario};
use ergostream_proto::LoadFrame;

/// `run` for subject 7 and a loads subscriber.
fn service(prefix: &Prefix) -> (Scenario<'_>, Client) {
    let mut s = Scenario::run(prefix, &["--subject-id", "7"]);
    let loads = s.subscribe(&["loads", "--subject", "7", "--format", "jsonl"]);
    (s, loads)
}

/// A device that is full: a clear error, no panic.
#[test]
fn recording_to_a_full_device_fails_clearly() {
    let prefix = Prefix::new("full");
    let out = ergostream(
        &prefix,
        &["record", "--subject", "7", "--out", "/dev/full", "--count", "1"],
    )
    .output()
    .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("/dev/full") && err.contains("No space left on device"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

/// record → replay → run gives the loads the live run gave, bit for bit.
#[test]
fn a_replayed_recording_gives_the_live_loads() {
    let prefix = Prefix::new("replay");
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("s.ergo");
    let (mut s, loads) = service(&prefix);
    s.client(&mut ergostream(
        &prefix,
        &["record", "--subject", "7", "--out", file.to_str().unwrap()],
    ));
    s.wait_ready();
    s.simulate(&[
        "--first-subject",
        "7",
        "--task",
        "squat-asymmetric-close",
        "--count",
        "650",
        "--speed",
        "1",
    ]);
    std::thread::sleep(Duration::from_millis(300));
    s.stop();
    let live: Vec<LoadFrame> = s[loads].json();
    assert!(live.len() > 350, "{} live outputs", live.len());

    let inspect = ergostream(&prefix, &["inspect", file.to_str().unwrap()])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&inspect.stdout);
    assert!(
        inspect.status.success() && text.contains("truth frames") && text.contains("load changes: 3"),
        "{text}"
    );

    let (mut s, loads) = service(&prefix);
    s.wait_ready();
    s.feed(&["replay", file.to_str().unwrap(), "--speed", "1"]);
    std::thread::sleep(Duration::from_millis(300));
    s.stop();
    let replayed: Vec<LoadFrame> = s[loads].json();
    // A subscriber starved of CPU may lose frames from its 64-frame buffer (it sees
    // the gap); the service's loads for every frame both runs delivered must agree.
    let by_seq: std::collections::HashMap<u64, &LoadFrame> = live.iter().map(|f| (f.sequence, f)).collect();
    let mut matched = 0;
    for b in &replayed {
        if let Some(a) = by_seq.get(&b.sequence) {
            assert_eq!(*a, b, "sequence {}", b.sequence);
            matched += 1;
        }
    }
    assert!(
        matched >= 500,
        "{matched} frames in both runs ({} live, {} replayed)",
        live.len(),
        replayed.len()
    );
}

/// `replay --fan-out 4`: each subject gets the session's sequence numbers and times,
/// and the content of the frame a quarter of the session further on per subject.
#[test]
fn a_fanned_out_replay_sends_each_subject_its_own_phase() {
    use ergostream::ipc::{IpcSettings, StreamSubscriber};
    use ergostream_proto::{ImuFrame, Topic};
    let prefix = Prefix::new("fanout");
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("s.ergo");
    let f = file.to_str().unwrap();
    let sim = [
        "simulate",
        "--task",
        "stoop-symmetric-far",
        "--count",
        "200",
        "--noise",
        "none",
        "--out",
        f,
    ];
    assert!(ergostream(&prefix, &sim).status().unwrap().success());
    let session = ergostream::ergo::reader::read(&file).unwrap();
    let settings = IpcSettings::new(None, Some(&prefix.0)).unwrap();
    let node = settings.node("fan-out-test").unwrap();
    let subscribers: Vec<_> = (0..4)
        .map(|j| StreamSubscriber::<ImuFrame>::new(&node, Topic::Imu, 20 + j).unwrap())
        .collect();
    let mut replay = Proc(
        ergostream(
            &prefix,
            &["replay", f, "--subject", "20", "--fan-out", "4", "--speed", "4"],
        )
        .stderr(Stdio::piped())
        .spawn()
        .unwrap(),
    );
    let log = collect(replay.0.stderr.take().unwrap());
    let mut received: Vec<Vec<ImuFrame>> = vec![Vec::new(); 4];
    let receive = |received: &mut Vec<Vec<ImuFrame>>| {
        for (j, sub) in subscribers.iter().enumerate() {
            while let Some(frame) = sub.receive().unwrap() {
                received[j].push(frame);
            }
        }
    };
    while replay.0.try_wait().unwrap().is_none() {
        receive(&mut received);
        std::thread::sleep(Duration::from_millis(1));
    }
    receive(&mut received);
    let status = wait_exit(&mut replay, Duration::from_secs(10));
    let err = log.lock().unwrap().join("\n");
    assert!(status.success(), "{err}");
    assert!(
        err.contains("replayed 800 frames") && err.contains("µs of CPU per subject-frame"),
        "{err}"
    );
    let n = session.frames.len();
    for (j, got) in received.iter().enumerate() {
        assert!(got.len() == n, "subject {}: {}", 20 + j, got.len());
        for g in got {
            let k = session
                .frames
                .iter()
                .position(|s| s.sequence == g.sequence)
                .unwrap();
            let source = &session.frames[(k + j * n / 4) % n];
            assert_eq!(g.subject_id, 20 + j as u32);
            assert_eq!(g.timestamp_ns, session.frames[k].timestamp_ns);
            assert_eq!(
                (g.samples, g.valid_mask),
                (source.samples, source.valid_mask),
                "subject {}",
                20 + j
            );
        }
    }
    // Out of range: refused before any service is opened.
    for bad in ["0", "1001"] {
        let out = ergostream(&prefix, &["replay", f, "--fan-out", bad])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains("--fan-out"), "{err}");
    }
}
