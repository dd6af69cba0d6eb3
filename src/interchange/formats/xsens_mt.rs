//! Xsens MT Manager (MT Software Suite) text exports: one tab-separated file per
//! sensor, as OpenSim's `XsensDataReader` reads them; read in lock-step by
//! [`super::per_sensor`].
//!
//! Written from the Xsens "MT Manager User Manual" (the export) and the "MT Low Level
//! Communication Protocol" documentation (the data and their units):
//! - `//` lines first (`// Update Rate: 100.0Hz`, `// Filter Profile: …`, `// Firmware
//!   Version: …`); newer exports may lack the rate line. Then a tab-separated header
//!   row, then one row per packet, lines ending in CR LF or LF. MT Manager writes
//!   every column it was asked for, so time columns (`SampleTimeFine`, `Year` …
//!   `UTC_Valid`) may be there with every cell empty: a column empty on every row is
//!   taken as absent (so without `SampleTimeFine` values the rate comes from the
//!   `Update Rate` line or `--rate`), and a cell empty in some rows is a missing value
//!   (a row without its `PacketCounter` cannot be placed: skipped and counted).
//! - `PacketCounter`: u16, wraps at 65 536; the files of one recording share it, and
//!   they are aligned on it. `SampleTimeFine`: u32 in 10 kHz ticks (100 µs).
//! - Orientation, sensor → global (ENU, z up): `Quat_q0..q3` (scalar first), or
//!   `Mat[i][j]` = row i, column j of R_GS, written column by column (`Mat[1][1]
//!   Mat[2][1] Mat[3][1] Mat[1][2] …`; matched by name), or `Roll`, `Pitch`, `Yaw` in
//!   degrees, R = Rz(yaw)·Ry(pitch)·Rx(roll).
//! - `Acc_X/Y/Z`: m/s², sensor frame, gravity included (at rest row 3 of R_GS·Acc ≈
//!   +9.81). `FreeAcc_X/Y/Z`: m/s², global frame, gravity removed. `Gyr_X/Y/Z`: rad/s,
//!   sensor frame.
//! - Files are named `<prefix>_<sensor id>.txt` (`MT_012005D6_031-001_00B421E6.txt`);
//!   the id is the stem's part after its last `_`.
//!
//! The rate: the `// Update Rate` line, else `--rate`, else the `SampleTimeFine`
//! clock of the first rows; a stated rate more than 5 % from the clock's is an error
//! naming both, and with neither line nor clock `--rate` is required.

use std::io::Read;

use super::per_sensor::{layout, parse_hz, ColumnNames, Preamble, Vendor, MAX_PREAMBLE_LINES};
use crate::interchange::{ImportError, TableError};
use crate::support::files::{excerpt, LineReader};

/// Xsens MT Manager text export: tab-separated, `//` header lines; one
/// `SampleTimeFine` clock at 10 kHz shared by the sensors of one recording, angular
/// rates in rad/s.
pub static VENDOR: Vendor = Vendor {
    name: "xsens-mt",
    extension: "txt",
    looks: "starting with `//` lines or a `PacketCounter` header",
    tick_s: 1e-4,
    gyro_scale: 1.0,
    separator: '\t',
    columns: &COLUMNS,
    counter_modulus: 1 << 16,
    clock_modulus: 1 << 32,
    aligns_by_counter: true,
    rate_line: "Update Rate",
    looks_like,
    read_preamble,
};

fn looks_like(head: &str) -> bool {
    head.lines()
        .map(|l| l.trim_start_matches('\u{feff}').trim())
        .find(|l| !l.is_empty())
        .is_some_and(|l| l.starts_with("//") || l.starts_with("PacketCounter\t"))
}

pub(crate) const COLUMNS: ColumnNames = ColumnNames {
    counter: "PacketCounter",
    clock: "SampleTimeFine",
    quaternion: ["Quat_q0", "Quat_q1", "Quat_q2", "Quat_q3"],
    euler: ["Roll", "Pitch", "Yaw"],
    matrix: true,
    acc: ["Acc_X", "Acc_Y", "Acc_Z"],
    free_acc: ["FreeAcc_X", "FreeAcc_Y", "FreeAcc_Z"],
    gyro: ["Gyr_X", "Gyr_Y", "Gyr_Z"],
};

/// Reads the `//` lines and the header row; the packet counter is required.
fn read_preamble(lines: &mut LineReader<Box<dyn Read>>, file: &str) -> Result<Preamble, ImportError> {
    let err = TableError::in_file(file);
    let mut rate = None;
    let mut count = 0;
    while let Some((line, text)) = lines.next_line()? {
        let t = text.trim();
        if t.is_empty() {
            continue;
        }
        count += 1;
        if count > MAX_PREAMBLE_LINES {
            return Err(err(
                line,
                "header",
                format!("no header row in the first {MAX_PREAMBLE_LINES} lines"),
            )
            .into());
        }
        if let Some(comment) = t.strip_prefix("//") {
            if let Some(v) = comment.trim().strip_prefix("Update Rate:") {
                let v = v.trim();
                let r = parse_hz(v);
                rate = Some((
                    r.ok_or_else(|| {
                        err(
                            line,
                            "Update Rate",
                            format!("`{}` is not a rate in Hz", excerpt(v)),
                        )
                    })?,
                    line,
                ));
            }
            continue;
        }
        let layout = layout(&VENDOR, text, line, file)?;
        if layout.counter.is_none() {
            return Err(err(
                line,
                "PacketCounter",
                "no such column: the files are aligned on it".into(),
            )
            .into());
        }
        return Ok(Preamble {
            rate,
            tag: None,
            start: None,
            sync: None,
            header_line: line,
            layout,
        });
    }
    Err(err(
        lines.line().max(1),
        "header",
        "the file ends before its header row".into(),
    )
    .into())
}
