//! The ergonomic scores stage in the live pipeline, against the simulator's truth: the
//! NIOSH hand geometry of each lift against the true hand trajectory in the world frame,
//! RULA and REBA of known postures, the score alerts and what a suit without a segment
//! scores.

mod common;

use std::time::Duration;

use common::procs::{wait_for, Prefix};
use common::scenario::Scenario;
use ergostream_proto::{ScoreFrame, NOT_MEASURED};

use ergostream::dynamics::{forward_kinematics, Data, Pose};
use ergostream::ingest::FrameCheck;
use ergostream::model::layout::SensorLayout;
use ergostream::model::spec::BodySpec;
use ergostream::model::Model;
use ergostream::pipeline::calibrate::LayoutSource;
use ergostream::pipeline::ergonomics::{Ergonomics, ErgonomicsConfig, LiftScore, ScoreSample};
use ergostream::pipeline::monitor::{Alert, Limits, Phase, Quantity, Severity};
use ergostream::pipeline::{PipelineConfig, SubjectPipeline, DEFAULT_ROOT};
use ergostream::sim::publish::{SimConfig, Simulation};
use ergostream::sim::suit::Noise;
use ergostream::sim::tasks::PAPER_TASKS;
use ergostream::sim::{Keyframe, Movement};
use nalgebra::{Matrix3, Vector3};

const DEG: f64 = std::f64::consts::PI / 180.0;
const PERIOD_NS: u64 = 10_000_000;
const T0_NS: u64 = 1_000_000_000;

/// What a run of the live pipeline produced.
struct Run {
    model: Model,
    world_from_frame0: Matrix3<f64>,
    /// True joint angles by frame index k (time `T0_NS + k PERIOD_NS`).
    truth_q: Vec<Vec<f64>>,
    lifts: Vec<LiftScore>,
    samples: Vec<ScoreSample>,
    alerts: Vec<Alert>,
    delay_ns: u64,
}

/// Runs `movement` (or the task `task`) for `seconds` through the simulator and the live
/// pipeline, feeding the true hand load as a scale would (on change).
fn run(task: &str, movement: Option<Movement>, seconds: f64, layout: SensorLayout, limits: Limits) -> Run {
    let sim = SimConfig {
        layout,
        ..SimConfig::offline(task, Noise::None, 7, BodySpec::default())
    };
    let mut session = Simulation::new(&sim).unwrap();
    if let Some(m) = movement {
        session.movement = m;
    }
    let model = session.model.clone();
    let config = PipelineConfig {
        layout: LayoutSource::Declared(layout),
        limits,
        ..PipelineConfig::default()
    };
    let mut p = SubjectPipeline::new(&model, config).unwrap();
    let mut data = ergostream::dynamics::Data::new(&model);
    let mut check = FrameCheck::default();
    let (mut truth_q, mut lifts, mut samples, mut alerts) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut fed = 0.0;
    let frames = (seconds * 100.0).round() as u64;
    for k in 0..frames {
        let t_ns = T0_NS + k * PERIOD_NS;
        let (frame, truth) = session.step(0, k, t_ns).unwrap();
        truth_q.push(truth.q.to_vec());
        if truth.hand_load_kg != fed {
            fed = truth.hand_load_kg;
            p.set_hand_load(t_ns, fed);
        }
        let frame = frame.unwrap();
        check.check(&frame).unwrap();
        p.process(&model, &frame, &mut data).unwrap();
        lifts.extend(p.ergonomics.lift_score);
        samples.extend(p.ergonomics.sample);
        alerts.extend(p.alerts().copied());
    }
    Run {
        world_from_frame0: session.workers[0].suit.world_from_frame0,
        model,
        truth_q,
        lifts,
        samples,
        alerts,
        delay_ns: p.delay_ns,
    }
}

/// The true NIOSH geometry at sensor time `t_ns`, from the true angles placed in the
/// simulator's world (z up, frame 0 at the right toe on the floor, z = 0): H and V in m,
/// A in degrees from the right foot's forward direction.
fn true_geometry(r: &Run, t_ns: u64) -> (f64, f64, f64) {
    let k = ((t_ns - T0_NS) / PERIOD_NS) as usize;
    let mut data = Data::new(&r.model);
    let base = Pose {
        rotation: r.world_from_frame0,
        translation: Vector3::zeros(),
    };
    forward_kinematics(&r.model, &mut data, &r.truth_q[k], &base);
    let p = |i: usize| data.world_from_frame[i].translation;
    // Paper model: heels (the ankles) are frames 1 and 17, the hands 34 and 44.
    let ankles = (p(1) + p(17)) * 0.5;
    let hands = (p(34) + p(44)) * 0.5;
    let reach = Vector3::new(hands.x - ankles.x, hands.y - ankles.y, 0.0);
    let forward = r.world_from_frame0 * Vector3::z();
    let forward = Vector3::new(forward.x, forward.y, 0.0);
    let a = if reach.norm() < 1e-6 {
        0.0
    } else {
        reach.angle(&forward).to_degrees()
    };
    (reach.norm(), hands.z, a)
}

#[test]
fn neutral_pose_hands_stand_0_78_m_high_above_the_ankles() {
    let model = common::paper();
    let mut stage = Ergonomics::new(
        &model,
        DEFAULT_ROOT,
        ErgonomicsConfig::default(),
        Limits::default(),
    )
    .unwrap();
    let q = vec![0.0; model.nv()];
    // A flat right foot at rest: the base accelerates up at g in frame 0.
    let g = stage.hand_geometry(&model, &q, &Vector3::new(0.0, 9.81, 0.0));
    // DESIGN: hands at 0.78 m in the neutral pose; the hands hang beside the hips,
    // straight above the heels.
    assert!((g.v_m - 0.78).abs() < 0.005, "{g:?}");
    assert!(g.h_m < 0.01, "{g:?}");
    // Tilting the base (a foot on a slope) tilts up with it: V measured along the new
    // up is the hands' height above the lowest foot point along it.
    let tilt = nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), 10.0 * DEG);
    let g2 = stage.hand_geometry(&model, &q, &(tilt * Vector3::new(0.0, 9.81, 0.0)));
    assert!((g2.v_m - g.v_m).abs() > 0.005, "a tilted up changes V: {g2:?}");
}

#[test]
fn lift_geometry_matches_the_true_hand_trajectory_on_the_four_tasks() {
    for task in PAPER_TASKS {
        let r = run(task, None, 7.0, SensorLayout::FULL, Limits::default());
        assert_eq!(r.lifts.len(), 1, "{task}: one lift");
        let l = &r.lifts[0];
        let (ho, vo, ao) = true_geometry(&r, l.start_ns);
        let (hd, vd, ad) = true_geometry(&r, l.end_ns);
        let cm = |a: f64, b: f64| (a - b).abs() * 100.0;
        let errors = [
            cm(l.origin.h_m, ho),
            cm(l.origin.v_m, vo),
            cm(l.destination.h_m, hd),
            cm(l.destination.v_m, vd),
            (l.result.d - (vd - vo).abs() * 100.0).abs(),
        ];
        let a_errors = [(l.origin.a_deg - ao).abs(), (l.destination.a_deg - ad).abs()];
        println!(
            "{task}: origin H {:.1} V {:.1} cm A {:.1} deg, destination H {:.1} V {:.1} cm A {:.1} deg, D {:.1} cm; \
             errors H/V/H/V/D {errors:.2?} cm, A {a_errors:.2?} deg; F {:.2}/min, RWL {:.2} kg, LI {:?}",
            l.origin.h_m * 100.0,
            l.origin.v_m * 100.0,
            l.origin.a_deg,
            l.destination.h_m * 100.0,
            l.destination.v_m * 100.0,
            l.destination.a_deg,
            l.result.d,
            l.frequency_per_min,
            l.result.governing().rwl,
            l.lifting_index()
        );
        assert!(errors.iter().all(|e| *e < 1.0), "{task}: {errors:?} cm");
        assert!(a_errors.iter().all(|e| *e < 2.0), "{task}: {a_errors:?} deg");
        // The lift starts where the load is picked up and ends where it is set down.
        assert!((l.load_kg - 10.0).abs() < 1e-9);
        // Beyond the equation's range at an end (H above 63 cm), that end's multiplier is
        // 0 and flagged; the origin, close to the body, is within it.
        assert!(
            l.result.origin.li.is_some(),
            "{task}: origin within the equation's range"
        );
        // Asymmetric tasks set the load down to the side; symmetric ones straight ahead.
        if task.contains("asymmetric") {
            assert!(ad > 10.0, "{task}: true destination asymmetry {ad:.1} deg");
        } else {
            assert!(ad < 2.0 && ao < 2.0, "{task}: {ao:.1} / {ad:.1} deg");
        }
    }
}

/// A movement: `lead_s` of N-pose, then `posture` reached over 1 s and held `hold_s`,
/// then back to the N-pose over 1 s and held 3 s.
fn hold(posture: &[(usize, f64)], lead_s: f64, hold_s: f64) -> Movement {
    let stand = |t| Keyframe {
        time_s: t,
        q: Vec::new(),
    };
    let at = |t| Keyframe {
        time_s: t,
        q: posture.iter().map(|&(f, d)| (f, d * DEG)).collect(),
    };
    let t1 = lead_s + 1.0;
    Movement {
        name: "hold",
        keyframes: vec![
            stand(0.0),
            stand(lead_s),
            at(t1),
            at(t1 + hold_s),
            stand(t1 + hold_s + 1.0),
            stand(t1 + hold_s + 4.0),
        ],
        loads: Vec::new(),
    }
}

/// A deep stoop with bent knees, head bowed and arms reaching forward (paper model
/// frames, degrees, signs as the simulator's tasks use them): trunk about 65° from the
/// upright, knees 65°, neck 25°, shoulders 100°, elbows 20°.
fn deep_stoop() -> Vec<(usize, f64)> {
    let (ankle, knee, hip, trunk, neck, shoulder, elbow) = (25.0, 65.0, 60.0, 45.0, 25.0, 100.0, 20.0);
    vec![
        (3, ankle),
        (6, -knee),
        (9, hip),
        (11, -hip),
        (14, knee),
        (17, -ankle),
        (21, trunk),
        (45, neck),
        (25, -shoulder),
        (35, -shoulder),
        (28, -elbow),
        (38, -elbow),
    ]
}

#[test]
fn standing_still_scores_the_minimum() {
    let r = run("stand", None, 8.0, SensorLayout::FULL, Limits::default());
    assert!(r.samples.len() > 40, "{} samples", r.samples.len());
    for s in &r.samples {
        // REBA's minimum, 1: trunk upright, neck and legs 1, arms hanging (upper arm 1,
        // lower arm 2 with the elbow straight, wrist 1: Table B 1).
        assert_eq!(s.reba.reba, Some(1), "{s:?}");
        // RULA cannot reach 1 with the arms hanging: a lower arm outside 60–100° of
        // flexion scores 2 (McAtamney & Corlett 1993, figure 1), Table A gives 2 and the
        // grand score is 2: action level 1, "acceptable".
        assert_eq!(s.rula.grand, Some(2), "{s:?}");
        assert_eq!(s.rula.action_level, Some(1));
        assert!(s.trunk_flexion_deg.abs() < 1.0);
    }
    assert!(r.alerts.is_empty(), "{:?}", r.alerts);
    let t = r.samples.last().unwrap().time_at_level;
    let total: f64 = t.reba_s.iter().sum::<f64>() + t.reba_not_measured_s;
    assert!((t.reba_s[0] - total).abs() < 1e-9 && total > 4.0, "{t:?}");
}

#[test]
fn a_held_deep_stoop_raises_a_reba_alert_after_the_dwell_time() {
    let limits = Limits::default();
    let (lead, held) = (3.0, 10.0);
    let r = run(
        "stand",
        Some(hold(&deep_stoop(), lead, held)),
        24.0,
        SensorLayout::FULL,
        limits,
    );
    let reba: Vec<(u64, u8)> = r
        .samples
        .iter()
        .map(|s| (s.time_ns, s.reba.reba.unwrap()))
        .collect();
    // Sensor time of movement time `t`, s.
    let at = |t: f64| T0_NS + (t * 1e9) as u64;
    let held_scores: Vec<u8> = reba
        .iter()
        .filter(|(t, _)| *t >= at(lead + 1.2) && *t <= at(lead + 1.0 + held))
        .map(|s| s.1)
        .collect();
    assert!(held_scores.iter().all(|&s| s >= 8), "held: {held_scores:?}");
    let starts: Vec<&Alert> = r
        .alerts
        .iter()
        .filter(|a| a.quantity == Quantity::Reba && a.phase == Phase::Start)
        .collect();
    assert_eq!(starts.len(), 1, "all alerts: {:?}", r.alerts);
    let a = starts[0];
    assert_eq!(a.severity, Severity::Warning);
    // The run at or above 8 began during the approach, at the first scored sample at 8.
    let first_high = reba.iter().find(|s| s.1 >= 8).unwrap().0;
    assert_eq!(a.start_ns, first_high);
    // Raised at the first scored sample `dwell` after that, not before.
    let raised_ns = T0_NS + a.sequence * PERIOD_NS - r.delay_ns;
    let waited = (raised_ns - a.start_ns) as f64 * 1e-9;
    assert!(
        waited >= limits.score_dwell_s && waited < limits.score_dwell_s + 0.11,
        "raised {waited:.3} s after the score reached 8"
    );
    // And it ends once the subject has stood up again for the dwell time; its end is
    // the first sample of that run.
    let ends: Vec<&Alert> = r
        .alerts
        .iter()
        .filter(|a| a.quantity == Quantity::Reba && a.phase == Phase::End)
        .collect();
    assert_eq!(ends.len(), 1);
    assert!(ends[0].end_ns > at(lead + 1.0 + held) && ends[0].end_ns < at(lead + 2.0 + held));
    // No REBA alert without the dwell: the same stoop held 3 s.
    let short = run(
        "stand",
        Some(hold(&deep_stoop(), lead, 3.0)),
        12.0,
        SensorLayout::FULL,
        limits,
    );
    assert!(
        !short.alerts.iter().any(|a| a.quantity == Quantity::Reba),
        "{:?}",
        short.alerts
    );
}

/// The alerts on the lifting index of a run's single lift.
fn li_alerts(r: &Run) -> Vec<&Alert> {
    r.alerts
        .iter()
        .filter(|a| a.quantity == Quantity::LiftingIndex)
        .collect()
}

#[test]
fn a_heavy_lift_raises_a_lifting_index_alert() {
    // 20 kg from the floor, set down while held at the waist (the squat task's carry
    // posture): both ends within the equation's range, LI between 1 and 3.
    let mut m = ergostream::sim::tasks::movement("squat-symmetric-close", 7, 2.0).unwrap();
    m.loads = vec![(2.0 + 1.5, 2.0 + 2.5, 20.0)];
    let r = run("stand", Some(m), 7.0, SensorLayout::FULL, Limits::default());
    assert_eq!(r.lifts.len(), 1);
    let l = &r.lifts[0];
    let li = l.lifting_index().unwrap();
    assert!(
        l.result.destination.li.is_some() && li > 1.0 && li < 3.0,
        "LI {li}: {l:?}"
    );
    let alerts = li_alerts(&r);
    assert_eq!(alerts.len(), 2, "{alerts:?}");
    assert_eq!((alerts[0].phase, alerts[1].phase), (Phase::Start, Phase::End));
    for a in alerts {
        assert_eq!(a.severity, Severity::Warning);
        assert_eq!((a.start_ns, a.level), (l.start_ns, 1.0));
        assert!((a.peak - li).abs() < 1e-12);
    }
    assert_eq!(li_alerts(&r)[1].end_ns, l.end_ns);

    // The whole task, set down 67 cm in front: beyond the equation's range at the
    // destination (HM 0), so the RWL is 0 and the lift is above every level.
    let mut m = ergostream::sim::tasks::movement("squat-symmetric-close", 7, 2.0).unwrap();
    m.loads[0].2 = 25.0;
    let r = run("stand", Some(m), 7.0, SensorLayout::FULL, Limits::default());
    let l = &r.lifts[0];
    assert!(l.result.destination.flags.out_of_range() && l.lifting_index().is_none());
    let alerts = li_alerts(&r);
    assert_eq!(alerts.len(), 4, "{alerts:?}");
    assert!(alerts.iter().all(|a| a.peak == f64::INFINITY));
    assert_eq!(
        alerts.iter().filter(|a| a.severity == Severity::Critical).count(),
        2
    );
}

#[test]
fn parts_without_sensors_are_not_scored() {
    // A lower-body suit measures no arm, neck or trunk angle beyond the pelvis: RULA's
    // group A and REBA's group B are not measured, so neither grand score is given.
    let r = run(
        "stand",
        None,
        6.0,
        SensorLayout::parse("lower-body").unwrap(),
        Limits::default(),
    );
    assert!(!r.samples.is_empty());
    for s in &r.samples {
        assert_eq!(s.rula.grand, None, "{s:?}");
        assert_eq!(s.reba.reba, None, "{s:?}");
        assert!(s.rula.arms.iter().all(|a| a.upper_arm.is_none()));
        assert!(s.reba.legs.is_some(), "the legs are measured: {s:?}");
    }
    let t = r.samples.last().unwrap().time_at_level;
    assert!(
        t.reba_not_measured_s > 2.0 && t.reba_s.iter().all(|&s| s == 0.0),
        "{t:?}"
    );
}

#[test]
fn the_service_publishes_each_lift_and_the_scores_on_their_topics() {
    let prefix = Prefix::new("ergonomics");
    let mut s = Scenario::run(&prefix, &["--subject-id", "6"]);
    let topic = ["--subject", "6", "--format", "jsonl"];
    let lifts = s.subscribe(&[&["lifts", "--count", "1"][..], &topic].concat());
    // At `--speed 2` the 700 frames span 3.5 s of sensor time: about 30 score samples
    // after the calibration.
    let scores = s.subscribe(&[&["scores", "--count", "20"][..], &topic].concat());
    let alerts = s.subscribe(&[&["alerts"][..], &topic].concat());
    s.wait_ready();
    s.simulate(&[
        "--first-subject",
        "6",
        "--task",
        "squat-symmetric-close",
        "--noise",
        "none",
        "--count",
        "700",
        "--speed",
        "2",
    ]);
    s.wait_done(lifts);
    s.wait_done(scores);

    // JSON: NaN (the LI beyond the range) is written as null.
    let lift: serde_json::Value = s[lifts].json().remove(0);
    let num = |path: &[&str]| path.iter().fold(&lift, |v, k| &v[*k]).as_f64();
    assert_eq!((num(&["subject_id"]), num(&["load_kg"])), (Some(6.0), Some(10.0)));
    // The in-process figures of this task (noise-free): origin H 3.0 cm, V 22.9 cm;
    // destination 67 cm in front, beyond the equation's range (HM 0, LI null).
    let (h, v, li) = (
        num(&["origin", "h_cm"]).unwrap(),
        num(&["origin", "v_cm"]).unwrap(),
        num(&["origin", "li"]).unwrap(),
    );
    assert!(
        (h - 3.0).abs() < 0.5 && (v - 22.9).abs() < 0.5 && li > 0.5 && li < 1.2,
        "{lift}"
    );
    assert_eq!(num(&["destination", "hm"]), Some(0.0));
    assert!(lift["destination"]["li"].is_null(), "{lift}");
    let flags = lift["flags"].as_u64().unwrap() as u32;
    assert_eq!(
        flags >> 16 & ergostream_proto::niosh_flags::H_BEYOND,
        ergostream_proto::niosh_flags::H_BEYOND
    );

    let scores: Vec<ScoreFrame> = s[scores].json();
    assert_eq!(scores.len(), 20);
    for w in scores.windows(2) {
        assert_eq!(
            w[1].estimate_time_ns - w[0].estimate_time_ns,
            100_000_000,
            "10 Hz"
        );
    }
    assert!(scores
        .iter()
        .all(|s| (1..=7).contains(&s.rula) && (1..=15).contains(&s.reba)));
    assert!(scores
        .iter()
        .all(|s| s.rula_neck != NOT_MEASURED && s.reba_legs != NOT_MEASURED));
    // The lift's index alert, start and end, on the alerts topic.
    wait_for("the lifting index alerts", Duration::from_secs(10), || {
        s[alerts]
            .out
            .lock()
            .unwrap()
            .iter()
            // The peak of a lift beyond the range is infinite: JSON null.
            .filter(|l| serde_json::from_str::<serde_json::Value>(l).is_ok_and(|a| a["quantity"] == 4))
            .count()
            >= 4
    });
    let log = s.stop();
    assert!(log.contains("1 lifts scored"), "{log}");
    assert!(log.contains("lift of 10.0 kg"), "{log}");
    assert!(log.contains("beyond the NIOSH equation's range"), "{log}");
}
