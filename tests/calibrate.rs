//! Sensor-to-segment calibration (src/pipeline/calibrate.rs). In one process: a new IMU
//! source and the calibration it inherits (its first still window keeps it, for the
//! same suit, replaces it, for another, or, not being the N-pose, leaves it
//! unverified), re-calibration on request, the calibration turned by per-sensor
//! headings, and the layout calibrated. With the service as a process: a suit swapped
//! or kept across a restart of the source.

mod common;

use ergostream::model::spec::BodySpec;
use ergostream::model::Model;
use ergostream::pipeline::calibrate::{SourceCheck, SourceDecision};
use ergostream::pipeline::{Outcome, PipelineConfig, SubjectPipeline};
use ergostream::sim::publish::{SimConfig, Simulation};
use ergostream::sim::suit::Noise;
use ergostream_proto::flags;

/// Feeds `frames` frames of `task` in a suit made from `seed` (sequence from 0, sensor
/// time from `t0_ns`); returns per frame the outcome, flags and L5/S1 lateral flexion.
fn feed(
    p: &mut SubjectPipeline,
    model: &Model,
    task: &str,
    seed: u64,
    frames: std::ops::Range<u64>,
    t0_ns: u64,
) -> Vec<(u64, Outcome, u32, f64)> {
    let mut session = Simulation::new(&SimConfig::offline(
        task,
        Noise::Typical,
        seed,
        BodySpec::default(),
    ))
    .unwrap();
    let mut out = Vec::new();
    let mut data = ergostream::dynamics::Data::new(model);
    for k in 0..frames.end {
        let (frame, _) = session.step(0, k, t0_ns + k * 10_000_000).unwrap();
        let Some(frame) = frame else { continue };
        if k < frames.start {
            continue;
        }
        let o = p.process(model, &frame, &mut data).unwrap();
        out.push((k, o, p.flags, data.named[1]));
    }
    out
}

/// A pipeline calibrated by suit 1 standing for 2 s.
fn calibrated_by_suit_1() -> (Model, SubjectPipeline) {
    let model = BodySpec::default().build().unwrap();
    let mut p = SubjectPipeline::new(&model, PipelineConfig::default()).unwrap();
    let out = feed(&mut p, &model, "stand", 1, 0..200, 1_000_000_000);
    assert!(out.iter().any(|o| matches!(o.1, Outcome::Calibrated { .. })));
    assert!(out.iter().all(|o| o.2 & flags::UNVERIFIED_CALIBRATION == 0));
    (model, p)
}

fn checks(out: &[(u64, Outcome, u32, f64)]) -> Vec<(u64, SourceCheck)> {
    out.iter()
        .filter_map(|o| match o.1 {
            Outcome::SourceChecked(c) => Some((o.0, c)),
            _ => None,
        })
        .collect()
}

fn mean_settled_lateral(out: &[(u64, Outcome, u32, f64)]) -> f64 {
    let v: Vec<f64> = out
        .iter()
        .filter(|o| o.2 & (flags::WARMING_UP | flags::UNVERIFIED_CALIBRATION) == 0)
        .map(|o| o.3)
        .collect();
    assert!(v.len() >= 100, "{} settled outputs", v.len());
    v.iter().sum::<f64>() / v.len() as f64
}

#[test]
fn another_suit_is_calibrated_afresh_at_its_first_n_pose() {
    let (model, mut p) = calibrated_by_suit_1();
    let old = p.calibration.clone().unwrap();
    p.new_source();
    let out = feed(&mut p, &model, "stand", 2, 0..300, 10_000_000_000);
    let c = checks(&out);
    assert_eq!(c.len(), 1, "{c:?}");
    let (k, check) = c[0];
    assert!(
        matches!(check.decision, SourceDecision::Replaced { .. }),
        "{check:?}"
    );
    assert!(
        check.max_mount_change_rad > 5f64.to_radians() && check.max_angle_rad < 0.35,
        "{check:?}"
    );
    assert!((99..=101).contains(&k), "checked at frame {k}");
    // Flagged up to the check, not after; the filters restart with the new calibration.
    for o in &out {
        assert_eq!(o.2 & flags::UNVERIFIED_CALIBRATION != 0, o.0 < k, "frame {}", o.0);
    }
    assert!(out.iter().any(|o| o.0 == k && o.2 & flags::WARMING_UP != 0));
    assert_ne!(p.calibration.as_ref().unwrap().mount, old.mount);
    let lateral = mean_settled_lateral(&out);
    assert!(
        lateral.abs() < 3.0,
        "lateral flexion standing still: {lateral} N m"
    );
}

#[test]
fn the_same_suit_keeps_its_calibration_with_fresh_gyro_biases() {
    let (model, mut p) = calibrated_by_suit_1();
    let old = p.calibration.clone().unwrap();
    p.new_source();
    let out = feed(&mut p, &model, "stand", 1, 0..300, 10_000_000_000);
    let c = checks(&out);
    assert_eq!(c.len(), 1, "{c:?}");
    assert_eq!(c[0].1.decision, SourceDecision::Kept, "{:?}", c[0]);
    assert!(c[0].1.max_mount_change_rad < 0.5f64.to_radians(), "{:?}", c[0]);
    let now = p.calibration.clone().unwrap();
    assert_eq!((now.mount, now.heading_rad), (old.mount, old.heading_rad));
    for o in &out {
        assert_eq!(
            o.2 & flags::UNVERIFIED_CALIBRATION != 0,
            o.0 < c[0].0,
            "frame {}",
            o.0
        );
    }
    let lateral = mean_settled_lateral(&out);
    assert!(
        lateral.abs() < 3.0,
        "lateral flexion standing still: {lateral} N m"
    );
}

/// A new source that first holds still in a squat: the window is not the N-pose under
/// the inherited calibration, so it neither confirms nor replaces it; the next N-pose
/// (the task's lead-in) confirms it.
#[test]
fn a_still_posture_that_is_not_the_n_pose_leaves_the_calibration_unverified() {
    let model = BodySpec::default().build().unwrap();
    let mut config = PipelineConfig::default();
    config.stillness.hold_s = 0.3;
    let mut p = SubjectPipeline::new(&model, config).unwrap();
    feed(&mut p, &model, "squat-symmetric-close", 5, 0..200, 1_000_000_000);
    assert!(p.calibration.is_some());
    p.new_source();
    // The same suit, joining in the middle of its task.
    let out = feed(
        &mut p,
        &model,
        "squat-symmetric-close",
        5,
        260..1300,
        1_000_000_000,
    );
    let c = checks(&out);
    let kept = c
        .iter()
        .position(|c| c.1.decision == SourceDecision::Kept)
        .unwrap_or_else(|| panic!("{c:?}"));
    assert!(kept > 0, "{c:?}");
    assert!(
        c[..kept]
            .iter()
            .all(|c| c.1.decision == SourceDecision::NotNPose && c.1.max_angle_rad > 0.35),
        "{c:?}"
    );
    assert_eq!(c.len(), kept + 1, "{c:?}");
    for o in &out {
        assert_eq!(
            o.2 & flags::UNVERIFIED_CALIBRATION != 0,
            o.0 < c[kept].0,
            "frame {}",
            o.0
        );
    }
}

/// A re-calibration requested while the calibration is unverified takes the next still
/// window as the N-pose: the inherited calibration is no reference to refuse it by.
#[test]
fn a_request_while_unverified_calibrates_at_the_next_still_window() {
    let (model, mut p) = calibrated_by_suit_1();
    p.new_source();
    p.request_calibration();
    let out = feed(&mut p, &model, "stand", 2, 0..300, 10_000_000_000);
    assert!(checks(&out).is_empty());
    let recalibrated: Vec<u64> = out
        .iter()
        .filter(|o| matches!(o.1, Outcome::Recalibrated { .. }))
        .map(|o| o.0)
        .collect();
    assert_eq!(recalibrated.len(), 1, "{recalibrated:?}");
    assert!(!p.calibration_unverified());
    let lateral = mean_settled_lateral(&out);
    assert!(
        lateral.abs() < 3.0,
        "lateral flexion standing still: {lateral} N m"
    );
}

/// Re-calibration requested of the live pipeline.
mod recalibration {
    use ergostream::dynamics::Data;
    use ergostream::model::spec::BodySpec;
    use ergostream::pipeline::{Outcome, PipelineConfig, SubjectPipeline};
    use ergostream::sim::publish::{SimConfig, Simulation};
    use ergostream::sim::suit::Noise;

    /// The stand task is one long N-pose: a requested re-calibration completes after the
    /// hold time and finds the same mounting.
    #[test]
    fn recalibration_on_request() {
        let args = SimConfig::offline("stand", Noise::Typical, 4, BodySpec::default());
        let mut session = Simulation::new(&args).unwrap();
        let model = session.model.clone();
        let mut p = SubjectPipeline::new(&model, PipelineConfig::default()).unwrap();
        let mut data = Data::new(&model);
        let mut calibrations = Vec::new();
        for k in 0..600 {
            if k == 300 {
                p.request_calibration();
            }
            let (frame, _) = session.step(0, k, 1_000_000_000 + k * 10_000_000).unwrap();
            let Some(frame) = frame else { continue };
            if let Outcome::Calibrated { .. } | Outcome::Recalibrated { .. } =
                p.process(&model, &frame, &mut data).unwrap()
            {
                calibrations.push((k, p.calibration.clone().unwrap()));
            }
        }
        assert_eq!(
            calibrations.len(),
            2,
            "{:?}",
            calibrations.iter().map(|c| c.0).collect::<Vec<_>>()
        );
        assert!((399..=402).contains(&calibrations[1].0), "{}", calibrations[1].0);
        // Same suit, same mounting (up to noise and drift).
        for (a, b) in calibrations[0].1.mount.iter().zip(&calibrations[1].1.mount) {
            let angle = ((a.transpose() * b).trace() - 1.0).clamp(-2.0, 2.0) / 2.0;
            assert!(angle.clamp(-1.0, 1.0).acos() < 0.5f64.to_radians());
        }
    }

    /// A re-calibration request is not satisfied by a still posture that is not the
    /// N-pose (here the squat's holds, with a 0.3 s hold time); the next N-pose does.
    #[test]
    fn recalibration_waits_for_the_n_pose() {
        let args = SimConfig::offline("squat-symmetric-close", Noise::None, 5, BodySpec::default());
        let mut session = Simulation::new(&args).unwrap();
        let model = session.model.clone();
        let mut config = PipelineConfig::default();
        config.stillness.hold_s = 0.3;
        let mut p = SubjectPipeline::new(&model, config).unwrap();
        let mut data = Data::new(&model);
        let (mut refused, mut recalibrated) = (Vec::new(), Vec::new());
        for k in 0..1300u64 {
            if k == 260 {
                p.request_calibration();
            }
            let (frame, _) = session.step(0, k, 1_000_000_000 + k * 10_000_000).unwrap();
            match p.process(&model, &frame.unwrap(), &mut data).unwrap() {
                Outcome::RecalibrationRefused { max_angle_rad } => refused.push((k, max_angle_rad)),
                Outcome::Recalibrated { .. } => recalibrated.push(k),
                _ => {}
            }
        }
        assert!(
            !refused.is_empty() && refused.iter().all(|r| r.1 > 0.35),
            "{refused:?}"
        );
        assert_eq!(recalibrated.len(), 1, "{recalibrated:?}");
        assert!(recalibrated[0] > refused[0].0, "{recalibrated:?} {refused:?}");
    }
}

/// The calibration turned by per-sensor headings.
mod headings {
    use ergostream::model::layout::SensorLayout;
    use ergostream::model::spec::BodySpec;
    use ergostream::pipeline::calibrate::{neutral_orientations, Calibrator, LayoutSource, StillnessConfig};
    use ergostream::pipeline::{required_sensors, Root};
    use ergostream::sim::publish::{SimConfig, Simulation};
    use ergostream::sim::suit::Noise;
    use ergostream_proto::{SensorSite, N_SENSORS};
    use nalgebra::{Quaternion, UnitQuaternion, Vector3};
    use rand::{Rng, SeedableRng};

    /// A calibration turned by headings `t_i` equals the calibration of the same still
    /// window with every sensor's orientation turned by `Rz(t_i)` first.
    #[test]
    fn a_turned_calibration_is_the_calibration_of_turned_frames() {
        let config = SimConfig::offline("stand", Noise::Typical, 3, BodySpec::default());
        let mut session = Simulation::new(&config).unwrap();
        let model = session.model.clone();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let turns: [f64; N_SENSORS] = std::array::from_fn(|_| rng.gen_range(-0.6..0.6));
        let calibrator = || {
            Calibrator::new(
                &model,
                StillnessConfig::default(),
                100.0,
                LayoutSource::Declared(SensorLayout::FULL),
                required_sensors(Root::RightFoot),
            )
        };
        let (mut plain, mut turned) = (calibrator(), calibrator());
        let (mut from_plain, mut from_turned) = (None, None);
        for k in 0..200u64 {
            let Some(frame) = session.step(0, k, 1_000_000_000 + k * 10_000_000).unwrap().0 else {
                continue;
            };
            let mut t = frame;
            for (s, turn) in t.samples.iter_mut().zip(&turns) {
                let [w, x, y, z] = s.orientation_wxyz.map(f64::from);
                let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), *turn)
                    * UnitQuaternion::new_normalize(Quaternion::new(w, x, y, z));
                s.orientation_wxyz = [q.w as f32, q.i as f32, q.j as f32, q.k as f32];
            }
            from_plain = from_plain.or(plain.observe(&frame));
            from_turned = from_turned.or(turned.observe(&t));
        }
        let (plain, turned) = (from_plain.unwrap(), from_turned.unwrap());
        let expected = plain.turned(&neutral_orientations(&model), &turns);
        let heading = (expected.heading_rad - turned.heading_rad).abs();
        assert!(heading < 1e-6, "heading differs by {heading:e} rad");
        for i in 0..N_SENSORS {
            let d = (expected.mount[i] - turned.mount[i]).abs().max();
            assert!(
                d < 1e-6,
                "{}: mounting differs by {d:e}",
                SensorSite::ALL[i].name()
            );
        }
        // Turned by nothing, it is the same calibration.
        let same = plain.turned(&neutral_orientations(&model), &[0.0; N_SENSORS]);
        for i in 0..N_SENSORS {
            assert!((same.mount[i] - plain.mount[i]).abs().max() < 1e-12);
        }
    }
}

/// The sensors calibrated: a declared layout, every sensor of which must report, or
/// one detected from the still window.
mod layouts {
    use super::common;
    use ergostream::model::layout::SensorLayout;
    use ergostream_proto::{flags, SensorSite};

    /// Frames of a noise-free simulated squat through a live pipeline of `layout`; `mask`
    /// keeps the sensors that report. Returns the pipeline after `frames` frames and
    /// whether it calibrated.
    fn live(
        layout: ergostream::pipeline::calibrate::LayoutSource,
        mask: u32,
        frames: u64,
    ) -> (ergostream::pipeline::SubjectPipeline, bool) {
        use ergostream::pipeline::{Outcome, PipelineConfig, SubjectPipeline};
        use ergostream::sim::publish::{SimConfig, Simulation};
        let config = SimConfig::offline(
            "squat-asymmetric-close",
            ergostream::sim::suit::Noise::None,
            1,
            ergostream::model::spec::BodySpec::default(),
        );
        let mut session = Simulation::new(&config).unwrap();
        let model = session.model.clone();
        let mut p = SubjectPipeline::new(
            &model,
            PipelineConfig {
                layout,
                ..PipelineConfig::default()
            },
        )
        .unwrap();
        let mut data = ergostream::dynamics::Data::new(&model);
        let mut calibrated = false;
        for k in 0..frames {
            let mut f = session
                .step(0, k, 1_000_000_000 + k * 10_000_000)
                .unwrap()
                .0
                .unwrap();
            f.valid_mask &= mask;
            calibrated |= matches!(
                p.process(&model, &f, &mut data).unwrap(),
                Outcome::Calibrated { .. }
            );
        }
        (p, calibrated)
    }

    /// The live pipeline: a declared sensor that never reports keeps the calibration
    /// waiting and is named; a detected layout needs the pelvis sensor; a detected lower
    /// body calibrates with the arms and head assumed.
    #[test]
    fn the_live_pipeline_names_a_sensor_the_layout_needs() {
        use ergostream::pipeline::calibrate::{LayoutSource, MissingSensor};
        let lower = SensorLayout::named("lower-body").unwrap();
        let no_left_foot = lower.mask() & !(1 << SensorSite::LeftFoot as u32);
        let (p, calibrated) = live(LayoutSource::Declared(lower), no_left_foot, 400);
        assert!(!calibrated);
        let missing = p.missing_sensor().unwrap();
        assert_eq!(
            missing,
            MissingSensor {
                sensor: SensorSite::LeftFoot,
                samples: 0,
                frames: 100
            }
        );
        assert_eq!(
            missing.to_string(),
            "sensor `left_foot` reported in 0 of the 100 frames of a still window (calibration needs it in at least half)"
        );
        let no_pelvis = SensorLayout::FULL.mask() & !(1 << SensorSite::Waist as u32);
        let (p, calibrated) = live(LayoutSource::Detect, no_pelvis, 400);
        assert!(!calibrated);
        assert_eq!(p.missing_sensor().map(|m| m.sensor), Some(SensorSite::Waist));
        let (p, calibrated) = live(LayoutSource::Detect, lower.mask(), 400);
        assert!(calibrated && p.missing_sensor().is_none());
        assert_eq!(p.kinematics.layout(), lower);
        assert_ne!(p.flags & flags::ASSUMED_JOINTS, 0);
        let model = common::paper();
        assert_eq!(p.assumed_joints(&model).len(), 7);
        let (p, _) = live(LayoutSource::Detect, SensorLayout::FULL.mask(), 400);
        assert_eq!(p.flags & flags::ASSUMED_JOINTS, 0);
        assert!(p.assumed_joints(&model).is_empty());
    }

    /// A detected layout follows the suit: a re-calibration with more sensors replaces it
    /// and the joints they measure are no longer assumed.
    #[test]
    fn a_detected_layout_changes_with_a_recalibration() {
        use ergostream::pipeline::calibrate::LayoutSource;
        use ergostream::pipeline::{Outcome, PipelineConfig, SubjectPipeline};
        use ergostream::sim::publish::{SimConfig, Simulation};
        let config = SimConfig::offline(
            "stand",
            ergostream::sim::suit::Noise::None,
            1,
            ergostream::model::spec::BodySpec::default(),
        );
        let mut session = Simulation::new(&config).unwrap();
        let model = session.model.clone();
        let config = PipelineConfig {
            layout: LayoutSource::Detect,
            ..PipelineConfig::default()
        };
        let mut p = SubjectPipeline::new(&model, config).unwrap();
        let mut data = ergostream::dynamics::Data::new(&model);
        let lower = SensorLayout::named("lower-body").unwrap();
        let mut outcomes = Vec::new();
        for k in 0..500 {
            if k == 250 {
                p.request_calibration();
            }
            let mut f = session
                .step(0, k, 1_000_000_000 + k * 10_000_000)
                .unwrap()
                .0
                .unwrap();
            if k < 250 {
                f.valid_mask &= lower.mask();
            }
            if let o @ (Outcome::Calibrated { .. } | Outcome::Recalibrated { .. }) =
                p.process(&model, &f, &mut data).unwrap()
            {
                outcomes.push((k, o, p.kinematics.layout(), p.assumed_joints(&model).len()));
            }
        }
        assert_eq!(outcomes.len(), 2, "{outcomes:?}");
        assert_eq!((outcomes[0].2, outcomes[0].3), (lower, 7));
        assert!(matches!(outcomes[1].1, Outcome::Recalibrated { .. }));
        assert_eq!((outcomes[1].2, outcomes[1].3), (SensorLayout::FULL, 0));
        assert_eq!(p.flags & flags::ASSUMED_JOINTS, 0);
    }
}

/// A restart of the source with the service as a process: the calibration it inherits.
mod restarts {
    use super::common;
    use common::procs::Prefix;
    use common::scenario::{Loads, Scenario};
    use ergostream_proto::{flags, LoadFrame};

    /// The service's outputs while one suit stands for 200 frames, then, after a restart
    /// of the source, another suit made from `second_seed` stands for 300 frames; the
    /// second source's outputs and the service's log.
    fn restart_with_suit(test: &str, subject: u32, second_seed: u64) -> (Vec<LoadFrame>, String) {
        let prefix = Prefix::new(test);
        let id = subject.to_string();
        let mut s = Scenario::run(&prefix, &["--subject-id", &id]);
        let loads = Loads::receive(&prefix, subject);
        let first = s.stand(subject, 1, 200);
        s.wait_done(first);
        // Every frame was processed when the service reports the source lost after it ended.
        s.wait_log("IMU source lost", 0);
        let lost = s.log_count("IMU source lost");
        let second = s.stand(subject, second_seed, 300);
        s.wait_done(second);
        s.wait_log("IMU source lost", lost);
        let frames = loads.finish();
        let log = s.stop();
        // The second source's outputs follow the first's, its sequence from 0.
        let restart = frames
            .windows(2)
            .position(|w| w[1].sequence < w[0].sequence)
            .unwrap_or_else(|| panic!("no restart in {} outputs\n{log}", frames.len()))
            + 1;
        let second = frames[restart..].to_vec();
        assert!(
            second.len() >= 250 && second.windows(2).all(|w| w[1].sequence > w[0].sequence),
            "{} outputs of the second source\n{log}",
            second.len()
        );
        (second, log)
    }

    /// The first output (its index) of the second source whose calibration is trusted;
    /// every output before it is flagged, none after.
    fn first_trusted(second: &[LoadFrame], log: &str) -> usize {
        let k = second
            .iter()
            .position(|f| f.flags & flags::UNVERIFIED_CALIBRATION == 0)
            .unwrap();
        // The first still second of the new source decides.
        assert!(
            (95..=200).contains(&second[k].sequence),
            "first trusted output: sequence {}\n{log}",
            second[k].sequence
        );
        assert!(second[..k]
            .iter()
            .all(|f| f.flags & flags::UNVERIFIED_CALIBRATION != 0));
        assert!(second[k..]
            .iter()
            .all(|f| f.flags & flags::UNVERIFIED_CALIBRATION == 0));
        k
    }

    /// Mean of the L5/S1 lateral flexion moment, N m, over settled outputs.
    fn mean_lateral_flexion(frames: &[LoadFrame]) -> f64 {
        let settled: Vec<f64> = frames
            .iter()
            .filter(|f| f.flags & flags::WARMING_UP == 0)
            .map(|f| f.named[1])
            .collect();
        assert!(settled.len() >= 100, "{} settled outputs", settled.len());
        settled.iter().sum::<f64>() / settled.len() as f64
    }

    /// A different suit after a source restart is not trusted with the old suit's
    /// calibration: its outputs are flagged until its first still N-pose, which calibrates
    /// it afresh, and standing still then reads no lateral flexion.
    #[test]
    fn a_different_suit_after_a_restart_is_calibrated_afresh() {
        let (second, log) = restart_with_suit("suitswap", 6, 2);
        let k = first_trusted(&second, &log);
        let lateral = mean_lateral_flexion(&second[k..]);
        assert!(
            lateral.abs() < 3.0,
            "standing still: lateral flexion {lateral} N m"
        );
        assert!(log.contains("calibration replaced"), "{log}");
        assert!(
            log.contains("sources: 2 started, inherited calibration verified 0, replaced 1"),
            "{log}"
        );
    }

    /// The same suit after a source restart: its first still N-pose confirms the
    /// calibration in use, which stays.
    #[test]
    fn the_same_suit_after_a_restart_keeps_its_calibration() {
        let (second, log) = restart_with_suit("suitsame", 8, 1);
        first_trusted(&second, &log);
        let lateral = mean_lateral_flexion(&second);
        assert!(
            lateral.abs() < 3.0,
            "standing still: lateral flexion {lateral} N m"
        );
        assert!(log.contains("calibration verified"), "{log}");
        assert!(log.contains("1 calibrations"), "{log}");
        assert!(
            log.contains("sources: 2 started, inherited calibration verified 1, replaced 0"),
            "{log}"
        );
    }
}
