//! Orientation CSV: the table layout `import` reads from other systems and `export
//! --csv` writes.
//!
//! Comma-separated, one header row, `#` lines are comments; comments before the header
//! may state the frame rate `# rate_hz=R` (`--rate` overrules it; without either, the
//! time column gives it) and the world convention `# world=z-up|y-up` (`--world`
//! overrules it; default z-up). Columns, in any order:
//! - `time_s` (or `time`): seconds, increasing (counted from the first row, so epoch
//!   times work);
//! - per sensor, `<sensor>_qw`, `_qx`, `_qy`, `_qz`: the unit quaternion rotating
//!   sensor coordinates into the world frame (all four required);
//! - optionally `<sensor>_gx`, `_gy`, `_gz`: angular velocity, sensor frame, rad/s
//!   (three empty cells: not given for that sample, derived at import);
//! - optionally `<sensor>_ax`, `_ay`, `_az`: free acceleration (gravity removed),
//!   world frame, m/s^2 (three empty cells: not given, zero);
//! - optionally `hand_load_kg`: the mass held in both hands from this row on, kg
//!   (an empty cell keeps the previous value).
//!
//! `<sensor>` is one of our sensor names (`right_foot`, ..., `proto/README.md`), an
//! OpenSense name (`calcn_r_imu`) or a name from the map file. An empty or `nan` cell
//! in a quaternion marks the sample missing. Other columns are ignored and listed.

use std::io::Read;

use ergostream_proto::{status, ImuFrame, SensorSite, N_SENSORS};
use nalgebra::Vector3;

use crate::interchange::columns::site_named;
use crate::interchange::orientation::set_orientation;
use crate::interchange::rate::choose_rate;
use crate::interchange::sequence::FrameSink;
use crate::interchange::{
    ImportError, Imported, TableError, World, MAX_FREE_ACC_M_S2, MAX_HAND_LOAD_KG, MAX_RATE_RAD_S,
};
use crate::support::files::{excerpt, LineReader, ReadError};
use crate::support::table::TableWriter;

/// Column suffixes: quaternion, angular velocity, free acceleration.
const QUATERNION: [&str; 4] = ["qw", "qx", "qy", "qz"];
const RATE: [&str; 3] = ["gx", "gy", "gz"];
const FREE_ACC: [&str; 3] = ["ax", "ay", "az"];

/// Where one sensor's values sit in a row.
#[derive(Debug, Clone, Copy)]
struct SensorColumns {
    site: SensorSite,
    q: [usize; 4],
    rate: Option<[usize; 3]>,
    free_acc: Option<[usize; 3]>,
}

/// Columns of one sensor prefix, by suffix; `usize::MAX` where absent.
#[derive(Debug, Clone, Copy)]
struct Found {
    q: [usize; 4],
    rate: [usize; 3],
    free_acc: [usize; 3],
}

/// Reads an orientation CSV into IMU frames of `subject` (sensor time = `time_s` plus
/// 1 s; sequence = time x rate). The rate: [`choose_rate`] of `rate_hz`, the
/// `# rate_hz=` comment and the time column. Lines are read by a [`LineReader`] (at
/// most [`crate::support::files::MAX_LINE_BYTES`] each).
pub fn read(
    input: impl Read,
    file: &str,
    world: Option<World>,
    map: &[(String, SensorSite)],
    subject: u32,
    rate_hz: Option<f64>,
) -> Result<Imported, ImportError> {
    let err = TableError::in_file(file);
    let mut lines = LineReader::new(input, file);
    // Comment lines before the header may state the rate and the world convention;
    // blank lines are skipped. The header line goes back to the CSV reader.
    let (mut stated, mut stated_world) = (None, None);
    let mut header_line = None;
    while let Some((i, l)) = lines.next_line()? {
        if l.trim().is_empty() {
            continue;
        }
        if !l.starts_with('#') {
            header_line = Some(i);
            lines.unread();
            break;
        }
        let l = l.trim_start_matches('#').trim();
        if let Some(v) = l.strip_prefix("rate_hz=") {
            let r = v.trim().parse::<f64>().ok().filter(|r| r.is_finite() && *r > 0.0);
            stated =
                Some(r.ok_or_else(|| err(i, "rate_hz", format!("`{}` is not a positive rate", excerpt(v))))?);
        }
        if let Some(v) = l.strip_prefix("world=") {
            let w = World::from_name(v.trim());
            stated_world =
                Some(w.ok_or_else(|| err(i, "world", format!("`{}` is not z-up or y-up", excerpt(v))))?);
        }
    }
    let header_line = header_line.unwrap_or(lines.line() + 1);
    // The CSV reader counts lines from the header.
    let line_of = |p: Option<&csv::Position>| p.map_or(header_line, |p| header_line + p.line() as usize - 1);
    let mut reader = csv::ReaderBuilder::new()
        .comment(Some(b'#'))
        .trim(csv::Trim::All)
        .from_reader(lines);
    let csv_error = |e: csv::Error| -> ImportError {
        match ReadError::from_csv(e, file) {
            Ok(read) => read.into(),
            Err(e) => {
                let line = line_of(e.position());
                match e.kind() {
                    csv::ErrorKind::UnequalLengths {
                        expected_len, len, ..
                    } => err(line, "row", format!("{len} cells for {expected_len} columns")),
                    _ => err(line, "row", e.to_string()),
                }
                .into()
            }
        }
    };
    let header = reader.headers().map_err(csv_error)?.clone();
    let columns: Vec<&str> = header.iter().collect();
    let time = columns
        .iter()
        .position(|c| *c == "time_s" || *c == "time")
        .ok_or_else(|| err(header_line, "header", "no `time_s` column".into()))?;
    let mut found: Vec<(SensorSite, &str, Found)> = Vec::new();
    let mut ignored = Vec::new();
    let load = columns.iter().position(|c| *c == "hand_load_kg");
    for (k, c) in columns.iter().enumerate() {
        if k == time || Some(k) == load {
            continue;
        }
        let parsed = c.rsplit_once('_').and_then(|(prefix, suffix)| {
            let site = site_named(prefix, map)?;
            let slot = |list: &[&str]| list.iter().position(|s| *s == suffix);
            Some((site, prefix, slot(&QUATERNION), slot(&RATE), slot(&FREE_ACC)))
        });
        let Some((site, prefix, q, g, a)) =
            parsed.filter(|p| p.2.is_some() || p.3.is_some() || p.4.is_some())
        else {
            ignored.push(c.to_string());
            continue;
        };
        let i = match found.iter().position(|f| f.0 == site) {
            Some(i) if found[i].1 != prefix => {
                return Err(err(
                    header_line,
                    c,
                    format!("sensor {} already has columns `{}_*`", site.name(), found[i].1),
                )
                .into())
            }
            Some(i) => i,
            None => {
                let none = Found {
                    q: [usize::MAX; 4],
                    rate: [usize::MAX; 3],
                    free_acc: [usize::MAX; 3],
                };
                found.push((site, prefix, none));
                found.len() - 1
            }
        };
        let f = &mut found[i].2;
        let slot = match (q, g, a) {
            (Some(j), ..) => &mut f.q[j],
            (_, Some(j), _) => &mut f.rate[j],
            (.., Some(j)) => &mut f.free_acc[j],
            _ => unreachable!("filtered above"),
        };
        if *slot != usize::MAX {
            return Err(err(header_line, c, "a second column of this name".into()).into());
        }
        *slot = k;
    }
    let mut sensors = Vec::new();
    for (site, prefix, f) in &found {
        let missing = |slots: &[usize], names: &[&str]| {
            slots
                .iter()
                .zip(names)
                .find(|(s, _)| **s == usize::MAX)
                .map(|(_, n)| format!("{prefix}_{n}"))
        };
        if let Some(m) = missing(&f.q, &QUATERNION) {
            return Err(err(
                header_line,
                &m,
                format!("missing: sensor {} needs all of _qw, _qx, _qy, _qz", site.name()),
            )
            .into());
        }
        let optional =
            |slots: [usize; 3], names: &[&str], what: &str| -> Result<Option<[usize; 3]>, TableError> {
                if slots.iter().all(|s| *s == usize::MAX) {
                    return Ok(None);
                }
                match missing(&slots, names) {
                    Some(m) => Err(err(
                        header_line,
                        &m,
                        format!("missing: {what} needs all three axes"),
                    )),
                    None => Ok(Some(slots)),
                }
            };
        sensors.push(SensorColumns {
            site: *site,
            q: f.q,
            rate: optional(f.rate, &RATE, "the angular velocity")?,
            free_acc: optional(f.free_acc, &FREE_ACC, "the free acceleration")?,
        });
    }
    if sensors.is_empty() {
        return Err(err(header_line, "header", "no column names one of our sensors".into()).into());
    }

    let world = world.or(stated_world).unwrap_or(World::ZUp);
    let number = |r: &csv::StringRecord, k: usize, line: usize| -> Result<f64, TableError> {
        let cell = &r[k];
        if cell.is_empty() {
            return Ok(f64::NAN);
        }
        cell.parse()
            .map_err(|_| err(line, columns[k], format!("`{}` is not a number", excerpt(cell))))
    };
    let world_from_file = world.file_from_world().inverse();
    let mut sink = FrameSink::new(subject);
    let mut hand_loads: Vec<(u64, f64)> = Vec::new();
    for r in reader.records() {
        let r = r.map_err(csv_error)?;
        let line = line_of(r.position());
        let t: f64 = r[time].parse().map_err(|_| {
            err(
                line,
                columns[time],
                format!("`{}` is not a number", excerpt(&r[time])),
            )
        })?;
        let mut f = sink
            .frame_at(t)
            .map_err(|e| err(line, columns[time], e.to_string()))?;
        if let Some(k) = load {
            let kg = number(&r, k, line)?;
            if !kg.is_nan() {
                if !(0.0..=MAX_HAND_LOAD_KG).contains(&kg) {
                    return Err(err(
                        line,
                        columns[k],
                        format!(
                            "`{}` is not a hand load in kg (0-{MAX_HAND_LOAD_KG})",
                            excerpt(&r[k])
                        ),
                    )
                    .into());
                }
                if hand_loads.last().is_none_or(|l| l.1 != kg) {
                    hand_loads.push((f.timestamp_ns, kg));
                }
            }
        }
        for s in &sensors {
            let mut wxyz = [0.0; 4];
            for (v, &k) in wxyz.iter_mut().zip(&s.q) {
                *v = number(&r, k, line)?;
            }
            if !set_orientation(&mut f, s.site, wxyz, world)
                .map_err(|e| err(line, columns[s.q[0]], e.to_string()))?
            {
                continue;
            }
            // A vector of three cells: all empty = not given for this sample.
            let vector = |cols: [usize; 3], max: f64| -> Result<Option<Vector3<f64>>, TableError> {
                let mut v = Vector3::zeros();
                for (x, k) in v.iter_mut().zip(cols) {
                    *x = number(&r, k, line)?;
                }
                if v.iter().all(|x| x.is_nan()) {
                    return Ok(None);
                }
                for (x, k) in v.iter().zip(cols) {
                    if x.is_nan() {
                        return Err(err(
                            line,
                            columns[k],
                            "missing (give all three axes or none)".into(),
                        ));
                    }
                    if x.abs() > max {
                        return Err(err(
                            line,
                            columns[k],
                            format!("`{}` is beyond ±{max}", excerpt(&r[k])),
                        ));
                    }
                }
                Ok(Some(v))
            };
            let sample = &mut f.samples[s.site as usize];
            if let Some(v) = s.rate.map(|c| vector(c, MAX_RATE_RAD_S)).transpose()?.flatten() {
                sample.gyro_sensor = v.map(|x| x as f32).into();
                sample.status &= !status::GYRO_DERIVED;
            }
            if let Some(v) = s
                .free_acc
                .map(|c| vector(c, MAX_FREE_ACC_M_S2))
                .transpose()?
                .flatten()
            {
                sample.free_acc_world = (world_from_file * v).map(|x| x as f32).into();
                sample.status &= !status::NO_FREE_ACC;
            }
        }
        sink.push(t, f);
    }
    let rate_hz = choose_rate(rate_hz, stated, &sink.times())
        .map_err(|e| err(header_line, columns[time], e.to_string()))?;
    let (frames, duplicate_rows) = sink.finish(rate_hz);
    Ok(Imported {
        frames,
        rate_hz,
        ignored,
        duplicate_rows,
        hand_loads,
        replaced: reader.get_ref().replaced(),
    })
}

/// Writes the frames as an orientation CSV (our sensor names; quaternions, angular
/// velocities and free accelerations; a missing sample is empty cells) with the hand
/// load of each frame from the time-ordered `loads` changes (sensor time ns, kg).
pub fn write(
    frames: &[ImuFrame],
    loads: &[(u64, f64)],
    rate_hz: f64,
    world: World,
    out: impl std::io::Write,
) -> std::io::Result<()> {
    let mut header = vec!["time_s".to_string(), "hand_load_kg".to_string()];
    for site in SensorSite::ALL {
        for suffix in QUATERNION.iter().chain(&RATE).chain(&FREE_ACC) {
            header.push(format!("{}_{suffix}", site.name()));
        }
    }
    let mut t = TableWriter::new(out, b',');
    t.line(&format!("# rate_hz={rate_hz}"))?;
    t.line(&format!("# world={}", world.name()))?;
    t.line(&header.join(","))?;
    let t0 = frames.first().map_or(0, |f| f.timestamp_ns);
    let file_from_world = world.file_from_world();
    for f in frames {
        let i = loads.partition_point(|l| l.0 <= f.timestamp_ns);
        t.num(f.timestamp_ns.saturating_sub(t0) as f64 * 1e-9, 9)
            .num(i.checked_sub(1).map_or(0.0, |i| loads[i].1), 3);
        for i in 0..N_SENSORS {
            if f.valid_mask & (1 << i) == 0 {
                (0..10).for_each(|_| _ = t.text(""));
                continue;
            }
            let s = &f.samples[i];
            let [w, x, y, z] = s.orientation_wxyz.map(f64::from);
            let q = file_from_world
                * nalgebra::UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(w, x, y, z));
            let a = file_from_world * Vector3::from(s.free_acc_world.map(f64::from));
            for v in [q.w, q.i, q.j, q.k] {
                t.num(v, 9);
            }
            // Rates derived and accelerations unknown at import are not written as data.
            let write = |t: &mut TableWriter<_>, v: [f64; 3], given: bool| {
                for x in v {
                    if given {
                        t.num(x, 6);
                    } else {
                        t.text("");
                    }
                }
            };
            write(
                &mut t,
                s.gyro_sensor.map(f64::from),
                s.status & status::GYRO_DERIVED == 0,
            );
            write(&mut t, a.into(), s.status & status::NO_FREE_ACC == 0);
        }
        t.end_row()?;
    }
    t.finish().map(drop)
}
