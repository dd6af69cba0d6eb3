//! Forward kinematics: world poses of frames and segment centres of mass.

use nalgebra::{Matrix3, Vector3};

use super::Data;
use crate::model::Model;

/// A rigid transform `world_from_frame`: `p_world = rotation * p_frame + translation`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub rotation: Matrix3<f64>,
    /// m
    pub translation: Vector3<f64>,
}

impl Pose {
    pub fn identity() -> Self {
        Pose {
            rotation: Matrix3::identity(),
            translation: Vector3::zeros(),
        }
    }

    pub fn transform_point(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p + self.translation
    }
}

/// Fills `data.world_from_frame` for joint angles `q` (rad), with frame 0 placed in
/// the world by `world_from_frame0`.
pub fn forward_kinematics(model: &Model, data: &mut Data, q: &[f64], world_from_frame0: &Pose) {
    data.update_angles(model, q);
    data.world_from_frame[0] = *world_from_frame0;
    for i in 1..model.n_frames() {
        let link = &model.links[i];
        let cs = data.cos_sin(i);
        let world_from_parent = data.world_from_frame[link.parent];
        // world_from_i = world_from_parent parent_from_i, column by column.
        let parent_from_i = Matrix3::from_columns(&[
            link.to_parent(cs, &Vector3::x()),
            link.to_parent(cs, &Vector3::y()),
            link.to_parent(cs, &Vector3::z()),
        ]);
        data.world_from_frame[i] = Pose {
            rotation: world_from_parent.rotation * parent_from_i,
            translation: world_from_parent.transform_point(&link.parent_translation),
        };
    }
}

/// World position of every segment's centre of mass, after [`forward_kinematics`], m.
pub fn segment_coms_in_world<'a>(
    model: &'a Model,
    data: &'a Data,
) -> impl Iterator<Item = (&'a crate::model::Segment, Vector3<f64>)> + 'a {
    model
        .segments
        .iter()
        .map(|s| (s, data.world_from_frame[s.frame].transform_point(&s.com)))
}

/// Whole-body centre of mass in the world, after [`forward_kinematics`], m.
pub fn body_com_in_world(model: &Model, data: &Data) -> Vector3<f64> {
    let m = model.total_mass();
    segment_coms_in_world(model, data)
        .map(|(s, c)| c * s.mass)
        .sum::<Vector3<f64>>()
        / m
}
