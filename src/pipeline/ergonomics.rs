//! The ergonomic scores stage: from the filtered state, the revised NIOSH lifting
//! equation per lift and the RULA and REBA posture scores at a fixed rate, with the time
//! spent at each action level, and alerts on them through the monitor's detectors and
//! [`Limits`] (levels, hysteresis, dwell).
//!
//! A *lift* is an episode with a mass in the hands (the `hand_load` topic, or a
//! recording's hand-load records): its origin is the first sample with the load, its
//! destination the last. Its hand geometry is measured at both ends by forward
//! kinematics of the joint angles, in frame 0:
//!
//! - *up*: against gravity. With the right foot as the base, the direction of the base's
//!   acceleration minus gravity (`BaseMotion::linear_acc_in_base`): the feet stand still
//!   while a load is picked up or set down, so it is gravity's. With the pelvis as the
//!   base, the same in the pelvis frame, turned into frame 0.
//! - *floor*: the lowest of the feet's ground points (right toe = frame 0, the heels =
//!   the model's ankle frames, left toe), along up.
//! - *ankles*: the midpoint of the two ankle frames' origins (the model's ankles sit at
//!   the heels, on the ground; NIOSH measures from the midpoint of the inner ankle bones,
//!   which lies above it).
//! - *hands*: the midpoint of the model's load frames (where it puts a carried mass).
//! - H: horizontal distance ankles → hands; V: hands above the floor; A: the angle, in
//!   the horizontal plane, between ankles → hands and the sagittal line of the neutral
//!   body position, taken as the mean heel-to-toe direction of the two feet.
//!
//! The frequency F is the lifts begun in the last 15 minutes over the time observed in
//! that window (at least one minute): the manual's 15-minute average once a subject has
//! been watched for 15 minutes, and no wild figure from the first lift. Coupling and
//! work duration come from the configuration ([`ErgonomicsConfig`]).
//!
//! RULA and REBA score the named angles every [`ErgonomicsConfig::score_period_s`], with
//! the trunk's flexion taken against the upright (the L5/S1 → shoulder-girdle line
//! against up, forward of the pelvis positive) rather than against the pelvis. What the
//! angles cannot tell is set as follows: shoulder raised, arm supported, shock and a
//! static posture: no (not measured by this model); weight on both feet: both feet within
//! 5 cm of the floor; lower arm across the midline or out to the side: the hand past the
//! body's midline or more than 20 cm outside its shoulder; repeated action (RULA muscle
//! use, REBA activity): F above 4 lifts/min; load: the hand load; REBA coupling from the
//! NIOSH coupling. A part whose joints the suit does not measure is not scored.
//!
//! Nothing is allocated per sample.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::base::{base_sensor, Root};
use super::monitor::{Alert, Detector, Events, Limits, Phase, Quantity, Severity};
use crate::dynamics::{forward_kinematics, Data, Pose};
use crate::model::Model;
use crate::scores::niosh::{
    self, Coupling, LiftGeometry, LiftResult, LiftTask, Precision, Units, WorkDuration,
};
use crate::scores::reba::{RebaConditions, RebaCoupling, RebaScore};
use crate::scores::rula::{RulaConditions, RulaScore};
use crate::scores::{posture_from_named, reba, rula, Spine};
use ergostream_proto::N_NAMED_ANGLES;

/// Settings of the stage (configuration key `ergonomics`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ErgonomicsConfig {
    /// Hand-to-object coupling of the loads lifted (NIOSH Table 7; REBA's coupling
    /// score follows it). Default fair.
    pub coupling: Coupling,
    /// Duration of the lifting work (NIOSH Table 5's column). Default long (up to 8 h):
    /// the lowest multipliers, the safe side when the shift is not known.
    pub work_duration: WorkDuration,
    /// RULA and REBA are scored once per this period, s. Default 0.1.
    pub score_period_s: f64,
}

impl Default for ErgonomicsConfig {
    fn default() -> Self {
        ErgonomicsConfig {
            coupling: Coupling::Fair,
            work_duration: WorkDuration::UpTo8Hours,
            score_period_s: 0.1,
        }
    }
}

impl ErgonomicsConfig {
    pub fn validate(&self) -> Result<(), String> {
        if !(self.score_period_s.is_finite() && (0.01..=60.0).contains(&self.score_period_s)) {
            return Err("score_period_s must lie in [0.01, 60] s".into());
        }
        Ok(())
    }
}

/// Hand geometry at one instant (see the module's definitions), m and degrees.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HandGeometry {
    pub h_m: f64,
    pub v_m: f64,
    pub a_deg: f64,
}

impl HandGeometry {
    fn niosh_cm(&self) -> LiftGeometry {
        LiftGeometry {
            h: self.h_m * 100.0,
            v: self.v_m * 100.0,
            a_deg: self.a_deg,
        }
    }
}

/// One lift, scored when it ends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiftScore {
    /// Sensor time of the origin and the destination, ns.
    pub start_ns: u64,
    pub end_ns: u64,
    /// Sequence number of the frame that ended it.
    pub sequence: u64,
    /// The largest hand load of the lift, kg.
    pub load_kg: f64,
    pub origin: HandGeometry,
    pub destination: HandGeometry,
    /// Lifts per minute (see the module).
    pub frequency_per_min: f64,
    pub coupling: Coupling,
    pub work_duration: WorkDuration,
    /// The equation at both ends (metric, unrounded formulas).
    pub result: LiftResult,
}

impl LiftScore {
    /// The governing end's lifting index; `None` beyond the equation's range.
    pub fn lifting_index(&self) -> Option<f64> {
        self.result.governing().li
    }
}

/// Seconds spent at each action level, from the scored samples.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TimeAtLevel {
    /// RULA action levels 1–4 (`[level - 1]`).
    pub rula_s: [f64; 4],
    pub rula_not_measured_s: f64,
    /// REBA action levels 0–4.
    pub reba_s: [f64; 5],
    pub reba_not_measured_s: f64,
}

/// RULA and REBA of one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScoreSample {
    /// Sensor time the scores describe, ns.
    pub time_ns: u64,
    pub sequence: u64,
    pub rula: RulaScore,
    pub reba: RebaScore,
    /// The trunk's flexion against the upright, degrees (forward +).
    pub trunk_flexion_deg: f64,
    /// REBA's coupling score (0–3) in use.
    pub reba_coupling: u8,
    /// Totals so far, this sample's period included.
    pub time_at_level: TimeAtLevel,
}

/// Most alert events one sample can raise: a lift's index at two levels (a start and an
/// end each), RULA and REBA at two levels each.
pub const MAX_EVENTS: usize = 8;

/// The frames the geometry is read from.
#[derive(Debug, Clone, Copy)]
struct Landmarks {
    /// Right toe, right heel, left heel, left toe.
    feet: [usize; 4],
    hands: [usize; 2],
    l5s1: usize,
    shoulder_girdle: usize,
    shoulders: [usize; 2],
    pelvis: usize,
    /// The frame the base's acceleration is given in.
    base: usize,
    /// Neutral-pose directions in their frames: pelvis forward, left toe's foot
    /// forward, shoulder girdle's left.
    pelvis_forward: Vector3<f64>,
    left_foot_forward: Vector3<f64>,
    girdle_left: Vector3<f64>,
}

/// Why the stage cannot be set up on a model.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ErgonomicsError {
    #[error("the model has no frame named `{0}` (the scores' hand geometry needs it)")]
    MissingFrame(&'static str),
    #[error("the model has {0} load frames; the hand geometry needs 2 (right hand, left hand)")]
    LoadFrames(usize),
}

impl Landmarks {
    fn new(model: &Model, root: Root) -> Result<Self, ErgonomicsError> {
        let f = |name: &'static str| model.frame_named(name).ok_or(ErgonomicsError::MissingFrame(name));
        let &[right_hand, left_hand] = model.load_frames.as_slice() else {
            return Err(ErgonomicsError::LoadFrames(model.load_frames.len()));
        };
        let (pelvis, girdle, left_toe) = (f("pelvis")?, f("shoulder_girdle")?, f("left_foot")?);
        let mut neutral = Data::new(model);
        forward_kinematics(model, &mut neutral, &vec![0.0; model.nv()], &Pose::identity());
        // Frame 0 at the neutral pose: +z forward, +x left.
        let in_frame = |i: usize, v: Vector3<f64>| neutral.world_from_frame[i].rotation.transpose() * v;
        Ok(Landmarks {
            feet: [0, f("right_ankle_1")?, f("left_ankle_1")?, left_toe],
            hands: [right_hand, left_hand],
            l5s1: f("l5s1_1")?,
            shoulder_girdle: girdle,
            shoulders: [f("right_shoulder_1")?, f("left_shoulder_1")?],
            pelvis,
            base: base_sensor(model, root).0,
            pelvis_forward: in_frame(pelvis, Vector3::z()),
            left_foot_forward: in_frame(left_toe, Vector3::z()),
            girdle_left: in_frame(girdle, Vector3::x()),
        })
    }
}

/// What the geometry of one posture gives, frame 0 (m, unit vectors).
#[derive(Debug, Clone, Copy)]
struct Frame0Geometry {
    hand: HandGeometry,
    trunk_flexion_deg: f64,
    /// Lower arm across the midline or out to the side; right, left.
    across_or_out: [bool; 2],
    /// Both feet within [`FOOT_ON_FLOOR_M`] of the floor.
    both_feet_down: bool,
}

/// A foot is on the floor when its ground points are within this of it, m.
const FOOT_ON_FLOOR_M: f64 = 0.05;
/// A hand is "out to the side" this far outside its shoulder, m.
const HAND_OUT_M: f64 = 0.20;
/// F above this is a repeated action (RULA muscle use, REBA activity), lifts/min.
const REPEATED_PER_MIN: f64 = 4.0;
/// The NIOSH frequency window, ns (section 1.3.5.1).
const FREQUENCY_WINDOW_NS: u64 = 15 * 60 * 1_000_000_000;
/// Lift starts kept for the frequency: more than the 15-minute window can hold at the
/// equation's highest frequency (15/min).
const LIFT_HISTORY: usize = 256;

fn horizontal(v: Vector3<f64>, up: &Vector3<f64>) -> Vector3<f64> {
    v - up * v.dot(up)
}

/// The stage of one subject; fixed-size state, allocated once.
pub struct Ergonomics {
    pub config: ErgonomicsConfig,
    limits: Limits,
    landmarks: Landmarks,
    data: Data,
    named: [f64; N_NAMED_ANGLES],
    /// Named angles the suit measures (false: an assumed joint's).
    measured: [bool; N_NAMED_ANGLES],
    /// The lift under way: start time, origin, largest load.
    lift: Option<(u64, HandGeometry, f64)>,
    lift_starts: [u64; LIFT_HISTORY],
    n_lift_starts: usize,
    first_ns: Option<u64>,
    next_score_ns: u64,
    last_score_ns: Option<u64>,
    detectors: [[Detector; 2]; 2],
    pub time_at_level: TimeAtLevel,
    /// Lifts broken off by a break in the data (no destination; counted for F only).
    pub lifts_broken: u64,
    /// This sample's outputs.
    pub lift_score: Option<LiftScore>,
    pub sample: Option<ScoreSample>,
    events: Events<MAX_EVENTS>,
}

impl Ergonomics {
    pub fn new(
        model: &Model,
        root: Root,
        config: ErgonomicsConfig,
        limits: Limits,
    ) -> Result<Self, ErgonomicsError> {
        Ok(Ergonomics {
            config,
            limits,
            landmarks: Landmarks::new(model, root)?,
            data: Data::new(model),
            named: [0.0; N_NAMED_ANGLES],
            measured: [true; N_NAMED_ANGLES],
            lift: None,
            lift_starts: [0; LIFT_HISTORY],
            n_lift_starts: 0,
            first_ns: None,
            next_score_ns: 0,
            last_score_ns: None,
            detectors: [[Detector::default(); 2]; 2],
            time_at_level: TimeAtLevel::default(),
            lifts_broken: 0,
            lift_score: None,
            sample: None,
            events: Events::default(),
        })
    }

    /// The joints the suit does not measure (model joint names): their angles score as
    /// not measured. At a calibration, not per frame.
    pub fn set_assumed(&mut self, model: &Model, assumed_joints: &[String]) {
        for (m, a) in self.measured.iter_mut().zip(&model.angles) {
            *m = !assumed_joints.iter().any(|j| *j == model.joints[a.joint].name);
        }
    }

    /// Alert events of the last sample.
    pub fn alerts(&self) -> impl Iterator<Item = &Alert> {
        self.events.iter()
    }

    /// Lifts per minute at `t_ns` (see the module).
    pub fn frequency_per_min(&self, t_ns: u64) -> f64 {
        let since = t_ns.saturating_sub(FREQUENCY_WINDOW_NS);
        let n = self.lift_starts[..self.n_lift_starts.min(LIFT_HISTORY)]
            .iter()
            .filter(|&&s| s >= since && s <= t_ns)
            .count();
        let observed_ns = t_ns.saturating_sub(self.first_ns.unwrap_or(t_ns).max(since));
        n as f64 / (observed_ns as f64 / 60e9).max(1.0)
    }

    /// The data broke off (a lost source, a restart of the filters): running score
    /// alerts end at the last scored sample, a lift under way is dropped.
    pub fn interrupt(&mut self, sequence: u64) {
        self.clear_outputs();
        if self.lift.take().is_some() {
            self.lifts_broken += 1;
        }
        let end_ns = self.last_score_ns.unwrap_or(0);
        for (qi, q) in [Quantity::Rula, Quantity::Reba].into_iter().enumerate() {
            for (si, severity) in Severity::BOTH.into_iter().enumerate() {
                let level = self.limits.levels(q).at(severity);
                if let (Some(e), Some(level)) = (self.detectors[qi][si].interrupt(end_ns), level) {
                    self.events.push(e.alert(q, severity, level, sequence));
                }
            }
        }
        self.last_score_ns = None;
    }

    /// Clears the last sample's outputs (a frame that produced none).
    pub fn clear_outputs(&mut self) {
        self.events.clear();
        self.lift_score = None;
        self.sample = None;
    }

    /// One filtered sample at sensor time `t_ns`: joint angles `q` (rad), the base's
    /// acceleration minus gravity in the base frame (m/s^2) and the hand load (kg).
    /// Its lift (when one ended), scores (when due) and alerts are in the stage's fields.
    pub fn process(
        &mut self,
        model: &Model,
        t_ns: u64,
        sequence: u64,
        q: &[f64],
        base_acc_in_base: &Vector3<f64>,
        hand_load_kg: f64,
    ) {
        self.clear_outputs();
        self.first_ns.get_or_insert(t_ns);
        let loaded = hand_load_kg > 0.0;
        let lifting = self.lift.is_some();
        let due = t_ns >= self.next_score_ns;
        if !(loaded != lifting || due) {
            if let Some((_, _, kg)) = &mut self.lift {
                *kg = kg.max(hand_load_kg);
            }
            return;
        }
        let g = self.geometry(model, q, base_acc_in_base);
        match (self.lift.take(), loaded) {
            (None, true) => {
                self.lift = Some((t_ns, g.hand, hand_load_kg));
                self.lift_starts[self.n_lift_starts % LIFT_HISTORY] = t_ns;
                self.n_lift_starts += 1;
            }
            (Some((start, origin, kg)), true) => self.lift = Some((start, origin, kg.max(hand_load_kg))),
            // The first sample without the load, a sample period after the last with it:
            // the hands are still at the set-down.
            (Some((start_ns, origin, kg)), false) => {
                self.score_lift(start_ns, t_ns, sequence, origin, g.hand, kg)
            }
            (None, false) => {}
        }
        if due {
            self.score_posture(model, t_ns, sequence, q, &g, hand_load_kg);
        }
    }

    fn score_lift(
        &mut self,
        start_ns: u64,
        end_ns: u64,
        sequence: u64,
        origin: HandGeometry,
        destination: HandGeometry,
        kg: f64,
    ) {
        let frequency_per_min = self.frequency_per_min(end_ns);
        let task = LiftTask {
            units: Units::Metric,
            load: kg,
            origin: origin.niosh_cm(),
            destination: destination.niosh_cm(),
            frequency_per_min,
            duration: self.config.work_duration,
            coupling: self.config.coupling,
        };
        // Inputs from forward kinematics of finite angles are finite and non-negative.
        let Ok(result) = niosh::evaluate(&task, Precision::Exact) else {
            return;
        };
        let score = LiftScore {
            start_ns,
            end_ns,
            sequence,
            load_kg: kg,
            origin,
            destination,
            frequency_per_min,
            coupling: self.config.coupling,
            work_duration: self.config.work_duration,
            result,
        };
        self.lift_score = Some(score);
        // A lift's index is judged once: a start and an end for each level it exceeds.
        // Beyond the equation's range the RWL is 0 ("the task should be redesigned"):
        // above every level, reported with an infinite peak.
        let li = score.lifting_index().unwrap_or(f64::INFINITY);
        for severity in Severity::BOTH {
            let Some(level) = self.limits.lifting_index.at(severity) else {
                continue;
            };
            if li > level {
                for (phase, end) in [(Phase::Start, 0), (Phase::End, end_ns)] {
                    self.events.push(Alert {
                        phase,
                        quantity: Quantity::LiftingIndex,
                        severity,
                        level,
                        start_ns,
                        end_ns: end,
                        peak: li,
                        impulse: 0.0,
                        sequence,
                    });
                }
            }
        }
    }

    fn score_posture(
        &mut self,
        model: &Model,
        t_ns: u64,
        sequence: u64,
        q: &[f64],
        g: &Frame0Geometry,
        hand_load_kg: f64,
    ) {
        let period_ns = (self.config.score_period_s * 1e9) as u64;
        self.next_score_ns = t_ns + period_ns;
        // A period of time at the level scored now; after a break, none.
        let dt = self
            .last_score_ns
            .map_or(0.0, |l| (t_ns.saturating_sub(l).min(2 * period_ns)) as f64 * 1e-9);
        self.last_score_ns = Some(t_ns);
        model.named_angles(q, &mut self.named);
        let mut posture = posture_from_named(&self.named, &self.measured);
        if let Some(t) = &mut posture.trunk {
            *t = Spine {
                flexion_deg: g.trunk_flexion_deg,
                ..*t
            };
        }
        let f = self.frequency_per_min(t_ns);
        let repeated = f > REPEATED_PER_MIN;
        let legs_measured = posture.knee_flexion_deg.iter().all(Option::is_some);
        let rula_conditions = RulaConditions {
            across_midline_or_out: g.across_or_out,
            legs_supported: legs_measured.then_some(g.both_feet_down),
            hand_load_kg,
            static_or_repeated: repeated,
            ..RulaConditions::default()
        };
        let reba_conditions = RebaConditions {
            bilateral_weight_bearing: legs_measured.then_some(g.both_feet_down),
            load_kg: hand_load_kg,
            coupling: match self.config.coupling {
                Coupling::Good => RebaCoupling::Good,
                Coupling::Fair => RebaCoupling::Fair,
                Coupling::Poor => RebaCoupling::Poor,
            },
            repeated,
            ..RebaConditions::default()
        };
        // Angles from forward kinematics of finite joint angles are finite; a posture
        // the scores refuse is not scored.
        let (Ok(rula), Ok(reba)) = (
            rula::score(&posture, &rula_conditions),
            reba::score(&posture, &reba_conditions),
        ) else {
            return;
        };
        let tl = &mut self.time_at_level;
        match rula.action_level {
            Some(l @ 1..=4) => tl.rula_s[usize::from(l) - 1] += dt,
            _ => tl.rula_not_measured_s += dt,
        }
        match reba.risk {
            Some(r) => tl.reba_s[usize::from(r.action_level())] += dt,
            None => tl.reba_not_measured_s += dt,
        }
        let min_ns = (self.limits.score_dwell_s * 1e9) as u64;
        let values = [
            (Quantity::Rula, rula.grand.map_or(0.0, f64::from)),
            (Quantity::Reba, reba.reba.map_or(0.0, f64::from)),
        ];
        for (qi, (quantity, v)) in values.into_iter().enumerate() {
            for (si, severity) in Severity::BOTH.into_iter().enumerate() {
                let Some(level) = self.limits.levels(quantity).at(severity) else {
                    continue;
                };
                if let Some(e) =
                    self.detectors[qi][si].judge(v, level, t_ns, dt, min_ns, self.limits.hysteresis)
                {
                    self.events.push(e.alert(quantity, severity, level, sequence));
                }
            }
        }
        self.sample = Some(ScoreSample {
            time_ns: t_ns,
            sequence,
            rula,
            reba,
            trunk_flexion_deg: g.trunk_flexion_deg,
            reba_coupling: reba_conditions.coupling.score(),
            time_at_level: self.time_at_level,
        });
    }

    /// Up in frame 0 for joint angles whose forward kinematics are in `self.data`.
    fn up_in_frame0(&self, base_acc_in_base: &Vector3<f64>) -> Vector3<f64> {
        let up_in_base = base_acc_in_base.try_normalize(1e-6).unwrap_or_else(Vector3::y);
        self.data.world_from_frame[self.landmarks.base].rotation * up_in_base
    }

    /// The hand geometry, trunk inclination and the arms' and feet's yes/no conditions
    /// for joint angles `q`.
    fn geometry(&mut self, model: &Model, q: &[f64], base_acc_in_base: &Vector3<f64>) -> Frame0Geometry {
        forward_kinematics(model, &mut self.data, q, &Pose::identity());
        let up = self.up_in_frame0(base_acc_in_base);
        let lm = &self.landmarks;
        let pose = |i: usize| &self.data.world_from_frame[i];
        let p = |i: usize| pose(i).translation;
        let feet = lm.feet.map(p);
        let floor = feet.iter().map(|x| x.dot(&up)).fold(f64::INFINITY, f64::min);
        let ankles = (feet[1] + feet[2]) * 0.5;
        let hands = (p(lm.hands[0]) + p(lm.hands[1])) * 0.5;
        let reach = horizontal(hands - ankles, &up);
        let forward = horizontal(
            (feet[0] - feet[1]).normalize() + pose(lm.feet[3]).rotation * lm.left_foot_forward,
            &up,
        );
        let a_deg = if reach.norm() < 1e-6 || forward.norm() < 1e-6 {
            0.0
        } else {
            reach.angle(&forward).to_degrees()
        };
        let hand = HandGeometry {
            h_m: reach.norm(),
            v_m: hands.dot(&up) - floor,
            a_deg,
        };
        let trunk = p(lm.shoulder_girdle) - p(lm.l5s1);
        let pelvis_forward = pose(lm.pelvis).rotation * lm.pelvis_forward;
        let lean = trunk.angle(&up).to_degrees();
        let trunk_flexion_deg = if horizontal(trunk, &up).dot(&pelvis_forward) >= 0.0 {
            lean
        } else {
            -lean
        };
        let girdle = pose(lm.shoulder_girdle);
        let left = girdle.rotation * lm.girdle_left;
        let mid = girdle.translation.dot(&left);
        let across_or_out = [0, 1].map(|s| {
            // Lateral positions toward the hand's own side, m.
            let side = if s == 0 { -1.0 } else { 1.0 };
            let hand = side * (p(lm.hands[s]).dot(&left) - mid);
            let shoulder = side * (p(lm.shoulders[s]).dot(&left) - mid);
            hand < 0.0 || hand > shoulder + HAND_OUT_M
        });
        let both_feet_down = feet.iter().all(|x| x.dot(&up) - floor < FOOT_ON_FLOOR_M);
        Frame0Geometry {
            hand,
            trunk_flexion_deg,
            across_or_out,
            both_feet_down,
        }
    }

    /// The hand geometry of joint angles `q` (rad) with `base_acc_in_base` (m/s^2) as
    /// [`Ergonomics::process`] measures it at a lift's ends.
    pub fn hand_geometry(
        &mut self,
        model: &Model,
        q: &[f64],
        base_acc_in_base: &Vector3<f64>,
    ) -> HandGeometry {
        self.geometry(model, q, base_acc_in_base).hand
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stage() -> (Model, Ergonomics) {
        let model = Model::preset("paper").unwrap();
        let e = Ergonomics::new(
            &model,
            Root::RightFoot,
            ErgonomicsConfig::default(),
            Limits::default(),
        )
        .unwrap();
        (model, e)
    }

    #[test]
    fn frequency_is_the_15_minute_average_of_lift_starts() {
        let (model, mut e) = stage();
        let q = vec![0.0; model.nv()];
        let up = Vector3::new(0.0, 9.81, 0.0);
        let s = 1_000_000_000u64;
        // A 2 s lift every 20 s (3 per minute) for 30 minutes, at 10 Hz.
        let mut first_f = None;
        let mut lifts = 0;
        for k in 0..(30 * 60 * 10) {
            let t = k as u64 * s / 10;
            let kg = if (t / s) % 20 < 2 { 10.0 } else { 0.0 };
            e.process(&model, t, k as u64, &q, &up, kg);
            if let Some(l) = e.lift_score {
                lifts += 1;
                first_f.get_or_insert(l.frequency_per_min);
                if t == 2 * 60 * s + 2 * s {
                    // Seven lifts begun in the first 2 min 2 s.
                    assert!((l.frequency_per_min - 7.0 / (122.0 / 60.0)).abs() < 1e-9);
                }
            }
        }
        // The first lift: one over the least span, a minute.
        assert_eq!(first_f, Some(1.0));
        assert_eq!(lifts, 90);
        // After 15 minutes: the lifts of the last 15 minutes over 15 minutes.
        let f = e.frequency_per_min(30 * 60 * s);
        assert!((f - 45.0 / 15.0).abs() < 1e-9, "{f}");
    }

    #[test]
    fn a_break_drops_the_lift_under_way() {
        let (model, mut e) = stage();
        let q = vec![0.0; model.nv()];
        let up = Vector3::new(0.0, 9.81, 0.0);
        e.process(&model, 0, 0, &q, &up, 5.0);
        e.interrupt(1);
        e.process(&model, 10_000_000, 2, &q, &up, 0.0);
        assert!(e.lift_score.is_none());
        assert_eq!(e.lifts_broken, 1);
    }
}
