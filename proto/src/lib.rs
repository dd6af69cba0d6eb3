//! Wire types shared by every ergostream process. Shared-memory payloads are
//! `#[repr(C)]` plain data with stable type names; `README.md` in this crate documents
//! every field (offset, type, unit, frame) and the service names.

use std::fmt::Debug;

use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};
use serde_big_array::BigArray;

/// Bumped on any change of a wire layout or service. 2: [`JointFrame::named`]. 3: the
/// gateway services ([`Topic::gateway_service_name`]). 4: the `scores` and `lifts`
/// topics ([`ScoreFrame`], [`LiftEvent`]) and the score quantities of [`AlertEvent`].
pub const FORMAT_VERSION: u32 = 4;

/// The oldest [`FORMAT_VERSION`] whose recorded types ([`ImuFrame`], [`TruthFrame`],
/// [`HandLoad`], [`AlertEvent`]) have this build's layout: session files written
/// with it or later are read.
pub const OLDEST_RECORD_VERSION: u32 = 1;

/// IMUs of an STT-IWS suit.
pub const N_SENSORS: usize = 16;

/// Joint variables of the paper's 38-DOF whole-body model.
pub const N_JOINT_VARIABLES: usize = 38;

/// Named load outputs of the paper model (14 joints x 3 components).
pub const N_NAMED_OUTPUTS: usize = 42;

/// Named joint angles of the paper model (one per joint variable).
pub const N_NAMED_ANGLES: usize = 38;

/// What [`JointFrame::named`] holds, in order: the paper model's angle table (rad;
/// flexion, abduction, internal rotation positive on both sides; trunk and head bent
/// and turned to the right positive).
pub const NAMED_ANGLES: [&str; N_NAMED_ANGLES] = [
    "l5s1_flexion",
    "l5s1_lateral_flexion",
    "l5s1_axial_rotation",
    "neck_flexion",
    "neck_lateral_flexion",
    "neck_axial_rotation",
    "right_shoulder_flexion",
    "right_shoulder_abduction",
    "right_shoulder_internal_rotation",
    "left_shoulder_flexion",
    "left_shoulder_abduction",
    "left_shoulder_internal_rotation",
    "right_elbow_flexion",
    "left_elbow_flexion",
    "right_wrist_flexion",
    "right_wrist_radial_deviation",
    "right_wrist_pronation",
    "left_wrist_flexion",
    "left_wrist_radial_deviation",
    "left_wrist_pronation",
    "right_hip_flexion",
    "right_hip_abduction",
    "right_hip_internal_rotation",
    "left_hip_flexion",
    "left_hip_abduction",
    "left_hip_internal_rotation",
    "right_knee_flexion",
    "right_knee_valgus",
    "right_knee_internal_rotation",
    "left_knee_flexion",
    "left_knee_valgus",
    "left_knee_internal_rotation",
    "right_ankle_dorsiflexion",
    "right_ankle_eversion",
    "right_ankle_internal_rotation",
    "left_ankle_dorsiflexion",
    "left_ankle_eversion",
    "left_ankle_internal_rotation",
];

/// Frames of the paper model (0-48).
pub const N_FRAMES: usize = 49;

/// Joint groups the angle solver reports a residual for (one per measured segment
/// below the right foot).
pub const N_JOINT_GROUPS: usize = 14;

/// Quality bits of [`JointFrame::flags`] and [`LoadFrame::flags`].
pub mod plausible;

pub mod flags {
    /// A segment's sensor was missing: its joint angles were held.
    pub const HELD_SEGMENT: u32 = 1 << 0;
    /// The filter window holds samples bridged over a sequence gap.
    pub const GAP_BRIDGED: u32 = 1 << 1;
    /// The filters restarted recently; values are not yet settled (no alerts).
    pub const WARMING_UP: u32 = 1 << 2;
    /// A 3-DOF joint was at gimbal lock (its first angle held, the third takes the rest).
    pub const GIMBAL_LOCK: u32 = 1 << 3;
    /// The calibration in use came from an earlier source and is not yet confirmed by
    /// this source's first still N-pose.
    pub const UNVERIFIED_CALIBRATION: u32 = 1 << 4;
    /// Loads from the pelvis up (root pelvis, top-down): the base fields are the
    /// pelvis frame's (frame 10) motion in that frame, and the frames below L5/S1
    /// (pelvis and legs) carry zero loads.
    pub const PELVIS_ROOT: u32 = 1 << 5;
    /// The suit's layout has no sensor for some joints: they are held at their
    /// calibrated N-pose angles (the service logs which).
    pub const ASSUMED_JOINTS: u32 = 1 << 6;
    /// The sensors' headings relative to the pelvis sensor's are estimated from the
    /// motion and some joints have not yet moved enough to settle them: their
    /// correction is partial.
    pub const HEADINGS_SETTLING: u32 = 1 << 7;
}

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
    /// Angular velocity derived from the orientations, not measured (imported tables).
    pub const GYRO_DERIVED: u32 = 1 << 3;
    /// Free acceleration unknown, written as zero (imported tables).
    pub const NO_FREE_ACC: u32 = 1 << 4;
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

/// Filtered joint state of one subject for one IMU frame. 1 440 bytes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("ergostream.JointFrame.v2")]
pub struct JointFrame {
    /// Sequence number of the IMU frame this output was computed from.
    pub sequence: u64,
    /// Sensor time of that IMU frame, ns.
    pub timestamp_ns: u64,
    /// Sensor time the values describe (`timestamp_ns - delay_ns`), ns.
    pub estimate_time_ns: u64,
    /// The filter's algorithmic delay, ns.
    pub delay_ns: u64,
    pub subject_id: u32,
    /// [`flags`] bits.
    pub flags: u32,
    /// Joint angles, rad, model variable order (as [`TruthFrame::q`]).
    #[serde(with = "BigArray")]
    pub q: [f64; N_JOINT_VARIABLES],
    /// rad/s
    #[serde(with = "BigArray")]
    pub qd: [f64; N_JOINT_VARIABLES],
    /// rad/s^2
    #[serde(with = "BigArray")]
    pub qdd: [f64; N_JOINT_VARIABLES],
    /// Rotation the joint model could not follow, per joint group (solver order), rad,
    /// before filtering.
    pub residual_rad: [f64; N_JOINT_GROUPS],
    /// Frame-0 linear acceleration minus gravity, frame 0, m/s^2 (with
    /// [`flags::PELVIS_ROOT`]: the pelvis frame's, in that frame; as the two below).
    pub base_acc_frame0: [f64; 3],
    /// Frame-0 angular velocity, frame 0, rad/s.
    pub base_angular_vel_frame0: [f64; 3],
    /// Frame-0 angular acceleration, frame 0, rad/s^2.
    pub base_angular_acc_frame0: [f64; 3],
    /// Named joint angles, rad, [`NAMED_ANGLES`] order, signs as the model file
    /// documents: `q` gathered with signs.
    #[serde(with = "BigArray")]
    pub named: [f64; N_NAMED_ANGLES],
}

/// Joint loads of one subject for one IMU frame. 3 048 bytes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("ergostream.LoadFrame.v1")]
pub struct LoadFrame {
    pub sequence: u64,
    pub timestamp_ns: u64,
    pub estimate_time_ns: u64,
    pub delay_ns: u64,
    pub subject_id: u32,
    pub flags: u32,
    /// Mass carried in the hands that was applied, kg.
    pub hand_load_kg: f64,
    /// L5/S1 disc compression, N (single-equivalent-muscle model, 5 cm moment arm).
    pub l5s1_compression_n: f64,
    /// Named outputs (l5s1_extension, ...), N m, model order, signs as the model file
    /// documents (extension positive).
    #[serde(with = "BigArray")]
    pub named: [f64; N_NAMED_OUTPUTS],
    /// Joint torques n_i . z_i, N m, variable order.
    #[serde(with = "BigArray")]
    pub tau: [f64; N_JOINT_VARIABLES],
    /// Force on link i from its parent, frame i, N.
    #[serde(with = "BigArray")]
    pub force_frame: [[f64; 3]; N_FRAMES],
    /// Moment on link i from its parent about frame i's origin, frame i, N m.
    #[serde(with = "BigArray")]
    pub moment_frame: [[f64; 3]; N_FRAMES],
}

impl Default for JointFrame {
    fn default() -> Self {
        JointFrame {
            sequence: 0,
            timestamp_ns: 0,
            estimate_time_ns: 0,
            delay_ns: 0,
            subject_id: 0,
            flags: 0,
            q: [0.0; N_JOINT_VARIABLES],
            qd: [0.0; N_JOINT_VARIABLES],
            qdd: [0.0; N_JOINT_VARIABLES],
            residual_rad: [0.0; N_JOINT_GROUPS],
            base_acc_frame0: [0.0; 3],
            base_angular_vel_frame0: [0.0; 3],
            base_angular_acc_frame0: [0.0; 3],
            named: [0.0; N_NAMED_ANGLES],
        }
    }
}

impl Default for LoadFrame {
    fn default() -> Self {
        LoadFrame {
            sequence: 0,
            timestamp_ns: 0,
            estimate_time_ns: 0,
            delay_ns: 0,
            subject_id: 0,
            flags: 0,
            hand_load_kg: 0.0,
            l5s1_compression_n: 0.0,
            named: [0.0; N_NAMED_OUTPUTS],
            tau: [0.0; N_JOINT_VARIABLES],
            force_frame: [[0.0; 3]; N_FRAMES],
            moment_frame: [[0.0; 3]; N_FRAMES],
        }
    }
}

/// Start or end of an L5/S1 overload alert. 72 bytes.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("ergostream.AlertEvent.v1")]
pub struct AlertEvent {
    /// Sequence number of the IMU frame that raised the event.
    pub sequence: u64,
    /// Sensor time the quantity first reached the level, ns.
    pub start_ns: u64,
    /// Sensor time it first fell below the release level, ns (0 for a start).
    pub end_ns: u64,
    pub subject_id: u32,
    /// 1 start, 2 end.
    pub phase: u32,
    /// 0 extension, 1 lateral flexion, 2 twist (N m), 3 compression (N); 4 a lift's
    /// NIOSH lifting index, 5 the RULA grand score, 6 the REBA score (dimensionless).
    pub quantity: u32,
    /// 1 warning, 2 critical.
    pub severity: u32,
    /// Level crossed, N or N m.
    pub level: f64,
    /// Largest value of the episode so far.
    pub peak: f64,
    /// Time integral of the value over the episode so far, N s or N m s.
    pub impulse: f64,
    /// `end - start` for an end, s (0 for a start).
    pub duration_s: f64,
}

/// A score field [`ScoreFrame`] could not compute: a body part the suit does not
/// measure.
pub const NOT_MEASURED: u8 = 0xFF;

/// RULA (McAtamney & Corlett 1993) and REBA (Hignett & McAtamney 2000) of one subject,
/// published at the scoring rate (default 10 Hz). Every `u8` score is
/// [`NOT_MEASURED`] when its part (or a table needing it) is not measured. Sides:
/// 0 right, 1 left. 160 bytes.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("ergostream.ScoreFrame.v1")]
pub struct ScoreFrame {
    /// Sequence number of the IMU frame the scores were computed with.
    pub sequence: u64,
    /// Sensor time the scores describe, ns.
    pub estimate_time_ns: u64,
    pub subject_id: u32,
    /// [`flags`] of that output.
    pub flags: u32,
    /// RULA grand score 1–7 (the worse arm's), its action level 1–4, the side it comes
    /// from, and 1 when both arms were scored.
    pub rula: u8,
    pub rula_action_level: u8,
    pub rula_side: u8,
    pub rula_both_sides: u8,
    /// RULA part scores, right and left: upper arm 1–6, lower arm 1–3, wrist 1–4,
    /// wrist twist 1–2.
    pub rula_upper_arm: [u8; 2],
    pub rula_lower_arm: [u8; 2],
    pub rula_wrist: [u8; 2],
    pub rula_wrist_twist: [u8; 2],
    /// RULA neck 1–6, trunk 1–6, legs 1–2, muscle use 0–1, force/load 0–3.
    pub rula_neck: u8,
    pub rula_trunk: u8,
    pub rula_legs: u8,
    pub rula_muscle_use: u8,
    pub rula_force_load: u8,
    /// REBA score 1–15 (the worse arm's), its action level 0–4, the side, and 1 when
    /// both arms were scored.
    pub reba: u8,
    pub reba_action_level: u8,
    pub reba_side: u8,
    pub reba_both_sides: u8,
    /// REBA trunk 1–5, neck 1–3, legs 1–4.
    pub reba_trunk: u8,
    pub reba_neck: u8,
    pub reba_legs: u8,
    /// REBA part scores, right and left: upper arm 1–6, lower arm 1–2, wrist 1–3.
    pub reba_upper_arm: [u8; 2],
    pub reba_lower_arm: [u8; 2],
    pub reba_wrist: [u8; 2],
    /// REBA load/force 0–3, coupling 0–3, activity 0–3.
    pub reba_load_force: u8,
    pub reba_coupling: u8,
    pub reba_activity: u8,
    pub reserved: [u8; 7],
    /// The trunk's flexion against the upright, degrees (forward +).
    pub trunk_flexion_deg: f64,
    /// Time spent at RULA action levels 1–4 since the service started, s.
    pub rula_seconds_at_level: [f64; 4],
    pub rula_not_measured_s: f64,
    /// Time spent at REBA action levels 0–4 since the service started, s.
    pub reba_seconds_at_level: [f64; 5],
    pub reba_not_measured_s: f64,
}

/// One end of a lift in the revised NIOSH lifting equation (Waters et al. 1993). 88
/// bytes.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
pub struct NioshEnd {
    /// Horizontal distance of the hands from the ankles' midpoint, cm.
    pub h_cm: f64,
    /// Height of the hands above the floor, cm.
    pub v_cm: f64,
    /// Asymmetry angle, degrees (≥ 0).
    pub a_deg: f64,
    /// The multipliers (0–1).
    pub hm: f64,
    pub vm: f64,
    pub dm: f64,
    pub am: f64,
    pub fm: f64,
    pub cm: f64,
    /// Recommended weight limit, kg.
    pub rwl_kg: f64,
    /// Lifting index `load / RWL`; NaN when the RWL is 0 (beyond the equation's range).
    pub li: f64,
}

/// A lift of one subject scored by the revised NIOSH lifting equation, published when
/// the lift ends (the hand load returns to 0). 248 bytes.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("ergostream.LiftEvent.v1")]
pub struct LiftEvent {
    /// Sequence number of the IMU frame that ended the lift.
    pub sequence: u64,
    /// Sensor time of the origin (load picked up) and of the destination, ns.
    pub start_ns: u64,
    pub end_ns: u64,
    pub subject_id: u32,
    /// NIOSH flags ([`niosh_flags`]) of the origin (bits 0–15) and the destination
    /// (bits 16–31).
    pub flags: u32,
    /// 0 good, 1 fair, 2 poor.
    pub coupling: u32,
    /// 0 short (≤ 1 h), 1 moderate (≤ 2 h), 2 long (≤ 8 h).
    pub work_duration: u32,
    /// The end whose RWL is lower: 0 origin, 1 destination.
    pub governing: u32,
    pub reserved: u32,
    /// Load lifted, kg.
    pub load_kg: f64,
    /// Lifts per minute, 15-minute average.
    pub frequency_per_min: f64,
    /// Vertical travel distance, as measured, cm.
    pub travel_cm: f64,
    pub origin: NioshEnd,
    pub destination: NioshEnd,
}

/// Bits of [`LiftEvent::flags`] (per end).
pub mod niosh_flags {
    /// H below 25 cm: set to 25 (HM 1).
    pub const H_RAISED: u32 = 1 << 0;
    /// H above 63 cm: HM 0.
    pub const H_BEYOND: u32 = 1 << 1;
    /// V above 175 cm: VM 0.
    pub const V_BEYOND: u32 = 1 << 2;
    /// D below 25 cm: set to 25 (DM 1).
    pub const D_RAISED: u32 = 1 << 3;
    /// D above 175 cm: DM 0.
    pub const D_BEYOND: u32 = 1 << 4;
    /// A above 135°: AM 0.
    pub const A_BEYOND: u32 = 1 << 5;
    /// F below 0.2 lifts/min: set to 0.2.
    pub const F_RAISED: u32 = 1 << 6;
    /// F above the maximum of its Table 5 column: FM 0.
    pub const F_BEYOND: u32 = 1 << 7;
}

/// Cumulative load of one subject, published once a second. 64 bytes.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("ergostream.CumulativeLoad.v1")]
pub struct CumulativeLoad {
    /// Sensor time of the last frame counted, ns.
    pub timestamp_ns: u64,
    pub frames: u64,
    /// Episodes of extension moment above the lift level.
    pub lifts: u64,
    pub subject_id: u32,
    pub reserved: u32,
    /// Time integral of the positive L5/S1 extension moment, N m s.
    pub extension_impulse_nms: f64,
    /// Time with compression at or above the warning level, s.
    pub seconds_above_warning: f64,
    pub peak_compression_n: f64,
    pub peak_extension_nm: f64,
}

/// The mass a subject carries, from a scale, a station scanner or the simulator.
/// 24 bytes.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("ergostream.HandLoad.v1")]
pub struct HandLoad {
    /// Sensor time from which the load applies, ns (the IMU frames' clock).
    pub timestamp_ns: u64,
    pub subject_id: u32,
    pub reserved: u32,
    /// Mass held in both hands together, kg (0: none).
    pub kg: f64,
}

/// A request to the service. 16 bytes.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("ergostream.Control.v1")]
pub struct Control {
    pub timestamp_ns: u64,
    pub subject_id: u32,
    /// [`Control::CALIBRATE`]: calibrate again at the next still N-pose.
    pub command: u32,
}

impl Control {
    pub const CALIBRATE: u32 = 1;
}

/// Topics and their service names: `ergostream/<subject>/<topic>`, each with an event
/// service `ergostream/<subject>/<topic>/event` that publishers notify after each send.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Topic {
    Imu,
    Truth,
    Joints,
    Loads,
    Alerts,
    Cumulative,
    HandLoad,
    Control,
    Scores,
    Lifts,
}

impl Topic {
    pub const ALL: [Topic; 10] = [
        Topic::Imu,
        Topic::Truth,
        Topic::Joints,
        Topic::Loads,
        Topic::Alerts,
        Topic::Cumulative,
        Topic::HandLoad,
        Topic::Control,
        Topic::Scores,
        Topic::Lifts,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Topic::Imu => "imu",
            Topic::Truth => "truth",
            Topic::Joints => "joints",
            Topic::Loads => "loads",
            Topic::Alerts => "alerts",
            Topic::Cumulative => "cumulative",
            Topic::HandLoad => "hand_load",
            Topic::Control => "control",
            Topic::Scores => "scores",
            Topic::Lifts => "lifts",
        }
    }

    pub fn parse(s: &str) -> Option<Topic> {
        Topic::ALL.into_iter().find(|t| t.name() == s)
    }

    pub fn service_name(self, subject: u32) -> String {
        format!("ergostream/{subject}/{}", self.name())
    }

    pub fn event_service_name(self, subject: u32) -> String {
        format!("ergostream/{subject}/{}/event", self.name())
    }

    /// The service of a gateway (many subjects in one stream): `ergostream/gateway/
    /// <gateway>/<topic>`, whose samples are slices of this topic's type, each element
    /// naming its subject. Publishers notify `.../event` once per slice.
    pub fn gateway_service_name(self, gateway: &str) -> String {
        format!("ergostream/gateway/{gateway}/{}", self.name())
    }

    pub fn gateway_event_service_name(self, gateway: &str) -> String {
        format!("ergostream/gateway/{gateway}/{}/event", self.name())
    }
}

/// Longest gateway name, bytes.
pub const MAX_GATEWAY_NAME: usize = 64;

/// A gateway name: 1 to [`MAX_GATEWAY_NAME`] ASCII letters, digits, `-` and `_`.
pub fn is_gateway_name(name: &str) -> bool {
    (1..=MAX_GATEWAY_NAME).contains(&name.len())
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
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
        assert_eq!(size_of::<ScoreFrame>(), 160);
        assert_eq!(offset_of!(ScoreFrame, rula), 24);
        assert_eq!(offset_of!(ScoreFrame, reba), 41);
        assert_eq!(offset_of!(ScoreFrame, trunk_flexion_deg), 64);
        assert_eq!(offset_of!(ScoreFrame, reba_seconds_at_level), 112);
        assert_eq!(size_of::<NioshEnd>(), 88);
        assert_eq!(size_of::<LiftEvent>(), 248);
        assert_eq!(offset_of!(LiftEvent, load_kg), 48);
        assert_eq!(offset_of!(LiftEvent, origin), 72);
        assert_eq!(offset_of!(LiftEvent, destination), 160);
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
        assert_eq!(offset_of!(JointFrame, q), 40);
        assert_eq!(offset_of!(JointFrame, residual_rad), 952);
        assert_eq!(offset_of!(JointFrame, base_acc_frame0), 1064);
        assert_eq!(offset_of!(JointFrame, named), 1136);
        assert_eq!(size_of::<JointFrame>(), 1440);
        assert_eq!(offset_of!(LoadFrame, hand_load_kg), 40);
        assert_eq!(offset_of!(LoadFrame, named), 56);
        assert_eq!(offset_of!(LoadFrame, tau), 392);
        assert_eq!(offset_of!(LoadFrame, force_frame), 696);
        assert_eq!(offset_of!(LoadFrame, moment_frame), 1872);
        assert_eq!(size_of::<LoadFrame>(), 3048);
        assert_eq!(offset_of!(AlertEvent, level), 40);
        assert_eq!(size_of::<AlertEvent>(), 72);
        assert_eq!(size_of::<CumulativeLoad>(), 64);
        assert_eq!(size_of::<HandLoad>(), 24);
        assert_eq!(size_of::<Control>(), 16);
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

/// A message type of a topic: its topic, the subject it speaks for and, for streams,
/// its frame counter. Implementors are `#[repr(C)]` structs of
/// integers and floats without padding (proto/README.md gives every offset), so any
/// byte pattern of their size is a value.
pub trait Message: Debug + Copy + Default + ZeroCopySend + 'static {
    const TOPIC: Topic;
    fn subject(&self) -> u32;
    /// The frame counter of a stream (`None` for topics whose samples are events).
    fn sequence(&self) -> Option<u64>;
}

macro_rules! message {
    ($t:ty, $topic:expr, seq) => {
        impl Message for $t {
            const TOPIC: Topic = $topic;
            fn subject(&self) -> u32 {
                self.subject_id
            }
            fn sequence(&self) -> Option<u64> {
                Some(self.sequence)
            }
        }
    };
    ($t:ty, $topic:expr) => {
        impl Message for $t {
            const TOPIC: Topic = $topic;
            fn subject(&self) -> u32 {
                self.subject_id
            }
            fn sequence(&self) -> Option<u64> {
                None
            }
        }
    };
}

message!(ImuFrame, Topic::Imu, seq);
message!(TruthFrame, Topic::Truth, seq);
message!(JointFrame, Topic::Joints, seq);
message!(LoadFrame, Topic::Loads, seq);
// An alert's sequence is the IMU frame that raised it: not a counter of alerts.
message!(AlertEvent, Topic::Alerts);
message!(CumulativeLoad, Topic::Cumulative);
message!(HandLoad, Topic::HandLoad);
message!(Control, Topic::Control);
// Scores come every `score_period_s` and lifts once per lift: their sequence names the
// IMU frame, not a counter of theirs.
message!(ScoreFrame, Topic::Scores);
message!(LiftEvent, Topic::Lifts);
