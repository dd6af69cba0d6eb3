//! Wire types shared by every ergostream process. See `README.md` in this crate for
//! the layout contract.

/// Bumped on any change of a wire layout.
pub const FORMAT_VERSION: u32 = 1;

/// IMUs of an STT-IWS suit.
pub const N_SENSORS: usize = 16;

/// Joint variables of the paper's 38-DOF whole-body model.
pub const N_JOINT_VARIABLES: usize = 38;

/// Where each of the 16 sensors sits; the discriminant is its index in a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[repr(u8)]
pub enum SensorSite {
    RightFoot = 0,
    LeftFoot = 1,
    RightLowerLeg = 2,
    LeftLowerLeg = 3,
    RightUpperLeg = 4,
    LeftUpperLeg = 5,
    Waist = 6,
    T3 = 7,
    RightHand = 8,
    LeftHand = 9,
    RightLowerArm = 10,
    LeftLowerArm = 11,
    RightUpperArm = 12,
    LeftUpperArm = 13,
    Chest = 14,
    Head = 15,
}

impl SensorSite {
    pub const ALL: [SensorSite; N_SENSORS] = [
        SensorSite::RightFoot,
        SensorSite::LeftFoot,
        SensorSite::RightLowerLeg,
        SensorSite::LeftLowerLeg,
        SensorSite::RightUpperLeg,
        SensorSite::LeftUpperLeg,
        SensorSite::Waist,
        SensorSite::T3,
        SensorSite::RightHand,
        SensorSite::LeftHand,
        SensorSite::RightLowerArm,
        SensorSite::LeftLowerArm,
        SensorSite::RightUpperArm,
        SensorSite::LeftUpperArm,
        SensorSite::Chest,
        SensorSite::Head,
    ];
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sites_are_in_index_order() {
        for (i, s) in SensorSite::ALL.iter().enumerate() {
            assert_eq!(*s as usize, i);
        }
    }
}
