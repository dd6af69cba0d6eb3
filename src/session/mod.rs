//! Recorded sessions: the `.ergo` file format, and what reads and writes it.
//!
//! - [`format`](mod@format): the file layout; a writer and a record-by-record reader.
//! - [`reader`]: a whole session in memory, the reader of every command that reads
//!   sessions ([`replay`], [`inspect`], `analyze`, [`interchange::export()`]).
//! - [`record`]: live streams into a file; [`replay`]: a file onto the live streams.
//! - [`inspect`]: a session's time span, gaps and dropouts.
//! - [`analyze`]: the pipeline over a session; [`outputs`] writes its tables
//!   ([`table`]), OpenSim files ([`opensim`]) and plot ([`plot`]).
//! - [`interchange`]: orientation tables of other systems ([`opensim`],
//!   [`orientation_csv`]) into sessions and back.

pub mod analyze;
pub mod format;
pub mod inspect;
pub mod interchange;
pub mod opensim;
pub mod orientation_csv;
pub mod outputs;
pub mod plot;
pub mod reader;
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
