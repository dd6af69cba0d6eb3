//! Filters against scipy.signal in the tests' Python: Butterworth sections,
//! Savitzky–Golay weights and the filtered output.

mod common;

use std::io::Write;
use std::process::Stdio;

use ergostream::pipeline::filter::{butterworth_sos, savitzky_golay_weights, ChannelFilter, FilterKind};
use rand::Rng;
use serde_json::{json, Value};

const DESIGNS: [(usize, f64, f64); 4] = [(6, 2.5, 100.0), (2, 6.0, 100.0), (4, 10.0, 200.0), (8, 1.0, 60.0)];

const WINDOWS: [usize; 3] = [2, 4, 7];

fn scipy(spec: &Value) -> Value {
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scipy_filters.py");
    let mut child = common::python::python()
        .arg(script)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the test Python runs (tests/setup-python)");
    child
        .stdin
        .take()
        .unwrap()
        .write_all(spec.to_string().as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "scipy failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn max_diff(a: impl IntoIterator<Item = f64>, b: &Value) -> f64 {
    a.into_iter()
        .zip(b.as_array().unwrap())
        .map(|(x, y)| (x - y.as_f64().unwrap()).abs())
        .fold(0.0, f64::max)
}

#[test]
fn coefficients_and_output_match_scipy() {
    let mut rng = common::rng(5);
    let x: Vec<f64> = (0..600)
        .map(|k| (k as f64 * 0.05).sin() + 0.3 * rng.gen_range(-1.0..1.0) + 2.0)
        .collect();
    let spec = json!({
        "butter": DESIGNS.iter().map(|d| json!([d.0, d.1, d.2])).collect::<Vec<_>>(),
        "savgol": WINDOWS,
        "sosfilt": { "design": [6, 2.5, 100.0], "x": x },
    });
    let reference = scipy(&spec);
    let mut worst = 0.0f64;
    for (d, want) in DESIGNS.iter().zip(reference["butter"].as_array().unwrap()) {
        let ours = butterworth_sos(d.0, d.1, d.2).unwrap();
        let want = want.as_array().unwrap();
        assert_eq!(ours.len(), want.len(), "{d:?}");
        for (s, w) in ours.iter().zip(want) {
            let e = max_diff(s.iter().copied(), w);
            worst = worst.max(e);
            assert!(e <= 1e-12, "{d:?}: section {s:?} vs scipy {w}: {e:e}");
        }
    }
    for (h, want) in WINDOWS.iter().zip(reference["savgol"].as_array().unwrap()) {
        for (ours, w) in savitzky_golay_weights(*h).iter().zip(want.as_array().unwrap()) {
            let e = max_diff(ours.iter().copied(), w);
            worst = worst.max(e);
            assert!(e <= 1e-12, "half window {h}: {ours:?} vs scipy {w}");
        }
    }
    // The running filter (primed at the first sample, like sosfilt_zi) reproduces
    // sosfilt; our value output is one sample late (aligned with its derivatives).
    let mut f = ChannelFilter::new(
        FilterKind::Butterworth {
            order: 6,
            cutoff_hz: 2.5,
        },
        1,
        100.0,
    )
    .unwrap();
    let (mut v, mut r, mut a) = ([0.0], [0.0], [0.0]);
    let want = reference["sosfilt"].as_array().unwrap();
    for (k, xk) in x.iter().enumerate() {
        f.process(&[*xk], &mut v, &mut r, &mut a);
        if k >= 1 {
            let e = (v[0] - want[k - 1].as_f64().unwrap()).abs();
            worst = worst.max(e);
            assert!(e <= 1e-12, "sample {k}: {} vs scipy {}", v[0], want[k - 1]);
        }
    }
    let mut zero_phase = x.clone();
    ergostream::pipeline::filter::filtfilt(
        &butterworth_sos(6, 2.5, 100.0).unwrap(),
        std::slice::from_mut(&mut zero_phase),
    );
    let e = max_diff(zero_phase.iter().copied(), &reference["sosfiltfilt"]);
    worst = worst.max(e);
    assert!(e <= 1e-12, "filtfilt vs sosfiltfilt: {e:e}");
    eprintln!("largest difference from scipy: {worst:.2e}");
}
