//! Which way is up in a table's world frame.

use nalgebra::{UnitQuaternion, Vector3};

/// A table's world convention.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum World {
    /// Our convention: z up.
    ZUp,
    /// OpenSim's ground: y up (x unchanged, so file y = our z, file z = -our y).
    YUp,
}

impl World {
    pub const ALL: [World; 2] = [World::ZUp, World::YUp];

    /// The rotation from our world frame to the table's.
    pub fn file_from_world(self) -> UnitQuaternion<f64> {
        match self {
            World::ZUp => UnitQuaternion::identity(),
            World::YUp => UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -std::f64::consts::FRAC_PI_2),
        }
    }

    /// The name tables and the command line use: `z-up`, `y-up`.
    pub fn name(self) -> &'static str {
        match self {
            World::ZUp => "z-up",
            World::YUp => "y-up",
        }
    }

    /// The convention [`World::name`] gives, in any letter case.
    pub fn from_name(name: &str) -> Option<World> {
        World::ALL
            .into_iter()
            .find(|w| w.name().eq_ignore_ascii_case(name))
    }
}
