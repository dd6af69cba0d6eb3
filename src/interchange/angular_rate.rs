//! Angular rates derived from orientations, for tables that give none.

use ergostream_proto::{status, ImuFrame, N_SENSORS};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// Fills each sensor's angular velocity (sensor frame, rad/s) from its orientations:
/// the mean of the rotation vectors to the previous and the next sample over their
/// time spans (second-order accurate; one-sided at the ends of a run of samples). A
/// sample with neither neighbour keeps zero. Only samples marked
/// [`status::GYRO_DERIVED`].
pub fn derive_rates(frames: &mut [ImuFrame], rate_hz: f64) {
    let max_gap = 1.5 / rate_hz;
    for i in 0..N_SENSORS {
        let present = |f: &ImuFrame| f.valid_mask & (1 << i) != 0;
        let world_from_sensor = |f: &ImuFrame| {
            let [w, x, y, z] = f.samples[i].orientation_wxyz.map(f64::from);
            UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z))
        };
        // Rotation vector from a to b in a's (= b's) frame, per second.
        let rate = |a: &ImuFrame, b: &ImuFrame| -> Option<Vector3<f64>> {
            let dt = b.timestamp_ns.checked_sub(a.timestamp_ns)? as f64 * 1e-9;
            (present(a) && present(b) && dt > 0.0 && dt <= max_gap)
                .then(|| (world_from_sensor(a).inverse() * world_from_sensor(b)).scaled_axis() / dt)
        };
        for k in 0..frames.len() {
            if !present(&frames[k]) || frames[k].samples[i].status & status::GYRO_DERIVED == 0 {
                continue;
            }
            let before = k.checked_sub(1).and_then(|j| rate(&frames[j], &frames[k]));
            let after = frames.get(k + 1).and_then(|n| rate(&frames[k], n));
            let w = match (before, after) {
                (Some(a), Some(b)) => (a + b) / 2.0,
                (Some(a), None) | (None, Some(a)) => a,
                (None, None) => Vector3::zeros(),
            };
            frames[k].samples[i].gyro_sensor = [w.x as f32, w.y as f32, w.z as f32];
        }
    }
}
