//! Kinematics and inverse dynamics on a [`Model`].
//!
//! Pinocchio's split: the model is read-only, every per-call quantity lives in a
//! [`Data`] allocated once per model, and neither [`rnea`] (the full pass from frame 0)
//! nor [`rnea_top_down`] (the pass over a subtree, from the frame it hangs from: the
//! loads from the pelvis up) allocates.
//!
//! Names: a rotation or pose taking frame-b coordinates to frame a is `a_from_b`
//! ([`Data::world_from_frame`]); a vector is `<quantity>_in_<frame>`
//! ([`BaseMotion::linear_acc_in_base`]). The per-frame arrays of [`Data`] hold each
//! frame's quantity in that frame.

pub mod kinematics;
mod rnea;
mod top_down;
pub mod trig;

pub use kinematics::{forward_kinematics, Pose};
pub use rnea::{rnea, RneaError};
pub use top_down::{rnea_top_down, TopDown, TopDownError};

use nalgebra::Vector3;

use crate::model::Model;

/// Standard gravity, m/s^2.
pub const STANDARD_GRAVITY: f64 = 9.81;

/// Motion of the frame a Newton–Euler pass starts at (its base), in that frame's
/// coordinates: frame 0 (the right foot) for [`rnea`], the root of a [`TopDown`] plan
/// (the pelvis) for [`rnea_top_down`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaseMotion {
    /// Linear acceleration of the base frame's origin minus gravity, m/s^2 (Craig's
    /// trick: gravity enters as an upward acceleration of the base; the paper's
    /// equation 8). For a flat right foot at rest, `(0, 9.81, 0)`.
    pub linear_acc_in_base: Vector3<f64>,
    /// rad/s
    pub angular_vel_in_base: Vector3<f64>,
    /// rad/s^2
    pub angular_acc_in_base: Vector3<f64>,
}

impl BaseMotion {
    /// A base at rest with gravity `gravity_in_base` (m/s^2, pointing down).
    pub fn at_rest(gravity_in_base: Vector3<f64>) -> Self {
        BaseMotion {
            linear_acc_in_base: -gravity_in_base,
            angular_vel_in_base: Vector3::zeros(),
            angular_acc_in_base: Vector3::zeros(),
        }
    }

    /// A flat right foot at rest: gravity `(0, -9.81, 0)` in frame 0.
    pub fn standing() -> Self {
        Self::at_rest(Vector3::new(0.0, -STANDARD_GRAVITY, 0.0))
    }

    /// From a measured free acceleration of the base (gravity removed) and gravity.
    pub fn from_free_acceleration(
        free_acc_in_base: Vector3<f64>,
        gravity_in_base: Vector3<f64>,
        angular_vel_in_base: Vector3<f64>,
        angular_acc_in_base: Vector3<f64>,
    ) -> Self {
        BaseMotion {
            linear_acc_in_base: free_acc_in_base - gravity_in_base,
            angular_vel_in_base,
            angular_acc_in_base,
        }
    }
}

/// A force and moment the environment exerts on one link (a hand on a box, a foot on
/// the ground), in that link's frame; the moment is about the frame origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExternalWrench {
    pub frame: usize,
    /// N
    pub force_in_frame: Vector3<f64>,
    /// N m
    pub moment_in_frame: Vector3<f64>,
}

/// Everything one inverse-dynamics call needs besides the model.
#[derive(Debug, Clone, PartialEq)]
pub struct State {
    /// Joint angles, rad, in the model's variable order.
    pub q: Vec<f64>,
    /// rad/s
    pub qd: Vec<f64>,
    /// rad/s^2
    pub qdd: Vec<f64>,
    /// Motion of the pass's base: frame 0 for [`rnea`], the plan's root for
    /// [`rnea_top_down`].
    pub base: BaseMotion,
    /// Mass carried in the hands, kg, split equally over the model's load frames.
    pub hand_load_kg: f64,
    /// Further external loads (capacity is kept between calls).
    pub external: Vec<ExternalWrench>,
}

impl State {
    /// Neutral pose, at rest, standing on a flat right foot.
    pub fn new(model: &Model) -> Self {
        let nv = model.nv();
        State {
            q: vec![0.0; nv],
            qd: vec![0.0; nv],
            qdd: vec![0.0; nv],
            base: BaseMotion::standing(),
            hand_load_kg: 0.0,
            external: Vec::with_capacity(4),
        }
    }
}

/// Per-call results, allocated once per model.
#[derive(Debug, Clone)]
pub struct Data {
    /// Each frame's DH theta at the last call's q, rad, and its sine and cosine.
    pub theta: Vec<f64>,
    pub sin_theta: Vec<f64>,
    pub cos_theta: Vec<f64>,
    /// Angular velocity of frame i, in frame i, rad/s.
    pub omega: Vec<Vector3<f64>>,
    /// Angular acceleration of frame i, in frame i, rad/s^2.
    pub omega_dot: Vec<Vector3<f64>>,
    /// Linear acceleration of the frame-i origin minus gravity, in frame i, m/s^2.
    pub acc: Vec<Vector3<f64>>,
    /// `f_i`: force exerted on link i by its parent, in frame i, N. For frame 0, the
    /// force the ground (or whatever holds the base) exerts on the base segment.
    pub force: Vec<Vector3<f64>>,
    /// `n_i`: moment exerted on link i by its parent about the frame-i origin, in
    /// frame i, N m.
    pub moment: Vec<Vector3<f64>>,
    /// Joint torques `n_i . z_i`, N m, in variable order.
    pub tau: Vec<f64>,
    /// The model's named anatomical outputs, N m, in `model.outputs` order.
    pub named: Vec<f64>,
    /// World pose of every frame (filled by [`forward_kinematics`]).
    pub world_from_frame: Vec<Pose>,
}

impl Data {
    pub fn new(model: &Model) -> Self {
        let n = model.n_frames();
        let z = Vector3::zeros();
        Data {
            theta: vec![0.0; n],
            sin_theta: vec![0.0; n],
            cos_theta: vec![1.0; n],
            omega: vec![z; n],
            omega_dot: vec![z; n],
            acc: vec![z; n],
            force: vec![z; n],
            moment: vec![z; n],
            tau: vec![0.0; model.nv()],
            named: vec![0.0; model.outputs.len()],
            world_from_frame: vec![Pose::identity(); n],
        }
    }

    /// Fills `theta`, `sin_theta`, `cos_theta` for joint angles `q` (rad).
    pub(crate) fn update_angles(&mut self, model: &Model, q: &[f64]) {
        for (t, link) in self.theta.iter_mut().zip(&model.links) {
            *t = link.theta(q);
        }
        trig::sin_cos_many(&self.theta, &mut self.sin_theta, &mut self.cos_theta);
    }

    /// `(cos, sin)` of frame i's DH theta after [`Data::update_angles`].
    #[inline]
    pub(crate) fn cos_sin(&self, i: usize) -> (f64, f64) {
        (self.cos_theta[i], self.sin_theta[i])
    }

    /// A named output by name (`l5s1_extension`), N m.
    pub fn named_output(&self, model: &Model, name: &str) -> Option<f64> {
        model.output_index(name).map(|i| self.named[i])
    }
}
