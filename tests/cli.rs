//! The command line, end to end: real files, the real binary.

use std::path::Path;
use std::process::{Command, Output};

fn ergostream(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ergostream"))
        .args(args)
        .output()
        .expect("binary runs")
}

fn text(o: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn demo_states(dir: &Path) -> std::path::PathBuf {
    let states = dir.join("states.csv");
    let o = ergostream(&["lift", "--states", states.to_str().unwrap()]);
    assert!(o.status.success(), "{:?}", text(&o));
    states
}

#[test]
fn model_show_lists_frames_segments_and_masses() {
    let (out, _) = text(&ergostream(&["model", "show", "--subject", "paper"]));
    assert!(out.contains("49 frames, 38 joint variables"), "{out}");
    assert!(out.contains("total mass 80.020 kg"), "{out}");
    assert!(out.contains("l5s1_extension"));
    let o = ergostream(&["model", "show", "--height", "1.80", "--mass", "75", "--sex", "f"]);
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert!(out.contains("total mass 75.000 kg (= body mass)"), "{out}");
}

#[test]
fn model_export_writes_urdf_and_toml_that_load_again() {
    let dir = tempfile::tempdir().unwrap();
    let urdf = dir.path().join("body.urdf");
    let toml = dir.path().join("body.toml");
    assert!(ergostream(&[
        "model",
        "export",
        "--format",
        "urdf",
        "-o",
        urdf.to_str().unwrap()
    ])
    .status
    .success());
    assert!(std::fs::read_to_string(&urdf)
        .unwrap()
        .contains("<joint name=\"q_21\" type=\"revolute\">"));
    let o = ergostream(&[
        "model",
        "export",
        "--format",
        "toml",
        "--height",
        "1.9",
        "--mass",
        "90",
        "--sex",
        "m",
        "-o",
        toml.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{:?}", text(&o));
    let (out, err) = text(&ergostream(&["model", "show", "--model", toml.to_str().unwrap()]));
    assert!(out.contains("total mass 90.000 kg"), "{out}{err}");
}

#[test]
fn dynamics_replays_a_state_file() {
    let dir = tempfile::tempdir().unwrap();
    let states = demo_states(dir.path());
    let loads = dir.path().join("loads.csv");
    let o = ergostream(&[
        "dynamics",
        "--input",
        states.to_str().unwrap(),
        "--output",
        loads.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{:?}", text(&o));
    let mut r = csv::Reader::from_path(&loads).unwrap();
    let header = r.headers().unwrap().clone();
    assert_eq!(&header[0], "time");
    assert_eq!(&header[1], "f1_x");
    assert_eq!(header.len(), 1 + 38 * 6 + 14 * 3);
    let ext = header.iter().position(|h| h == "l5s1_extension").unwrap();
    let rows: Vec<csv::StringRecord> = r.records().map(|r| r.unwrap()).collect();
    assert_eq!(rows.len(), 451);
    let peak = rows
        .iter()
        .map(|r| r[ext].parse::<f64>().unwrap())
        .fold(0.0f64, f64::max);
    let (demo_out, _) = text(&ergostream(&["lift"]));
    let line = demo_out
        .lines()
        .find(|l| l.starts_with("l5s1_extension"))
        .unwrap();
    let demo_peak: f64 = line.split_whitespace().nth(1).unwrap().parse().unwrap();
    assert!(
        (peak - demo_peak).abs() < 0.05,
        "replayed peak {peak} vs demo {demo_peak}"
    );
}

#[test]
fn bad_rows_are_reported_by_line_and_column_and_the_rest_is_kept() {
    let dir = tempfile::tempdir().unwrap();
    let states = demo_states(dir.path());
    let text_in = std::fs::read_to_string(&states).unwrap();
    let header: Vec<&str> = text_in.lines().next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "q_21").unwrap();
    let mut lines: Vec<String> = text_in.lines().map(String::from).collect();
    let mut cells: Vec<String> = lines[5].split(',').map(String::from).collect();
    cells[col] = "abc".into();
    lines[5] = cells.join(",");
    let mut cells: Vec<String> = lines[9].split(',').map(String::from).collect();
    cells[1] = "inf".into();
    lines[9] = cells.join(",");
    lines[12] = "0.1,0.2".into();
    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, lines.join("\n") + "\n").unwrap();
    let loads = dir.path().join("loads.csv");
    let o = ergostream(&[
        "dynamics",
        "--input",
        bad.to_str().unwrap(),
        "--output",
        loads.to_str().unwrap(),
    ]);
    let (_, err) = text(&o);
    assert!(!o.status.success());
    let b = bad.display();
    assert!(
        err.contains(&format!("{b}:6: column `q_21`: skipped: `abc` is not a number")),
        "{err}"
    );
    assert!(
        err.contains(&format!(
            "{b}:10: column `{}`: skipped: `inf` is not finite",
            header[1]
        )),
        "{err}"
    );
    assert!(err.contains(&format!("{b}:13:")), "{err}");
    assert!(err.contains("3 bad rows skipped"), "{err}");
    let kept = csv::Reader::from_path(&loads).unwrap().records().count();
    assert_eq!(kept, 451 - 3);
}

#[test]
fn header_problems_name_the_column() {
    let dir = tempfile::tempdir().unwrap();
    let states = demo_states(dir.path());
    let original = std::fs::read_to_string(&states).unwrap();
    for (from, to, needle) in [
        ("qd_25,", "", "missing column `qd_25`"),
        ("q_21,", "q_211,", "column 20 `q_211` is not"),
        ("a0_y,", "", "give all of a0_x, a0_y, a0_z or none"),
    ] {
        let broken = original.replacen(from, to, 1);
        let p = dir.path().join("h.csv");
        std::fs::write(&p, broken).unwrap();
        let o = ergostream(&[
            "dynamics",
            "--input",
            p.to_str().unwrap(),
            "--output",
            dir.path().join("o.csv").to_str().unwrap(),
        ]);
        let (_, err) = text(&o);
        assert!(!o.status.success());
        assert!(
            err.contains(&format!("{}: header: {needle}", p.display())),
            "{err}"
        );
    }
}

#[test]
fn bad_arguments_are_refused_clearly() {
    let (_, err) = text(&ergostream(&[
        "model",
        "show",
        "--height",
        "1.8",
        "--mass=-3",
        "--sex",
        "m",
    ]));
    assert!(err.contains("mass = -3"), "{err}");
    let (_, err) = text(&ergostream(&["model", "show", "--length", "l27=abc"]));
    assert!(err.contains("l27=abc") && err.contains("not a number"), "{err}");
    let (_, err) = text(&ergostream(&["lift", "--task", "juggle"]));
    assert!(err.contains("unknown task `juggle`"), "{err}");
    let (_, err) = text(&ergostream(&["model", "show", "--model", "/nonexistent.toml"]));
    assert!(err.contains("/nonexistent.toml: cannot read"), "{err}");
}

#[test]
fn the_shipped_replay_file_replays_without_a_skipped_row() {
    let dir = tempfile::tempdir().unwrap();
    let input = Path::new(env!("CARGO_MANIFEST_DIR")).join("replay_data/squat_symmetric_close_states.csv");
    let loads = dir.path().join("loads.csv");
    let o = ergostream(&[
        "dynamics",
        "--input",
        input.to_str().unwrap(),
        "--output",
        loads.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{:?}", text(&o));
    assert_eq!(csv::Reader::from_path(&loads).unwrap().records().count(), 451);
}
