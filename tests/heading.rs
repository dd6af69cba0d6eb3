//! Per-sensor headings: the relative headings recovered from the motion, and what the
//! correction does to L5/S1 with ±20° offsets and 1°/min drift (the calibration turned
//! by known headings: calibrate.rs).

use ergostream::model::layout::SensorLayout;
use ergostream::model::spec::BodySpec;
use ergostream::pipeline::heading::HeadingMode;
use ergostream::pipeline::{filter_choice, DEFAULT_ROOT};
use ergostream::sim::publish::{SimConfig, Simulation};
use ergostream::sim::suit::{HeadingErrors, Noise};
use ergostream::sim::tasks::PAPER_TASKS;
use ergostream::tools::evaluate::{evaluate, EvaluateConfig, Report};
use ergostream_proto::{ImuFrame, N_SENSORS};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

fn run(task: &str, noise: Noise, errors: HeadingErrors, headings: HeadingMode) -> Report {
    evaluate(&EvaluateConfig {
        task: task.into(),
        noise,
        filter: filter_choice("sg-gyro").unwrap(),
        root: DEFAULT_ROOT,
        repetitions: 1,
        seed: 1,
        load_kg: 10.0,
        body: BodySpec::default(),
        layout: SensorLayout::FULL,
        heading_errors: errors,
        headings,
    })
    .unwrap()
}

const OFFSETS_AND_DRIFT: HeadingErrors = HeadingErrors {
    offset_deg: 20.0,
    drift_deg_per_min: Some(1.0),
};

/// Noise-free, ±20° offsets: every sensor whose joint moves gets its heading relative
/// to the pelvis sensor's (the feet stand still in a squat: theirs stay unknown and
/// harmless); with `shared` nothing is estimated.
#[test]
fn relative_headings_are_recovered_from_the_motion() {
    let errors = HeadingErrors {
        offset_deg: 20.0,
        drift_deg_per_min: None,
    };
    let report = run("squat-asymmetric-close", Noise::None, errors, HeadingMode::Motion);
    let mut largest = 0.0f64;
    for h in &report.relative_headings {
        if h.sensor.ends_with("_foot") {
            continue;
        }
        largest = largest.max((h.estimated_deg - h.true_deg).abs());
    }
    let spread = report
        .relative_headings
        .iter()
        .map(|h| h.true_deg.abs())
        .fold(0.0, f64::max);
    assert!(spread > 15.0, "offsets up to {spread}°");
    assert!(largest < 0.5, "largest heading error {largest}°");
    println!("noise-free: largest relative-heading error {largest:.3}° of offsets up to {spread:.1}°");
    let shared = run("squat-asymmetric-close", Noise::None, errors, HeadingMode::Shared);
    assert!(shared.relative_headings.iter().all(|h| h.estimated_deg == 0.0));
}

fn rmse(r: &Report, axis: &str) -> f64 {
    r.l5s1.iter().find(|a| a.name == axis).unwrap().rmse
}

/// Typical noise, ±20° offsets and 1°/min drift, the four paper tasks: the goal
/// (extension RMSE within 5 % of the peak, lateral flexion and twist RMSE under 10 N m)
/// is met, and the correction removes most of what the offsets add.
#[test]
fn the_correction_meets_the_goal_on_the_paper_tasks() {
    let reports: Vec<(Report, Report)> = std::thread::scope(|s| {
        let handles: Vec<_> = PAPER_TASKS
            .iter()
            .map(|task| {
                s.spawn(move || {
                    (
                        run(task, Noise::Typical, OFFSETS_AND_DRIFT, HeadingMode::Shared),
                        run(task, Noise::Typical, OFFSETS_AND_DRIFT, HeadingMode::Motion),
                    )
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for (shared, motion) in &reports {
        let task = &motion.task;
        let (lat, twist) = (rmse(motion, "lateral_flexion"), rmse(motion, "twist"));
        println!(
            "{task}: extension {:.2} % -> {:.2} %, lateral {:.2} -> {lat:.2}, twist {:.2} -> {twist:.2} N m",
            100.0 * shared.extension_rmse_fraction.unwrap(),
            100.0 * motion.extension_rmse_fraction.unwrap(),
            rmse(shared, "lateral_flexion"),
            rmse(shared, "twist"),
        );
        assert!(motion.extension_rmse_fraction.unwrap() < 0.05, "{task}");
        assert!(lat < 10.0 && twist < 10.0, "{task}: lateral {lat}, twist {twist}");
        let (before, after) = (
            rmse(shared, "lateral_flexion") + rmse(shared, "twist"),
            lat + twist,
        );
        assert!(after < 0.6 * before, "{task}: {before} -> {after} N m");
    }
}

/// Without heading errors the estimate stays near zero and costs little: the same
/// extension error, and lateral flexion and twist within 0.5 N m of the reported
/// headings' on the paper tasks.
#[test]
fn without_heading_errors_the_estimate_does_no_harm() {
    let none = HeadingErrors::default();
    for task in PAPER_TASKS {
        let shared = run(task, Noise::Typical, none, HeadingMode::Shared);
        let motion = run(task, Noise::Typical, none, HeadingMode::Motion);
        for axis in ["extension", "lateral_flexion", "twist"] {
            let (a, b) = (rmse(&shared, axis), rmse(&motion, axis));
            assert!(b <= a + 0.5, "{task} {axis}: {a} -> {b}");
        }
        let largest = motion
            .relative_headings
            .iter()
            .filter(|h| !h.sensor.ends_with("_foot"))
            .map(|h| (h.estimated_deg - h.true_deg).abs())
            .fold(0.0, f64::max);
        assert!(largest < 3.0, "{task}: {largest}°");
    }
}

/// The frame the kinematics see is the reported one turned about the vertical: same
/// tilt, the free acceleration turned with it.
#[test]
fn turned_frames_keep_their_tilt() {
    let config = SimConfig {
        headings: OFFSETS_AND_DRIFT,
        ..SimConfig::offline("squat-symmetric-close", Noise::None, 2, BodySpec::default())
    };
    let mut session = Simulation::new(&config).unwrap();
    let model = session.model.clone();
    let mut pipeline = ergostream::pipeline::SubjectPipeline::new(&model, Default::default()).unwrap();
    let mut data = ergostream::dynamics::Data::new(&model);
    let mut last: Option<ImuFrame> = None;
    for k in 0..500u64 {
        let (frame, _) = session.step(0, k, 1_000_000_000 + k * 10_000_000).unwrap();
        let frame = frame.unwrap();
        pipeline.process(&model, &frame, &mut data).unwrap();
        last = Some(frame);
    }
    let frame = last.unwrap();
    let calibration = pipeline.calibration.clone().unwrap();
    let turns = pipeline.headings.now_rad;
    assert!(turns.iter().any(|t| t.abs() > 0.1), "{turns:?}");
    let (turned, _) = pipeline.headings.process(&frame, &calibration);
    for i in 0..N_SENSORS {
        let q = |s: &ergostream_proto::ImuSample| {
            let [w, x, y, z] = s.orientation_wxyz.map(f64::from);
            UnitQuaternion::new_normalize(Quaternion::new(w, x, y, z))
        };
        let (a, b) = (q(&frame.samples[i]), q(&turned.samples[i]));
        let up = |q: UnitQuaternion<f64>| q.inverse() * Vector3::z();
        assert!((up(a) - up(b)).norm() < 1e-6, "sensor {i}");
        let fa = Vector3::from(frame.samples[i].free_acc_world.map(f64::from));
        let fb = Vector3::from(turned.samples[i].free_acc_world.map(f64::from));
        assert!((fa.norm() - fb.norm()).abs() < 1e-5 && (fa.z - fb.z).abs() < 1e-5);
    }
}
