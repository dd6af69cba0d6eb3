//! OpenSim files: OpenSense orientation tables (`.sto`, written from and read into IMU
//! frames) and an analysis' storage files (`joints.mot`: the named joint angles, in
//! degrees; `loads.sto`).
//!
//! The format: `key=value` header lines ending with `endheader`, then a tab-separated
//! table whose first column is `time` (s). In an orientation table the other columns
//! are IMUs, each cell a `w,x,y,z` quaternion (sensor to world); column names are
//! OpenSense body names, and other names can be mapped with a file of
//! `column = sensor` lines.

use std::io::{Read, Write};

use ergostream_proto::{ImuFrame, SensorSite};
use nalgebra::{Quaternion, UnitQuaternion};

use crate::interchange::columns::columns_to_sites;
pub use crate::interchange::columns::opensense_name;
use crate::interchange::orientation::set_orientation;
use crate::interchange::rate::choose_rate;
use crate::interchange::sequence::FrameSink;
use crate::interchange::{ImportError, Imported, TableError, World};
use crate::pipeline::row::Row;
use crate::support::files::{excerpt, LineReader};
use crate::support::table::TableWriter;

/// Writes the frames' orientations as an OpenSense `.sto`; missing samples are `nan`.
pub fn write_orientations(
    frames: &[ImuFrame],
    rate_hz: f64,
    world: World,
    out: &mut impl Write,
) -> std::io::Result<()> {
    writeln!(out, "DataRate={rate_hz:.6}")?;
    writeln!(out, "DataType=Quaternion")?;
    writeln!(out, "version=3")?;
    writeln!(out, "OpenSimVersion=4.1")?;
    writeln!(out, "endheader")?;
    let names: Vec<&str> = SensorSite::ALL.iter().map(|s| opensense_name(*s)).collect();
    writeln!(out, "time\t{}", names.join("\t"))?;
    let t0 = frames.first().map_or(0, |f| f.timestamp_ns);
    let file_from_world = world.file_from_world();
    for f in frames {
        write!(out, "{:.9}", f.timestamp_ns.saturating_sub(t0) as f64 * 1e-9)?;
        for (i, s) in f.samples.iter().enumerate() {
            if f.valid_mask & (1 << i) == 0 {
                write!(out, "\tnan,nan,nan,nan")?;
                continue;
            }
            let [w, x, y, z] = s.orientation_wxyz.map(f64::from);
            let q = file_from_world * UnitQuaternion::new_unchecked(Quaternion::new(w, x, y, z));
            write!(out, "\t{:.9},{:.9},{:.9},{:.9}", q.w, q.i, q.j, q.k)?;
        }
        writeln!(out)?;
    }
    Ok(())
}

/// Reads an OpenSense orientation `.sto` into IMU frames of `subject` (sensor time =
/// 1 s + the `time` column from its first row; sequence = that time x rate, so missing
/// rows are gaps). The rate: [`choose_rate`] of `rate_hz`, `DataRate` and the time
/// column. Angular rates are to be derived and free accelerations are unknown (see
/// [`Imported`]). Columns that name none of our sensors are ignored and listed. Lines
/// are read by a [`LineReader`] (at most [`crate::support::files::MAX_LINE_BYTES`] each).
pub fn read_orientations(
    input: impl Read,
    file: &str,
    world: World,
    map: &[(String, SensorSite)],
    subject: u32,
    rate_hz: Option<f64>,
) -> Result<Imported, ImportError> {
    let err = TableError::in_file(file);
    let mut lines = LineReader::new(input, file);
    let mut end_line = None;
    let mut stated = None;
    while let Some((line, l)) = lines.next_line()? {
        if l.trim() == "endheader" {
            end_line = Some(line);
            break;
        }
        if let Some(v) = l.trim().strip_prefix("DataRate=") {
            let r = v.trim().parse::<f64>().ok().filter(|r| r.is_finite() && *r > 0.0);
            stated = Some(r.ok_or_else(|| {
                err(
                    line,
                    "DataRate",
                    format!("`{}` is not a positive rate", excerpt(v)),
                )
            })?);
        }
    }
    let Some(end_line) = end_line else {
        return Err(err(1, "header", "no `endheader` line".into()).into());
    };
    let (header_line, columns): (usize, Vec<String>) = lines
        .next_line()?
        .map(|(i, h)| (i, h.split('\t').map(|c| c.trim().to_string()).collect()))
        .ok_or_else(|| err(end_line + 1, "header", "no column names after `endheader`".into()))?;
    let columns: Vec<&str> = columns.iter().map(String::as_str).collect();
    if columns.first() != Some(&"time") {
        return Err(err(
            header_line,
            columns.first().unwrap_or(&""),
            "the first column must be `time`".into(),
        )
        .into());
    }
    let (sites, ignored) = columns_to_sites(&columns[1..], map).map_err(|(c, site)| {
        err(
            header_line,
            c,
            format!("a second column for sensor {}", site.name()),
        )
    })?;
    if sites.iter().all(Option::is_none) {
        return Err(err(header_line, "header", "no column names one of our sensors".into()).into());
    }
    let mut sink = FrameSink::new(subject);
    while let Some((line, l)) = lines.next_line()? {
        if l.trim().is_empty() {
            continue;
        }
        let cells: Vec<&str> = l.split('\t').collect();
        if cells.len() != columns.len() {
            return Err(err(
                line,
                "row",
                format!("{} cells for {} columns", cells.len(), columns.len()),
            )
            .into());
        }
        let t: f64 = cells[0]
            .trim()
            .parse()
            .map_err(|_| err(line, "time", format!("`{}` is not a number", excerpt(cells[0]))))?;
        let mut f = sink.frame_at(t).map_err(|e| err(line, "time", e.to_string()))?;
        for (k, cell) in cells[1..].iter().enumerate() {
            let Some(site) = sites[k] else { continue };
            let column = columns[k + 1];
            let quaternion = || {
                err(
                    line,
                    column,
                    format!("`{}` is not a w,x,y,z quaternion", excerpt(cell)),
                )
            };
            let v: Vec<f64> = cell
                .split(',')
                .map(|x| x.trim().parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|_| quaternion())?;
            let wxyz: [f64; 4] = v.as_slice().try_into().map_err(|_| {
                err(
                    line,
                    column,
                    format!("`{}` has {} numbers, not 4", excerpt(cell), v.len()),
                )
            })?;
            set_orientation(&mut f, site, wxyz, world).map_err(|e| err(line, column, e.to_string()))?;
        }
        sink.push(t, f);
    }
    let rate_hz =
        choose_rate(rate_hz, stated, &sink.times()).map_err(|e| err(header_line, "time", e.to_string()))?;
    let (frames, duplicate_rows) = sink.finish(rate_hz);
    Ok(Imported {
        frames,
        rate_hz,
        ignored,
        duplicate_rows,
        hand_loads: Vec::new(),
        replaced: lines.replaced(),
    })
}

/// The header of a storage file `name` of `rows` rows and the named `columns` (the
/// first being `time`).
fn storage_header(name: &str, rows: usize, columns: &[&str], in_degrees: bool) -> String {
    format!(
        "{name}\nversion=1\nnRows={rows}\nnColumns={}\ninDegrees={}\nendheader\n{}",
        columns.len(),
        if in_degrees { "yes" } else { "no" },
        columns.join("\t")
    )
}

/// The header of an analysis' joint angles, `joints.mot`, of `rows` rows: time (s) and
/// one column per named angle (`angles`, in model order), degrees.
pub fn joint_angles_header(rows: usize, angles: &[&str]) -> String {
    let columns: Vec<&str> = std::iter::once("time").chain(angles.iter().copied()).collect();
    storage_header("joints", rows, &columns, true)
}

/// A row of `joints.mot`: time `t` in s, the named angles `angles_rad` in degrees.
pub fn joint_angles_row<W: Write>(
    t: &mut TableWriter<W>,
    time_s: f64,
    angles_rad: &[f64],
) -> std::io::Result<()> {
    t.num(time_s, 6);
    angles_rad.iter().for_each(|v| _ = t.num(v.to_degrees(), 6));
    t.end_row()
}

/// The header of an analysis' named joint loads, `loads.sto`, of `rows` rows: time
/// (s), one column per named output (`outputs`, N m) and the L5/S1 compression (N).
pub fn joint_loads_header(rows: usize, outputs: &[&str]) -> String {
    let columns: Vec<&str> = std::iter::once("time")
        .chain(outputs.iter().copied())
        .chain(["l5s1_compression_n"])
        .collect();
    storage_header("loads", rows, &columns, false)
}

/// A row of `loads.sto`: time in s since `t0_ns`, the named outputs, the compression.
pub fn joint_loads_row<W: Write>(t: &mut TableWriter<W>, r: &Row, t0_ns: u64) -> std::io::Result<()> {
    t.num(r.time_ns.saturating_sub(t0_ns) as f64 * 1e-9, 6);
    r.named.iter().for_each(|v| _ = t.num(*v, 6));
    t.num(r.compression_n, 3);
    t.end_row()
}
