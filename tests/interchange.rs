//! Other systems' recordings. Xsens MT Manager text exports and Movella DOT CSV
//! exports: fixtures written here from the documented layouts (Xsens "MT Manager User
//! Manual", Movella "DOT User Manual"), imported with the binary, read back and compared
//! with what generated them; a full suit analysed end to end; malformed inputs refused
//! with file, line and field. OpenSense orientation tables and orientation CSV: round
//! trips, bad tables, derived rates. (MVNX: mvnx.rs.)

mod common;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use ergostream::ergo::reader;
use ergostream_proto::{status, ImuFrame, SensorSite};
use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

const G: f64 = 9.81;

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

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// What generated one sample: orientation (sensor → world, unit, from f32
/// components), angular rate (rad/s, sensor) and free acceleration (m/s², world), both
/// f32.
#[derive(Debug, Clone, Copy)]
struct Truth {
    q: UnitQuaternion<f64>,
    gyro: [f32; 3],
    free: [f32; 3],
}

fn random_truth(rng: &mut ChaCha8Rng) -> Truth {
    let c: [f32; 4] = std::array::from_fn(|_| rng.gen_range(-1.0f32..1.0));
    let q = Quaternion::new(c[0] as f64, c[1] as f64, c[2] as f64, c[3] as f64);
    let q = if q.norm() < 0.1 { Quaternion::identity() } else { q };
    Truth {
        q: UnitQuaternion::from_quaternion(q),
        gyro: std::array::from_fn(|_| rng.gen_range(-5.0f32..5.0)),
        free: std::array::from_fn(|_| rng.gen_range(-10.0f32..10.0)),
    }
}

/// Rotation matrix of a unit quaternion, by the textbook formula.
fn matrix(q: &UnitQuaternion<f64>) -> Matrix3<f64> {
    let (w, x, y, z) = (q.w, q.i, q.j, q.k);
    Matrix3::new(
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y - w * z),
        2.0 * (x * z + w * y),
        2.0 * (x * y + w * z),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z - w * x),
        2.0 * (x * z - w * y),
        2.0 * (y * z + w * x),
        1.0 - 2.0 * (x * x + y * y),
    )
}

/// Roll, pitch, yaw (degrees) of R = Rz(yaw)·Ry(pitch)·Rx(roll).
fn euler_deg(q: &UnitQuaternion<f64>) -> [f64; 3] {
    let r = matrix(q);
    [
        r[(2, 1)].atan2(r[(2, 2)]).to_degrees(),
        (-r[(2, 0)]).asin().to_degrees(),
        r[(1, 0)].atan2(r[(0, 0)]).to_degrees(),
    ]
}

/// Acceleration in the sensor frame with gravity: Rᵀ(free + g·z).
fn acc_of(t: &Truth) -> [f64; 3] {
    let free = Vector3::from(t.free.map(f64::from));
    let a = matrix(&t.q).transpose() * (free + Vector3::new(0.0, 0.0, G));
    [a.x, a.y, a.z]
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Orient {
    Quat,
    Mat,
    Euler,
}

/// What a fixture file has.
#[derive(Debug, Clone, Copy)]
struct Layout {
    orient: Orient,
    free: bool,
    acc: bool,
    gyro: bool,
    clock: bool,
}

/// A row of a fixture: counter (raw), clock (raw), the sample (`None`: NaN orientation).
type FixtureRow = (u64, u64, Option<Truth>);

fn orientation_cells(orient: Orient, dot: bool, t: Option<&Truth>) -> (Vec<String>, Vec<String>) {
    let nan = |n: usize| vec!["NaN".to_string(); n];
    match orient {
        Orient::Quat => (
            if dot {
                ["Quat_W", "Quat_X", "Quat_Y", "Quat_Z"]
                    .map(String::from)
                    .to_vec()
            } else {
                ["Quat_q0", "Quat_q1", "Quat_q2", "Quat_q3"]
                    .map(String::from)
                    .to_vec()
            },
            t.map_or(nan(4), |t| {
                [t.q.w, t.q.i, t.q.j, t.q.k]
                    .iter()
                    .map(|x| format!("{x}"))
                    .collect()
            }),
        ),
        Orient::Mat => {
            // Column by column: Mat[1][1] Mat[2][1] Mat[3][1] Mat[1][2] ...
            let mut names = Vec::new();
            let mut cells = Vec::new();
            let r = t.map(|t| matrix(&t.q));
            for j in 0..3 {
                for i in 0..3 {
                    names.push(format!("Mat[{}][{}]", i + 1, j + 1));
                    cells.push(r.map_or("NaN".into(), |r| format!("{}", r[(i, j)])));
                }
            }
            (names, cells)
        }
        Orient::Euler => (
            if dot {
                ["Euler_X", "Euler_Y", "Euler_Z"].map(String::from).to_vec()
            } else {
                ["Roll", "Pitch", "Yaw"].map(String::from).to_vec()
            },
            t.map_or(nan(3), |t| {
                euler_deg(&t.q).iter().map(|x| format!("{x}")).collect()
            }),
        ),
    }
}

/// The lines of an MT Manager text export.
fn mt_lines(rate_line: Option<&str>, l: Layout, rows: &[FixtureRow]) -> Vec<String> {
    let mut lines = vec![
        "// General information:".to_string(),
        "//  MT Manager version: 2022.2.0".into(),
        "// Device information:".into(),
        "//  DeviceId: 00B4XXXX".into(),
        "// Device settings:".into(),
        "//  Filter Profile: general(39.1)".into(),
    ];
    if let Some(r) = rate_line {
        lines.push(format!("// Update Rate: {r}"));
    }
    let xyz = |p: &str| ["X", "Y", "Z"].map(|a| format!("{p}_{a}")).to_vec();
    let mut header = vec!["PacketCounter".to_string()];
    if l.clock {
        header.push("SampleTimeFine".into());
    }
    header.extend(["UTC_Nano", "UTC_Year", "UTC_Valid"].map(String::from));
    if l.acc {
        header.extend(xyz("Acc"));
    }
    if l.free {
        header.extend(xyz("FreeAcc"));
    }
    if l.gyro {
        header.extend(xyz("Gyr"));
    }
    header.extend(orientation_cells(l.orient, false, None).0);
    lines.push(header.join("\t"));
    for (counter, clock, t) in rows {
        let mut c = vec![counter.to_string()];
        if l.clock {
            c.push(clock.to_string());
        }
        c.extend(["", "", "0"].map(String::from));
        let v = |x: Option<[f64; 3]>| -> Vec<String> {
            x.map_or(vec![String::new(); 3], |x| {
                x.iter().map(|v| format!("{v}")).collect()
            })
        };
        if l.acc {
            c.extend(v(t.as_ref().map(acc_of)));
        }
        if l.free {
            c.extend(v(t.map(|t| t.free.map(f64::from))));
        }
        if l.gyro {
            c.extend(v(t.map(|t| t.gyro.map(f64::from))));
        }
        c.extend(orientation_cells(l.orient, false, t.as_ref()).1);
        lines.push(c.join("\t"));
    }
    lines
}

/// The lines of a Movella DOT CSV export (rates in deg/s).
fn dot_lines(tag: Option<&str>, l: Layout, rows: &[FixtureRow]) -> Vec<String> {
    let mut lines = vec!["sep=,".to_string()];
    if let Some(t) = tag {
        lines.push(format!("DeviceTag:,{t}"));
    }
    lines.extend(
        [
            "FirmwareVersion:,2.0.0",
            "AppVersion:,2023.0.0",
            "StartTime:,2024-05-01 10:00:00",
            "\u{a9} Movella Technologies B. V. 2023",
            "",
        ]
        .map(String::from),
    );
    let xyz = |p: &str| ["X", "Y", "Z"].map(|a| format!("{p}_{a}")).to_vec();
    let mut header = vec!["PacketCounter".to_string(), "SampleTimeFine".into()];
    header.extend(orientation_cells(l.orient, true, None).0);
    if l.free {
        header.extend(xyz("FreeAcc"));
    }
    if l.acc {
        header.extend(xyz("Acc"));
    }
    if l.gyro {
        header.extend(xyz("Gyr"));
    }
    lines.push(header.join(","));
    for (counter, clock, t) in rows {
        let mut c = vec![counter.to_string(), clock.to_string()];
        c.extend(orientation_cells(l.orient, true, t.as_ref()).1);
        let v = |x: Option<[f64; 3]>| -> Vec<String> {
            x.map_or(vec![String::new(); 3], |x| {
                x.iter().map(|v| format!("{v}")).collect()
            })
        };
        if l.free {
            c.extend(v(t.map(|t| t.free.map(f64::from))));
        }
        if l.acc {
            c.extend(v(t.as_ref().map(acc_of)));
        }
        if l.gyro {
            c.extend(v(t.map(|t| t.gyro.map(|g| (g as f64).to_degrees()))));
        }
        lines.push(c.join(","));
    }
    lines
}

fn write_lines(path: &Path, lines: &[String]) {
    let mut text = lines.join("\n");
    text.push('\n');
    std::fs::write(path, text).unwrap();
}

/// The frames of a session by sequence.
fn frames_of(path: &Path) -> (f64, HashMap<u64, ImuFrame>) {
    let session = reader::read(path).unwrap();
    assert!(session.damage.is_none());
    let rate = session.header.rate_hz;
    (
        rate,
        session.frames.into_iter().map(|f| (f.sequence, f)).collect(),
    )
}

/// Checks `site`'s sample against `t` to 1e-6 (orientation up to sign); `gyro` and
/// `free`: whether the file gave (or let derive) them.
fn check(f: &ImuFrame, site: SensorSite, t: &Truth, gyro: bool, free: bool, ctx: &str) {
    let i = site as usize;
    assert!(f.valid_mask & (1 << i) != 0, "{ctx}: {} missing", site.name());
    let smp = &f.samples[i];
    let q = smp.orientation_wxyz.map(f64::from);
    let t4 = [t.q.w, t.q.i, t.q.j, t.q.k];
    let sign = if q.iter().zip(&t4).map(|(a, b)| a * b).sum::<f64>() < 0.0 {
        -1.0
    } else {
        1.0
    };
    for k in 0..4 {
        assert!((q[k] - sign * t4[k]).abs() <= 1e-6, "{ctx}: {q:?} vs {t4:?}");
    }
    if gyro {
        assert_eq!(smp.status & status::GYRO_DERIVED, 0, "{ctx}");
        for k in 0..3 {
            assert!(
                (smp.gyro_sensor[k] - t.gyro[k]).abs() <= 1e-6,
                "{ctx}: gyro {:?} vs {:?}",
                smp.gyro_sensor,
                t.gyro
            );
        }
    } else {
        assert_ne!(smp.status & status::GYRO_DERIVED, 0, "{ctx}");
    }
    if free {
        assert_eq!(smp.status & status::NO_FREE_ACC, 0, "{ctx}");
        for k in 0..3 {
            assert!(
                (smp.free_acc_world[k] - t.free[k]).abs() <= 1e-6,
                "{ctx}: free {:?} vs {:?}",
                smp.free_acc_world,
                t.free
            );
        }
    } else {
        assert_ne!(smp.status & status::NO_FREE_ACC, 0, "{ctx}");
    }
}

fn missing(f: Option<&ImuFrame>, site: SensorSite) -> bool {
    f.is_none_or(|f| f.valid_mask & (1 << site as usize) == 0)
}

/// MT exports in each orientation form, with and without FreeAcc and Gyr: a packet
/// counter wrapping mid-file, files starting at different packets, packets missing
/// from one file and from all, a NaN orientation; import and compare to 1e-6.
#[test]
fn mt_exports_import_to_their_orientations() {
    let mut rng = common::rng(11);
    let sites = [SensorSite::Waist, SensorSite::RightFoot, SensorSite::Head];
    let ids = ["00B421E6", "00B421AF", "00B42230"];
    let layouts = [
        (
            "mat, free, gyr",
            Layout {
                orient: Orient::Mat,
                free: true,
                acc: true,
                gyro: true,
                clock: true,
            },
            Some("100.0Hz"),
        ),
        (
            "quat, acc only, no rate line",
            Layout {
                orient: Orient::Quat,
                free: false,
                acc: true,
                gyro: false,
                clock: true,
            },
            None,
        ),
        (
            "euler, gyr, no acc",
            Layout {
                orient: Orient::Euler,
                free: false,
                acc: false,
                gyro: true,
                clock: true,
            },
            Some("100.0Hz"),
        ),
        (
            "quat, free, gyr",
            Layout {
                orient: Orient::Quat,
                free: true,
                acc: false,
                gyro: true,
                clock: true,
            },
            Some("100Hz"),
        ),
    ];
    let dir = tempfile::tempdir().unwrap();
    for (case, (what, l, rate)) in layouts.iter().enumerate() {
        let rec = dir.path().join(format!("rec{case}"));
        std::fs::create_dir(&rec).unwrap();
        // Packets 0..300 from counter 65 500 (a wrap at packet 36), sensor k starting at
        // packet 3k; sensor 1 lacks packets 50..60; no file has packet 120; sensor 2's
        // packet 200 has a NaN orientation.
        let start = 65_500u64;
        let mut truth: Vec<Vec<Option<Truth>>> = vec![vec![None; 300]; 3];
        for (k, id) in ids.iter().enumerate() {
            let mut rows = Vec::new();
            for (p, slot) in truth[k].iter_mut().enumerate().skip(3 * k) {
                if p == 120 || (k == 1 && (50..60).contains(&p)) {
                    continue;
                }
                let t = random_truth(&mut rng);
                let t = (!(k == 2 && p == 200)).then_some(t);
                *slot = t;
                // SampleTimeFine in 10 kHz ticks, from near its own wrap.
                let clock = (u32::MAX as u64 - 20_000 + 100 * p as u64) % (1 << 32);
                rows.push(((start + p as u64) % 65_536, clock, t));
            }
            write_lines(
                &rec.join(format!("MT_012005D6_031-001_{id}.txt")),
                &mt_lines(*rate, *l, &rows),
            );
        }
        // Maps: TOML with quoted values; plain lines; OpenSense XML; TOML again.
        let map = match case {
            0 | 3 => {
                let p = rec.join("map.toml");
                let text: Vec<String> = ids
                    .iter()
                    .zip(sites)
                    .map(|(id, s)| format!("{id} = \"{}\"  # sensor", s.name()))
                    .collect();
                std::fs::write(&p, format!("# MT ids\n{}\n", text.join("\n"))).unwrap();
                p
            }
            1 => {
                let p = dir.path().join("names.txt");
                let text: Vec<String> = ids
                    .iter()
                    .zip(sites)
                    .map(|(id, s)| format!("{id} = {}", s.name()))
                    .collect();
                std::fs::write(&p, text.join("\n")).unwrap();
                p
            }
            _ => {
                let p = dir.path().join("myIMUMappings.xml");
                let sensors: String = ids
                    .iter()
                    .zip(["pelvis_imu", "calcn_r_imu", "head_imu"])
                    .map(|(id, m)| {
                        format!(
                            "    <ExperimentalSensor name=\"_{id}\">\n      <name_in_model>{m}</name_in_model>\n    </ExperimentalSensor>\n"
                        )
                    })
                    .collect();
                std::fs::write(
                    &p,
                    format!(
                        "<?xml version=\"1.0\" encoding=\"UTF-8\" ?>\n<XsensDataReaderSettings>\n  <experimental_sensors>\n{sensors}  </experimental_sensors>\n  <trial_prefix>MT_012005D6_031-001_</trial_prefix>\n</XsensDataReaderSettings>\n"
                    ),
                )
                .unwrap();
                p
            }
        };
        let out = dir.path().join(format!("rec{case}.ergo"));
        let mut args = vec!["import", s(&rec), "--out", s(&out), "--map", s(&map)];
        if case != 3 {
            args.extend(["--format", "xsens-mt"]); // case 3: sniffed
        }
        let (ok, _, err) = ergostream(&args);
        assert!(ok, "{what}: {err}");
        assert!(!err.contains("panicked"));
        if l.acc && !l.free {
            assert!(err.contains("free acceleration derived from Acc"), "{err}");
        }
        assert!(err.contains("1 rows with an empty or NaN orientation"), "{err}");
        let (rate_hz, frames) = frames_of(&out);
        assert_eq!(rate_hz, 100.0, "{what}");
        assert!(
            !frames.contains_key(&120),
            "{what}: a packet no file has is a gap"
        );
        assert_eq!(frames.len(), 299, "{what}");
        let mut compared = 0;
        for p in 0..300u64 {
            let f = frames.get(&p);
            for (k, site) in sites.iter().enumerate() {
                let ctx = format!("{what}: packet {p}, {}", site.name());
                match &truth[k][p as usize] {
                    Some(t) => {
                        let f = f.unwrap_or_else(|| panic!("{ctx}: no frame"));
                        assert_eq!(f.timestamp_ns, 1_000_000_000 + p * 10_000_000);
                        check(f, *site, t, l.gyro, l.free || l.acc, &ctx);
                        compared += 1;
                    }
                    None => assert!(missing(f, *site), "{ctx}: should be missing"),
                }
            }
        }
        assert!(compared > 850, "{compared}");
    }
}

/// Without the `// Update Rate` line the SampleTimeFine clock decides (60 Hz here) or
/// `--rate` (within 5 % of it); one sensor file alone imports too.
#[test]
fn mt_rate_from_the_clock_or_given() {
    let mut rng = common::rng(12);
    let dir = tempfile::tempdir().unwrap();
    let l = Layout {
        orient: Orient::Quat,
        free: true,
        acc: false,
        gyro: true,
        clock: true,
    };
    let truth: Vec<Truth> = (0..200).map(|_| random_truth(&mut rng)).collect();
    // 60 Hz: steps of 166 or 167 ticks of 100 µs.
    let rows: Vec<FixtureRow> = truth
        .iter()
        .enumerate()
        .map(|(p, t)| (p as u64, (p as u64 * 10_000) / 60, Some(*t)))
        .collect();
    let file = dir.path().join("MT_trial_right_hand.txt");
    write_lines(&file, &mt_lines(None, l, &rows));
    for (rate, expect) in [(None, 60.0), (Some("59"), 59.0)] {
        let out = dir.path().join(format!("{expect}.ergo"));
        let mut args = vec!["import", s(&file), "--out", s(&out)];
        if let Some(r) = rate {
            args.extend(["--rate", r]);
        }
        let (ok, _, err) = ergostream(&args);
        assert!(ok, "{err}");
        let (rate_hz, frames) = frames_of(&out);
        assert_eq!(rate_hz, expect);
        assert_eq!(frames.len(), 200);
        for (p, t) in truth.iter().enumerate() {
            check(
                &frames[&(p as u64)],
                SensorSite::RightHand,
                t,
                true,
                true,
                &format!("packet {p}"),
            );
        }
    }
}

/// DOT exports with quaternions (rates in deg/s, FreeAcc) and Euler angles (Acc only:
/// free acceleration derived), files starting at different SampleTimeFine, the clock
/// wrapping at 2^32 µs between two files' starts, sensors by device tag (a map) or by
/// tags and stems that are our names.
#[test]
fn dot_exports_import_to_their_orientations() {
    let mut rng = common::rng(13);
    let dir = tempfile::tempdir().unwrap();
    for (case, orient) in [Orient::Quat, Orient::Euler].into_iter().enumerate() {
        let l = Layout {
            orient,
            free: orient == Orient::Quat,
            acc: orient == Orient::Euler,
            gyro: orient == Orient::Quat,
            clock: true,
        };
        let rec = dir.path().join(format!("dot{case}"));
        std::fs::create_dir(&rec).unwrap();
        let sites = [SensorSite::Chest, SensorSite::LeftHand, SensorSite::RightUpperArm];
        let tags = ["D4:22:CD:00:12:01", "D4:22:CD:00:12:02", "D4:22:CD:00:12:03"];
        // 120 Hz: t_k = base + floor(k · 10⁶ / 120) µs (steps of 8333 and 8334), the
        // clock wrapping after k = 50; file j covers k in starts[j]..ends[j].
        let base = (1u64 << 32) - 50 * 8333 - 1234;
        let (starts, ends) = ([0i64, 60, -3], [400i64, 390, 380]);
        let mut truth: HashMap<(usize, i64), Option<Truth>> = HashMap::new();
        for j in 0..3 {
            let mut rows = Vec::new();
            for k in starts[j]..ends[j] {
                if j == 1 && (100..110).contains(&k) {
                    continue; // missing samples of one sensor
                }
                let t = random_truth(&mut rng);
                let t = (!(j == 0 && k == 333)).then_some(t);
                truth.insert((j, k), t);
                let clock = ((base as i64 + (k * 1_000_000).div_euclid(120)) as u64) % (1 << 32);
                rows.push(((k + 10) as u64, clock, t));
            }
            let (tag, name) = match case {
                0 => (
                    Some(tags[j]),
                    format!("{}_20240501_100000.csv", tags[j].replace(':', "")),
                ),
                // Tags that are our names; the last file has no tag: its stem names it.
                _ if j < 2 => (Some(sites[j].name()), format!("export_{j}.csv")),
                _ => (None, format!("{}.csv", sites[j].name())),
            };
            write_lines(&rec.join(name), &dot_lines(tag, l, &rows));
        }
        let out = dir.path().join(format!("dot{case}.ergo"));
        let mut args = vec!["import", s(&rec), "--out", s(&out)];
        let map = dir.path().join("dot_map.toml");
        if case == 0 {
            let text: Vec<String> = tags
                .iter()
                .zip(sites)
                .map(|(t, s)| format!("\"{t}\" = \"{}\"", s.name()))
                .collect();
            std::fs::write(&map, text.join("\n")).unwrap();
            args.extend(["--map", s(&map), "--format", "movella-dot"]);
        }
        let (ok, _, err) = ergostream(&args);
        assert!(ok, "case {case}: {err}");
        assert!(!err.contains("panicked"));
        let (rate_hz, frames) = frames_of(&out);
        assert_eq!(rate_hz, 120.0);
        let mut compared = 0;
        for k in -3..400i64 {
            let seq = (k + 3) as u64;
            let f = frames.get(&seq);
            if let Some(f) = f {
                let t_s = (f.timestamp_ns - 1_000_000_000) as f64 * 1e-9;
                assert!((t_s - seq as f64 / 120.0).abs() < 1e-5, "{t_s} s at {seq}");
            }
            for (j, site) in sites.iter().enumerate() {
                let ctx = format!("case {case}, k {k}, {}", site.name());
                match truth.get(&(j, k)).copied().flatten() {
                    Some(t) => {
                        check(f.unwrap(), *site, &t, l.gyro, true, &ctx);
                        compared += 1;
                    }
                    None => assert!(missing(f, *site), "{ctx}: should be missing"),
                }
            }
        }
        assert!(compared > 1100, "{compared}");
    }
}

/// The full suit end to end: a simulated session written as 16 MT Manager files
/// (rotation matrices, Gyr, Acc = R_GSᵀ(free + g·z) without FreeAcc, so the free
/// acceleration is derived), imported and analysed, gives the simulated motion's L5/S1
/// moments frame by frame within 0.01 N m (the tables have 3 decimals).
#[test]
fn a_full_suit_of_mt_files_analyses_like_the_simulation() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n);
    let (ok, _, err) = ergostream(&[
        "simulate",
        "--task",
        "stoop-symmetric-far",
        "--duration",
        "12",
        "--noise",
        "none",
        "--fast",
        "--out",
        s(&p("sim.ergo")),
    ]);
    assert!(ok, "{err}");
    // The motion alone (MT files carry no hand loads): the IMU frames of the session.
    let session = reader::read(&p("sim.ergo")).unwrap();
    common::write_motion_only(&session, &p("motion.ergo"));
    let rec = p("suit");
    std::fs::create_dir(&rec).unwrap();
    let t0 = session.frames[0].timestamp_ns;
    let mut map = String::new();
    for site in SensorSite::ALL {
        let i = site as usize;
        let id = format!("00B4{:04X}", 0x21E0 + i);
        map.push_str(&format!("{id} = \"{}\"\n", site.name()));
        let mut lines = vec![
            "// Update Rate: 100.0Hz".to_string(),
            "// Filter Profile: human (46.1)".into(),
        ];
        let mut header: Vec<String> = [
            "PacketCounter",
            "SampleTimeFine",
            "Acc_X",
            "Acc_Y",
            "Acc_Z",
            "Gyr_X",
            "Gyr_Y",
            "Gyr_Z",
        ]
        .map(String::from)
        .to_vec();
        header.extend(orientation_cells(Orient::Mat, false, None).0);
        lines.push(header.join("\t"));
        for f in &session.frames {
            assert!(f.valid_mask & (1 << i) != 0);
            let smp = &f.samples[i];
            let [w, x, y, z] = smp.orientation_wxyz.map(f64::from);
            let t = Truth {
                q: UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
                gyro: smp.gyro_sensor,
                free: smp.free_acc_world,
            };
            let mut c = vec![
                (f.sequence % 65_536).to_string(),
                ((f.timestamp_ns - t0) / 100_000).to_string(),
            ];
            c.extend(acc_of(&t).iter().map(|v| format!("{v}")));
            c.extend(t.gyro.iter().map(|v| format!("{v}")));
            c.extend(orientation_cells(Orient::Mat, false, Some(&t)).1);
            lines.push(c.join("\t"));
        }
        write_lines(&rec.join(format!("MT_suit_{id}.txt")), &lines);
    }
    std::fs::write(p("map.toml"), map).unwrap();
    let (ok, _, err) = ergostream(&[
        "import",
        s(&rec),
        "--format",
        "xsens-mt",
        "--map",
        s(&p("map.toml")),
        "--out",
        s(&p("suit.ergo")),
    ]);
    assert!(ok, "{err}");
    let table = |dir: &Path| -> (Vec<String>, Vec<Vec<f64>>) {
        let text = std::fs::read_to_string(dir.join("loads.csv")).unwrap();
        let mut lines = text.lines();
        let names = lines.next().unwrap().split(',').map(String::from).collect();
        (
            names,
            lines
                .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
                .collect(),
        )
    };
    for (session, out) in [("motion.ergo", "a_motion"), ("suit.ergo", "a_suit")] {
        let (ok, _, err) = ergostream(&["analyze", s(&p(session)), "--no-plot", "--out", s(&p(out))]);
        assert!(ok, "{err}");
    }
    // The folder analysed in one command, imported on the way (the format from the
    // contents).
    let (ok, _, err) = ergostream(&[
        "analyze",
        s(&rec),
        "--map",
        s(&p("map.toml")),
        "--no-plot",
        "--out",
        s(&p("a_direct")),
    ]);
    assert!(ok, "{err}");
    assert_eq!(table(&p("a_direct")), table(&p("a_suit")), "analyze DIR");
    let (names, want) = table(&p("a_motion"));
    let (names_got, got) = table(&p("a_suit"));
    assert_eq!(names, names_got);
    assert_eq!(want.len(), got.len());
    assert!(want.len() > 1000);
    let (mut max, mut sum2, mut n) = (0.0f64, 0.0, 0);
    for name in ["l5s1_extension", "l5s1_lateral_flexion", "l5s1_twist"] {
        let k = names.iter().position(|n| n == name).unwrap();
        for (a, b) in want.iter().zip(&got) {
            assert_eq!(a[1], b[1], "sequence");
            let d = (a[k] - b[k]).abs();
            assert!(d <= 0.01, "{name} at sequence {}: {} vs {}", a[1], a[k], b[k]);
            max = max.max(d);
            sum2 += d * d;
            n += 1;
        }
    }
    let peak = want.iter().map(|r| r[3].abs()).fold(0.0, f64::max);
    eprintln!(
        "full suit of MT files vs the simulation: L5/S1 moments max {max:.4} N m, RMS {:.5} N m over {} frames (extension peak {peak:.1} N m)",
        (sum2 / n as f64).sqrt(),
        want.len()
    );
}

// ---------------------------------------------------------------------------------
// Malformed inputs.

/// Fixture files: names and lines.
type Files = Vec<(String, Vec<String>)>;

/// A good MT recording of three sensors (ids 00B42000..2, mapped to waist, right
/// foot, head), 100 rows each at 100 Hz, quaternions with Gyr and FreeAcc: its files'
/// lines (header row at line 8, packet p at line 9 + p).
fn good_mt() -> Files {
    let mut rng = common::rng(21);
    let l = Layout {
        orient: Orient::Quat,
        free: true,
        acc: false,
        gyro: true,
        clock: true,
    };
    (0..3)
        .map(|k| {
            let rows: Vec<FixtureRow> = (0..100u64)
                .map(|p| (1000 + p, 5000 + 100 * p, Some(random_truth(&mut rng))))
                .collect();
            (
                format!("MT_x_00B4200{k}.txt"),
                mt_lines(Some("100.0Hz"), l, &rows),
            )
        })
        .collect()
}

const MT_MAP: &str = "00B42000 = \"waist\"\n00B42001 = \"right_foot\"\n00B42002 = \"head\"\n";

/// A good DOT recording of two sensors (tags chest, head: our names), 100 rows at 120
/// Hz, quaternions, FreeAcc and Gyr (deg/s); header row at line 8, row r at 9 + r.
fn good_dot() -> Files {
    let mut rng = common::rng(22);
    let l = Layout {
        orient: Orient::Quat,
        free: true,
        acc: false,
        gyro: true,
        clock: true,
    };
    ["chest", "head"]
        .iter()
        .map(|tag| {
            let rows: Vec<FixtureRow> = (0..100u64)
                .map(|r| (r, 1_000_000 + 8333 * r, Some(random_truth(&mut rng))))
                .collect();
            (format!("{tag}_export.csv"), dot_lines(Some(tag), l, &rows))
        })
        .collect()
}

/// Writes `files` into a new folder `name` under `dir`.
fn folder(dir: &Path, name: &str, files: &[(String, Vec<String>)]) -> PathBuf {
    let d = dir.join(name);
    std::fs::create_dir_all(&d).unwrap();
    for (f, lines) in files {
        write_lines(&d.join(f), lines);
    }
    d
}

/// Index of `name` in a tab or comma header row.
fn column(header: &str, name: &str) -> usize {
    header
        .split(['\t', ','])
        .position(|c| c == name)
        .unwrap_or_else(|| panic!("{name}"))
}

/// Replaces cell `name` of line `line` (1-based) of `lines`.
fn set_cell(lines: &mut [String], header_line: usize, line: usize, name: &str, value: &str) {
    let sep = if lines[header_line - 1].contains('\t') {
        '\t'
    } else {
        ','
    };
    let k = column(&lines[header_line - 1], name);
    let mut cells: Vec<String> = lines[line - 1].split(sep).map(String::from).collect();
    cells[k] = value.into();
    lines[line - 1] = cells.join(&sep.to_string());
}

/// Imports `input` and expects a failure naming all of `want` (and no panic).
fn refused(dir: &Path, input: &Path, extra: &[&str], want: &[&str]) -> String {
    let out = dir.join("out.ergo");
    let mut args = vec!["import", s(input), "--out", s(&out), "--force"];
    args.extend(extra);
    let (ok, _, err) = ergostream(&args);
    assert!(!ok, "{args:?} should fail");
    assert!(!err.contains("panicked"), "{err}");
    for w in want {
        assert!(err.contains(w), "{args:?}: `{w}` not in: {err}");
    }
    assert!(!out.exists(), "no session on an error");
    err
}

#[test]
fn malformed_mt_files_are_refused_with_file_line_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let map = dir.path().join("map.toml");
    std::fs::write(&map, MT_MAP).unwrap();
    let m = s(&map).to_string();
    let with_map: &[&str] = &["--format", "xsens-mt", "--map", &m];
    let mut cases = 0;
    let mut case = |name: &str, edit: &dyn Fn(&mut Files), extra: &[&str], want: &[&str]| {
        let mut files = good_mt();
        edit(&mut files);
        let d = folder(dir.path(), name, &files);
        let err = refused(dir.path(), &d, extra, want);
        eprintln!("{name}: {}", err.trim());
        cases += 1;
    };
    let f0 = "MT_x_00B42000.txt";
    // 1. Comma-separated instead of tab-separated.
    case(
        "comma",
        &|f| f[0].1.iter_mut().skip(7).for_each(|l| *l = l.replace('\t', ",")),
        with_map,
        &[f0, ":8:", "header", "not tab-separated"],
    );
    // 2. No PacketCounter column.
    case(
        "no_counter",
        &|f| f[1].1[7] = f[1].1[7].replace("PacketCounter", "Packets"),
        with_map,
        &["00B42001.txt:8:", "PacketCounter", "no such column"],
    );
    // 3. No orientation columns.
    case(
        "no_orientation",
        &|f| f[0].1[7] = f[0].1[7].replace("Quat_q", "Q"),
        with_map,
        &[":8:", "orientation", "no orientation columns"],
    );
    // 4. One quaternion column missing.
    case(
        "partial_quat",
        &|f| f[0].1[7] = f[0].1[7].replace("Quat_q3", "Quat_w"),
        with_map,
        &[":8:", "Quat_q3", "no such column"],
    );
    // 5. Not a number.
    case(
        "not_a_number",
        &|f| set_cell(&mut f[2].1, 8, 20, "Gyr_Y", "0.1.2"),
        with_map,
        &["00B42002.txt:20:", "Gyr_Y", "not a number"],
    );
    // 6. NaN in one quaternion component.
    case(
        "nan",
        &|f| set_cell(&mut f[0].1, 8, 30, "Quat_q1", "NaN"),
        with_map,
        &[":30:", "Quat_q1", "NaN"],
    );
    // 7. A quaternion of norm 1.1.
    case(
        "not_unit",
        &|f| {
            let h = f[0].1[7].clone();
            for c in ["Quat_q0", "Quat_q1", "Quat_q2", "Quat_q3"] {
                let v: f64 = f[0].1[40]
                    .split('\t')
                    .nth(column(&h, c))
                    .unwrap()
                    .parse()
                    .unwrap();
                set_cell(&mut f[0].1, 8, 41, c, &format!("{}", v * 1.1));
            }
        },
        with_map,
        &[":41:", "Quat_q0", "norm"],
    );
    // 8. A ragged row in the middle.
    case(
        "ragged",
        &|f| {
            let l = &mut f[1].1[49];
            let cut = l.rfind('\t').unwrap();
            l.truncate(cut);
        },
        with_map,
        &["00B42001.txt:50:", "row", "cells for"],
    );
    // 9. The counter going back.
    case(
        "backwards",
        &|f| set_cell(&mut f[0].1, 8, 60, "PacketCounter", "1040"),
        with_map,
        &[":60:", "PacketCounter", "goes back"],
    );
    // 10. The counter repeated.
    case(
        "duplicated",
        &|f| set_cell(&mut f[0].1, 8, 60, "PacketCounter", "1050"),
        with_map,
        &[":60:", "PacketCounter", "repeats"],
    );
    // 11. A counter beyond 16 bits.
    case(
        "wide_counter",
        &|f| set_cell(&mut f[0].1, 8, 9, "PacketCounter", "70000"),
        with_map,
        &[":9:", "PacketCounter", "beyond"],
    );
    // 12. Files that share no packet.
    case(
        "no_overlap",
        &|f| {
            for line in 9..=108 {
                let c = f[2].1[line - 1]
                    .split('\t')
                    .next()
                    .unwrap()
                    .parse::<u64>()
                    .unwrap();
                set_cell(&mut f[2].1, 8, line, "PacketCounter", &(c + 5000).to_string());
            }
        },
        with_map,
        &["00B42000.txt", "00B42002.txt", "do not overlap"],
    );
    // 13. The rate line disagreeing with SampleTimeFine.
    case(
        "rate_disagrees",
        &|f| {
            f.iter_mut()
                .for_each(|(_, l)| l[6] = "// Update Rate: 60.0Hz".into())
        },
        with_map,
        &[
            f0,
            ":7:",
            "Update Rate",
            "60 Hz disagrees with SampleTimeFine's 100 Hz",
        ],
    );
    // 14. No rate at all: no rate line, no SampleTimeFine.
    case(
        "no_rate",
        &|f| {
            for (_, lines) in f.iter_mut() {
                lines.remove(6);
                let k = column(&lines[6], "SampleTimeFine");
                for l in lines.iter_mut().skip(6) {
                    let mut c: Vec<&str> = l.split('\t').collect();
                    c.remove(k);
                    *l = c.join("\t");
                }
            }
        },
        with_map,
        &[":7:", "SampleTimeFine", "give --rate"],
    );
    // 15. A rate line that is no rate.
    case(
        "bad_rate_line",
        &|f| f[0].1[6] = "// Update Rate: fast".into(),
        with_map,
        &[":7:", "Update Rate", "not a rate"],
    );
    // 16. Infinite free acceleration.
    case(
        "infinite",
        &|f| set_cell(&mut f[0].1, 8, 70, "FreeAcc_Z", "inf"),
        with_map,
        &[":70:", "FreeAcc_Z", "not finite"],
    );
    // 17. A sensor id the map lacks.
    case(
        "unknown_id",
        &|f| f[2].0 = "MT_x_00B42009.txt".into(),
        with_map,
        &["00B42009", "does not name them", "ids found"],
    );
    // 18. No map and ids that are none of our names.
    case(
        "no_map",
        &|_| {},
        &["--format", "xsens-mt"],
        &["00B42000", "give --map"],
    );
    // 19. Two files for one sensor.
    {
        let map2 = dir.path().join("map2.toml");
        std::fs::write(&map2, MT_MAP.replace("\"head\"", "\"waist\"")).unwrap();
        let m2 = s(&map2).to_string();
        case(
            "two_files_one_site",
            &|_| {},
            &["--format", "xsens-mt", "--map", &m2],
            &["00B42000.txt", "00B42002.txt", "both sensor waist"],
        );
    }
    // 20. A line far beyond any row (200 KB).
    case(
        "huge_line",
        &|f| f[0].1[20] = "1".repeat(200_000),
        with_map,
        &[f0, ":21:", "line longer than"],
    );
    // 21. A folder without MT files.
    case(
        "empty",
        &|f| f.clear(),
        &["--format", "xsens-mt"],
        &["no xsens-mt files"],
    );
    // 22. Rotation matrices that are not rotations.
    {
        let mut rng = common::rng(23);
        let l = Layout {
            orient: Orient::Mat,
            free: false,
            acc: true,
            gyro: false,
            clock: true,
        };
        let rows: Vec<FixtureRow> = (0..50u64)
            .map(|p| (p, 100 * p, Some(random_truth(&mut rng))))
            .collect();
        let lines = mt_lines(Some("100Hz"), l, &rows);
        let mut skewed = lines.clone();
        let v: f64 = skewed[20]
            .split('\t')
            .nth(column(&skewed[7], "Mat[2][1]"))
            .unwrap()
            .parse()
            .unwrap();
        set_cell(&mut skewed, 8, 21, "Mat[2][1]", &format!("{}", v + 0.1));
        let d = folder(dir.path(), "skewed", &[("MT_x_right_foot.txt".into(), skewed)]);
        refused(dir.path(), &d, &[], &[":21:", "Mat[1][1]", "not a rotation"]);
        let mut mirrored = lines.clone();
        for j in 1..=3 {
            for i in 1..=3 {
                let name = format!("Mat[{i}][{j}]");
                let v: f64 = mirrored[30]
                    .split('\t')
                    .nth(column(&mirrored[7], &name))
                    .unwrap()
                    .parse()
                    .unwrap();
                set_cell(&mut mirrored, 8, 31, &name, &format!("{}", -v));
            }
        }
        let d = folder(
            dir.path(),
            "mirrored",
            &[("MT_x_right_foot.txt".into(), mirrored)],
        );
        refused(dir.path(), &d, &[], &[":31:", "Mat[1][1]", "reflection"]);
        cases += 2;
    }
    // A last row cut short (a recording stopped mid-write) is a counted skip.
    let mut files = good_mt();
    let last = files[0].1.last_mut().unwrap();
    last.truncate(last.len() / 2);
    let d = folder(dir.path(), "cut", &files);
    let out = dir.path().join("cut.ergo");
    let (ok, _, err) = ergostream(&["import", s(&d), "--map", &m, "--out", s(&out)]);
    assert!(ok, "{err}");
    assert!(
        err.contains("00B42000.txt: its last row is cut short: skipped"),
        "{err}"
    );
    let (_, frames) = frames_of(&out);
    assert!(missing(frames.get(&99), SensorSite::Waist) && !missing(frames.get(&99), SensorSite::Head));
    cases += 1;
    assert!(cases >= 24, "{cases}");
}

#[test]
fn malformed_dot_files_are_refused_with_file_line_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let mut cases = 0;
    let mut case = |name: &str, edit: &dyn Fn(&mut Files), extra: &[&str], want: &[&str]| {
        let mut files = good_dot();
        edit(&mut files);
        let d = folder(dir.path(), name, &files);
        let mut args = vec!["--format", "movella-dot"];
        args.extend(extra);
        let err = refused(dir.path(), &d, &args, want);
        eprintln!("{name}: {}", err.trim());
        cases += 1;
    };
    // 1. Semicolons.
    case(
        "semicolons",
        &|f| f[0].1.iter_mut().skip(7).for_each(|l| *l = l.replace(',', ";")),
        &[],
        &["chest_export.csv:8:", "header", "not comma-separated"],
    );
    // 2. No SampleTimeFine.
    case(
        "no_clock",
        &|f| f[1].1[7] = f[1].1[7].replace("SampleTimeFine", "Time"),
        &[],
        &["head_export.csv:8:", "SampleTimeFine", "no such column"],
    );
    // 3. A preamble and no header row.
    case(
        "no_header",
        &|f| f[0].1.truncate(7),
        &[],
        &["chest_export.csv:7:", "header", "ends before"],
    );
    // 4. Not a number.
    case(
        "not_a_number",
        &|f| set_cell(&mut f[0].1, 8, 30, "Gyr_Z", "x"),
        &[],
        &[":30:", "Gyr_Z", "not a number"],
    );
    // 5. NaN in one quaternion component.
    case(
        "nan",
        &|f| set_cell(&mut f[1].1, 8, 40, "Quat_Y", "nan"),
        &[],
        &["head_export.csv:40:", "Quat_Y", "NaN"],
    );
    // 6. The clock going back.
    case(
        "backwards",
        &|f| set_cell(&mut f[0].1, 8, 50, "SampleTimeFine", "1000000"),
        &[],
        &[":50:", "SampleTimeFine", "goes back"],
    );
    // 7. An angular rate beyond any gyroscope's.
    case(
        "fast_gyro",
        &|f| set_cell(&mut f[0].1, 8, 20, "Gyr_X", "1e6"),
        &[],
        &[":20:", "Gyr_X", "beyond"],
    );
    // 8. --rate more than 5 % from the clock's.
    case(
        "rate_off",
        &|_| {},
        &["--rate", "100"],
        &["chest_export.csv:8:", "SampleTimeFine", "disagrees", "120"],
    );
    // 9. Another separator announced.
    case(
        "sep",
        &|f| f[0].1[0] = "sep=;".into(),
        &[],
        &["chest_export.csv:1:", "sep", "only comma-separated"],
    );
    // 10. A non-unit quaternion.
    case(
        "not_unit",
        &|f| {
            for c in ["Quat_W", "Quat_X", "Quat_Y", "Quat_Z"] {
                set_cell(&mut f[0].1, 8, 25, c, "0.9");
            }
        },
        &[],
        &[":25:", "Quat_W", "norm"],
    );
    // 11. A ragged row.
    case(
        "ragged",
        &|f| f[1].1[30].push_str(",1,2"),
        &[],
        &["head_export.csv:31:", "row", "cells for"],
    );
    assert!(cases >= 11, "{cases}");
}

#[test]
fn malformed_map_files_are_refused_with_file_line_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let d = folder(dir.path(), "rec", &good_mt());
    let cases: [(&str, &str, &[&str]); 5] = [
        (
            "mvnx.xml",
            "<?xml version=\"1.0\"?>\n<mvnx version=\"4\">\n<subject/>\n</mvnx>\n",
            &["mvnx.xml:2:", "mvnx", "not an OpenSense IMU mappings file"],
        ),
        (
            "cut.xml",
            "<XsensDataReaderSettings>\n<experimental_sensors>\n<ExperimentalSensor name=\"_00B42000\">\n<name_in_model>pel",
            &["cut.xml:", "ends inside"],
        ),
        (
            "unknown.xml",
            "<XsensDataReaderSettings>\n<experimental_sensors>\n<ExperimentalSensor name=\"_00B42000\">\n<name_in_model>tail_imu</name_in_model>\n</ExperimentalSensor>\n</experimental_sensors>\n</XsensDataReaderSettings>\n",
            &["unknown.xml:3:", "name_in_model", "tail_imu"],
        ),
        (
            "noname.xml",
            "<XsensDataReaderSettings>\n<experimental_sensors>\n<ExperimentalSensor>\n<name_in_model>pelvis_imu</name_in_model>\n</ExperimentalSensor>\n</experimental_sensors>\n</XsensDataReaderSettings>\n",
            &["noname.xml:3:", "ExperimentalSensor", "no `name` attribute"],
        ),
        (
            "map.toml",
            "00B42000 = \"waist\"\n00B42001 = \"right_fot\"\n",
            &["map.toml:2:", "00B42001", "unknown sensor `right_fot`"],
        ),
    ];
    for (name, text, want) in cases {
        let map = dir.path().join(name);
        std::fs::write(&map, text).unwrap();
        let err = refused(dir.path(), &d, &["--map", s(&map)], want);
        eprintln!("{name}: {}", err.trim());
    }
}

/// A 2 GiB file (sparse: a valid start, then zeros) is refused at its first overlong
/// line by the binary, whose memory stays bounded.
#[test]
fn a_2_gib_file_is_refused_in_bounded_memory() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("MT_big_right_foot.txt");
    let mut rng = common::rng(31);
    let l = Layout {
        orient: Orient::Quat,
        free: true,
        acc: false,
        gyro: true,
        clock: true,
    };
    let rows: Vec<FixtureRow> = (0..50u64)
        .map(|p| (p, 100 * p, Some(random_truth(&mut rng))))
        .collect();
    write_lines(&file, &mt_lines(Some("100Hz"), l, &rows));
    let f = std::fs::OpenOptions::new().write(true).open(&file).unwrap();
    f.set_len(2 << 30).unwrap();
    drop(f);
    let out = dir.path().join("big.ergo");
    let (ok, _, err) = ergostream(&["import", s(&file), "--out", s(&out)]);
    assert!(!ok && !err.contains("panicked"), "{err}");
    assert!(
        err.contains("MT_big_right_foot.txt:59: line longer than"),
        "{err}"
    );
    // SAFETY: getrusage only writes the struct it is given.
    let usage = unsafe {
        let mut u: libc::rusage = std::mem::zeroed();
        assert_eq!(libc::getrusage(libc::RUSAGE_CHILDREN, &mut u), 0);
        u
    };
    let max_rss_mb = usage.ru_maxrss as f64 / 1024.0;
    eprintln!("largest child's max RSS: {max_rss_mb:.1} MB");
    // The largest child of this test binary so far; a slurping reader would need 2 GiB.
    assert!(max_rss_mb < 200.0, "{max_rss_mb} MB");
}

// ---------------------------------------------------------------------------------
// Recordings as the vendors' software writes them.

/// An MT Manager text export as MT Manager writes it (OpenSense's example trials):
/// five `//` lines, a header with every time column, each empty on every row, `Acc`
/// and `Mat`, CR LF line ends. A row: its packet counter (`None`: the cell empty), its
/// sample (`None`: the orientation cells empty) and whether its Acc cells are filled.
fn mt_manager_text(rows: &[(Option<u64>, Option<Truth>, bool)]) -> String {
    let mut lines = vec![
        "// Start Time: Unknown".to_string(),
        "// Update Rate: 100.0Hz".into(),
        "// Filter Profile: human (46.1)".into(),
        "// Option Flags: AHS Disabled, ICC Disabled".into(),
        "// Firmware Version: 4.3.1".into(),
    ];
    let time = [
        "SampleTimeFine",
        "Year",
        "Month",
        "Day",
        "Second",
        "UTC_Nano",
        "UTC_Year",
        "UTC_Month",
        "UTC_Day",
        "UTC_Hour",
        "UTC_Minute",
        "UTC_Second",
        "UTC_Valid",
    ];
    let mut header = vec!["PacketCounter".to_string()];
    header.extend(time.map(String::from));
    header.extend(["Acc_X", "Acc_Y", "Acc_Z"].map(String::from));
    header.extend(orientation_cells(Orient::Mat, false, None).0);
    lines.push(header.join("\t"));
    for (counter, t, acc) in rows {
        let mut c = vec![counter.map_or(String::new(), |p| format!("{p:05}"))];
        c.extend(time.map(|_| String::new()));
        match t.as_ref().filter(|_| *acc) {
            Some(t) => c.extend(acc_of(t).iter().map(|v| format!("{v}"))),
            None => c.extend(vec![String::new(); 3]),
        }
        match t {
            Some(t) => c.extend(orientation_cells(Orient::Mat, false, Some(t)).1),
            None => c.extend(vec![String::new(); 9]),
        }
        lines.push(c.join("\t"));
    }
    let mut text = lines.join("\r\n");
    text.push_str("\r\n");
    text
}

/// MT Manager files as it writes them (CR LF, every time column empty, files of
/// different lengths, one row without its PacketCounter, one without Acc, one without
/// an orientation) import at the Update Rate line's 100 Hz aligned on PacketCounter:
/// the orientations those written to 1e-6, the union of the files' packets kept with
/// the missing samples marked.
#[test]
fn mt_manager_files_with_empty_time_columns_import() {
    let mut rng = common::rng(41);
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("trial");
    std::fs::create_dir(&rec).unwrap();
    let ids = ["00B421AF", "00B421E6", "00B42230"];
    let sites = [SensorSite::Waist, SensorSite::RightUpperLeg, SensorSite::T3];
    let (starts, ends) = ([0u64, 0, 4], [250u64, 243, 255]);
    let mut truth: Vec<HashMap<u64, Truth>> = vec![HashMap::new(); 3];
    let mut no_acc = Vec::new();
    for k in 0..3 {
        let mut rows = Vec::new();
        for p in starts[k]..ends[k] {
            let t = random_truth(&mut rng);
            match (k, p) {
                (1, 100) => rows.push((None, Some(t), true)),
                (2, 50) => rows.push((Some(p), None, true)),
                (0, 70) => {
                    rows.push((Some(p), Some(t), false));
                    truth[k].insert(p, t);
                    no_acc.push(p);
                }
                _ => {
                    rows.push((Some(p), Some(t), true));
                    truth[k].insert(p, t);
                }
            }
        }
        let name = format!("MT_012005D6_031-000_{}.txt", ids[k]);
        std::fs::write(rec.join(name), mt_manager_text(&rows)).unwrap();
    }
    let map = dir.path().join("myIMUMappings.xml");
    let sensors: String = ids
        .iter()
        .zip(["pelvis_imu", "femur_r_imu", "torso_imu"])
        .map(|(id, m)| {
            format!("\t\t<ExperimentalSensor name=\"_{id}\">\r\n\t\t\t<name_in_model>{m}</name_in_model>\r\n\t\t</ExperimentalSensor>\r\n")
        })
        .collect();
    std::fs::write(
        &map,
        format!("<?xml version=\"1.0\" encoding=\"UTF-8\" ?>\r\n<XsensDataReaderSettings>\r\n\t<experimental_sensors>\r\n{sensors}\t</experimental_sensors>\r\n\t<trial_prefix>MT_012005D6_031-000_</trial_prefix>\r\n</XsensDataReaderSettings>\r\n"),
    )
    .unwrap();
    let out = dir.path().join("trial.ergo");
    let (ok, _, err) = ergostream(&[
        "import",
        s(&rec),
        "--format",
        "xsens-mt",
        "--map",
        s(&map),
        "--out",
        s(&out),
    ]);
    assert!(ok, "{err}");
    assert!(!err.contains("panicked"));
    for want in [
        "00B421E6.txt: 1 rows with an empty PacketCounter: they cannot be placed, skipped",
        "00B421E6.txt: 1 of 243 samples lost (0.4 %) between its first and last, the longest gap 1 samples (0.010 s)",
        "00B42230.txt: 1 rows with an empty or NaN orientation: missing samples",
    ] {
        assert!(err.contains(want), "`{want}` not in: {err}");
    }
    let (rate_hz, frames) = frames_of(&out);
    assert_eq!(rate_hz, 100.0);
    assert_eq!(frames.len(), 255, "the union of the files' packets");
    let mut compared = 0;
    for p in 0..255u64 {
        let f = &frames[&p];
        assert_eq!(f.timestamp_ns, 1_000_000_000 + p * 10_000_000);
        for (k, site) in sites.iter().enumerate() {
            let ctx = format!("packet {p}, {}", site.name());
            match truth[k].get(&p) {
                Some(t) => {
                    check(f, *site, t, false, !no_acc.contains(&p) || k != 0, &ctx);
                    compared += 1;
                }
                None => assert!(missing(Some(f), *site), "{ctx}: should be missing"),
            }
        }
    }
    assert_eq!(compared, 250 + 242 + 250);
}

/// A Movella DOT export as the DOT app writes it: no `sep=` line, the tag, firmware,
/// app, `SyncStatus`, `OutputRate` (if any), filter and `StartTime` lines, the
/// copyright line and a blank one; quaternions, free acceleration and the `Status`
/// column. Rows: packet counter, SampleTimeFine (µs), sample.
fn dot_app_lines(tag: &str, rate: Option<&str>, start: &str, rows: &[(u64, u64, Truth)]) -> Vec<String> {
    let mut lines = vec![
        format!("DeviceTag:,{tag}"),
        "FirmwareVersion:,2.0.2".into(),
        "AppVersion:,2021.0.0".into(),
        "SyncStatus:,Synced".into(),
    ];
    lines.extend(rate.map(|r| format!("OutputRate:,{r}")));
    lines.extend([
        "FilterProfile:,General".to_string(),
        "Measurement Mode:,Extended (Quaternion)".into(),
        format!("StartTime:,{start}"),
        "\u{a9} Xsens Technologies B. V. 2005-2021".into(),
        String::new(),
        "PacketCounter,SampleTimeFine,Quat_W,Quat_X,Quat_Y,Quat_Z,FreeAcc_X,FreeAcc_Y,FreeAcc_Z,Status"
            .into(),
    ]);
    for (counter, clock, t) in rows {
        let mut c = vec![counter.to_string(), clock.to_string()];
        c.extend(orientation_cells(Orient::Quat, true, Some(t)).1);
        c.extend(t.free.iter().map(|v| format!("{v}")));
        c.push("0".into());
        lines.push(c.join(","));
    }
    lines
}

/// Packets `1..=n` with `lose` of them (never the first or the last) lost at random,
/// at most `max_run` in a row.
fn lost_packets(rng: &mut ChaCha8Rng, n: u64, lose: usize, max_run: u64) -> Vec<u64> {
    let mut lost: Vec<u64> = Vec::new();
    while lost.len() < lose {
        let p = rng.gen_range(2..n);
        if lost.contains(&p) {
            continue;
        }
        let run_with = |p: u64| {
            let below = (1..).take_while(|d| p >= *d && lost.contains(&(p - d))).count() as u64;
            let above = (1..).take_while(|d| lost.contains(&(p + d))).count() as u64;
            below + above + 1
        };
        if run_with(p) <= max_run {
            lost.push(p);
        }
    }
    lost.sort();
    lost
}

/// Three DOT real-time exports at 60 Hz with the app's names (`<tag>_<MAC>_<date>
/// _<time>.csv`, the MAC with and without `-`) and its default DeviceTag on all of
/// them, one file missing 45 % of its packets over Bluetooth (steps of up to 5
/// packets), another with one row whose SampleTimeFine is empty: imported at the
/// stated rate, the sensors told apart by their MACs (the map naming them each way),
/// the orientations within 1e-6, the missing samples exactly the lost packets, the
/// notices giving the counts and the longest gap.
#[test]
fn dot_real_time_files_with_lost_packets_import_at_the_stated_rate() {
    let mut rng = common::rng(42);
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("realtime");
    std::fs::create_dir(&rec).unwrap();
    let names = [
        "Xsens DOT_D4-22-CD-00-03-7A_20210301_170505.csv",
        "Xsens DOT_D422CD00037B_20210301_170505.csv",
        "Xsens DOT_D4-22-CD-00-03-7C_20210301_170506.csv",
    ];
    let sites = [
        SensorSite::RightLowerArm,
        SensorSite::RightUpperArm,
        SensorSite::T3,
    ];
    let lost = lost_packets(&mut rng, 352, 158, 4);
    let longest = lost
        .iter()
        .map(|p| (0..).take_while(|d| lost.contains(&(p + d))).count())
        .max()
        .unwrap();
    let mut truth: Vec<HashMap<u64, Truth>> = vec![HashMap::new(); 3];
    for (k, name) in names.iter().enumerate() {
        let mut rows = Vec::new();
        for p in 1..=352u64 {
            let t = random_truth(&mut rng);
            if k == 0 && lost.contains(&p) {
                continue;
            }
            truth[k].insert(p, t);
            rows.push((p, 3_000_000_000 + p * 1_000_000 / 60, t));
        }
        let mut lines = dot_app_lines("Xsens DOT", Some("60Hz"), "2021-03-01 17:05:05", &rows);
        if k == 2 {
            // A row without its SampleTimeFine cannot be placed: packet 200 is missing.
            let header = lines.iter().position(|l| l.starts_with("PacketCounter")).unwrap() + 1;
            set_cell(&mut lines, header, header + 200, "SampleTimeFine", "");
            truth[k].remove(&200);
        }
        write_lines(&rec.join(name), &lines);
    }
    let map = dir.path().join("dots.toml");
    std::fs::write(
        &map,
        "\"D4:22:CD:00:03:7A\" = \"right_lower_arm\"\nd4-22-cd-00-03-7b = right_upper_arm\nD422CD00037C = \"t3\"\n",
    )
    .unwrap();
    let out = dir.path().join("realtime.ergo");
    let (ok, _, err) = ergostream(&["import", s(&rec), "--map", s(&map), "--out", s(&out)]);
    assert!(ok, "{err}");
    assert!(!err.contains("panicked"));
    let want = format!(
        "{}: 158 of 352 samples lost (44.9 %) between its first and last, the longest gap {longest} samples ({:.3} s)",
        names[0],
        longest as f64 / 60.0
    );
    assert!(err.contains(&want), "`{want}` not in: {err}");
    for want in [
        format!(
            "{}: 1 rows with an empty SampleTimeFine: they cannot be placed, skipped",
            names[2]
        ),
        format!("{}: 1 of 352 samples lost (0.3 %)", names[2]),
    ] {
        assert!(err.contains(&want), "`{want}` not in: {err}");
    }
    assert_eq!(err.matches("samples lost").count(), 2, "{err}");
    let (rate_hz, frames) = frames_of(&out);
    assert_eq!(rate_hz, 60.0);
    assert_eq!(frames.len(), 352);
    for p in 1..=352u64 {
        let f = &frames[&(p - 1)];
        let t_s = (f.timestamp_ns - 1_000_000_000) as f64 * 1e-9;
        assert!(
            (t_s - (p - 1) as f64 / 60.0).abs() < 1e-5,
            "{t_s} s at packet {p}"
        );
        for (k, site) in sites.iter().enumerate() {
            let ctx = format!("packet {p}, {}", site.name());
            match truth[k].get(&p) {
                Some(t) => check(f, *site, t, false, true, &ctx),
                None => assert!(missing(Some(f), *site), "{ctx}: should be missing"),
            }
        }
        assert_eq!(
            missing(Some(f), sites[0]),
            lost.contains(&p),
            "packet {p}: missing exactly when lost"
        );
    }
}

/// A DOT offline recording of five sensors at 120 Hz whose clocks were not
/// synchronised: one StartTime in every file, PacketCounter from 0 in each, the
/// SampleTimeFine clocks in two groups about 2,300 s apart, files of different
/// lengths, three packets lost in one. Imported with a warning, aligned on the
/// counter (packet p of every file in frame p); refused with
/// `--require-synced-clocks`, and refused when the StartTimes differ.
#[test]
fn dot_files_with_unsynchronised_clocks_align_on_start_time_and_counter() {
    let mut rng = common::rng(43);
    let dir = tempfile::tempdir().unwrap();
    let sites = [
        SensorSite::Waist,
        SensorSite::RightUpperLeg,
        SensorSite::RightLowerLeg,
        SensorSite::LeftUpperLeg,
        SensorSite::LeftLowerLeg,
    ];
    let lengths = [600u64, 590, 610, 605, 598];
    let bases = [
        412_345_678u64,
        412_345_678,
        412_345_678,
        2_712_351_012,
        2_712_351_012,
    ];
    let names: Vec<String> = (0..5)
        .map(|k| format!("Xsens DOT_D4-22-CD-00-1A-0{k}_20240501_100000.csv"))
        .collect();
    let mut truth: Vec<HashMap<u64, Truth>> = vec![HashMap::new(); 5];
    let mut files: Files = Vec::new();
    for k in 0..5 {
        let mut rows = Vec::new();
        for p in 0..lengths[k] {
            let t = random_truth(&mut rng);
            if k == 4 && [100, 101, 300].contains(&p) {
                continue;
            }
            truth[k].insert(p, t);
            rows.push((p, bases[k] + p * 1_000_000 / 120, t));
        }
        let lines = dot_app_lines(
            &format!("DOT {}", k + 1),
            Some("120Hz"),
            "2024-05-01 10:00:00",
            &rows,
        );
        files.push((names[k].clone(), lines));
    }
    let map = dir.path().join("dots.toml");
    let text: String = sites
        .iter()
        .enumerate()
        .map(|(k, s)| format!("\"DOT {}\" = \"{}\"\n", k + 1, s.name()))
        .collect();
    std::fs::write(&map, text).unwrap();
    let rec = folder(dir.path(), "offline", &files);
    let out = dir.path().join("offline.ergo");
    let (ok, _, err) = ergostream(&["import", s(&rec), "--map", s(&map), "--out", s(&out)]);
    assert!(ok, "{err}");
    for want in [
        "warning: the sensors' clocks were not synchronised",
        "aligned on their one StartTime 2024-05-01 10:00:00 and PacketCounter",
        &format!("{}: 3 of 598 samples lost", names[4]),
    ] {
        assert!(err.contains(want), "`{want}` not in: {err}");
    }
    let (rate_hz, frames) = frames_of(&out);
    assert_eq!(rate_hz, 120.0);
    assert_eq!(frames.len(), 610);
    let mut compared = 0;
    for p in 0..610u64 {
        let f = &frames[&p];
        let t_s = (f.timestamp_ns - 1_000_000_000) as f64 * 1e-9;
        assert!((t_s - p as f64 / 120.0).abs() < 1e-6, "{t_s} s at packet {p}");
        for (k, site) in sites.iter().enumerate() {
            let ctx = format!("packet {p}, {}", site.name());
            match truth[k].get(&p) {
                Some(t) => {
                    check(f, *site, t, false, true, &ctx);
                    compared += 1;
                }
                None => assert!(missing(Some(f), *site), "{ctx}: should be missing"),
            }
        }
    }
    assert_eq!(compared, 600 + 590 + 610 + 605 + 595);
    // Refused on request.
    let err = refused(
        dir.path(),
        &rec,
        &["--map", s(&map), "--require-synced-clocks"],
        &[
            "not synchronised",
            "--require-synced-clocks",
            "_20240501_100000.csv",
        ],
    );
    eprintln!("required synced clocks: {}", err.trim());
    // Two recordings: the StartTimes differ.
    let later = "2024-05-01 10:38:20";
    for (_, lines) in files.iter_mut().skip(3) {
        for l in lines.iter_mut() {
            if l.starts_with("StartTime:") {
                *l = format!("StartTime:,{later}");
            }
        }
    }
    let rec = folder(dir.path(), "two_recordings", &files);
    let mut want: Vec<&str> = names.iter().map(String::as_str).collect();
    want.extend(["2024-05-01 10:00:00", later, "StartTimes differ"]);
    let err = refused(dir.path(), &rec, &["--map", s(&map)], &want);
    eprintln!("different StartTimes: {}", err.trim());
}

/// What stays refused: two DOT files of one MAC; two files whose only shared id is
/// what the map names; a DOT file without a stated rate whose clock steps are
/// irregular (file, line and field).
#[test]
fn dot_files_that_cannot_be_told_apart_or_timed_are_refused() {
    let mut rng = common::rng(44);
    let dir = tempfile::tempdir().unwrap();
    let rows = |rng: &mut ChaCha8Rng, step: &dyn Fn(&mut ChaCha8Rng) -> u64| {
        let mut clock = 1_000_000u64;
        (0..200u64)
            .map(|p| {
                clock += step(rng);
                (p, clock, random_truth(rng))
            })
            .collect::<Vec<_>>()
    };
    let regular = |_: &mut ChaCha8Rng| 16_667;
    let a = "Xsens DOT_D4-22-CD-00-03-7A_20210301_170505.csv";
    let b = "Xsens DOT_D422CD00037A_20210301_171210.csv";
    let files: Files = [a, b]
        .iter()
        .map(|n| {
            let r = rows(&mut rng, &regular);
            (
                n.to_string(),
                dot_app_lines("Xsens DOT", Some("60Hz"), "2021-03-01 17:05:05", &r),
            )
        })
        .collect();
    let d = folder(dir.path(), "one_mac", &files);
    let err = refused(dir.path(), &d, &[], &[a, b, "one MAC address, D4:22:CD:00:03:7A"]);
    eprintln!("one MAC: {}", err.trim());
    // The default tag named by the map, no MAC in the names.
    let files: Files = ["Xsens DOT_20210301_170505.csv", "Xsens DOT_20210301_170507.csv"]
        .iter()
        .map(|n| {
            let r = rows(&mut rng, &regular);
            (
                n.to_string(),
                dot_app_lines("Xsens DOT", Some("60Hz"), "2021-03-01 17:05:05", &r),
            )
        })
        .collect();
    let d = folder(dir.path(), "one_tag", &files);
    let map = dir.path().join("tag.toml");
    std::fs::write(&map, "\"Xsens DOT\" = \"chest\"\n").unwrap();
    let err = refused(
        dir.path(),
        &d,
        &["--map", s(&map)],
        &[
            "Xsens DOT_20210301_170505.csv",
            "Xsens DOT_20210301_170507.csv",
            "nothing tells them apart",
        ],
    );
    eprintln!("one tag: {}", err.trim());
    // No OutputRate line and steps of 4 to 30 ms.
    let r = rows(&mut rng, &|rng: &mut ChaCha8Rng| rng.gen_range(4_000..30_000));
    let lines = dot_app_lines("chest", None, "2021-03-01 17:05:05", &r);
    let header = lines.iter().position(|l| l.starts_with("PacketCounter")).unwrap() + 1;
    let d = folder(dir.path(), "irregular", &[(a.to_string(), lines)]);
    let err = refused(
        dir.path(),
        &d,
        &[],
        &[
            a,
            "SampleTimeFine",
            "irregular",
            "no `OutputRate` line",
            "give --rate",
        ],
    );
    let line: usize = err
        .split(&format!("{a}:"))
        .nth(1)
        .and_then(|rest| rest.split(':').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no line in {err}"));
    assert!(line > header + 1 && line <= header + 200, "{line}: {err}");
    eprintln!("irregular: {}", err.trim());
}

/// OpenSense orientation tables (.sto), orientation CSV and derived rates.
mod opensense {
    use ergostream::interchange::formats::opensim::{read_orientations, write_orientations};
    use ergostream::interchange::formats::orientation_csv;
    use ergostream::interchange::{derive_rates, parse_map, World};
    use ergostream_proto::{ImuFrame, SensorSite};

    fn frames() -> Vec<ImuFrame> {
        use ergostream::sim::publish::SimConfig;
        let args = SimConfig::offline(
            "squat-asymmetric-close",
            ergostream::sim::suit::Noise::Typical,
            1,
            ergostream::model::spec::BodySpec::default(),
        );
        let mut s = ergostream::sim::publish::Simulation::new(&args).unwrap();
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
