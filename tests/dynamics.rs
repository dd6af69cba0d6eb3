//! Newton–Euler against independent formulations: closed-form rigid-body balances,
//! the power balance, mirror symmetry, the seed-003 hand and arm calculations, the
//! top-down pass from the pelvis against the full pass and the momentum balance, and
//! the anatomical signs of the named outputs.

mod common;

use common::*;
use ergostream::dynamics::{
    forward_kinematics, rnea, rnea_top_down, BaseMotion, Data, ExternalWrench, Pose, State, TopDown,
    TopDownError, STANDARD_GRAVITY,
};
use ergostream::model::Model;
use nalgebra::{Matrix3, Rotation3, Vector3};
use rand::Rng;

fn y(data: &Data, frame: usize) -> f64 {
    data.world_from_frame[frame].translation.y
}

#[test]
fn standing_pose_reproduces_table_2_geometry() {
    let model = paper();
    let data = fk(&model, &vec![0.0; model.nv()]);
    let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
    for (frames, height) in [
        (&[1usize, 17][..], 0.0), // ankles (at the heel, on the ground)
        (&[4, 14][..], 0.34),     // knees
        (&[7, 11][..], 0.78),     // hips
        (&[21][..], 0.94),        // L5/S1
        (&[25, 35][..], 1.43),    // shoulders
        (&[28, 38][..], 1.13),    // elbows
        (&[31, 41][..], 0.88),    // wrists
        (&[34, 44][..], 0.78),    // palms
        (&[45][..], 1.53),        // C4/C5
        (&[48][..], 1.61),        // head (C1)
    ] {
        for &f in frames {
            assert!(
                close(y(&data, f), height),
                "frame {f}: y = {} m, table 2 gives {height} m",
                y(&data, f)
            );
        }
    }
    let p = |f: usize| data.world_from_frame[f].translation;
    assert!(close((p(25) - p(35)).norm(), 0.38), "shoulder breadth");
    assert!(close((p(7) - p(11)).norm(), 0.28), "hip breadth");
    assert!(close((p(1) - p(0)).norm(), 0.24), "right heel to toe");
    // Frame 0 axes: +x left (left hip is at +x), +z forward (toe ahead of the ankle).
    assert!(p(11).x > p(7).x && p(0).z > p(1).z);
    // L5/S1 axes as DESIGN.md records: z21 left, x21 forward, y21 down.
    let r21 = data.world_from_frame[21].rotation;
    assert!((r21.column(2) - Vector3::x()).norm() < 1e-12);
    assert!((r21.column(0) - Vector3::z()).norm() < 1e-12);
    assert!((r21.column(1) + Vector3::y()).norm() < 1e-12);
}

/// Random posture within +-`amp` rad, rates and accelerations within the given bounds.
fn random_state(model: &Model, rng: &mut rand_chacha::ChaCha8Rng, amp: f64, rate: f64, acc: f64) -> State {
    let mut s = State::new(model);
    for k in 0..model.nv() {
        s.q[k] = rng.gen_range(-amp..amp);
        s.qd[k] = rng.gen_range(-rate..=rate);
        s.qdd[k] = rng.gen_range(-acc..=acc);
    }
    s
}

/// Posture frozen (q' = q'' = 0) while the base moves arbitrarily: every subtree moves
/// as one rigid body, so the wrench its parent exerts on it has a closed form:
/// f = sum m (a_c - g) - F_ext,  n_p = sum [(c - p) x m (a_c - g) + I w' + w x I w] - ext.
#[test]
fn frozen_posture_matches_rigid_body_closed_form_for_every_subtree() {
    let model = paper();
    let mut data = Data::new(&model);
    let mut rng = rng(7);
    for trial in 0..200 {
        let mut state = random_state(&model, &mut rng, 1.2, 0.0, 0.0);
        let gravity = random_vector(&mut rng, 1.0).normalize() * STANDARD_GRAVITY;
        let free_acc = if trial % 2 == 0 {
            Vector3::zeros()
        } else {
            random_vector(&mut rng, 3.0)
        };
        let (w0, wd0) = if trial % 3 == 0 {
            (Vector3::zeros(), Vector3::zeros())
        } else {
            (random_vector(&mut rng, 2.0), random_vector(&mut rng, 5.0))
        };
        state.base = BaseMotion::from_free_acceleration(free_acc, gravity, w0, wd0);
        state.hand_load_kg = rng.gen_range(0.0..20.0);
        let ext = ExternalWrench {
            frame: [34, 44, 48, 20][trial % 4],
            force_in_frame: random_vector(&mut rng, 50.0),
            moment_in_frame: random_vector(&mut rng, 5.0),
        };
        state.external.push(ext);
        rnea(&model, &mut data, &state).unwrap();
        forward_kinematics(&model, &mut data, &state.q, &Pose::identity());
        let bodies = world_bodies(&model, &data, &state);
        let a0 = state.base.linear_acc_in_base; // a - g of the frame-0 origin
        for i in 0..model.n_frames() {
            let pose = data.world_from_frame[i];
            let p = pose.translation;
            let mut f = Vector3::zeros();
            let mut n = Vector3::zeros();
            for b in bodies.iter().filter(|b| model.is_in_subtree(b.frame, i)) {
                let r = b.com;
                let a_minus_g = a0 + wd0.cross(&r) + w0.cross(&w0.cross(&r));
                f += a_minus_g * b.mass;
                n += (r - p).cross(&(a_minus_g * b.mass)) + b.inertia * wd0 + w0.cross(&(b.inertia * w0));
            }
            if model.is_in_subtree(ext.frame, i) {
                let pe = data.world_from_frame[ext.frame];
                let fe = pe.rotation * ext.force_in_frame;
                f -= fe;
                n -= (pe.translation - p).cross(&fe) + pe.rotation * ext.moment_in_frame;
            }
            let f_rnea = pose.rotation * data.force[i];
            let n_rnea = pose.rotation * data.moment[i];
            assert!(
                (f_rnea - f).norm() < 1e-9,
                "trial {trial} frame {i}: f {f_rnea} vs closed form {f}"
            );
            assert!(
                (n_rnea - n).norm() < 1e-9,
                "trial {trial} frame {i}: n {n_rnea} vs closed form {n}"
            );
        }
    }
}

/// The wording: with zero rates, L5/S1 carries the weight above it and the
/// load, and the moment of those weights about L5/S1.
#[test]
fn static_l5s1_balances_the_weights_above_it() {
    let model = paper();
    let mut data = Data::new(&model);
    let mut rng = rng(11);
    let g = Vector3::new(0.0, -STANDARD_GRAVITY, 0.0);
    for _ in 0..500 {
        let mut state = random_state(&model, &mut rng, 1.5, 0.0, 0.0);
        state.hand_load_kg = rng.gen_range(0.0..25.0);
        rnea(&model, &mut data, &state).unwrap();
        forward_kinematics(&model, &mut data, &state.q, &Pose::identity());
        let l5s1 = data.world_from_frame[21];
        let above: Vec<_> = world_bodies(&model, &data, &state)
            .into_iter()
            .filter(|b| model.is_in_subtree(b.frame, 21))
            .collect();
        let weight: Vector3<f64> = above.iter().map(|b| g * b.mass).sum();
        let moment: Vector3<f64> = above
            .iter()
            .map(|b| (b.com - l5s1.translation).cross(&(g * b.mass)))
            .sum();
        assert!((l5s1.rotation * data.force[21] + weight).norm() < 1e-9);
        assert!((l5s1.rotation * data.moment[21] + moment).norm() < 1e-9);
        let mass_above: f64 = above.iter().map(|b| b.mass).sum();
        assert!((mass_above - (35.2 + 5.76 + 2.0 * (2.16 + 1.21 + 0.5) + state.hand_load_kg)).abs() < 1e-9);
    }
}

/// Smooth trajectory: q_k(t) = sum of two sines, with exact rates and accelerations.
struct Trajectory {
    terms: Vec<[(f64, f64, f64); 2]>, // (amplitude, angular frequency, phase)
}

impl Trajectory {
    fn random(nv: usize, rng: &mut rand_chacha::ChaCha8Rng) -> Self {
        let mut term = || {
            (
                rng.gen_range(0.05..0.4),
                rng.gen_range(2.0..8.0),
                rng.gen_range(0.0..std::f64::consts::TAU),
            )
        };
        Trajectory {
            terms: (0..nv).map(|_| [term(), term()]).collect(),
        }
    }
    fn at(&self, t: f64, state: &mut State) {
        for (k, terms) in self.terms.iter().enumerate() {
            let (mut q, mut qd, mut qdd) = (0.0, 0.0, 0.0);
            for &(a, w, p) in terms {
                q += a * (w * t + p).sin();
                qd += a * w * (w * t + p).cos();
                qdd -= a * w * w * (w * t + p).sin();
            }
            state.q[k] = q;
            state.qd[k] = qd;
            state.qdd[k] = qdd;
        }
    }
}

/// Kinetic plus potential energy from forward kinematics alone, with velocities by
/// central differences of world poses (no RNEA recursion involved), J.
fn energy(model: &Model, traj: &Trajectory, t: f64, load_kg: f64, g: &Vector3<f64>) -> f64 {
    let h = 1e-6;
    let mut s = State::new(model);
    s.hand_load_kg = load_kg;
    let mut pose_at = |tt: f64| {
        traj.at(tt, &mut s);
        let d = fk(model, &s.q);
        (world_bodies(model, &d, &s), d.world_from_frame.clone())
    };
    let (b0, p0) = pose_at(t);
    let (bm, pm) = pose_at(t - h);
    let (bp, pp) = pose_at(t + h);
    let mut e = 0.0;
    for k in 0..b0.len() {
        let v = (bp[k].com - bm[k].com) / (2.0 * h);
        let f = b0[k].frame;
        let rdot = (pp[f].rotation - pm[f].rotation) / (2.0 * h);
        let w = vee(&(rdot * p0[f].rotation.transpose()));
        e += 0.5 * b0[k].mass * v.norm_squared() + 0.5 * w.dot(&(b0[k].inertia * w))
            - b0[k].mass * g.dot(&b0[k].com);
    }
    e
}

#[test]
fn joint_power_equals_rate_of_change_of_energy() {
    let model = paper();
    let mut data = Data::new(&model);
    let mut rng = rng(3);
    let g = Vector3::new(0.0, -STANDARD_GRAVITY, 0.0);
    let mut worst: f64 = 0.0;
    for _ in 0..4 {
        let traj = Trajectory::random(model.nv(), &mut rng);
        let load = rng.gen_range(0.0..10.0);
        for step in 0..10 {
            let t = 0.137 * step as f64;
            let mut state = State::new(&model);
            state.hand_load_kg = load;
            traj.at(t, &mut state);
            rnea(&model, &mut data, &state).unwrap();
            let power: f64 = data.tau.iter().zip(&state.qd).map(|(tau, qd)| tau * qd).sum();
            // Five-point derivative of the energy.
            let hh = 1e-3;
            let e = |dt: f64| energy(&model, &traj, t + dt, load, &g);
            let de = (e(-2.0 * hh) - 8.0 * e(-hh) + 8.0 * e(hh) - e(2.0 * hh)) / (12.0 * hh);
            let err = (power - de).abs() / power.abs().max(1.0);
            worst = worst.max(err);
            assert!(err < 1e-6, "t = {t}: joint power {power} W, dE/dt {de} W");
        }
    }
    println!("worst relative power-balance error {worst:e}");
}

/// Mirror a state through the sagittal plane: upper-body angles about medio-lateral
/// axes keep their sign, about vertical and antero-posterior axes flip, left and
/// right swap. The signs come from the neutral-pose axes, not from a table.
fn mirror_map(model: &Model) -> Vec<(usize, usize, f64)> {
    let d = fk(model, &vec![0.0; model.nv()]);
    let m = Matrix3::from_diagonal(&Vector3::new(-1.0, 1.0, 1.0));
    let z = |f: usize| d.world_from_frame[f].rotation.column(2).into_owned();
    let mut pairs: Vec<(usize, usize)> = (21..=23).chain(45..=47).map(|f| (f, f)).collect();
    for (r, l) in [
        (25, 35),
        (26, 36),
        (27, 37),
        (28, 38),
        (31, 41),
        (32, 42),
        (33, 43),
    ] {
        pairs.push((r, l));
        pairs.push((l, r));
    }
    pairs
        .into_iter()
        .map(|(from, to)| {
            let c = z(to).dot(&(m * z(from)));
            assert!(
                (c.abs() - 1.0).abs() < 1e-12,
                "frames {from}, {to} are not mirror axes"
            );
            (
                model.q_index_of_frame(from).unwrap(),
                model.q_index_of_frame(to).unwrap(),
                -c,
            )
        })
        .collect()
}

#[test]
fn mirrored_postures_give_mirrored_loads() {
    let model = paper();
    let map = mirror_map(&model);
    let (mut a, mut b) = (Data::new(&model), Data::new(&model));
    let mut rng = rng(5);
    let legs: Vec<usize> = (1..=19).filter_map(|f| model.q_index_of_frame(f)).collect();
    for _ in 0..100 {
        let mut s = random_state(&model, &mut rng, 1.0, 2.0, 10.0);
        for &k in &legs {
            (s.q[k], s.qd[k], s.qdd[k]) = (0.0, 0.0, 0.0);
        }
        s.hand_load_kg = rng.gen_range(0.0..10.0);
        let mut m = s.clone();
        for &(from, to, sign) in &map {
            m.q[to] = sign * s.q[from];
            m.qd[to] = sign * s.qd[from];
            m.qdd[to] = sign * s.qdd[from];
        }
        rnea(&model, &mut a, &s).unwrap();
        rnea(&model, &mut b, &m).unwrap();
        let get = |d: &Data, n: &str| d.named_output(&model, n).unwrap();
        for joint in ["l5s1", "neck"] {
            assert!(
                (get(&a, &format!("{joint}_extension")) - get(&b, &format!("{joint}_extension"))).abs()
                    < 1e-9
            );
            for c in ["lateral_flexion", "twist"] {
                let n = format!("{joint}_{c}");
                assert!((get(&a, &n) + get(&b, &n)).abs() < 1e-9, "{n}");
            }
        }
        let mut compared = 0;
        for o in model.outputs.iter().filter(|o| {
            o.name.starts_with("right_") && model.joints[o.joint].valid == ergostream::model::Validity::Always
        }) {
            let left = o.name.replacen("right_", "left_", 1);
            let (r, l) = (get(&a, &o.name), get(&b, &left));
            assert!((r - l).abs() < 1e-9, "{}: {r} vs mirrored {left}: {l}", o.name);
            compared += 1;
        }
        assert_eq!(compared, 9);
    }
}

/// Seed 003, table 2 "Hand calculation" column: (theta, theta'', tau in N m).
#[test]
fn seed003_pendulum_hand_calculation() {
    let model = test_model("seed003_pendulum.toml");
    let mut data = Data::new(&model);
    let pi = std::f64::consts::PI;
    let fast = 3000.0 * pi / 180.0;
    let rows = [
        (0.0, pi, 0.0124),
        (pi / 4.0, pi, 0.2507),
        (pi / 2.0, pi, 0.3493),
        (pi, pi, 0.0124),
        (0.0, fast, 0.2065),
        (pi, fast, 0.2065),
        (pi / 4.0, fast, 0.4448),
        (pi / 2.0, fast, 0.5435),
    ];
    let (m, l, i) = (0.488, 0.3624 * 0.19422, 0.488 * (0.288 * 0.19422f64).powi(2));
    for (theta, acc, hand) in rows {
        let mut s = State::new(&model);
        s.q[0] = theta;
        s.qdd[0] = acc;
        rnea(&model, &mut data, &s).unwrap();
        let tau = data.tau[0];
        assert!(
            (tau - hand).abs() <= 1e-4,
            "theta {theta}, theta'' {acc}: {tau} vs hand calculation {hand}"
        );
        let exact = (i + m * l * l) * acc + m * STANDARD_GRAVITY * l * theta.sin();
        assert!((tau - exact).abs() < 1e-12, "equation 14: {exact}, rnea {tau}");
    }
}

#[test]
fn seed003_arm_statics() {
    let model = test_model("seed003_arm.toml");
    assert_eq!(model.nv(), 7);
    let mut data = Data::new(&model);
    let mut s = State::new(&model);
    forward_kinematics(&model, &mut data, &s.q, &Pose::identity());
    let down = (data.world_from_frame[15].translation - data.world_from_frame[1].translation).normalize();
    assert!(
        (down + Vector3::y()).norm() < 1e-12,
        "arm hangs along -y at q = 0"
    );
    rnea(&model, &mut data, &s).unwrap();
    for (k, tau) in data.tau.iter().enumerate() {
        assert!(tau.abs() < 1e-12, "hanging arm: joint {} torque {tau}", k + 1);
    }
    // Shoulder flexion by 90 degrees: the arm points along +x, horizontal.
    s.q[0] = std::f64::consts::FRAC_PI_2;
    forward_kinematics(&model, &mut data, &s.q, &Pose::identity());
    let dir = (data.world_from_frame[15].translation - data.world_from_frame[1].translation).normalize();
    assert!((dir - Vector3::x()).norm() < 1e-12);
    rnea(&model, &mut data, &s).unwrap();
    let (lua, lfa, lh) = (0.174 * 1.8, 0.156 * 1.8, 0.1079 * 1.8);
    let (mua, mfa, mh) = (0.0271 * 80.0, 0.0162 * 80.0, 0.0061 * 80.0);
    let expected =
        STANDARD_GRAVITY * (mua * 0.5772 * lua + mfa * (lua + 0.4574 * lfa) + mh * (lua + lfa + 0.3624 * lh));
    assert!(
        (data.tau[0] - expected).abs() < 1e-12,
        "horizontal arm: {} vs {expected}",
        data.tau[0]
    );
    // Elbow torque carries forearm and hand only.
    let elbow = STANDARD_GRAVITY * (mfa * 0.4574 * lfa + mh * (lfa + 0.3624 * lh));
    assert!((data.tau[3].abs() - elbow).abs() < 1e-12);
}

#[test]
fn rnea_rejects_mismatched_states() {
    let model = paper();
    let mut data = Data::new(&model);
    let mut s = State::new(&model);
    s.qd.pop();
    let e = rnea(&model, &mut data, &s).unwrap_err().to_string();
    assert!(e.contains("qd") && e.contains("37") && e.contains("38"), "{e}");
    let mut s = State::new(&model);
    s.external.push(ExternalWrench {
        frame: 49,
        force_in_frame: Vector3::zeros(),
        moment_in_frame: Vector3::zeros(),
    });
    assert!(rnea(&model, &mut data, &s)
        .unwrap_err()
        .to_string()
        .contains("frame 49"));
}

/// Standing still, the ground carries the whole body: the base wrench is the weight
/// and its moment about the toe, from the whole-body centre of mass.
#[test]
fn ground_reaction_on_the_base_balances_the_whole_body() {
    let model = paper();
    let mut data = Data::new(&model);
    let mut rng = rng(13);
    let g = Vector3::new(0.0, -STANDARD_GRAVITY, 0.0);
    for _ in 0..50 {
        let state = random_state(&model, &mut rng, 1.0, 0.0, 0.0);
        rnea(&model, &mut data, &state).unwrap();
        forward_kinematics(&model, &mut data, &state.q, &Pose::identity());
        let mass = model.total_mass();
        let com = ergostream::dynamics::kinematics::body_com_in_world(&model, &data);
        assert!((data.force[0] + g * mass).norm() < 1e-9);
        assert!((data.moment[0] + com.cross(&(g * mass))).norm() < 1e-9);
    }
}

/// L5/S1 (frame 21) hangs from the pelvis (frame 10).
const L5S1: usize = 21;
const PELVIS: usize = 10;

/// |a - b| within `rel` of the larger of |a| and 1.
fn close_rel(a: &Vector3<f64>, b: &Vector3<f64>, rel: f64) -> bool {
    (a - b).norm() <= rel * a.norm().max(b.norm()).max(1.0)
}

/// Seeded random states (posture, rates, accelerations, base motion, hand load, an
/// external wrench): the top-down pass from the pelvis motion the full pass computes
/// gives the full pass's wrench at every frame above the pelvis, and zero elsewhere.
#[test]
fn top_down_from_the_pelvis_equals_the_full_pass_above_it() {
    let model = paper();
    let top_down = TopDown::new(&model, L5S1).unwrap();
    assert_eq!(top_down.root(), PELVIS);
    assert_eq!(top_down.frames(), (21..49).collect::<Vec<_>>());
    let (mut full, mut upper) = (Data::new(&model), Data::new(&model));
    let mut rng = rng(17);
    let mut worst: f64 = 0.0;
    for trial in 0..300 {
        let mut s = random_state(&model, &mut rng, 1.5, 3.0, 30.0);
        let gravity = random_vector(&mut rng, 1.0).normalize() * STANDARD_GRAVITY;
        s.base = BaseMotion::from_free_acceleration(
            random_vector(&mut rng, 3.0),
            gravity,
            random_vector(&mut rng, 2.0),
            random_vector(&mut rng, 5.0),
        );
        s.hand_load_kg = rng.gen_range(0.0..25.0);
        s.external.push(ExternalWrench {
            frame: [34, 44, 48, 20][trial % 4],
            force_in_frame: random_vector(&mut rng, 50.0),
            moment_in_frame: random_vector(&mut rng, 5.0),
        });
        // Stale results of another call in `upper`: the top-down pass must not keep them.
        rnea(&model, &mut upper, &random_state(&model, &mut rng, 1.0, 1.0, 1.0)).unwrap();
        rnea(&model, &mut full, &s).unwrap();
        let mut t = s.clone();
        t.base = BaseMotion {
            linear_acc_in_base: full.acc[PELVIS],
            angular_vel_in_base: full.omega[PELVIS],
            angular_acc_in_base: full.omega_dot[PELVIS],
        };
        rnea_top_down(&model, &mut upper, &t, &top_down).unwrap();
        for i in 0..model.n_frames() {
            if model.is_in_subtree(i, L5S1) {
                for (a, b, what) in [
                    (full.force[i], upper.force[i], "f"),
                    (full.moment[i], upper.moment[i], "n"),
                ] {
                    worst = worst.max((a - b).norm() / a.norm().max(1.0));
                    assert!(
                        close_rel(&a, &b, 1e-9),
                        "trial {trial} frame {i}: {what} {a} vs top-down {b}"
                    );
                }
            } else {
                assert_eq!(
                    (upper.force[i], upper.moment[i]),
                    (Vector3::zeros(), Vector3::zeros()),
                    "trial {trial} frame {i} is not above the pelvis"
                );
            }
        }
        for name in [
            "l5s1_extension",
            "l5s1_lateral_flexion",
            "l5s1_twist",
            "neck_extension",
        ] {
            let (a, b) = (
                full.named_output(&model, name).unwrap(),
                upper.named_output(&model, name).unwrap(),
            );
            assert!(
                (a - b).abs() <= 1e-9 * a.abs().max(1.0),
                "trial {trial}: {name} {a} vs {b}"
            );
        }
    }
    println!("worst relative difference, top-down vs full pass: {worst:e}");
}

/// A smooth motion of the whole body with frame 0 carried along a rotating,
/// accelerating path in the world: q(t) as [`Trajectory`], frame 0 at
/// `exp(rot(t)) , pos(t)` with quadratic rotation vector and position.
struct Moving {
    joints: Trajectory,
    rot: [Vector3<f64>; 3],
    pos: [Vector3<f64>; 3],
}

impl Moving {
    fn random(nv: usize, rng: &mut rand_chacha::ChaCha8Rng) -> Self {
        Moving {
            joints: Trajectory::random(nv, rng),
            rot: [
                random_vector(rng, 1.0),
                random_vector(rng, 1.5),
                random_vector(rng, 1.5),
            ],
            pos: [
                random_vector(rng, 1.0),
                random_vector(rng, 1.0),
                random_vector(rng, 2.0),
            ],
        }
    }

    /// The state's angles, rates and accelerations at `t`, and the world poses of every
    /// frame (forward kinematics only).
    fn at(&self, model: &Model, t: f64, state: &mut State, data: &mut Data) {
        self.joints.at(t, state);
        let quad = |c: &[Vector3<f64>; 3]| c[0] + c[1] * t + c[2] * t * t;
        let world_from_frame0 = Pose {
            rotation: *Rotation3::new(quad(&self.rot)).matrix(),
            translation: quad(&self.pos),
        };
        forward_kinematics(model, data, &state.q, &world_from_frame0);
    }
}

/// Five-point first derivative of samples at offsets -2h..2h.
fn d1<T>(v: [T; 5], h: f64) -> T
where
    T: Copy + std::ops::Sub<Output = T> + std::ops::Add<Output = T> + std::ops::Mul<f64, Output = T>,
{
    (v[0] - v[4] + (v[3] - v[1]) * 8.0) * (1.0 / (12.0 * h))
}

/// Five-point second derivative of samples at offsets -2h..2h.
fn d2(v: [Vector3<f64>; 5], h: f64) -> Vector3<f64> {
    (-v[0] + v[1] * 16.0 - v[2] * 30.0 + v[3] * 16.0 - v[4]) / (12.0 * h * h)
}

/// The top-down pass against the momentum balance of the bodies above L5/S1, with
/// nothing but forward kinematics and finite differences on the other side: the
/// pelvis's motion from its world poses, and
/// `f = sum m (a_c - g)`, `n_O = sum (c - O) x m (a_c - g) + d/dt (I w)` about the L5/S1
/// origin O, with the hand load as point masses at the load frames.
#[test]
fn top_down_l5s1_balances_the_momentum_of_the_bodies_above() {
    let model = paper();
    let top_down = TopDown::new(&model, L5S1).unwrap();
    let g = Vector3::new(0.0, -STANDARD_GRAVITY, 0.0);
    let h = 1e-3;
    let mut rng = rng(19);
    let mut data = Data::new(&model);
    let mut worst: f64 = 0.0;
    for trial in 0..20 {
        let motion = Moving::random(model.nv(), &mut rng);
        let load_kg = rng.gen_range(0.0..20.0);
        let t0 = rng.gen_range(0.0..2.0);
        // Poses and bodies at t0 + k h, k = -4..=4.
        let mut s = State::new(&model);
        s.hand_load_kg = load_kg;
        let samples: Vec<(Vec<WorldBody>, Vec<Pose>)> = (-4..=4)
            .map(|k| {
                motion.at(&model, t0 + k as f64 * h, &mut s, &mut data);
                (world_bodies(&model, &data, &s), data.world_from_frame.clone())
            })
            .collect();
        let at = |k: i32| &samples[(k + 4) as usize];
        // Angular velocity of frame f in the world at offset k (|k| <= 2).
        let omega = |f: usize, k: i32| {
            let r = |j: i32| at(k + j).1[f].rotation;
            vee(&(d1([r(-2), r(-1), r(0), r(1), r(2)], h) * r(0).transpose()))
        };
        let around = |get: &dyn Fn(i32) -> Vector3<f64>| [get(-2), get(-1), get(0), get(1), get(2)];
        let pelvis = at(0).1[PELVIS];
        let acc_pelvis = d2(around(&|k| at(k).1[PELVIS].translation), h);
        s.base = BaseMotion {
            linear_acc_in_base: pelvis.rotation.transpose() * (acc_pelvis - g),
            angular_vel_in_base: pelvis.rotation.transpose() * omega(PELVIS, 0),
            angular_acc_in_base: pelvis.rotation.transpose() * d1(around(&|k| omega(PELVIS, k)), h),
        };
        motion.joints.at(t0, &mut s);
        rnea_top_down(&model, &mut data, &s, &top_down).unwrap();

        let origin = at(0).1[L5S1].translation;
        let (mut f, mut n) = (Vector3::zeros(), Vector3::zeros());
        for (b, body) in at(0)
            .0
            .iter()
            .enumerate()
            .filter(|(_, b)| model.is_in_subtree(b.frame, L5S1))
        {
            let a_minus_g = d2(around(&|k| at(k).0[b].com), h) - g;
            let spin = d1(around(&|k| at(k).0[b].inertia * omega(at(k).0[b].frame, k)), h);
            f += a_minus_g * body.mass;
            n += (body.com - origin).cross(&(a_minus_g * body.mass)) + spin;
        }
        let l5s1 = at(0).1[L5S1].rotation;
        let (f_top_down, n_top_down) = (l5s1 * data.force[L5S1], l5s1 * data.moment[L5S1]);
        worst = worst
            .max((f_top_down - f).norm() / f.norm().max(1.0))
            .max((n_top_down - n).norm() / n.norm().max(1.0));
        assert!(
            close_rel(&f_top_down, &f, 1e-6),
            "trial {trial}: f {f_top_down} vs momentum {f}"
        );
        assert!(
            close_rel(&n_top_down, &n, 1e-6),
            "trial {trial}: n {n_top_down} vs momentum {n}"
        );
    }
    println!("worst relative momentum-balance error at L5/S1, top-down: {worst:e}");
}

#[test]
fn top_down_plans_and_states_are_checked() {
    let model = paper();
    assert_eq!(TopDown::new(&model, 0).unwrap_err(), TopDownError::Base);
    let e = TopDown::new(&model, 49).unwrap_err();
    assert_eq!(
        e,
        TopDownError::NoSuchFrame {
            frame: 49,
            n_frames: 49
        }
    );
    assert!(e.to_string().contains("frame 49"), "{e}");
    let top_down = TopDown::new(&model, L5S1).unwrap();
    let mut data = Data::new(&model);
    let mut s = State::new(&model);
    s.qdd.push(0.0);
    let e = rnea_top_down(&model, &mut data, &s, &top_down)
        .unwrap_err()
        .to_string();
    assert!(e.contains("qdd") && e.contains("39") && e.contains("38"), "{e}");
    let mut s = State::new(&model);
    s.external.push(ExternalWrench {
        frame: 60,
        force_in_frame: Vector3::zeros(),
        moment_in_frame: Vector3::zeros(),
    });
    let e = rnea_top_down(&model, &mut data, &s, &top_down)
        .unwrap_err()
        .to_string();
    assert!(e.contains("frame 60"), "{e}");
    // The left leg hangs from the pelvis too: a plan from its first frame.
    let leg = TopDown::new(&model, 11).unwrap();
    assert_eq!(
        (leg.root(), leg.frames()),
        (PELVIS, &(11..=20).collect::<Vec<_>>()[..])
    );
}

/// The named outputs carry their documented anatomical signs, checked on postures whose
/// answer is obvious from statics.
mod anatomy {
    use super::common::paper;
    use ergostream::dynamics::{rnea, Data, State};

    const DEG: f64 = std::f64::consts::PI / 180.0;

    /// Static loads for a posture given as (frame, degrees).
    fn named(posture: &[(usize, f64)]) -> impl Fn(&str) -> f64 {
        let model = paper();
        let mut state = State::new(&model);
        for &(frame, deg) in posture {
            state.q[model.q_index_of_frame(frame).unwrap()] = deg * DEG;
        }
        let mut data = Data::new(&model);
        rnea(&model, &mut data, &state).unwrap();
        move |name: &str| {
            data.named_output(&model, name)
                .unwrap_or_else(|| panic!("no output {name}"))
        }
    }

    #[test]
    fn trunk_and_neck() {
        let m = named(&[(21, 30.0), (45, 30.0)]);
        assert!(
            m("l5s1_extension") > 50.0,
            "flexed trunk needs an extension moment"
        );
        assert!(m("l5s1_lateral_flexion").abs() < 1e-9 && m("l5s1_twist").abs() < 1e-9);
        assert!(m("neck_extension") > 0.5);
        let m = named(&[(23, 20.0)]); // trunk bent to the right
        assert!(
            m("l5s1_lateral_flexion") < -10.0,
            "held by a moment bending it back to the left"
        );
    }

    #[test]
    fn shoulders_elbows_wrists() {
        // Both arms raised forward to horizontal.
        let m = named(&[(25, -90.0), (35, -90.0)]);
        for side in ["right", "left"] {
            assert!(
                m(&format!("{side}_shoulder_flexion")) > 5.0,
                "{side}: holding the arm up is a flexion moment"
            );
        }
        // Both arms abducted to horizontal: palms face down, the hands droop palm-ward.
        let m = named(&[(27, -90.0), (37, 90.0)]);
        for side in ["right", "left"] {
            assert!(m(&format!("{side}_shoulder_abduction")) > 5.0, "{side} abduction");
            assert!(
                m(&format!("{side}_wrist_flexion")) < -0.1,
                "{side}: the hand is held by an extension moment"
            );
        }
        assert!((m("right_wrist_flexion") - m("left_wrist_flexion")).abs() < 1e-9);
        // Elbows flexed 90 degrees, upper arms hanging.
        let m = named(&[(28, -90.0), (38, -90.0)]);
        for side in ["right", "left"] {
            assert!(m(&format!("{side}_elbow_flexion")) > 1.0, "{side} elbow");
        }
    }

    #[test]
    fn legs_on_single_stance() {
        // Trunk flexed over a straight right leg: the right hip extensors hold it.
        let m = named(&[(21, 40.0)]);
        assert!(m("right_hip_flexion") < -20.0);
        // Left thigh raised forward (hip flexion): held by the left hip flexors.
        let m = named(&[(11, -40.0)]);
        assert!(m("left_hip_flexion") > 5.0);
        // Right knee flexed (thigh tilted back over a vertical shank): extensors hold it.
        let m = named(&[(6, -30.0)]);
        assert!(m("right_knee_flexion") < -20.0);
        // Shank tilted forward over the right foot: the plantarflexors hold it.
        let m = named(&[(3, 15.0)]);
        assert!(m("right_ankle_dorsiflexion") < -20.0);
        // Left knee flexed behind a vertical thigh, foot off the ground: gravity pulls the
        // shank back down, the knee flexors hold it.
        let m = named(&[(14, 60.0)]);
        assert!(m("left_knee_flexion") > 5.0);
    }
}
