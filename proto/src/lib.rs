//! Wire types shared by every ergostream process. Shared-memory payloads are
//! `#[repr(C)]` plain data with stable type names; `README.md` in this crate documents
//! every field (offset, type, unit, frame) and the service names.

use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};
use serde_big_array::BigArray;

/// Bumped on any change of a wire layout.
pub const FORMAT_VERSION: u32 = 1;

/// IMUs of an STT-IWS suit.
pub const N_SENSORS: usize = 16;

/// Joint variables of the paper's 38-DOF whole-body model.
pub const N_JOINT_VARIABLES: usize = 38;

/// Named load outputs of the paper model (14 joints x 3 components).
pub const N_NAMED_OUTPUTS: usize = 42;

/// Where each of the 16 sensors sits; the discriminant is its index in a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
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

    pub fn name(self) -> &'static str {
        match self {
            SensorSite::RightFoot => "right_foot",
            SensorSite::LeftFoot => "left_foot",
            SensorSite::RightLowerLeg => "right_lower_leg",
            SensorSite::LeftLowerLeg => "left_lower_leg",
            SensorSite::RightUpperLeg => "right_upper_leg",
            SensorSite::LeftUpperLeg => "left_upper_leg",
            SensorSite::Waist => "waist",
            SensorSite::T3 => "t3",
            SensorSite::RightHand => "right_hand",
            SensorSite::LeftHand => "left_hand",
            SensorSite::RightLowerArm => "right_lower_arm",
            SensorSite::LeftLowerArm => "left_lower_arm",
            SensorSite::RightUpperArm => "right_upper_arm",
            SensorSite::LeftUpperArm => "left_upper_arm",
            SensorSite::Chest => "chest",
            SensorSite::Head => "head",
        }
    }
}

/// Status bits of one [`ImuSample`].
pub mod status {
    /// The sensor's magnetometer saw a disturbance (heading less trustworthy).
    pub const MAG_DISTURBED: u32 = 1 << 0;
    /// Accelerometer saturated.
    pub const ACC_SATURATED: u32 = 1 << 1;
    /// Gyroscope saturated.
    pub const GYRO_SATURATED: u32 = 1 << 2;
}

/// One sensor's reading. 48 bytes.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("ergostream.ImuSample.v1")]
pub struct ImuSample {
    /// Unit quaternion (w, x, y, z) rotating sensor coordinates into the world frame
    /// (z up; x the heading reference).
    pub orientation_wxyz: [f32; 4],
    /// Linear acceleration with gravity removed, world frame, m/s^2.
    pub free_acc_world: [f32; 3],
    /// Angular velocity, sensor frame, rad/s.
    pub gyro_sensor: [f32; 3],
    /// [`status`] bits.
    pub status: u32,
    pub reserved: u32,
}

/// One frame of a 16-sensor suit. 792 bytes.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("ergostream.ImuFrame.v1")]
pub struct ImuFrame {
    /// Counts frames from 0 per stream; gaps are lost frames.
    pub sequence: u64,
    /// Sensor time, ns, monotonic (CLOCK_MONOTONIC of the suit's host).
    pub timestamp_ns: u64,
    pub subject_id: u32,
    /// Bit i set: `samples[i]` holds a valid reading (i = [`SensorSite`] index).
    pub valid_mask: u32,
    pub samples: [ImuSample; N_SENSORS],
}

/// What the simulator knows to be true for one frame. 1 608 bytes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("ergostream.TruthFrame.v1")]
pub struct TruthFrame {
    /// Sequence number of the IMU frame this truth belongs to.
    pub sequence: u64,
    /// Same clock as [`ImuFrame::timestamp_ns`], without jitter, ns.
    pub timestamp_ns: u64,
    pub subject_id: u32,
    pub reserved: u32,
    /// Joint angles, rad, in the model's variable order (frames 1-9, 11-19, 21-23,
    /// 25-28, 31-33, 35-38, 41-43, 45-47).
    #[serde(with = "BigArray")]
    pub q: [f64; N_JOINT_VARIABLES],
    /// rad/s
    #[serde(with = "BigArray")]
    pub qd: [f64; N_JOINT_VARIABLES],
    /// rad/s^2
    #[serde(with = "BigArray")]
    pub qdd: [f64; N_JOINT_VARIABLES],
    /// Frame-0 linear acceleration minus gravity, frame 0, m/s^2.
    pub base_acc_frame0: [f64; 3],
    /// Mass carried in the hands, kg.
    pub hand_load_kg: f64,
    /// Joint torques n_i . z_i, N m, variable order.
    #[serde(with = "BigArray")]
    pub tau: [f64; N_JOINT_VARIABLES],
    /// Named outputs of the model (l5s1_extension, ...), N m, in model order.
    #[serde(with = "BigArray")]
    pub named: [f64; N_NAMED_OUTPUTS],
}

impl Default for TruthFrame {
    fn default() -> Self {
        TruthFrame {
            sequence: 0,
            timestamp_ns: 0,
            subject_id: 0,
            reserved: 0,
            q: [0.0; N_JOINT_VARIABLES],
            qd: [0.0; N_JOINT_VARIABLES],
            qdd: [0.0; N_JOINT_VARIABLES],
            base_acc_frame0: [0.0; 3],
            hand_load_kg: 0.0,
            tau: [0.0; N_JOINT_VARIABLES],
            named: [0.0; N_NAMED_OUTPUTS],
        }
    }
}

/// Topics and their service names: `ergostream/<subject>/<topic>`, each with an event
/// service `ergostream/<subject>/<topic>/event` that publishers notify after each send.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Topic {
    Imu,
    Truth,
}

impl Topic {
    pub fn name(self) -> &'static str {
        match self {
            Topic::Imu => "imu",
            Topic::Truth => "truth",
        }
    }

    pub fn parse(s: &str) -> Option<Topic> {
        match s {
            "imu" => Some(Topic::Imu),
            "truth" => Some(Topic::Truth),
            _ => None,
        }
    }

    pub fn service_name(self, subject: u32) -> String {
        format!("ergostream/{subject}/{}", self.name())
    }

    pub fn event_service_name(self, subject: u32) -> String {
        format!("ergostream/{subject}/{}/event", self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{align_of, offset_of, size_of};

    #[test]
    fn sites_are_in_index_order() {
        for (i, s) in SensorSite::ALL.iter().enumerate() {
            assert_eq!(*s as usize, i);
        }
    }

    /// The layout proto/README.md documents.
    #[test]
    fn layouts_match_the_readme() {
        assert_eq!(size_of::<ImuSample>(), 48);
        assert_eq!(offset_of!(ImuSample, free_acc_world), 16);
        assert_eq!(offset_of!(ImuSample, gyro_sensor), 28);
        assert_eq!(offset_of!(ImuSample, status), 40);
        assert_eq!(size_of::<ImuFrame>(), 792);
        assert_eq!(align_of::<ImuFrame>(), 8);
        assert_eq!(offset_of!(ImuFrame, timestamp_ns), 8);
        assert_eq!(offset_of!(ImuFrame, subject_id), 16);
        assert_eq!(offset_of!(ImuFrame, valid_mask), 20);
        assert_eq!(offset_of!(ImuFrame, samples), 24);
        assert_eq!(offset_of!(TruthFrame, q), 24);
        assert_eq!(offset_of!(TruthFrame, qd), 328);
        assert_eq!(offset_of!(TruthFrame, qdd), 632);
        assert_eq!(offset_of!(TruthFrame, base_acc_frame0), 936);
        assert_eq!(offset_of!(TruthFrame, hand_load_kg), 960);
        assert_eq!(offset_of!(TruthFrame, tau), 968);
        assert_eq!(offset_of!(TruthFrame, named), 1272);
        assert_eq!(size_of::<TruthFrame>(), 1608);
    }

    #[test]
    fn frames_round_trip_through_bincode() {
        let mut f = ImuFrame {
            sequence: 7,
            timestamp_ns: 11,
            subject_id: 3,
            valid_mask: 0xffff,
            ..Default::default()
        };
        f.samples[4].orientation_wxyz = [1.0, 0.0, 0.0, 0.0];
        let bytes = bincode::serde::encode_to_vec(f, bincode::config::standard()).unwrap();
        let (back, _): (ImuFrame, _) =
            bincode::serde::decode_from_slice(&bytes, bincode::config::standard()).unwrap();
        assert_eq!(back, f);
    }
}
