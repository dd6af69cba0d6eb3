//! The per-subject pipeline: IMU frame → calibrated segment orientations → joint
//! angles and rates → filtered angles, rates and accelerations → Newton–Euler loads →
//! L5/S1 compression → threshold monitor. Everything is allocated in
//! [`SubjectPipeline::new`]; [`SubjectPipeline::process`] allocates nothing.

pub mod angles;
pub mod calibrate;
pub mod filter;
pub mod loads;
pub mod monitor;

use ergostream_proto::{flags, status, ImuFrame, SensorSite};
use nalgebra::{Matrix3, Vector3};

use crate::dynamics::{forward_kinematics, rnea, Data, Pose, RneaError, State, STANDARD_GRAVITY};
use crate::model::sensors::{frame_sensors, sensor_placement, world_from_frame0};
use crate::model::Model;
use angles::{AnglePlan, AngleSolver, PlanError};
use calibrate::{sample_rotation, Calibration, Calibrator, StillnessConfig};
use filter::{ChannelFilter, FilterError, FilterKind};
use loads::{L5S1Outputs, MissingOutput};
use monitor::{Alert, Limits, Monitor, MAX_EVENTS_PER_FRAME};

/// A named way of getting angles, rates and accelerations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterChoice {
    pub name: &'static str,
    pub kind: FilterKind,
    /// Joint rates from the gyroscopes (else by differentiating the filtered angles).
    pub rates_from_gyro: bool,
    pub about: &'static str,
}

/// The filters on offer. The default ([`DEFAULT_FILTER`]) was chosen with
/// `ergostream evaluate` (README, "Accuracy").
pub const FILTERS: [FilterChoice; 3] = [
    FilterChoice {
        name: "paper",
        kind: FilterKind::Butterworth {
            order: 6,
            cutoff_hz: 2.5,
        },
        rates_from_gyro: false,
        about:
            "the paper's 6th-order Butterworth at 2.5 Hz on the angles, rates by differences (~256 ms delay)",
    },
    FilterChoice {
        name: "butterworth-fast",
        kind: FilterKind::Butterworth {
            order: 2,
            cutoff_hz: 8.0,
        },
        rates_from_gyro: false,
        about: "2nd-order Butterworth at 8 Hz on the angles, rates by differences (~38 ms delay)",
    },
    FilterChoice {
        name: "sg-gyro",
        kind: FilterKind::SavitzkyGolay { half_window_s: 0.04 },
        rates_from_gyro: true,
        about: "Savitzky-Golay over ±40 ms (9 points at 100 Hz) on the angles and on gyroscope joint rates (40 ms delay)",
    },
];

pub const DEFAULT_FILTER: &str = "sg-gyro";

pub fn filter_choice(name: &str) -> Option<FilterChoice> {
    FILTERS.iter().copied().find(|f| f.name == name)
}

/// The base boundary condition from the right-foot sensor: its acceleration minus
/// gravity `acc_at_sensor` (m/s^2), angular velocity `w` (rad/s) and acceleration `wd`
/// (rad/s^2), all in frame 0, with the sensor at `sensor_in_frame0` (m). The
/// acceleration is moved from the sensor to the frame-0 origin.
pub fn base_from_foot(
    acc_at_sensor: Vector3<f64>,
    w: Vector3<f64>,
    wd: Vector3<f64>,
    sensor_in_frame0: Vector3<f64>,
) -> crate::dynamics::BaseMotion {
    let p = sensor_in_frame0;
    crate::dynamics::BaseMotion {
        linear_acc_in_frame0: acc_at_sensor - wd.cross(&p) - w.cross(&w.cross(&p)),
        angular_vel_in_frame0: w,
        angular_acc_in_frame0: wd,
    }
}

/// How the pipeline of one subject runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PipelineConfig {
    pub filter: FilterChoice,
    /// Nominal frame rate, Hz.
    pub rate_hz: f64,
    pub stillness: StillnessConfig,
    pub limits: Limits,
    /// Gaps up to this many frames are bridged by holding the last sample; longer ones
    /// restart the filters.
    pub max_bridged_gap: u64,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        PipelineConfig {
            filter: filter_choice(DEFAULT_FILTER).expect("default filter exists"),
            rate_hz: 100.0,
            stillness: StillnessConfig::default(),
            limits: Limits::default(),
            max_bridged_gap: 10,
        }
    }
}

/// Why a pipeline cannot be set up.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error(transparent)]
    Plan(#[from] PlanError),
    #[error(transparent)]
    Filter(#[from] FilterError),
    #[error(transparent)]
    Output(#[from] MissingOutput),
    #[error("monitor limits: {0}")]
    Limits(#[from] monitor::LimitsError),
    #[error("the model has {0} joint variables; the wire format carries 38")]
    Variables(usize),
    #[error("the model has {0} named outputs; the wire format carries 42, L5/S1 extension, lateral flexion and twist first")]
    Outputs(usize),
    #[error("the suit measures {0} segments below the base; the wire format carries 14")]
    Groups(usize),
}

/// What one frame did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    /// Not yet calibrated: waiting for a still N-pose (frames still so far, needed).
    WaitingForNPose(usize, usize),
    /// Calibrated from the still window that ended with this frame.
    Calibrated { heading_rad: f64 },
    /// Joint states and loads are ready in the pipeline's fields.
    Output,
    /// Calibrated again (on request) from the window that ended with this frame; the
    /// output is ready as for [`Outcome::Output`].
    Recalibrated { heading_rad: f64 },
    /// A requested re-calibration found a still window that is not the N-pose (a joint
    /// angle, under the current calibration, of `max_angle_rad`); it keeps waiting. The
    /// output is ready as for [`Outcome::Output`].
    RecalibrationRefused { max_angle_rad: f64 },
}

/// Largest joint angle (rad, under the current calibration) a still window may show to
/// be taken as the N-pose when re-calibrating.
pub const RECALIBRATION_MAX_ANGLE_RAD: f64 = 0.35;

/// One subject's pipeline state.
pub struct SubjectPipeline {
    pub config: PipelineConfig,
    calibrator: Calibrator,
    pub calibration: Option<Calibration>,
    pub solver: AngleSolver,
    /// Measured frames and the sensors that can measure them, preferred first.
    frame_sites: Vec<(usize, [Option<SensorSite>; 2])>,
    mask: Vec<bool>,
    world_r: Vec<Matrix3<f64>>,
    world_omega: Vec<Vector3<f64>>,
    /// Unfiltered joint angles (rad) and gyroscope joint rates (rad/s).
    pub q_raw: Vec<f64>,
    pub qd_raw: Vec<f64>,
    base_raw: [f64; 6],
    angle_filter: ChannelFilter,
    rate_filter: ChannelFilter,
    base_filter: ChannelFilter,
    /// Filter outputs (value, rate, acceleration) for the angles and the joint rates.
    angle_out: [Vec<f64>; 3],
    rate_out: [Vec<f64>; 3],
    base_out: [[f64; 6]; 3],
    /// Right-foot sensor position in frame 0, m.
    foot_sensor_in_frame0: Vector3<f64>,
    /// Filtered state and its Newton–Euler results.
    pub state: State,
    pub data: Data,
    l5s1: L5S1Outputs,
    /// L5/S1 (extension, lateral flexion, twist) N m and compression N of the last output.
    pub l5s1_moments: [f64; 3],
    pub compression_n: f64,
    pub monitor: Monitor,
    alerts: [Option<Alert>; MAX_EVENTS_PER_FRAME],
    /// [`flags`] of the last output.
    pub flags: u32,
    /// Sensor time the last output describes (frame time minus the filter delay), ns.
    pub estimate_time_ns: u64,
    pub delay_ns: u64,
    last: Option<(u64, u64)>,
    frames_since_reset: u64,
    warm_frames: u64,
    filled_in_window: u64,
    /// Stop after the raw angles, rates and base signals (offline analysis filters
    /// them itself).
    raw_only: bool,
    /// Pending hand-load changes (sensor time ns, kg), applied when the estimate time
    /// reaches them.
    load_schedule: [(u64, f64); 8],
    load_pending: usize,
}

impl SubjectPipeline {
    pub fn new(model: &Model, config: PipelineConfig) -> Result<Self, PipelineError> {
        if model.nv() != ergostream_proto::N_JOINT_VARIABLES {
            return Err(PipelineError::Variables(model.nv()));
        }
        config.limits.validate()?;
        let l5s1 = L5S1Outputs::find(model)?;
        if model.outputs.len() != ergostream_proto::N_NAMED_OUTPUTS || l5s1.moments != [0, 1, 2] {
            return Err(PipelineError::Outputs(model.outputs.len()));
        }
        let sites = frame_sensors(model);
        let measured: Vec<usize> = sites.iter().map(|(f, _)| *f).collect();
        let plan = AnglePlan::new(model, &measured)?;
        if plan.n_groups() != ergostream_proto::N_JOINT_GROUPS {
            return Err(PipelineError::Groups(plan.n_groups()));
        }
        let nv = model.nv();
        let kind = config.filter.kind;
        let angle_filter = ChannelFilter::new(kind, nv, config.rate_hz)?;
        let delay_samples = angle_filter.delay_samples();
        Ok(SubjectPipeline {
            calibrator: Calibrator::new(model, config.stillness, config.rate_hz),
            calibration: None,
            solver: AngleSolver::new(model, plan),
            frame_sites: sites
                .iter()
                .map(|(f, s)| (*f, [s.first().copied(), s.get(1).copied()]))
                .collect(),
            mask: vec![false; model.n_frames()],
            world_r: vec![Matrix3::identity(); model.n_frames()],
            world_omega: vec![Vector3::zeros(); model.n_frames()],
            q_raw: vec![0.0; nv],
            qd_raw: vec![0.0; nv],
            // Until the right-foot sensor is seen: a flat foot at rest (gravity up, frame 0).
            base_raw: [0.0, STANDARD_GRAVITY, 0.0, 0.0, 0.0, 0.0],
            angle_filter,
            rate_filter: ChannelFilter::new(kind, nv, config.rate_hz)?,
            base_filter: ChannelFilter::new(kind, 6, config.rate_hz)?,
            angle_out: [vec![0.0; nv], vec![0.0; nv], vec![0.0; nv]],
            rate_out: [vec![0.0; nv], vec![0.0; nv], vec![0.0; nv]],
            base_out: [[0.0; 6]; 3],
            foot_sensor_in_frame0: {
                let (frame, p) = sensor_placement(model, SensorSite::RightFoot);
                debug_assert_eq!(frame, 0);
                p
            },
            state: State::new(model),
            data: Data::new(model),
            l5s1,
            l5s1_moments: [0.0; 3],
            compression_n: 0.0,
            monitor: Monitor::new(config.limits),
            alerts: [None; MAX_EVENTS_PER_FRAME],
            flags: 0,
            estimate_time_ns: 0,
            delay_ns: (delay_samples / config.rate_hz * 1e9).round() as u64,
            last: None,
            frames_since_reset: 0,
            warm_frames: (2.0 * delay_samples).ceil() as u64 + 1,
            filled_in_window: 0,
            raw_only: false,
            load_schedule: [(0, 0.0); 8],
            load_pending: 0,
            config,
        })
    }

    /// A pipeline that stops each frame after calibration, the raw joint angles and the
    /// raw base signals ([`Self::q_raw`], [`Self::base_raw`]): for offline analysis,
    /// which filters whole recordings and differentiates the filtered angles.
    pub fn raw_only(mut self) -> Self {
        self.raw_only = true;
        self.config.filter.rates_from_gyro = false;
        self
    }

    /// Calibrate again at the next still N-pose (the current calibration stays in use
    /// until then).
    pub fn request_calibration(&mut self) {
        self.calibrator.request();
    }

    /// Sets the carried hand load (kg) from sensor time `t_ns` on.
    pub fn set_hand_load(&mut self, t_ns: u64, kg: f64) {
        if self.load_pending == self.load_schedule.len() {
            // Full: apply the oldest at once.
            self.state.hand_load_kg = self.load_schedule[0].1;
            self.load_schedule.copy_within(1.., 0);
            self.load_pending -= 1;
        }
        self.load_schedule[self.load_pending] = (t_ns, kg);
        self.load_pending += 1;
    }

    /// The last frame's unfiltered base measurement: frame-0 acceleration minus gravity
    /// at the foot sensor (m/s^2) and angular velocity (rad/s), frame 0.
    pub fn base_raw(&self) -> [f64; 6] {
        self.base_raw
    }

    /// Right-foot sensor position in frame 0, m.
    pub fn foot_sensor_in_frame0(&self) -> Vector3<f64> {
        self.foot_sensor_in_frame0
    }

    /// Alert events raised by the last output.
    pub fn alerts(&self) -> impl Iterator<Item = &Alert> {
        self.alerts.iter().flatten()
    }

    /// The stream's source went away: active alerts end now (their end events are in
    /// [`Self::alerts`]), and the next frame starts afresh (filters restart,
    /// calibration is kept).
    pub fn source_reset(&mut self) {
        self.alerts = [None; MAX_EVENTS_PER_FRAME];
        self.interrupt_alerts();
        self.last = None;
    }

    fn interrupt_alerts(&mut self) {
        let sequence = self.last.map_or(0, |(s, _)| s);
        let mut slots = self.alerts.iter_mut().filter(|a| a.is_none());
        for alert in self.monitor.interrupt(sequence) {
            if let Some(slot) = slots.next() {
                *slot = Some(*alert);
            }
        }
    }

    fn restart_filters(&mut self) {
        self.angle_filter.reset();
        self.rate_filter.reset();
        self.base_filter.reset();
        self.frames_since_reset = 0;
        self.filled_in_window = 0;
        self.interrupt_alerts();
    }

    /// Processes one checked frame (see `ingest`).
    pub fn process(&mut self, model: &Model, frame: &ImuFrame) -> Result<Outcome, RneaError> {
        self.alerts = [None; MAX_EVENTS_PER_FRAME];
        let mut recalibrated = None;
        let mut refused = None;
        if let Some(c) = self.calibrator.push(frame) {
            let heading_rad = c.heading_rad;
            if self.calibration.is_none() {
                self.calibration = Some(c);
                self.q_raw.iter_mut().for_each(|v| *v = 0.0);
                self.qd_raw.iter_mut().for_each(|v| *v = 0.0);
                // Segments start in the calibrated N-pose: what a segment (the base
                // included) holds until its sensor is first seen.
                let n_pose = Pose {
                    rotation: world_from_frame0(heading_rad),
                    translation: Vector3::zeros(),
                };
                forward_kinematics(model, &mut self.data, &self.q_raw, &n_pose);
                for (r, p) in self.world_r.iter_mut().zip(&self.data.world_from_frame) {
                    *r = p.rotation;
                }
                self.last = None;
                return Ok(Outcome::Calibrated { heading_rad });
            }
            // Under the current calibration an N-pose has all angles near zero; a still
            // window in another posture (holding a box while bent) is refused.
            let max_angle_rad = self.q_raw.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            if max_angle_rad > RECALIBRATION_MAX_ANGLE_RAD {
                self.calibrator.request();
                refused = Some(max_angle_rad);
            } else {
                self.calibration = Some(c);
                recalibrated = Some(heading_rad);
            }
        }
        if self.calibration.is_none() {
            let (n, need) = self.calibrator.progress();
            return Ok(Outcome::WaitingForNPose(n, need));
        }
        let mut flags = 0;
        // Sequence gaps: bridge short ones by holding the last sample.
        match self.last {
            _ if self.raw_only => {}
            None => self.restart_filters(),
            Some((seq, _)) => {
                let gap = frame.sequence.saturating_sub(seq + 1);
                if gap > self.config.max_bridged_gap {
                    self.restart_filters();
                } else {
                    for _ in 0..gap {
                        self.push_filters();
                        self.filled_in_window = self.warm_frames;
                    }
                }
            }
        }
        self.last = Some((frame.sequence, frame.timestamp_ns));
        // Segment orientations and angular velocities in the (calibrated) world.
        let Some(cal) = &self.calibration else {
            return Ok(Outcome::WaitingForNPose(0, 0));
        };
        for (f, sites) in &self.frame_sites {
            let site = sites
                .iter()
                .flatten()
                .find(|s| frame.valid_mask & (1 << (**s as usize)) != 0);
            self.mask[*f] = site.is_some();
            if let Some(&s) = site {
                let i = s as usize;
                let sample = &frame.samples[i];
                let r = sample_rotation(&sample.orientation_wxyz);
                self.world_r[*f] = r * cal.mount[i].transpose();
                self.world_omega[*f] =
                    r * (Vector3::from(sample.gyro_sensor.map(f64::from)) - cal.gyro_bias[i]);
            } else {
                flags |= flags::HELD_SEGMENT;
            }
        }
        // Frame 0 unmeasured: keep its last orientation and motion.
        self.mask[0] = true;
        self.solver.solve(&self.world_r, &self.mask, &mut self.q_raw);
        if self.config.filter.rates_from_gyro {
            self.solver
                .solve_rates(&self.world_omega, &self.mask, &mut self.qd_raw);
        }
        if self.solver.gimbal_locked.iter().any(|&l| l) {
            flags |= flags::GIMBAL_LOCK;
        }
        if frame.valid_mask & (1 << SensorSite::RightFoot as usize) != 0 {
            let r0 = self.world_r[0];
            let free = Vector3::from(
                frame.samples[SensorSite::RightFoot as usize]
                    .free_acc_world
                    .map(f64::from),
            );
            let a = r0.transpose() * (free + Vector3::new(0.0, 0.0, STANDARD_GRAVITY));
            // A rate derived from orientations (imported tables) carries their noise over
            // one period; the stance foot is then taken as not turning, as its unknown
            // free acceleration is taken as zero.
            let measured = frame.samples[SensorSite::RightFoot as usize].status & status::GYRO_DERIVED == 0;
            let w = if measured {
                r0.transpose() * self.world_omega[0]
            } else {
                Vector3::zeros()
            };
            self.base_raw = [a.x, a.y, a.z, w.x, w.y, w.z];
        }
        if self.raw_only {
            self.flags = flags;
            self.estimate_time_ns = frame.timestamp_ns;
            return Ok(Outcome::Output);
        }
        self.push_filters();
        self.frames_since_reset += 1;
        self.filled_in_window = self.filled_in_window.saturating_sub(1);
        if self.frames_since_reset < self.warm_frames {
            flags |= flags::WARMING_UP;
        }
        if self.filled_in_window > 0 {
            flags |= flags::GAP_BRIDGED;
        }
        // The filtered state.
        let [v, r, a] = &self.angle_out;
        self.state.q.copy_from_slice(v);
        if self.config.filter.rates_from_gyro {
            // The rate filter ran on the gyroscope rates: its value is q', its rate q''.
            let [rv, rr, _] = &self.rate_out;
            self.state.qd.copy_from_slice(rv);
            self.state.qdd.copy_from_slice(rr);
        } else {
            self.state.qd.copy_from_slice(r);
            self.state.qdd.copy_from_slice(a);
        }
        let [bv, br, _] = &self.base_out;
        self.state.base = base_from_foot(
            Vector3::new(bv[0], bv[1], bv[2]),
            Vector3::new(bv[3], bv[4], bv[5]),
            Vector3::new(br[3], br[4], br[5]),
            self.foot_sensor_in_frame0,
        );
        self.estimate_time_ns = frame.timestamp_ns.saturating_sub(self.delay_ns);
        while self.load_pending > 0 && self.load_schedule[0].0 <= self.estimate_time_ns {
            self.state.hand_load_kg = self.load_schedule[0].1;
            self.load_schedule.copy_within(1.., 0);
            self.load_pending -= 1;
        }
        rnea(model, &mut self.data, &self.state)?;
        self.l5s1_moments = self.l5s1.moments(&self.data);
        self.compression_n = self.l5s1.compression(&self.data);
        self.flags = flags;
        if flags & flags::WARMING_UP == 0 {
            let [e, l, t] = self.l5s1_moments;
            let events = self.monitor.push(
                self.estimate_time_ns,
                frame.sequence,
                [e, l, t, self.compression_n],
            );
            for (slot, alert) in self.alerts.iter_mut().zip(events) {
                *slot = Some(*alert);
            }
        }
        Ok(match (recalibrated, refused) {
            (Some(heading_rad), _) => Outcome::Recalibrated { heading_rad },
            (_, Some(max_angle_rad)) => Outcome::RecalibrationRefused { max_angle_rad },
            _ => Outcome::Output,
        })
    }

    fn push_filters(&mut self) {
        let [v, r, a] = &mut self.angle_out;
        if self.config.filter.rates_from_gyro {
            // Rates come from the gyroscopes: only the angles' value is needed.
            self.angle_filter.push_value(&self.q_raw, v, r, a);
        } else {
            self.angle_filter.push(&self.q_raw, v, r, a);
        }
        if self.config.filter.rates_from_gyro {
            let [v, r, a] = &mut self.rate_out;
            self.rate_filter.push(&self.qd_raw, v, r, a);
        }
        let [bv, br, ba] = &mut self.base_out;
        self.base_filter.push(&self.base_raw, bv, br, ba);
    }
}
