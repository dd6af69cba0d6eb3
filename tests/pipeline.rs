//! The live pipeline in one process: accuracy against the simulator's truth, alerts,
//! bad input and the two roots of the Newton–Euler pass (re-calibration:
//! calibrate.rs).

use ergostream::dynamics::{forward_kinematics, BaseMotion, Data, Pose, State, STANDARD_GRAVITY};
use ergostream::ingest::{FrameCheck, Rejection};
use ergostream::model::spec::BodySpec;
use ergostream::model::Model;
use ergostream::pipeline::base::base_sensor;
use ergostream::pipeline::loads::{LoadsStage, TruthLoads};
use ergostream::pipeline::{
    base_from_sensor, filter_choice, Outcome, PipelineConfig, Root, SubjectPipeline, DEFAULT_ROOT,
};
use ergostream::sim::publish::{SimConfig, Simulation};
use ergostream::sim::suit::Noise;
use ergostream::sim::tasks::{movement, PAPER_TASKS};
use ergostream::tools::evaluate::{evaluate, EvaluateConfig};
use ergostream_proto::{flags, ImuFrame, SensorSite};
use nalgebra::{Matrix3, Vector3};

fn eval(task: &str, noise: Noise, filter: &str) -> ergostream::tools::evaluate::Report {
    eval_from(task, noise, filter, DEFAULT_ROOT)
}

fn eval_from(task: &str, noise: Noise, filter: &str, root: Root) -> ergostream::tools::evaluate::Report {
    evaluate(&EvaluateConfig {
        task: task.into(),
        noise,
        filter: filter_choice(filter).unwrap(),
        root,
        repetitions: 1,
        seed: 1,
        load_kg: 10.0,
        body: BodySpec::default(),
        layout: ergostream::model::layout::SensorLayout::FULL,
        heading_errors: Default::default(),
        headings: ergostream::pipeline::heading::HeadingMode::Shared,
    })
    .unwrap()
}

#[test]
fn noise_free_angles_are_exact() {
    for task in ["squat-asymmetric-close", "random"] {
        let r = eval(task, Noise::None, "sg-gyro");
        assert!(
            r.raw_angle_max_error_rad <= 1e-6,
            "{task}: {:e}",
            r.raw_angle_max_error_rad
        );
        assert!(
            r.calibration_heading_error_deg.abs() < 1e-4,
            "{task}: {}",
            r.calibration_heading_error_deg
        );
    }
}

/// Item 7's figures with typical sensor noise, each paper task: extension RMSE within
/// 5 % of the true peak, every true alert raised within 100 ms, delay within 50 ms.
#[test]
fn default_pipeline_meets_its_accuracy_figures() {
    for task in ergostream::sim::tasks::PAPER_TASKS {
        let r = eval(task, Noise::Typical, ergostream::pipeline::DEFAULT_FILTER);
        assert!(r.filter_delay_ms <= 50.0, "{task}: {}", r.filter_delay_ms);
        let fraction = r.extension_rmse_fraction.unwrap();
        assert!(fraction <= 0.05, "{task}: {fraction}");
        assert!(
            r.alerts_true > 0,
            "{task}: the truth never crossed the action limit"
        );
        assert_eq!(
            r.alert_onset_ms.len(),
            r.alerts_true,
            "{task}: a true alert was missed"
        );
        assert!(
            r.alert_onset_ms.iter().all(|&d| (0.0..=100.0).contains(&d)),
            "{task}: {:?}",
            r.alert_onset_ms
        );
        assert_eq!(r.alerts_raised, r.alerts_true, "{task}: false alerts");
    }
}

#[test]
fn standing_raises_no_alert() {
    let r = eval("stand", Noise::Typical, ergostream::pipeline::DEFAULT_FILTER);
    assert_eq!(r.alerts_raised, 0);
    assert_eq!(r.alerts_true, 0);
}

/// Frames of a simulated session with `edit` applied, through ingest checks and the
/// pipeline; returns (sequence, outcome, flags, rejection) per frame.
fn run_edited(
    task: &str,
    frames: u64,
    mut edit: impl FnMut(u64, &mut ImuFrame) -> bool,
) -> Vec<(u64, Result<Outcome, Rejection>, u32, f64)> {
    let args = SimConfig::offline(task, Noise::None, 3, BodySpec::default());
    let mut session = Simulation::new(&args).unwrap();
    let model = session.model.clone();
    let mut p = SubjectPipeline::new(&model, PipelineConfig::default()).unwrap();
    let mut data = Data::new(&model);
    let mut check = FrameCheck::default();
    let mut out = Vec::new();
    for k in 0..frames {
        let (frame, _) = session.step(0, k, 1_000_000_000 + k * 10_000_000).unwrap();
        let mut frame = frame.unwrap();
        if !edit(k, &mut frame) {
            continue;
        }
        match check.check(&frame) {
            Err(r) => out.push((k, Err(r), 0, f64::NAN)),
            Ok(()) => {
                let o = p.process(&model, &frame, &mut data).unwrap();
                let ext = data.named[0];
                out.push((k, Ok(o), p.flags, ext));
            }
        }
    }
    out
}

#[test]
fn bad_frames_are_skipped_with_a_reason_and_the_stream_goes_on() {
    let out = run_edited("squat-symmetric-close", 400, |k, f| {
        if k == 300 {
            f.samples[SensorSite::Chest as usize].gyro_sensor[1] = f32::NAN;
        }
        if k == 310 {
            f.samples[SensorSite::Head as usize].orientation_wxyz = [0.5, 0.0, 0.0, 0.0];
        }
        true
    });
    let bad: Vec<_> = out.iter().filter(|o| o.1.is_err()).collect();
    assert_eq!(bad.len(), 2);
    assert_eq!(
        bad[0].1,
        Err(Rejection::NonFinite {
            sensor: SensorSite::Chest as usize,
            field: "gyro_sensor"
        })
    );
    assert!(
        matches!(bad[1].1, Err(Rejection::NotUnit { sensor, .. }) if sensor == SensorSite::Head as usize)
    );
    // Every other frame after calibration produced a finite output.
    let outputs: Vec<_> = out.iter().filter(|o| o.1 == Ok(Outcome::Output)).collect();
    let calibrated_at = out
        .iter()
        .find(|o| matches!(o.1, Ok(Outcome::Calibrated { .. })))
        .unwrap()
        .0;
    assert_eq!(
        outputs.len(),
        out.iter().filter(|o| o.0 > calibrated_at).count() - 2
    );
    assert!(outputs.iter().all(|o| o.3.is_finite()));
}

#[test]
fn missing_sensors_are_flagged_and_held() {
    let out = run_edited("squat-symmetric-close", 400, |k, f| {
        if (250..260).contains(&k) {
            f.valid_mask &= !(1 << SensorSite::RightUpperArm as u32);
        }
        if (270..275).contains(&k) {
            f.valid_mask &= !(1 << SensorSite::RightFoot as u32);
        }
        true
    });
    for o in &out {
        let missing = (250..260).contains(&o.0) || (270..275).contains(&o.0);
        if o.1 == Ok(Outcome::Output) {
            assert_eq!(o.2 & flags::HELD_SEGMENT != 0, missing, "frame {}", o.0);
            assert!(o.3.is_finite());
        }
    }
}

#[test]
fn gaps_are_bridged_or_restart_the_filters() {
    let out = run_edited("squat-symmetric-close", 500, |k, _| {
        !((250..253).contains(&k) || (350..380).contains(&k))
    });
    let after = |s: u64| out.iter().find(|o| o.0 == s).unwrap();
    assert!(after(253).2 & flags::GAP_BRIDGED != 0, "short gap bridged");
    assert!(after(253).2 & flags::WARMING_UP == 0);
    assert!(
        after(380).2 & flags::WARMING_UP != 0,
        "long gap restarts the filters"
    );
    assert!(after(400).2 & (flags::WARMING_UP | flags::GAP_BRIDGED) == 0);
}

/// An alert running when the stream breaks off ends with the break, not never.
#[test]
fn an_alert_cut_by_a_long_gap_ends() {
    let mut active_at_gap = false;
    let mut seen = Vec::new();
    let args = SimConfig::offline("stoop-symmetric-far", Noise::None, 6, BodySpec::default());
    let mut session = Simulation::new(&args).unwrap();
    let model = session.model.clone();
    let mut p = SubjectPipeline::new(&model, PipelineConfig::default()).unwrap();
    let mut data = Data::new(&model);
    let mut gap_start = None;
    for k in 0..650u64 {
        let (frame, _) = session.step(0, k, 1_000_000_000 + k * 10_000_000).unwrap();
        if let Some(g) = gap_start {
            if k < g + 30 {
                continue;
            }
        }
        let _ = p.process(&model, &frame.unwrap(), &mut data).unwrap();
        seen.extend(p.alerts().map(|a| (k, a.phase)));
        if gap_start.is_none() && p.monitor.active().count() > 0 {
            active_at_gap = true;
            gap_start = Some(k + 1);
        }
    }
    assert!(active_at_gap);
    let g = gap_start.unwrap();
    let ends_at_resume = seen
        .iter()
        .filter(|(k, ph)| *k == g + 30 && *ph == ergostream::pipeline::monitor::Phase::End)
        .count();
    assert_eq!(ends_at_resume, 1, "{seen:?}");
    let starts = seen
        .iter()
        .filter(|(_, ph)| *ph == ergostream::pipeline::monitor::Phase::Start)
        .count();
    let ends = seen
        .iter()
        .filter(|(_, ph)| *ph == ergostream::pipeline::monitor::Phase::End)
        .count();
    assert_eq!(starts, ends, "{seen:?}");
}

/// Skew-symmetric part as a vector: `w` such that `m ~ [w]x`.
fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(
        m[(2, 1)] - m[(1, 2)],
        m[(0, 2)] - m[(2, 0)],
        m[(1, 0)] - m[(0, 1)],
    ) * 0.5
}

/// Five-point first derivative of samples at offsets -2h..2h.
fn d1<T>(v: [T; 5], h: f64) -> T
where
    T: Copy + std::ops::Sub<Output = T> + std::ops::Add<Output = T> + std::ops::Mul<f64, Output = T>,
{
    (v[0] - v[4] + (v[3] - v[1]) * 8.0) * (1.0 / (12.0 * h))
}

/// The waist sensor's signals as an exact IMU would give them (f64, noise-free, from
/// forward kinematics and finite differences of its pose, frame 0 fixed): its
/// acceleration minus gravity at the sensor, angular velocity and angular acceleration,
/// in the pelvis frame.
fn waist_signals(model: &Model, task: &ergostream::sim::Movement, t: f64) -> [Vector3<f64>; 3] {
    let (pelvis, sensor_in_pelvis) = base_sensor(model, Root::Pelvis);
    let h = 1e-3;
    let mut state = State::new(model);
    let mut data = Data::new(model);
    let poses: Vec<Pose> = (-4..=4)
        .map(|k| {
            task.sample(model, t + k as f64 * h, &mut state);
            forward_kinematics(model, &mut data, &state.q, &Pose::identity());
            data.world_from_frame[pelvis]
        })
        .collect();
    let at = |k: i32| poses[(k + 4) as usize];
    let omega_in_world = |k: i32| {
        let r = |j: i32| at(k + j).rotation;
        vee(&(d1([r(-2), r(-1), r(0), r(1), r(2)], h) * r(0).transpose()))
    };
    let sensor = |k: i32| at(k).transform_point(&sensor_in_pelvis);
    let velocity = |k: i32| {
        d1(
            [
                sensor(k - 2),
                sensor(k - 1),
                sensor(k),
                sensor(k + 1),
                sensor(k + 2),
            ],
            h,
        )
    };
    let around = |f: &dyn Fn(i32) -> Vector3<f64>| [f(-2), f(-1), f(0), f(1), f(2)];
    let gravity = Vector3::new(0.0, -STANDARD_GRAVITY, 0.0);
    let world_from_pelvis = at(0).rotation;
    [
        world_from_pelvis.transpose() * (d1(around(&velocity), h) - gravity),
        world_from_pelvis.transpose() * omega_in_world(0),
        world_from_pelvis.transpose() * d1(around(&omega_in_world), h),
    ]
}

/// Noise-free, in f64: on the four paper tasks, the loads stage from the pelvis (the
/// waist sensor's exact signals moved to the pelvis origin) gives the right-foot
/// root's L5/S1 moments to 1e-6 N m at every frame. Finite differences do not hold
/// across the kinks of the movements (a minimum-jerk piece's third derivative jumps at
/// each keyframe): the frames within 5 ms of a keyframe are left out.
#[test]
fn pelvis_and_right_foot_roots_give_the_same_l5s1_loads_noise_free() {
    let model = Model::preset("paper").unwrap();
    let (foot, pelvis) = (
        LoadsStage::new(&model, Root::RightFoot).unwrap(),
        LoadsStage::new(&model, Root::Pelvis).unwrap(),
    );
    let sensor_in_pelvis = base_sensor(&model, Root::Pelvis).1;
    let (mut a, mut b) = (Data::new(&model), Data::new(&model));
    let mut state = State::new(&model);
    for task in PAPER_TASKS {
        let m = movement(task, 1, 2.0).unwrap();
        let (mut worst, mut worst_compression, mut compared, mut peak) = (0.0f64, 0.0f64, 0, 0.0f64);
        for k in 0..(m.duration_s() * 100.0) as usize {
            let t = k as f64 * 0.01;
            if m.keyframes.iter().any(|kf| (kf.time_s - t).abs() < 5e-3) {
                continue;
            }
            m.sample(&model, t, &mut state);
            state.base = BaseMotion::standing();
            let from_foot = foot.process(&model, &state, &mut a).unwrap();
            let [acc, omega, omega_dot] = waist_signals(&model, &m, t);
            state.base = base_from_sensor(acc, omega, omega_dot, sensor_in_pelvis);
            let from_pelvis = pelvis.process(&model, &state, &mut b).unwrap();
            for (x, y) in from_foot.moments_nm.iter().zip(&from_pelvis.moments_nm) {
                worst = worst.max((x - y).abs());
            }
            worst_compression =
                worst_compression.max((from_foot.compression_n - from_pelvis.compression_n).abs());
            peak = peak.max(from_foot.moments_nm[0]);
            compared += 1;
        }
        println!("{task}: {compared} frames, peak extension {peak:.1} N m, largest L5/S1 moment difference {worst:.1e} N m, compression {worst_compression:.1e} N");
        assert!(
            compared > 500 && peak > 200.0,
            "{task}: {compared} frames, peak {peak}"
        );
        assert!(
            worst < 1e-6,
            "{task}: pelvis and right-foot roots differ by {worst:e} N m"
        );
        assert!(
            worst_compression < 1e-4,
            "{task}: compression differs by {worst_compression:e} N"
        );
    }
}

/// One root's L5/S1 moments against the truth of the instant they describe.
#[derive(Debug, Default)]
struct AgainstTruth {
    /// Largest |error| per moment (extension, lateral flexion, twist), N m.
    worst: [f64; 3],
    sq: [f64; 3],
    n: usize,
    true_peak: f64,
}

impl AgainstTruth {
    fn add(&mut self, est: &[f64], truth: &[f64; 4]) {
        for i in 0..3 {
            let e = est[i] - truth[i];
            self.worst[i] = self.worst[i].max(e.abs());
            self.sq[i] += e * e;
        }
        self.n += 1;
        self.true_peak = self.true_peak.max(truth[0]);
    }

    fn extension_rmse(&self) -> f64 {
        (self.sq[0] / self.n.max(1) as f64).sqrt()
    }
}

/// Two live pipelines on the same simulated frames (after `edit`), one from each root:
/// each against the truth (right-foot, exact), and the largest per-frame difference
/// between them per moment.
fn both_roots(
    task: &str,
    noise: Noise,
    mut edit: impl FnMut(u64, &mut ImuFrame),
) -> (AgainstTruth, AgainstTruth, [f64; 3]) {
    let args = SimConfig::offline(task, noise, 1, BodySpec::default());
    let mut session = Simulation::new(&args).unwrap();
    let model = session.model.clone();
    let pipeline = |root| {
        let config = PipelineConfig {
            root,
            ..PipelineConfig::default()
        };
        SubjectPipeline::new(&model, config).unwrap()
    };
    let (mut foot, mut pelvis) = (pipeline(Root::RightFoot), pipeline(Root::Pelvis));
    let (mut foot_data, mut pelvis_data) = (Data::new(&model), Data::new(&model));
    let delay_frames = (foot.delay_ns / 10_000_000) as usize;
    let mut truth_loads = TruthLoads::new(&model).unwrap();
    let (mut truth, mut from_foot, mut from_pelvis) =
        (Vec::new(), AgainstTruth::default(), AgainstTruth::default());
    let mut difference = [0.0f64; 3];
    let mut fed = 0.0;
    let mut check = FrameCheck::default();
    for k in 0..(session.movement.duration_s() * 100.0) as u64 {
        let t_ns = 1_000_000_000 + k * 10_000_000;
        let (frame, true_frame) = session.step(0, k, t_ns).unwrap();
        truth.push(truth_loads.process(&model, true_frame).unwrap().values());
        if true_frame.hand_load_kg != fed {
            fed = true_frame.hand_load_kg;
            foot.set_hand_load(t_ns, fed);
            pelvis.set_hand_load(t_ns, fed);
        }
        let Some(mut frame) = frame else { continue };
        edit(k, &mut frame);
        if check.check(&frame).is_err() {
            continue;
        }
        let (a, b) = (
            foot.process(&model, &frame, &mut foot_data).unwrap(),
            pelvis.process(&model, &frame, &mut pelvis_data).unwrap(),
        );
        assert_eq!(a, b, "frame {k}");
        if a != Outcome::Output || foot.flags & flags::WARMING_UP != 0 {
            continue;
        }
        assert_eq!(foot.flags & flags::PELVIS_ROOT, 0);
        assert_eq!(foot.flags | flags::PELVIS_ROOT, pelvis.flags, "frame {k}");
        // From the pelvis, the legs' loads are not computed.
        assert!(pelvis_data.force[..21]
            .iter()
            .chain(&pelvis_data.moment[..21])
            .all(|v| *v == Vector3::zeros()));
        let described = &truth[k as usize - delay_frames];
        from_foot.add(&foot_data.named[..3], described);
        from_pelvis.add(&pelvis_data.named[..3], described);
        for (d, (a, b)) in difference
            .iter_mut()
            .zip(foot_data.named.iter().zip(&pelvis_data.named))
        {
            *d = d.max((a - b).abs());
        }
    }
    (from_foot, from_pelvis, difference)
}

/// The same noise-free frames through the live pipeline from each root. The f32 wire
/// and the 40 ms filter, which smooths different signals from each root (joint angles
/// and rates of the legs, or the pelvis's own motion), keep them from agreeing to
/// 1e-6: they differ by no more than each is off the truth, and each is within 1 % of
/// the true peak extension (RMSE) on every paper task.
#[test]
fn pelvis_and_right_foot_pipelines_agree_to_the_filters_accuracy() {
    for task in PAPER_TASKS {
        let (foot, pelvis, difference) = both_roots(task, Noise::None, |_, _| {});
        println!(
            "{task}: {} outputs; extension RMSE right-foot {:.2}, pelvis {:.2} N m (peak errors {:.1}, {:.1}); largest difference between them: extension {:.2}, lateral {:.1e}, twist {:.1e} N m",
            foot.n,
            foot.extension_rmse(),
            pelvis.extension_rmse(),
            foot.worst[0],
            pelvis.worst[0],
            difference[0],
            difference[1],
            difference[2]
        );
        assert!(foot.n > 500, "{task}: {} outputs", foot.n);
        for (i, d) in difference.iter().enumerate() {
            let own = foot.worst[i].max(pelvis.worst[i]);
            assert!(
                *d <= own,
                "{task}: moment {i}: roots differ by {d} N m, each is off the truth by at most {own}"
            );
        }
        for r in [&foot, &pelvis] {
            assert!(r.extension_rmse() <= 0.01 * r.true_peak, "{task}: {r:?}");
        }
    }
}

/// The point of the top-down method: its loads need no leg sensor. With the six leg
/// sensors lost after calibration the pelvis root stays within 1 % of the true peak
/// extension. The right-foot root holds the legs, and with them the pelvis, where they
/// were: in the squat, whose thighs and shanks move, it misreads the trunk by more
/// than 5 % of the peak; in the stoop, which moves at the hips, less.
#[test]
fn the_pelvis_root_needs_no_leg_sensors() {
    let legs = [
        SensorSite::RightFoot,
        SensorSite::LeftFoot,
        SensorSite::RightLowerLeg,
        SensorSite::LeftLowerLeg,
        SensorSite::RightUpperLeg,
        SensorSite::LeftUpperLeg,
    ]
    .iter()
    .fold(0u32, |m, s| m | 1 << *s as u32);
    for task in ["squat-asymmetric-close", "stoop-asymmetric-close"] {
        let (foot, pelvis, _) = both_roots(task, Noise::None, |k, f| {
            if k >= 250 {
                f.valid_mask &= !legs;
            }
        });
        println!(
            "{task}, no leg sensors after calibration: extension RMSE right-foot {:.1} N m, pelvis {:.2} N m (true peak {:.1})",
            foot.extension_rmse(),
            pelvis.extension_rmse(),
            pelvis.true_peak
        );
        assert!(
            pelvis.extension_rmse() <= 0.01 * pelvis.true_peak,
            "{task}: {pelvis:?}"
        );
        if task.starts_with("squat") {
            assert!(foot.extension_rmse() > 0.05 * foot.true_peak, "{task}: {foot:?}");
        }
    }
}

/// The zero-phase assembly (`analyze --offline`) from either root, on a noise-free
/// recording: each within 4 % of the true peak extension (RMSE; the paper's 2.5 Hz
/// filter smooths the lifts, README "Sessions"), the pelvis root's rows flagged and
/// without leg loads.
#[test]
fn the_offline_assembly_runs_from_either_root() {
    use ergostream::pipeline::recording_run::{Filtering, RecordingRun};
    let args = SimConfig::offline("squat-asymmetric-close", Noise::None, 1, BodySpec::default());
    let mut session = Simulation::new(&args).unwrap();
    let model = session.model.clone();
    let mut truth_loads = TruthLoads::new(&model).unwrap();
    let (mut frames, mut truth, mut loads) = (Vec::new(), Vec::new(), Vec::<(u64, f64)>::new());
    for k in 0..650u64 {
        let t_ns = 1_000_000_000 + k * 10_000_000;
        let (frame, true_frame) = session.step(0, k, t_ns).unwrap();
        truth.push(truth_loads.process(&model, true_frame).unwrap().values());
        if loads.last().map_or(0.0, |l| l.1) != true_frame.hand_load_kg {
            loads.push((t_ns, true_frame.hand_load_kg));
        }
        frames.push(frame.unwrap());
    }
    let right_hip = model.output_index("right_hip_flexion").unwrap();
    for root in Root::ALL {
        let config = PipelineConfig {
            root,
            ..PipelineConfig::default()
        };
        let mut run = RecordingRun::new(&model, config, Filtering::ZeroPhase).unwrap();
        for &(t_ns, kg) in &loads {
            run.hand_load(t_ns, kg);
        }
        for f in &frames {
            run.frame(&model, f).unwrap();
        }
        run.finish(&model).unwrap();
        let rows = std::mem::take(&mut run.rows);
        let mut fit = AgainstTruth::default();
        for r in &rows {
            fit.add(&r.named[..3], &truth[r.described as usize]);
            assert_eq!(
                r.flags,
                if root == Root::Pelvis {
                    flags::PELVIS_ROOT
                } else {
                    0
                }
            );
            assert_eq!(
                r.named[right_hip] == 0.0,
                root == Root::Pelvis,
                "{}",
                r.named[right_hip]
            );
        }
        println!(
            "offline, root {}: {} rows, extension RMSE {:.2} N m of {:.1}",
            root.name(),
            fit.n,
            fit.extension_rmse(),
            fit.true_peak
        );
        assert!(
            fit.n > 400 && fit.extension_rmse() <= 0.04 * fit.true_peak,
            "{}: {fit:?}",
            root.name()
        );
    }
}

/// `ergostream` with `args`, waited for: (success, stderr).
fn command(args: &[&std::ffi::OsStr]) -> (bool, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_ergostream"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A table imported without free accelerations (written as zero, `NO_FREE_ACC`): a
/// stance foot is taken as not accelerating, but a pelvis during a lift does
/// accelerate (taking it as still moves L5/S1 extension by up to 59 N m on the shipped
/// squat), so `analyze --root pelvis` refuses such a session, naming it and the count;
/// `--root right-foot` analyses it.
#[test]
fn the_pelvis_root_refuses_a_waist_without_free_acceleration() {
    let dir = tempfile::tempdir().unwrap();
    let shipped =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("replay_data/squat-asymmetric-close.ergo");
    let (csv, stripped, session) = (
        dir.path().join("s.csv"),
        dir.path().join("s_no_acc.csv"),
        dir.path().join("s_no_acc.ergo"),
    );
    let os = |s: &'static str| std::ffi::OsStr::new(s);
    assert!(command(&[os("export"), shipped.as_os_str(), os("--csv"), csv.as_os_str()]).0);
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut keep: Vec<usize> = Vec::new();
    let mut out = String::new();
    for line in text.lines() {
        if line.starts_with('#') {
            out += line;
        } else {
            let cells: Vec<&str> = line.split(',').collect();
            if keep.is_empty() {
                keep = (0..cells.len())
                    .filter(|&i| !["_ax", "_ay", "_az"].iter().any(|a| cells[i].ends_with(a)))
                    .collect();
                assert!(keep.len() < cells.len());
            }
            out += &keep.iter().map(|&i| cells[i]).collect::<Vec<_>>().join(",");
        }
        out.push('\n');
    }
    std::fs::write(&stripped, out).unwrap();
    assert!(
        command(&[
            os("import"),
            stripped.as_os_str(),
            os("--out"),
            session.as_os_str()
        ])
        .0
    );
    let analyze = |root: &'static str| {
        let out = dir.path().join(format!("analysis_{root}"));
        command(&[
            os("analyze"),
            session.as_os_str(),
            os("--root"),
            os(root),
            os("--out"),
            out.as_os_str(),
            os("--no-plot"),
        ])
    };
    let (ok, err) = analyze("pelvis");
    assert!(!ok, "{err}");
    assert!(
        err.contains("s_no_acc.ergo")
            && err.contains("free acceleration")
            && err.contains("649 of 649 frames"),
        "{err}"
    );
    let (ok, err) = analyze("right-foot");
    assert!(ok, "{err}");
}

/// Pipelines that share their constants and one `Data` (as a service worker's
/// subjects do), from either root in turn, compute what a pipeline on its own computes,
/// to the bit, frame by frame: the shared `Data` carries nothing from one subject's
/// frame into another's (the pelvis root's legs included).
#[test]
fn pipelines_sharing_their_constants_and_data_compute_the_same_outputs() {
    let args = SimConfig::offline("stoop-asymmetric-close", Noise::Typical, 2, BodySpec::default());
    let mut session = Simulation::new(&args).unwrap();
    let model = session.model.clone();
    let config = |root| PipelineConfig {
        root,
        ..PipelineConfig::default()
    };
    let mut alone: Vec<_> = [Root::RightFoot, Root::Pelvis]
        .map(|root| {
            (
                SubjectPipeline::new(&model, config(root)).unwrap(),
                Data::new(&model),
            )
        })
        .into();
    // Feet and pelvis roots interleaved, all on one `Data`.
    let mut shared = SubjectPipeline::many(&model, config(Root::RightFoot), 2).unwrap();
    let mut pelvis = SubjectPipeline::new(&model, config(Root::Pelvis)).unwrap();
    pelvis.share_constants(&shared[0]);
    shared.insert(1, pelvis);
    let mut data = Data::new(&model);
    assert!(shared[2].shares_constants_with(&shared[0]));
    assert!(!alone[0].0.shares_constants_with(&shared[0]));
    let mut outputs = 0;
    for k in 0..600u64 {
        let Some(frame) = session.step(0, k, k * 10_000_000).unwrap().0 else {
            continue;
        };
        for (r, (a, a_data)) in alone.iter_mut().enumerate() {
            let o = a.process(&model, &frame, a_data).unwrap();
            outputs += usize::from(o == Outcome::Output);
            for p in shared
                .iter_mut()
                .filter(|p| (p.config.root == Root::Pelvis) == (r == 1))
            {
                assert_eq!(p.process(&model, &frame, &mut data).unwrap(), o, "frame {k}");
                assert_eq!(p.state.q, a.state.q, "frame {k}: angles");
                assert_eq!(p.state.qd, a.state.qd, "frame {k}: rates");
                assert_eq!(data.named, a_data.named, "frame {k}: named outputs");
                assert_eq!(data.tau, a_data.tau, "frame {k}: joint torques");
                assert_eq!(data.force, a_data.force, "frame {k}: forces");
                assert_eq!(data.moment, a_data.moment, "frame {k}: moments");
                assert_eq!(p.compression_n.to_bits(), a.compression_n.to_bits(), "frame {k}");
            }
        }
    }
    assert!(outputs > 600, "{outputs} outputs");
}
