//! Recorded sessions: the `.ergo` file format, and what reads and writes it.
//!
//! - [`format`](mod@format): the file layout; a writer and a record-by-record reader.
//! - [`reader`]: a whole session in memory ([`replay`], [`interchange::export()`]);
//!   [`inspect`] and [`analyze`] read record by record, in bounded memory.
//! - [`record`]: live streams into a file; [`replay`]: a file onto the live streams.
//! - [`inspect`]: a session's time span, gaps, dropouts and what the frame checks of
//!   live ingest reject.
//! - [`analyze`]: the pipeline over a session; [`outputs`] writes its tables
//!   ([`table`]), OpenSim files ([`opensim`]) and plot ([`plot`]).
//! - [`interchange`]: orientation tables of other systems ([`opensim`],
//!   [`orientation_csv`]) into sessions and back; per-sensor vendor files
//!   ([`xsens_mt`], [`movella_dot`], read together by [`per_sensor`]) into sessions.

pub mod analyze;
pub mod format;
pub mod inspect;
pub mod interchange;
pub mod movella_dot;
pub mod mvnx;
pub mod opensim;
pub mod orientation_csv;
pub mod outputs;
pub mod per_sensor;
pub mod plot;
pub mod reader;
pub mod record;
pub mod replay;
pub mod report;
pub mod table;
pub mod xsens_mt;

/// Names of the sensors without a single sample in `frames`.
pub fn absent_sensors(frames: &[ergostream_proto::ImuFrame]) -> Vec<&'static str> {
    sensors_not_in(frames.iter().fold(0u32, |m, f| m | f.valid_mask))
}

/// Names of the sensors whose bit `seen` (a union of valid masks) lacks.
pub fn sensors_not_in(seen: u32) -> Vec<&'static str> {
    ergostream_proto::SensorSite::ALL
        .iter()
        .filter(|s| seen & (1 << **s as u32) == 0)
        .map(|s| s.name())
        .collect()
}
