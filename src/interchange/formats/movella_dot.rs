//! Movella DOT CSV exports: the file the DOT app writes per sensor; several files
//! aligned on their `SampleTimeFine` clocks (or, when the sensors were not
//! synchronised, on `StartTime` and `PacketCounter`) and read in lock-step by
//! [`super::per_sensor`].
//!
//! Written from the Movella "DOT User Manual" (data export):
//! - A preamble (`sep=,`, `DeviceTag:,<tag>` or `DeviceTag: <tag>`,
//!   `FirmwareVersion:`, `AppVersion:`, `SyncStatus:`, `OutputRate:,60Hz`,
//!   `StartTime:`, a copyright line, a blank line), read in any order with lines
//!   missing; the header row, which starts with `PacketCounter`, is required.
//! - Columns: `PacketCounter` (u32, one per sample at the output rate: a step of k is
//!   k − 1 lost packets), `SampleTimeFine` (µs, u32, wraps at 2^32 µs ≈ 71.6 min;
//!   steps of 8333 at 120 Hz), then the outputs chosen: `Quat_W, Quat_X, Quat_Y,
//!   Quat_Z` (sensor → global, z up) or `Euler_X, Euler_Y, Euler_Z` (degrees; X roll,
//!   Y pitch, Z yaw, R = Rz(Z)·Ry(Y)·Rx(X)), `FreeAcc_X..Z` (m/s², global, gravity
//!   removed), `Acc_X..Z` (m/s², sensor frame, gravity included), `Gyr_X..Z` (the
//!   manual's "angular velocity", deg/s in the export: converted to rad/s).
//! - A file's sensor: its device tag, else the MAC address in its name (the app names
//!   files `<tag>_<MAC>_<date>_<time>.csv`, and its default tag may be every
//!   sensor's), else its file stem (see `--map`).
//!
//! Alignment: the files share the clock after the app's synchronisation; frames are
//! the points of a grid at the clock's step per packet (over its first rows) from the
//! earliest first sample; a sample within a quarter period of a point belongs to it,
//! a point without a file's sample is that sensor's missing sample (a lost packet).
//! Clocks that share no instant were not synchronised: with one `StartTime` in every
//! file the files are aligned on it and the packet counter, with a warning. The
//! rate: `OutputRate`, else `SampleTimeFine`'s most common step per packet
//! ([`crate::interchange::rate::common_step`]), `--rate` overruling either within 5 %.

use std::f64::consts::PI;
use std::io::Read;

use super::per_sensor::{layout, parse_hz, ColumnNames, Preamble, Vendor, MAX_PREAMBLE_LINES};
use crate::interchange::{ImportError, TableError};
use crate::support::files::{excerpt, LineReader};

/// Movella DOT CSV export: comma-separated, `sep=,` / `DeviceTag` preamble; a
/// microsecond `SampleTimeFine` clock per sensor (files aligned by their clocks),
/// angular rates in deg/s.
pub static VENDOR: Vendor = Vendor {
    name: "movella-dot",
    extension: "csv",
    looks: "with a `sep=,` or `DeviceTag` preamble",
    tick_s: 1e-6,
    gyro_scale: PI / 180.0,
    separator: ',',
    columns: &COLUMNS,
    counter_modulus: 1 << 32,
    clock_modulus: 1 << 32,
    aligns_by_counter: false,
    rate_line: "OutputRate",
    looks_like,
    read_preamble,
};

fn looks_like(head: &str) -> bool {
    let mut lines = head
        .lines()
        .map(|l| l.trim_start_matches('\u{feff}').trim())
        .take(16)
        .peekable();
    lines.peek().is_some_and(|l| l.starts_with("sep=")) || lines.any(|l| l.starts_with("DeviceTag"))
}

pub(crate) const COLUMNS: ColumnNames = ColumnNames {
    counter: "PacketCounter",
    clock: "SampleTimeFine",
    quaternion: ["Quat_W", "Quat_X", "Quat_Y", "Quat_Z"],
    euler: ["Euler_X", "Euler_Y", "Euler_Z"],
    matrix: false,
    acc: ["Acc_X", "Acc_Y", "Acc_Z"],
    free_acc: ["FreeAcc_X", "FreeAcc_Y", "FreeAcc_Z"],
    gyro: ["Gyr_X", "Gyr_Y", "Gyr_Z"],
};

/// The value of preamble line `line` if it is field `key` (`key:,value`, `key: value`).
fn field<'a>(line: &'a str, key: &str) -> Option<&'a str> {
    let v = line.strip_prefix(key)?.trim_start();
    let v = v.strip_prefix(':').unwrap_or(v);
    Some(v.trim().trim_start_matches(',').trim_end_matches(',').trim())
}

/// Reads the preamble and the header row; the clock is required.
fn read_preamble(lines: &mut LineReader<Box<dyn Read>>, file: &str) -> Result<Preamble, ImportError> {
    let err = TableError::in_file(file);
    let (mut tag, mut rate, mut start, mut sync) = (None, None, None, None);
    let mut count = 0;
    while let Some((line, text)) = lines.next_line()? {
        let t = text.trim();
        count += 1;
        if count > MAX_PREAMBLE_LINES {
            return Err(err(
                line,
                "header",
                format!("no `PacketCounter,…` header row in the first {MAX_PREAMBLE_LINES} lines"),
            )
            .into());
        }
        if let Some(sep) = t.strip_prefix("sep=") {
            if sep.trim() != "," {
                return Err(err(
                    line,
                    "sep",
                    format!("`{}`: only comma-separated exports are read", excerpt(t)),
                )
                .into());
            }
            continue;
        }
        let present = |v: &str| (!v.is_empty()).then(|| v.to_string());
        if let Some(v) = field(t, "DeviceTag") {
            tag = present(v);
            continue;
        }
        if let Some(v) = field(t, "OutputRate") {
            let r = parse_hz(v).ok_or_else(|| {
                err(
                    line,
                    "OutputRate",
                    format!("`{}` is not a rate in Hz", excerpt(v)),
                )
            })?;
            rate = Some((r, line));
            continue;
        }
        if let Some(v) = field(t, "StartTime") {
            start = present(v).map(|v| (v, line));
            continue;
        }
        if let Some(v) = field(t, "SyncStatus") {
            sync = present(v);
            continue;
        }
        if !t.starts_with("PacketCounter") {
            continue;
        }
        let layout = layout(&VENDOR, text, line, file)?;
        if layout.clock.is_none() {
            return Err(err(
                line,
                "SampleTimeFine",
                "no such column: the files are synchronised on it".into(),
            )
            .into());
        }
        return Ok(Preamble {
            rate,
            tag,
            start,
            sync,
            header_line: line,
            layout,
        });
    }
    Err(err(
        lines.line().max(1),
        "header",
        "the file ends before its `PacketCounter,…` header row".into(),
    )
    .into())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn preamble(text: &str) -> Result<Preamble, ImportError> {
        let input: Box<dyn Read> = Box::new(std::io::Cursor::new(text.as_bytes().to_vec()));
        read_preamble(&mut LineReader::new(input, "t.csv"), "t.csv")
    }

    #[test]
    fn the_preamble_states_the_rate_the_start_and_the_sync() {
        for rate in ["OutputRate:,60Hz", "OutputRate: 60Hz", "OutputRate:,60 Hz,"] {
            let p = preamble(&format!(
                "DeviceTag: Xsens DOT\nSyncStatus:,Synced\n{rate}\nStartTime:,2021-03-01 17:05:05\n\nPacketCounter,SampleTimeFine,Quat_W,Quat_X,Quat_Y,Quat_Z\n"
            ))
            .unwrap();
            assert_eq!(p.rate, Some((60.0, 3)), "{rate}");
            assert_eq!(p.tag.as_deref(), Some("Xsens DOT"));
            assert_eq!(p.sync.as_deref(), Some("Synced"));
            assert_eq!(p.start, Some(("2021-03-01 17:05:05".to_string(), 4)));
            assert_eq!(p.header_line, 6);
        }
        let e =
            preamble("sep=,\nOutputRate:,fast\nPacketCounter,SampleTimeFine,Quat_W,Quat_X,Quat_Y,Quat_Z\n")
                .unwrap_err()
                .to_string();
        assert_eq!(e, "t.csv:2: OutputRate: `fast` is not a rate in Hz");
    }
}
