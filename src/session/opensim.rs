//! OpenSim OpenSense orientation files (`.sto`): export a session's sensor
//! orientations, import them as a session.
//!
//! The format: `key=value` header lines ending with `endheader`, then a tab-separated
//! table whose first column is `time` (s) and whose other columns are IMUs, each cell
//! a `w,x,y,z` quaternion (sensor to world). Column names are OpenSense body names;
//! other names can be mapped with a file of `column = sensor` lines.

use std::io::Write;

use ergostream_proto::{ImuFrame, SensorSite, N_SENSORS};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// OpenSense column name of each of our sensors (chest has none in OpenSense; ours is
/// `sternum_imu`).
pub fn opensense_name(site: SensorSite) -> &'static str {
    match site {
        SensorSite::RightFoot => "calcn_r_imu",
        SensorSite::LeftFoot => "calcn_l_imu",
        SensorSite::RightLowerLeg => "tibia_r_imu",
        SensorSite::LeftLowerLeg => "tibia_l_imu",
        SensorSite::RightUpperLeg => "femur_r_imu",
        SensorSite::LeftUpperLeg => "femur_l_imu",
        SensorSite::Waist => "pelvis_imu",
        SensorSite::T3 => "torso_imu",
        SensorSite::RightHand => "hand_r_imu",
        SensorSite::LeftHand => "hand_l_imu",
        SensorSite::RightLowerArm => "radius_r_imu",
        SensorSite::LeftLowerArm => "radius_l_imu",
        SensorSite::RightUpperArm => "humerus_r_imu",
        SensorSite::LeftUpperArm => "humerus_l_imu",
        SensorSite::Chest => "sternum_imu",
        SensorSite::Head => "head_imu",
    }
}

/// Which way is up in the file's world frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum World {
    /// Our convention: z up.
    ZUp,
    /// OpenSim's ground: y up (x unchanged, so file y = our z, file z = -our y).
    YUp,
}

impl World {
    /// `file_R_ours`.
    fn file_from_ours(self) -> UnitQuaternion<f64> {
        match self {
            World::ZUp => UnitQuaternion::identity(),
            World::YUp => UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -std::f64::consts::FRAC_PI_2),
        }
    }
}

/// A problem in an `.sto` file, where it is.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}:{line}: {column}: {message}")]
pub struct StoError {
    pub file: String,
    pub line: usize,
    pub column: String,
    pub message: String,
}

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
    let rot = world.file_from_ours();
    for f in frames {
        write!(out, "{:.9}", f.timestamp_ns.saturating_sub(t0) as f64 * 1e-9)?;
        for (i, s) in f.samples.iter().enumerate() {
            if f.valid_mask & (1 << i) == 0 {
                write!(out, "\tnan,nan,nan,nan")?;
                continue;
            }
            let [w, x, y, z] = s.orientation_wxyz.map(f64::from);
            let q = rot * UnitQuaternion::new_unchecked(Quaternion::new(w, x, y, z));
            write!(out, "\t{:.9},{:.9},{:.9},{:.9}", q.w, q.i, q.j, q.k)?;
        }
        writeln!(out)?;
    }
    Ok(())
}

/// Column-name overrides: lines `column = sensor` (sensor as `SensorSite::name`, e.g.
/// `right_foot`); `#` starts a comment.
pub fn parse_map(text: &str, file: &str) -> Result<Vec<(String, SensorSite)>, StoError> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let err = |column: &str, message: String| StoError {
            file: file.into(),
            line: i + 1,
            column: column.into(),
            message,
        };
        let (col, sensor) = line
            .split_once('=')
            .ok_or_else(|| err(line, "expected `column = sensor`".into()))?;
        let (col, sensor) = (col.trim(), sensor.trim());
        let site = SensorSite::ALL
            .into_iter()
            .find(|s| s.name() == sensor)
            .ok_or_else(|| err(col, format!("unknown sensor `{sensor}`")))?;
        out.push((col.to_string(), site));
    }
    Ok(out)
}

/// An imported table: frames, the `DataRate` (Hz, 100 when the header has none), the
/// columns that name none of our sensors, and rows dropped as duplicates of the
/// previous frame (closer together than one period).
#[derive(Debug, Clone)]
pub struct Imported {
    pub frames: Vec<ImuFrame>,
    pub rate_hz: f64,
    pub ignored: Vec<String>,
    pub duplicate_rows: usize,
}

/// Reads an OpenSense orientation `.sto` into IMU frames of `subject` (sensor time =
/// the `time` column plus 1 s; sequence = time x `DataRate`, so missing rows are gaps;
/// free acceleration and angular rates unknown: zero). Columns that name none of our sensors are ignored and listed.
pub fn read_orientations(
    text: &str,
    file: &str,
    world: World,
    map: &[(String, SensorSite)],
    subject: u32,
) -> Result<Imported, StoError> {
    let err = |line: usize, column: &str, message: String| StoError {
        file: file.into(),
        line,
        column: column.into(),
        message,
    };
    let mut lines = text.lines().enumerate();
    let mut saw_end = false;
    let mut rate_hz = 100.0;
    for (i, l) in lines.by_ref() {
        if l.trim() == "endheader" {
            saw_end = true;
            break;
        }
        if let Some(v) = l.trim().strip_prefix("DataRate=") {
            rate_hz = v
                .trim()
                .parse::<f64>()
                .ok()
                .filter(|r| r.is_finite() && *r > 0.0)
                .ok_or_else(|| err(i + 1, "DataRate", format!("`{v}` is not a positive rate")))?;
        }
    }
    if !saw_end {
        return Err(err(1, "header", "no `endheader` line".into()));
    }
    let (header_line, header) = lines
        .next()
        .ok_or_else(|| err(0, "header", "no column names after `endheader`".into()))?;
    let columns: Vec<&str> = header.split('\t').map(str::trim).collect();
    if columns.first() != Some(&"time") {
        return Err(err(
            header_line + 1,
            columns.first().unwrap_or(&""),
            "the first column must be `time`".into(),
        ));
    }
    let mut sites: Vec<Option<SensorSite>> = Vec::new();
    let mut ignored = Vec::new();
    for c in &columns[1..] {
        let site = map
            .iter()
            .find(|(name, _)| name == c)
            .map(|(_, s)| *s)
            .or_else(|| SensorSite::ALL.into_iter().find(|s| opensense_name(*s) == *c));
        if site.is_none() {
            ignored.push(c.to_string());
        }
        if let Some(s) = site {
            if sites.contains(&Some(s)) {
                return Err(err(
                    header_line + 1,
                    c,
                    format!("a second column for sensor {}", s.name()),
                ));
            }
        }
        sites.push(site);
    }
    let to_ours = world.file_from_ours().inverse();
    let mut frames = Vec::new();
    let mut duplicate_rows = 0;
    let mut last_t = f64::NEG_INFINITY;
    for (i, l) in lines {
        let line = i + 1;
        if l.trim().is_empty() {
            continue;
        }
        let cells: Vec<&str> = l.split('\t').collect();
        if cells.len() != columns.len() {
            return Err(err(
                line,
                "row",
                format!("{} cells for {} columns", cells.len(), columns.len()),
            ));
        }
        let t: f64 = cells[0]
            .trim()
            .parse()
            .map_err(|_| err(line, "time", format!("`{}` is not a number", cells[0])))?;
        if !t.is_finite() || t <= last_t || t < 0.0 {
            return Err(err(line, "time", format!("{t} does not follow {last_t}")));
        }
        if t > 1e6 {
            return Err(err(line, "time", format!("{t} s is beyond a session's length")));
        }
        last_t = t;
        let mut f = ImuFrame {
            sequence: (t * rate_hz).round() as u64,
            timestamp_ns: 1_000_000_000 + (t * 1e9).round() as u64,
            subject_id: subject,
            ..Default::default()
        };
        for (k, cell) in cells[1..].iter().enumerate() {
            let Some(site) = sites[k] else { continue };
            let v: Vec<f64> = cell
                .split(',')
                .map(|x| x.trim().parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|_| {
                    err(
                        line,
                        columns[k + 1],
                        format!("`{cell}` is not a w,x,y,z quaternion"),
                    )
                })?;
            if v.len() != 4 {
                return Err(err(
                    line,
                    columns[k + 1],
                    format!("`{cell}` has {} numbers, not 4", v.len()),
                ));
            }
            if v.iter().any(|x| x.is_nan()) {
                continue; // missing sample
            }
            let q = Quaternion::new(v[0], v[1], v[2], v[3]);
            let norm = q.norm();
            if !norm.is_finite() || (norm - 1.0).abs() > 1e-3 {
                return Err(err(
                    line,
                    columns[k + 1],
                    format!("quaternion norm {norm} is not 1"),
                ));
            }
            let q = to_ours * UnitQuaternion::from_quaternion(q);
            let i = site as usize;
            f.samples[i].orientation_wxyz = [q.w as f32, q.i as f32, q.j as f32, q.k as f32];
            f.valid_mask |= 1 << i;
        }
        const { assert!(N_SENSORS <= 32) };
        if frames.last().is_some_and(|p: &ImuFrame| p.sequence == f.sequence) {
            duplicate_rows += 1;
            continue;
        }
        frames.push(f);
    }
    Ok(Imported {
        frames,
        rate_hz,
        ignored,
        duplicate_rows,
    })
}

/// `ergostream export`: a session's sensor orientations as an OpenSense `.sto`.
#[derive(Debug, Clone, clap::Args)]
pub struct ExportArgs {
    /// Session file (`.ergo`).
    pub file: std::path::PathBuf,
    /// Orientation table to write (`.sto`).
    #[arg(long, value_name = "FILE")]
    pub orientations: std::path::PathBuf,
    /// World convention of the written file.
    #[arg(long, value_enum, default_value = "y-up")]
    pub world: World,
}

/// `ergostream import`: an OpenSense orientation `.sto` as a session.
#[derive(Debug, Clone, clap::Args)]
pub struct ImportArgs {
    /// Orientation table (`.sto`).
    pub file: std::path::PathBuf,
    /// Session file to write (`.ergo`).
    #[arg(long, value_name = "FILE")]
    pub out: std::path::PathBuf,
    /// World convention of the table.
    #[arg(long, value_enum, default_value = "y-up")]
    pub world: World,
    /// Column-name map (`column = sensor` lines) for names other than OpenSense's.
    #[arg(long, value_name = "FILE")]
    pub map: Option<std::path::PathBuf>,
    #[arg(long, default_value_t = 1)]
    pub subject: u32,
}

pub fn export(args: &ExportArgs) -> anyhow::Result<()> {
    use anyhow::Context;
    let (header, records) = super::replay::load(&args.file)?;
    let frames: Vec<ImuFrame> = records
        .into_iter()
        .filter_map(|r| match r {
            super::format::Record::Imu(f) => Some(*f),
            _ => None,
        })
        .collect();
    let path = args.orientations.display().to_string();
    let file = std::fs::File::create(&args.orientations).with_context(|| format!("creating {path}"))?;
    let mut out = std::io::BufWriter::new(file);
    write_orientations(&frames, header.rate_hz, args.world, &mut out)
        .and_then(|_| out.flush())
        .with_context(|| format!("writing {path}"))?;
    eprintln!("{path}: {} frames", frames.len());
    Ok(())
}

pub fn import(args: &ImportArgs) -> anyhow::Result<()> {
    use super::format::{Header, Record, SessionWriter};
    use anyhow::Context;
    let name = args.file.display().to_string();
    let text = std::fs::read_to_string(&args.file).with_context(|| format!("reading {name}"))?;
    let map = match &args.map {
        Some(p) => {
            let m = p.display().to_string();
            parse_map(
                &std::fs::read_to_string(p).with_context(|| format!("reading {m}"))?,
                &m,
            )?
        }
        None => Vec::new(),
    };
    let Imported {
        frames,
        rate_hz,
        ignored,
        duplicate_rows,
    } = read_orientations(&text, &name, args.world, &map, args.subject)?;
    if !ignored.is_empty() {
        eprintln!(
            "{name}: columns without a sensor, ignored: {}",
            ignored.join(", ")
        );
    }
    if duplicate_rows > 0 {
        eprintln!("{name}: {duplicate_rows} rows less than a period after the previous one, dropped");
    }
    let out = args.out.display().to_string();
    let file = std::fs::File::create(&args.out).with_context(|| format!("creating {out}"))?;
    let mut w = SessionWriter::new(
        std::io::BufWriter::new(file),
        &Header::new(args.subject, "paper", &format!("import {name}"), rate_hz),
    )?;
    for f in &frames {
        w.write(&Record::Imu(Box::new(*f)))?;
    }
    w.flush().with_context(|| format!("writing {out}"))?;
    eprintln!(
        "{out}: {} frames (orientations only: no accelerations or rates)",
        frames.len()
    );
    Ok(())
}
