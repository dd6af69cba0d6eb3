//! `analyze` (and `inspect`): sessions whose records are whole (valid CRCs) but whose
//! frames the live frame checks reject, long sessions in windows, and whole sessions
//! against the figures (the shipped ones, exported tables, a simulated one).

mod common;

use std::path::Path;

use common::procs::{ergostream, Prefix};
use ergostream::ergo::format::{Header, Record, SessionWriter};
use ergostream_proto::{ImuFrame, SensorSite};

/// `n` frames of a simulated squat (a still N-pose first, 2 s), 100 Hz.
fn simulated(n: u64) -> Vec<ImuFrame> {
    use ergostream::sim::publish::{SimConfig, Simulation};
    let config = SimConfig::offline(
        "squat-asymmetric-close",
        ergostream::sim::suit::Noise::Typical,
        1,
        ergostream::model::spec::BodySpec::default(),
    );
    let mut s = Simulation::new(&config).unwrap();
    (0..n)
        .filter_map(|k| s.step(0, k, 1_000_000_000 + k * 10_000_000).unwrap().0)
        .collect()
}

/// A session file of `frames` in this order, written by the library's writer.
fn write_session(path: &Path, frames: &[ImuFrame]) {
    let header = Header::new(1, "paper", "test", 100.0);
    let file = std::fs::File::create(path).unwrap();
    let mut w = SessionWriter::new(std::io::BufWriter::new(file), &header).unwrap();
    for f in frames {
        w.write(&Record::Imu(Box::new(*f))).unwrap();
    }
    w.flush().unwrap();
}

fn run(prefix: &Prefix, args: &[&str]) -> (bool, String, String) {
    let o = ergostream(prefix, args).output().unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// Damage of one kind to frame `k` of `frames` (in file order).
fn damage(frames: &mut [ImuFrame], k: usize, kind: &str) {
    match kind {
        "nan" => frames[k].samples[3].orientation_wxyz[0] = f32::NAN,
        "not-unit" => frames[k].samples[0]
            .orientation_wxyz
            .iter_mut()
            .for_each(|v| *v *= 1.01),
        "backward" => frames[k].timestamp_ns = frames[k - 1].timestamp_ns - 10_000_000,
        "reordered" => frames.swap(k, k + 1),
        "mask" => frames[k].valid_mask |= 1 << 20,
        other => panic!("{other}"),
    }
}

/// What each kind of damage at file frame `k` of `frames` is reported as: the reason,
/// and what the offender's line names.
fn reported(kind: &str, k: usize, frames: &[ImuFrame]) -> (&'static str, String) {
    let t = |k: usize| format!("frame {k} (sequence {k}, {}.{:02} s)", k / 100, k % 100);
    match kind {
        "nan" => (
            "not finite",
            format!(
                "{}: {}: `orientation_wxyz` is not finite",
                t(k),
                SensorSite::ALL[3].name()
            ),
        ),
        "not-unit" => (
            "not a unit quaternion",
            format!("{}: {}: quaternion norm 1.01", t(k), SensorSite::ALL[0].name()),
        ),
        // Two periods before the frame's own time.
        "backward" => (
            "time backward",
            format!(
                "frame {k} (sequence {k}, {}.{:02} s): timestamp",
                (k - 2) / 100,
                (k - 2) % 100
            ),
        ),
        // File frame k + 1 holds sequence k, after k + 1.
        "reordered" => (
            "out of order",
            format!(
                "frame {} (sequence {k}, {}.{:02} s): sequence {k} after {}",
                k + 1,
                k / 100,
                k % 100,
                k + 1
            ),
        ),
        "mask" => (
            "unknown sensor bits",
            format!("{}: valid mask {:#x}", t(k), frames[k].valid_mask),
        ),
        other => panic!("{other}"),
    }
}

const KINDS: [&str; 5] = ["nan", "not-unit", "backward", "reordered", "mask"];

/// A session with one frame of each kind of damage after the N-pose: `inspect`
/// reports the frame checks' counts per reason and each offender (frame, sequence,
/// time, sensor, field); `analyze` runs, says which frames it rejected and why.
#[test]
fn damaged_frames_are_named_by_inspect_and_analyze() {
    let prefix = Prefix::new("damaged_frames");
    let dir = tempfile::tempdir().unwrap();
    let mut frames = simulated(400);
    assert_eq!(frames.len(), 400);
    let at = [250, 260, 270, 280, 290];
    for (kind, k) in KINDS.iter().zip(at) {
        damage(&mut frames, k, kind);
    }
    let file = dir.path().join("damaged.ergo");
    write_session(&file, &frames);
    let f = file.to_str().unwrap();
    let (ok, stdout, stderr) = run(&prefix, &["inspect", f]);
    assert!(ok, "{stderr}");
    assert!(stdout.contains("5 of 400 frames rejected"), "{stdout}");
    for (kind, k) in KINDS.iter().zip(at) {
        let (reason, line) = reported(kind, k, &frames);
        assert!(
            stdout.contains(&format!("1 {reason}")),
            "no `1 {reason}` in\n{stdout}"
        );
        assert!(stdout.contains(&line), "no `{line}` in\n{stdout}");
    }
    let out = dir.path().join("out");
    let (ok, stdout, stderr) = run(
        &prefix,
        &["analyze", f, "--no-plot", "--out", out.to_str().unwrap()],
    );
    assert!(ok, "{stderr}");
    assert!(stdout.contains("(5 skipped)"), "{stdout}");
    for (kind, k) in KINDS.iter().zip(at) {
        let (reason, line) = reported(kind, k, &frames);
        assert!(
            stdout.contains(&format!("1 {reason}")),
            "no `1 {reason}` in\n{stdout}"
        );
        assert!(stdout.contains(&line), "no `{line}` in\n{stdout}");
    }
}

/// A whole session damaged one way (every frame but the first rejected): `analyze`
/// finds no output and says that the frame checks rejected the frames, with the
/// reason and the first offender, not only that there was no still N-pose; `inspect`
/// counts them.
#[test]
fn a_session_whose_frames_are_all_rejected_is_not_called_unstill() {
    let prefix = Prefix::new("all_rejected");
    let dir = tempfile::tempdir().unwrap();
    let clean = simulated(300);
    for kind in KINDS {
        let mut frames = clean.clone();
        match kind {
            // Time runs backward from the first frame on, or the frames come last
            // first: every frame after the first is out of place (but the last, of
            // sequence 0, which starts a new stream).
            "backward" => {
                let (t0, n) = (frames[0].timestamp_ns, frames.len() as u64);
                for (k, f) in frames.iter_mut().enumerate() {
                    f.timestamp_ns = t0 + (n - 1 - k as u64) * 10_000_000;
                }
            }
            "reordered" => frames.reverse(),
            _ => (1..frames.len()).for_each(|k| damage(&mut frames, k, kind)),
        }
        let file = dir.path().join(format!("{kind}.ergo"));
        write_session(&file, &frames);
        let f = file.to_str().unwrap();
        let rejected = if kind == "reordered" { 298 } else { 299 };
        let (reason, first) = match kind {
            // Times count from the first frame of the file.
            "reordered" => (
                "out of order",
                "frame 1 (sequence 298, -0.01 s): sequence 298 after 299".to_string(),
            ),
            "backward" => (
                "time backward",
                "frame 1 (sequence 1, -0.01 s): timestamp".to_string(),
            ),
            _ => reported(kind, 1, &frames),
        };
        let out = dir.path().join(kind);
        let (ok, stdout, stderr) = run(
            &prefix,
            &["analyze", f, "--no-plot", "--out", out.to_str().unwrap()],
        );
        assert!(!ok, "{kind}: {stdout}");
        for want in [
            format!("{rejected} of 300 frames rejected by the frame checks"),
            format!("{rejected} {reason}"),
            first.clone(),
        ] {
            assert!(stderr.contains(&want), "{kind}: no `{want}` in\n{stderr}");
        }
        assert!(!out.exists(), "{kind}: outputs written for no output");
        let (ok, stdout, stderr) = run(&prefix, &["inspect", f]);
        assert!(ok, "{stderr}");
        for want in [
            format!("{rejected} of 300 frames rejected"),
            format!("{rejected} {reason}"),
            first,
        ] {
            assert!(stdout.contains(&want), "{kind}: no `{want}` in\n{stdout}");
        }
    }
}

/// `n` frames of the simulated squat with the hand-load changes (sensor time ns, kg),
/// frames `gaps` left out.
fn simulated_with_loads(n: u64, gaps: &[std::ops::Range<u64>]) -> (Vec<ImuFrame>, Vec<(u64, f64)>) {
    use ergostream::sim::publish::{SimConfig, Simulation};
    let config = SimConfig::offline(
        "squat-asymmetric-close",
        ergostream::sim::suit::Noise::Typical,
        2,
        ergostream::model::spec::BodySpec::default(),
    );
    let mut s = Simulation::new(&config).unwrap();
    let (mut frames, mut loads) = (Vec::new(), Vec::<(u64, f64)>::new());
    for k in 0..n {
        let t = 1_000_000_000 + k * 10_000_000;
        let (frame, truth) = s.step(0, k, t).unwrap();
        if loads.last().map(|l| l.1) != Some(truth.hand_load_kg) {
            loads.push((t, truth.hand_load_kg));
        }
        if let Some(f) = frame.filter(|_| !gaps.iter().any(|g| g.contains(&k))) {
            frames.push(f);
        }
    }
    (frames, loads)
}

/// A long stretch filtered zero-phase in windows (cut ends `margin` from their
/// outputs) gives the rows and alerts of filtering it whole, to rounding: angles
/// within 1e-12 rad, moments within 1e-9 N m, compression within 1e-8 N, the same
/// alerts; with a short interpolated gap and a long gap (a new stretch) in it, and
/// hand-load changes. Windowed, rows come out as the frames go in, never more than a
/// window's at once.
#[test]
fn zero_phase_windows_agree_with_the_whole_stretch() {
    use ergostream::pipeline::monitor::Alert;
    use ergostream::pipeline::recording_run::{Filtering, RecordingRun, Row};
    use ergostream::pipeline::PipelineConfig;
    let model = common::paper();
    let (frames, loads) = simulated_with_loads(5200, &[2000..2040, 3500..3700]);
    let config = PipelineConfig::default();
    // Rows, alerts, most rows out after one frame, rows out before the end.
    let run = |core: usize| -> (Vec<Row>, Vec<Alert>, usize, usize) {
        let mut run = RecordingRun::new(&model, config, Filtering::ZeroPhase).unwrap();
        run.zero_phase().unwrap().set_window(core);
        let (mut rows, mut alerts, mut most) = (Vec::new(), Vec::new(), 0);
        let mut next_load = 0;
        for f in &frames {
            while loads.get(next_load).is_some_and(|l| l.0 <= f.timestamp_ns) {
                run.hand_load(loads[next_load].0, loads[next_load].1);
                next_load += 1;
            }
            run.frame(&model, f).unwrap();
            most = most.max(run.rows.len());
            rows.append(&mut run.rows);
            alerts.append(&mut run.alerts);
        }
        let before_end = rows.len();
        run.finish(&model).unwrap();
        rows.append(&mut run.rows);
        alerts.append(&mut run.alerts);
        (rows, alerts, most, before_end)
    };
    let (whole, whole_alerts, _, _) = run(usize::MAX);
    let core = 300;
    let (windowed, windowed_alerts, most, before_end) = run(core);
    let margin = RecordingRun::new(&model, config, Filtering::ZeroPhase)
        .unwrap()
        .zero_phase()
        .unwrap()
        .window()
        .0;
    assert!(margin > 800 && margin < 1000, "margin {margin}");
    assert!(whole.len() > 4000, "{} rows", whole.len());
    assert!(
        before_end > whole.len() - core - margin,
        "{before_end} of {} rows before the end",
        whole.len()
    );
    // At most a window's outputs at once (a stretch's end: its last window and margin).
    assert!(most <= core + margin, "{most} rows at once");
    assert_eq!(windowed.len(), whole.len());
    let mut worst = [0.0f64; 3];
    for (a, b) in whole.iter().zip(&windowed) {
        assert_eq!(
            (a.sequence, a.time_ns, a.hand_load_kg),
            (b.sequence, b.time_ns, b.hand_load_kg)
        );
        let max = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
        worst[0] = worst[0].max(max(&a.q, &b.q));
        worst[1] = worst[1].max(max(&a.named, &b.named));
        worst[2] = worst[2].max((a.compression_n - b.compression_n).abs());
    }
    println!(
        "windowed against whole: angles {:.1e} rad, moments {:.1e} N m, compression {:.1e} N",
        worst[0], worst[1], worst[2]
    );
    assert!(
        worst[0] <= 1e-12 && worst[1] <= 1e-9 && worst[2] <= 1e-8,
        "{worst:?}"
    );
    assert!(!whole_alerts.is_empty());
    assert_eq!(windowed_alerts.len(), whole_alerts.len());
    for (a, b) in whole_alerts.iter().zip(&windowed_alerts) {
        assert_eq!(
            (a.phase, a.quantity, a.severity, a.start_ns, a.end_ns),
            (b.phase, b.quantity, b.severity, b.start_ns, b.end_ns)
        );
        assert!((a.peak - b.peak).abs() <= 1e-8 && (a.impulse - b.impulse).abs() <= 1e-8);
    }
}

/// Peak resident memory of a finished child, kB.
fn peak_rss_kb(child: std::process::Child) -> (bool, i64) {
    let mut status = 0;
    // SAFETY: an all-zero rusage is valid; wait4 fills it for our own child.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let pid = child.id() as libc::pid_t;
    // SAFETY: waits for (and reaps) this child, which nothing else waits for.
    let r = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    assert_eq!(r, pid, "wait4: {}", std::io::Error::last_os_error());
    (
        libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0,
        usage.ru_maxrss,
    )
}

/// `inspect` and `analyze` read a session record by record: their peak memory does
/// not grow with it. 120 000 frames (20 min, 84 MB) of a subject who never stands
/// still (so the frames are read and checked, cheaply, without calibrating) stay
/// under 40 MB, where holding the frames alone takes 84 MB.
#[test]
fn long_sessions_are_read_in_bounded_memory() {
    let prefix = Prefix::new("bounded_memory");
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("long.ergo");
    let header = Header::new(1, "paper", "test", 100.0);
    let mut w = SessionWriter::new(
        std::io::BufWriter::new(std::fs::File::create(&file).unwrap()),
        &header,
    )
    .unwrap();
    let mut f = ImuFrame {
        valid_mask: 0xffff,
        ..Default::default()
    };
    for s in &mut f.samples {
        s.orientation_wxyz = [1.0, 0.0, 0.0, 0.0];
        s.gyro_sensor = [1.0, 0.0, 0.0];
    }
    let n = 120_000u64;
    for k in 0..n {
        f.sequence = k;
        f.timestamp_ns = 1_000_000_000 + k * 10_000_000;
        w.write(&Record::Imu(Box::new(f))).unwrap();
    }
    w.flush().unwrap();
    drop(w);
    let bytes = std::fs::metadata(&file).unwrap().len();
    assert!(bytes > 80_000_000, "{bytes} bytes");
    let f = file.to_str().unwrap();
    let out = dir.path().join("out");
    for args in [
        vec!["inspect", f],
        vec!["analyze", f, "--out", out.to_str().unwrap()],
    ] {
        let child = ergostream(&prefix, &args)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        let (ok, kb) = peak_rss_kb(child);
        println!("{}: peak RSS {kb} kB", args[0]);
        // analyze finds no N-pose in this session and says so.
        assert_eq!(ok, args[0] == "inspect", "{}", args[0]);
        assert!(kb < 40_000, "{}: peak RSS {kb} kB", args[0]);
    }
}

/// `analyze` of whole sessions: the shipped ones, exported tables, a simulated one.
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
        use ergostream::analysis::plot::{CRITICAL_FILL, WARNING_FILL};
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
                assert_eq!(size, ergostream::analysis::plot::SIZE);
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
