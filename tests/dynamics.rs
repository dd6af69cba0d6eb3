//! Newton–Euler against independent formulations: closed-form rigid-body balances,
//! the power balance, mirror symmetry, and the seed-003 hand and arm calculations.

mod common;

use common::*;
use ergostream::dynamics::{
    forward_kinematics, rnea, BaseMotion, Data, ExternalWrench, Pose, State, STANDARD_GRAVITY,
};
use ergostream::model::Model;
use nalgebra::{Matrix3, Vector3};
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
        let a0 = state.base.linear_acc_in_frame0; // a - g of the frame-0 origin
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
