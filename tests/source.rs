//! A new IMU source and the calibration it inherits, in one process: the first still
//! window of the new source keeps the calibration (same suit), replaces it (another
//! suit) or, not being the N-pose, leaves it unverified.

use ergostream::model::spec::BodySpec;
use ergostream::model::Model;
use ergostream::pipeline::calibrate::{SourceCheck, SourceDecision};
use ergostream::pipeline::{Outcome, PipelineConfig, SubjectPipeline};
use ergostream::sim::suit::Noise;
use ergostream::simulate::{Session, SimConfig};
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
    let mut session = Session::new(&SimConfig::offline(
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
