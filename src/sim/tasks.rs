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
        load: Some((1.5, 3.4, 10.0)),
    })
}
