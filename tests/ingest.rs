//! Ingest's frame checks: every kind of bad frame is caught, counted and named;
//! valid frames around it pass.

use ergostream::ingest::{FrameCheck, Rejection};
use ergostream_proto::{ImuFrame, ImuSample};

fn frame(sequence: u64, timestamp_ns: u64) -> ImuFrame {
    let sample = ImuSample {
        orientation_wxyz: [1.0, 0.0, 0.0, 0.0],
        ..Default::default()
    };
    ImuFrame {
        sequence,
        timestamp_ns,
        subject_id: 1,
        valid_mask: 0xffff,
        samples: [sample; 16],
    }
}

#[test]
fn good_frames_pass_and_gaps_are_counted() {
    let mut c = FrameCheck::default();
    for (seq, t) in [(0, 0), (1, 10_000_000), (4, 40_000_000), (5, 50_000_000)] {
        c.check(&frame(seq, t)).unwrap();
    }
    assert_eq!((c.counts.accepted, c.counts.lost, c.counts.rejected), (4, 2, 0));
}

#[test]
fn bad_frames_are_rejected_with_the_reason_and_the_stream_goes_on() {
    let mut c = FrameCheck::default();
    c.check(&frame(0, 0)).unwrap();
    let mut f = frame(1, 10);
    f.samples[7].gyro_sensor[2] = f32::NAN;
    assert_eq!(
        c.check(&f),
        Err(Rejection::NonFinite {
            sensor: 7,
            field: "gyro_sensor"
        })
    );
    let mut f = frame(1, 10);
    f.samples[3].orientation_wxyz = [0.9, 0.0, 0.0, 0.0];
    assert!(matches!(c.check(&f), Err(Rejection::NotUnit { sensor: 3, .. })));
    let mut f = frame(1, 10);
    f.valid_mask = 0x1ffff;
    assert!(matches!(c.check(&f), Err(Rejection::UnknownSensors { .. })));
    // A missing sensor's garbage is not looked at.
    let mut f = frame(1, 10);
    f.valid_mask = 0xfffe;
    f.samples[0].orientation_wxyz = [f32::NAN; 4];
    c.check(&f).unwrap();
    assert_eq!(c.check(&frame(1, 10)), Err(Rejection::Duplicate { sequence: 1 }));
    c.check(&frame(3, 30)).unwrap();
    assert_eq!(
        c.check(&frame(2, 20)),
        Err(Rejection::OutOfOrder { last: 3, got: 2 })
    );
    assert!(matches!(
        c.check(&frame(4, 5)),
        Err(Rejection::TimeBackward { .. })
    ));
    c.check(&frame(5, 3_000_000_000)).unwrap();
    let n = c.counts;
    assert_eq!(
        (n.accepted, n.rejected, n.lost, n.time_jumps, n.missing_samples),
        (4, 6, 2, 1, 1)
    );
    let text = Rejection::NonFinite {
        sensor: 7,
        field: "gyro_sensor",
    }
    .to_string();
    assert_eq!(text, "sensor 7: `gyro_sensor` is not finite");
}

#[test]
fn a_restarted_source_starts_a_new_stream() {
    let mut c = FrameCheck::default();
    c.check(&frame(500, 5_000)).unwrap();
    assert!(
        c.check(&frame(0, 100)).is_err(),
        "without a reset, sequence 0 is out of order"
    );
    c.source_reset();
    c.check(&frame(0, 100)).unwrap();
    assert_eq!(c.counts.restarts, 1);
}

#[test]
fn values_no_sensor_produces_are_rejected_by_the_one_plausibility_rule() {
    let mut c = FrameCheck::default();
    c.check(&frame(0, 0)).unwrap();
    // 3e38 m/s² is finite, so it passed the finiteness check before.
    let mut f = frame(1, 10_000_000);
    f.samples[0].free_acc_world = [3e38, 0.0, 0.0];
    let e = c.check(&f).unwrap_err();
    assert!(
        matches!(e, Rejection::OutOfRange { sensor: 0, field: "free_acc_world", max, .. } if max == 2000.0),
        "{e:?}"
    );
    assert!(e.to_string().contains("3e38"), "{e}");
    let mut f = frame(2, 20_000_000);
    f.samples[9].gyro_sensor = [0.0, -101.0, 0.0];
    assert!(matches!(
        c.check(&f),
        Err(Rejection::OutOfRange {
            sensor: 9,
            field: "gyro_sensor",
            ..
        })
    ));
    // Just within the bounds: a valid frame, and the stream goes on.
    let mut f = frame(3, 30_000_000);
    f.samples[0].free_acc_world = [2000.0, -2000.0, 0.0];
    f.samples[1].gyro_sensor = [100.0, 0.0, -100.0];
    c.check(&f).unwrap();
    assert_eq!((c.counts.accepted, c.counts.rejected), (2, 2));
}
