//! Xsens MVN's body model as its files and network stream name it: 23 segments
//! (1-based ids) and 17 sensor labels, and which of our sensor sites each stands for.
//!
//! MVN (MVN Analyze/Animate user manual, "Segment and sensor naming"; the MVNX schema
//! and the real-time network streaming protocol specification use the same names and
//! order) places its sensors on the pelvis, the sternum (labelled `T8`), the head, each
//! shoulder blade, upper arm, forearm, hand, upper leg, lower leg and foot.
//!
//! - `T8` is a sternum sensor: it is our `chest` site, on the same trunk segment as
//!   `t3`, so the trunk is measured and no joint is assumed without a T3 sensor.
//! - The two shoulder sensors (`RightShoulder`, `LeftShoulder`) sit on the scapulae.
//!   Our model has no shoulder-girdle segment (the shoulders are fixed to the upper
//!   trunk, frame 23), and a scapula turns with arm elevation, so neither sensor can
//!   stand for the trunk: they are read, checked and left out (listed as ignored).
//! - MVN's segments `L5`, `L3`, `T12`, `Neck`, `RightToe` and `LeftToe` carry no
//!   sensor and have no site of ours; `T8` (the segment) is our upper trunk.

use ergostream_proto::SensorSite;

/// MVN's segments in id order (id = index + 1), as the network stream numbers them
/// and MVNX lists them.
pub const SEGMENTS: [&str; 23] = [
    "Pelvis",
    "L5",
    "L3",
    "T12",
    "T8",
    "Neck",
    "Head",
    "RightShoulder",
    "RightUpperArm",
    "RightForeArm",
    "RightHand",
    "LeftShoulder",
    "LeftUpperArm",
    "LeftForeArm",
    "LeftHand",
    "RightUpperLeg",
    "RightLowerLeg",
    "RightFoot",
    "RightToe",
    "LeftUpperLeg",
    "LeftLowerLeg",
    "LeftFoot",
    "LeftToe",
];

/// MVN's 17 sensor labels, each named after the segment it is strapped to.
pub const SENSORS: [&str; 17] = [
    "Pelvis",
    "T8",
    "Head",
    "RightShoulder",
    "RightUpperArm",
    "RightForeArm",
    "RightHand",
    "LeftShoulder",
    "LeftUpperArm",
    "LeftForeArm",
    "LeftHand",
    "RightUpperLeg",
    "RightLowerLeg",
    "RightFoot",
    "LeftUpperLeg",
    "LeftLowerLeg",
    "LeftFoot",
];

/// The site an MVN sensor label or segment name stands for; `None` for the shoulder
/// sensors and the segments without a site (module documentation).
pub fn site_of(label: &str) -> Option<SensorSite> {
    Some(match label {
        "Pelvis" => SensorSite::Waist,
        "T8" => SensorSite::Chest,
        "Head" => SensorSite::Head,
        "RightUpperArm" => SensorSite::RightUpperArm,
        "RightForeArm" => SensorSite::RightLowerArm,
        "RightHand" => SensorSite::RightHand,
        "LeftUpperArm" => SensorSite::LeftUpperArm,
        "LeftForeArm" => SensorSite::LeftLowerArm,
        "LeftHand" => SensorSite::LeftHand,
        "RightUpperLeg" => SensorSite::RightUpperLeg,
        "RightLowerLeg" => SensorSite::RightLowerLeg,
        "RightFoot" => SensorSite::RightFoot,
        "LeftUpperLeg" => SensorSite::LeftUpperLeg,
        "LeftLowerLeg" => SensorSite::LeftLowerLeg,
        "LeftFoot" => SensorSite::LeftFoot,
        _ => return None,
    })
}

/// The site of MVN segment `id` (1-based, as the network stream numbers segments).
pub fn site_of_segment(id: i32) -> Option<SensorSite> {
    let i = usize::try_from(id).ok()?.checked_sub(1)?;
    site_of(SEGMENTS.get(i)?)
}

/// The MVN sensor label that stands for `site`, if any (`t3` has none).
pub fn label_of(site: SensorSite) -> Option<&'static str> {
    SENSORS.into_iter().find(|l| site_of(l) == Some(site))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fifteen_sensors_stand_for_fifteen_distinct_sites() {
        let sites: Vec<_> = SENSORS.iter().filter_map(|l| site_of(l)).collect();
        assert_eq!(sites.len(), 15);
        for (i, s) in sites.iter().enumerate() {
            assert!(!sites[..i].contains(s), "{s:?} twice");
        }
        assert!(!sites.contains(&SensorSite::T3));
        for s in sites {
            assert_eq!(site_of(label_of(s).unwrap()), Some(s));
        }
    }

    #[test]
    fn segment_ids_are_one_based() {
        assert_eq!(site_of_segment(1), Some(SensorSite::Waist));
        assert_eq!(site_of_segment(5), Some(SensorSite::Chest));
        assert_eq!(site_of_segment(23), None);
        assert_eq!(site_of_segment(22), Some(SensorSite::LeftFoot));
        assert_eq!(site_of_segment(0), None);
        assert_eq!(site_of_segment(24), None);
        assert_eq!(site_of_segment(-1), None);
    }
}
