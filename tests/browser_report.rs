//! The HTML report of `analyze --html` in headless Chromium: a shipped session's report
//! opens offline (one file, no request beside it), its peak and NIOSH tables are
//! lifts.csv's, its charts hold the series, and it prints.
//!
//! Needs `node`, Debian's `chromium` and `npm ci` in tests/browser (`.ci/run` installs
//! them); without them the test says so and passes.

mod common;

use std::path::Path;
use std::process::{Command, Stdio};

use common::browser::{browser_dir, missing_browser, out_dir};

#[test]
fn the_html_report_of_a_shipped_session_opens_offline_and_its_peaks_equal_lifts_csv() {
    if let Some(why) = missing_browser() {
        eprintln!("SKIPPED: the headless-browser test needs {why}");
        return;
    }
    let session = Path::new(env!("CARGO_MANIFEST_DIR")).join("replay_data/squat-asymmetric-close.ergo");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("analysis");
    let status = Command::new(env!("CARGO_BIN_EXE_ergostream"))
        .arg("analyze")
        .arg(&session)
        .args(["--html", "--no-plot", "--out"])
        .arg(&out)
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(status.success());
    assert!(!out.join("l5s1.png").exists(), "--no-plot");
    let output = Command::new("node")
        .current_dir(browser_dir())
        .arg("report.mjs")
        .arg("--file")
        .arg(out.join("report.html"))
        .arg("--out")
        .arg(out_dir("report"))
        .stderr(Stdio::inherit())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "{stdout}");
    let r: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert_eq!(
        r["blocked"].as_array().unwrap().len(),
        0,
        "the report asked the network: {r}"
    );
    assert_eq!(
        r["requests"].as_array().unwrap().len(),
        1,
        "one file, nothing besides: {r}"
    );
    assert_eq!(r["console_errors"].as_array().unwrap().len(), 0, "{r}");

    let csv = std::fs::read_to_string(out.join("lifts.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert!(!rows.is_empty(), "the session has lifts");
    let cells = |key: &str| -> Vec<Vec<String>> {
        r[key]
            .as_array()
            .unwrap()
            .iter()
            .map(|row| {
                row.as_array()
                    .unwrap()
                    .iter()
                    .map(|c| c.as_str().unwrap().to_string())
                    .collect()
            })
            .collect()
    };
    let names = |key: &str| -> Vec<String> {
        r[key]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c.as_str().unwrap().to_string())
            .collect()
    };
    // The peak table is lifts.csv's first seven columns...
    assert_eq!(names("header"), header[..7]);
    let peaks: Vec<Vec<&str>> = rows.iter().map(|row| row[..7].to_vec()).collect();
    assert_eq!(cells("lifts"), peaks, "the report's peak table is lifts.csv");
    // ... and the NIOSH table its columns of the same names (the session has a hand
    // load: every lift has them).
    let niosh_header = names("niosh_header");
    assert_eq!(niosh_header, ergostream::analysis::report::NIOSH_COLUMNS);
    let column = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let niosh: Vec<Vec<&str>> = rows
        .iter()
        .map(|row| niosh_header.iter().map(|h| row[column(h)]).collect())
        .collect();
    assert_eq!(cells("niosh"), niosh, "the report's NIOSH table is lifts.csv");
    assert_eq!(r["levels"], 11, "RULA 1-4, REBA 0-4, not measured each");

    assert_eq!(r["charts"], 6, "L5/S1 four, RULA and REBA");
    // Points per chart: the L5/S1 series at 100 Hz, the scores at 10 Hz (6.5 s).
    let points: Vec<u64> = r["points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p.as_u64().unwrap())
        .collect();
    assert!(
        points[..4].iter().all(|&p| p > 100) && points[4..].iter().all(|&p| p > 40),
        "{r}"
    );
    let facts = &r["facts"];
    assert!(
        facts["sensor layout"].as_str().unwrap().contains("right_foot"),
        "{facts}"
    );
    assert!(
        facts["calibration"]
            .as_str()
            .unwrap()
            .starts_with("this session's still N-pose ending at"),
        "{facts}"
    );
    let command = r["command"].as_str().unwrap();
    assert!(
        command.contains("analyze") && command.contains("--html"),
        "{command}"
    );
    assert!(r["alerts"].as_u64().unwrap() >= 1);
    assert!(r["pdf_bytes"].as_u64().unwrap() > 10_000, "it prints");
}
