//! A 16-sensor STT-IWS suit on the body model: each sensor rides on a segment and
//! reports what a real IMU would, from the model's exact kinematics, through a seeded
//! sensor model (mounting misalignment, orientation noise, per-sensor heading offset
//! and drift, accelerometer
//! and gyroscope noise and bias, dropouts, timestamp jitter). A smaller suit wears a
//! [`SensorLayout`]: the other sensors are left out of its frames, with the same noise
//! on the sensors it keeps.

use ergostream_proto::{ImuFrame, ImuSample, SensorSite, N_SENSORS};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::dynamics::{Data, STANDARD_GRAVITY};
use crate::model::layout::SensorLayout;
use crate::model::sensors::sensor_placement;
pub use crate::model::sensors::world_from_frame0;
use crate::model::Model;

/// A named sensor model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Noise {
    /// Exact values.
    None,
    /// [`NoiseConfig::TYPICAL`].
    Typical,
}

impl Noise {
    pub fn config(self) -> NoiseConfig {
        match self {
            Noise::None => NoiseConfig::NONE,
            Noise::Typical => NoiseConfig::TYPICAL,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Noise::None => "none",
            Noise::Typical => "typical",
        }
    }
}

/// Per-sensor heading errors on top of a [`Noise`] model (`--heading-offset-deg`,
/// `--heading-drift-deg-per-min`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HeadingErrors {
    /// Largest constant offset, deg (uniform in ±this per sensor); 0: none.
    pub offset_deg: f64,
    /// Largest drift, deg/min (uniform in ±this per sensor); `None`: the noise model's.
    pub drift_deg_per_min: Option<f64>,
}

/// Heading offsets accepted, deg.
pub const HEADING_OFFSET_RANGE_DEG: std::ops::RangeInclusive<f64> = 0.0..=180.0;
/// Heading drift rates accepted, deg/min.
pub const HEADING_DRIFT_RANGE_DEG_PER_MIN: std::ops::RangeInclusive<f64> = 0.0..=60.0;

impl HeadingErrors {
    /// `noise` with these heading errors.
    pub fn apply(self, noise: NoiseConfig) -> NoiseConfig {
        NoiseConfig {
            heading_offset_deg: self.offset_deg,
            heading_drift_deg_per_min: self.drift_deg_per_min.unwrap_or(noise.heading_drift_deg_per_min),
            ..noise
        }
    }

    /// The command-line options that give these errors (empty for none).
    pub fn options(self) -> String {
        let mut s = String::new();
        if self.offset_deg != 0.0 {
            s.push_str(&format!(" --heading-offset-deg {}", self.offset_deg));
        }
        if let Some(d) = self.drift_deg_per_min {
            s.push_str(&format!(" --heading-drift-deg-per-min {d}"));
        }
        s
    }
}

/// Sensor imperfections. All zero: exact values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseConfig {
    /// Largest mounting misalignment, deg (uniform random axis, fixed per sensor).
    pub misalignment_deg: f64,
    /// Orientation noise, deg RMS per axis.
    pub orientation_noise_deg: f64,
    /// Largest heading drift rate about world z, deg/min (fixed per sensor, uniform in
    /// ±this).
    pub heading_drift_deg_per_min: f64,
    /// Largest constant heading offset about world z, deg (fixed per sensor, uniform in
    /// ±this): each sensor's fusion keeps its own heading (its own magnetometer, or
    /// none), so the sensors' world frames differ by a turn about the vertical.
    pub heading_offset_deg: f64,
    /// m/s^2 RMS per axis, and the largest constant bias.
    pub acc_noise: f64,
    pub acc_bias: f64,
    /// rad/s RMS per axis, and the largest constant bias.
    pub gyro_noise: f64,
    pub gyro_bias: f64,
    /// Probability that one sensor's sample is missing from a frame.
    pub sample_dropout: f64,
    /// Probability that a whole frame is lost (a sequence gap).
    pub frame_dropout: f64,
    /// Timestamp jitter, ns RMS.
    pub jitter_ns: f64,
}

impl NoiseConfig {
    pub const NONE: NoiseConfig = NoiseConfig {
        misalignment_deg: 0.0,
        orientation_noise_deg: 0.0,
        heading_drift_deg_per_min: 0.0,
        heading_offset_deg: 0.0,
        acc_noise: 0.0,
        acc_bias: 0.0,
        gyro_noise: 0.0,
        gyro_bias: 0.0,
        sample_dropout: 0.0,
        frame_dropout: 0.0,
        jitter_ns: 0.0,
    };

    /// Figures of a consumer-grade wearable IMU with on-board orientation fusion.
    pub const TYPICAL: NoiseConfig = NoiseConfig {
        misalignment_deg: 10.0,
        orientation_noise_deg: 0.5,
        heading_drift_deg_per_min: 1.0,
        heading_offset_deg: 0.0,
        acc_noise: 0.05,
        acc_bias: 0.05,
        gyro_noise: 0.01,
        gyro_bias: 0.005,
        sample_dropout: 0.001,
        frame_dropout: 0.0005,
        jitter_ns: 200_000.0,
    };
}

#[derive(Debug, Clone)]
struct Mount {
    frame: usize,
    position: Vector3<f64>,
    /// `frame_R_sensor`
    rotation: Matrix3<f64>,
    acc_bias: Vector3<f64>,
    gyro_bias: Vector3<f64>,
    /// rad/s about world z
    heading_drift: f64,
    /// rad about world z
    heading_offset: f64,
}

/// Seed of the heading offsets' random stream, mixed into the suit's seed.
const HEADING_OFFSET_STREAM: u64 = 0x4845_4144_494e_4753;

fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
    let u2: f64 = rng.gen();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

fn random_vector(rng: &mut ChaCha8Rng, max: f64) -> Vector3<f64> {
    Vector3::new(
        rng.gen_range(-1.0..=1.0),
        rng.gen_range(-1.0..=1.0),
        rng.gen_range(-1.0..=1.0),
    ) * max
}

/// The suit worn by one subject.
pub struct Suit {
    mounts: Vec<Mount>,
    noise: NoiseConfig,
    rng: ChaCha8Rng,
    /// `world_R_frame0`
    pub world_from_frame0: Matrix3<f64>,
    /// Sensor time of the first frame, ns: heading drift starts from zero there (each
    /// sensor's constant offset on top).
    start_ns: Option<u64>,
    /// The sensors worn (the others never report).
    layout: SensorLayout,
}

impl Suit {
    pub fn new(model: &Model, noise: NoiseConfig, seed: u64, heading: f64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        // A stream of its own, so a suit without offsets draws what it always drew.
        let mut offsets = ChaCha8Rng::seed_from_u64(seed ^ HEADING_OFFSET_STREAM);
        let mounts = SensorSite::ALL
            .iter()
            .map(|&site| {
                let (frame, position) = sensor_placement(model, site);
                let axis = random_vector(&mut rng, 1.0);
                let angle = rng.gen_range(0.0..=noise.misalignment_deg.to_radians());
                let rotation = if axis.norm() > 1e-9 {
                    *Rotation3::new(axis.normalize() * angle).matrix()
                } else {
                    Matrix3::identity()
                };
                Mount {
                    frame,
                    position,
                    rotation,
                    acc_bias: random_vector(&mut rng, noise.acc_bias),
                    gyro_bias: random_vector(&mut rng, noise.gyro_bias),
                    heading_drift: rng.gen_range(-1.0..=1.0) * noise.heading_drift_deg_per_min.to_radians()
                        / 60.0,
                    heading_offset: offsets.gen_range(-1.0..=1.0) * noise.heading_offset_deg.to_radians(),
                }
            })
            .collect();
        Suit {
            mounts,
            noise,
            rng,
            world_from_frame0: world_from_frame0(heading),
            start_ns: None,
            layout: SensorLayout::FULL,
        }
    }

    /// The suit with only the sensors of `layout`.
    pub fn with_layout(mut self, layout: SensorLayout) -> Self {
        self.layout = layout;
        self
    }

    /// Heading error of each sensor's world frame at `t_s` seconds after the suit's first
    /// frame, rad about world z (offset plus drift).
    pub fn heading_error(&self, site: SensorSite, t_s: f64) -> f64 {
        let m = &self.mounts[site as usize];
        m.heading_offset + m.heading_drift * t_s
    }

    /// `frame_R_sensor` of each sensor (the misalignment a calibration must find).
    pub fn mounting(&self, site: SensorSite) -> (usize, Matrix3<f64>) {
        let m = &self.mounts[site as usize];
        (m.frame, m.rotation)
    }

    /// World positions of the sensors (model world rotated into the suit's world), m,
    /// after `forward_kinematics`.
    pub fn sensor_positions_world(&self, data: &Data) -> Vec<Vector3<f64>> {
        self.mounts
            .iter()
            .map(|m| self.world_from_frame0 * data.world_from_frame[m.frame].transform_point(&m.position))
            .collect()
    }

    /// One frame from the kinematics in `data` (after `rnea` and `forward_kinematics`
    /// with frame 0 at the world origin of the model). `None`: the frame was lost.
    pub fn measure(&mut self, data: &Data, sequence: u64, t_ns: u64, subject_id: u32) -> Option<ImuFrame> {
        let n = self.noise;
        if n.frame_dropout > 0.0 && self.rng.gen_bool(n.frame_dropout.min(1.0)) {
            return None;
        }
        let t_s = t_ns.saturating_sub(*self.start_ns.get_or_insert(t_ns)) as f64 * 1e-9;
        let g_world = Vector3::new(0.0, 0.0, -STANDARD_GRAVITY);
        let mut frame = ImuFrame {
            sequence,
            subject_id,
            ..Default::default()
        };
        let jitter = if n.jitter_ns > 0.0 {
            gaussian(&mut self.rng) * n.jitter_ns
        } else {
            0.0
        };
        frame.timestamp_ns = (t_ns as f64 + jitter).max(0.0) as u64;
        for (i, m) in self.mounts.iter().enumerate() {
            if n.sample_dropout > 0.0 && self.rng.gen_bool(n.sample_dropout.min(1.0)) {
                continue;
            }
            let pose = &data.world_from_frame[m.frame];
            let w = data.omega[m.frame];
            let r = m.position;
            // a - g at the sensor point, in the segment frame.
            let specific = data.acc[m.frame] + data.omega_dot[m.frame].cross(&r) + w.cross(&w.cross(&r));
            let world_from_segment = self.world_from_frame0 * pose.rotation;
            let drift =
                Rotation3::from_axis_angle(&Vector3::z_axis(), m.heading_offset + m.heading_drift * t_s);
            let mut world_from_sensor = *drift.matrix() * world_from_segment * m.rotation;
            if n.orientation_noise_deg > 0.0 {
                let e = Vector3::new(
                    gaussian(&mut self.rng),
                    gaussian(&mut self.rng),
                    gaussian(&mut self.rng),
                ) * n.orientation_noise_deg.to_radians();
                world_from_sensor *= *Rotation3::new(e).matrix();
            }
            // The suit's own fusion rotates the specific force with its drifting heading.
            let mut free = drift * (world_from_segment * specific) + g_world + m.acc_bias;
            let mut gyro = m.rotation.transpose() * w + m.gyro_bias;
            for k in 0..3 {
                free[k] += gaussian(&mut self.rng) * n.acc_noise;
                gyro[k] += gaussian(&mut self.rng) * n.gyro_noise;
            }
            let q =
                UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(world_from_sensor));
            frame.samples[i] = ImuSample {
                orientation_wxyz: [q.w as f32, q.i as f32, q.j as f32, q.k as f32],
                free_acc_world: [free.x as f32, free.y as f32, free.z as f32],
                gyro_sensor: [gyro.x as f32, gyro.y as f32, gyro.z as f32],
                status: 0,
                reserved: 0,
            };
            frame.valid_mask |= 1 << i;
        }
        // Sensors not worn: their noise drawn all the same, so the worn ones see the
        // full suit's.
        for (i, sample) in frame.samples.iter_mut().enumerate() {
            if !self.layout.contains(SensorSite::ALL[i]) {
                *sample = ImuSample::default();
            }
        }
        frame.valid_mask &= self.layout.mask();
        const { assert!(N_SENSORS <= 32) };
        Some(frame)
    }
}
