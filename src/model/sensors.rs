//! Where the 16 suit sensors sit on the body model, and which sensor measures each
//! segment frame the joint-angle solver needs.

use ergostream_proto::SensorSite;
use nalgebra::{Matrix3, Rotation3, Vector3};

use super::Model;

/// Where a sensor sits: the model frame of its segment and its position in that
/// frame, m. Placements follow the STT-IWS layout of the paper (fig. 2): on the
/// segment's centre of mass for limbs, over the sacrum, T3 and sternum for the trunk.
pub fn sensor_placement(model: &Model, site: SensorSite) -> (usize, Vector3<f64>) {
    let com = |name: &str| {
        model
            .segments
            .iter()
            .find(|s| s.name == name)
            .map(|s| (s.frame, s.com))
    };
    let on = |name: &str, fallback: usize| com(name).unwrap_or((fallback, Vector3::zeros()));
    match site {
        SensorSite::RightFoot => on("right_foot", 0),
        SensorSite::LeftFoot => on("left_foot", 20),
        SensorSite::RightLowerLeg => on("right_shank", 3),
        SensorSite::LeftLowerLeg => on("left_shank", 16),
        SensorSite::RightUpperLeg => on("right_thigh", 6),
        SensorSite::LeftUpperLeg => on("left_thigh", 13),
        // Over the sacrum: frame 10's y points backward.
        SensorSite::Waist => (10, Vector3::new(0.0, 0.10, 0.0)),
        // Frame 23: x up the trunk, z forward.
        SensorSite::T3 => (23, Vector3::new(0.38, 0.0, -0.10)),
        SensorSite::Chest => (23, Vector3::new(0.28, 0.0, 0.11)),
        SensorSite::RightHand => on("right_hand", 33),
        SensorSite::LeftHand => on("left_hand", 43),
        SensorSite::RightLowerArm => on("right_forearm", 30),
        SensorSite::LeftLowerArm => on("left_forearm", 40),
        SensorSite::RightUpperArm => on("right_upper_arm", 27),
        SensorSite::LeftUpperArm => on("left_upper_arm", 37),
        SensorSite::Head => on("head", 47),
    }
}

/// The sensor that measures each solved segment frame, in order of preference (the
/// trunk has two: T3 first, the chest sensor when T3 is missing).
pub fn frame_sensors(model: &Model) -> Vec<(usize, Vec<SensorSite>)> {
    let mut out: Vec<(usize, Vec<SensorSite>)> = Vec::new();
    for site in SensorSite::ALL {
        let (frame, _) = sensor_placement(model, site);
        match out.iter_mut().find(|(f, _)| *f == frame) {
            Some((_, sites)) => sites.push(site),
            None => out.push((frame, vec![site])),
        }
    }
    for (_, sites) in &mut out {
        sites.sort_by_key(|s| usize::from(*s == SensorSite::Chest));
    }
    out.sort_by_key(|(f, _)| *f);
    out
}

/// `world_R_frame0` for a subject facing `heading` (rad, from world x toward world y):
/// frame 0 (x left, y up, z forward) into the world (z up).
pub fn world_from_frame0(heading: f64) -> Matrix3<f64> {
    // Columns: frame-0 x (left) -> world y, y (up) -> world z, z (forward) -> world x.
    let base = Matrix3::from_columns(&[Vector3::y(), Vector3::z(), Vector3::x()]);
    *Rotation3::from_axis_angle(&Vector3::z_axis(), heading).matrix() * base
}
