//! Multi-process streaming: `simulate` and `subscribe` as separate processes over
//! iceoryx2, each test with its own prefix.

mod common;

use std::time::Duration;

use common::procs::{wait_for, Prefix};
use common::scenario::Scenario;

use ergostream::model::spec::BodySpec;
use ergostream::sim::publish::{SimConfig, Simulation};
use ergostream::sim::suit::Noise;
use ergostream_proto::ImuFrame;

#[test]
fn every_frame_arrives_in_order_with_the_simulated_content() {
    let prefix = Prefix::new("order");
    let mut s = Scenario::new(&prefix);
    let sub = s.subscribe(&["imu", "--subject", "3", "--count", "300", "--format", "jsonl"]);
    s.wait_ready();
    s.simulate(&[
        "--first-subject",
        "3",
        "--count",
        "300",
        "--speed",
        "3",
        "--noise",
        "none",
        "--seed",
        "5",
    ]);
    s.wait_done(sub);
    let frames: Vec<ImuFrame> = s[sub].json();
    assert_eq!(frames.len(), 300);
    let mut session = Simulation::new(&SimConfig {
        first_subject: 3,
        ..SimConfig::offline("squat-symmetric-close", Noise::None, 5, BodySpec::default())
    })
    .unwrap();
    for (k, f) in frames.iter().enumerate() {
        assert_eq!(f.sequence, k as u64, "frames in order, none missing");
        assert_eq!(f.subject_id, 3);
        let (expected, _) = session.step(0, k as u64, f.timestamp_ns).unwrap();
        let expected = expected.expect("no frame dropout without noise");
        assert_eq!(f, &expected, "frame {k} carries the simulated content");
    }
    let stderr = s[sub].log();
    assert!(stderr.contains("300 accepted, 0 rejected, 0 lost"), "{stderr}");
}

#[test]
fn a_killed_simulator_is_reported_lost_and_a_new_one_is_picked_up() {
    let prefix = Prefix::new("kill");
    let mut s = Scenario::new(&prefix);
    let sub = s.subscribe(&["imu", "--format", "jsonl"]);
    s.wait_ready();
    let first = s.start(&["simulate", "--speed", "2"]);
    wait_for("frames from the first simulator", Duration::from_secs(10), || {
        s[sub].out.lock().unwrap().len() >= 50
    });
    s[first].proc.0.kill().unwrap(); // SIGKILL: no chance to clean up
    s[first].proc.0.wait().unwrap();
    let has = |needle: &str| s[sub].count(needle) > 0;
    wait_for("the loss report", Duration::from_secs(5), || has("source lost"));
    wait_for("the dead-publisher report", Duration::from_secs(5), || {
        has("source died")
    });
    let before = s[sub].out.lock().unwrap().len();

    s.simulate(&["--count", "100", "--speed", "4"]);
    wait_for("frames from the second simulator", Duration::from_secs(5), || {
        s[sub].out.lock().unwrap().len() >= before + 100
    });
    assert_eq!(s[sub].count("source live"), 2, "{}", s[sub].log());
    let resumed: Vec<u64> = s[sub].json::<ImuFrame>()[before..]
        .iter()
        .map(|f| f.sequence)
        .collect();
    assert_eq!(
        resumed,
        (0..100).collect::<Vec<u64>>(),
        "the new stream from its start, in order"
    );

    // SIGINT: a clean exit with a summary.
    unsafe { libc::kill(s[sub].proc.0.id() as i32, libc::SIGINT) };
    s[sub].wait_clean_exit(Duration::from_secs(5));
    let stderr = s[sub].log();
    assert!(
        stderr.contains("stopped by signal") && stderr.contains("1 restarts"),
        "{stderr}"
    );
    assert!(
        prefix.leftovers().is_empty(),
        "stale shared memory: {:?}",
        prefix.leftovers()
    );
}
