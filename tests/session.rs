//! Session files: round trip, and corrupted or truncated files that never panic and
//! name the first bad record.

mod common;

use ergostream::session::format::{Annotation, Header, Record, SessionError, SessionReader, SessionWriter};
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

mod offline {
    use std::process::Command;

    fn ergostream(args: &[&str]) -> (bool, String, String) {
        let o = Command::new(env!("CARGO_BIN_EXE_ergostream"))
            .args(args)
            .output()
            .unwrap();
        (
            o.status.success(),
            String::from_utf8_lossy(&o.stdout).into_owned(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    }

    /// Of an `analyze` plot: its size, the pixels of either alert fill in the bottom
    /// (compression) panel, and the dark (text) pixels in the title strip.
    fn plot_pixels(path: &std::path::Path) -> ((u32, u32), usize, usize) {
        use ergostream::session::plot::{CRITICAL_FILL, WARNING_FILL};
        let decoder = png::Decoder::new(std::fs::File::open(path).unwrap());
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!(info.color_type, png::ColorType::Rgb);
        let (w, h) = (info.width as usize, info.height as usize);
        let px = |x: usize, y: usize| {
            let i = 3 * (y * w + x);
            (buf[i], buf[i + 1], buf[i + 2])
        };
        let fills = [WARNING_FILL, CRITICAL_FILL].map(|c| (c.0, c.1, c.2));
        let alert = (3 * h / 4..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .filter(|&(x, y)| fills.contains(&px(x, y)))
            .count();
        let text = (0..30)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .filter(|&(x, y)| px(x, y).0 < 100)
            .count();
        ((info.width, info.height), alert, text)
    }

    fn rmse_percent(stdout: &str) -> f64 {
        let line = stdout
            .lines()
            .find(|l| l.starts_with("against the session's truth"))
            .expect(stdout);
        let i = line.find("N m (").unwrap() + 5;
        line[i..].split_whitespace().next().unwrap().parse().unwrap()
    }

    /// The shipped sessions analyse from the repository, both ways, within the
    /// accuracy figures of the live pipeline (extension RMSE within 5 % of the peak).
    #[test]
    fn the_shipped_sessions_analyse_within_the_figures() {
        let data = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("replay_data");
        let dir = tempfile::tempdir().unwrap();
        for task in ergostream::sim::tasks::PAPER_TASKS {
            let f = data.join(format!("{task}.ergo"));
            assert!(std::fs::metadata(&f).unwrap().len() < 1_000_000);
            for mode in ["--offline", "--live"] {
                let out = dir.path().join(format!("{task}{mode}"));
                let (ok, stdout, err) = ergostream(&[
                    "analyze",
                    f.to_str().unwrap(),
                    mode,
                    "--out",
                    out.to_str().unwrap(),
                ]);
                assert!(ok, "{err}");
                let pct = rmse_percent(&stdout);
                assert!(pct <= 5.0, "{task} {mode}: {pct} %\n{stdout}");
                // Every paper task crosses the compression action limit: shaded.
                let (size, alert, text) = plot_pixels(&out.join("l5s1.png"));
                assert_eq!(size, ergostream::session::plot::SIZE);
                assert!(
                    alert > 1000 && text > 100,
                    "{task} {mode}: {alert} alert, {text} text pixels"
                );
            }
        }
        let (ok, stdout, _) = ergostream(&["inspect", data.join("truncated.ergo").to_str().unwrap()]);
        assert!(
            ok && stdout.contains("damaged: ") && stdout.contains("record 124 at byte 99880"),
            "{stdout}"
        );
        let out = dir.path().join("stand");
        let (ok, stdout, err) = ergostream(&[
            "analyze",
            data.join("stand.ergo").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(ok, "{err}");
        assert!(stdout.contains("0 alerts"), "{stdout}");
        let (_, alert, text) = plot_pixels(&out.join("l5s1.png"));
        assert!(
            alert == 0 && text > 100,
            "standing: {alert} alert, {text} text pixels"
        );
    }

    /// Rows of an analysis table (header dropped), as numbers.
    fn table(path: &std::path::Path) -> Vec<Vec<f64>> {
        std::fs::read_to_string(path)
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
            .collect()
    }

    /// A shipped session exported as tables and imported again analyses like the
    /// session: through CSV (with rates, accelerations and hand load) the loads agree
    /// to the tables' last digit (live: except the rows where a load change moved to
    /// the next row); through OpenSense `.sto` (orientations only: rates derived,
    /// stillness judged on orientations) the offline joint angles agree to 1e-5 rad.
    #[test]
    fn exported_tables_import_and_analyse_like_the_session() {
        let data = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("replay_data");
        let session = data.join("stoop-asymmetric-close.ergo");
        let dir = tempfile::tempdir().unwrap();
        let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
        let (ok, _, err) = ergostream(&[
            "export",
            session.to_str().unwrap(),
            "--csv",
            &p("s.csv"),
            "--orientations",
            &p("s.sto"),
        ]);
        assert!(ok, "{err}");
        // The CSV without its angular-rate columns.
        let text = std::fs::read_to_string(p("s.csv")).unwrap();
        let (comments, cells): (Vec<&str>, Vec<&str>) = text.lines().partition(|l| l.starts_with('#'));
        let rows: Vec<Vec<&str>> = cells.iter().map(|l| l.split(',').collect()).collect();
        let rates = |c: &str| ["_gx", "_gy", "_gz"].iter().any(|s| c.ends_with(s));
        std::fs::write(p("no_rates.csv"), super::common::without_columns(&text, rates)).unwrap();
        // The CSV without the right-foot (base) sensor in the first frames after the
        // N-pose window.
        let blanked: Vec<String> = comments
            .iter()
            .map(|c| c.to_string())
            .chain(rows.iter().enumerate().map(|(k, r)| {
                let foot = |j: usize| (100..=102).contains(&k) && rows[0][j].starts_with("right_foot_");
                let cells: Vec<&str> = (0..r.len()).map(|j| if foot(j) { "" } else { r[j] }).collect();
                cells.join(",")
            }))
            .collect();
        std::fs::write(p("no_foot.csv"), blanked.join("\n")).unwrap();
        for table in ["s.csv", "s.sto", "no_rates.csv", "no_foot.csv"] {
            let (ok, _, err) = ergostream(&["import", &p(table), "--out", &p(&format!("{table}.ergo"))]);
            assert!(ok, "{err}");
        }
        for mode in ["--offline", "--live"] {
            let analyse = |file: &str, out: &str| {
                let (ok, _, err) = ergostream(&["analyze", file, mode, "--no-plot", "--out", &p(out)]);
                assert!(ok, "{err}");
                (
                    table(&dir.path().join(out).join("loads.csv")),
                    table(&dir.path().join(out).join("joints.csv")),
                )
            };
            let (loads, _) = analyse(session.to_str().unwrap(), "original");
            let (csv_loads, _) = analyse(&p("s.csv.ergo"), "csv");
            // A recording is analysed in one command as if imported first.
            let (direct, _) = analyse(&p("s.csv"), "direct");
            assert_eq!(direct, csv_loads, "{mode}: analyze s.csv");
            assert_eq!(csv_loads.len(), loads.len(), "{mode}");
            let mut moved = 0;
            for (a, b) in loads.iter().zip(&csv_loads) {
                if a[2] != b[2] {
                    moved += 1; // hand load differs: a change one row later
                    continue;
                }
                // Moments with 3 decimals, compression (last) with 1.
                for (k, (x, y)) in a.iter().zip(b).enumerate().skip(3) {
                    let digit = if k + 1 == a.len() { 0.1 } else { 0.001 };
                    assert!((x - y).abs() <= 1.1 * digit, "{mode} t={}: {x} vs {y}", a[0]);
                }
            }
            assert!(
                moved <= if mode == "--live" { 4 } else { 0 },
                "{mode}: {moved} rows"
            );
            if mode == "--offline" {
                // Without the rate columns the rates are derived: the offline L5/S1
                // loads (from differentiated filtered angles; the stance foot taken as
                // not turning) stay within 1 N m and 20 N.
                // Headings cannot be estimated without measured rates and free
                // accelerations (the no-rates table, the orientation-only .sto): those
                // compare with the session analysed with the headings as reported.
                let shared = |file: &str, out: &str| {
                    let args = [
                        "analyze",
                        file,
                        mode,
                        "--headings",
                        "shared",
                        "--no-plot",
                        "--out",
                        &p(out),
                    ];
                    let (ok, _, err) = ergostream(&args);
                    assert!(ok, "{err}");
                    (
                        table(&dir.path().join(out).join("loads.csv")),
                        table(&dir.path().join(out).join("joints.csv")),
                    )
                };
                let (shared_loads, shared_joints) = shared(session.to_str().unwrap(), "original_shared");
                let (no_rate_loads, _) = shared(&p("no_rates.csv.ergo"), "no_rates");
                assert_eq!(no_rate_loads.len(), shared_loads.len());
                for (a, b) in shared_loads.iter().zip(&no_rate_loads) {
                    let last = a.len() - 1;
                    for (k, tol) in [(3, 1.0), (4, 1.0), (5, 1.0), (last, 20.0)] {
                        let (x, y) = (a[k], b[k]);
                        assert!(
                            (x - y).abs() <= tol,
                            "no rates, column {k}, t={}: {x} vs {y}",
                            a[0]
                        );
                    }
                }
                // A base sensor missing in the first analysed frames: the segments hold
                // their N-pose until seen (within 5 N m and 100 N, not hundreds).
                let (no_foot_loads, _) = analyse(&p("no_foot.csv.ergo"), "no_foot");
                for (a, b) in loads.iter().zip(&no_foot_loads) {
                    let last = a.len() - 1;
                    for (k, tol) in [(3, 5.0), (4, 5.0), (5, 5.0), (last, 100.0)] {
                        let (x, y) = (a[k], b[k]);
                        assert!(
                            (x - y).abs() <= tol,
                            "no foot, column {k}, t={}: {x} vs {y}",
                            a[0]
                        );
                    }
                }
                let (_, sto_joints) = shared(&p("s.sto.ergo"), "sto");
                assert_eq!(sto_joints.len(), shared_joints.len());
                for (a, b) in shared_joints.iter().zip(&sto_joints) {
                    for (x, y) in a[2..].iter().zip(&b[2..]) {
                        assert!((x - y).abs() <= 1e-5, "t={}: {x} vs {y}", a[0]);
                    }
                }
            }
        }
    }

    /// A simulated session written to a file analyses within #4's figures, both ways;
    /// a truncated copy still analyses up to the damage.
    #[test]
    fn a_simulated_session_analyses_within_the_figures() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("stoop.ergo");
        let f = file.to_str().unwrap();
        let (ok, _, err) = ergostream(&[
            "simulate",
            "--task",
            "stoop-asymmetric-close",
            "--count",
            "650",
            "--out",
            f,
        ]);
        assert!(ok, "{err}");
        for mode in ["--offline", "--live"] {
            let out = dir.path().join(mode.trim_start_matches('-'));
            let (ok, stdout, err) = ergostream(&["analyze", f, mode, "--out", out.to_str().unwrap()]);
            assert!(ok, "{err}");
            let pct = rmse_percent(&stdout);
            assert!(pct <= 5.0, "{mode}: extension RMSE {pct} % of the peak\n{stdout}");
            let lifts = std::fs::read_to_string(out.join("lifts.csv")).unwrap();
            assert_eq!(lifts.lines().count(), 2, "one lift: {lifts}");
            let loads = std::fs::read_to_string(out.join("loads.csv")).unwrap();
            assert!(loads.lines().count() > 500);
            assert!(loads.lines().next().unwrap().contains("l5s1_extension"));
            let mot = std::fs::read_to_string(out.join("joints.mot")).unwrap();
            let header: Vec<&str> = mot.lines().take_while(|l| *l != "endheader").collect();
            assert!(header.contains(&"inDegrees=yes"));
            let rows = mot.lines().skip_while(|l| *l != "endheader").skip(2).count();
            assert_eq!(format!("nRows={rows}"), header[2]);
        }
        // Cut the file in the middle of a record.
        let bytes = std::fs::read(&file).unwrap();
        let cut = dir.path().join("cut.ergo");
        std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3 + 7]).unwrap();
        let out = dir.path().join("cut");
        let (ok, stdout, err) =
            ergostream(&["analyze", cut.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        assert!(ok, "{err}");
        assert!(
            err.contains("cut short") && err.contains("records before it are valid"),
            "{err}"
        );
        assert!(stdout.contains("frames"));
        let (ok, stdout, _) = ergostream(&["inspect", cut.to_str().unwrap()]);
        assert!(ok && stdout.contains("damaged: "), "{stdout}");
    }
}

mod opensense {
    use ergostream::session::interchange::{derive_rates, parse_map, World};
    use ergostream::session::opensim::{read_orientations, write_orientations};
    use ergostream::session::orientation_csv;
    use ergostream_proto::{ImuFrame, SensorSite};

    fn frames() -> Vec<ImuFrame> {
        use ergostream::simulate::SimConfig;
        let args = SimConfig::offline(
            "squat-asymmetric-close",
            ergostream::sim::suit::Noise::Typical,
            1,
            ergostream::model::spec::BodySpec::default(),
        );
        let mut s = ergostream::simulate::Session::new(&args).unwrap();
        (0..400u64)
            .filter_map(|k| s.step(0, k, 1_000_000_000 + k * 10_000_000).unwrap().0)
            .collect()
    }

    /// Export then import gives the same frames (orientations to 1e-6, gaps and
    /// missing samples kept), in either world convention.
    #[test]
    fn orientation_tables_round_trip() {
        let original = frames();
        for world in [World::YUp, World::ZUp] {
            let mut text = Vec::new();
            write_orientations(&original, 100.0, world, &mut text).unwrap();
            let text = String::from_utf8(text).unwrap();
            let imported = read_orientations(text.as_bytes(), "t.sto", world, &[], 1, None).unwrap();
            assert!(imported.ignored.is_empty() && imported.duplicate_rows == 0);
            assert_eq!(imported.rate_hz, 100.0);
            let back = imported.frames;
            assert_eq!(back.len(), original.len());
            let mut worst = 0.0f64;
            let (a0, b0) = (&original[0], &back[0]);
            for (a, b) in original.iter().zip(&back) {
                // Times and sequence numbers relative to the first frame.
                assert_eq!(a.sequence - a0.sequence, b.sequence - b0.sequence);
                let (ta, tb) = (a.timestamp_ns - a0.timestamp_ns, b.timestamp_ns - b0.timestamp_ns);
                assert!(ta.abs_diff(tb) <= 1, "{ta} vs {tb}");
                assert_eq!(a.valid_mask, b.valid_mask);
                for i in 0..16 {
                    if a.valid_mask & (1 << i) == 0 {
                        continue;
                    }
                    let (p, q) = (a.samples[i].orientation_wxyz, b.samples[i].orientation_wxyz);
                    let same: f32 = (0..4).map(|k| (p[k] - q[k]).abs()).fold(0.0, f32::max);
                    let flipped: f32 = (0..4).map(|k| (p[k] + q[k]).abs()).fold(0.0, f32::max);
                    worst = worst.max(same.min(flipped) as f64);
                }
            }
            assert!(worst <= 1e-6, "{world:?}: {worst:e}");
        }
    }

    #[test]
    fn bad_tables_name_line_and_column() {
        let good = "DataRate=100\nendheader\ntime\tpelvis_imu\ttorso_imu\n0.00\t1,0,0,0\t1,0,0,0\n";
        assert!(read_orientations(good.as_bytes(), "t.sto", World::YUp, &[], 1, None).is_ok());
        let cases = [
            (
                "time\tpelvis_imu\n0.00\t1,0,0,0\n",
                "t.sto:1: header: no `endheader` line",
            ),
            (
                "endheader\ntime\tpelvis_imu\n0.00\t1,0,0\n",
                "t.sto:3: pelvis_imu: `1,0,0` has 3 numbers, not 4",
            ),
            (
                "endheader\ntime\tpelvis_imu\n0.00\t2,0,0,0\n",
                "t.sto:3: pelvis_imu: quaternion norm 2 is not 1",
            ),
            (
                "endheader\ntime\tpelvis_imu\nzero\t1,0,0,0\n",
                "t.sto:3: time: `zero` is not a number",
            ),
            (
                "endheader\ntime\tpelvis_imu\n0.00\t1,0,0,0\t1\n",
                "t.sto:3: row: 3 cells for 2 columns",
            ),
            (
                "endheader\ntime\tpelvis_imu\n0.01\t1,0,0,0\n0.00\t1,0,0,0\n",
                "t.sto:4: time: 0 does not follow 0.01",
            ),
            (
                "endheader\nt\tpelvis_imu\n",
                "t.sto:2: t: the first column must be `time`",
            ),
            (
                "DataRate=50\nendheader\n",
                "t.sto:3: header: no column names after `endheader`",
            ),
            (
                "endheader\ntime\tknee\n0\t1,0,0,0\n",
                "t.sto:2: header: no column names one of our sensors",
            ),
            (
                "\u{feff}DataRate=1000000\nendheader\ntime\tpelvis_imu\n0\t1,0,0,0\n0.01\t1,0,0,0\n",
                "t.sto:3: time: the stated rate 1000000 Hz disagrees with the time column's 100 Hz",
            ),
        ];
        for (text, want) in cases {
            let e = read_orientations(text.as_bytes(), "t.sto", World::YUp, &[], 1, None)
                .unwrap_err()
                .to_string();
            assert_eq!(e, want);
        }
        // A mapped column name, and an unknown one that is ignored and listed.
        let map = parse_map("back_sensor = t3  # our T3\n", "m.txt").unwrap();
        let text = "endheader\ntime\tback_sensor\twrist_x\n0.00\t1,0,0,0\t1,0,0,0\n";
        let imported = read_orientations(text.as_bytes(), "t.sto", World::ZUp, &map, 1, Some(100.0)).unwrap();
        assert_eq!(imported.frames[0].valid_mask, 1 << SensorSite::T3 as u32);
        assert_eq!(imported.ignored, vec!["wrist_x".to_string()]);
        assert_eq!(
            parse_map("x = elbow\n", "m.txt").unwrap_err().to_string(),
            "m.txt:1: x: unknown sensor `elbow`"
        );
    }

    /// The largest difference between two frames' orientations (either sign of the
    /// quaternion), angular rates and free accelerations.
    fn frame_difference(a: &ImuFrame, b: &ImuFrame) -> [f64; 3] {
        let mut worst = [0.0f64; 3];
        for i in 0..16 {
            if a.valid_mask & (1 << i) == 0 {
                continue;
            }
            let (p, q) = (&a.samples[i], &b.samples[i]);
            let (u, v) = (p.orientation_wxyz, q.orientation_wxyz);
            let same = (0..4).map(|k| (u[k] - v[k]).abs()).fold(0.0, f32::max);
            let flipped = (0..4).map(|k| (u[k] + v[k]).abs()).fold(0.0, f32::max);
            let rate = (0..3)
                .map(|k| (p.gyro_sensor[k] - q.gyro_sensor[k]).abs())
                .fold(0.0, f32::max);
            let acc = (0..3)
                .map(|k| (p.free_acc_world[k] - q.free_acc_world[k]).abs())
                .fold(0.0, f32::max);
            worst[0] = worst[0].max(same.min(flipped) as f64);
            worst[1] = worst[1].max(rate as f64);
            worst[2] = worst[2].max(acc as f64);
        }
        worst
    }

    /// CSV export then import gives the same frames: orientations, angular rates and
    /// free accelerations to 1e-6, gaps and missing samples kept, the hand load's
    /// changes at their rows, the rate from the comment; in either world convention.
    #[test]
    fn orientation_csv_round_trips() {
        let original = frames();
        let t0 = original[0].timestamp_ns;
        let loads = [(t0 + 1_234_567_890, 10.0), (t0 + 3_000_000_000, 0.0)];
        for world in [World::ZUp, World::YUp] {
            let mut text = Vec::new();
            orientation_csv::write(&original, &loads, 100.0, world, &mut text).unwrap();
            let text = String::from_utf8(text).unwrap();
            let imported = orientation_csv::read(text.as_bytes(), "t.csv", None, &[], 1, None).unwrap();
            assert!(imported.ignored.is_empty() && imported.duplicate_rows == 0);
            assert_eq!(imported.rate_hz, 100.0);
            let flagged = ergostream_proto::status::GYRO_DERIVED | ergostream_proto::status::NO_FREE_ACC;
            assert!(imported
                .frames
                .iter()
                .all(|f| f.samples.iter().all(|s| s.status & flagged == 0)));
            let back = &imported.frames;
            assert_eq!(back.len(), original.len());
            let mut worst = [0.0f64; 3];
            for (a, b) in original.iter().zip(back) {
                assert_eq!(a.sequence - original[0].sequence, b.sequence - back[0].sequence);
                assert_eq!(a.valid_mask, b.valid_mask);
                let d = frame_difference(a, b);
                (0..3).for_each(|k| worst[k] = worst[k].max(d[k]));
            }
            assert!(worst.iter().all(|w| *w <= 1e-6), "{world:?}: {worst:?}");
            // Each change lands on the first row at or after it.
            let row_of = |t: u64| original.iter().position(|f| f.timestamp_ns >= t).unwrap();
            let b0 = back[0].timestamp_ns;
            let got: Vec<(usize, f64)> = imported
                .hand_loads
                .iter()
                .map(|&(t, kg)| (back.iter().position(|f| f.timestamp_ns == t).unwrap(), kg))
                .collect();
            assert_eq!(
                got,
                vec![(0, 0.0), (row_of(loads[0].0), 10.0), (row_of(loads[1].0), 0.0)]
            );
            assert!(b0 > 0);
        }
    }

    #[test]
    fn bad_csv_tables_name_line_and_column() {
        let read =
            |text: &str| orientation_csv::read(text.as_bytes(), "t.csv", Some(World::ZUp), &[], 1, None);
        let q = "waist_qw,waist_qx,waist_qy,waist_qz";
        let good =
            format!("# from another system\ntime_s,{q},extra\n0.00,1,0,0,0,x\n0.01,,,,,x\n0.02,1,0,0,0,x\n");
        let ok = read(&good).unwrap();
        assert_eq!(ok.rate_hz, 100.0);
        assert_eq!(ok.ignored, vec!["extra".to_string()]);
        let masks: Vec<u32> = ok.frames.iter().map(|f| f.valid_mask).collect();
        assert_eq!(
            masks,
            vec![1 << SensorSite::Waist as u32, 0, 1 << SensorSite::Waist as u32]
        );
        let cases = [
            (
                "time_s,waist_qw,waist_qx,waist_qy\n0,1,0,0\n".to_string(),
                "t.csv:1: waist_qz: missing: sensor waist needs all of _qw, _qx, _qy, _qz",
            ),
            (
                format!("t,{q}\n0,1,0,0,0\n"),
                "t.csv:1: header: no `time_s` column",
            ),
            (
                format!("# rate_hz=100\ntime_s,{q}\n0,1,0,zero,0\n"),
                "t.csv:3: waist_qy: `zero` is not a number",
            ),
            (
                format!("# rate_hz=100\ntime_s,{q}\n0,2,0,0,0\n"),
                "t.csv:3: waist_qw: quaternion norm 2 is not 1",
            ),
            (
                format!("time_s,{q}\n0.01,1,0,0,0\n0.00,1,0,0,0\n"),
                "t.csv:3: time_s: 0 does not follow 0.01",
            ),
            (
                format!("# rate_hz=100\ntime_s,{q},waist_gx\n0,1,0,0,0,0\n"),
                "t.csv:2: waist_gy: missing: the angular velocity needs all three axes",
            ),
            (
                format!("# rate_hz=100\ntime_s,{q},waist_gx,waist_gy,waist_gz\n0,1,0,0,0,0,,0\n"),
                "t.csv:3: waist_gy: missing (give all three axes or none)",
            ),
            (
                format!("# rate_hz=fast\ntime_s,{q}\n0,1,0,0,0\n"),
                "t.csv:1: rate_hz: `fast` is not a positive rate",
            ),
            (
                format!("time_s,{q},hand_load_kg\n0,1,0,0,0,-3\n0.01,1,0,0,0,0\n"),
                "t.csv:2: hand_load_kg: `-3` is not a hand load in kg (0-500)",
            ),
            (
                format!("time_s,{q}\n0,1,0,0,0\n"),
                "t.csv:1: time_s: too few rows to tell the rate: give --rate",
            ),
            (
                format!("time_s,{q},pelvis_imu_qw\n0,1,0,0,0,1\n"),
                "t.csv:1: pelvis_imu_qw: sensor waist already has columns `waist_*`",
            ),
            (
                format!("# rate_hz=100\ntime_s,{q}\n0,1,0,0\n"),
                "t.csv:3: row: 4 cells for 5 columns",
            ),
        ];
        for (text, want) in cases {
            let e = read(&text).unwrap_err().to_string();
            assert!(e.starts_with(want), "{e}\nwanted {want}");
        }
        let more = [
            (
                format!("# rate_hz=100\ntime_s,{q}\n0,1,0,,0\n"),
                "t.csv:3: waist_qw: a partly missing quaternion",
            ),
            (
                format!("# rate_hz=50\ntime_s,{q}\n0,1,0,0,0\n0.01,1,0,0,0\n"),
                "t.csv:2: time_s: the stated rate 50 Hz disagrees with the time column's 100 Hz",
            ),
            (
                format!("\u{feff}\n# x\n\ntime_s,{q}\n0,1,0,0,0\n-1,1,0,0,0\n"),
                "t.csv:6: time_s: -1 does not follow 0",
            ),
        ];
        for (text, want) in more {
            let e = read(&text).unwrap_err().to_string();
            assert!(e.starts_with(want), "{e}\nwanted {want}");
        }
        // Epoch times count from the first row; 60 Hz in milliseconds is still 60 Hz;
        // a rate triple left empty on one row is derived for that sample only.
        let rows: String = (0..120)
            .map(|k| {
                format!(
                    "{:.3},1,0,0,0,{}\n",
                    1.7e9 + k as f64 / 60.0,
                    if k == 7 { ",," } else { "0,0,0" }
                )
            })
            .collect();
        let t = read(&format!("time_s,{q},waist_gx,waist_gy,waist_gz\n{rows}")).unwrap();
        assert_eq!((t.rate_hz, t.frames.len(), t.duplicate_rows), (60.0, 120, 0));
        assert_eq!(t.frames[119].sequence, 119);
        let derived: Vec<u64> = t
            .frames
            .iter()
            .filter(|f| {
                f.samples[SensorSite::Waist as usize].status & ergostream_proto::status::GYRO_DERIVED != 0
            })
            .map(|f| f.sequence)
            .collect();
        assert_eq!(derived, vec![7]);
        // Clock jitter of ±3 ms at 100 Hz, with a stated rate 3 % off or none: no row
        // dropped, no gap invented; a real gap of 2 periods stays.
        let rows: String = (0..300)
            .filter(|k| *k != 150)
            .map(|k| format!("{:.4},1,0,0,0\n", k as f64 * 0.01 + [0.003, -0.003, 0.0][k % 3]))
            .collect();
        for stated in ["# rate_hz=97\n", ""] {
            let t = read(&format!("{stated}time_s,{q}\n{rows}")).unwrap();
            assert_eq!((t.frames.len(), t.duplicate_rows), (299, 0));
            let steps: Vec<u64> = t
                .frames
                .windows(2)
                .map(|w| w[1].sequence - w[0].sequence)
                .collect();
            assert_eq!(steps.iter().filter(|s| **s != 1).collect::<Vec<_>>(), vec![&2]);
        }
        // A mapped prefix.
        let map = parse_map("back = t3\n", "m.txt").unwrap();
        let text = "time_s,back_qw,back_qx,back_qy,back_qz\n0,1,0,0,0\n";
        let one =
            orientation_csv::read(text.as_bytes(), "t.csv", Some(World::ZUp), &map, 1, Some(60.0)).unwrap();
        assert_eq!(
            (one.frames[0].valid_mask, one.rate_hz),
            (1 << SensorSite::T3 as u32, 60.0)
        );
    }

    /// Rates derived from orientations: exact for a constant body rate (to the f32
    /// quaternions' resolution), and within the central difference's truncation bound
    /// dt^2 |w''| / 3 for an oscillation; one-sided at a gap.
    #[test]
    fn derived_rates_match_closed_forms() {
        use nalgebra::{UnitQuaternion, Vector3};
        let dt = 0.01;
        let frame = |k: u64, r: UnitQuaternion<f64>| {
            let mut f = ImuFrame {
                sequence: k,
                timestamp_ns: 1_000_000_000 + k * 10_000_000,
                valid_mask: 1,
                ..Default::default()
            };
            f.samples[0].orientation_wxyz = [r.w as f32, r.i as f32, r.j as f32, r.k as f32];
            f.samples[0].status = ergostream_proto::status::GYRO_DERIVED;
            f
        };
        // Constant body rate w: R(t) = R0 exp(t [w]).
        let w = Vector3::new(0.7, -1.9, 2.4);
        let r0 = UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1);
        let mut fs: Vec<ImuFrame> = (0..100)
            .filter(|k| *k != 50)
            .map(|k| frame(k, r0 * UnitQuaternion::from_scaled_axis(w * (k as f64 * dt))))
            .collect();
        derive_rates(&mut fs, 100.0);
        for f in &fs {
            let g = Vector3::from(f.samples[0].gyro_sensor.map(f64::from));
            assert!((g - w).norm() <= 2e-4, "seq {}: {g:?}", f.sequence);
            assert_ne!(f.samples[0].status & ergostream_proto::status::GYRO_DERIVED, 0);
        }
        // Oscillation about a fixed axis: w(t) = a W cos(W t).
        let (a, big_w) = (0.8, std::f64::consts::TAU * 1.5);
        let axis = Vector3::new(1.0, 2.0, -2.0).normalize();
        let mut fs: Vec<ImuFrame> = (0..200)
            .map(|k| {
                frame(
                    k,
                    UnitQuaternion::from_scaled_axis(axis * a * (big_w * k as f64 * dt).sin()),
                )
            })
            .collect();
        derive_rates(&mut fs, 100.0);
        let bound = dt * dt * a * big_w.powi(3) / 3.0 + 2e-4;
        for (k, f) in fs.iter().enumerate().skip(1).take(198) {
            let want = axis * a * big_w * (big_w * k as f64 * dt).cos();
            let g = Vector3::from(f.samples[0].gyro_sensor.map(f64::from));
            assert!(
                (g - want).norm() <= bound,
                "k {k}: {:e} > {bound:e}",
                (g - want).norm()
            );
        }
    }
}
