//! A suit on the MVN network stream feeds the live service: a simulated lift sent as
//! MVN tracker datagrams (type 23) at 100 Hz through `bridge mvn` into `run`, whose
//! L5/S1 loads are compared with `analyze --live` of the same motion.

mod common;

use std::net::UdpSocket;
use std::path::Path;
use std::time::{Duration, Instant};

use common::procs::{ergostream, sigterm, start_bridge, wait_exit, Prefix};
use common::scenario::Scenario;
use ergostream::ipc::{IpcSettings, StreamSubscriber};
use ergostream::model::mvn::{label_of, SEGMENTS};
use ergostream_proto::{ImuFrame, LoadFrame, SensorSite, Topic};

/// One sample as an MVN type-23 datagram (header of the MVN real-time network
/// streaming protocol, big-endian; 44-byte items: segment id, quaternion, free
/// acceleration, 12 bytes not read), or `None` when a mapped sensor is missing.
fn datagram(f: &ImuFrame, counter: u32, time_ms: u32) -> Option<Vec<u8>> {
    let mut items = Vec::new();
    for site in SensorSite::ALL {
        let Some(label) = label_of(site) else {
            continue; // t3: MVN has no such sensor
        };
        if f.valid_mask & (1 << site as u32) == 0 {
            return None;
        }
        let id = SEGMENTS.iter().position(|s| *s == label).unwrap() as i32 + 1;
        let s = &f.samples[site as usize];
        items.extend_from_slice(&id.to_be_bytes());
        for v in s.orientation_wxyz.iter().chain(&s.free_acc_world) {
            items.extend_from_slice(&v.to_be_bytes());
        }
        items.extend_from_slice(&[0; 12]);
    }
    let mut d = b"MXTP23".to_vec();
    d.extend_from_slice(&counter.to_be_bytes());
    d.push(0x80);
    d.push((items.len() / 44) as u8);
    d.extend_from_slice(&time_ms.to_be_bytes());
    d.extend_from_slice(&[0, 23, 0, 0, 0, 0]);
    d.extend_from_slice(&(items.len() as u16).to_be_bytes());
    d.extend_from_slice(&items);
    Some(d)
}

/// `analyze`'s L5/S1 extension moment by sequence number, N m.
fn extension_by_sequence(dir: &Path) -> std::collections::BTreeMap<u64, f64> {
    let text = std::fs::read_to_string(dir.join("loads.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let at = |name: &str| header.iter().position(|c| *c == name).unwrap();
    let (seq, ext) = (at("sequence"), at("l5s1_extension"));
    lines
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            (cells[seq].parse().unwrap(), cells[ext].parse().unwrap())
        })
        .collect()
}

#[test]
fn a_suit_on_the_mvn_stream_reaches_the_service_and_gives_its_loads() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim.ergo");
    let args = [
        "simulate",
        "--task",
        "stoop-symmetric-far",
        "--duration",
        "10",
        "--noise",
        "none",
        "--fast",
        "--out",
        sim.to_str().unwrap(),
    ];
    let prefix = Prefix::new("mvnlive");
    assert!(ergostream(&prefix, &args).status().unwrap().success());
    let session = ergostream::ergo::reader::read(&sim).unwrap();
    // The reference: the same frames without the hand-load records (the stream has
    // none), analysed with the live pipeline.
    let bare = dir.path().join("bare.ergo");
    common::write_motion_only(&session, &bare);
    let analysis = dir.path().join("analysis");
    let status = ergostream(
        &prefix,
        &[
            "analyze",
            bare.to_str().unwrap(),
            "--live",
            "--no-plot",
            "--out",
            analysis.to_str().unwrap(),
        ],
    )
    .status()
    .unwrap();
    assert!(status.success());
    let expected = extension_by_sequence(&analysis);

    let mut s = Scenario::run(&prefix, &["--subject-id", "1"]);
    let (mut bridge, _out, _log, addr) = start_bridge(&prefix, &["--subject", "1"]);
    let settings = IpcSettings::new(None, Some(&prefix.0)).unwrap();
    let node = settings.node("mvn-live-test").unwrap();
    let loads = StreamSubscriber::<LoadFrame>::new(&node, Topic::Loads, 1).unwrap();

    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let start = Instant::now();
    let mut received = Vec::new();
    for (k, f) in session.frames.iter().enumerate() {
        std::thread::sleep(
            (start + Duration::from_millis(10 * k as u64)).saturating_duration_since(Instant::now()),
        );
        if let Some(d) = datagram(f, 1000 + k as u32, 10 * k as u32) {
            socket.send_to(&d, addr).unwrap();
        }
        while let Some(l) = loads.receive().unwrap() {
            received.push(l);
        }
    }
    let until = Instant::now() + Duration::from_secs(2);
    while Instant::now() < until {
        while let Some(l) = loads.receive().unwrap() {
            received.push(l);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    sigterm(&bridge);
    assert!(wait_exit(&mut bridge, Duration::from_secs(20)).success());
    let log = s.stop();
    assert!(log.contains("calibrated from the N-pose"), "{log}");

    // Outputs from the calibration on: all but the still window and the filter's start.
    let n = session.frames.len();
    assert!(
        received.len() > n * 7 / 10,
        "{} loads for {n} frames; {log}",
        received.len()
    );
    for w in received.windows(2) {
        assert!(w[1].sequence > w[0].sequence);
    }
    // The stream's sequence counts from its first sample, the session's frame 0.
    let first = session.frames[0].sequence;
    let diffs: Vec<f64> = received
        .iter()
        .filter_map(|l| expected.get(&(l.sequence + first)).map(|e| l.named[0] - e))
        .collect();
    assert!(
        diffs.len() > received.len() * 9 / 10,
        "{} of {} matched",
        diffs.len(),
        received.len()
    );
    let max = diffs.iter().fold(0.0f64, |m, d| m.max(d.abs()));
    let rms = (diffs.iter().map(|d| d * d).sum::<f64>() / diffs.len() as f64).sqrt();
    let peak = expected.values().fold(f64::MIN, |m, v| m.max(*v));
    eprintln!(
        "{} loads; L5/S1 extension streamed vs analyze --live over {} frames: max {max:.2} N m, RMS {rms:.3} N m (peak {peak:.1} N m)",
        received.len(),
        diffs.len()
    );
    // The stream carries no T3 sensor and no rates (derived backward from the
    // orientations, half a period late), and the service stamps frames on arrival.
    assert!(max < 0.04 * peak && rms < 0.01 * peak, "max {max}, RMS {rms}");
}
