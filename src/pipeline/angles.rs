//! Joint angles from segment orientations: the inverse of forward kinematics, joint by
//! joint, proximal to distal, in closed form.
//!
//! Each measured segment frame C hangs from the nearest measured ancestor P through a
//! joint group: fixed frames, one or three joint variables, fixed frames. With the
//! parent's *model* orientation (not its measurement), the relative rotation is
//! `M = Rz(q1) Rx(a2) Rz(o2 + q2) Rx(a3) Rz(o3 + q3)` once the fixed parts are taken
//! off both ends. For twists `a2, a3 = +-pi/2` (every 3-DOF joint of the paper model)
//! this has a closed form; near `sin(o2 + q2) = 0` (gimbal lock) the first angle keeps
//! its previous value and the third takes the rest. A 1-DOF joint (the elbow) takes
//! the least-squares angle about its axis; the remainder of the measured rotation goes
//! on down the chain and its size is the joint's residual.

use std::sync::Arc;

use nalgebra::{Matrix3, Rotation3, Vector3};

use crate::model::Model;

/// `sin` of the middle angle below which a 3-DOF joint counts as gimbal-locked.
pub const GIMBAL_SIN: f64 = 1e-6;

/// Why a model's joints cannot be solved in closed form.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error("frame {0} is not a frame of the model")]
    NoSuchFrame(usize),
    #[error("joint group from frame {parent} to frame {child}: {message}")]
    Unsupported {
        parent: usize,
        child: usize,
        message: String,
    },
}

#[derive(Debug, Clone, PartialEq)]
struct Group {
    parent: usize,
    child: usize,
    /// Fixed rotation before the first variable (fixed frames, then Rx(a1) Rz(o1)).
    prefix: Matrix3<f64>,
    /// Fixed rotation after the last variable (fixed frames up to the child).
    suffix: Matrix3<f64>,
    /// q indices of the variables, in chain order.
    vars: Vec<usize>,
    /// For 3-DOF groups: sin(a2), sin(a3), o2, o3.
    twist: (f64, f64, f64, f64),
}

/// How to get every joint angle from the orientations of a set of measured frames.
/// Clones share the groups (read every frame: many subjects' solvers then read one
/// copy).
#[derive(Debug, Clone, PartialEq)]
pub struct AnglePlan {
    groups: Arc<[Group]>,
    /// Frames whose orientation must be given, base (0) first.
    pub measured: Vec<usize>,
}

fn rot_x(a: f64) -> Matrix3<f64> {
    *Rotation3::from_axis_angle(&Vector3::x_axis(), a).matrix()
}

fn rot_z(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// `Rx(a)` for `sin(a) = s`, `cos(a) = 0` (a twist of +-pi/2).
fn rot_x_quarter(s: f64) -> Matrix3<f64> {
    Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, -s, 0.0, s, 0.0)
}

/// The angle `q` whose `Rz(q)` is closest to `m` (least squares).
fn z_angle(m: &Matrix3<f64>) -> f64 {
    (m[(1, 0)] - m[(0, 1)]).atan2(m[(0, 0)] + m[(1, 1)])
}

/// Rotation angle of `m`, rad (accurate near 0, unlike `acos` of the trace).
fn rotation_angle(m: &Matrix3<f64>) -> f64 {
    let sin2 = Vector3::new(
        m[(2, 1)] - m[(1, 2)],
        m[(0, 2)] - m[(2, 0)],
        m[(1, 0)] - m[(0, 1)],
    )
    .norm();
    sin2.atan2(m.trace() - 1.0)
}

/// `a` moved into [-pi, pi] by whole turns.
fn wrap(a: f64) -> f64 {
    // Most calls take a frame-to-frame difference, already inside (and `round` is a
    // library call on the baseline x86-64).
    if a.abs() < std::f64::consts::PI {
        return a;
    }
    a - std::f64::consts::TAU * (a / std::f64::consts::TAU).round()
}

impl AnglePlan {
    /// A plan for `model` with orientations measured for `measured` frames (must
    /// contain 0, the base).
    pub fn new(model: &Model, measured: &[usize]) -> Result<Self, PlanError> {
        let mut measured: Vec<usize> = measured.to_vec();
        measured.sort_unstable();
        measured.dedup();
        if let Some(&f) = measured.iter().find(|&&f| f >= model.n_frames()) {
            return Err(PlanError::NoSuchFrame(f));
        }
        if measured.first() != Some(&0) {
            return Err(PlanError::Unsupported {
                parent: 0,
                child: 0,
                message: "the base frame 0 must be measured".into(),
            });
        }
        let mut groups = Vec::new();
        for &child in measured.iter().skip(1) {
            let mut path = vec![child];
            let mut f = model.links[child].parent;
            while !measured.contains(&f) {
                path.push(f);
                f = model.links[f].parent;
            }
            let parent = f;
            path.reverse();
            let err = |message: String| PlanError::Unsupported {
                parent,
                child,
                message,
            };
            let var_pos: Vec<usize> = path
                .iter()
                .enumerate()
                .filter(|(_, &fr)| model.links[fr].q_index.is_some())
                .map(|(i, _)| i)
                .collect();
            if var_pos.is_empty() {
                return Err(err("no joint variable between them".into()));
            }
            let (first, last) = (var_pos[0], *var_pos.last().unwrap());
            if last - first + 1 != var_pos.len() {
                return Err(err("fixed frames between joint variables".into()));
            }
            let fixed = |fr: usize| {
                let l = &model.links[fr];
                rot_x(l.sin_alpha.atan2(l.cos_alpha)) * rot_z(l.theta_offset)
            };
            let mut prefix = Matrix3::identity();
            for &fr in &path[..=first] {
                prefix *= fixed(fr);
            }
            let mut suffix = Matrix3::identity();
            for &fr in &path[last + 1..] {
                suffix *= fixed(fr);
            }
            let vars: Vec<usize> = path[first..=last]
                .iter()
                .map(|&fr| model.links[fr].q_index.unwrap())
                .collect();
            let twist = match vars.len() {
                1 => (0.0, 0.0, 0.0, 0.0),
                3 => {
                    let (l2, l3) = (&model.links[path[first + 1]], &model.links[path[first + 2]]);
                    if l2.cos_alpha.abs() > 1e-12 || l3.cos_alpha.abs() > 1e-12 {
                        return Err(err(
                            "closed form needs twists of +-pi/2 inside a 3-DOF joint".into()
                        ));
                    }
                    (l2.sin_alpha, l3.sin_alpha, l2.theta_offset, l3.theta_offset)
                }
                n => {
                    return Err(err(format!(
                        "{n} joint variables; closed forms exist for 1 and 3"
                    )))
                }
            };
            groups.push(Group {
                parent,
                child,
                prefix,
                suffix,
                vars,
                twist,
            });
        }
        Ok(AnglePlan {
            groups: groups.into(),
            measured,
        })
    }

    /// Whether `other` is a clone of this plan (reads the same groups).
    pub fn is_shared_with(&self, other: &AnglePlan) -> bool {
        Arc::ptr_eq(&self.groups, &other.groups)
    }

    pub fn n_groups(&self) -> usize {
        self.groups.len()
    }

    /// `|sin|` of each 3-DOF group's middle angle at `q` (1 for 1-DOF groups): how far
    /// the posture is from gimbal lock.
    pub fn gimbal_margins<'a>(&'a self, q: &'a [f64]) -> impl Iterator<Item = f64> + 'a {
        self.groups.iter().map(|g| match g.vars.len() {
            3 => (g.twist.2 + q[g.vars[1]]).sin().abs(),
            _ => 1.0,
        })
    }

    /// q index of group `g`'s middle variable, for 3-DOF groups.
    pub fn middle_variable(&self, g: usize) -> Option<usize> {
        let g = &self.groups[g];
        (g.vars.len() == 3).then(|| g.vars[1])
    }

    /// The middle angle (rad) at which 3-DOF group `g` is gimbal-locked.
    pub fn lock_value(&self, g: usize) -> Option<f64> {
        let g = &self.groups[g];
        (g.vars.len() == 3).then(|| -g.twist.2)
    }

    /// (parent frame, child frame) of each joint group, in solving order.
    pub fn group_frames(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        self.groups.iter().map(|g| (g.parent, g.child))
    }

    /// q indices of group `g`'s variables, in chain order.
    pub fn group_variables(&self, g: usize) -> &[usize] {
        &self.groups[g].vars
    }

    /// `parent_from_child` of group `g` at the angles `q` (rad).
    pub fn parent_from_child(&self, g: usize, q: &[f64]) -> Matrix3<f64> {
        let g = &self.groups[g];
        let chain = match g.vars.len() {
            1 => rot_z(q[g.vars[0]]),
            _ => {
                let (s2, s3, o2, o3) = g.twist;
                rot_z(q[g.vars[0]])
                    * rot_x_quarter(s2)
                    * rot_z(o2 + q[g.vars[1]])
                    * rot_x_quarter(s3)
                    * rot_z(o3 + q[g.vars[2]])
            }
        };
        g.prefix * chain * g.suffix
    }
}

/// Per-subject solver state: the previous angles (for branch choice, gimbal lock and
/// unwrapping) and scratch space, allocated once.
#[derive(Debug, Clone)]
pub struct AngleSolver {
    pub plan: AnglePlan,
    /// World orientation of each frame of the *model*, after a solve (measured frames
    /// only are filled).
    world_from_model_frame: Vec<Matrix3<f64>>,
    /// World angular velocity of each measured frame of the model, rad/s.
    model_omega_in_world: Vec<Vector3<f64>>,
    /// World directions of each group's joint axes, after a solve.
    axes_in_world: Vec<[Vector3<f64>; 3]>,
    /// Rotation left over per group, rad (0 for an exact fit).
    pub residual: Vec<f64>,
    /// Groups that were gimbal-locked in the last solve.
    pub gimbal_locked: Vec<bool>,
    /// Groups whose child was not measured in the last solve, or assumed (angles held).
    pub held: Vec<bool>,
    /// Groups the suit has no sensor for: their angles and rates are held whatever the
    /// measurements (at the calibrated N-pose's zeros).
    pub assumed: Vec<bool>,
}

impl AngleSolver {
    pub fn new(model: &Model, plan: AnglePlan) -> Self {
        let n = plan.n_groups();
        AngleSolver {
            plan,
            world_from_model_frame: vec![Matrix3::identity(); model.n_frames()],
            model_omega_in_world: vec![Vector3::zeros(); model.n_frames()],
            axes_in_world: vec![[Vector3::zeros(); 3]; n],
            residual: vec![0.0; n],
            gimbal_locked: vec![false; n],
            held: vec![false; n],
            assumed: vec![false; n],
        }
    }

    /// Joint angles (rad) from measured world orientations `world_from_frame[frame]` (only the
    /// plan's measured frames are read; frame 0 must be given). `q` holds the previous
    /// angles on entry (zeros to start) and the new ones, unwrapped against them, on
    /// return. Frames with `measured[frame] == false` and [`Self::assumed`] groups keep
    /// their group's previous angles.
    pub fn solve(&mut self, world_from_frame: &[Matrix3<f64>], measured: &[bool], q: &mut [f64]) {
        self.world_from_model_frame[0] = world_from_frame[0];
        for (gi, g) in self.plan.groups.iter().enumerate() {
            let base = self.world_from_model_frame[g.parent] * g.prefix;
            let held = self.assumed[gi] || !measured[g.child];
            let m = if held {
                Matrix3::identity()
            } else {
                base.transpose() * world_from_frame[g.child] * g.suffix.transpose()
            };
            let mut locked = false;
            let (chain, axes) = match g.vars.len() {
                1 => {
                    if !held {
                        let a = z_angle(&m);
                        q[g.vars[0]] += wrap(a - q[g.vars[0]]);
                    }
                    (
                        rot_z(q[g.vars[0]]),
                        [base * Vector3::z(), Vector3::zeros(), Vector3::zeros()],
                    )
                }
                _ => {
                    let (s2, s3, o2, o3) = g.twist;
                    if !held {
                        locked = solve_three(&m, g.twist, [g.vars[0], g.vars[1], g.vars[2]], q);
                    }
                    if held || locked {
                        let r1 = rot_z(q[g.vars[0]]) * rot_x_quarter(s2);
                        let r2 = r1 * rot_z(o2 + q[g.vars[1]]) * rot_x_quarter(s3);
                        (
                            r2 * rot_z(o3 + q[g.vars[2]]),
                            [
                                base * Vector3::z(),
                                base * r1 * Vector3::z(),
                                base * r2 * Vector3::z(),
                            ],
                        )
                    } else {
                        // Away from gimbal lock three angles fit any rotation exactly:
                        // the chain is `m`, the middle axis `Rz(q1) Rx(a2) z` and the
                        // last `m z` (the last factor turns about z).
                        let (s, c) = q[g.vars[0]].sin_cos();
                        (
                            m,
                            [
                                base * Vector3::z(),
                                base * Vector3::new(s2 * s, -s2 * c, 0.0),
                                base * m.column(2),
                            ],
                        )
                    }
                }
            };
            self.gimbal_locked[gi] = locked;
            self.held[gi] = held;
            let exact = !held && g.vars.len() == 3 && !locked;
            self.residual[gi] = if held || exact {
                0.0
            } else {
                rotation_angle(&(chain.transpose() * m))
            };
            self.axes_in_world[gi] = axes;
            // An exact fit reproduces the measurement.
            self.world_from_model_frame[g.child] = if exact {
                world_from_frame[g.child]
            } else {
                base * chain * g.suffix
            };
        }
    }

    /// Joint rates (rad/s) from measured world angular velocities `omega_in_world[frame]`
    /// of the measured frames, after [`Self::solve`]: per group, the least-squares
    /// `q'` with `sum_k axis_k q'_k = omega_child - omega_parent(model)` (damped near
    /// gimbal lock). Unmeasured frames and [`Self::assumed`] groups keep their group's
    /// previous rates.
    pub fn solve_rates(&mut self, omega_in_world: &[Vector3<f64>], measured: &[bool], qd: &mut [f64]) {
        self.model_omega_in_world[0] = omega_in_world[0];
        for (gi, g) in self.plan.groups.iter().enumerate() {
            let a = &self.axes_in_world[gi];
            if measured[g.child] && !self.assumed[gi] {
                let d = omega_in_world[g.child] - self.model_omega_in_world[g.parent];
                match g.vars.len() {
                    1 => qd[g.vars[0]] = a[0].dot(&d),
                    _ => {
                        let j = Matrix3::from_columns(a);
                        // Exact where the axes are independent; damped least squares
                        // near gimbal lock.
                        let x = match j.try_inverse() {
                            Some(inv) if j.determinant().abs() > GIMBAL_SIN => inv * d,
                            _ => {
                                let jt = j.transpose();
                                (jt * j + Matrix3::identity() * RATE_DAMPING)
                                    .try_inverse()
                                    .map_or(Vector3::zeros(), |inv| inv * (jt * d))
                            }
                        };
                        for k in 0..3 {
                            qd[g.vars[k]] = x[k];
                        }
                    }
                }
            }
            let mut w = self.model_omega_in_world[g.parent];
            for (k, &v) in g.vars.iter().enumerate() {
                w += a[k] * qd[v];
            }
            self.model_omega_in_world[g.child] = w;
        }
    }
}

/// Damping added to `J^T J` in the joint-rate least squares (dimensionless; the axes
/// are unit vectors).
pub const RATE_DAMPING: f64 = 1e-6;

/// Solves `m = Rz(q1) Rx(a2) Rz(o2 + q2) Rx(a3) Rz(o3 + q3)` for the three angles, the
/// branch nearest the previous values in `q`; true when gimbal-locked.
fn solve_three(
    m: &Matrix3<f64>,
    (s2, s3, o2, o3): (f64, f64, f64, f64),
    vars: [usize; 3],
    q: &mut [f64],
) -> bool {
    let prev = [q[vars[0]], q[vars[1]], q[vars[2]]];
    let cb = (-m[(2, 2)] / (s2 * s3)).clamp(-1.0, 1.0);
    let sb_abs = (1.0 - cb * cb).sqrt();
    let locked = sb_abs < GIMBAL_SIN;
    let candidates: [[f64; 3]; 2] = if locked {
        // Only a combination of the outer angles is defined: keep the first, give the
        // rest to the third.
        let b = if cb > 0.0 { 0.0 } else { std::f64::consts::PI };
        let a = prev[0];
        let k = rot_x_quarter(s2) * rot_z(b) * rot_x_quarter(s3);
        let c = z_angle(&(k.transpose() * rot_z(a).transpose() * m));
        [[a, b - o2, c - o3]; 2]
    } else {
        // sin(b) > 0; the other branch (sin(b) < 0) is (a + pi, -b, c + pi).
        let a = (m[(1, 2)] * s3).atan2(m[(0, 2)] * s3);
        let c = (-m[(2, 1)] * s2).atan2(m[(2, 0)] * s2);
        let b = sb_abs.atan2(cb);
        let pi = std::f64::consts::PI;
        [[a, b - o2, c - o3], [a + pi, -b - o2, c + pi - o3]]
    };
    let distance = |c: &[f64; 3]| (0..3).map(|k| wrap(c[k] - prev[k]).abs()).sum::<f64>();
    let best = if distance(&candidates[0]) <= distance(&candidates[1]) {
        candidates[0]
    } else {
        candidates[1]
    };
    for k in 0..3 {
        q[vars[k]] = prev[k] + wrap(best[k] - prev[k]);
    }
    locked
}
