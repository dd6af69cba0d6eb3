//! The raw kinematics stage: an IMU frame and the calibration → calibrated segment
//! orientations and angular velocities → joint angles, gyroscope joint rates and the
//! signals of the base boundary condition from the root's sensor (right foot or
//! waist, [`Root`]), unfiltered.

use ergostream_proto::{flags, status, ImuFrame, SensorSite};
use nalgebra::{Matrix3, Vector3};

use super::angles::{AnglePlan, AngleSolver, PlanError};
use super::base::{base_sensor, Root};
use super::calibrate::{sample_rotation, Calibration};
use crate::dynamics::{forward_kinematics, Data, Pose, STANDARD_GRAVITY};
use crate::model::layout::SensorLayout;
use crate::model::sensors::{frame_sensors, sensor_placement, world_from_frame0};
use crate::model::Model;

/// The stage's output: one frame's unfiltered joint kinematics. It persists from frame
/// to frame: what a frame does not measure keeps its last value.
#[derive(Debug, Clone, PartialEq)]
pub struct RawKinematics {
    /// Joint angles, rad, in the model's variable order.
    pub q: Vec<f64>,
    /// Joint rates from the gyroscopes, rad/s (left at zero unless the stage computes
    /// them).
    pub qd: Vec<f64>,
    /// The root's sensor in the base frame (frame 0 for the right foot, the pelvis
    /// frame for the waist): acceleration minus gravity at the sensor (m/s^2, elements
    /// 0-2) and angular velocity (rad/s, elements 3-5).
    pub base_sensor_in_base: [f64; 6],
    /// [`flags::HELD_SEGMENT`], [`flags::GIMBAL_LOCK`] and [`flags::ASSUMED_JOINTS`] of
    /// the frame.
    pub flags: u32,
}

impl RawKinematics {
    /// Zero angles and rates; until the root's sensor is seen, a flat right foot at
    /// rest (gravity up, frame 0; [`Kinematics::start_at_n_pose`] puts any root at
    /// rest in the N-pose).
    pub fn new(model: &Model) -> Self {
        RawKinematics {
            q: vec![0.0; model.nv()],
            qd: vec![0.0; model.nv()],
            base_sensor_in_base: [0.0, STANDARD_GRAVITY, 0.0, 0.0, 0.0, 0.0],
            flags: 0,
        }
    }
}

/// The raw kinematics stage of one subject; allocated once, allocates nothing per frame.
///
/// A segment without a sensor in the layout follows its parent with the joint between
/// them held at its calibrated N-pose angles (zero): the joint is *assumed*. The
/// parents are anatomical: from the pelvis out, so on the right leg, where the model's
/// chain runs from the foot (the base) up to the pelvis, a missing sensor's segment
/// follows the segment above it, and the base (frame 0) without a foot sensor follows
/// the right leg down from the pelvis.
pub struct Kinematics {
    pub solver: AngleSolver,
    /// Measured frames and the sensors of the layout that can measure them, preferred
    /// first.
    frame_sites: Vec<(usize, [Option<SensorSite>; 2])>,
    /// Frames between the base and the pelvis without a sensor in the layout, the
    /// pelvis side first, each with the group that joins it to the frame above it and
    /// that frame: it follows that frame, the group's angles held.
    derived: Vec<(usize, usize, usize)>,
    layout: SensorLayout,
    /// [`flags::ASSUMED_JOINTS`] when the layout assumes a joint, else 0.
    assumed_flag: u32,
    /// Per frame: measured in the current frame.
    measured: Vec<bool>,
    /// Per frame: the last measured orientation.
    world_from_segment: Vec<Matrix3<f64>>,
    /// Per frame: the last measured angular velocity in the world, rad/s.
    omega_in_world: Vec<Vector3<f64>>,
    /// Joint rates from the gyroscopes (else [`RawKinematics::qd`] is not computed).
    rates_from_gyro: bool,
    root: Root,
    /// The frame the root's sensor sits on.
    base_frame: usize,
    /// Forward kinematics of the N-pose.
    n_pose: Data,
}

impl Kinematics {
    /// The stage for a suit of `layout` (its pelvis sensor given; see
    /// [`SensorLayout::require_pelvis`]), its base sensor that of `root`.
    pub fn new(
        model: &Model,
        layout: SensorLayout,
        rates_from_gyro: bool,
        root: Root,
    ) -> Result<Self, PlanError> {
        let sites = frame_sensors(model);
        let measured: Vec<usize> = sites.iter().map(|(f, _)| *f).collect();
        let plan = AnglePlan::new(model, &measured)?;
        let mut k = Kinematics {
            solver: AngleSolver::new(model, plan),
            frame_sites: Vec::new(),
            derived: Vec::new(),
            layout,
            assumed_flag: 0,
            measured: vec![false; model.n_frames()],
            world_from_segment: vec![Matrix3::identity(); model.n_frames()],
            omega_in_world: vec![Vector3::zeros(); model.n_frames()],
            rates_from_gyro,
            root,
            base_frame: base_sensor(model, root).0,
            n_pose: Data::new(model),
        };
        k.configure(model, layout);
        Ok(k)
    }

    /// Reads `other`'s angle plan from now on when it is the same as this one's (the
    /// same model), so that many subjects' stages keep one copy in the caches.
    pub fn share_plan(&mut self, other: &Kinematics) {
        if self.solver.plan == other.solver.plan {
            self.solver.plan = other.solver.plan.clone();
        }
    }

    /// The suit's layout.
    pub fn layout(&self) -> SensorLayout {
        self.layout
    }

    /// Changes the suit's layout (allocates; at a calibration, not per frame): the
    /// joints it assumes go to their N-pose angles in `out`. False when it was the
    /// layout already (nothing changes).
    pub fn set_layout(&mut self, model: &Model, layout: SensorLayout, out: &mut RawKinematics) -> bool {
        if layout == self.layout {
            return false;
        }
        self.configure(model, layout);
        let assumed: Vec<usize> = self.assumed_variables().collect();
        for v in assumed {
            out.q[v] = 0.0;
            out.qd[v] = 0.0;
        }
        true
    }

    fn configure(&mut self, model: &Model, layout: SensorLayout) {
        self.layout = layout;
        self.frame_sites = frame_sensors(model)
            .into_iter()
            .map(|(f, s)| {
                let mut worn = s.into_iter().filter(|s| layout.contains(*s));
                (f, [worn.next(), worn.next()])
            })
            .collect();
        let has_sensor = |f: usize| {
            self.frame_sites
                .iter()
                .any(|(frame, s)| *frame == f && s[0].is_some())
        };
        let plan = &self.solver.plan;
        let groups: Vec<(usize, usize)> = plan.group_frames().collect();
        // The chain from the pelvis down to the base, as (group, frame above, frame below).
        let pelvis = sensor_placement(model, SensorSite::Waist).0;
        let mut down = Vec::new();
        let mut f = pelvis;
        while let Some(g) = groups.iter().position(|&(_, child)| child == f) {
            down.push((g, f, groups[g].0));
            f = groups[g].0;
        }
        let mut assumed: Vec<bool> = groups.iter().map(|&(_, child)| !has_sensor(child)).collect();
        self.derived.clear();
        for &(g, above, below) in &down {
            assumed[g] = !has_sensor(below);
            if assumed[g] {
                self.derived.push((below, g, above));
            }
        }
        self.assumed_flag = if assumed.iter().any(|&a| a) {
            flags::ASSUMED_JOINTS
        } else {
            0
        };
        self.solver.assumed = assumed;
    }

    /// [`flags::ASSUMED_JOINTS`] when the layout assumes a joint, else 0.
    pub fn assumed_flag(&self) -> u32 {
        self.assumed_flag
    }

    /// q indices of the variables the layout assumes.
    pub fn assumed_variables(&self) -> impl Iterator<Item = usize> + '_ {
        let plan = &self.solver.plan;
        (0..plan.n_groups())
            .filter(|&g| self.solver.assumed[g])
            .flat_map(|g| plan.group_variables(g).iter().copied())
    }

    /// Names of the model's joints the layout assumes (`frames P-C` for a joint group
    /// no named joint covers), in solving order.
    pub fn assumed_joints(&self, model: &Model) -> Vec<String> {
        let plan = &self.solver.plan;
        plan.group_frames()
            .enumerate()
            .filter(|(g, _)| self.solver.assumed[*g])
            .map(|(g, (parent, child))| {
                let first = plan.group_variables(g)[0];
                model
                    .joints
                    .iter()
                    .find(|j| j.frames.iter().any(|&f| model.q_index_of_frame(f) == Some(first)))
                    .map_or_else(|| format!("frames {parent}-{child}"), |j| j.name.clone())
            })
            .collect()
    }

    /// Joint groups the solver fits, one per measured segment below the base.
    pub fn n_groups(&self) -> usize {
        self.solver.plan.n_groups()
    }

    /// Starts from the calibrated N-pose facing `heading_rad`: all angles and rates
    /// zero, and each segment (the base included) in its N-pose orientation, the base
    /// at rest, until its sensor is first seen.
    pub fn start_at_n_pose(&mut self, model: &Model, heading_rad: f64, out: &mut RawKinematics) {
        out.q.iter_mut().for_each(|v| *v = 0.0);
        out.qd.iter_mut().for_each(|v| *v = 0.0);
        let world_from_base = Pose {
            rotation: world_from_frame0(heading_rad),
            translation: Vector3::zeros(),
        };
        forward_kinematics(model, &mut self.n_pose, &out.q, &world_from_base);
        for (r, p) in self
            .world_from_segment
            .iter_mut()
            .zip(&self.n_pose.world_from_frame)
        {
            *r = p.rotation;
        }
        let up_in_base =
            self.world_from_segment[self.base_frame].transpose() * Vector3::new(0.0, 0.0, STANDARD_GRAVITY);
        out.base_sensor_in_base = [up_in_base.x, up_in_base.y, up_in_base.z, 0.0, 0.0, 0.0];
    }

    /// Processes one checked frame under `calibration`; `out` holds the previous
    /// frame's output on entry. Samples of sensors outside the layout are not read.
    pub fn process(&mut self, frame: &ImuFrame, calibration: &Calibration, out: &mut RawKinematics) {
        let valid = frame.valid_mask & self.layout.mask();
        let mut frame_flags = self.assumed_flag;
        // Segment orientations and angular velocities in the (calibrated) world.
        for (f, sites) in &self.frame_sites {
            let site = sites
                .iter()
                .flatten()
                .find(|s| valid & (1 << (**s as usize)) != 0);
            self.measured[*f] = site.is_some();
            if let Some(&s) = site {
                let i = s as usize;
                let sample = &frame.samples[i];
                let world_from_sensor = sample_rotation(&sample.orientation_wxyz);
                self.world_from_segment[*f] = world_from_sensor * calibration.mount[i].transpose();
                self.omega_in_world[*f] = world_from_sensor
                    * (Vector3::from(sample.gyro_sensor.map(f64::from)) - calibration.gyro_bias[i]);
            } else if sites[0].is_some() {
                frame_flags |= flags::HELD_SEGMENT;
            }
        }
        // Segments without a sensor between the pelvis and the base follow the pelvis
        // down, their joints held.
        for &(f, g, above) in &self.derived {
            self.world_from_segment[f] =
                self.world_from_segment[above] * self.solver.plan.parent_from_child(g, &out.q).transpose();
            self.omega_in_world[f] = self.omega_in_world[above];
            self.measured[f] = true;
        }
        // Frame 0 unmeasured: keep its last orientation and motion.
        self.measured[0] = true;
        self.solver
            .solve(&self.world_from_segment, &self.measured, &mut out.q);
        if self.rates_from_gyro {
            self.solver
                .solve_rates(&self.omega_in_world, &self.measured, &mut out.qd);
        }
        if self.solver.gimbal_locked.iter().any(|&l| l) {
            frame_flags |= flags::GIMBAL_LOCK;
        }
        let site = self.root.site() as usize;
        let sensor = &frame.samples[site];
        if valid & (1 << site) != 0 {
            let world_from_base = self.world_from_segment[self.base_frame];
            let free_acc_in_world = Vector3::from(sensor.free_acc_world.map(f64::from));
            let acc_in_base =
                world_from_base.transpose() * (free_acc_in_world + Vector3::new(0.0, 0.0, STANDARD_GRAVITY));
            // A rate derived from orientations (imported tables) carries their noise over
            // one period; a stance foot is then taken as not turning, as its unknown
            // free acceleration is taken as zero.
            let omega_in_base = if sensor.status & status::GYRO_DERIVED == 0 || !self.root.stands() {
                world_from_base.transpose() * self.omega_in_world[self.base_frame]
            } else {
                Vector3::zeros()
            };
            out.base_sensor_in_base = [
                acc_in_base.x,
                acc_in_base.y,
                acc_in_base.z,
                omega_in_base.x,
                omega_in_base.y,
                omega_in_base.z,
            ];
        }
        out.flags = frame_flags;
    }
}
