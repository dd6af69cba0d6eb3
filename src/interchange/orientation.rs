//! A table's quaternion into a frame's sample.

use ergostream_proto::{status, ImuFrame, SensorSite, N_SENSORS};
use nalgebra::{Quaternion, UnitQuaternion};

use super::World;

/// Why a table quaternion is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum QuaternionError {
    #[error("a partly missing quaternion")]
    PartlyMissing,
    #[error("quaternion norm {0} is not 1")]
    NotUnit(f64),
}

/// Sets `site`'s orientation (sensor to our world) in `f` from a table quaternion
/// `wxyz` (sensor to the table's `world`), its rate and free acceleration marked as not
/// given ([`super::Imported`]); `Ok(false)` when all four components are NaN (a missing
/// sample).
pub(crate) fn set_orientation(
    f: &mut ImuFrame,
    site: SensorSite,
    wxyz: [f64; 4],
    world: World,
) -> Result<bool, QuaternionError> {
    match wxyz.iter().filter(|x| x.is_nan()).count() {
        0 => {}
        4 => return Ok(false),
        _ => return Err(QuaternionError::PartlyMissing),
    }
    let q = Quaternion::new(wxyz[0], wxyz[1], wxyz[2], wxyz[3]);
    let norm = q.norm();
    if !norm.is_finite() || (norm - 1.0).abs() > 1e-3 {
        return Err(QuaternionError::NotUnit(norm));
    }
    let q = world.file_from_world().inverse() * UnitQuaternion::from_quaternion(q);
    let i = site as usize;
    const { assert!(N_SENSORS <= 32) };
    f.samples[i].orientation_wxyz = [q.w as f32, q.i as f32, q.j as f32, q.k as f32];
    f.samples[i].status |= status::GYRO_DERIVED | status::NO_FREE_ACC;
    f.valid_mask |= 1 << i;
    Ok(true)
}
