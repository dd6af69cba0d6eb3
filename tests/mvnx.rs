//! Xsens MVNX import: fixtures written here from the MVN User Manual's MVNX layout,
//! imported by the binary and compared with what generated them; a simulated full suit
//! through MVNX analysed like the simulator's session; malformed files refused with
//! the byte offset and the field, in bounded memory.

mod common;

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use common::procs::Prefix;
use ergostream::model::mvn;
use ergostream_proto::{status, ImuFrame, SensorSite};
use nalgebra::{UnitQuaternion, Vector3};
use rand::Rng;

/// One normal frame: `index`, `time` (ms) and per sensor (in the file's label order)
/// the quaternion (sensor to global, scalar first) and the free acceleration (m/s²).
struct Frame {
    index: i64,
    time_ms: f64,
    sensors: Vec<([f32; 4], [f32; 3])>,
    /// What MVN writes beside: the segments' orientations (MVN's 23, segment to global)
    /// and per sensor the angular rate (rad/s) and acceleration (m/s², gravity
    /// included), both in the sensor frame, instead of the free acceleration. Without
    /// it, each sensor's segment takes the sensor's orientation.
    extra: Option<Extra>,
}

struct Extra {
    segments: Vec<[f32; 4]>,
    gyro_acc: Vec<([f32; 3], [f32; 3])>,
}

/// `n` numbers separated by spaces.
fn numbers(out: &mut String, values: impl IntoIterator<Item = f32>) {
    for (k, v) in values.into_iter().enumerate() {
        if k > 0 {
            out.push(' ');
        }
        // f32 `Display` is the shortest text that reads back as the same f32.
        write!(out, "{v}").unwrap();
    }
}

/// The head of an MVNX file, up to and including `<frames ...>` and the three
/// calibration frames, as the manual's appendix lays it out.
fn head(labels: &[&str], frame_rate: Option<&str>) -> String {
    head_with(labels, frame_rate, "4", None)
}

/// [`head`] of MVNX `version`, with an `npose` calibration frame of these segment
/// orientations (MVN's 23).
fn head_with(labels: &[&str], frame_rate: Option<&str>, version: &str, npose: Option<&[[f32; 4]]>) -> String {
    let mut o = String::new();
    o.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    o.push_str(
        "<mvnx xmlns=\"http://www.xsens.com/mvn/mvnx\" \
         xmlns:xsi=\"http://www.w3.org/2001/XMLSchema-instance\" version=\"",
    );
    o.push_str(version);
    o.push_str("\">\n");
    o.push_str("<mvn version=\"2022.0.1\" build=\"fixture\"/>\n<comment>written by the test</comment>\n");
    let rate = frame_rate.map_or(String::new(), |r| format!(" frameRate=\"{r}\""));
    writeln!(
        o,
        "<subject label=\"fixture\" torsoColor=\"#ea6852\"{rate} segmentCount=\"23\" \
         recDate=\"Mon Jan 01 00:00:00.000 2024\" originalFilename=\"fixture.mvn\" \
         configuration=\"FullBody\" userScenario=\"noLevel\" processingQuality=\"HD\">"
    )
    .unwrap();
    o.push_str("<comment></comment>\n<segments>\n");
    for (i, s) in mvn::SEGMENTS.iter().enumerate() {
        writeln!(
            o,
            "<segment label=\"{s}\" id=\"{}\">\n<points>\n<point label=\"p{s}\">\n<pos_b>0 0 0</pos_b>\n</point>\n</points>\n</segment>",
            i + 1
        )
        .unwrap();
    }
    o.push_str("</segments>\n<sensors>\n");
    for l in labels {
        writeln!(o, "<sensor label=\"{l}\"/>").unwrap();
    }
    o.push_str("</sensors>\n<joints>\n");
    o.push_str("<joint label=\"jL5S1\">\n<connector1>Pelvis/jL5S1</connector1>\n<connector2>L5/jL5S1</connector2>\n</joint>\n");
    o.push_str("</joints>\n");
    writeln!(
        o,
        "<frames segmentCount=\"23\" sensorCount=\"{}\" jointCount=\"22\">",
        labels.len()
    )
    .unwrap();
    let identity = vec!["1 0 0 0"; 23].join(" ");
    let zero = vec!["0 0 0"; 23].join(" ");
    for kind in ["identity", "tpose", "tpose-isb"] {
        writeln!(
            o,
            "<frame time=\"0\" tc=\"00:00:00:00\" ms=\"0\" type=\"{kind}\">\n<orientation>{identity}</orientation>\n<position>{zero}</position>\n</frame>"
        )
        .unwrap();
    }
    if let Some(segments) = npose {
        o.push_str("<frame time=\"0\" tc=\"00:00:00:00\" ms=\"0\" type=\"npose\">\n<orientation>");
        numbers(&mut o, segments.iter().flatten().copied());
        writeln!(o, "</orientation>\n<position>{zero}</position>\n</frame>").unwrap();
    }
    o
}

/// One normal frame with the segment data MVN writes beside the sensor data.
fn frame_text(f: &Frame) -> String {
    let mut o = String::new();
    writeln!(
        o,
        "<frame time=\"{}\" index=\"{}\" tc=\"00:00:00:00\" ms=\"{}\" type=\"normal\">",
        f.time_ms,
        f.index,
        1_700_000_000_000.0 + f.time_ms
    )
    .unwrap();
    let segments: Vec<[f32; 4]> = match &f.extra {
        Some(e) => e.segments.clone(),
        None => mvn::SEGMENTS
            .iter()
            .map(|s| {
                let k = mvn::SENSORS.iter().position(|l| l == s);
                match k.and_then(|k| f.sensors.get(k)) {
                    Some((q, _)) => {
                        let n = q.iter().map(|x| x * x).sum::<f32>().sqrt();
                        if n.is_finite() && n > 0.5 {
                            q.map(|x| x / n)
                        } else {
                            [1.0, 0.0, 0.0, 0.0]
                        }
                    }
                    None => [1.0, 0.0, 0.0, 0.0],
                }
            })
            .collect(),
    };
    let segment3 = vec!["0 0 0.9"; 23].join(" ");
    o.push_str("<orientation>");
    numbers(&mut o, segments.iter().flatten().copied());
    o.push_str("</orientation>\n");
    writeln!(o, "<position>{segment3}</position>").unwrap();
    writeln!(o, "<velocity>{segment3}</velocity>").unwrap();
    writeln!(o, "<footContacts>1 1 1 1</footContacts>").unwrap();
    match &f.extra {
        None => {
            o.push_str("<sensorFreeAcceleration>");
            numbers(&mut o, f.sensors.iter().flat_map(|s| s.1));
            o.push_str("</sensorFreeAcceleration>\n");
        }
        Some(e) => {
            o.push_str("<sensorAcceleration>");
            numbers(&mut o, e.gyro_acc.iter().flat_map(|s| s.1));
            o.push_str("</sensorAcceleration>\n<sensorAngularVelocity>");
            numbers(&mut o, e.gyro_acc.iter().flat_map(|s| s.0));
            o.push_str("</sensorAngularVelocity>\n");
        }
    }
    let field = vec!["0.3 0 -0.4"; f.sensors.len()].join(" ");
    writeln!(o, "<sensorMagneticField>{field}</sensorMagneticField>").unwrap();
    o.push_str("<sensorOrientation>");
    numbers(&mut o, f.sensors.iter().flat_map(|s| s.0));
    o.push_str("</sensorOrientation>\n");
    writeln!(o, "<jointAngle>{}</jointAngle>", vec!["0 0 0"; 22].join(" ")).unwrap();
    writeln!(o, "<centerOfMass>0 0 0.95</centerOfMass>").unwrap();
    o.push_str("</frame>\n");
    o
}

const TAIL: &str = "</frames>\n</subject>\n<securityCode code=\"0\"/>\n</mvnx>\n";

fn write_mvnx(path: &Path, labels: &[&str], frame_rate: Option<&str>, frames: impl Iterator<Item = Frame>) {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    w.write_all(head(labels, frame_rate).as_bytes()).unwrap();
    for f in frames {
        w.write_all(frame_text(&f).as_bytes()).unwrap();
    }
    w.write_all(TAIL.as_bytes()).unwrap();
    w.flush().unwrap();
}

/// Runs the binary; success, stdout, stderr.
fn ergostream(prefix: &Prefix, args: &[&str]) -> (bool, String, String) {
    let o = common::procs::ergostream(prefix, args).output().unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn quaternion_f32(q: &UnitQuaternion<f64>) -> [f32; 4] {
    [q.w as f32, q.i as f32, q.j as f32, q.k as f32]
}

/// A random unit quaternion, its components f32 (so the file holds them exactly).
fn random_quaternion(rng: &mut impl Rng) -> [f32; 4] {
    let v = Vector3::new(
        rng.gen_range(-3.0..3.0),
        rng.gen_range(-3.0..3.0),
        rng.gen_range(-3.0..3.0),
    );
    let q = UnitQuaternion::from_scaled_axis(v);
    // Either sign of the quaternion; the reader must keep it.
    let q = quaternion_f32(&q);
    if rng.gen_bool(0.5) {
        q.map(|x| -x)
    } else {
        q
    }
}

/// MVN's 17 sensors in its order, random orientations and free accelerations, a gap
/// of two frames and a missing (NaN) sample: imported and read back to 1e-6.
#[test]
fn a_fixture_imports_to_its_orientations() {
    let prefix = Prefix::new("mvnx_fixture");
    let dir = tempfile::tempdir().unwrap();
    let mut rng = common::rng(7);
    let labels = mvn::SENSORS;
    let mut frames = Vec::new();
    let mut index = 0;
    for k in 0..300 {
        if k == 100 {
            index += 2; // two frames lost
        }
        let sensors: Vec<_> = labels
            .iter()
            .map(|_| {
                let a = [(); 3].map(|_| rng.gen_range(-20.0f32..20.0));
                (random_quaternion(&mut rng), a)
            })
            .collect();
        frames.push(Frame {
            index: 40 + index,
            time_ms: (index * 1000 / 60) as f64,
            sensors,
            extra: None,
        });
        index += 1;
    }
    // One missing sample: the left hand in frame 10.
    let left_hand = labels.iter().position(|l| *l == "LeftHand").unwrap();
    frames[10].sensors[left_hand] = ([f32::NAN; 4], [f32::NAN; 3]);
    let file = dir.path().join("x.MVNX");
    let out = dir.path().join("x.ergo");
    let same = |f: &Frame| Frame {
        index: f.index,
        time_ms: f.time_ms,
        sensors: f.sensors.clone(),
        extra: None,
    };
    write_mvnx(&file, &labels, Some("60"), frames.iter().map(same));
    let (ok, _, err) = ergostream(
        &prefix,
        &["import", file.to_str().unwrap(), "--out", out.to_str().unwrap()],
    );
    assert!(ok, "{err}");
    assert!(
        err.contains("3 calibration frames (identity, tpose, tpose-isb) skipped"),
        "{err}"
    );
    assert!(err.contains("RightShoulder, LeftShoulder"), "{err}");
    assert!(err.contains("1 samples with a NaN quaternion"), "{err}");
    let s = ergostream::ergo::reader::read(&out).unwrap();
    assert_eq!(s.header.rate_hz, 60.0);
    let layout = &s.header.sensor_layout;
    assert_eq!(layout.len(), 15, "{layout:?}");
    assert!(!layout.iter().any(|n| n == "t3"));
    assert_eq!(s.frames.len(), frames.len());
    let mut worst = 0.0f64;
    for (f, want) in s.frames.iter().zip(&frames) {
        assert_eq!(f.sequence, (want.index - 40) as u64);
        assert_eq!(
            f.timestamp_ns,
            1_000_000_000 + (want.time_ms * 1e6).round() as u64
        );
        for (label, (q, a)) in labels.iter().zip(&want.sensors) {
            let Some(site) = mvn::site_of(label) else {
                continue;
            };
            let i = site as usize;
            if q[0].is_nan() {
                assert_eq!(f.valid_mask & (1 << i), 0, "{label}");
                continue;
            }
            assert_ne!(f.valid_mask & (1 << i), 0, "{label}");
            let got = &f.samples[i];
            assert_eq!(got.status & status::NO_FREE_ACC, 0);
            assert_ne!(got.status & status::GYRO_DERIVED, 0);
            for (x, y) in got.orientation_wxyz.iter().zip(q) {
                worst = worst.max((*x as f64 - *y as f64).abs());
            }
            for (x, y) in got.free_acc_world.iter().zip(a) {
                worst = worst.max((*x as f64 - *y as f64).abs());
            }
        }
    }
    assert!(worst <= 1e-6, "largest difference {worst}");
    println!("fixture: largest difference {worst:e}");
}

/// Rows of an `analyze` table with its header.
fn table(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
        .collect();
    (header, rows)
}

/// A session's frames as an MVNX file: the sensors of `mvn::SENSORS` in MVN's order,
/// the shoulder sensors turned from the chest's orientation, T3 left out.
fn session_as_mvnx(frames: &[ImuFrame], path: &Path) {
    let t0 = frames[0].timestamp_ns;
    let shoulder = |f: &ImuFrame, right: bool| -> [f32; 4] {
        let [w, x, y, z] = f.samples[SensorSite::Chest as usize]
            .orientation_wxyz
            .map(f64::from);
        let chest = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
        let side = if right { -1.0 } else { 1.0 };
        let q = chest * UnitQuaternion::from_euler_angles(0.0, 0.2, side * 1.2);
        quaternion_f32(&q)
    };
    let mvnx_frames = frames.iter().map(|f| Frame {
        index: f.sequence as i64,
        time_ms: (f.timestamp_ns - t0) as f64 * 1e-6,
        sensors: mvn::SENSORS
            .iter()
            .map(|label| match mvn::site_of(label) {
                Some(site) if f.valid_mask & (1 << site as usize) != 0 => {
                    let s = &f.samples[site as usize];
                    (s.orientation_wxyz, s.free_acc_world)
                }
                Some(_) => ([f32::NAN; 4], [f32::NAN; 3]),
                None => (shoulder(f, *label == "RightShoulder"), [0.0; 3]),
            })
            .collect(),
        extra: None,
    });
    write_mvnx(path, &mvn::SENSORS, Some("100"), mvnx_frames);
}

/// Max and RMS difference of one column of two `loads.csv` tables.
fn differences(
    a: &(Vec<String>, Vec<Vec<f64>>),
    b: &(Vec<String>, Vec<Vec<f64>>),
    column: &str,
) -> (f64, f64) {
    let k = a.0.iter().position(|c| c == column).unwrap();
    assert_eq!(b.0[k], column);
    assert_eq!(a.1.len(), b.1.len(), "{column}: rows");
    let d: Vec<f64> = a.1.iter().zip(&b.1).map(|(x, y)| x[k] - y[k]).collect();
    let max = d.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let rms = (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt();
    (max, rms)
}

/// A simulated full suit (noise-free) written as MVNX, imported and analysed with the
/// defaults, gives the simulator's L5/S1 loads for the same motion, offline and live,
/// on a symmetric and an asymmetric lift. MVNX has no hand-load records, so the
/// simulator's session is compared without its hand-load records. MVNX has no angular
/// rates, so they are derived: against the simulator's session with its rates (and
/// T3, which MVN lacks) dropped through our CSV the moments agree to the tables' last
/// digit (0.001 N m; the readers differ, the frames do not); against the session with
/// its measured rates within 0.1 N m and 2 N offline (the zero-phase analysis
/// differentiates filtered angles; measured 0.06 N m) and 1 N m and 20 N live (which
/// uses the rates; measured 0.34 N m).
#[test]
fn a_simulated_suit_through_mvnx_analyses_like_the_simulator() {
    let prefix = Prefix::new("mvnx_suit");
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let run = |args: &[&str]| {
        let (ok, stdout, err) = ergostream(&prefix, args);
        assert!(ok, "{args:?}: {err}");
        (stdout, err)
    };
    for task in ["stoop-symmetric-far", "stoop-asymmetric-close"] {
        let sim_file = p(&format!("{task}.ergo"));
        run(&[
            "simulate",
            "--task",
            task,
            "--duration",
            "12",
            "--noise",
            "none",
            "--fast",
            "--out",
            &sim_file,
        ]);
        let sim = ergostream::ergo::reader::read(Path::new(&sim_file)).unwrap();
        assert!(!sim.hand_loads.is_empty());
        // The same frames without the hand-load records.
        common::write_motion_only(&sim, Path::new(&p("motion.ergo")));
        session_as_mvnx(&sim.frames, Path::new(&p("suit.mvnx")));
        let (_, err) = run(&["import", &p("suit.mvnx"), "--out", &p("suit.ergo"), "--force"]);
        assert!(err.contains("1200 frames at 100 Hz"), "{err}");
        // The motion without rates (and without T3) through our CSV.
        run(&["export", &p("motion.ergo"), "--csv", &p("motion.csv"), "--force"]);
        let text = std::fs::read_to_string(p("motion.csv")).unwrap();
        let rates_or_t3 =
            |c: &str| ["_gx", "_gy", "_gz"].iter().any(|s| c.ends_with(s)) || c.starts_with("t3_");
        std::fs::write(p("no_rates.csv"), common::without_columns(&text, rates_or_t3)).unwrap();
        run(&[
            "import",
            &p("no_rates.csv"),
            "--out",
            &p("no_rates.ergo"),
            "--force",
        ]);
        for mode in ["--offline", "--live"] {
            let analyse = |file: &str, out: &str| {
                run(&["analyze", &p(file), mode, "--no-plot", "--out", &p(out)]);
                table(&dir.path().join(out).join("loads.csv"))
            };
            let mvnx = analyse("suit.ergo", "mvnx_out");
            // The MVNX file analysed in one command, imported on the way.
            assert_eq!(
                analyse("suit.mvnx", "direct_out"),
                mvnx,
                "{task} {mode}: analyze suit.mvnx"
            );
            let no_rates = analyse("no_rates.ergo", "no_rates_out");
            let motion = analyse("motion.ergo", "motion_out");
            let measured = if mode == "--live" { (1.0, 20.0) } else { (0.1, 2.0) };
            for (name, reference, (moment_tol, compression_tol)) in [
                ("rates and T3 dropped", &no_rates, (0.0011, 0.11)),
                ("measured rates", &motion, measured),
            ] {
                for column in ["l5s1_extension", "l5s1_lateral_flexion", "l5s1_twist"] {
                    let (max, rms) = differences(&mvnx, reference, column);
                    println!("{task} {mode}, against the simulator ({name}): {column}: max {max:.4} N m, RMS {rms:.4} N m");
                    assert!(max <= moment_tol, "{task} {mode} {name}: {column}: max {max} N m");
                }
                let (max, rms) = differences(&mvnx, reference, "l5s1_compression_n");
                println!("{task} {mode}, against the simulator ({name}): compression: max {max:.2} N, RMS {rms:.2} N");
                assert!(
                    max <= compression_tol,
                    "{task} {mode} {name}: compression: max {max} N"
                );
            }
            let peak = |column: &str| {
                let k = mvnx.0.iter().position(|c| c == column).unwrap();
                mvnx.1.iter().fold(0.0f64, |m, r| m.max(r[k].abs()))
            };
            println!(
                "{task} {mode}: peaks {:.1} N m extension, {:.1} N m lateral flexion, {:.1} N m twist over {} rows",
                peak("l5s1_extension"),
                peak("l5s1_lateral_flexion"),
                peak("l5s1_twist"),
                mvnx.1.len()
            );
            // Not a trivial comparison: the back is loaded, and the asymmetric lift
            // loads it out of the sagittal plane (a left/right mix-up would show).
            assert!(peak("l5s1_extension") > 50.0);
            if task.contains("asymmetric") {
                assert!(peak("l5s1_lateral_flexion") > 1.0 && peak("l5s1_twist") > 1.0);
            }
        }
    }
}

/// The maximum resident set of a finished child, bytes, from `wait4` (this child only,
/// not the other tests' children).
fn run_measured(args: &[&str], prefix: &Prefix, stderr: &Path) -> (i32, u64) {
    let child = Command::new(env!("CARGO_BIN_EXE_ergostream"))
        .args(args)
        .env("ERGOSTREAM_IPC_PREFIX", &prefix.0)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(stderr).unwrap())
        .spawn()
        .unwrap();
    let pid = child.id() as libc::pid_t;
    let mut wstatus = 0;
    // SAFETY: an all-zero `rusage` is a valid value; `wait4` writes it.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: `pid` is our unreaped child; the pointers are to live locals.
    let r = unsafe { libc::wait4(pid, &mut wstatus, 0, &mut usage) };
    assert_eq!(r, pid, "wait4: {}", std::io::Error::last_os_error());
    std::mem::forget(child); // reaped above
    assert!(libc::WIFEXITED(wstatus), "killed by a signal: {wstatus}");
    (libc::WEXITSTATUS(wstatus), usage.ru_maxrss as u64 * 1024)
}

/// A small valid file to break: MVN's 17 sensors, 20 frames at 100 Hz.
fn base() -> String {
    let mut rng = common::rng(3);
    let mut text = head(&mvn::SENSORS, Some("100"));
    for k in 0..20 {
        let sensors = mvn::SENSORS
            .iter()
            .map(|_| (random_quaternion(&mut rng), [0.5, -0.25, 1.0]))
            .collect();
        text.push_str(&frame_text(&Frame {
            index: k,
            time_ms: 10.0 * k as f64,
            sensors,
            extra: None,
        }));
    }
    text.push_str(TAIL);
    text
}

/// The text of `base` with the `n`-th (from 0) `sensorOrientation` replaced by `values`.
fn with_orientation(n: usize, values: &str) -> String {
    let text = base();
    let mut at = 0;
    for _ in 0..=n {
        at += text[at..].find("<sensorOrientation>").unwrap() + 1;
    }
    let start = at - 1 + "<sensorOrientation>".len();
    let end = start + text[start..].find("</sensorOrientation>").unwrap();
    format!("{}{values}{}", &text[..start], &text[end..])
}

/// 17 identity quaternions with one sensor's (`k`) replaced.
fn quaternions_with(k: usize, q: &str) -> String {
    let mut v = vec!["1 0 0 0"; 17];
    v[k] = q;
    v.join(" ")
}

/// The byte offset an error names (`byte N`).
fn byte_of(err: &str) -> u64 {
    let i = err
        .find("byte ")
        .unwrap_or_else(|| panic!("no byte offset: {err}"))
        + 5;
    err[i..]
        .split(|c: char| !c.is_ascii_digit())
        .next()
        .unwrap()
        .parse()
        .unwrap()
}

/// Malformed MVNX files, each refused by `import` with the byte offset, the line and
/// the field, without a panic and without writing the session.
#[test]
fn malformed_files_are_refused_with_offset_and_field() {
    let prefix = Prefix::new("mvnx_bad");
    let dir = tempfile::tempdir().unwrap();
    let good = base();
    let replace = |from: &str, to: &str| {
        assert!(good.contains(from), "{from}");
        good.replacen(from, to, 1)
    };
    let frame5 = good.find("<frame time=\"50\"").unwrap();
    let truncated_at = frame5 + good[frame5..].find("<position>").unwrap() + 15;
    let frame0 = good.find("<frame time=\"0\"").unwrap();
    let first_frame_cut = frame0 + good[frame0..].find("<position>").unwrap() + 15;
    let sensor_list: String = mvn::SENSORS
        .iter()
        .map(|l| format!("<sensor label=\"{l}\"/>\n"))
        .collect();
    let sensors_block = format!("<sensors>\n{sensor_list}</sensors>\n");
    let frames_first = {
        let without = good.replacen(&sensors_block, "", 1);
        without.replacen("</frames>\n", &format!("</frames>\n{sensors_block}"), 1)
    };
    let mut nested = head(&mvn::SENSORS, Some("100"));
    nested.push_str(&"<x>".repeat(100));
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        (
            "XML that is not MVNX",
            b"<?xml version=\"1.0\"?>\n<html><body/></html>\n".to_vec(),
            "html: the root element is `html`, not `mvnx`",
        ),
        (
            "not XML (a CSV)",
            b"time_s,waist_qw\n0,1\n".to_vec(),
            "text before the root element",
        ),
        ("an empty file", Vec::new(), "no root element"),
        (
            "truncated inside the first frame",
            good.as_bytes()[..first_frame_cut].to_vec(),
            "the file ends inside `frame`: truncated",
        ),
        (
            "a non-number",
            with_orientation(3, &quaternions_with(5, "1 0 zero 0")).into_bytes(),
            "sensorOrientation: value 23 (RightForeArm q2): `zero` is not a number",
        ),
        (
            "a partly NaN quaternion",
            with_orientation(3, &quaternions_with(1, "NaN 0 0 1")).into_bytes(),
            "T8 (values 5-8): a partly missing quaternion",
        ),
        (
            "a non-unit quaternion",
            with_orientation(3, &quaternions_with(0, "2 0 0 0")).into_bytes(),
            "Pelvis (values 1-4): quaternion norm 2 is not 1",
        ),
        (
            "a non-unit shoulder quaternion",
            with_orientation(3, &quaternions_with(3, "0.5 0.5 0 0")).into_bytes(),
            "RightShoulder (values 13-16): quaternion norm",
        ),
        (
            "wrong value count",
            with_orientation(2, &vec!["1 0 0 0"; 16].join(" ")).into_bytes(),
            "64 values, not 4 for each of the 17 sensors (68)",
        ),
        (
            "an infinite free acceleration",
            replace("0.5 -0.25 1 0.5", "inf -0.25 1 0.5").into_bytes(),
            "sensorFreeAcceleration: Pelvis (values 1-3): inf is beyond",
        ),
        (
            "a partly NaN free acceleration",
            replace("0.5 -0.25 1 0.5", "NaN -0.25 1 0.5").into_bytes(),
            "Pelvis (values 1-3): partly missing (NaN)",
        ),
        (
            "missing sensors element",
            good.replacen(&sensors_block, "", 1).into_bytes(),
            "frames: no `sensors` element before `frames`",
        ),
        (
            "frames before subject/sensors",
            frames_first.into_bytes(),
            "frames: no `sensors` element before `frames`",
        ),
        (
            "frames outside subject",
            replace("<subject ", "<frames/>\n<subject ").into_bytes(),
            "frames: outside `subject`",
        ),
        (
            "a sensor listed twice",
            replace("<sensor label=\"Head\"/>", "<sensor label=\"Pelvis\"/>").into_bytes(),
            "sensor label: `Pelvis` is listed twice",
        ),
        (
            "sensorCount disagrees",
            replace("sensorCount=\"17\"", "sensorCount=\"16\"").into_bytes(),
            "frames sensorCount: `16`, but `sensors` lists 17",
        ),
        (
            "frameRate not a number",
            replace("frameRate=\"100\"", "frameRate=\"fast\"").into_bytes(),
            "subject frameRate: `fast` is not a positive rate",
        ),
        (
            "frameRate against the times",
            replace("frameRate=\"100\"", "frameRate=\"60\"").into_bytes(),
            "subject frameRate: the stated rate 60 Hz disagrees with the 100 Hz",
        ),
        (
            "no frameRate, one frame",
            {
                let mut t = head(&mvn::SENSORS, None);
                t.push_str(&frame_text(&Frame {
                    index: 0,
                    time_ms: 0.0,
                    sensors: vec![([1.0, 0.0, 0.0, 0.0], [0.0; 3]); 17],
                    extra: None,
                }));
                t.push_str(TAIL);
                t.into_bytes()
            },
            "subject frameRate: absent, and too few frames to tell the rate from their `time`: give --rate",
        ),
        (
            "index going back",
            replace("index=\"5\"", "index=\"3\"").into_bytes(),
            "frame index 3: frame index: 3 does not follow 4",
        ),
        (
            "no index in a normal frame",
            replace("index=\"5\" ", "").into_bytes(),
            "frame index: missing in a normal frame",
        ),
        (
            "time not a number",
            replace("time=\"50\"", "time=\"soon\"").into_bytes(),
            "frame index 5: frame time: `soon` is not a time",
        ),
        (
            "no sensorOrientation",
            {
                let at = good.find("<sensorOrientation>").unwrap();
                let end =
                    good[at..].find("</sensorOrientation>").unwrap() + at + "</sensorOrientation>".len();
                format!("{}{}", &good[..at], &good[end..]).into_bytes()
            },
            "frame index 0: sensorOrientation: missing in a normal frame",
        ),
        (
            "sensorOrientation twice",
            replace(
                "<jointAngle>",
                "<sensorOrientation>1 0 0 0</sensorOrientation><jointAngle>",
            )
            .into_bytes(),
            "sensorOrientation: given twice in one frame",
        ),
        (
            "only calibration frames",
            {
                let mut t = head(&mvn::SENSORS, Some("100"));
                t.push_str(TAIL);
                t.into_bytes()
            },
            "frames: only the 3 calibration frames: no `normal` frame to import",
        ),
        (
            "a mismatched end tag",
            replace("</sensorMagneticField>", "</sensorMagnetic>").into_bytes(),
            "XML: ill-formed document",
        ),
        (
            "elements nested 100 deep",
            nested.into_bytes(),
            "elements nested deeper than 32",
        ),
        (
            "an entity among the numbers",
            with_orientation(0, &quaternions_with(0, "1 0 &amp; 0")).into_bytes(),
            "an entity reference among the numbers",
        ),
        (
            "bytes that are not UTF-8",
            {
                let mut b = with_orientation(1, &quaternions_with(0, "1 0 0 0")).into_bytes();
                let at = b.windows(7).position(|w| w == b"1 0 0 0").unwrap();
                b[at + 2] = 0xff;
                b
            },
            "not well-formed XML",
        ),
    ];
    let n_cases = cases.len();
    for (name, bytes, expect) in cases {
        let file = dir.path().join("bad.mvnx");
        let out = dir.path().join("bad.ergo");
        std::fs::write(&file, &bytes).unwrap();
        let (ok, _, err) = ergostream(
            &prefix,
            &["import", file.to_str().unwrap(), "--out", out.to_str().unwrap()],
        );
        assert!(!ok, "{name}: imported");
        assert!(!err.contains("panicked"), "{name}: {err}");
        assert!(err.contains(expect), "{name}: {err}");
        assert!(
            err.contains("bad.mvnx: byte ") && err.contains("(line "),
            "{name}: {err}"
        );
        assert!(byte_of(&err) <= bytes.len() as u64, "{name}: {err}");
        assert!(!out.exists(), "{name}: wrote a session");
        println!("{name}: {}", err.trim_end());
    }
    // Options that do not apply to MVNX.
    let file = dir.path().join("good.mvnx");
    std::fs::write(&file, &good).unwrap();
    let f = file.to_str().unwrap();
    let out = dir.path().join("good.ergo");
    let o = out.to_str().unwrap();
    let (ok, _, err) = ergostream(&prefix, &["import", f, "--out", o, "--world", "y-up"]);
    assert!(
        !ok && err.contains("--world does not apply to MVNX files"),
        "{err}"
    );
    // --rate overrules a missing frameRate (and is checked against the times).
    let no_rate = good.replacen(" frameRate=\"100\"", "", 1);
    std::fs::write(&file, &no_rate).unwrap();
    let (ok, _, err) = ergostream(&prefix, &["import", f, "--out", o, "--rate", "50"]);
    assert!(
        !ok && err.contains("--rate 50 Hz disagrees with the 100 Hz"),
        "{err}"
    );
    let (ok, _, err) = ergostream(&prefix, &["import", f, "--out", o]);
    assert!(ok, "the rate from the times: {err}");
    assert!(err.contains("20 frames at 100 Hz"), "{err}");
    // A file cut short (a recording not closed) keeps its complete frames.
    std::fs::write(&file, &good.as_bytes()[..truncated_at]).unwrap();
    let (ok, _, err) = ergostream(&prefix, &["import", f, "--out", o, "--force"]);
    assert!(
        ok && err.contains("cut short at byte") && err.contains("the 5 complete frames before it imported"),
        "{err}"
    );
    assert_eq!(ergostream::ergo::reader::read(&out).unwrap().frames.len(), 5);
    // A label MVN does not use (a prop) is ignored, and its sensor with it.
    std::fs::write(
        &file,
        replace("<sensor label=\"Head\"/>", "<sensor label=\"Prop1\"/>"),
    )
    .unwrap();
    let (ok, _, err) = ergostream(&prefix, &["import", f, "--out", o, "--force"]);
    assert!(
        ok && err.contains("sensors Prop1 are none of MVN's 17 body sensors"),
        "{err}"
    );
    let s = ergostream::ergo::reader::read(&out).unwrap();
    assert!(!s.header.sensor_layout.iter().any(|n| n == "head"));
    // A sample of four NaN is a counted skip, not an error.
    std::fs::write(
        &file,
        with_orientation(4, &quaternions_with(2, "nan nan nan nan")),
    )
    .unwrap();
    let (ok, _, err) = ergostream(&prefix, &["import", f, "--out", o, "--force"]);
    assert!(
        ok && err.contains("1 samples with a NaN quaternion: missing"),
        "{err}"
    );
    // A sensor without a single sample is left out of the session's layout.
    let mut t = head(&mvn::SENSORS, Some("100"));
    let hand = mvn::SENSORS.iter().position(|l| *l == "LeftHand").unwrap();
    for k in 0..20 {
        let mut sensors = vec![([1.0, 0.0, 0.0, 0.0], [0.0; 3]); 17];
        sensors[hand] = ([f32::NAN; 4], [f32::NAN; 3]);
        t.push_str(&frame_text(&Frame {
            index: k,
            time_ms: 10.0 * k as f64,
            sensors,
            extra: None,
        }));
    }
    t.push_str(TAIL);
    std::fs::write(&file, t).unwrap();
    let (ok, _, err) = ergostream(&prefix, &["import", f, "--out", o, "--force"]);
    assert!(ok && err.contains("no samples of left_hand"), "{err}");
    assert!(err.contains("20 samples with a NaN quaternion"), "{err}");
    let s = ergostream::ergo::reader::read(&out).unwrap();
    assert_eq!(s.header.sensor_layout.len(), 14);
    println!("{n_cases} malformed files refused, 2 refused options, 4 accepted with a notice");
}

/// 2 GB files: a valid head followed by a hole of NUL bytes (sparse), between frames
/// and inside a value element. Refused after reading about a megabyte, the error
/// naming the byte offset; the importer's peak memory stays far below 100 MB.
#[test]
fn two_gigabyte_files_are_refused_in_bounded_memory() {
    let prefix = Prefix::new("mvnx_2gb");
    let dir = tempfile::tempdir().unwrap();
    let good = base();
    let between = good.find("<frame time=\"100\"").unwrap();
    let inside = good.find("<sensorOrientation>").unwrap() + "<sensorOrientation>".len() + 3;
    for (name, at, expect) in [
        (
            "between frames",
            between,
            "XML: more than 1048576 bytes in one tag or run of text",
        ),
        (
            "inside sensorOrientation",
            inside,
            "frame index 0: sensorOrientation: more than 1048576 bytes in one tag or run of text",
        ),
    ] {
        let file: PathBuf = dir.path().join("huge.mvnx");
        let f = std::fs::File::create(&file).unwrap();
        (&f).write_all(&good.as_bytes()[..at]).unwrap();
        f.set_len(2 << 30).unwrap();
        drop(f);
        let out = dir.path().join("huge.ergo");
        let stderr = dir.path().join("stderr.txt");
        let (code, max_rss) = run_measured(
            &["import", file.to_str().unwrap(), "--out", out.to_str().unwrap()],
            &prefix,
            &stderr,
        );
        let err = std::fs::read_to_string(&stderr).unwrap();
        assert_ne!(code, 0, "{name}");
        assert!(!err.contains("panicked"), "{name}: {err}");
        assert!(err.contains(expect), "{name}: {err}");
        let offset = byte_of(&err);
        assert!(offset + 16 >= at as u64 && offset <= at as u64, "{name}: {err}");
        assert!(max_rss < 100 << 20, "{name}: max RSS {max_rss} bytes");
        assert!(!out.exists());
        println!(
            "2 GB file, NULs {name}: max RSS {:.1} MB; {}",
            max_rss as f64 / 1e6,
            err.trim_end()
        );
        std::fs::remove_file(&file).unwrap();
    }
}

/// An hour at 60 Hz (216 000 frames, about 0.5 GB of MVNX) imports in the memory of a
/// short file: the figure in the README (`cargo test --test mvnx hour -- --ignored
/// --nocapture`).
#[test]
#[ignore = "writes and reads half a gigabyte"]
fn an_hour_long_file_streams_in_bounded_memory() {
    let prefix = Prefix::new("mvnx_hour");
    let dir = tempfile::tempdir().unwrap();
    let mut rng = common::rng(11);
    // 64 frames' sensor data, cycled.
    let data: Vec<Vec<([f32; 4], [f32; 3])>> = (0..64)
        .map(|_| {
            mvn::SENSORS
                .iter()
                .map(|_| {
                    (
                        random_quaternion(&mut rng),
                        [(); 3].map(|_| rng.gen_range(-5.0f32..5.0)),
                    )
                })
                .collect()
        })
        .collect();
    let n = 216_000;
    let file = dir.path().join("hour.mvnx");
    let frames = (0..n).map(|k| Frame {
        index: k as i64,
        time_ms: (k * 1000 / 60) as f64,
        sensors: data[k % 64].clone(),
        extra: None,
    });
    write_mvnx(&file, &mvn::SENSORS, Some("60"), frames);
    let size = std::fs::metadata(&file).unwrap().len();
    let out = dir.path().join("hour.ergo");
    let stderr = dir.path().join("stderr.txt");
    let started = std::time::Instant::now();
    let (code, max_rss) = run_measured(
        &["import", file.to_str().unwrap(), "--out", out.to_str().unwrap()],
        &prefix,
        &stderr,
    );
    let wall = started.elapsed();
    let err = std::fs::read_to_string(&stderr).unwrap();
    assert_eq!(code, 0, "{err}");
    assert!(err.contains(&format!("{n} frames at 60 Hz")), "{err}");
    assert!(max_rss < 100 << 20, "max RSS {max_rss} bytes");
    println!(
        "{n} frames, {:.0} MB of MVNX: imported in {:.1} s, max RSS {:.1} MB",
        size as f64 / 1e6,
        wall.as_secs_f64(),
        max_rss as f64 / 1e6
    );
}

/// A trial cut from a longer recording, as MVN writes it (version 3, `npose` and
/// `tpose` calibration frames, segment orientations, `sensorAngularVelocity` and
/// `sensorAcceleration`, no `sensorFreeAcceleration`), starting in motion without an
/// N-pose: imported to its orientations and rates, and analysed with MVN's calibration
/// (each sensor's mounting from its segment's orientation) to the simulator's joint
/// angles and to the loads of the whole recording analysed from its N-pose.
///
/// The fixture's segment orientations are what MVN computes: `R_seg = R_sensor ·
/// R_sensor(N-pose)ᵀ`, the segment frames upright and facing x in the N-pose, with
/// the N-pose the simulator's first (still) frame, which the trial leaves out.
#[test]
fn a_trial_without_an_n_pose_analyses_with_mvns_calibration() {
    let prefix = Prefix::new("mvnx_no_npose");
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let run = |args: &[&str]| {
        let (ok, stdout, err) = ergostream(&prefix, args);
        assert!(ok, "{args:?}: {err}");
        (stdout, err)
    };
    run(&[
        "simulate",
        "--task",
        "stoop-asymmetric-close",
        "--duration",
        "14",
        "--noise",
        "none",
        "--fast",
        "--out",
        &p("full.ergo"),
    ]);
    let sim = ergostream::ergo::reader::read(Path::new(&p("full.ergo"))).unwrap();
    let quat = |wxyz: [f32; 4]| {
        let [w, x, y, z] = wxyz.map(f64::from);
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z))
    };
    let n_pose: Vec<UnitQuaternion<f64>> = sim.frames[0]
        .samples
        .iter()
        .map(|s| quat(s.orientation_wxyz))
        .collect();
    // The trial starts in motion: at the first frame with a joint angle past 0.3 rad.
    let start = sim
        .truth
        .iter()
        .find(|t| t.q.iter().any(|v| v.abs() > 0.3))
        .unwrap()
        .sequence;
    // 3.5 s of the lift, which ends before the subject stands still again.
    let cut: Vec<&ImuFrame> = sim
        .frames
        .iter()
        .filter(|f| (start..start + 350).contains(&f.sequence))
        .collect();
    assert_eq!(cut.len(), 350);
    let t0 = cut[0].timestamp_ns;
    let g = Vector3::new(0.0, 0.0, ergostream::dynamics::STANDARD_GRAVITY);
    let mvnx = cut.iter().map(|f| {
        let mut sensors = Vec::new();
        let mut gyro_acc = Vec::new();
        for label in mvn::SENSORS {
            let site = mvn::site_of(label).unwrap_or(SensorSite::Chest);
            let s = &f.samples[site as usize];
            let r = quat(s.orientation_wxyz);
            let acc = r.inverse() * (Vector3::from(s.free_acc_world.map(f64::from)) + g);
            sensors.push((s.orientation_wxyz, [0.0; 3]));
            gyro_acc.push((s.gyro_sensor, [acc.x as f32, acc.y as f32, acc.z as f32]));
        }
        let segments = mvn::SEGMENTS
            .iter()
            .map(|segment| match mvn::SENSORS.iter().position(|l| l == segment) {
                Some(k) => {
                    let site = mvn::site_of(segment).unwrap_or(SensorSite::Chest);
                    let s = quat(sensors[k].0) * n_pose[site as usize].inverse();
                    quaternion_f32(&s)
                }
                None => [1.0, 0.0, 0.0, 0.0],
            })
            .collect();
        Frame {
            index: f.sequence as i64,
            time_ms: (f.timestamp_ns - t0) as f64 * 1e-6,
            sensors,
            extra: Some(Extra { segments, gyro_acc }),
        }
    });
    {
        let identity = [[1.0f32, 0.0, 0.0, 0.0]; 23];
        let mut w = std::io::BufWriter::new(std::fs::File::create(p("trial.mvnx")).unwrap());
        w.write_all(head_with(&mvn::SENSORS, Some("100"), "3", Some(&identity)).as_bytes())
            .unwrap();
        for f in mvnx {
            w.write_all(frame_text(&f).as_bytes()).unwrap();
        }
        w.write_all(TAIL.as_bytes()).unwrap();
    }
    let (_, err) = run(&["import", &p("trial.mvnx"), "--out", &p("trial.ergo")]);
    assert!(
        err.contains("free accelerations from sensorAcceleration"),
        "{err}"
    );
    assert!(!err.contains("derived from sensorOrientation"), "{err}");
    assert!(err.contains("MVN's calibration"), "{err}");
    let trial = ergostream::ergo::reader::read(Path::new(&p("trial.ergo"))).unwrap();
    let stated = trial.stated_n_pose.as_ref().expect("a stated N-pose");
    assert!(stated.source.contains("`npose` frame"), "{}", stated.source);
    assert_eq!(
        stated.calibration_frames,
        ["identity", "tpose", "tpose-isb", "npose"]
    );
    // Imported to what was written: orientations, rates, free accelerations.
    let (mut orientation, mut rate, mut free) = (0.0f64, 0.0f64, 0.0f64);
    for (got, want) in trial.frames.iter().zip(&cut) {
        assert_eq!(got.valid_mask, want.valid_mask & !(1 << SensorSite::T3 as u32));
        for site in SensorSite::ALL.iter().filter(|s| **s != SensorSite::T3) {
            let (g, w) = (&got.samples[*site as usize], &want.samples[*site as usize]);
            assert_eq!(g.status & (status::GYRO_DERIVED | status::NO_FREE_ACC), 0);
            let d = |a: &[f32], b: &[f32]| {
                a.iter()
                    .zip(b)
                    .fold(0.0f64, |m, (x, y)| m.max((x - y).abs() as f64))
            };
            orientation = orientation.max(d(&g.orientation_wxyz, &w.orientation_wxyz));
            rate = rate.max(d(&g.gyro_sensor, &w.gyro_sensor));
            free = free.max(d(&g.free_acc_world, &w.free_acc_world));
        }
    }
    println!("trial import: orientations within {orientation:e}, rates {rate:e} rad/s, free accelerations {free:e} m/s²");
    assert!(orientation <= 1e-6 && rate <= 1e-6 && free <= 1e-4);
    // Analysed without an N-pose, and the whole recording from its N-pose.
    let (stdout, _) = run(&["analyze", &p("trial.mvnx"), "--no-plot", "--out", &p("trial_out")]);
    assert!(
        stdout.contains("calibration: the recording's own (MVN"),
        "{stdout}"
    );
    let facts = std::fs::read_to_string(dir.path().join("trial_out/facts.csv")).unwrap();
    // Another session's N-pose (the whole recording's) calibrates the trial too; a
    // session without a stated N-pose cannot be asked for one.
    let (stdout, _) = run(&[
        "analyze",
        &p("trial.ergo"),
        "--calibration",
        &p("full.ergo"),
        "--no-plot",
        "--out",
        &p("lent_out"),
    ]);
    assert!(stdout.contains("calibration: the still N-pose of"), "{stdout}");
    let (ok, _, err) = ergostream(
        &prefix,
        &[
            "analyze",
            &p("full.ergo"),
            "--calibration",
            "stated",
            "--no-plot",
            "--out",
            &p("x"),
        ],
    );
    assert!(!ok && err.contains("the recording states no N-pose"), "{err}");
    // MVNX calibration frames that contradict the data are refused where they are.
    let text = std::fs::read_to_string(p("trial.mvnx")).unwrap();
    let npose = text.find("type=\"npose\">\n<orientation>").unwrap() + "type=\"npose\">\n<orientation>".len();
    let tilted = format!(
        "{}0.7071068 0.7071068 0 0{}",
        &text[..npose],
        &text[npose + "1 0 0 0".len()..]
    );
    std::fs::write(p("tilted.mvnx"), tilted).unwrap();
    let (ok, _, err) = ergostream(
        &prefix,
        &["import", &p("tilted.mvnx"), "--out", &p("tilted.ergo")],
    );
    assert!(
        !ok && err.contains("(line ")
            && err.contains("the `npose` calibration frame is not an N-pose: segment Pelvis is tilted 90°"),
        "{err}"
    );
    // MVNX has no hand-load records: the whole recording without its hand loads.
    common::write_motion_only(&sim, Path::new(&p("motion.ergo")));
    run(&["analyze", &p("motion.ergo"), "--no-plot", "--out", &p("full_out")]);
    assert!(
        facts.contains("\"calibration\",\"the recording's own (MVN"),
        "{facts}"
    );
    let joints = table(&dir.path().join("trial_out/joints.csv"));
    let seq = joints.0.iter().position(|c| c == "sequence").unwrap();
    let first_q = joints.0.iter().position(|c| c.starts_with("q_")).unwrap();
    // The trial starts and ends in motion, where the zero-phase filter starts from
    // the steady state of the first and last samples: its start-up transient is left
    // out of the comparison (the first and last EDGE frames), and reported.
    const EDGE: u64 = 100;
    let interior = |sequence: u64| (start + EDGE..start + 350 - EDGE).contains(&sequence);
    let (mut worst, mut at_edges) = ((0.0f64, String::new()), 0.0f64);
    for row in &joints.1 {
        let sequence = row[seq] as u64 + start;
        let truth = sim.truth.iter().find(|t| t.sequence == sequence).unwrap();
        for (k, q) in row[first_q..].iter().enumerate() {
            let d = (q - truth.q[k]).abs().to_degrees();
            if !interior(sequence) {
                at_edges = at_edges.max(d);
            } else if d > worst.0 {
                worst = (d, joints.0[first_q + k].clone());
            }
        }
    }
    println!(
        "trial without an N-pose: joint angles within {:.3}° of the truth (largest at {}) {EDGE} frames \
         or more from the trial's ends; within {at_edges:.1}° at its ends",
        worst.0, worst.1
    );
    assert!(worst.0 <= 0.5, "{worst:?}");
    let trial_loads = table(&dir.path().join("trial_out/loads.csv"));
    let full_loads = table(&dir.path().join("full_out/loads.csv"));
    let col = |t: &(Vec<String>, Vec<Vec<f64>>), c: &str| t.0.iter().position(|x| x == c).unwrap();
    let full_seq = col(&full_loads, "sequence");
    let extension = col(&full_loads, "l5s1_extension");
    let reference = full_loads
        .1
        .iter()
        .filter(|r| r[full_seq] as u64 >= start)
        .fold(0.0f64, |m, r| m.max(r[extension].abs()));
    for column in ["l5s1_extension", "l5s1_lateral_flexion", "l5s1_twist"] {
        let (a, b) = (col(&trial_loads, column), col(&full_loads, column));
        let mut peak = 0.0f64;
        let mut worst = 0.0f64;
        for row in &trial_loads.1 {
            let sequence = row[col(&trial_loads, "sequence")] as u64 + start;
            if !interior(sequence) {
                continue;
            }
            let full = full_loads
                .1
                .iter()
                .find(|r| r[full_seq] as u64 == sequence)
                .unwrap();
            peak = peak.max(full[b].abs());
            worst = worst.max((row[a] - full[b]).abs());
        }
        println!("trial without an N-pose: {column}: within {worst:.3} N m of the N-pose analysis (its peak {peak:.1} N m, peak extension {reference:.1} N m)");
        assert!(
            worst <= 0.01 * reference,
            "{column}: {worst} N m, peak extension {reference} N m"
        );
    }
}
