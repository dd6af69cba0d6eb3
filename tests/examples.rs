//! The Rust examples (examples/rust) run as a user runs them: `cargo test` builds them
//! beside this test, and each one's output is checked.

mod common;

use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

use common::procs::{ergostream, wait_for, Prefix};
use common::scenario::Scenario;

fn example(name: &str) -> Command {
    // target/<profile>/deps/examples-<hash> → target/<profile>/examples/<name>
    let exe = std::env::current_exe().unwrap();
    let path: PathBuf = exe
        .parent()
        .unwrap()
        .parent()
        .unwrap()
        .join("examples")
        .join(name);
    assert!(
        path.exists(),
        "{} is not built: `cargo test` builds the examples (or `cargo build --examples`)",
        path.display()
    );
    Command::new(path)
}

fn run_ok(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{cmd:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn session(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("replay_data")
        .join(name)
}

/// The number before `suffix` on the line that holds it.
fn number_before(text: &str, suffix: &str) -> f64 {
    let line = text
        .lines()
        .find(|l| l.contains(suffix))
        .unwrap_or_else(|| panic!("no `{suffix}` in:\n{text}"));
    let head = &line[..line.find(suffix).unwrap()];
    head.split_whitespace().last().unwrap().parse().unwrap()
}

#[test]
fn pipeline_over_session_finds_the_squats_peak_and_alerts() {
    let out = run_ok(example("pipeline_over_session").arg(session("squat-symmetric-close.ergo")));
    let peak = number_before(&out, "N m;");
    // A 10 kg squat lift: the paper's table 7 reports 173 ± 20 N m; the simulator's lift
    // is heavier (issue-tracked), and no lift of this session comes near 400 N m.
    assert!(
        (100.0..400.0).contains(&peak),
        "peak extension {peak} N m:\n{out}"
    );
    assert!(number_before(&out, "output frames") > 400.0, "{out}");
    assert!(
        out.lines().any(|l| l.contains("Start")),
        "no alert raised:\n{out}"
    );
}

#[test]
fn import_and_analyze_reads_an_opensense_table() {
    let dir = tempfile::tempdir().unwrap();
    let sto = dir.path().join("squat.sto");
    let prefix = Prefix::new("ex_import");
    let status = ergostream(&prefix, &["export", "--orientations"])
        .arg(&sto)
        .arg(session("squat-symmetric-close.ergo"))
        .status()
        .unwrap();
    assert!(status.success());
    let out = run_ok(example("import_and_analyze").arg(&sto));
    assert!(number_before(&out, "lifts") >= 1.0, "{out}");
    assert!(out.lines().any(|l| l.starts_with("lift 1:")), "{out}");
}

#[test]
fn subscribe_loads_prints_a_replayed_subjects_loads() {
    let prefix = Prefix::new("ex_subscribe");
    let mut s = Scenario::run(&prefix, &["--subject-id", "1"]);
    let sub = s.spawn(
        example("subscribe_loads")
            .args(["--subject", "1", "--count", "50", "--prefix", &prefix.0])
            .env("ERGOSTREAM_IPC_PREFIX", &prefix.0),
    );
    wait_for("the example to subscribe", Duration::from_secs(20), || {
        s[sub].count("subscribed") > 0
    });
    s.spawn(ergostream(&prefix, &["replay"]).arg(session("squat-symmetric-close.ergo")));
    s[sub].wait_clean_exit(Duration::from_secs(60));
    let lines = s[sub].lines();
    assert_eq!(lines.len(), 50, "{lines:?}");
    assert!(
        lines.iter().all(|l| l.contains("L5/S1") && l.ends_with(" N")),
        "{lines:?}"
    );
}
