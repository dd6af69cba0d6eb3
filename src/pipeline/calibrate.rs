//! Sensor-to-segment calibration from a still N-pose.
//!
//! While the subject stands still in the N-pose (all joint angles zero), each sensor's
//! measured orientation `world_from_sensor` equals `world_from_frame0 ·
//! frame0_from_f(0) · f_from_sensor`. The tilt of `world_from_frame0` is known
//! (upright, frame-0 y up); its
//! heading is not observable from one still pose, so it is taken as the circular mean
//! of the headings the sensors imply when their mounting rotations are assumed to be
//! zero. Misalignments about the vertical average out over the layout's sensors (an
//! error of `h` in the heading mixes a fraction `sin h` of the sagittal moments into
//! the lateral ones, and of each joint's flexion into its abduction). The mounting
//! rotation of each sensor then follows exactly:
//! `f_from_sensor = frame0_from_f(0)^T · world_from_frame0^T · world_from_sensor`. Gyroscope biases
//! are the mean rates over the still window.
//!
//! The sensors calibrated are the suit's layout ([`LayoutSource`]): declared (a
//! session's header, the configuration), every one of them needed in the still window,
//! or detected from the sensors that report in it.
//!
//! A calibration belongs to one suit as worn. When the frames come from a new source
//! (a restart, another publisher) the calibration in use is only provisional
//! ([`Calibrator::verify`]): the new source's first still window is compared with it
//! (see [`SourceCheck`]) and either confirms it or replaces it.

use ergostream_proto::{status, ImuFrame, SensorSite, N_SENSORS};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3, Vector4};

use crate::dynamics::{forward_kinematics, Data, Pose};
use crate::model::layout::SensorLayout;
use crate::model::sensors::{sensor_placement, world_from_frame0};
use crate::model::Model;

/// When the subject counts as standing still.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StillnessConfig {
    /// How long the N-pose must be held, s.
    pub hold_s: f64,
    /// Largest angular rate of any sensor, rad/s.
    pub max_gyro_rad_s: f64,
    /// Largest free acceleration of any sensor, m/s^2.
    pub max_free_acc_m_s2: f64,
    /// For samples whose rates were derived from their orientations
    /// (`status::GYRO_DERIVED`, imported tables), whose rate carries the orientation
    /// noise divided by the sample period: largest angle from the sensor's mean
    /// orientation so far in the window, rad.
    pub max_orientation_spread_rad: f64,
}

impl Default for StillnessConfig {
    fn default() -> Self {
        StillnessConfig {
            hold_s: 1.0,
            max_gyro_rad_s: 0.15,
            max_free_acc_m_s2: 0.6,
            max_orientation_spread_rad: 3f64.to_radians(),
        }
    }
}

/// Where the suit's sensor layout comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LayoutSource {
    /// Declared (a session's header, the configuration, `--layout`): a still window
    /// calibrates once each of its sensors reported in at least half of the window's
    /// frames; samples of other sensors are not read.
    Declared(SensorLayout),
    /// The sensors that report in at least half of the first still window's frames.
    Detect,
}

/// A still window that did not calibrate: `sensor` reported in `samples` of its
/// `frames` frames (fewer than half).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MissingSensor {
    pub sensor: SensorSite,
    pub samples: usize,
    pub frames: usize,
}

impl std::fmt::Display for MissingSensor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "sensor `{}` reported in {} of the {} frames of a still window (calibration needs it in at least half)",
            self.sensor.name(),
            self.samples,
            self.frames
        )
    }
}

/// The result: how each sensor sits on its segment.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// The sensors calibrated.
    pub layout: SensorLayout,
    /// `f_from_sensor` per sensor (index = [`SensorSite`]), f the sensor's frame
    /// (identity for sensors outside the layout).
    pub mount: [Matrix3<f64>; N_SENSORS],
    /// Gyroscope bias per sensor, sensor frame, rad/s (zero outside the layout).
    pub gyro_bias: [Vector3<f64>; N_SENSORS],
    /// Direction the subject faced, rad, from world x toward world y.
    pub heading_rad: f64,
    /// Sensor time of the last frame of the still window, ns.
    pub timestamp_ns: u64,
}

/// Watches frames for a still N-pose and calibrates from it.
#[derive(Debug, Clone)]
pub struct Calibrator {
    config: StillnessConfig,
    /// `frame0_from_f` of each sensor's frame f at zero joint angles.
    neutral: [Matrix3<f64>; N_SENSORS],
    frames_needed: usize,
    count: usize,
    quat_sum: [Vector4<f64>; N_SENSORS],
    gyro_sum: [Vector3<f64>; N_SENSORS],
    /// Samples per sensor in the window (sensors may drop out of single frames).
    samples: [usize; N_SENSORS],
    layout: LayoutSource,
    /// Sensors a detected layout must have.
    required: SensorLayout,
    /// The last still window that ended without a sensor it needs (cleared by a
    /// calibration).
    pub missing: Option<MissingSensor>,
    /// Whether a calibration is wanted (at start, on request, for a new source).
    pub armed: bool,
    /// A re-calibration was requested.
    requested: bool,
    /// The calibration in use came from an earlier source: the next still window
    /// checks it.
    verifying: bool,
}

impl Calibrator {
    /// A calibrator of the sensors of `layout`; a detected layout must hold `required`.
    pub fn new(
        model: &Model,
        config: StillnessConfig,
        rate_hz: f64,
        layout: LayoutSource,
        required: SensorLayout,
    ) -> Self {
        let neutral = neutral_orientations(model);
        Calibrator {
            config,
            neutral,
            frames_needed: ((config.hold_s * rate_hz).round() as usize).max(1),
            count: 0,
            quat_sum: [Vector4::zeros(); N_SENSORS],
            gyro_sum: [Vector3::zeros(); N_SENSORS],
            samples: [0; N_SENSORS],
            layout,
            required,
            missing: None,
            armed: true,
            requested: false,
            verifying: false,
        }
    }

    /// Calibrate again at the next still N-pose.
    pub fn request(&mut self) {
        self.requested = true;
        self.rearm();
    }

    /// The frames now come from a new source: the calibration in use is provisional
    /// until the next still window checks it (see [`Calibrator::process`]).
    pub fn verify(&mut self) {
        self.verifying = true;
        self.rearm();
    }

    /// Whether the calibration in use waits for a new source's still window to confirm
    /// it.
    pub fn unverified(&self) -> bool {
        self.verifying
    }

    fn rearm(&mut self) {
        self.armed = true;
        self.count = 0;
    }

    /// A calibration from elsewhere is in use (another recording's N-pose, the
    /// recording system's own): no still window is awaited until [`Self::request`] or
    /// [`Self::verify`].
    pub fn given(&mut self) {
        self.armed = false;
        self.count = 0;
        self.requested = false;
        self.verifying = false;
    }

    /// Frames of stillness collected so far.
    pub fn progress(&self) -> (usize, usize) {
        (self.count, self.frames_needed)
    }

    /// The sensors whose samples are read: the declared layout, or all.
    fn worn(&self) -> u32 {
        match self.layout {
            LayoutSource::Declared(l) => l.mask(),
            LayoutSource::Detect => SensorLayout::FULL.mask(),
        }
    }

    fn is_still(&self, frame: &ImuFrame) -> bool {
        let valid = frame.valid_mask & self.worn();
        valid != 0
            && frame.samples.iter().enumerate().all(|(i, s)| {
                if valid & (1 << i) == 0 {
                    return true;
                }
                let a = Vector3::from(s.free_acc_world.map(f64::from));
                let turning = if s.status & status::GYRO_DERIVED != 0 {
                    // Angle to the window's mean so far: |<q, mean>| = cos(angle / 2).
                    let q = Vector4::from(s.orientation_wxyz.map(f64::from));
                    let started = self.count > 0 && self.samples[i] > 0;
                    started && {
                        let c = q.normalize().dot(&self.quat_sum[i].normalize()).abs().min(1.0);
                        2.0 * c.acos() > self.config.max_orientation_spread_rad
                    }
                } else {
                    Vector3::from(s.gyro_sensor.map(f64::from)).norm() > self.config.max_gyro_rad_s
                };
                !turning && a.norm() <= self.config.max_free_acc_m_s2
            })
    }

    /// Feeds one checked frame; returns the calibration when an armed still window
    /// completes: every present sample still for the whole window, and each sensor of
    /// the layout present in at least half of its frames (a detected layout: the
    /// sensors that are, the required ones among them). A window that ends without a
    /// sensor it needs sets [`Self::missing`] and a new window starts.
    pub fn observe(&mut self, frame: &ImuFrame) -> Option<Calibration> {
        if !self.armed {
            return None;
        }
        if !self.is_still(frame) {
            self.count = 0;
            return None;
        }
        if self.count == 0 {
            self.samples = [0; N_SENSORS];
        }
        let valid = frame.valid_mask & self.worn();
        for (i, s) in frame.samples.iter().enumerate() {
            if valid & (1 << i) == 0 {
                continue;
            }
            let q = Vector4::from(s.orientation_wxyz.map(f64::from));
            let g = Vector3::from(s.gyro_sensor.map(f64::from));
            if self.samples[i] == 0 {
                self.quat_sum[i] = q;
                self.gyro_sum[i] = g;
            } else {
                // q and -q are the same rotation: add the one nearer the running mean.
                self.quat_sum[i] += if q.dot(&self.quat_sum[i]) < 0.0 { -q } else { q };
                self.gyro_sum[i] += g;
            }
            self.samples[i] += 1;
        }
        self.count += 1;
        if self.count < self.frames_needed {
            return None;
        }
        let frames = self.frames_needed;
        let present = SensorLayout::from_mask(
            (0..N_SENSORS)
                .filter(|&i| 2 * self.samples[i] >= frames)
                .fold(0, |m, i| m | 1 << i),
        );
        let (layout, needed) = match self.layout {
            LayoutSource::Declared(l) => (l, l),
            LayoutSource::Detect => (present, self.required),
        };
        if let Some(sensor) = needed.sites().find(|s| !present.contains(*s)) {
            // A sensor was mostly absent: start a new window.
            self.missing = Some(MissingSensor {
                sensor,
                samples: self.samples[sensor as usize],
                frames,
            });
            self.count = 0;
            return None;
        }
        self.armed = false;
        self.count = 0;
        self.missing = None;
        let world_from_sensor: [Matrix3<f64>; N_SENSORS] = std::array::from_fn(|i| {
            let m = self.quat_sum[i].normalize();
            let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(m[0], m[1], m[2], m[3]));
            *q.to_rotation_matrix().matrix()
        });
        let (heading_rad, mount) = n_pose_mounts(&self.neutral, &world_from_sensor, layout);
        Some(Calibration {
            layout,
            mount,
            gyro_bias: std::array::from_fn(|i| {
                if layout.contains(SensorSite::ALL[i]) {
                    self.gyro_sum[i] / self.samples[i] as f64
                } else {
                    Vector3::zeros()
                }
            }),
            heading_rad,
            timestamp_ns: frame.timestamp_ns,
        })
    }
}

/// `frame0_from_f` of each sensor's segment frame f at zero joint angles (index =
/// [`SensorSite`]).
pub fn neutral_orientations(model: &Model) -> [Matrix3<f64>; N_SENSORS] {
    let mut data = Data::new(model);
    forward_kinematics(model, &mut data, &vec![0.0; model.nv()], &Pose::identity());
    std::array::from_fn(|i| {
        let (frame, _) = sensor_placement(model, SensorSite::ALL[i]);
        data.world_from_frame[frame].rotation
    })
}

/// The subject's heading (rad, from world x toward world y) and each sensor's
/// `f_from_sensor` (identity outside `layout`) from the sensors' orientations
/// `world_from_sensor` in the still N-pose; `neutral` from [`neutral_orientations`].
fn n_pose_mounts(
    neutral: &[Matrix3<f64>; N_SENSORS],
    world_from_sensor: &[Matrix3<f64>; N_SENSORS],
    layout: SensorLayout,
) -> (f64, [Matrix3<f64>; N_SENSORS]) {
    let (mut sin_sum, mut cos_sum) = (0.0, 0.0);
    for site in layout.sites() {
        let i = site as usize;
        // Frame-0 z (forward) in the world, if the sensor sat exactly on its frame.
        let forward = world_from_sensor[i] * neutral[i].transpose() * Vector3::z();
        sin_sum += forward.y;
        cos_sum += forward.x;
    }
    let heading_rad = sin_sum.atan2(cos_sum);
    let world_from_frame0 = world_from_frame0(heading_rad);
    let mount = std::array::from_fn(|i| {
        if layout.contains(SensorSite::ALL[i]) {
            neutral[i].transpose() * world_from_frame0.transpose() * world_from_sensor[i]
        } else {
            Matrix3::identity()
        }
    });
    (heading_rad, mount)
}

impl Calibration {
    /// The calibration of a still N-pose in which the sensors of `layout` read
    /// `world_from_sensor` (sensor → world, z up), as [`Calibrator`] makes it from a
    /// still window, with no gyroscope biases; `neutral` from [`neutral_orientations`],
    /// `timestamp_ns` the sensor time it stands for.
    pub fn of_n_pose(
        neutral: &[Matrix3<f64>; N_SENSORS],
        world_from_sensor: &[Matrix3<f64>; N_SENSORS],
        layout: SensorLayout,
        timestamp_ns: u64,
    ) -> Calibration {
        let (heading_rad, mount) = n_pose_mounts(neutral, world_from_sensor, layout);
        Calibration {
            layout,
            mount,
            gyro_bias: [Vector3::zeros(); N_SENSORS],
            heading_rad,
            timestamp_ns,
        }
    }

    /// The calibration the same still N-pose gives when each sensor's orientation is
    /// turned by `turn_rad[i]` about world z first (`Rz(turn) world_from_sensor`): the
    /// subject's heading and the mountings follow; `neutral` from
    /// [`neutral_orientations`].
    pub fn turned(&self, neutral: &[Matrix3<f64>; N_SENSORS], turn_rad: &[f64; N_SENSORS]) -> Calibration {
        let world_from_frame0 = world_from_frame0(self.heading_rad);
        let world_from_sensor: [Matrix3<f64>; N_SENSORS] = std::array::from_fn(|i| {
            let turn = Rotation3::from_axis_angle(&Vector3::z_axis(), turn_rad[i]);
            turn.matrix() * world_from_frame0 * neutral[i] * self.mount[i]
        });
        let (heading_rad, mount) = n_pose_mounts(neutral, &world_from_sensor, self.layout);
        Calibration {
            mount,
            heading_rad,
            ..self.clone()
        }
    }
}

/// What one frame did to the calibration (see [`Calibrator::process`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CalibrationStep {
    /// No calibration yet: frames still so far, frames needed.
    Waiting(usize, usize),
    /// The first calibration, from the still window that ended with this frame; the
    /// subject faces `heading_rad` (from world x toward world y).
    First { heading_rad: f64 },
    /// The calibration in use stays.
    Kept,
    /// A requested re-calibration replaced the calibration in use.
    Recalibrated { heading_rad: f64 },
    /// A requested re-calibration found a still window that is not the N-pose (largest
    /// joint angle `max_angle_rad` under the current calibration); it keeps waiting.
    Refused { max_angle_rad: f64 },
    /// A new source's first still window checked the calibration it inherited.
    Checked(SourceCheck),
}

/// What a new source's still window said about the calibration it inherited.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SourceCheck {
    pub decision: SourceDecision,
    /// Largest joint angle under the inherited calibration at the window's end, rad.
    pub max_angle_rad: f64,
    /// Largest angle between a sensor's inherited mounting rotation and the one the
    /// window gives, rad, and that sensor.
    pub max_mount_change_rad: f64,
    pub sensor: SensorSite,
}

/// The rule of [`SourceCheck`], in this order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SourceDecision {
    /// Joint angles above [`RECALIBRATION_MAX_ANGLE_RAD`]: the window is not the
    /// N-pose, so it can neither confirm nor replace; the check waits for the next one.
    NotNPose,
    /// Every mounting within [`VERIFY_MAX_MOUNT_CHANGE_RAD`]: the same suit, worn the
    /// same way. The mountings and heading stay; the gyroscope biases are the window's
    /// (they change at every power-on).
    Kept,
    /// A mounting moved further, or the window's sensors are another layout (another
    /// suit, or sensors strapped anew): the window calibrates afresh; the subject faces
    /// `heading_rad`.
    Replaced { heading_rad: f64 },
}

/// Largest joint angle (rad, under the current calibration) a still window may show to
/// be taken as the N-pose when re-calibrating.
pub const RECALIBRATION_MAX_ANGLE_RAD: f64 = 0.35;

/// Largest change of any sensor's mounting rotation (rad) with which a new source's
/// still window confirms the inherited calibration. The same suit shows the noise of a
/// one-second average (below 0.5°); another suit's sensors sit differently by several
/// degrees (up to 2 × 10° in the simulator's typical suit).
pub const VERIFY_MAX_MOUNT_CHANGE_RAD: f64 = 5.0 * std::f64::consts::PI / 180.0;

impl Calibrator {
    /// The calibration stage: feeds one checked frame and updates `current`, the
    /// calibration in use. `q` holds the joint angles (rad) of the last frame under
    /// `current`: under it an N-pose has all angles near zero, so a still window in
    /// another posture (holding a box while bent) is refused as a re-calibration.
    ///
    /// After [`Self::verify`] the next still window checks `current` instead
    /// ([`SourceCheck`]), unless a re-calibration was requested: then the window is taken
    /// as the N-pose whatever the angles under `current` (they are no reference for
    /// another source), as for the first calibration.
    pub fn process(
        &mut self,
        frame: &ImuFrame,
        q: &[f64],
        current: &mut Option<Calibration>,
    ) -> CalibrationStep {
        let Some(c) = self.observe(frame) else {
            if current.is_none() {
                let (n, need) = self.progress();
                return CalibrationStep::Waiting(n, need);
            }
            return CalibrationStep::Kept;
        };
        let heading_rad = c.heading_rad;
        let Some(inherited) = current else {
            *current = Some(c);
            (self.requested, self.verifying) = (false, false);
            return CalibrationStep::First { heading_rad };
        };
        let max_angle_rad = q.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        if self.verifying && !self.requested {
            let (max_mount_change_rad, sensor) = largest_mount_change(inherited, &c);
            let decision = if max_angle_rad > RECALIBRATION_MAX_ANGLE_RAD {
                self.rearm();
                SourceDecision::NotNPose
            } else if max_mount_change_rad <= VERIFY_MAX_MOUNT_CHANGE_RAD && c.layout == inherited.layout {
                inherited.gyro_bias = c.gyro_bias;
                self.verifying = false;
                SourceDecision::Kept
            } else {
                *current = Some(c);
                self.verifying = false;
                SourceDecision::Replaced { heading_rad }
            };
            return CalibrationStep::Checked(SourceCheck {
                decision,
                max_angle_rad,
                max_mount_change_rad,
                sensor,
            });
        }
        if !self.verifying && max_angle_rad > RECALIBRATION_MAX_ANGLE_RAD {
            self.rearm();
            return CalibrationStep::Refused { max_angle_rad };
        }
        *current = Some(c);
        (self.requested, self.verifying) = (false, false);
        CalibrationStep::Recalibrated { heading_rad }
    }
}

/// The largest angle between `a`'s and `b`'s mounting rotations of a sensor both
/// calibrated, rad, and that sensor.
fn largest_mount_change(a: &Calibration, b: &Calibration) -> (f64, SensorSite) {
    let mut largest = (0.0, SensorSite::ALL[0]);
    let both = SensorLayout::from_mask(a.layout.mask() & b.layout.mask());
    for site in both.sites() {
        let (ma, mb) = (&a.mount[site as usize], &b.mount[site as usize]);
        let change = Rotation3::from_matrix_unchecked(ma * mb.transpose());
        let angle = UnitQuaternion::from_rotation_matrix(&change).angle();
        if angle > largest.0 {
            largest = (angle, site);
        }
    }
    largest
}

/// `world_from_sensor` of a sample as a rotation matrix.
pub fn sample_rotation(wxyz: &[f32; 4]) -> Matrix3<f64> {
    let q = nalgebra::Quaternion::new(wxyz[0] as f64, wxyz[1] as f64, wxyz[2] as f64, wxyz[3] as f64);
    *Rotation3::from(UnitQuaternion::from_quaternion(q)).matrix()
}
