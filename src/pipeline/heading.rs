//! Per-sensor headings: every sensor's fusion keeps its own heading (its own
//! magnetometer, or none), so each reports in a world frame of its own, turned about
//! the vertical by `δ_i` from the others, and the turns drift apart. An N-pose
//! calibration cannot see them (README, "Per-sensor headings"); this stage estimates
//! each sensor's heading relative to the pelvis (waist) sensor's from the motion and
//! turns every sensor's orientation and free acceleration into the pelvis sensor's
//! world before the kinematics.
//!
//! The method is the joint-centre constraint of inertial body tracking (Seel, Raisch &
//! Schauer 2014, Sensors 14(4) 6891–6909; used for heading by Kok, Hol & Schön
//! 2014, IFAC Proc. 47(3) 79–85, and Weygers et al. 2020, IEEE Sensors J. 20(14)
//! 7969–7979): two segments joined at a point accelerate alike there, so the
//! acceleration of the joint centre computed from each side's sensor,
//! `a_j = a_s + R (ω̇ × r + ω × (ω × r))` (`a_s` free acceleration in the sensor's world,
//! `R` its orientation, `ω` its gyroscope, `r` the sensor-to-centre lever arm in the
//! sensor frame), must be the same vector; seen in two world frames it differs by the
//! turn `δ_child − δ_parent` about the vertical. Its least-squares value over the motion
//! is the angle of `Σ p × c, Σ p · c` over the horizontal parts `p`, `c` of the two
//! sides' accelerations (the 2-D Procrustes angle). It applies to every joint (the
//! 3-DOF L5/S1, hips and shoulders as well as the knee and elbow hinges), needs no
//! magnetometer and no particular movement, only horizontal acceleration: walking,
//! lifting, reaching. Two sensors on one segment (T3 and chest) share every point.
//!
//! Each side's joint-centre acceleration is band-passed ([`HIGHPASS_HZ`] to
//! [`LOWPASS_HZ`]): the low-pass keeps the movement's band, above which the
//! differentiated gyroscope noise dominates; the high-pass takes off the
//! accelerometers' biases, which two still sensors would otherwise align with
//! confidence. Each joint's sums are kept twice: forgetting old motion as new motion
//! comes ([`FORGET_S2`]; not in time, so a pause keeps what was learnt), the headings
//! now, which follow a drift; and from the calibration on until settled, the headings
//! the still N-pose was seen with, by which the calibration is turned
//! ([`Calibration::turned`]). A joint's estimate counts in proportion to the power its
//! fit aligns until that reaches [`SETTLED_S2`] (noise alone aligns little: its sums
//! grow with the square root of time): a joint that has not moved keeps the reported
//! headings, which cannot harm while its segments stay in their N-pose orientation.
//! While a segment tilted from its N-pose has a joint not yet settled, the outputs
//! carry [`flags::HEADINGS_SETTLING`].
//!
//! Sensors joined to the pelvis only through a segment without a sensor (a layout's
//! gaps) have no common point with a measured segment: their headings are kept as
//! reported.

use ergostream_proto::{flags, status, ImuFrame, SensorSite, N_SENSORS};
use nalgebra::{Matrix3, Vector3};

use super::angles::AnglePlan;
use super::calibrate::{neutral_orientations, sample_rotation, Calibration};
use crate::dynamics::{forward_kinematics, Data, Pose};
use crate::model::layout::SensorLayout;
use crate::model::sensors::{frame_sensors, sensor_placement};
use crate::model::Model;

/// How the sensors' headings are taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum HeadingMode {
    /// As reported: one world frame for every sensor (a suit whose fusion aligns its
    /// sensors, or a simulator).
    Shared,
    /// Each sensor's heading relative to the pelvis sensor's estimated from the motion,
    /// continuously, and removed.
    Motion,
}

/// The default: estimated from the motion. Real suits' sensors disagree by several
/// degrees; with one shared heading the estimate stays near zero.
pub const DEFAULT_HEADING_MODE: HeadingMode = HeadingMode::Motion;

impl HeadingMode {
    pub const ALL: [HeadingMode; 2] = [HeadingMode::Shared, HeadingMode::Motion];

    /// `shared` or `motion`, as the command line and the configuration spell it.
    pub const fn name(self) -> &'static str {
        match self {
            HeadingMode::Shared => "shared",
            HeadingMode::Motion => "motion",
        }
    }

    pub fn from_name(name: &str) -> Option<HeadingMode> {
        HeadingMode::ALL.into_iter().find(|m| m.name() == name)
    }
}

/// Cut-off of the low-pass on each side's joint-centre acceleration, Hz: the
/// movement's band, above which the gyroscope's differentiated noise dominates.
pub const LOWPASS_HZ: f64 = 3.0;
/// Cut-off of the high-pass on the same, Hz: takes off the accelerometers' biases and
/// the gravity that tilt errors leak into the horizontal, which a still segment's two
/// sensors would otherwise align confidently.
pub const HIGHPASS_HZ: f64 = 0.1;

/// Aligned power ((m/s²)² s, see `Sums::aligned`) with which a joint's estimate counts
/// in full (below, weighted in proportion), the calibration's headings are fixed and
/// the joint counts as settled: one or two lifts (chosen with `evaluate`, README,
/// "Per-sensor headings").
pub const SETTLED_S2: f64 = 1.0;
/// Excitation `∫ |p| |c| dt` ((m/s²)² s) over which the current headings forget old
/// motion (by `1/e`): at L5/S1 one or two squats, or about eight stoops.
pub const FORGET_S2: f64 = 5.0;
/// Tilt from the N-pose (rad, 20°) above which a segment with an unsettled heading
/// flags the output.
pub const TILT_RAD: f64 = 20.0 * std::f64::consts::PI / 180.0;
/// Observations the band-pass runs before the fit reads it; its slow mean starts as
/// their average.
const WARM_UP_OBSERVATIONS: u32 = 12;
/// Every this many frames the joints are observed (25 Hz at 100 Hz: the band below
/// [`LOWPASS_HZ`] is what the fit reads, and the rates differenced over four frames
/// carry a quarter of the noise of one).
pub const OBSERVE_EVERY: u64 = 4;
/// Frames over which a sensor's rate is still differenced.
const MAX_RATE_GAP: u64 = 3 * OBSERVE_EVERY;
/// Observations in a row without both sides of a joint over which its band-pass is
/// held; more restart it.
const MAX_HELD_GAP: u32 = 3;
/// Frames between updates of the headings and the turned calibration.
const UPDATE_EVERY: u32 = 10;

/// Running sums of one joint's fit, each `∫ … dt` over the horizontal parts `p`, `c`
/// of the two sides' joint-centre accelerations, (m/s²)² s.
#[derive(Debug, Clone, Copy, Default)]
struct Sums {
    /// `∫ p × c`, `∫ p · c`.
    cross: f64,
    dot: f64,
}

impl Sums {
    /// `self · decay + other`.
    fn decayed_plus(&self, decay: f64, other: &Sums) -> Sums {
        Sums {
            cross: self.cross * decay + other.cross,
            dot: self.dot * decay + other.dot,
        }
    }

    /// The power the fit aligns, `∫ p · R c` for the best turn `R`: it grows with the
    /// time of motion, and only with its square root for noise alone.
    fn aligned(&self) -> f64 {
        self.cross.hypot(self.dot)
    }

    /// The least-squares turn from the parent's world to the child's, rad, weighted
    /// toward zero until [`SETTLED_S2`] is aligned.
    fn angle(&self) -> f64 {
        let aligned = self.aligned();
        if aligned <= 0.0 {
            return 0.0;
        }
        self.cross.atan2(self.dot) * (aligned / SETTLED_S2).min(1.0)
    }

    fn settled(&self) -> bool {
        self.aligned() >= SETTLED_S2
    }
}

/// Two sensors with a common point: a joint centre, or any point of one segment.
#[derive(Debug, Clone)]
struct Edge {
    parent: usize,
    child: usize,
    /// Sensor to the common point in each sensor's segment frame, m.
    parent_arm_in_segment: Vector3<f64>,
    child_arm_in_segment: Vector3<f64>,
    /// The same in each sensor's frame (through the calibration's mountings), m.
    parent_arm: Vector3<f64>,
    child_arm: Vector3<f64>,
    /// Band-pass state of the acceleration of the common point from each side, in
    /// that sensor's world, m/s^2: the low-pass and, below it, the slow mean the
    /// high-pass takes off (during the warm-up, the sums of the raw values it starts
    /// from).
    acc: [Vector3<f64>; 4],
    /// Frames since the band-pass (re)started; the fit takes its output from
    /// [`WARM_UP_OBSERVATIONS`] on.
    warm: u32,
    /// Observations in a row without both sides; more than [`MAX_HELD_GAP`] restart
    /// the band-pass.
    missing: u32,
    now: Sums,
    since_calibration: Sums,
    /// `since_calibration` has settled: no longer added to.
    fixed: bool,
}

/// The heading stage of one subject; allocated once, allocates nothing per frame.
pub struct HeadingStage {
    mode: HeadingMode,
    /// The layout the joints were found for.
    layout: Option<SensorLayout>,
    edges: Vec<Edge>,
    neutral: [Matrix3<f64>; N_SENSORS],
    /// Bias-corrected gyroscope of the previous frame, sensor frame, rad/s, and which
    /// sensors it holds.
    last_omega: [Vector3<f64>; N_SENSORS],
    /// The frame count when each sensor's `last_omega` was taken (0: never).
    omega_tick: [u64; N_SENSORS],
    /// Frames processed.
    tick: u64,
    /// The frame half an observation interval back, and its `tick`.
    middle: ImuFrame,
    middle_tick: u64,
    period_s: f64,
    lowpass: f64,
    highpass: f64,
    /// Each sensor's heading relative to the pelvis sensor's now, rad about world z.
    pub now_rad: [f64; N_SENSORS],
    /// The same when the calibration's still N-pose was seen.
    pub at_calibration_rad: [f64; N_SENSORS],
    /// `cos`, `sin` of half of `now_rad` and of `now_rad` per sensor: the turn `Rz(-now_rad)`
    /// that takes its frames into the pelvis sensor's world.
    turn_now: [[f64; 4]; N_SENSORS],
    /// The sensors whose headings are estimated (joined to the pelvis through
    /// measured segments).
    pub estimated: SensorLayout,
    /// World up in each sensor's frame in the calibration's still N-pose.
    up_at_calibration: [Vector3<f64>; N_SENSORS],
    /// A tilted segment's heading is not yet settled (in the last frame).
    settling: bool,
    frames: u32,
    /// The calibration turned by `at_calibration_rad`, and the frame turned by
    /// `now_rad`.
    turned: Option<Calibration>,
    frame: ImuFrame,
}

impl HeadingStage {
    /// The stage for a suit of `layout` at `rate_hz`.
    pub fn new(model: &Model, mode: HeadingMode, layout: SensorLayout, rate_hz: f64) -> Self {
        let period_s = 1.0 / rate_hz;
        let interval_s = OBSERVE_EVERY as f64 * period_s;
        let mut stage = HeadingStage {
            mode,
            layout: None,
            edges: Vec::new(),
            neutral: neutral_orientations(model),
            last_omega: [Vector3::zeros(); N_SENSORS],
            omega_tick: [0; N_SENSORS],
            tick: 0,
            middle: ImuFrame::default(),
            middle_tick: 0,
            period_s,
            lowpass: 1.0 - (-std::f64::consts::TAU * LOWPASS_HZ * interval_s).exp(),
            highpass: 1.0 - (-std::f64::consts::TAU * HIGHPASS_HZ * interval_s).exp(),
            now_rad: [0.0; N_SENSORS],
            at_calibration_rad: [0.0; N_SENSORS],
            turn_now: [[1.0, 0.0, 1.0, 0.0]; N_SENSORS],

            estimated: SensorLayout::from_mask(0),
            up_at_calibration: [Vector3::z(); N_SENSORS],
            settling: false,
            frames: 0,
            turned: None,
            frame: ImuFrame::default(),
        };
        stage.set_layout(model, layout);
        stage
    }

    pub fn mode(&self) -> HeadingMode {
        self.mode
    }

    /// The joints of `layout` whose two sides are measured (allocates; at a
    /// calibration, not per frame). A new layout's estimates start again.
    pub fn set_layout(&mut self, model: &Model, layout: SensorLayout) {
        if self.layout == Some(layout) {
            return;
        }
        self.layout = Some(layout);
        self.edges = if self.mode == HeadingMode::Motion {
            edges(model, layout)
        } else {
            Vec::new()
        };
        let mut estimated = SensorLayout::of(&[SensorSite::Waist]).expect("one site").mask() & layout.mask();
        for e in &self.edges {
            estimated |= 1 << e.child;
        }
        self.estimated = SensorLayout::from_mask(estimated);
        self.now_rad = [0.0; N_SENSORS];
        self.turn_now = [[1.0, 0.0, 1.0, 0.0]; N_SENSORS];
        self.at_calibration_rad = [0.0; N_SENSORS];
        self.settling = false;
        self.turned = None;
    }

    /// Each joint's aligned power so far ((m/s²)² s; settled from [`SETTLED_S2`]), by
    /// its child sensor.
    pub fn excitation(&self) -> impl Iterator<Item = (SensorSite, f64)> + '_ {
        self.edges
            .iter()
            .map(|e| (SensorSite::ALL[e.child], e.now.aligned()))
    }

    /// A new calibration (from a still window ending now): its headings are the current
    /// estimates, refined from here on until settled.
    pub fn calibrated(&mut self, calibration: &Calibration) {
        for e in &mut self.edges {
            e.since_calibration = e.now;
            e.fixed = e.now.settled();
        }
        let world_from_frame0 = crate::model::sensors::world_from_frame0(calibration.heading_rad);
        self.up_at_calibration = std::array::from_fn(|i| {
            (world_from_frame0 * self.neutral[i] * calibration.mount[i]).transpose() * Vector3::z()
        });
        self.at_calibration_rad = self.now_rad;
        self.turn(calibration);
    }

    /// Turns `calibration` by the headings at calibration; the lever arms follow its
    /// mountings.
    fn turn(&mut self, calibration: &Calibration) {
        let turned = calibration.turned(&self.neutral, &self.turns());
        for e in &mut self.edges {
            e.parent_arm = turned.mount[e.parent].transpose() * e.parent_arm_in_segment;
            e.child_arm = turned.mount[e.child].transpose() * e.child_arm_in_segment;
        }
        self.turned = Some(turned);
    }

    /// Turns about z that take each sensor's world into the pelvis sensor's, rad.
    fn turns(&self) -> [f64; N_SENSORS] {
        self.at_calibration_rad.map(|a| -a)
    }

    /// Feeds one checked frame under `calibration` (the calibrator's, as reported);
    /// returns the frame and the calibration the kinematics use: as given with
    /// [`HeadingMode::Shared`], else turned into the pelvis sensor's world.
    pub fn process<'a>(
        &'a mut self,
        frame: &'a ImuFrame,
        calibration: &'a Calibration,
    ) -> (&'a ImuFrame, &'a Calibration) {
        if self.mode == HeadingMode::Shared || self.edges.is_empty() {
            return (frame, calibration);
        }
        if self.turned.is_none() {
            self.calibrated(calibration);
        }
        self.tick += 1;
        if self.tick % OBSERVE_EVERY == OBSERVE_EVERY / 2 {
            self.middle = *frame;
            self.middle_tick = self.tick;
        }
        if self.tick.is_multiple_of(OBSERVE_EVERY) {
            self.observe(frame, calibration);
        }
        self.frames += 1;
        if self.frames >= UPDATE_EVERY {
            self.frames = 0;
            self.update(calibration);
        }
        self.frame = *frame;
        let valid = frame.valid_mask;
        for (i, sample) in self.frame.samples.iter_mut().enumerate() {
            if valid & (1 << i) == 0 || self.now_rad[i] == 0.0 {
                continue;
            }
            // Rz(-a) ⊗ q with Rz(-a) = (cos a/2, 0, 0, -sin a/2), and Rz(-a) v.
            let [half_cos, half_sin, cos, sin] = self.turn_now[i];
            let [w, x, y, z] = sample.orientation_wxyz.map(f64::from);
            sample.orientation_wxyz = [
                (half_cos * w + half_sin * z) as f32,
                (half_cos * x + half_sin * y) as f32,
                (half_cos * y - half_sin * x) as f32,
                (half_cos * z - half_sin * w) as f32,
            ];
            let [ax, ay, az] = sample.free_acc_world.map(f64::from);
            sample.free_acc_world = [
                (cos * ax + sin * ay) as f32,
                (cos * ay - sin * ax) as f32,
                az as f32,
            ];
        }
        let turned = self.turned.as_ref().unwrap_or(calibration);
        (&self.frame, turned)
    }

    /// [`flags::HEADINGS_SETTLING`] when, in the last frame, a segment tilted more than
    /// [`TILT_RAD`] from its N-pose hung from a joint not yet settled, else 0.
    pub fn flags(&self) -> u32 {
        if self.settling {
            flags::HEADINGS_SETTLING
        } else {
            0
        }
    }

    /// Adds one frame to every joint both of whose sensors report measured rates and
    /// free accelerations in it and the last frame.
    fn observe(&mut self, frame: &ImuFrame, calibration: &Calibration) {
        let unusable = status::GYRO_DERIVED | status::NO_FREE_ACC;
        let mut usable = 0u32;
        let mut omega = [Vector3::zeros(); N_SENSORS];
        let mut omega_dot = [Vector3::zeros(); N_SENSORS];
        let mut world_from_sensor = [Matrix3::identity(); N_SENSORS];
        let needed = self.estimated.mask();
        // The rates differenced from the last observation to this one are the middle
        // frame's rates of change: its samples give the rest.
        let middle = &self.middle;
        let middle_valid = if self.middle_tick + OBSERVE_EVERY / 2 == self.tick {
            middle.valid_mask
        } else {
            0
        };
        for (i, s) in frame.samples.iter().enumerate() {
            if needed & frame.valid_mask & (1 << i) == 0 || s.status & unusable != 0 {
                continue;
            }
            let now = Vector3::from(s.gyro_sensor.map(f64::from)) - calibration.gyro_bias[i];
            let age = self.tick - self.omega_tick[i];
            let m = &middle.samples[i];
            if self.omega_tick[i] > 0
                && age <= MAX_RATE_GAP
                && middle_valid & (1 << i) != 0
                && m.status & unusable == 0
            {
                omega_dot[i] = (now - self.last_omega[i]) / (age as f64 * self.period_s);
                omega[i] = Vector3::from(m.gyro_sensor.map(f64::from)) - calibration.gyro_bias[i];
                world_from_sensor[i] = sample_rotation(&m.orientation_wxyz);
                usable |= 1 << i;
            }
            self.last_omega[i] = now;
            self.omega_tick[i] = self.tick;
        }
        let cos_tilt = TILT_RAD.cos();
        self.settling = false;
        for e in &mut self.edges {
            if usable & (1 << e.child) != 0 {
                let up = world_from_sensor[e.child].transpose() * Vector3::z();
                if up.dot(&self.up_at_calibration[e.child]) < cos_tilt && !e.now.settled() {
                    self.settling = true;
                }
            }
            if usable & (1 << e.parent) == 0 || usable & (1 << e.child) == 0 {
                e.missing = e.missing.saturating_add(1);
                if e.missing > MAX_HELD_GAP {
                    e.warm = 0;
                }
                continue;
            }
            e.missing = 0;
            let at_point = |i: usize, arm: &Vector3<f64>| {
                let (w, wd) = (omega[i], omega_dot[i]);
                Vector3::from(middle.samples[i].free_acc_world.map(f64::from))
                    + world_from_sensor[i] * (wd.cross(arm) + w.cross(&w.cross(arm)))
            };
            let (p, c) = (at_point(e.parent, &e.parent_arm), at_point(e.child, &e.child_arm));
            let [lp, lc, mp, mc] = &mut e.acc;
            if e.warm == 0 {
                (*lp, *lc, *mp, *mc) = (p, c, Vector3::zeros(), Vector3::zeros());
            } else {
                *lp += (p - *lp) * self.lowpass;
                *lc += (c - *lc) * self.lowpass;
            }
            e.warm = e.warm.saturating_add(1);
            match e.warm.cmp(&WARM_UP_OBSERVATIONS) {
                std::cmp::Ordering::Less => {
                    *mp += p;
                    *mc += c;
                    continue;
                }
                std::cmp::Ordering::Equal => {
                    *mp /= f64::from(WARM_UP_OBSERVATIONS - 1);
                    *mc /= f64::from(WARM_UP_OBSERVATIONS - 1);
                }
                std::cmp::Ordering::Greater => {
                    *mp += (*lp - *mp) * self.highpass;
                    *mc += (*lc - *mc) * self.highpass;
                }
            }
            let (p, c) = (*lp - *mp, *lc - *mc);
            let dt = OBSERVE_EVERY as f64 * self.period_s;
            let step = Sums {
                cross: (p.x * c.y - p.y * c.x) * dt,
                dot: (p.x * c.x + p.y * c.y) * dt,
            };
            let energy = ((p.x * p.x + p.y * p.y) * (c.x * c.x + c.y * c.y)).sqrt() * dt;
            // exp(-energy / FORGET_S2) to first order: the step is a thousandth of it.
            e.now = e.now.decayed_plus((1.0 - energy / FORGET_S2).max(0.0), &step);
            if !e.fixed {
                e.since_calibration = e.since_calibration.decayed_plus(1.0, &step);
            }
        }
    }

    /// The headings along the joints from the pelvis out; the calibration turned anew
    /// when its headings moved.
    fn update(&mut self, calibration: &Calibration) {
        let (mut now, mut at_calibration) = ([0.0; N_SENSORS], [0.0; N_SENSORS]);
        for e in &self.edges {
            now[e.child] = now[e.parent] + e.now.angle();
            at_calibration[e.child] = at_calibration[e.parent] + e.since_calibration.angle();
        }
        self.now_rad = now;
        self.turn_now = now.map(|a| {
            let ((half_sin, half_cos), (sin, cos)) = ((0.5 * a).sin_cos(), a.sin_cos());
            [half_cos, half_sin, cos, sin]
        });
        if at_calibration != self.at_calibration_rad {
            self.at_calibration_rad = at_calibration;
            self.turn(calibration);
        }
        for e in &mut self.edges {
            e.fixed |= e.since_calibration.settled();
        }
    }
}

/// The joints with a sensor on both sides, from the pelvis out (parents first), and
/// the second sensor of a segment with two.
fn edges(model: &Model, layout: SensorLayout) -> Vec<Edge> {
    let sites = frame_sensors(model);
    let measured: Vec<usize> = sites.iter().map(|(f, _)| *f).collect();
    let Ok(plan) = AnglePlan::new(model, &measured) else {
        return Vec::new();
    };
    let mut data = Data::new(model);
    forward_kinematics(model, &mut data, &vec![0.0; model.nv()], &Pose::identity());
    let primary = |frame: usize| -> Option<SensorSite> {
        sites
            .iter()
            .find(|(f, _)| *f == frame)
            .and_then(|(_, s)| s.iter().copied().find(|s| layout.contains(*s)))
    };
    // The point `p_in_world` (N-pose) from `site`'s sensor, in its segment frame.
    let arm = |site: SensorSite, p_in_world: &Vector3<f64>| {
        let (frame, sensor) = sensor_placement(model, site);
        let pose = &data.world_from_frame[frame];
        pose.rotation.transpose() * (p_in_world - pose.translation) - sensor
    };
    let edge = |parent: SensorSite, child: SensorSite, point: Vector3<f64>| Edge {
        parent: parent as usize,
        child: child as usize,
        parent_arm_in_segment: arm(parent, &point),
        child_arm_in_segment: arm(child, &point),
        parent_arm: Vector3::zeros(),
        child_arm: Vector3::zeros(),
        acc: [Vector3::zeros(); 4],
        warm: 0,
        missing: 0,
        now: Sums::default(),
        since_calibration: Sums::default(),
        fixed: false,
    };
    let groups: Vec<(usize, usize)> = plan.group_frames().collect();
    let pelvis = sensor_placement(model, SensorSite::Waist).0;
    let mut out = Vec::new();
    let mut queue = vec![pelvis];
    let mut seen = vec![pelvis];
    while let Some(frame) = queue.pop() {
        let Some(from) = primary(frame) else { continue };
        for (g, &(a, b)) in groups.iter().enumerate() {
            let next = match (a == frame, b == frame) {
                (true, false) => b,
                (false, true) => a,
                _ => continue,
            };
            if seen.contains(&next) {
                continue;
            }
            seen.push(next);
            let Some(to) = primary(next) else { continue };
            let Some(centre) = joint_centre(model, &data, &plan, g) else {
                continue;
            };
            out.push(edge(from, to, centre));
            queue.push(next);
        }
    }
    // A segment's second sensor shares every point with its first: its own position.
    for (frame, sensors) in &sites {
        let worn: Vec<SensorSite> = sensors.iter().copied().filter(|s| layout.contains(*s)).collect();
        if let [first, second, ..] = worn[..] {
            if out.iter().any(|e| e.child == first as usize) || first == SensorSite::Waist {
                let (_, p) = sensor_placement(model, second);
                let point = data.world_from_frame[*frame].transform_point(&p);
                out.push(edge(first, second, point));
            }
        }
    }
    out
}

/// The world position (N-pose, frame 0 at the origin) of joint group `g`'s centre:
/// the common origin of its variables' frames, if they have one.
fn joint_centre(model: &Model, data: &Data, plan: &AnglePlan, g: usize) -> Option<Vector3<f64>> {
    let origins: Vec<Vector3<f64>> = plan
        .group_variables(g)
        .iter()
        .filter_map(|&v| model.links.iter().position(|l| l.q_index == Some(v)))
        .map(|f| data.world_from_frame[f].translation)
        .collect();
    let first = *origins.first()?;
    origins.iter().all(|o| (o - first).norm() < 1e-9).then_some(first)
}
