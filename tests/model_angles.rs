//! Named joint angles: every one of the paper model moves the body the way its name
//! says, seen on world positions of frame origins (forward kinematics, independent of
//! the DH signs), on both sides; and the model file's angle table is validated.

mod common;

use common::*;
use ergostream::model::Model;
use ergostream_proto::N_NAMED_ANGLES;
use nalgebra::Vector3;

type V = Vector3<f64>;

/// Anatomical directions, as coordinates (left, up, forward).
const LEFT: V = V::new(1.0, 0.0, 0.0);
const UP: V = V::new(0.0, 1.0, 0.0);
const FORWARD: V = V::new(0.0, 0.0, 1.0);

/// Angle of every test motion, degrees.
const DEG: f64 = 30.0;
/// Least displacement of the watched point along the expected direction, m.
const MIN_M: f64 = 0.01;
/// Least share of the displacement along that direction (a rotation about another
/// axis moves the point across it, not along it).
const MIN_ALONG: f64 = 0.9;

/// A segment's anatomical axes, from frame origins: `left` and `up` orthonormalised,
/// `forward = left x up`.
struct Axes {
    left: V,
    up: V,
    forward: V,
}

impl Axes {
    fn new(left: V, up: V) -> Self {
        let left = left.normalize();
        let up = (up - left * up.dot(&left)).normalize();
        Axes {
            forward: left.cross(&up),
            left,
            up,
        }
    }

    /// A world vector in these axes, as (left, up, forward).
    fn of(&self, v: V) -> V {
        V::new(v.dot(&self.left), v.dot(&self.up), v.dot(&self.forward))
    }
}

/// The segment whose axes a motion is read in.
#[derive(Clone, Copy, Debug)]
enum Reference {
    /// Left hip minus right hip; L5/S1 above the pelvis centre.
    Pelvis,
    /// Left shoulder minus right shoulder; C4/C5 above the shoulder-girdle centre.
    Trunk,
}

/// A point fixed to a segment.
#[derive(Clone, Copy, Debug)]
enum Point {
    /// A frame origin.
    Origin(usize),
    /// A point that moves with `frame`, placed at the neutral pose at the origin of
    /// `near` plus `offset` (left, up, forward), m: for motions about a segment's long
    /// axis with no frame origin off it (the foot, the head).
    Marker { frame: usize, near: usize, offset: V },
}

/// One motion: with `prep` set (name, degrees), `angle` at +DEG must move `point`
/// along `towards` relative to frame origin `centre`, read in `reference`'s axes; at
/// -DEG the other way.
struct Check {
    angle: String,
    prep: Vec<(String, f64)>,
    reference: Reference,
    centre: usize,
    point: Point,
    towards: V,
}

/// Joint angles with the named angles `set` (name, degrees), others zero.
fn posture(model: &Model, set: &[(String, f64)]) -> Vec<f64> {
    let mut q = vec![0.0; model.nv()];
    for (name, deg) in set {
        let a = &model.angles[model
            .angle_index(name)
            .unwrap_or_else(|| panic!("no named angle {name}"))];
        q[a.variable] = a.sign * deg.to_radians();
    }
    q
}

/// `point - centre` in `reference`'s axes at joint angles `q`.
fn watched(model: &Model, q: &[f64], c: &Check) -> V {
    let data = fk(model, q);
    let o = |i: usize| data.world_from_frame[i].translation;
    let axes = match c.reference {
        Reference::Pelvis => Axes::new(o(11) - o(7), o(21) - o(10)),
        Reference::Trunk => Axes::new(o(35) - o(25), o(45) - o(24)),
    };
    let p = match c.point {
        Point::Origin(i) => o(i),
        Point::Marker { frame, near, offset } => {
            let neutral = fk(model, &vec![0.0; model.nv()]);
            let at = &neutral.world_from_frame[frame];
            // World axes at the neutral pose are (left, up, forward).
            let local = at.rotation.transpose()
                * (neutral.world_from_frame[near].translation + offset - at.translation);
            data.world_from_frame[frame].transform_point(&local)
        }
    };
    axes.of(p - o(c.centre))
}

fn run(model: &Model, c: &Check) -> Result<(), String> {
    let at = |deg: f64| {
        let mut set = c.prep.clone();
        set.push((c.angle.clone(), deg));
        watched(model, &posture(model, &set), c)
    };
    let zero = at(0.0);
    for sign in [1.0, -1.0] {
        let moved = at(sign * DEG) - zero;
        let along = sign * moved.dot(&c.towards);
        if along < MIN_M || along < MIN_ALONG * moved.norm() {
            return Err(format!(
                "{} at {:+} deg (after {:?}): the watched point moved {:?} (left, up, forward), {along:.4} m along {:?}",
                c.angle,
                sign * DEG,
                c.prep,
                moved.as_slice(),
                c.towards.as_slice()
            ));
        }
    }
    Ok(())
}

/// Frame origins of one side.
struct Side {
    name: &'static str,
    /// Unit vector away from the midline.
    lateral: V,
    hip: usize,
    knee: usize,
    ankle: usize,
    toe: usize,
    /// The foot's frame.
    foot: usize,
    shoulder: usize,
    elbow: usize,
    wrist: usize,
    palm: usize,
}

const RIGHT_SIDE: Side = Side {
    name: "right",
    lateral: V::new(-1.0, 0.0, 0.0),
    hip: 7,
    knee: 4,
    ankle: 1,
    toe: 0,
    foot: 0,
    shoulder: 25,
    elbow: 28,
    wrist: 31,
    palm: 34,
};

const LEFT_SIDE: Side = Side {
    name: "left",
    lateral: V::new(1.0, 0.0, 0.0),
    hip: 11,
    knee: 14,
    ankle: 17,
    toe: 20,
    foot: 20,
    shoulder: 35,
    elbow: 38,
    wrist: 41,
    palm: 44,
};

fn checks() -> Vec<Check> {
    use Point::{Marker, Origin};
    use Reference::{Pelvis, Trunk};
    let check = |angle: String, prep: &[(String, f64)], reference, centre, point, towards| Check {
        angle,
        prep: prep.to_vec(),
        reference,
        centre,
        point,
        towards,
    };
    let mut out = vec![
        // The trunk pitches forward; bends to the right; turns to the right (the left
        // shoulder comes forward).
        check("l5s1_flexion".into(), &[], Pelvis, 21, Origin(24), FORWARD),
        check("l5s1_lateral_flexion".into(), &[], Pelvis, 21, Origin(24), -LEFT),
        check("l5s1_axial_rotation".into(), &[], Pelvis, 25, Origin(35), FORWARD),
        check("neck_flexion".into(), &[], Trunk, 45, Origin(48), FORWARD),
        check("neck_lateral_flexion".into(), &[], Trunk, 45, Origin(48), -LEFT),
        // The nose turns to the right.
        check(
            "neck_axial_rotation".into(),
            &[],
            Trunk,
            45,
            Marker {
                frame: 47,
                near: 48,
                offset: 0.1 * FORWARD,
            },
            -LEFT,
        ),
    ];
    for s in [RIGHT_SIDE, LEFT_SIDE] {
        let n = |joint: &str| format!("{}_{joint}", s.name);
        let medial = -s.lateral;
        out.extend([
            // The thigh forward; away from the midline; with the knee flexed 90 degrees
            // (shank backward) the foot swings out.
            check(n("hip_flexion"), &[], Pelvis, s.hip, Origin(s.knee), FORWARD),
            check(n("hip_abduction"), &[], Pelvis, s.hip, Origin(s.knee), s.lateral),
            check(
                n("hip_internal_rotation"),
                &[(n("knee_flexion"), 90.0)],
                Pelvis,
                s.knee,
                Origin(s.ankle),
                s.lateral,
            ),
            // The shank backward; the ankle out from under the knee; the toes in.
            check(n("knee_flexion"), &[], Pelvis, s.knee, Origin(s.ankle), -FORWARD),
            check(n("knee_valgus"), &[], Pelvis, s.knee, Origin(s.ankle), s.lateral),
            check(
                n("knee_internal_rotation"),
                &[],
                Pelvis,
                s.ankle,
                Origin(s.toe),
                medial,
            ),
            // The toes up; the lateral border of the foot up; the toes in.
            check(n("ankle_dorsiflexion"), &[], Pelvis, s.ankle, Origin(s.toe), UP),
            check(
                n("ankle_eversion"),
                &[],
                Pelvis,
                s.ankle,
                Marker {
                    frame: s.foot,
                    near: s.ankle,
                    offset: 0.05 * s.lateral,
                },
                UP,
            ),
            check(
                n("ankle_internal_rotation"),
                &[],
                Pelvis,
                s.ankle,
                Origin(s.toe),
                medial,
            ),
            // The elbow forward; away from the midline; with the elbow flexed 90 degrees
            // the hand comes in toward the belly.
            check(
                n("shoulder_flexion"),
                &[],
                Trunk,
                s.shoulder,
                Origin(s.elbow),
                FORWARD,
            ),
            check(
                n("shoulder_abduction"),
                &[],
                Trunk,
                s.shoulder,
                Origin(s.elbow),
                s.lateral,
            ),
            check(
                n("shoulder_internal_rotation"),
                &[(n("elbow_flexion"), 90.0)],
                Trunk,
                s.elbow,
                Origin(s.wrist),
                medial,
            ),
            check(n("elbow_flexion"), &[], Trunk, s.elbow, Origin(s.wrist), FORWARD),
            // Palms face the thighs at the neutral pose, thumbs forward: flexion takes
            // the hand toward the thigh, radial deviation forward; with the wrist
            // flexed, pronation turns the palm (and the flexed hand) backward.
            check(n("wrist_flexion"), &[], Trunk, s.wrist, Origin(s.palm), medial),
            check(
                n("wrist_radial_deviation"),
                &[],
                Trunk,
                s.wrist,
                Origin(s.palm),
                FORWARD,
            ),
            check(
                n("wrist_pronation"),
                &[(n("wrist_flexion"), 45.0)],
                Trunk,
                s.wrist,
                Origin(s.palm),
                -FORWARD,
            ),
        ]);
    }
    out
}

#[test]
fn every_named_angle_moves_the_body_as_its_name_says_on_both_sides() {
    let model = paper();
    let checks = checks();
    let failures: Vec<String> = checks.iter().filter_map(|c| run(&model, c).err()).collect();
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    // Every named angle of the model is checked.
    let mut checked: Vec<&str> = checks.iter().map(|c| c.angle.as_str()).collect();
    let mut named: Vec<&str> = model.angles.iter().map(|a| a.name.as_str()).collect();
    checked.sort_unstable();
    named.sort_unstable();
    assert_eq!(checked, named);
}

/// The paper model names each of its 38 variables once, and the wire carries them all,
/// in its order.
#[test]
fn the_paper_model_names_every_variable_once() {
    let model = paper();
    assert_eq!(model.angles.len(), N_NAMED_ANGLES);
    let names: Vec<&str> = model.angles.iter().map(|a| a.name.as_str()).collect();
    assert_eq!(names, ergostream_proto::NAMED_ANGLES);
    let mut variables: Vec<usize> = model.angles.iter().map(|a| a.variable).collect();
    variables.sort_unstable();
    assert_eq!(variables, (0..model.nv()).collect::<Vec<_>>());
    for a in &model.angles {
        assert_eq!(model.variable_frames[a.variable], a.frame, "{}", a.name);
        assert!(model.joints[a.joint].frames.contains(&a.frame), "{}", a.name);
    }
}

/// The named angles are the gather `sign * q[variable]`.
#[test]
fn named_angles_are_signed_joint_variables() {
    let model = paper();
    let mut rng = common::rng(4);
    let q: Vec<f64> = (0..model.nv())
        .map(|_| rand::Rng::gen_range(&mut rng, -1.0..1.0))
        .collect();
    let mut out = vec![0.0; model.angles.len()];
    model.named_angles(&q, &mut out);
    for (a, v) in model.angles.iter().zip(&out) {
        assert_eq!(*v, a.sign * q[a.variable], "{}", a.name);
    }
    let knee = model.angle_index("right_knee_flexion").unwrap();
    assert_eq!(
        out[knee],
        -q[model.q_index_of_frame(6).unwrap()],
        "q_6 is + extension"
    );
}

/// The checks above can fail: each flipped sign and each pair of a joint's angles
/// swapped is caught, on the angle it concerns.
#[test]
fn the_checks_catch_every_flipped_sign_and_swapped_axis() {
    let model = paper();
    let checks = checks();
    let failing = |file: ergostream::model::ModelFile| -> Vec<String> {
        let m = Model::build(file, "mutated").unwrap();
        checks
            .iter()
            .filter(|c| run(&m, c).is_err())
            .map(|c| c.angle.clone())
            .collect()
    };
    for (ji, j) in model.file.joints.iter().enumerate() {
        for k in 0..j.angles.len() {
            let name = format!("{}_{}", j.name, j.angles[k].name);
            let mut file = model.file.clone();
            file.joints[ji].angles[k].sign *= -1.0;
            assert!(failing(file).contains(&name), "flipped {name} passes");
            let next = (k + 1) % j.angles.len();
            if next != k {
                let mut file = model.file.clone();
                let angles = &mut file.joints[ji].angles;
                let (a, b) = (angles[k].frame, angles[next].frame);
                angles[k].frame = b;
                angles[next].frame = a;
                assert!(failing(file).contains(&name), "{name} on frame {b} passes");
            }
        }
    }
}

/// The preset's text with `from` replaced by `to` (once), loaded as `body.toml`.
fn edited(from: &str, to: &str) -> Result<Model, String> {
    let text = ergostream::model::PRESETS[0].1;
    assert_eq!(text.matches(from).count(), 1, "{from}");
    Model::from_toml(&text.replacen(from, to, 1), "body.toml").map_err(|e| e.to_string())
}

#[test]
fn a_bad_angle_table_is_refused_naming_joint_and_angle() {
    let knee =
        r#"{ name = "flexion", frame = 6, sign = -1.0, positive = "shank bent backward on the thigh" }"#;
    for (to, expected) in [
        (
            knee.replace("frame = 6", "frame = 60"),
            r#"joint "right_knee": field `angle "flexion"`: no frame 60"#,
        ),
        (
            knee.replace("frame = 6", "frame = 10"),
            r#"joint "right_knee": field `angle "flexion"`: frame 10 has no joint variable"#,
        ),
        (
            knee.replace("frame = 6", "frame = 9"),
            r#"joint "right_knee": field `angle "flexion"`: frame 9 is not one of the joint's frames [4, 5, 6]"#,
        ),
        (
            knee.replace("frame = 6", "frame = 4"),
            r#"joint "right_knee": field `angle "valgus"`: the variable of frame 4 is already named `right_knee_flexion`"#,
        ),
        (
            knee.replace("flexion\"", "valgus\""),
            r#"joint "right_knee": field `angle "valgus"`: angle name `right_knee_valgus` used twice"#,
        ),
        (
            knee.replace("sign = -1.0", "sign = -2.0"),
            r#"joint "right_knee": field `angle "flexion"`: sign -2 is not 1 or -1"#,
        ),
        (
            knee.replace("shank bent backward on the thigh", " "),
            r#"joint "right_knee": field `angle "flexion"`: say what a positive angle means"#,
        ),
    ] {
        let err = edited(knee, &to).unwrap_err();
        assert!(
            err.contains("body.toml: invalid model") && err.contains(expected),
            "{err}"
        );
    }
}

#[test]
fn a_malformed_angle_names_file_line_joint_and_field() {
    let knee =
        r#"{ name = "flexion", frame = 6, sign = -1.0, positive = "shank bent backward on the thigh" }"#;
    let line = ergostream::model::PRESETS[0]
        .1
        .lines()
        .position(|l| l.contains(knee))
        .unwrap()
        + 1;
    for (to, expected) in [
        (knee.replace("frame = 6", "frame = \"6\""), "field `angle`"),
        (knee.replace("sign", "sing"), "unknown field `sing`"),
    ] {
        let err = edited(knee, &to).unwrap_err();
        assert!(err.starts_with(&format!("body.toml:{line}:")), "{err}");
        assert!(
            err.contains(r#"joint "right_knee""#) || err.contains("sing"),
            "{err}"
        );
        assert!(err.contains(expected), "{err}");
    }
}

/// A model without angle tables loads (its named angles are none), and an exported
/// model keeps the preset's.
#[test]
fn angle_tables_are_optional_and_exported() {
    let model = paper();
    let mut file = model.file.clone();
    file.joints.iter_mut().for_each(|j| j.angles.clear());
    assert!(Model::build(file, "bare").unwrap().angles.is_empty());
    let again = Model::from_toml(&model.file.to_toml(), "exported").unwrap();
    let names = |m: &Model| {
        m.angles
            .iter()
            .map(|a| (a.name.clone(), a.variable, a.sign))
            .collect::<Vec<_>>()
    };
    assert_eq!(names(&again), names(&model));
}

mod wire {
    use super::paper;
    use ergostream::model::spec::BodySpec;
    use ergostream::pipeline::{Outcome, PipelineConfig, SubjectPipeline};
    use ergostream::service::fill_outputs;
    use ergostream::sim::publish::{SimConfig, Simulation};
    use ergostream::sim::suit::Noise;
    use ergostream_proto::{JointFrame, LoadFrame};

    /// The service's joint frames carry the named angles of their `q`; in a
    /// symmetric squat both knees and hips flex (positive) alike.
    #[test]
    fn joint_frames_carry_the_named_angles() {
        let args = SimConfig::offline("squat-symmetric-close", Noise::None, 1, BodySpec::default());
        let mut session = Simulation::new(&args).unwrap();
        let model = session.model.clone();
        let mut p = SubjectPipeline::new(&model, PipelineConfig::default()).unwrap();
        let mut data = ergostream::dynamics::Data::new(&model);
        let (mut jf, mut lf) = (JointFrame::default(), LoadFrame::default());
        let index = |name: &str| model.angle_index(name).unwrap();
        let names = ["knee_flexion", "hip_flexion"];
        let mut peaks = [[f64::MIN; 2]; 2];
        let mut outputs = 0;
        for k in 0..700u64 {
            let (f, _) = session.step(0, k, 1_000_000_000 + k * 10_000_000).unwrap();
            let Some(f) = f else { continue };
            if p.process(&model, &f, &mut data).unwrap() != Outcome::Output {
                continue;
            }
            fill_outputs(&model, &p, &data, &f, &mut jf, &mut lf);
            outputs += 1;
            for (a, v) in model.angles.iter().zip(&jf.named) {
                assert_eq!(*v, a.sign * jf.q[a.variable], "{}", a.name);
            }
            for (n, name) in names.iter().enumerate() {
                let (r, l) = (
                    jf.named[index(&format!("right_{name}"))].to_degrees(),
                    jf.named[index(&format!("left_{name}"))].to_degrees(),
                );
                assert!(
                    (r - l).abs() < 1.0,
                    "{name} at {}: right {r}, left {l}",
                    f.sequence
                );
                peaks[n] = [peaks[n][0].max(r), peaks[n][1].max(l)];
            }
        }
        assert!(outputs > 500, "{outputs}");
        for (n, name) in names.iter().enumerate() {
            assert!(
                peaks[n][0] > 45.0 && peaks[n][1] > 45.0,
                "{name} peaks {:?} deg",
                peaks[n]
            );
        }
        assert_eq!(model.angles.len(), paper().angles.len());
    }

    /// A model whose angle table does not fill the wire frame, or fills it in another
    /// order, is refused by the service before it publishes.
    #[test]
    fn a_model_without_the_wire_angles_is_refused() {
        let mut file = paper().file.clone();
        file.joints[0].angles.pop();
        let model = ergostream::model::Model::build(file, "short").unwrap();
        let err = ergostream::service::messages::check_model(&model)
            .unwrap_err()
            .to_string();
        assert_eq!(
            err,
            "the model has 37 named angles; the wire format carries 38 (JointFrame.named)"
        );
        let mut file = paper().file.clone();
        file.joints[0].angles.swap(1, 2);
        let model = ergostream::model::Model::build(file, "swapped").unwrap();
        let err = ergostream::service::messages::check_model(&model)
            .unwrap_err()
            .to_string();
        assert_eq!(
            err,
            "the model's named angle 1 is `l5s1_axial_rotation`; the wire format carries `l5s1_lateral_flexion` there (JointFrame.named)"
        );
        ergostream::service::messages::check_model(&paper()).unwrap();
    }
}

mod analysis {
    use super::paper;
    use ergostream_proto::NAMED_ANGLES;

    fn ergostream(args: &[&str]) -> (bool, String) {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_ergostream"))
            .args(args)
            .output()
            .unwrap();
        (
            o.status.success(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    }

    /// Rows of a CSV or storage table after its header line `header`, as numbers.
    fn rows(text: &str, header: usize, sep: char) -> Vec<Vec<f64>> {
        text.lines()
            .skip(header + 1)
            .map(|l| l.split(sep).map(|c| c.parse().unwrap()).collect())
            .collect()
    }

    /// `analyze` writes the named angles in degrees to `angles.csv` and `joints.mot`
    /// and keeps the model's variables (rad) in `joints.csv`; the three agree.
    #[test]
    fn analyze_writes_named_angles_in_degrees() {
        let model = paper();
        let dir = tempfile::tempdir().unwrap();
        let session = dir.path().join("squat.ergo");
        let s = session.to_str().unwrap();
        let (ok, err) = ergostream(&[
            "simulate",
            "--task",
            "squat-symmetric-close",
            "--count",
            "650",
            "--out",
            s,
        ]);
        assert!(ok, "{err}");
        for mode in ["--offline", "--live"] {
            let out = dir.path().join(mode.trim_start_matches('-'));
            let (ok, err) = ergostream(&["analyze", s, mode, "--no-plot", "--out", out.to_str().unwrap()]);
            assert!(ok, "{err}");
            let read = |f: &str| std::fs::read_to_string(out.join(f)).unwrap();
            let (angles_csv, joints_csv, mot) = (read("angles.csv"), read("joints.csv"), read("joints.mot"));
            let header: Vec<&str> = angles_csv.lines().next().unwrap().split(',').collect();
            assert_eq!(header[..2], ["time_s", "sequence"]);
            assert_eq!(header[2..], NAMED_ANGLES);
            let q_header: Vec<&str> = joints_csv.lines().next().unwrap().split(',').collect();
            assert_eq!(q_header[2], "q_1");
            assert_eq!(q_header.len(), 2 + model.nv());
            let end = mot.lines().position(|l| l == "endheader").unwrap();
            let mot_header: Vec<&str> = mot.lines().take(end).collect();
            assert!(mot_header.contains(&"inDegrees=yes"), "{mot_header:?}");
            let columns: Vec<&str> = mot.lines().nth(end + 1).unwrap().split('\t').collect();
            assert_eq!(columns[0], "time");
            assert_eq!(columns[1..], NAMED_ANGLES);
            let (angles, q, mot) = (
                rows(&angles_csv, 0, ','),
                rows(&joints_csv, 0, ','),
                rows(&mot, end + 1, '\t'),
            );
            assert!(angles.len() > 500, "{mode}: {} rows", angles.len());
            assert_eq!(format!("nRows={}", mot.len()), mot_header[2]);
            assert_eq!((q.len(), mot.len()), (angles.len(), angles.len()));
            let mut knee_peak = f64::MIN;
            for ((a, q), m) in angles.iter().zip(&q).zip(&mot) {
                assert_eq!(a[..2], q[..2]);
                assert!((a[0] - m[0]).abs() < 1e-3);
                for (k, angle) in model.angles.iter().enumerate() {
                    let deg = angle.sign * q[2 + angle.variable].to_degrees();
                    // q has 6 decimals (rad), angles.csv 3 (deg), joints.mot 6 (deg).
                    assert!(
                        (a[2 + k] - deg).abs() < 6e-4,
                        "{mode} {}: {} vs {deg}",
                        angle.name,
                        a[2 + k]
                    );
                    assert!((m[1 + k] - a[2 + k]).abs() < 5.1e-4, "{mode} {}", angle.name);
                }
                knee_peak = knee_peak.max(a[2 + model.angle_index("right_knee_flexion").unwrap()]);
            }
            assert!(
                knee_peak > 45.0,
                "{mode}: the squat's knee flexion peaks at {knee_peak} deg"
            );
        }
    }

    /// `angles.csv` is one of the analysis' files: an input of that name in the output
    /// folder is refused and kept.
    #[test]
    fn an_input_named_like_the_angles_table_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let session = dir.path().join("angles.csv");
        let s = session.to_str().unwrap();
        let (ok, err) = ergostream(&["simulate", "--task", "stand", "--count", "300", "--out", s]);
        assert!(ok, "{err}");
        let original = std::fs::read(&session).unwrap();
        let (ok, err) = ergostream(&["analyze", s, "--out", dir.path().to_str().unwrap()]);
        assert!(!ok && err.contains("is the input"), "{err}");
        assert_eq!(std::fs::read(&session).unwrap(), original);
    }
}

/// A model without angle tables analyses too: `angles.csv` and `joints.mot` hold
/// their time columns only (well-formed headers), `joints.csv` its variables.
#[test]
fn a_model_without_angles_analyses_with_empty_angle_tables() {
    let dir = tempfile::tempdir().unwrap();
    let mut file = paper().file.clone();
    file.joints.iter_mut().for_each(|j| j.angles.clear());
    let body = dir.path().join("body.toml");
    std::fs::write(&body, file.to_toml()).unwrap();
    let session = dir.path().join("s.ergo");
    let run = |args: &[&str]| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_ergostream"))
            .args(args)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    run(&[
        "simulate",
        "--task",
        "stand",
        "--count",
        "300",
        "--out",
        session.to_str().unwrap(),
    ]);
    let out = dir.path().join("out");
    run(&[
        "analyze",
        session.to_str().unwrap(),
        "--no-plot",
        "--model",
        body.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let angles = std::fs::read_to_string(out.join("angles.csv")).unwrap();
    assert_eq!(angles.lines().next(), Some("time_s,sequence"));
    assert!(angles.lines().nth(1).unwrap().split(',').count() == 2);
    let mot = std::fs::read_to_string(out.join("joints.mot")).unwrap();
    assert!(
        mot.contains("nColumns=1\n") && mot.contains("endheader\ntime\n"),
        "{mot:.300}"
    );
}

/// `model show` lists each named angle with its variable and sign (beside the loads
/// of the same name).
#[test]
fn model_show_lists_the_named_angles() {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_ergostream"))
        .args(["model", "show"])
        .output()
        .unwrap();
    let out = String::from_utf8(o.stdout).unwrap();
    let line = |name: &str| {
        out.lines()
            .find(|l| l.split_whitespace().take(2).eq(["angle", name]))
            .unwrap_or_else(|| panic!("no line for {name}:\n{out}"))
            .split_whitespace()
            .collect::<Vec<_>>()
            .join(" ")
    };
    assert!(
        line("right_knee_flexion")
            .starts_with("angle right_knee_flexion = -q6 + = shank bent backward on the thigh"),
        "{}",
        line("right_knee_flexion")
    );
    assert!(line("left_knee_flexion").starts_with("angle left_knee_flexion = q14 +"));
    for a in &paper().angles {
        line(&a.name);
    }
}
