//! The primary paper's lifting tasks (its section 2.6) as key postures, timed after its
//! figure 6 (grasp 1.1 s, standing with the load 2.3 s, set-down 3.4 s, back 4.5 s).
//! The postures are plausible estimates for a 169 cm subject, not measured data.

use super::{Keyframe, Movement};

const DEG: f64 = std::f64::consts::PI / 180.0;

/// Joint angles of a symmetric posture, deg, in anatomical terms.
#[derive(Debug, Clone, Copy, Default)]
struct Posture {
    ankle_dorsiflexion: f64,
    knee_flexion: f64,
    hip_flexion: f64,
    trunk_flexion: f64,
    neck_flexion: f64,
    shoulder_flexion: f64,
    elbow_flexion: f64,
}

impl Posture {
    /// Both feet flat: the legs' sagittal angles mirror each other. The right leg runs
    /// from the foot up (proximal relative to distal), the left from the pelvis down.
    fn keyframe(self, time_s: f64) -> Keyframe {
        let p = self;
        Keyframe {
            time_s,
            q: vec![
                (3, p.ankle_dorsiflexion * DEG),
                (6, -p.knee_flexion * DEG),
                (9, p.hip_flexion * DEG),
                (11, -p.hip_flexion * DEG),
                (14, p.knee_flexion * DEG),
                (17, -p.ankle_dorsiflexion * DEG),
                (21, p.trunk_flexion * DEG),
                (45, p.neck_flexion * DEG),
                (25, -p.shoulder_flexion * DEG),
                (35, -p.shoulder_flexion * DEG),
                (28, -p.elbow_flexion * DEG),
                (38, -p.elbow_flexion * DEG),
            ],
        }
    }
}

/// Task names accepted by [`task`].
pub const TASKS: &[&str] = &["squat-symmetric-close", "stoop-symmetric-far"];

/// A 10 kg lift from the floor onto a platform in front.
pub fn task(name: &str) -> Option<Movement> {
    let stand = Posture::default();
    let (reach, carry, place) = match name {
        "squat-symmetric-close" => (
            Posture {
                ankle_dorsiflexion: 30.0,
                knee_flexion: 110.0,
                hip_flexion: 100.0,
                trunk_flexion: 25.0,
                neck_flexion: -15.0,
                shoulder_flexion: 30.0,
                elbow_flexion: 10.0,
            },
            Posture {
                shoulder_flexion: 15.0,
                elbow_flexion: 70.0,
                ..stand
            },
            Posture {
                hip_flexion: 10.0,
                trunk_flexion: 15.0,
                shoulder_flexion: 55.0,
                elbow_flexion: 25.0,
                ..stand
            },
        ),
        "stoop-symmetric-far" => (
            Posture {
                ankle_dorsiflexion: 5.0,
                knee_flexion: 20.0,
                hip_flexion: 80.0,
                trunk_flexion: 40.0,
                neck_flexion: -25.0,
                shoulder_flexion: 60.0,
                elbow_flexion: 5.0,
            },
            Posture {
                shoulder_flexion: 15.0,
                elbow_flexion: 70.0,
                ..stand
            },
            Posture {
                hip_flexion: 25.0,
                trunk_flexion: 25.0,
                shoulder_flexion: 80.0,
                elbow_flexion: 5.0,
                ..stand
            },
        ),
        _ => return None,
    };
    Some(Movement {
        name: TASKS.iter().find(|t| **t == name)?,
        keyframes: vec![
            stand.keyframe(0.0),
            stand.keyframe(0.3),
            reach.keyframe(1.1),
            reach.keyframe(1.5),
            carry.keyframe(2.3),
            carry.keyframe(2.7),
            place.keyframe(3.4),
            place.keyframe(3.6),
            stand.keyframe(4.5),
        ],
        loads: vec![(1.5, 3.4, 10.0)],
    })
}

/// The four lifting tasks of the paper's table 7, in its order.
pub const PAPER_TASKS: [&str; 4] = [
    "squat-symmetric-close",
    "stoop-symmetric-far",
    "squat-asymmetric-close",
    "stoop-asymmetric-close",
];

/// Every movement `simulate` offers.
pub const ALL_TASKS: &[&str] = &[
    "squat-symmetric-close",
    "stoop-symmetric-far",
    "squat-asymmetric-close",
    "stoop-asymmetric-close",
    "paper-tasks",
    "stand",
    "random",
];

/// A movement by name; `seed` shapes `random`. Lifting tasks and `random` start with
/// `lead_in_s` of still N-pose (for calibration); `stand` is the N-pose throughout.
pub fn movement(name: &str, seed: u64, lead_in_s: f64) -> Option<Movement> {
    let mut m = match name {
        "stand" => Movement {
            name: "stand",
            keyframes: vec![
                Posture::default().keyframe(0.0),
                Posture::default().keyframe(10.0),
            ],
            loads: Vec::new(),
        },
        "random" => random_movement(seed),
        "paper-tasks" => {
            // The four tasks of the paper's table 7 one after another, each from a still
            // N-pose.
            let mut all = Movement {
                name: "paper-tasks",
                keyframes: Vec::new(),
                loads: Vec::new(),
            };
            for t in PAPER_TASKS {
                let m = movement(t, seed, lead_in_s)?;
                let offset = all.duration_s();
                let skip = usize::from(!all.keyframes.is_empty());
                all.keyframes
                    .extend(m.keyframes.into_iter().skip(skip).map(|mut k| {
                        k.time_s += offset;
                        k
                    }));
                all.loads
                    .extend(m.loads.iter().map(|l| (l.0 + offset, l.1 + offset, l.2)));
            }
            return Some(all);
        }
        "squat-asymmetric-close" | "stoop-asymmetric-close" => {
            let mut m = task(if name.starts_with("squat") {
                "squat-symmetric-close"
            } else {
                "stoop-symmetric-far"
            })?;
            m.name = ALL_TASKS.iter().find(|t| **t == name)?;
            // Set-down to the left: trunk turned and bent toward it, arms follow.
            for k in &mut m.keyframes[6..8] {
                k.q.extend([
                    (22, 35.0 * DEG),
                    (23, -10.0 * DEG),
                    (46, 20.0 * DEG),
                    (27, -15.0 * DEG),
                    (37, 10.0 * DEG),
                ]);
            }
            m
        }
        _ => task(name)?,
    };
    if lead_in_s > 0.0 && name != "stand" {
        for k in &mut m.keyframes {
            k.time_s += lead_in_s;
        }
        m.keyframes.insert(0, Posture::default().keyframe(0.0));
        for load in &mut m.loads {
            load.0 += lead_in_s;
            load.1 += lead_in_s;
        }
    }
    Some(m)
}

/// Smooth random movement: a new symmetric-stance posture every 1.5 s, within
/// comfortable ranges of motion.
fn random_movement(seed: u64) -> Movement {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut keyframes = vec![Posture::default().keyframe(0.0)];
    for i in 1..=8 {
        let knee = rng.gen_range(0.0..60.0);
        let p = Posture {
            ankle_dorsiflexion: knee * 0.4,
            knee_flexion: knee,
            hip_flexion: knee * 0.6 + rng.gen_range(0.0..40.0),
            trunk_flexion: rng.gen_range(-10.0..40.0),
            neck_flexion: rng.gen_range(-20.0..30.0),
            shoulder_flexion: rng.gen_range(-20.0..100.0),
            elbow_flexion: rng.gen_range(0.0..120.0),
        };
        let mut k = p.keyframe(1.5 * i as f64);
        k.q.extend([
            (22, rng.gen_range(-30.0..30.0) * DEG),
            (23, rng.gen_range(-15.0..15.0) * DEG),
            (27, rng.gen_range(-40.0..5.0) * DEG),
            (37, rng.gen_range(-5.0..40.0) * DEG),
            (32, rng.gen_range(-40.0..40.0) * DEG),
            (42, rng.gen_range(-40.0..40.0) * DEG),
        ]);
        keyframes.push(k);
    }
    keyframes.push(Posture::default().keyframe(13.5));
    Movement {
        name: "random",
        keyframes,
        loads: Vec::new(),
    }
}
