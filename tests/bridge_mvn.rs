//! `ergostream bridge mvn`: a sender written from the MVN real-time network streaming
//! protocol specification streams over loopback, with datagrams dropped, duplicated,
//! reordered and garbage inserted; a subscriber receives the frames. Also the
//! reassembly without IPC (68-byte tracker items, restarts, no allocation).

mod common;

use std::collections::BTreeMap;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use common::procs::{sigterm, start_bridge, wait_exit, wait_for, Lines, Prefix, Proc};
use ergostream::bridge::mvn::{Bridge, DataChoice, Subjects};
use ergostream::ipc::{IpcSettings, StreamSubscriber};
use ergostream::model::mvn::site_of_segment;
use ergostream_proto::{status, ImuFrame, Topic};
use rand::seq::SliceRandom;
use rand::Rng;

#[global_allocator]
static GLOBAL: common::alloc::Counting = common::alloc::Counting;

/// The segments MVN's 17 trackers sit on (pelvis, T8, head, shoulders, arms, legs).
const TRACKER_SEGMENTS: [i32; 17] = [1, 5, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 20, 21, 22];
/// Sample period of the simulated suit (time codes), ms.
const PERIOD_MS: u32 = 10;

/// What the sender streams.
#[derive(Clone, Copy)]
struct Stream {
    /// 23 (trackers) or 2 (segments).
    message_type: u8,
    /// Bytes per item: 32 for type 02; 44 or 68 for type 23.
    item_size: usize,
    character: u8,
    /// Sample counter of the first sample.
    first_counter: u32,
}

impl Stream {
    fn segments(&self) -> Vec<i32> {
        if self.message_type == 23 {
            TRACKER_SEGMENTS.to_vec()
        } else {
            (1..=23).collect()
        }
    }

    /// Orientation of `segment` in sample `k`: a turn about a fixed axis per segment
    /// at a constant rate, so rates derived from it are known.
    fn orientation(&self, k: u64, segment: i32) -> [f32; 4] {
        let rate = 0.5 + 0.1 * f64::from(segment); // rad/s
        let angle = rate * k as f64 * f64::from(PERIOD_MS) * 1e-3 + f64::from(self.character);
        let axis = nalgebra::Vector3::new(1.0, f64::from(segment), 2.0).normalize();
        let q = nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle);
        [q.w as f32, q.i as f32, q.j as f32, q.k as f32]
    }

    fn free_acc(&self, k: u64, segment: i32) -> [f32; 3] {
        [segment as f32, (k % 7) as f32, -1.5]
    }

    /// Sample `k`'s datagrams: the items split in two (the first ten, then the rest).
    fn datagrams(&self, k: u64) -> Vec<Vec<u8>> {
        let segments = self.segments();
        let parts = [&segments[..10], &segments[10..]];
        parts
            .iter()
            .enumerate()
            .map(|(i, items)| {
                let mut d = self.header(k, i as u8 | if i == 1 { 0x80 } else { 0 }, items.len());
                for &s in *items {
                    let start = d.len();
                    d.extend_from_slice(&s.to_be_bytes());
                    let q = self.orientation(k, s);
                    let values: Vec<f32> = if self.message_type == 23 {
                        q.iter().chain(&self.free_acc(k, s)).copied().collect()
                    } else {
                        [10.0, 20.0, 100.0].iter().chain(&q).copied().collect()
                    };
                    for v in values {
                        d.extend_from_slice(&v.to_be_bytes());
                    }
                    // Further fields of a tracker item, not read.
                    d.resize(start + self.item_size, 0x5A);
                }
                d
            })
            .collect()
    }

    fn header(&self, k: u64, datagram: u8, items: usize) -> Vec<u8> {
        let mut h = Vec::with_capacity(24 + items * self.item_size);
        h.extend_from_slice(b"MXTP");
        h.extend_from_slice(format!("{:02}", self.message_type).as_bytes());
        h.extend_from_slice(&self.first_counter.wrapping_add(k as u32).to_be_bytes());
        h.push(datagram);
        h.push(items as u8);
        h.extend_from_slice(&(1000 + k as u32 * PERIOD_MS).to_be_bytes());
        h.extend_from_slice(&[self.character, 23, 0, 0, 0, 0]);
        h.extend_from_slice(&((items * self.item_size) as u16).to_be_bytes());
        h
    }

    /// Checks a received frame against sample `sequence` as sent.
    fn check(&self, f: &ImuFrame) {
        let k = f.sequence;
        let mut sites = 0u32;
        for s in self.segments() {
            let Some(site) = site_of_segment(s) else { continue };
            let i = site as usize;
            sites |= 1 << i;
            let got = f.samples[i];
            let want = self.orientation(k, s);
            for c in 0..4 {
                assert!(
                    (got.orientation_wxyz[c] - want[c]).abs() <= 1e-6,
                    "sample {k} segment {s}: {:?} sent {want:?}",
                    got.orientation_wxyz
                );
            }
            assert_ne!(got.status & status::GYRO_DERIVED, 0);
            if self.message_type == 23 {
                assert_eq!(got.free_acc_world, self.free_acc(k, s), "sample {k} segment {s}");
                assert_eq!(got.status & status::NO_FREE_ACC, 0);
            } else {
                assert_eq!(got.free_acc_world, [0.0; 3]);
                assert_ne!(got.status & status::NO_FREE_ACC, 0);
            }
        }
        assert_eq!(f.valid_mask, sites, "sample {k}: sites");
    }
}

/// What the sender did, in the bridge's terms.
#[derive(Debug, Default, Clone)]
struct Sent {
    datagrams: u64,
    garbage: BTreeMap<&'static str, u64>,
    duplicates: u64,
    swaps: u64,
    /// Samples with a datagram dropped.
    lost: Vec<u64>,
    dropped_datagrams: u64,
    /// When each sample's completing datagram went out.
    sent_at: Vec<Option<Instant>>,
    /// Samples within the reorder window after an event (their latency includes it).
    disturbed: Vec<bool>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Event {
    None,
    Drop,
    DropBoth,
    Duplicate,
    SwapWithin,
    SwapAcross,
    Garbage(usize),
}

/// Garbage kinds the sender inserts (reason as the bridge names it, datagram).
fn garbage(kind: usize, s: &Stream, k: u64) -> (&'static str, Vec<u8>) {
    let mut good = s.datagrams(k).remove(0);
    match kind % 9 {
        0 => ("too_short", good[..13].to_vec()),
        1 => {
            good[..4].copy_from_slice(b"MXTQ");
            ("bad_magic", good)
        }
        2 => {
            good[4..6].copy_from_slice(b"2x");
            ("bad_type", good)
        }
        3 => {
            good.truncate(good.len() - 3);
            ("payload_size", good)
        }
        4 => {
            // 10 items declared in a payload that 10 does not divide.
            let size = 9 * s.item_size as u16 + 3;
            good.truncate(24 + usize::from(size));
            good[22..24].copy_from_slice(&size.to_be_bytes());
            ("item_size", good)
        }
        5 => {
            good[24 + s.item_size..28 + s.item_size].copy_from_slice(&99i32.to_be_bytes());
            ("bad_segment_id", good)
        }
        6 => {
            good[28..32].copy_from_slice(&f32::NAN.to_be_bytes());
            ("non_finite", good)
        }
        7 => {
            for c in 0..4 {
                good[28 + 4 * c..32 + 4 * c].copy_from_slice(&0.6f32.to_be_bytes());
            }
            ("non_unit_quaternion", good)
        }
        _ => {
            let first = good[24..28].to_vec();
            good[24 + s.item_size..28 + s.item_size].copy_from_slice(&first);
            ("segment_twice", good)
        }
    }
}

/// Which event each sample gets: `per_kind` of each, on distinct samples at least 7
/// apart, none in the first or last 100 samples.
fn plan(samples: u64, per_kind: usize, seed: u64) -> Vec<Event> {
    let mut rng = common::rng(seed);
    let mut kinds = Vec::new();
    for i in 0..per_kind {
        kinds.push(if i % 10 == 0 { Event::DropBoth } else { Event::Drop });
        kinds.push(Event::Duplicate);
        kinds.push(if i % 2 == 0 {
            Event::SwapWithin
        } else {
            Event::SwapAcross
        });
        kinds.push(Event::Garbage(i));
    }
    kinds.shuffle(&mut rng);
    let mut events = vec![Event::None; samples as usize];
    let block = (samples as usize - 200) / kinds.len();
    assert!(block >= 8, "too many events for {samples} samples");
    for (b, kind) in kinds.into_iter().enumerate() {
        let k = 100 + b * block + rng.gen_range(0..block - 7);
        events[k] = kind;
    }
    events
}

/// Sends `samples` samples of `stream` to `to`, with `events`, at most `rate_hz`
/// samples per second and at most 32 samples ahead of what the subscriber received
/// (`received`: highest sequence + 1), so its buffer cannot overflow.
fn send(
    socket: &UdpSocket,
    to: SocketAddr,
    stream: &Stream,
    samples: u64,
    events: &[Event],
    rate_hz: f64,
    received: &AtomicU64,
) -> Sent {
    let mut sent = Sent {
        sent_at: vec![None; samples as usize],
        disturbed: vec![false; samples as usize],
        ..Sent::default()
    };
    let out = |d: &[u8], sent: &mut Sent| {
        socket.send_to(d, to).unwrap();
        sent.datagrams += 1;
    };
    let start = Instant::now();
    let mut k = 0u64;
    while k < samples {
        let deadline = start + Duration::from_secs_f64(k as f64 / rate_hz);
        std::thread::sleep(deadline.saturating_duration_since(Instant::now()));
        let waiting = Instant::now();
        while k > received.load(Ordering::Relaxed) + 32 {
            assert!(
                waiting.elapsed() < Duration::from_secs(10),
                "subscriber stuck before sample {k}"
            );
            std::thread::sleep(Duration::from_micros(200));
        }
        let ev = events[k as usize];
        if ev != Event::None {
            for j in k..(k + 6).min(samples) {
                sent.disturbed[j as usize] = true;
            }
        }
        let mut d = stream.datagrams(k);
        match ev {
            Event::None => {
                for x in &d {
                    out(x, &mut sent);
                }
                sent.sent_at[k as usize] = Some(Instant::now());
            }
            Event::Drop => {
                let keep = d.remove(usize::from(k.is_multiple_of(2)));
                out(&keep, &mut sent);
                sent.lost.push(k);
                sent.dropped_datagrams += 1;
            }
            Event::DropBoth => {
                sent.lost.push(k);
                sent.dropped_datagrams += 2;
            }
            Event::Duplicate => {
                let j = (k % 2) as usize;
                for (i, x) in d.iter().enumerate() {
                    out(x, &mut sent);
                    if i == j {
                        out(x, &mut sent);
                        sent.duplicates += 1;
                    }
                }
                sent.sent_at[k as usize] = Some(Instant::now());
            }
            Event::SwapWithin => {
                out(&d[1], &mut sent);
                out(&d[0], &mut sent);
                sent.sent_at[k as usize] = Some(Instant::now());
                sent.swaps += 1;
            }
            Event::SwapAcross => {
                // k.0, (k+1).0, k.1, (k+1).1
                let n = stream.datagrams(k + 1);
                out(&d[0], &mut sent);
                out(&n[0], &mut sent);
                out(&d[1], &mut sent);
                sent.sent_at[k as usize] = Some(Instant::now());
                out(&n[1], &mut sent);
                sent.sent_at[k as usize + 1] = Some(Instant::now());
                sent.swaps += 1;
                k += 2;
                continue;
            }
            Event::Garbage(kind) => {
                let (reason, g) = garbage(kind, stream, k);
                out(&g, &mut sent);
                *sent.garbage.entry(reason).or_default() += 1;
                for x in &d {
                    out(x, &mut sent);
                }
                sent.sent_at[k as usize] = Some(Instant::now());
            }
        }
        k += 1;
    }
    sent
}

/// Frames received by a subscriber thread of one subject.
struct Receiver {
    stop: Arc<AtomicBool>,
    /// Highest sequence + 1 received.
    received: Arc<AtomicU64>,
    thread: std::thread::JoinHandle<Vec<(ImuFrame, Instant)>>,
}

fn subscribe(prefix: &Prefix, subject: u32) -> Receiver {
    let stop = Arc::new(AtomicBool::new(false));
    let received = Arc::new(AtomicU64::new(0));
    let ready = Arc::new(AtomicBool::new(false));
    let (s, r, rd, p) = (stop.clone(), received.clone(), ready.clone(), prefix.0.clone());
    let thread = std::thread::spawn(move || {
        let settings = IpcSettings::new(None, Some(&p)).unwrap();
        let node = settings.node(&format!("mvn-test-sub-{subject}")).unwrap();
        let sub = StreamSubscriber::<ImuFrame>::new(&node, Topic::Imu, subject).unwrap();
        rd.store(true, Ordering::Relaxed);
        let mut frames = Vec::with_capacity(10_000);
        while !s.load(Ordering::Relaxed) {
            let _ = sub.listener.timed_wait(|_| {}, Duration::from_millis(20));
            while let Some(f) = sub.receive().unwrap() {
                frames.push((f, Instant::now()));
                r.fetch_max(f.sequence + 1, Ordering::Relaxed);
            }
        }
        frames
    });
    wait_for("the subscriber", Duration::from_secs(20), || {
        ready.load(Ordering::Relaxed)
    });
    Receiver {
        stop,
        received,
        thread,
    }
}

impl Receiver {
    fn finish(self) -> Vec<(ImuFrame, Instant)> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.join().unwrap()
    }
}

/// Stops the bridge with SIGTERM and returns its JSON summary.
fn stop_bridge(mut p: Proc, out: &Lines, err: &Lines) -> serde_json::Value {
    sigterm(&p);
    let status = wait_exit(&mut p, Duration::from_secs(20));
    assert!(status.success(), "bridge: {status}; {:?}", err.lock().unwrap());
    let lines = out.lock().unwrap();
    let line = lines
        .last()
        .unwrap_or_else(|| panic!("no summary; log {:?}", err.lock().unwrap()));
    serde_json::from_str(line).unwrap()
}

fn sender() -> UdpSocket {
    UdpSocket::bind("127.0.0.1:0").unwrap()
}

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

#[test]
fn ten_thousand_samples_with_loss_duplicates_reordering_and_garbage() {
    let prefix = Prefix::new("mvn10k");
    let samples = 10_000u64;
    // Two datagrams a sample: 1 % of 20 000 datagrams is 200 of each kind of event.
    let events = plan(samples, 200, 7);
    let stream = Stream {
        message_type: 23,
        item_size: 44,
        character: 0,
        // The sample counter wraps past u32::MAX during the run.
        first_counter: u32::MAX - 4000,
    };
    let rx = subscribe(&prefix, 5);
    let (bridge, out, err, addr) = start_bridge(&prefix, &["--subject", "5"]);
    let socket = sender();
    let sent = send(&socket, addr, &stream, samples, &events, 1000.0, &rx.received);
    wait_for("the last sample", Duration::from_secs(20), || {
        rx.received.load(Ordering::Relaxed) >= samples
    });
    let summary = stop_bridge(bridge, &out, &err);
    let frames = rx.finish();

    // Every sample whose datagrams all arrived, in order, as sent.
    let expected: Vec<u64> = (0..samples).filter(|k| !sent.lost.contains(k)).collect();
    let got: Vec<u64> = frames.iter().map(|(f, _)| f.sequence).collect();
    assert_eq!(got.len(), expected.len(), "frames received");
    assert_eq!(got, expected);
    for (f, _) in &frames {
        assert_eq!(f.subject_id, 5);
        stream.check(f);
    }

    // The bridge counted what the sender did.
    let n = |k: &str| summary[k].as_u64().unwrap_or_else(|| panic!("{k} in {summary}"));
    assert_eq!(n("datagrams"), sent.datagrams);
    assert_eq!(n("garbage"), sent.garbage.values().sum::<u64>());
    for (reason, count) in &sent.garbage {
        assert_eq!(
            summary["garbage_by_reason"][reason].as_u64(),
            Some(*count),
            "{reason}"
        );
    }
    assert_eq!(n("duplicates"), sent.duplicates);
    assert_eq!(n("out_of_order"), sent.swaps);
    assert_eq!(n("samples_lost"), sent.lost.len() as u64);
    assert_eq!(n("datagrams_lost"), sent.dropped_datagrams);
    assert_eq!(n("samples_published"), expected.len() as u64);
    for k in [
        "late",
        "counter_jumps",
        "restarts",
        "ignored_types",
        "unmapped",
        "publish_errors",
    ] {
        assert_eq!(n(k), 0, "{k}");
    }
    assert_eq!(sent.duplicates, 200);
    assert_eq!(sent.swaps, 200);
    assert_eq!(sent.lost.len(), 200);
    assert_eq!(sent.garbage.values().sum::<u64>(), 200);

    // Latency: completing datagram sent → frame received, both here.
    let mut undisturbed = Vec::new();
    let mut all = Vec::new();
    for (f, at) in &frames {
        if let Some(t) = sent.sent_at[f.sequence as usize] {
            let d = at.saturating_duration_since(t);
            all.push(d);
            if !sent.disturbed[f.sequence as usize] {
                undisturbed.push(d);
            }
        }
    }
    for (name, v) in [("in order", &mut undisturbed), ("all", &mut all)] {
        v.sort();
        eprintln!(
            "MVN datagram -> ImuFrame received ({name}, {} samples): p50 {:?}, p99 {:?}, max {:?}",
            v.len(),
            percentile(v, 0.5),
            percentile(v, 0.99),
            v.last().unwrap()
        );
    }
}

#[test]
fn segment_orientations_stand_for_sensors_with_derived_rates() {
    let prefix = Prefix::new("mvn02");
    let stream = Stream {
        message_type: 2,
        item_size: 32,
        character: 0,
        first_counter: 100,
    };
    let samples = 300;
    let rx = subscribe(&prefix, 1);
    let (bridge, out, err, addr) = start_bridge(&prefix, &[]);
    let sent = send(
        &sender(),
        addr,
        &stream,
        samples,
        &vec![Event::None; samples as usize],
        500.0,
        &rx.received,
    );
    wait_for("the last sample", Duration::from_secs(20), || {
        rx.received.load(Ordering::Relaxed) >= samples
    });
    let summary = stop_bridge(bridge, &out, &err);
    let frames = rx.finish();
    assert_eq!(frames.len() as u64, samples);
    for (i, (f, _)) in frames.iter().enumerate() {
        assert_eq!(f.sequence, i as u64);
        stream.check(f);
        // Constant rate about a fixed axis: the derived rate is that rate (sensor frame
        // = world frame along the axis); zero on the first sample.
        for s in 1..=23 {
            let Some(site) = site_of_segment(s) else { continue };
            let w = f.samples[site as usize].gyro_sensor;
            let norm = w.iter().map(|v| v * v).sum::<f32>().sqrt();
            let want = if i == 0 { 0.0 } else { 0.5 + 0.1 * s as f32 };
            assert!(
                (norm - want).abs() < 1e-3,
                "sample {i} segment {s}: |w| {norm}, want {want}"
            );
        }
    }
    assert_eq!(summary["datagrams"].as_u64(), Some(sent.datagrams));
    assert_eq!(summary["characters"][0]["source"], "segments (type 02)");
    assert_eq!(summary["samples_lost"].as_u64(), Some(0));
}

#[test]
fn two_characters_on_one_port_are_two_subjects() {
    let prefix = Prefix::new("mvn2c");
    let a = Stream {
        message_type: 23,
        item_size: 44,
        character: 0,
        first_counter: 0,
    };
    let b = Stream {
        character: 1,
        first_counter: 5000,
        ..a
    };
    let c = Stream { character: 2, ..a };
    let rx_a = subscribe(&prefix, 11);
    let rx_b = subscribe(&prefix, 12);
    let (bridge, out, err, addr) = start_bridge(&prefix, &["--subject", "0=11", "--subject", "1=12"]);
    let socket = sender();
    let samples = 200u64;
    for k in 0..samples {
        while k > rx_a
            .received
            .load(Ordering::Relaxed)
            .min(rx_b.received.load(Ordering::Relaxed))
            + 32
        {
            std::thread::sleep(Duration::from_micros(200));
        }
        // The unmapped character first: once the others' sample is received, its
        // datagrams were read too (the bridge stops without reading what is queued).
        for s in [&c, &a, &b] {
            for d in s.datagrams(k) {
                socket.send_to(&d, addr).unwrap();
            }
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    wait_for("both subjects", Duration::from_secs(20), || {
        rx_a.received.load(Ordering::Relaxed) >= samples && rx_b.received.load(Ordering::Relaxed) >= samples
    });
    let summary = stop_bridge(bridge, &out, &err);
    for (rx, stream, subject) in [(rx_a, a, 11), (rx_b, b, 12)] {
        let frames = rx.finish();
        assert_eq!(frames.len() as u64, samples);
        for (i, (f, _)) in frames.iter().enumerate() {
            assert_eq!((f.sequence, f.subject_id), (i as u64, subject));
            stream.check(f);
        }
    }
    assert_eq!(summary["unmapped"].as_u64(), Some(2 * samples));
    assert_eq!(summary["unmapped_characters"].as_u64(), Some(1));
    assert_eq!(summary["characters"].as_array().unwrap().len(), 2);
    let log = err.lock().unwrap();
    assert_eq!(
        log.iter()
            .filter(|l| l.contains("character 2 has no subject"))
            .count(),
        1
    );
}

#[test]
fn a_burst_of_garbage_does_not_stop_the_bridge() {
    let prefix = Prefix::new("mvnjunk");
    let stream = Stream {
        message_type: 23,
        item_size: 44,
        character: 0,
        first_counter: 1,
    };
    let rx = subscribe(&prefix, 1);
    let (bridge, out, err, addr) = start_bridge(&prefix, &[]);
    let socket = sender();
    let mut rng = common::rng(3);
    let mut junk = 0u64;
    for round in 0..3u64 {
        for i in 0..2000 {
            let len = rng.gen_range(0..600);
            let mut d: Vec<u8> = (0..len).map(|_| rng.gen()).collect();
            if i % 2 == 0 && len > 24 {
                // Often a plausible header with a bad body.
                d[..6].copy_from_slice(b"MXTP23");
            }
            socket.send_to(&d, addr).unwrap();
            junk += 1;
            if i % 100 == 0 {
                std::thread::sleep(Duration::from_millis(2));
            }
        }
        for k in round * 50..(round + 1) * 50 {
            for d in stream.datagrams(k) {
                socket.send_to(&d, addr).unwrap();
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    wait_for("frames after the garbage", Duration::from_secs(20), || {
        rx.received.load(Ordering::Relaxed) >= 150
    });
    let summary = stop_bridge(bridge, &out, &err);
    let frames = rx.finish();
    assert_eq!(frames.len(), 150);
    for (i, (f, _)) in frames.iter().enumerate() {
        assert_eq!(f.sequence, i as u64);
        stream.check(f);
    }
    let n = |k: &str| summary[k].as_u64().unwrap();
    assert_eq!(n("datagrams"), junk + 300);
    // Random bytes can make a valid datagram of an ignored type (or, very rarely, of
    // type 23 with valid items); all the rest is garbage.
    assert_eq!(
        n("garbage") + n("ignored_types") + n("counter_jumps") + n("strays") + n("unmapped"),
        junk
    );
    assert_eq!(n("samples_published"), 150);
    // Logging is rate-limited: a few lines per reason, not thousands.
    let warnings = err.lock().unwrap().iter().filter(|l| l.contains("WARN")).count();
    assert!(warnings < 100, "{warnings} warnings");
}

/// A sample of 17 trackers in two datagrams, as bytes, without IPC.
fn feed(bridge: &mut Bridge, stream: &Stream, k: u64, now_ns: u64) {
    for d in stream.datagrams(k) {
        bridge.datagram(&d, now_ns, None);
    }
}

#[test]
fn tracker_items_of_68_bytes() {
    let stream = Stream {
        message_type: 23,
        item_size: 68,
        character: 3,
        first_counter: 42,
    };
    let mut bridge = Bridge::new(&Subjects::Offset(10), DataChoice::Auto);
    let mut frames = Vec::new();
    for k in 0..20 {
        feed(&mut bridge, &stream, k, 1_000_000 * k);
        frames.extend(bridge.ready().map(|r| r.frame));
    }
    assert_eq!(frames.len(), 20);
    for (i, f) in frames.iter().enumerate() {
        assert_eq!((f.sequence, f.subject_id), (i as u64, 13));
        assert_eq!(f.timestamp_ns, 1_000_000 * i as u64);
        stream.check(f);
    }
}

#[test]
fn held_samples_go_out_after_the_time_bound_and_late_datagrams_are_counted() {
    let stream = Stream {
        message_type: 23,
        item_size: 44,
        character: 0,
        first_counter: 0,
    };
    let mut bridge = Bridge::new(&Subjects::Offset(1), DataChoice::Auto);
    let ms = 1_000_000;
    feed(&mut bridge, &stream, 0, 0);
    let sample1 = stream.datagrams(1);
    bridge.datagram(&sample1[0], ms, None);
    feed(&mut bridge, &stream, 2, 2 * ms);
    // Sample 2 is held behind the incomplete sample 1.
    assert_eq!(bridge.ready().map(|r| r.frame.sequence).collect::<Vec<_>>(), [0]);
    bridge.tick(40 * ms);
    assert_eq!(bridge.ready().count(), 0);
    bridge.tick(53 * ms);
    assert_eq!(bridge.ready().map(|r| r.frame.sequence).collect::<Vec<_>>(), [2]);
    // Sample 1's second datagram, too late; then sample 1's first again.
    bridge.datagram(&sample1[1], 60 * ms, None);
    bridge.datagram(&sample1[0], 61 * ms, None);
    let s = bridge.summary();
    assert_eq!(
        (s.samples_lost, s.datagrams_lost, s.late, s.duplicates),
        (1, 1, 1, 1)
    );
    assert_eq!(s.out_of_order, 1);
}

#[test]
fn a_restarted_sender_continues_the_sequence() {
    let before = Stream {
        message_type: 23,
        item_size: 44,
        character: 0,
        first_counter: 900_000,
    };
    let after = Stream {
        first_counter: 0,
        ..before
    };
    let mut bridge = Bridge::new(&Subjects::Offset(1), DataChoice::Auto);
    let ms = 1_000_000;
    for k in 0..10 {
        feed(&mut bridge, &before, k, k * 10 * ms);
    }
    // One stray datagram far from the stream is dropped, not a restart.
    bridge.datagram(&after.datagrams(0)[0], 101 * ms, None);
    for k in 10..12 {
        feed(&mut bridge, &before, k, 110 * ms + k * ms);
    }
    // The sender comes back from counter 0 after two seconds of silence.
    for k in 0..5 {
        feed(&mut bridge, &after, k, 2500 * ms + k * 10 * ms);
    }
    let seqs: Vec<u64> = bridge.ready().map(|r| r.frame.sequence).collect();
    assert_eq!(seqs, (0..17).collect::<Vec<_>>());
    let s = bridge.summary();
    assert_eq!((s.restarts, s.counter_jumps, s.samples_lost), (1, 1, 0));
}

#[test]
fn auto_prefers_trackers_and_falls_back_to_segments() {
    let trackers = Stream {
        message_type: 23,
        item_size: 44,
        character: 0,
        first_counter: 0,
    };
    let segments = Stream {
        message_type: 2,
        item_size: 32,
        ..trackers
    };
    let mut bridge = Bridge::new(&Subjects::Offset(1), DataChoice::Auto);
    let ms = 1_000_000;
    // Both types for samples 0..5: trackers published, segments ignored.
    for k in 0..5 {
        feed(&mut bridge, &trackers, k, k * 10 * ms);
        feed(&mut bridge, &segments, k, k * 10 * ms + 1);
    }
    // Trackers stop; a second after the last one, segments take over.
    for k in 5..200 {
        feed(&mut bridge, &segments, k, k * 10 * ms);
    }
    let frames: Vec<ImuFrame> = bridge.ready().map(|r| r.frame).collect();
    let s = bridge.summary();
    assert_eq!(s.source_switches, 1);
    let seqs: Vec<u64> = frames.iter().map(|f| f.sequence).collect();
    assert_eq!(seqs, (0..5).chain(104..200).collect::<Vec<_>>());
    for f in &frames {
        let from_segments = f.samples[0].status & status::NO_FREE_ACC != 0;
        assert_eq!(from_segments, f.sequence >= 5, "sample {}", f.sequence);
    }
    assert_eq!(s.samples_lost, 99);
    assert_eq!(s.ignored_source, 2 * 104);
}

#[test]
fn the_steady_state_does_not_allocate() {
    let stream = Stream {
        message_type: 23,
        item_size: 44,
        character: 0,
        first_counter: 0,
    };
    let datagrams: Vec<Vec<Vec<u8>>> = (0..2000).map(|k| stream.datagrams(k)).collect();
    let mut bridge = Bridge::new(&Subjects::Offset(1), DataChoice::Auto);
    let mut published = 0;
    for (k, d) in datagrams.iter().enumerate().take(100) {
        for x in d {
            bridge.datagram(x, k as u64 * 10_000_000, None);
        }
        published += bridge.ready().count();
    }
    let before = common::alloc::allocations();
    for (k, d) in datagrams.iter().enumerate().skip(100) {
        // Every 50th sample's second datagram is lost and every 30th sent twice.
        for (i, x) in d.iter().enumerate() {
            if !(k % 50 == 0 && i == 1) {
                bridge.datagram(x, k as u64 * 10_000_000, None);
            }
            if k % 30 == 0 && k % 50 != 0 {
                bridge.datagram(x, k as u64 * 10_000_000, None);
            }
        }
        bridge.tick(k as u64 * 10_000_000);
        published += bridge.ready().count();
    }
    assert_eq!(common::alloc::allocations() - before, 0);
    assert_eq!(published, 2000 - 38);
}

#[test]
fn a_lone_sample_far_ahead_is_a_stray_and_the_stream_goes_on() {
    let stream = Stream {
        message_type: 23,
        item_size: 44,
        character: 0,
        first_counter: 5000,
    };
    let mut bridge = Bridge::new(&Subjects::Offset(1), DataChoice::Auto);
    let ms = 1_000_000;
    for k in 0..10 {
        feed(&mut bridge, &stream, k, k * 10 * ms);
    }
    // One sample 999 ahead (both its datagrams), then the real stream goes on.
    feed(&mut bridge, &stream, 10 + 999, 101 * ms);
    for k in 10..210 {
        feed(&mut bridge, &stream, k, 105 * ms + k * 10 * ms);
    }
    let seqs: Vec<u64> = bridge.ready().map(|r| r.frame.sequence).collect();
    assert_eq!(seqs, (0..210).collect::<Vec<_>>(), "every real sample published");
    let s = bridge.summary();
    assert_eq!((s.strays, s.late, s.samples_lost, s.counter_jumps), (2, 0, 0, 0));
}

#[test]
fn a_stream_that_continues_from_far_ahead_is_taken_there() {
    let stream = Stream {
        message_type: 23,
        item_size: 44,
        character: 0,
        first_counter: 70,
    };
    let mut bridge = Bridge::new(&Subjects::Offset(1), DataChoice::Auto);
    let ms = 1_000_000;
    for k in 0..10 {
        feed(&mut bridge, &stream, k, k * 10 * ms);
    }
    // The sender's counter moves 500 on (a gap without silence) and stays there.
    for k in 510..530 {
        feed(&mut bridge, &stream, k, 100 * ms + (k - 510) * 10 * ms);
    }
    let seqs: Vec<u64> = bridge.ready().map(|r| r.frame.sequence).collect();
    // The first samples there are strays until three later ones confirm the stream.
    let confirm = u64::from(ergostream::bridge::mvn::reassembly::STRAY_CONFIRM);
    let want: Vec<u64> = (0..10).chain(510 + confirm..530).collect();
    assert_eq!(seqs, want);
    let s = bridge.summary();
    assert_eq!(s.strays, 2 * confirm, "both datagrams of each unconfirmed sample");
    assert_eq!(s.late, 0);
}

#[test]
fn the_bridge_drops_a_sample_beyond_the_plausibility_bounds() {
    let prefix = Prefix::new("mvn_implausible");
    let (bridge, out, err, addr) = start_bridge(&prefix, &["--subject", "4"]);
    let rx = subscribe(&prefix, 4);
    let stream = Stream {
        message_type: 23,
        item_size: 44,
        character: 0,
        first_counter: 0,
    };
    let socket = sender();
    for k in 0..40u64 {
        let mut d = stream.datagrams(k);
        if k == 20 {
            // The first item's free acceleration x (after its id and quaternion): 3e38.
            let at = 24 + 4 + 16;
            d[0][at..at + 4].copy_from_slice(&3e38f32.to_be_bytes());
        }
        for x in &d {
            socket.send_to(x, addr).unwrap();
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    wait_for("the frames", Duration::from_secs(20), || {
        rx.received.load(Ordering::Relaxed) >= 40
    });
    let summary = stop_bridge(bridge, &out, &err);
    let frames = rx.finish();
    let seqs: Vec<u64> = frames.iter().map(|(f, _)| f.sequence).collect();
    assert_eq!(seqs, (0..40).filter(|&k| k != 20).collect::<Vec<_>>());
    assert!(frames.iter().all(|(f, _)| f
        .samples
        .iter()
        .all(|s| s.free_acc_world.iter().all(|a| a.abs() <= 2000.0))));
    assert_eq!(summary["implausible"].as_u64(), Some(1), "{summary}");
    let log = err.lock().unwrap().join("\n");
    assert!(log.contains("free_acc_world: 3e38 is beyond ±2000"), "{log}");
}
