//! The simulator. Its suit against the body's kinematics by finite differences: free
//! acceleration is the second derivative of each sensor's position, the gyro reading
//! follows from the change of its orientation. `simulate` asked for what cannot be
//! meant (10¹² Hz, 100 000 subjects, more than the open-file limit allows) refuses it
//! before anything is opened.

mod common;

use ergostream::dynamics::{forward_kinematics, rnea, Data, Pose, State};
use ergostream::model::Model;
use ergostream::sim::suit::{NoiseConfig, Suit};
use ergostream::sim::tasks;
use ergostream_proto::{ImuFrame, N_SENSORS};
use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};

fn frame_at(model: &Model, suit: &mut Suit, movement: &ergostream::sim::Movement, t: f64) -> ImuFrame {
    let mut state = State::new(model);
    let mut data = Data::new(model);
    movement.sample(model, t, &mut state);
    rnea(model, &mut data, &state).unwrap();
    forward_kinematics(model, &mut data, &state.q, &Pose::identity());
    suit.measure(&data, 0, (t * 1e9) as u64, 1).unwrap()
}

fn rotation(s: &ergostream_proto::ImuSample) -> Matrix3<f64> {
    let [w, x, y, z] = s.orientation_wxyz.map(f64::from);
    *UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z))
        .to_rotation_matrix()
        .matrix()
}

#[test]
fn exact_suit_matches_finite_differences_of_the_motion() {
    let model = Model::preset("paper").unwrap();
    let movement = tasks::movement("random", 9, 0.0).unwrap();
    let suit = Suit::new(
        &model,
        NoiseConfig {
            misalignment_deg: 15.0,
            ..NoiseConfig::NONE
        },
        4,
        0.7,
    );
    let h = 1e-3;
    let positions = |t: f64| -> Vec<Vector3<f64>> {
        // Sensor positions in the world: integrate nothing, read them off FK.
        let mut state = State::new(&model);
        let mut data = Data::new(&model);
        movement.sample(&model, t, &mut state);
        forward_kinematics(&model, &mut data, &state.q, &Pose::identity());
        suit.sensor_positions_world(&data)
    };
    let mut worst_acc: f64 = 0.0;
    let mut worst_gyro: f64 = 0.0;
    for step in 1..40 {
        let t = 0.31 * step as f64;
        let (pm, p0, pp) = (positions(t - h), positions(t), positions(t + h));
        let mut suit2 = Suit::new(
            &model,
            NoiseConfig {
                misalignment_deg: 15.0,
                ..NoiseConfig::NONE
            },
            4,
            0.7,
        );
        let (fm, f0, fp) = (
            frame_at(&model, &mut suit2, &movement, t - h),
            frame_at(&model, &mut suit2, &movement, t),
            frame_at(&model, &mut suit2, &movement, t + h),
        );
        assert_eq!(f0.valid_mask, 0xffff);
        for i in 0..N_SENSORS {
            let acc_fd = (pp[i] - 2.0 * p0[i] + pm[i]) / (h * h);
            let acc = Vector3::from(f0.samples[i].free_acc_world.map(f64::from));
            worst_acc = worst_acc.max((acc - acc_fd).norm());
            let (rm, r0, rp) = (
                rotation(&fm.samples[i]),
                rotation(&f0.samples[i]),
                rotation(&fp.samples[i]),
            );
            // Body rate: R^T dR/dt is [w]x in sensor coordinates.
            let skew = r0.transpose() * (rp - rm) / (2.0 * h);
            let w_fd = Vector3::new(
                skew[(2, 1)] - skew[(1, 2)],
                skew[(0, 2)] - skew[(2, 0)],
                skew[(1, 0)] - skew[(0, 1)],
            ) * 0.5;
            let gyro = Vector3::from(f0.samples[i].gyro_sensor.map(f64::from));
            worst_gyro = worst_gyro.max((gyro - w_fd).norm());
        }
    }
    println!("worst |free acc - d2p/dt2| {worst_acc:.2e} m/s^2, |gyro - fd| {worst_gyro:.2e} rad/s");
    // f32 payloads and O(h^2) differences bound the agreement.
    assert!(worst_acc < 1e-4, "{worst_acc}");
    assert!(worst_gyro < 5e-4, "{worst_gyro}");
}

#[test]
fn standing_still_reads_no_free_acceleration_and_no_rotation() {
    let model = Model::preset("paper").unwrap();
    let movement = tasks::movement("stand", 0, 0.0).unwrap();
    let mut suit = Suit::new(&model, NoiseConfig::NONE, 1, 0.0);
    let f = frame_at(&model, &mut suit, &movement, 1.0);
    for s in &f.samples {
        for v in s.free_acc_world.iter().chain(&s.gyro_sensor) {
            assert!(v.abs() < 1e-5, "{s:?}");
        }
    }
    // Facing world +x: the head sensor's (frame 47) x axis, up the neck, is world z.
    let r = rotation(&f.samples[ergostream_proto::SensorSite::Head as usize]);
    assert!((r.column(0) - Vector3::z()).norm() < 1e-6);
}

#[test]
fn noise_is_seeded_and_bounded() {
    let model = Model::preset("paper").unwrap();
    let movement = tasks::movement("stand", 0, 0.0).unwrap();
    let run = |seed| {
        let mut suit = Suit::new(&model, NoiseConfig::TYPICAL, seed, 0.0);
        (0..200)
            .filter_map(|k| {
                let mut state = State::new(&model);
                let mut data = Data::new(&model);
                movement.sample(&model, k as f64 * 0.01, &mut state);
                rnea(&model, &mut data, &state).unwrap();
                forward_kinematics(&model, &mut data, &state.q, &Pose::identity());
                suit.measure(&data, k, k * 10_000_000, 1)
            })
            .collect::<Vec<_>>()
    };
    let (a, b, c) = (run(3), run(3), run(4));
    assert_eq!(a, b, "same seed, same frames");
    assert_ne!(a, c);
    let mut sum = 0.0;
    let mut n = 0.0;
    for f in &a {
        for s in &f.samples {
            for v in &s.free_acc_world {
                sum += f64::from(*v) * f64::from(*v);
                n += 1.0;
            }
        }
    }
    let rms = (sum / n).sqrt();
    // 0.05 m/s^2 noise plus up to 0.05 m/s^2 bias per axis.
    assert!(rms > 0.03 && rms < 0.1, "free acceleration RMS {rms}");
}

/// Heading drift runs from the suit's first frame, not from the clock's zero: a suit
/// started on a host that has been up for hours reads what a suit started at boot
/// reads, relative to its start.
#[test]
fn heading_drift_starts_with_the_session() {
    let model = Model::preset("paper").unwrap();
    let movement = tasks::movement("squat-asymmetric-close", 1, 2.0).unwrap();
    let noise = NoiseConfig {
        orientation_noise_deg: 0.0,
        acc_noise: 0.0,
        gyro_noise: 0.0,
        sample_dropout: 0.0,
        frame_dropout: 0.0,
        jitter_ns: 0.0,
        ..NoiseConfig::TYPICAL
    };
    let mut at_boot = Suit::new(&model, noise, 5, 0.3);
    let mut hours_later = Suit::new(&model, noise, 5, 0.3);
    let mut state = State::new(&model);
    let mut data = Data::new(&model);
    let mut worst = 0.0f32;
    for k in 0..300u64 {
        movement.sample(&model, k as f64 * 0.01, &mut state);
        rnea(&model, &mut data, &state).unwrap();
        forward_kinematics(&model, &mut data, &state.q, &Pose::identity());
        let t = k * 10_000_000;
        let a = at_boot.measure(&data, k, 1_000_000_000 + t, 1).unwrap();
        let b = hours_later
            .measure(&data, k, 3 * 3_600_000_000_000 + t, 1)
            .unwrap();
        for (sa, sb) in a.samples.iter().zip(&b.samples) {
            for i in 0..4 {
                worst = worst.max((sa.orientation_wxyz[i] - sb.orientation_wxyz[i]).abs());
            }
        }
    }
    assert!(worst < 1e-6, "orientations differ by {worst}");
}

/// `simulate` outside its bounds, as a process.
mod bounds {
    use super::common;
    use common::procs::{ergostream, output, Prefix};

    #[test]
    fn simulator_arguments_out_of_range_are_refused_before_anything_is_opened() {
        let prefix = Prefix::new("simargs");
        for (args, expected) in [
            (
                &["--rate-hz", "1e12"][..],
                "rate 1e12: must be between 1 and 1000",
            ),
            (&["--rate-hz", "0"], "rate 0: must be between 1 and 1000"),
            (&["--lead-in", "1e12"], "lead-in 1e12: must be between 0 and 600"),
            (
                &["--subjects", "100000"],
                "subjects 100000: must be between 1 and 1000",
            ),
            (
                &["--first-subject", "4294967295", "--subjects", "2"],
                "last subject id 4.294967296e9",
            ),
            (
                &["--speed", "1e-300"],
                "speed 1e-300: must be between 0.01 and 1000",
            ),
            (&["--duration=-1"], "--duration -1: must be a positive number"),
            (
                &["--heading-offset-deg", "400"],
                "heading offset 400: must be between 0 and 180",
            ),
            (
                &["--heading-drift-deg-per-min", "NaN"],
                "heading drift NaN: must be between 0 and 60",
            ),
        ] {
            let mut all = vec!["simulate", "--count", "10"];
            all.extend_from_slice(args);
            let (ok, err) = output(&prefix, &all);
            assert!(!ok, "{args:?} accepted");
            assert!(err.contains(expected), "{args:?}: {err}");
            assert!(
                prefix.leftovers().is_empty(),
                "{args:?} left {:?}",
                prefix.leftovers()
            );
        }
    }

    /// Runs `simulate` with an open-file limit of `soft` (and `hard`).
    fn simulate_with_file_limit(prefix: &Prefix, subjects: &str, soft: u64, hard: u64) -> (bool, String) {
        use std::os::unix::process::CommandExt;
        let mut cmd = ergostream(
            prefix,
            &[
                "simulate",
                "--subjects",
                subjects,
                "--count",
                "5",
                "--fast",
                "--noise",
                "none",
            ],
        );
        // SAFETY: setrlimit is async-signal-safe; it runs in the child before exec.
        unsafe {
            cmd.pre_exec(move || {
                let limit = libc::rlimit {
                    rlim_cur: soft,
                    rlim_max: hard,
                };
                if libc::setrlimit(libc::RLIMIT_NOFILE, &limit) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let out = cmd.output().unwrap();
        (
            out.status.success(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    }

    #[test]
    fn subjects_beyond_the_open_file_limit_are_refused_before_their_services_open() {
        let prefix = Prefix::new("simfiles");
        let (ok, err) = simulate_with_file_limit(&prefix, "100", 1024, 1024);
        assert!(!ok);
        assert!(err.contains("100 subjects need about"), "{err}");
        assert!(err.contains("(1024)"), "{err}");
        assert!(prefix.leftovers().is_empty(), "{:?}", prefix.leftovers());
        // A soft limit below the need is raised to the hard one.
        let (ok, err) = simulate_with_file_limit(&prefix, "100", 1024, 4096);
        assert!(ok, "{err}");
    }
}
