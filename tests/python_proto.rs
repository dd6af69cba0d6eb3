//! The Python clients of examples/python, in the tests' Python with the iceoryx2
//! bindings: each reads a topic from proto/README.md's layout, beside `subscribe` as a
//! separate process, and sees what it sees.

mod common;

use common::procs::Prefix;
use common::scenario::Scenario;
use ergostream_proto::{ImuFrame, JointFrame, LoadFrame, NAMED_ANGLES};

#[test]
fn a_python_client_receives_the_same_frames() {
    let prefix = Prefix::new("py");
    let mut s = Scenario::new(&prefix);
    let py = s.python("subscribe_imu.py", &["--count", "50"]);
    let rust = s.subscribe(&["imu", "--count", "50", "--format", "jsonl"]);
    s.wait_ready();
    s.simulate(&["--count", "60", "--speed", "2"]);
    s.wait_done(py);
    s.wait_done(rust);
    let rust: Vec<ImuFrame> = s[rust].json();
    let py_lines = s[py].lines();
    assert_eq!(py_lines.len(), 50, "{}", s[py].log());
    for (line, f) in py_lines.iter().zip(&rust) {
        let fields: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(fields[0].parse::<u64>().unwrap(), f.sequence);
        assert_eq!(fields[1].parse::<u64>().unwrap(), f.timestamp_ns);
        let q = f.samples[ergostream_proto::SensorSite::Waist as usize].orientation_wxyz;
        for k in 0..4 {
            assert!((fields[3 + k].parse::<f32>().unwrap() - q[k]).abs() < 1e-6);
        }
    }
}

/// A Python process reads the service's loads and sees what a Rust subscriber sees.
#[test]
fn a_python_client_reads_the_loads() {
    let prefix = Prefix::new("pyloads");
    let mut s = Scenario::run(&prefix, &["--subject-id", "5"]);
    let py = s.python("subscribe_loads.py", &["--subject", "5", "--count", "200"]);
    let rust = s.subscribe(&["loads", "--subject", "5", "--format", "jsonl", "--count", "200"]);
    s.wait_ready();
    s.simulate(&[
        "--first-subject",
        "5",
        "--task",
        "squat-symmetric-close",
        "--noise",
        "none",
        "--count",
        "320",
        "--speed",
        "2",
    ]);
    s.wait_done(py);
    s.wait_done(rust);
    s.stop();
    let rust: Vec<LoadFrame> = s[rust].json();
    let py_lines = s[py].lines();
    assert_eq!(py_lines.len(), 200);
    assert_eq!(rust.len(), 200);
    for (line, f) in py_lines.iter().zip(&rust) {
        let v: Vec<f64> = line.split_whitespace().map(|x| x.parse().unwrap()).collect();
        assert_eq!(v[0] as u64, f.sequence);
        assert_eq!(v[1] as u64, f.estimate_time_ns);
        assert!((v[3] - f.named[0]).abs() < 1e-5 && (v[6] - f.l5s1_compression_n).abs() < 1e-2);
    }
}

/// A Python process reads the named angles and sees what `subscribe joints --format
/// jsonl` sees; the table shows them in degrees.
#[test]
fn python_jsonl_and_table_subscribers_see_the_named_angles() {
    let prefix = Prefix::new("pyjoints");
    let mut s = Scenario::run(&prefix, &["--subject-id", "6"]);
    let py = s.python("subscribe_joints.py", &["--subject", "6", "--count", "200"]);
    let joints = ["joints", "--subject", "6", "--count", "200", "--format"];
    let rust = s.subscribe(&[&joints[..], &["jsonl"]].concat());
    let table = s.subscribe(&[&joints[..], &["table"]].concat());
    s.wait_ready();
    s.simulate(&[
        "--first-subject",
        "6",
        "--task",
        "squat-symmetric-close",
        "--noise",
        "none",
        "--count",
        "320",
        "--speed",
        "2",
    ]);
    for c in [py, rust, table] {
        s.wait_done(c);
    }
    s.stop();
    let rust: Vec<JointFrame> = s[rust].json();
    let py_lines = s[py].lines();
    assert_eq!((py_lines.len(), rust.len()), (200, 200));
    for (line, f) in py_lines.iter().zip(&rust) {
        let v: Vec<f64> = line.split_whitespace().map(|x| x.parse().unwrap()).collect();
        assert_eq!(v.len(), 2 + NAMED_ANGLES.len());
        assert_eq!((v[0] as u64, v[1] as u64), (f.sequence, f.estimate_time_ns));
        for (k, name) in NAMED_ANGLES.iter().enumerate() {
            assert!(
                (v[2 + k] - f.named[k].to_degrees()).abs() < 1e-5,
                "{name}: {line}"
            );
        }
    }
    // The table: the L5/S1 flexion column, degrees, of the same frames.
    let table = s[table].lines();
    assert!(table[0].contains("named joint angles, deg"), "{}", table[0]);
    let rows: Vec<&String> = table.iter().skip(1).collect();
    assert_eq!(rows.len(), 200);
    for (row, f) in rows.iter().zip(&rust) {
        let cells: Vec<&str> = row.split_whitespace().collect();
        assert_eq!(cells[0].parse::<u64>().unwrap(), f.sequence);
        let l5s1 = cells.iter().position(|c| *c == "L5/S1").unwrap();
        assert_eq!(cells[l5s1 + 1], "flexion", "{row}");
        let flexion: f64 = cells[l5s1 + 2].parse().unwrap();
        assert!((flexion - f.named[0].to_degrees()).abs() <= 0.051, "{row}");
    }
}
