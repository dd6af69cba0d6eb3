//! Session files (.ergo): round trip, corrupted or truncated files that never panic and
//! name the first bad record, the wire format versions read, and a replayed pause of a
//! billion seconds (across processes: replay.rs).

mod common;

use ergostream::ergo::format::{Annotation, Header, Record, SessionError, SessionReader, SessionWriter};
use ergostream_proto::{AlertEvent, HandLoad, ImuFrame, TruthFrame};
use rand::Rng;

fn sample_records() -> Vec<Record> {
    let mut rng = common::rng(9);
    let mut out = Vec::new();
    for k in 0..60u64 {
        let mut f = ImuFrame {
            sequence: k,
            timestamp_ns: 1_000 + k * 10_000_000,
            subject_id: 3,
            valid_mask: 0xffff,
            ..Default::default()
        };
        for s in &mut f.samples {
            s.orientation_wxyz = [rng.gen(), rng.gen(), rng.gen(), rng.gen()];
            s.gyro_sensor = [rng.gen(), -1.5, 2.0];
        }
        out.push(Record::Imu(Box::new(f)));
        if k % 10 == 0 {
            let mut t = TruthFrame {
                sequence: k,
                ..Default::default()
            };
            t.q[5] = rng.gen();
            out.push(Record::Truth(Box::new(t)));
        }
        if k == 30 || k == 45 {
            out.push(Record::Alert(AlertEvent {
                sequence: k,
                start_ns: 1_000 + 30 * 10_000_000,
                end_ns: if k == 45 { f.timestamp_ns } else { 0 },
                subject_id: 3,
                phase: if k == 30 { 1 } else { 2 },
                quantity: 3,
                severity: 1,
                level: 3400.0,
                peak: 3900.0,
                impulse: 400.0,
                duration_s: if k == 45 { 0.15 } else { 0.0 },
            }));
        }
        if k == 20 {
            out.push(Record::HandLoad(HandLoad {
                timestamp_ns: f.timestamp_ns,
                subject_id: 3,
                reserved: 0,
                kg: 10.0,
            }));
            out.push(Record::Annotation(Annotation {
                timestamp_ns: f.timestamp_ns,
                text: "lift-off".into(),
            }));
        }
    }
    out
}

fn write(records: &[Record]) -> (Vec<u8>, Vec<u64>) {
    let header = Header::new(3, "paper", "test", 100.0);
    let mut w = SessionWriter::new(Vec::new(), &header).unwrap();
    // Offsets at which each record starts.
    let mut starts = Vec::new();
    for r in records {
        starts.push(w.bytes);
        w.write(r).unwrap();
    }
    (w.into_inner(), starts)
}

fn read_all(bytes: &[u8]) -> (Vec<Record>, Option<SessionError>) {
    let mut reader = match SessionReader::new(bytes, "test.ergo") {
        Ok(r) => r,
        Err(e) => return (Vec::new(), Some(e)),
    };
    let mut out = Vec::new();
    while let Some(r) = reader.next_record() {
        match r {
            Ok(r) => out.push(r),
            Err(e) => return (out, Some(e)),
        }
    }
    (out, None)
}

#[test]
fn records_round_trip() {
    let records = sample_records();
    let (bytes, _) = write(&records);
    let reader = SessionReader::new(&bytes[..], "test.ergo").unwrap();
    assert_eq!(reader.header.subject_id, 3);
    assert_eq!(reader.header.sensor_layout.len(), 16);
    let (back, err) = read_all(&bytes);
    assert!(err.is_none(), "{err:?}");
    assert_eq!(back, records);
}

/// `inspect` lists what a session holds: frames, truth, load changes, alerts and
/// annotations.
#[test]
fn inspect_lists_the_records() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("s.ergo");
    std::fs::write(&file, write(&sample_records()).0).unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_ergostream"))
        .args(["inspect", file.to_str().unwrap()])
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{out}");
    for want in [
        "60 IMU frames over 0.59 s, 6 truth frames, 2 alert events",
        "gaps: 0 (0 frames)",
        "load changes: 1",
        "0.20 s  10.0 kg",
        "alert     0.30 s  subject 3: warning L5/S1 compression above 3400 N",
        "alert     0.45 s  subject 3: warning L5/S1 compression ended after 0.15 s",
        "annotation     0.20 s  lift-off",
    ] {
        assert!(out.contains(want), "no `{want}` in\n{out}");
    }
}

#[test]
fn truncation_anywhere_keeps_the_whole_records_before_it() {
    let records = sample_records();
    let (bytes, starts) = write(&records);
    let header_end = starts[0] as usize;
    let mut rng = common::rng(10);
    for _ in 0..300 {
        let cut = rng.gen_range(0..bytes.len());
        let (back, err) = read_all(&bytes[..cut]);
        if cut < header_end {
            assert!(back.is_empty() && err.is_some(), "cut {cut}");
            continue;
        }
        // Every record that ends before the cut is read; the next is reported.
        let whole = starts.iter().enumerate().filter(|(i, &s)| {
            let end = starts.get(i + 1).copied().unwrap_or(bytes.len() as u64);
            s < end && end as usize <= cut
        });
        let whole = whole.count();
        assert_eq!(back.len(), whole, "cut {cut}");
        assert_eq!(&back[..], &records[..whole]);
        if (cut as u64) == starts.get(whole).copied().unwrap_or(bytes.len() as u64) {
            assert!(err.is_none(), "a cut at a record boundary is a clean end");
        } else {
            match err {
                Some(SessionError::Record { record, offset, .. }) => {
                    assert_eq!(record, whole as u64);
                    assert_eq!(offset, starts[whole]);
                }
                other => panic!("cut {cut}: {other:?}"),
            }
        }
    }
}

#[test]
fn flipped_bytes_are_caught_at_their_record() {
    let records = sample_records();
    let (bytes, starts) = write(&records);
    let mut rng = common::rng(11);
    for _ in 0..300 {
        let mut bad = bytes.clone();
        let at = rng.gen_range(starts[0] as usize..bad.len());
        bad[at] ^= 1 << rng.gen_range(0..8);
        let (back, err) = read_all(&bad);
        // The record holding the flipped byte.
        let hit = starts.iter().rposition(|&s| s as usize <= at).unwrap();
        match err {
            Some(SessionError::Record {
                record,
                offset,
                message,
                ..
            }) => {
                // A flipped length may make an earlier-looking record boundary; the
                // reader never reads past the damage.
                assert_eq!(record as usize, hit, "byte {at}: {message}");
                assert_eq!(offset, starts[hit]);
                assert_eq!(&back[..], &records[..hit]);
            }
            other => panic!("byte {at}: damage not reported: {other:?}"),
        }
    }
}

#[test]
fn a_damaged_header_is_refused_with_a_reason() {
    let (bytes, _) = write(&sample_records());
    let mut bad = bytes.clone();
    bad[0] = b'X';
    assert!(matches!(read_all(&bad).1, Some(SessionError::NotASession { .. })));
    let mut bad = bytes.clone();
    bad[14] ^= 0xff;
    let err = read_all(&bad).1.unwrap().to_string();
    assert!(err.starts_with("test.ergo: header"), "{err}");
}

/// The wire format versions a session may be recorded in.
mod wire_version {
    use ergostream::ergo::format::{Header, SessionReader, SessionWriter};
    use ergostream_proto::{FORMAT_VERSION, OLDEST_RECORD_VERSION};

    /// The JointFrame change did not touch the recorded types: the shipped sessions
    /// (wire format 1) still read, every record.
    #[test]
    fn a_session_of_wire_format_1_still_reads() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/replay_data/stand.ergo");
        let mut r = SessionReader::new(std::fs::File::open(path).unwrap(), path).unwrap();
        assert_eq!(r.header.proto_version, 1);
        let mut n = 0;
        while let Some(record) = r.next_record() {
            record.unwrap();
            n += 1;
        }
        assert!(n > 100, "{n} records");
        assert_eq!(
            Header::new(1, "paper", "test", 100.0).proto_version,
            FORMAT_VERSION
        );
    }

    #[test]
    fn a_session_of_an_unknown_wire_format_is_refused_naming_it() {
        for version in [0, FORMAT_VERSION + 1] {
            let header = Header {
                proto_version: version,
                ..Header::new(1, "paper", "test", 100.0)
            };
            let bytes = SessionWriter::new(Vec::new(), &header).unwrap().into_inner();
            let err = SessionReader::new(bytes.as_slice(), "s.ergo")
                .err()
                .unwrap()
                .to_string();
            assert_eq!(
                err,
                format!(
                    "s.ergo: records in wire format version {version} (this build reads {OLDEST_RECORD_VERSION} to {FORMAT_VERSION})"
                )
            );
        }
    }
}

/// `replay` of a session with a pause no recording means.
mod replay {
    use super::common;
    use common::procs::{output, Prefix};
    use ergostream::ergo::format::{Header, Record, SessionWriter};
    use ergostream_proto::ImuFrame;

    #[test]
    fn a_replayed_pause_of_a_billion_seconds_is_shortened_and_reported() {
        let prefix = Prefix::new("replaygap");
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("gap.ergo");
        let header = Header::new(1, "paper", "test", 100.0);
        let mut w = SessionWriter::new(std::fs::File::create(&path).unwrap(), &header).unwrap();
        for k in 0..100u64 {
            let jump = if k >= 50 { 1_000_000_000 * 1_000_000_000 } else { 0 };
            let frame = ImuFrame {
                sequence: k,
                timestamp_ns: 1_000_000_000 + k * 10_000_000 + jump,
                subject_id: 1,
                ..ImuFrame::default()
            };
            w.write(&Record::Imu(Box::new(frame))).unwrap();
        }
        w.flush().unwrap();
        drop(w);
        let (ok, err) = output(&prefix, &["replay", path.to_str().unwrap()]);
        assert!(ok, "{err}");
        assert!(err.contains("replayed 100 frames"), "{err}");
        assert!(
            err.contains("1 pauses longer than 10 s replayed as one frame period"),
            "{err}"
        );
    }
}
