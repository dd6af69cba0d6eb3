//! Orientation tables exchanged with other systems: `import` and `export`.
//!
//! Two table formats: OpenSim OpenSense `.sto` ([`formats::opensim`]) and CSV
//! ([`formats::orientation_csv`]). Both carry orientations; CSV may add angular rates
//! and free accelerations. Importing, a table's text (its byte-order mark skipped)
//! has its columns matched to our sensors ([`map`] files, [`columns`]), each row's
//! quaternions taken in its [`world`] convention ([`orientation`]), its rows numbered
//! ([`sequence`]) at the rate it shows or states ([`rate`]); where it has no angular
//! rates they are derived from the orientations (central differences on SO(3),
//! [`angular_rate`]) and marked [`status::GYRO_DERIVED`], so calibration, the live
//! filter and `run` have gyroscope rates to work with; free accelerations a table
//! lacks are zero (the feet taken as at rest) and marked [`status::NO_FREE_ACC`].
//! [`import()`] writes the frames as a session; [`export()`] writes a session as tables.
//!
//! [`status::GYRO_DERIVED`]: ergostream_proto::status::GYRO_DERIVED
//! [`status::NO_FREE_ACC`]: ergostream_proto::status::NO_FREE_ACC

pub mod angular_rate;
pub mod columns;
pub mod export;
pub mod formats;
pub mod import;
pub mod map;
pub mod orientation;
pub mod rate;
pub mod recording;
pub mod sequence;
pub mod stream;
pub mod world;

use ergostream_proto::ImuFrame;

pub use angular_rate::derive_rates;
pub use export::{export, ExportConfig, ExportError, ExportReport};
pub use import::{import, Format, ImportConfig, ImportError, ImportNotice, ImportReport};
pub use map::{parse_imu_mappings, parse_map, read_map, SensorMap};
pub use rate::RATE_RANGE_HZ;
pub use recording::{as_session, is_session, SessionInput};
pub use stream::{import_stream, FrameStream, StreamFacts};
pub use world::World;

/// A problem in an imported table, where it is.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}:{line}: {column}: {message}")]
pub struct TableError {
    pub file: String,
    pub line: usize,
    pub column: String,
    pub message: String,
}

impl TableError {
    /// Makes the errors of `file`: `(line, column, message)`; the column as an
    /// [`excerpt`](crate::support::files::excerpt) (it may be any text of the file).
    pub fn in_file(file: &str) -> impl Fn(usize, &str, String) -> TableError + '_ {
        move |line, column, message| TableError {
            file: file.into(),
            line,
            column: crate::support::files::excerpt(column).into_owned(),
            message,
        }
    }
}

/// An imported table: frames, the rate (Hz), the columns that name none of our
/// sensors, rows dropped as duplicates of the previous frame (closer together than one
/// period), the hand-load changes it gave (sensor time ns, kg), and whether
/// undecodable bytes were replaced (a number holding one is refused). Samples without
/// angular rates or free accelerations in the table are marked
/// [`ergostream_proto::status::GYRO_DERIVED`] (rates still to be derived:
/// [`derive_rates`]) and [`ergostream_proto::status::NO_FREE_ACC`].
#[derive(Debug, Clone)]
pub struct Imported {
    pub frames: Vec<ImuFrame>,
    pub hand_loads: Vec<(u64, f64)>,
    pub rate_hz: f64,
    pub ignored: Vec<String>,
    pub duplicate_rows: usize,
    pub replaced: bool,
}

/// The bounds of a table's angular rates (rad/s), free accelerations (m/s^2) and hand
/// loads (kg): the plausibility rule of every entry.
pub use ergostream_proto::plausible::{MAX_FREE_ACC_M_S2, MAX_HAND_LOAD_KG, MAX_RATE_RAD_S};

/// `text` without a leading UTF-8 byte-order mark.
pub(crate) fn without_bom(text: &str) -> &str {
    text.strip_prefix('\u{feff}').unwrap_or(text)
}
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
