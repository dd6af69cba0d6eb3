//! Recorded sessions: the `.ergo` file format and the commands that write, replay and
//! inspect it.

pub mod analyze;
pub mod format;
pub mod inspect;
pub mod interchange;
pub mod opensim;
pub mod orientation_csv;
pub mod plot;
pub mod record;
pub mod replay;
pub mod table;

/// Names of the sensors without a single sample in `frames`.
pub fn absent_sensors(frames: &[ergostream_proto::ImuFrame]) -> Vec<&'static str> {
    let seen = frames.iter().fold(0u32, |m, f| m | f.valid_mask);
    ergostream_proto::SensorSite::ALL
        .iter()
        .filter(|s| seen & (1 << **s as u32) == 0)
        .map(|s| s.name())
        .collect()
}
