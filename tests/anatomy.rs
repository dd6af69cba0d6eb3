//! The named outputs carry their documented anatomical signs, checked on postures
//! whose answer is obvious from statics.

mod common;

use common::*;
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
