//! Sensor layouts: suits with a subset of the 16 sensors, their assumed joints, and the
//! bad layouts that are refused.

mod common;

use std::path::Path;

use ergostream::analysis::analyze::{analyze, Filtering, Sink};
use ergostream::ergo::format;
use ergostream::interchange::formats::opensim::opensense_name;
use ergostream::interchange::{import, ImportConfig};
use ergostream::model::layout::SensorLayout;
use ergostream::model::sensors::sensor_placement;
use ergostream::model::Model;
use ergostream::pipeline::recording_run::Row;
use ergostream::pipeline::PipelineConfig;
use ergostream_proto::{flags, SensorSite};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use rand::Rng;

/// The eight sensors of a lower-body + trunk suit.
const LOWER_BODY: [SensorSite; 8] = [
    SensorSite::Waist,
    SensorSite::T3,
    SensorSite::RightUpperLeg,
    SensorSite::LeftUpperLeg,
    SensorSite::RightLowerLeg,
    SensorSite::LeftLowerLeg,
    SensorSite::RightFoot,
    SensorSite::LeftFoot,
];

/// Orientation of every model frame relative to frame 0 for joint angles `q`, composed
/// here from the model's DH twists and offsets (`Rx(alpha) Rz(theta_offset + q)`), not
/// by the library's kinematics.
fn frame0_from_frames(model: &Model, q: &[f64]) -> Vec<Matrix3<f64>> {
    let mut out: Vec<Matrix3<f64>> = Vec::with_capacity(model.n_frames());
    out.push(Matrix3::identity());
    for link in &model.links[1..] {
        let alpha = link.sin_alpha.atan2(link.cos_alpha);
        let theta = link.theta_offset + link.q_index.map_or(0.0, |v| q[v]);
        let rx = Rotation3::from_axis_angle(&Vector3::x_axis(), alpha);
        let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), theta);
        out.push(out[link.parent] * rx.matrix() * rz.matrix());
    }
    out
}

/// A smooth movement from a still N-pose: every joint variable rises from zero at 2 s
/// as `a (1 - cos(w (t - 2))) / 2`, its own amplitude `a` and rate `w`.
struct Movement {
    amplitude: Vec<f64>,
    rate: Vec<f64>,
}

impl Movement {
    fn new(model: &Model, rng: &mut impl Rng) -> Self {
        Movement {
            amplitude: (0..model.nv()).map(|_| rng.gen_range(-0.6..0.6)).collect(),
            rate: (0..model.nv())
                .map(|_| std::f64::consts::TAU * rng.gen_range(0.15..0.35))
                .collect(),
        }
    }

    fn q(&self, t: f64) -> Vec<f64> {
        let s = (t - 2.0).max(0.0);
        self.amplitude
            .iter()
            .zip(&self.rate)
            .map(|(a, w)| a * (1.0 - (w * s).cos()) / 2.0)
            .collect()
    }
}

/// Writes an OpenSense orientation table (OpenSim's y-up ground) of `sites` worn on
/// `model` doing `movement` for `frames` frames at 100 Hz: each sensor mounted on its
/// segment with a random rotation up to 30°, the subject facing a random heading.
fn write_sto(
    path: &Path,
    model: &Model,
    movement: &Movement,
    sites: &[SensorSite],
    frames: usize,
    rng: &mut impl Rng,
) {
    let heading = rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI);
    // Frame 0 is y up like OpenSim's ground: the subject turned about the vertical.
    let ground_from_frame0 = *Rotation3::from_axis_angle(&Vector3::y_axis(), heading).matrix();
    let n_pose = frame0_from_frames(model, &vec![0.0; model.nv()]);
    let mut mounts: Vec<(usize, Matrix3<f64>)> = sites
        .iter()
        .map(|&s| {
            let axis = Vector3::new(
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
            );
            let angle = rng.gen_range(0.0..30f64.to_radians());
            (
                sensor_placement(model, s).0,
                *Rotation3::new(axis.normalize() * angle).matrix(),
            )
        })
        .collect();
    // One still N-pose cannot tell a yaw the sensors share on their segments from the
    // subject's heading: the calibration takes the sensors' mean heading as the
    // subject's. Turn the mountings together about the vertical so that it is.
    let forward = mounts.iter().fold(Vector3::zeros(), |sum, (f, m)| {
        sum + n_pose[*f] * m * n_pose[*f].transpose() * Vector3::z()
    });
    let turn = *Rotation3::from_axis_angle(&Vector3::y_axis(), -forward.x.atan2(forward.z)).matrix();
    for (f, m) in &mut mounts {
        *m = n_pose[*f].transpose() * turn * n_pose[*f] * *m;
    }
    let mut text = String::from(
        "DataRate=100.000000\nDataType=Quaternion\nversion=3\nOpenSimVersion=4.1\nendheader\ntime",
    );
    for s in sites {
        text.push('\t');
        text.push_str(opensense_name(*s));
    }
    text.push('\n');
    for k in 0..frames {
        let t = k as f64 / 100.0;
        let frames0 = frame0_from_frames(model, &movement.q(t));
        text.push_str(&format!("{t:.6}"));
        for (frame, segment_from_sensor) in &mounts {
            let r = ground_from_frame0 * frames0[*frame] * segment_from_sensor;
            let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
            text.push_str(&format!("\t{:.10},{:.10},{:.10},{:.10}", q.w, q.i, q.j, q.k));
        }
        text.push('\n');
    }
    std::fs::write(path, text).unwrap();
}

/// Rows of an analysis, kept.
#[derive(Default)]
struct Rows(Vec<Row>);

impl Sink for Rows {
    type Error = std::convert::Infallible;
    fn rows(&mut self, rows: &[Row]) -> Result<(), Self::Error> {
        self.0.extend_from_slice(rows);
        Ok(())
    }
    fn alerts(&mut self, _: &[ergostream::pipeline::monitor::Alert]) -> Result<(), Self::Error> {
        Ok(())
    }
}

fn imported(dir: &Path, sto: &Path) -> std::path::PathBuf {
    let out = dir.join("imported.ergo");
    import(
        &ImportConfig {
            table: sto.into(),
            out: out.clone(),
            format: None,
            world: None,
            map: None,
            rate_hz: None,
            subject: 1,
            force: false,
            require_synced_clocks: false,
        },
        |_| {},
    )
    .unwrap();
    out
}

/// The must-show of sensor layouts: an OpenSense file of a lower-body + trunk suit (8
/// IMUs, orientations only) imports, and `analyze` recovers the hips, knees, ankles and
/// L5/S1 (and so the pelvis on the right leg) to 1e-4 rad noise-free, the arms and head
/// assumed.
#[test]
fn an_opensense_lower_body_file_gives_leg_and_trunk_angles() {
    let model = common::paper();
    let mut rng = common::rng(11);
    let movement = Movement::new(&model, &mut rng);
    let dir = tempfile::tempdir().unwrap();
    let sto = dir.path().join("lower_body.sto");
    write_sto(&sto, &model, &movement, &LOWER_BODY, 1000, &mut rng);
    let session = imported(dir.path(), &sto);
    let mut reader = format::open(&session).unwrap();
    let a = analyze(
        &model,
        &mut reader,
        PipelineConfig::default(),
        Filtering::ZeroPhase,
        None,
        |_| Ok(Rows::default()),
    )
    .unwrap();
    let rows = a.sink.expect("the analysis gives rows").0;
    let sensed: Vec<usize> = [
        1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14, 15, 16, 17, 18, 19, 21, 22, 23,
    ]
    .iter()
    .map(|&f| model.q_index_of_frame(f).unwrap())
    .collect();
    let mut compared = 0;
    let mut worst = (0.0f64, 0);
    for r in &rows {
        // Sensor time is 1 s plus the table's time; away from the filter's start-up at
        // the movement's onset and its end.
        let t = (r.time_ns as f64 - 1e9) * 1e-9;
        if !(4.5..=8.5).contains(&t) {
            continue;
        }
        let truth = movement.q(t);
        for &v in &sensed {
            let e = (r.q[v] - truth[v]).abs();
            if e > worst.0 {
                worst = (e, v);
            }
        }
        compared += 1;
    }
    assert!(compared > 350, "{compared} rows compared");
    assert!(worst.0 < 1e-4, "q_{} off by {:e} rad", worst.1, worst.0);
    eprintln!("sensed joint angles within {:.1e} rad", worst.0);
    let mut assumed = a.assumed_joints.clone();
    assumed.sort();
    assert_eq!(
        assumed,
        [
            "left_elbow",
            "left_shoulder",
            "left_wrist",
            "neck",
            "right_elbow",
            "right_shoulder",
            "right_wrist"
        ]
    );
    // The assumed joints hold the N-pose; every row says some are assumed.
    let assumed_variables = [25, 26, 27, 28, 31, 32, 33, 35, 36, 37, 38, 41, 42, 43, 45, 46, 47]
        .map(|f| model.q_index_of_frame(f).unwrap());
    for r in &rows {
        assert!(assumed_variables.iter().all(|&v| r.q[v] == 0.0));
        assert_ne!(r.flags & flags::ASSUMED_JOINTS, 0);
    }
}

fn evaluate_layout(
    task: &str,
    layout: &str,
) -> Result<ergostream::tools::evaluate::Report, ergostream::tools::evaluate::EvaluateError> {
    evaluate_layout_from(task, layout, ergostream::pipeline::Root::RightFoot)
}

fn evaluate_layout_from(
    task: &str,
    layout: &str,
    root: ergostream::pipeline::Root,
) -> Result<ergostream::tools::evaluate::Report, ergostream::tools::evaluate::EvaluateError> {
    use ergostream::tools::evaluate::{evaluate, EvaluateConfig};
    evaluate(&EvaluateConfig {
        task: task.into(),
        noise: ergostream::sim::suit::Noise::None,
        filter: ergostream::pipeline::filter_choice("sg-gyro").unwrap(),
        repetitions: 1,
        seed: 1,
        load_kg: 10.0,
        body: ergostream::model::spec::BodySpec::default(),
        layout: SensorLayout::named(layout).unwrap(),
        root,
        heading_errors: Default::default(),
        headings: ergostream::pipeline::heading::HeadingMode::Shared,
    })
}

/// `evaluate --layout`: noise-free, the sensed joints follow the truth, the assumed
/// ones are listed, and they move in the task (so their error is measured).
#[test]
fn evaluate_runs_the_layouts_with_the_right_foot_sensor() {
    let task = "squat-asymmetric-close";
    let full = evaluate_layout(task, "full").unwrap();
    assert!(full.assumed_joints.is_empty());
    assert!(
        full.raw_angle_max_error_rad <= 1e-6,
        "{:e}",
        full.raw_angle_max_error_rad
    );
    let lower = evaluate_layout(task, "lower-body").unwrap();
    assert_eq!(lower.layout, "lower-body");
    assert!(
        lower.raw_angle_max_error_rad <= 1e-6,
        "{:e}",
        lower.raw_angle_max_error_rad
    );
    let mut assumed = lower.assumed_joints.clone();
    assumed.sort();
    assert_eq!(
        assumed,
        [
            "left_elbow",
            "left_shoulder",
            "left_wrist",
            "neck",
            "right_elbow",
            "right_shoulder",
            "right_wrist"
        ]
    );
    let rmse = |r: &ergostream::tools::evaluate::Report, joint: &str| {
        r.joint_angle_rmse_rad.iter().find(|j| j.0 == joint).unwrap().1
    };
    // The shoulders reach for the box in the truth: holding them at the N-pose is
    // measured as their error, and it reaches the L5/S1 loads.
    assert!(
        rmse(&lower, "right_shoulder") > 0.1,
        "{}",
        rmse(&lower, "right_shoulder")
    );
    assert!(rmse(&full, "right_shoulder") < 0.01);
    for joint in ["right_hip", "left_knee", "l5s1"] {
        assert!((rmse(&lower, joint) - rmse(&full, joint)).abs() < 1e-9, "{joint}");
    }
    assert!(
        lower.l5s1[0].rmse > 2.0 * full.l5s1[0].rmse,
        "{} {}",
        lower.l5s1[0].rmse,
        full.l5s1[0].rmse
    );
}

/// Layouts without the right-foot sensor need the loads rooted at the pelvis, which
/// this build does not have: a clear error, not a run with the base guessed.
#[test]
fn layouts_without_the_right_foot_sensor_are_refused_for_loads() {
    for layout in ["upper-body", "trunk"] {
        let e = evaluate_layout("squat-asymmetric-close", layout).unwrap_err();
        let chain = ergostream::support::text::error_chain(&e);
        assert!(chain.contains("no `right_foot` sensor"), "{chain}");
        assert!(chain.contains("pelvis"), "{chain}");
        assert!(chain.contains(layout), "{chain}");
    }
}

/// Layouts without leg sensors, from the pelvis up: noise-free, the upper body's L5/S1
/// loads do not depend on the legs, so a suit with every upper-body sensor gives the
/// full suit's pelvis-rooted loads; the trunk-only suit holds the arms at the N-pose
/// (their error is in its figures, which are printed).
#[test]
fn layouts_without_leg_sensors_give_loads_from_the_pelvis() {
    use ergostream::pipeline::Root;
    let task = "squat-asymmetric-close";
    let full = evaluate_layout_from(task, "full", Root::Pelvis).unwrap();
    let upper = evaluate_layout_from(task, "upper-body", Root::Pelvis).unwrap();
    let trunk = evaluate_layout_from(task, "trunk", Root::Pelvis).unwrap();
    for r in [&full, &upper, &trunk] {
        println!(
            "{}: L5/S1 RMSE extension {:.2}, lateral {:.2}, twist {:.2} N m",
            r.layout, r.l5s1[0].rmse, r.l5s1[1].rmse, r.l5s1[2].rmse
        );
    }
    for axis in 0..3 {
        let (f, u) = (full.l5s1[axis].rmse, upper.l5s1[axis].rmse);
        assert!(
            (f - u).abs() <= 1e-3 * f.max(1.0),
            "axis {axis}: full {f}, upper-body {u}"
        );
    }
    assert!(trunk.assumed_joints.iter().any(|j| j == "right_shoulder"));
    assert!(trunk.l5s1[0].rmse.is_finite() && trunk.l5s1[0].rmse > upper.l5s1[0].rmse);
}

/// The kinematics of layouts without leg sensors: the pelvis carries the base, the
/// legs are assumed, the sensed joints follow the truth noise-free.
#[test]
fn kinematics_of_layouts_without_leg_sensors() {
    use ergostream::pipeline::calibrate::{Calibrator, LayoutSource, StillnessConfig};
    use ergostream::pipeline::kinematics::{Kinematics, RawKinematics};
    use ergostream::sim::publish::{SimConfig, Simulation};
    let model = common::paper();
    for (name, sensed) in [
        (
            "upper-body",
            vec![
                21, 22, 23, 25, 26, 27, 28, 31, 32, 33, 35, 36, 37, 38, 41, 42, 43, 45, 46, 47,
            ],
        ),
        ("trunk", vec![21, 22, 23]),
    ] {
        let layout = SensorLayout::named(name).unwrap();
        let mut config = SimConfig::offline(
            "squat-asymmetric-close",
            ergostream::sim::suit::Noise::None,
            2,
            ergostream::model::spec::BodySpec::default(),
        );
        config.layout = layout;
        let mut session = Simulation::new(&config).unwrap();
        let detected = LayoutSource::Detect;
        let required = SensorLayout::of(&[SensorSite::Waist]).unwrap();
        let mut calibrator = Calibrator::new(&model, StillnessConfig::default(), 100.0, detected, required);
        let mut kinematics = Kinematics::new(
            &model,
            SensorLayout::FULL,
            true,
            ergostream::pipeline::Root::Pelvis,
        )
        .unwrap();
        let mut raw = RawKinematics::new(&model);
        let mut calibration = None;
        let sensed: Vec<usize> = sensed
            .iter()
            .map(|&f| model.q_index_of_frame(f).unwrap())
            .collect();
        let (mut worst, mut assumed_moved, mut outputs) = (0.0f64, 0.0f64, 0);
        for k in 0..650 {
            let (frame, truth) = session.step(0, k, 1_000_000_000 + k * 10_000_000).unwrap();
            let (frame, truth) = (frame.unwrap(), *truth);
            assert_eq!(
                frame.valid_mask,
                layout.mask(),
                "{name}: the suit wears its layout"
            );
            if calibration.is_none() {
                if let Some(c) = calibrator.observe(&frame) {
                    assert_eq!(c.layout, layout, "{name}: detected from the still window");
                    kinematics.set_layout(&model, c.layout, &mut raw);
                    kinematics.start_at_n_pose(&model, c.heading_rad, &mut raw);
                    calibration = Some(c);
                }
                continue;
            }
            kinematics.process(&frame, calibration.as_ref().unwrap(), &mut raw);
            assert_ne!(raw.flags & flags::ASSUMED_JOINTS, 0);
            for v in 0..model.nv() {
                if sensed.contains(&v) {
                    worst = worst.max((raw.q[v] - truth.q[v]).abs());
                } else {
                    assert_eq!(raw.q[v], 0.0, "{name}: q_{v} is assumed");
                    assumed_moved = assumed_moved.max(truth.q[v].abs());
                }
            }
            outputs += 1;
        }
        assert!(outputs > 400, "{name}: {outputs}");
        assert!(worst < 1e-6, "{name}: sensed joints off by {worst:e} rad");
        assert!(
            assumed_moved > 0.5,
            "{name}: the assumed joints move in the truth ({assumed_moved} rad)"
        );
        let mut names = kinematics.assumed_joints(&model);
        names.sort();
        let legs = [
            "left_ankle",
            "left_hip",
            "left_knee",
            "right_ankle",
            "right_hip",
            "right_knee",
        ];
        let expected: Vec<&str> = match name {
            "upper-body" => legs.to_vec(),
            _ => {
                let mut all = legs.to_vec();
                all.extend(["left_elbow", "left_shoulder", "left_wrist", "neck"]);
                all.extend(["right_elbow", "right_shoulder", "right_wrist"]);
                all.sort();
                all
            }
        };
        assert_eq!(names, expected, "{name}");
    }
}

/// A session of simulated frames (typical noise, squat) whose header lists `layout`,
/// with `edit` applied to each frame.
fn session_with_header_layout(
    path: &Path,
    layout: &[&str],
    frames: u64,
    mut edit: impl FnMut(&mut ergostream_proto::ImuFrame),
) {
    use ergostream::ergo::format::{Header, Record, SessionWriter};
    use ergostream::sim::publish::{SimConfig, Simulation};
    let config = SimConfig::offline(
        "squat-asymmetric-close",
        ergostream::sim::suit::Noise::Typical,
        1,
        ergostream::model::spec::BodySpec::default(),
    );
    let mut s = Simulation::new(&config).unwrap();
    let mut header = Header::new(1, "paper", "test", 100.0);
    header.sensor_layout = layout.iter().map(|s| s.to_string()).collect();
    let file = std::fs::File::create(path).unwrap();
    let mut w = SessionWriter::new(std::io::BufWriter::new(file), &header).unwrap();
    for k in 0..frames {
        if let Some(mut f) = s.step(0, k, 1_000_000_000 + k * 10_000_000).unwrap().0 {
            edit(&mut f);
            w.write(&Record::Imu(Box::new(f))).unwrap();
        }
    }
    w.flush().unwrap();
}

fn cli(args: &[&str]) -> (bool, String, String) {
    let prefix = common::procs::Prefix::new("layouts");
    let o = common::procs::ergostream(&prefix, args).output().unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

const LOWER_BODY_NAMES: [&str; 8] = [
    "right_foot",
    "left_foot",
    "right_lower_leg",
    "left_lower_leg",
    "right_upper_leg",
    "left_upper_leg",
    "waist",
    "t3",
];

/// A session of a lower-body suit: `inspect` gives its layout and the joints it
/// assumes, `analyze` says which are assumed and writes its tables.
#[test]
fn inspect_and_analyze_name_the_layout_and_the_assumed_joints() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("lower.ergo");
    let lower = SensorLayout::named("lower-body").unwrap().mask();
    session_with_header_layout(&path, &LOWER_BODY_NAMES, 500, |f| f.valid_mask &= lower);
    let file = path.to_str().unwrap();
    let (ok, out, err) = cli(&["inspect", file]);
    assert!(ok, "{err}");
    assert!(
        out.contains("sensor layout: lower-body (8: right_foot, left_foot, right_lower_leg, left_lower_leg, right_upper_leg, left_upper_leg, waist, t3)"),
        "{out}"
    );
    assert!(
        out.contains("assumed joints (no sensor): right_shoulder, right_elbow, right_wrist, left_shoulder, left_elbow, left_wrist, neck"),
        "{out}"
    );
    // Dropouts are counted for the layout's sensors only: none is missing all along.
    assert!(!out.contains("head 5"), "{out}");
    let (ok, out, err) = cli(&["analyze", file, "--no-plot"]);
    assert!(ok, "{err}");
    assert!(
        out.contains("assumed joints (no sensor; held at the N-pose): right_shoulder, right_elbow, right_wrist, left_shoulder, left_elbow, left_wrist, neck"),
        "{out}"
    );
}

/// Bad layouts: without the pelvis sensor, with a sensor that never reports, with two
/// sensors on one site: each a clear error naming the sensor.
#[test]
fn a_session_without_the_pelvis_sensor_is_refused_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("no_pelvis.ergo");
    let layout = ["right_foot", "left_foot", "t3", "head"];
    let mask = SensorLayout::from_names(&layout).unwrap().mask();
    session_with_header_layout(&path, &layout, 300, |f| f.valid_mask &= mask);
    let file = path.to_str().unwrap();
    let (ok, out, err) = cli(&["inspect", file]);
    assert!(ok, "inspect reads it: {err}");
    assert!(
        out.contains("the pipeline cannot run this layout: no `waist` sensor"),
        "{out}"
    );
    assert!(
        out.contains("sensor layout: right_foot, left_foot, t3, head"),
        "{out}"
    );
    let (ok, _, err) = cli(&["analyze", file, "--no-plot"]);
    assert!(!ok);
    assert!(
        err.contains("no `waist` sensor: every layout needs the pelvis (waist) sensor"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn a_declared_sensor_that_never_reports_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("silent.ergo");
    let lower = SensorLayout::named("lower-body").unwrap().mask();
    session_with_header_layout(&path, &LOWER_BODY_NAMES, 400, |f| {
        f.valid_mask &= lower & !(1 << SensorSite::LeftFoot as u32)
    });
    let file = path.to_str().unwrap();
    let (ok, out, _) = cli(&["inspect", file]);
    assert!(out.contains("never reports: left_foot"), "{out}");
    assert!(ok);
    let (ok, _, err) = cli(&["analyze", file, "--no-plot"]);
    assert!(!ok);
    assert!(
        err.contains("no output: sensors of the session's layout never present in a frame the checks accept: left_foot"),
        "{err}"
    );
}

#[test]
fn two_sensors_on_one_site_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    // A session header listing a sensor twice.
    let path = dir.path().join("twice.ergo");
    session_with_header_layout(&path, &["waist", "t3", "right_foot", "waist"], 10, |_| {});
    for command in ["inspect", "analyze"] {
        let (ok, _, err) = cli(&[command, path.to_str().unwrap()]);
        assert!(!ok, "{command}");
        assert!(
            err.contains(
                "header: sensor layout: sensor `waist` is listed twice: two sensors cannot claim one site"
            ),
            "{command}: {err}"
        );
    }
    // An OpenSense table with two columns for the pelvis sensor.
    let model = common::paper();
    let mut rng = common::rng(3);
    let movement = Movement::new(&model, &mut rng);
    let sto = dir.path().join("two_pelvis.sto");
    write_sto(&sto, &model, &movement, &LOWER_BODY, 300, &mut rng);
    let text = std::fs::read_to_string(&sto)
        .unwrap()
        .replace("\ttorso_imu", "\twaist");
    std::fs::write(&sto, text).unwrap();
    let out = dir.path().join("two_pelvis.ergo");
    let (ok, _, err) = cli(&["import", sto.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(!ok);
    assert!(err.contains("a second column for sensor waist"), "{err}");
    // A layout given on the command line.
    let (ok, _, err) = cli(&["evaluate", "--layout", "waist,t3,t3"]);
    assert!(!ok);
    assert!(err.contains("sensor `t3` is listed twice"), "{err}");
}

/// An OpenSense table whose column for a sensor holds no sample: the import says so and
/// leaves the sensor out of the session's layout; its joint is assumed.
#[test]
fn an_imported_column_without_samples_is_left_out_of_the_layout() {
    let model = common::paper();
    let mut rng = common::rng(5);
    let movement = Movement::new(&model, &mut rng);
    let dir = tempfile::tempdir().unwrap();
    let sto = dir.path().join("silent_head.sto");
    let mut sites = LOWER_BODY.to_vec();
    sites.push(SensorSite::Head);
    write_sto(&sto, &model, &movement, &sites, 300, &mut rng);
    let text: String = std::fs::read_to_string(&sto)
        .unwrap()
        .lines()
        .map(|l| match l.rsplit_once('\t') {
            Some((rest, last)) if last.contains(',') => format!("{rest}\tnan,nan,nan,nan\n"),
            _ => format!("{l}\n"),
        })
        .collect();
    std::fs::write(&sto, text).unwrap();
    let out = dir.path().join("silent_head.ergo");
    let (ok, _, err) = cli(&["import", sto.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(ok, "{err}");
    let notice = err
        .lines()
        .find(|l| l.contains("no samples of"))
        .unwrap_or_default();
    assert!(
        notice.contains(", head: left out of the session's sensor layout (their joints are assumed)"),
        "{err}"
    );
    let reader = format::open(&out).unwrap();
    assert_eq!(
        reader.header.layout(),
        Ok(SensorLayout::named("lower-body").unwrap())
    );
}

fn service_config(text: &str) -> Result<ergostream::service::ServiceConfig, String> {
    ergostream::service::ServiceConfig::parse(text, Path::new("service.toml")).map_err(|e| e.to_string())
}

/// `layout` in the service configuration: for every subject or per subject, a named
/// layout or a list of sensors, `detect` (the default) to take the sensors that report
/// in the first still window.
#[test]
fn the_service_configuration_declares_layouts() {
    use ergostream::pipeline::calibrate::LayoutSource;
    let c = service_config(
        "subjects = [1, 2, 3]\nlayout = \"lower-body\"\n[subject.2]\nlayout = [\"waist\", \"t3\", \"right_foot\"]\n[subject.3]\nlayout = \"detect\"\n",
    )
    .unwrap();
    let lower = SensorLayout::named("lower-body").unwrap();
    assert_eq!(c.layout_for(1), LayoutSource::Declared(lower));
    let listed = SensorLayout::of(&[SensorSite::Waist, SensorSite::T3, SensorSite::RightFoot]).unwrap();
    assert_eq!(c.layout_for(2), LayoutSource::Declared(listed));
    assert_eq!(c.layout_for(3), LayoutSource::Detect);
    assert_eq!(service_config("").unwrap().layout_for(1), LayoutSource::Detect);
    // A subject section with a layout only keeps the common limits.
    assert_eq!(c.limits_for(2), c.limits);
    for (text, expected) in [
        (
            "[subject.4]\nlayout = [\"t3\", \"head\"]\n",
            "service.toml: subject.4.layout: sensor layout t3, head: no `waist` sensor",
        ),
        (
            "layout = [\"waist\", \"right_foot\", \"waist\"]\n",
            "service.toml: layout: sensor `waist` is listed twice",
        ),
        (
            "layout = \"legs\"\n",
            "service.toml: layout: `legs` is neither a named layout",
        ),
        (
            "[subject.1]\nlayout = \"trunk\"\n",
            "service.toml: subject.1.layout: sensor layout trunk (2: waist, t3): no `right_foot` sensor",
        ),
    ] {
        let e = service_config(text).unwrap_err();
        assert!(e.starts_with(expected), "{text}: {e}");
    }
}

/// `ergostream run` with a layout, fed by `simulate --layout`; returns the service's
/// log and the loads a subscriber received.
fn serve(
    test: &str,
    run_layout: Option<&str>,
    suit_layout: &str,
    frames: u32,
) -> (String, Vec<ergostream_proto::LoadFrame>) {
    use common::procs::Prefix;
    use common::scenario::Scenario;
    let prefix = Prefix::new(test);
    let mut args = vec!["--subject-id", "9"];
    if let Some(l) = run_layout {
        args.extend(["--layout", l]);
    }
    let mut s = Scenario::run(&prefix, &args);
    let loads = s.subscribe(&["loads", "--subject", "9", "--format", "jsonl"]);
    s.wait_ready();
    let frames = frames.to_string();
    s.simulate(&[
        "--first-subject",
        "9",
        "--noise",
        "none",
        "--count",
        &frames,
        "--speed",
        "2",
        "--layout",
        suit_layout,
    ]);
    std::thread::sleep(std::time::Duration::from_millis(300));
    let log = s.stop();
    (log, s[loads].json())
}

/// The service learns a lower-body suit's layout from its still window, logs the
/// assumed joints and flags its outputs.
#[test]
fn the_service_detects_a_layout_and_logs_the_assumed_joints() {
    let (log, loads) = serve("detect", None, "lower-body", 250);
    assert!(
        log.contains(
            "assumed joints (no sensor; held at the N-pose, outputs flagged ASSUMED_JOINTS): right_shoulder, right_elbow, right_wrist, left_shoulder, left_elbow, left_wrist, neck"
        ),
        "{log}"
    );
    assert!(!loads.is_empty(), "{log}");
    assert!(loads.iter().all(|f| f.flags & flags::ASSUMED_JOINTS != 0));
}

/// A configured sensor that never reports: the service names it and keeps waiting.
#[test]
fn the_service_names_a_configured_sensor_that_never_reports() {
    let suit = "right_foot,right_lower_leg,left_lower_leg,right_upper_leg,left_upper_leg,waist,t3";
    let (log, loads) = serve("silent", Some("lower-body"), suit, 250);
    assert!(
        log.contains(
            "calibration: sensor `left_foot` reported in 0 of the 100 frames of a still window (calibration needs it in at least half); waiting"
        ),
        "{log}"
    );
    assert!(loads.is_empty());
    assert!(!log.contains("panicked"), "{log}");
}

/// Samples of sensors the header does not declare are not read: the analysis is the
/// one of the frames without them.
#[test]
fn samples_outside_the_layout_are_not_read() {
    let model = common::paper();
    let dir = tempfile::tempdir().unwrap();
    let lower = SensorLayout::named("lower-body").unwrap().mask();
    let (all, masked) = (dir.path().join("all.ergo"), dir.path().join("masked.ergo"));
    session_with_header_layout(&all, &LOWER_BODY_NAMES, 400, |_| {});
    session_with_header_layout(&masked, &LOWER_BODY_NAMES, 400, |f| f.valid_mask &= lower);
    let rows = |path: &Path| {
        let mut reader = format::open(path).unwrap();
        let a = analyze(
            &model,
            &mut reader,
            PipelineConfig::default(),
            Filtering::Live,
            None,
            |_| Ok(Rows::default()),
        )
        .unwrap();
        a.sink.unwrap().0
    };
    let (a, b) = (rows(&all), rows(&masked));
    assert!(a.len() > 200);
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!((x.q, x.named, x.flags), (y.q, y.named, y.flags));
    }
}
