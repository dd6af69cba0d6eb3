//! `ergostream import` and `export`: orientation tables exchanged with other systems.
//!
//! Two table formats: OpenSim OpenSense `.sto` ([`super::opensim`]) and CSV
//! ([`super::orientation_csv`]). Both carry orientations; CSV may add angular rates
//! and free accelerations. Where a table has no angular rates they are derived from the
//! orientations (central differences on SO(3)) and marked
//! [`status::GYRO_DERIVED`], so calibration, the live filter and `run` have
//! gyroscope rates to work with; free accelerations a table lacks are zero (the feet
//! taken as at rest) and marked [`status::NO_FREE_ACC`].

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use ergostream_proto::{status, ImuFrame, SensorSite, N_SENSORS};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use super::format::{Header, Record, SessionWriter};

/// Which way is up in a table's world frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum World {
    /// Our convention: z up.
    ZUp,
    /// OpenSim's ground: y up (x unchanged, so file y = our z, file z = -our y).
    YUp,
}

impl World {
    /// `file_R_ours`.
    pub fn file_from_ours(self) -> UnitQuaternion<f64> {
        match self {
            World::ZUp => UnitQuaternion::identity(),
            World::YUp => UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -std::f64::consts::FRAC_PI_2),
        }
    }
}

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
    /// Makes the errors of `file`: `(line, column, message)`.
    pub fn in_file(file: &str) -> impl Fn(usize, &str, String) -> TableError + '_ {
        move |line, column, message| TableError {
            file: file.into(),
            line,
            column: column.into(),
            message,
        }
    }
}

/// Column-name overrides: lines `column = sensor` (sensor as `SensorSite::name`, e.g.
/// `right_foot`); `#` starts a comment.
pub fn parse_map(text: &str, file: &str) -> Result<Vec<(String, SensorSite)>, TableError> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let err = |column: &str, message: String| TableError::in_file(file)(i + 1, column, message);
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

/// The sensor a column (or CSV column prefix) names: the map first, then our sensor
/// names (`right_foot`), then OpenSense's (`calcn_r_imu`).
pub(crate) fn site_named(column: &str, map: &[(String, SensorSite)]) -> Option<SensorSite> {
    map.iter()
        .find(|(name, _)| name == column)
        .map(|(_, s)| *s)
        .or_else(|| {
            SensorSite::ALL
                .into_iter()
                .find(|s| s.name() == column || super::opensim::opensense_name(*s) == column)
        })
}

/// The sensor of each column, and the columns that name none.
type ColumnSites = (Vec<Option<SensorSite>>, Vec<String>);

/// [`ColumnSites`] of `columns`. A second column for one sensor is an error:
/// `Err((column, sensor))`.
pub(crate) fn columns_to_sites<'a>(
    columns: &[&'a str],
    map: &[(String, SensorSite)],
) -> Result<ColumnSites, (&'a str, SensorSite)> {
    let (mut sites, mut ignored) = (Vec::new(), Vec::new());
    for &c in columns {
        let site = site_named(c, map);
        match site {
            None => ignored.push(c.to_string()),
            Some(s) if sites.contains(&Some(s)) => return Err((c, s)),
            Some(_) => {}
        }
        sites.push(site);
    }
    Ok((sites, ignored))
}

/// An imported table: frames, the rate (Hz), the columns that name none of our
/// sensors, rows dropped as duplicates of the previous frame (closer together than one
/// period), and the sensors (bit per `SensorSite`) whose angular rates and free
/// accelerations the table gave, and the hand-load changes it gave (sensor time ns,
/// kg).
#[derive(Debug, Clone)]
pub struct Imported {
    pub frames: Vec<ImuFrame>,
    pub hand_loads: Vec<(u64, f64)>,
    pub rate_hz: f64,
    pub ignored: Vec<String>,
    pub duplicate_rows: usize,
    pub rates_mask: u32,
    pub free_acc_mask: u32,
}

/// A table time `t` (s) after the previous row's `last_t`.
pub(crate) fn check_time(t: f64, last_t: f64) -> Result<(), String> {
    if !t.is_finite() || t <= last_t || t < 0.0 {
        return Err(format!("{t} does not follow {last_t}"));
    }
    if t > 1e6 {
        return Err(format!("{t} s is beyond a session's length"));
    }
    Ok(())
}

/// Builds frames from table rows: times to sequence numbers and sensor times, and the
/// checks every format shares.
pub(crate) struct FrameSink {
    rate_hz: f64,
    subject: u32,
    last_t: f64,
    pub frames: Vec<ImuFrame>,
    pub duplicate_rows: usize,
}

impl FrameSink {
    pub fn new(rate_hz: f64, subject: u32) -> Self {
        FrameSink {
            rate_hz,
            subject,
            last_t: f64::NEG_INFINITY,
            frames: Vec::new(),
            duplicate_rows: 0,
        }
    }

    /// An empty frame at table time `t` (s): sensor time `t` + 1 s, sequence `t` x rate,
    /// so missing rows become gaps.
    pub fn frame_at(&mut self, t: f64) -> Result<ImuFrame, String> {
        check_time(t, self.last_t)?;
        self.last_t = t;
        Ok(ImuFrame {
            sequence: (t * self.rate_hz).round() as u64,
            timestamp_ns: 1_000_000_000 + (t * 1e9).round() as u64,
            subject_id: self.subject,
            ..Default::default()
        })
    }

    /// Keeps `f` unless it falls in the same period as the previous frame.
    pub fn push(&mut self, f: ImuFrame) {
        if self.frames.last().is_some_and(|p| p.sequence == f.sequence) {
            self.duplicate_rows += 1;
        } else {
            self.frames.push(f);
        }
    }
}

/// Sets `site`'s orientation in `f` from a table quaternion `wxyz` in `world`; `Ok(false)`
/// when a component is NaN (a missing sample).
pub(crate) fn set_orientation(
    f: &mut ImuFrame,
    site: SensorSite,
    wxyz: [f64; 4],
    world: World,
) -> Result<bool, String> {
    if wxyz.iter().any(|x| x.is_nan()) {
        return Ok(false);
    }
    let q = Quaternion::new(wxyz[0], wxyz[1], wxyz[2], wxyz[3]);
    let norm = q.norm();
    if !norm.is_finite() || (norm - 1.0).abs() > 1e-3 {
        return Err(format!("quaternion norm {norm} is not 1"));
    }
    let q = world.file_from_ours().inverse() * UnitQuaternion::from_quaternion(q);
    let i = site as usize;
    const { assert!(N_SENSORS <= 32) };
    f.samples[i].orientation_wxyz = [q.w as f32, q.i as f32, q.j as f32, q.k as f32];
    f.valid_mask |= 1 << i;
    Ok(true)
}

/// Fills each sensor's angular velocity (sensor frame, rad/s) from its orientations:
/// the mean of the rotation vectors to the previous and the next sample over their
/// time spans (second-order accurate; one-sided at the ends of a run of samples). A
/// sample with neither neighbour keeps zero. Only the sensors of `sensors` (bit per
/// `SensorSite`); marks their samples [`status::GYRO_DERIVED`].
pub fn derive_rates(frames: &mut [ImuFrame], rate_hz: f64, sensors: u32) {
    let max_gap = 1.5 / rate_hz;
    for i in (0..N_SENSORS).filter(|i| sensors & (1 << i) != 0) {
        let present = |f: &ImuFrame| f.valid_mask & (1 << i) != 0;
        let rot = |f: &ImuFrame| {
            let [w, x, y, z] = f.samples[i].orientation_wxyz.map(f64::from);
            UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z))
        };
        // Rotation vector from a to b in a's (= b's) frame, per second.
        let rate = |a: &ImuFrame, b: &ImuFrame| -> Option<Vector3<f64>> {
            let dt = b.timestamp_ns.checked_sub(a.timestamp_ns)? as f64 * 1e-9;
            (present(a) && present(b) && dt > 0.0 && dt <= max_gap)
                .then(|| (rot(a).inverse() * rot(b)).scaled_axis() / dt)
        };
        for k in 0..frames.len() {
            if !present(&frames[k]) {
                continue;
            }
            let before = k.checked_sub(1).and_then(|j| rate(&frames[j], &frames[k]));
            let after = frames.get(k + 1).and_then(|n| rate(&frames[k], n));
            let w = match (before, after) {
                (Some(a), Some(b)) => (a + b) / 2.0,
                (Some(a), None) | (None, Some(a)) => a,
                (None, None) => Vector3::zeros(),
            };
            let s = &mut frames[k].samples[i];
            s.gyro_sensor = [w.x as f32, w.y as f32, w.z as f32];
            s.status |= status::GYRO_DERIVED;
        }
    }
}

/// Table formats `import` reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// OpenSim OpenSense orientation table.
    Sto,
    /// CSV with the columns in `README.md` (Sessions: CSV import).
    Csv,
}

/// `ergostream import`: an orientation table as a session.
#[derive(Debug, Clone, clap::Args)]
pub struct ImportArgs {
    /// Orientation table (`.sto` or `.csv`).
    pub file: PathBuf,
    /// Session file to write (`.ergo`).
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Table format (default: from the file's extension).
    #[arg(long, value_enum)]
    pub format: Option<Format>,
    /// World convention of the table (default: y-up for `.sto`, z-up for CSV).
    #[arg(long, value_enum)]
    pub world: Option<World>,
    /// Column-name map (`column = sensor` lines) for names other than the built-in ones.
    #[arg(long, value_name = "FILE")]
    pub map: Option<PathBuf>,
    /// Frame rate, Hz (CSV; default: from the median time step).
    #[arg(long, value_name = "HZ")]
    pub rate: Option<f64>,
    #[arg(long, default_value_t = 1)]
    pub subject: u32,
}

fn format_of(path: &Path) -> Option<Format> {
    match path.extension()?.to_str()?.to_ascii_lowercase().as_str() {
        "sto" => Some(Format::Sto),
        "csv" => Some(Format::Csv),
        _ => None,
    }
}

pub fn import(args: &ImportArgs) -> Result<()> {
    let name = args.file.display().to_string();
    let Some(format) = args.format.or_else(|| format_of(&args.file)) else {
        bail!("{name}: give --format (sto or csv): the extension does not say");
    };
    if let Some(r) = args.rate {
        if !(r.is_finite() && r > 0.0) {
            bail!("--rate: {r} is not a positive rate");
        }
    }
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
    let imported = match format {
        Format::Sto => {
            let world = args.world.unwrap_or(World::YUp);
            super::opensim::read_orientations(&text, &name, world, &map, args.subject)?
        }
        Format::Csv => {
            let world = args.world.unwrap_or(World::ZUp);
            super::orientation_csv::read(&text, &name, world, &map, args.subject, args.rate)?
        }
    };
    let Imported {
        mut frames,
        rate_hz,
        ignored,
        duplicate_rows,
        rates_mask,
        free_acc_mask,
        hand_loads,
    } = imported;
    if !ignored.is_empty() {
        eprintln!(
            "{name}: columns without a sensor, ignored: {}",
            ignored.join(", ")
        );
    }
    if duplicate_rows > 0 {
        eprintln!("{name}: {duplicate_rows} rows less than a period after the previous one, dropped");
    }
    let all = (1u32 << N_SENSORS) - 1;
    derive_rates(&mut frames, rate_hz, all & !rates_mask);
    for f in &mut frames {
        for (i, s) in f.samples.iter_mut().enumerate() {
            if f.valid_mask & !free_acc_mask & (1 << i) != 0 {
                s.status |= status::NO_FREE_ACC;
            }
        }
    }
    let count = |mask: u32| (mask & all).count_ones();
    let out = args.out.display().to_string();
    let file = std::fs::File::create(&args.out).with_context(|| format!("creating {out}"))?;
    let mut w = SessionWriter::new(
        std::io::BufWriter::new(file),
        &Header::new(args.subject, "paper", &format!("import {name}"), rate_hz),
    )?;
    let mut loads = hand_loads.iter().peekable();
    for f in &frames {
        while let Some((t, kg)) = loads.next_if(|l| l.0 <= f.timestamp_ns) {
            w.write(&Record::HandLoad(ergostream_proto::HandLoad {
                timestamp_ns: *t,
                subject_id: args.subject,
                kg: *kg,
                ..Default::default()
            }))?;
        }
        w.write(&Record::Imu(Box::new(*f)))?;
    }
    w.flush().with_context(|| format!("writing {out}"))?;
    eprintln!(
        "{out}: {} frames at {rate_hz} Hz; angular rates from the table for {} sensors, \
         derived from the orientations for the others; free accelerations from the table \
         for {} sensors, zero for the others",
        frames.len(),
        count(rates_mask),
        count(free_acc_mask)
    );
    Ok(())
}

/// `ergostream export`: a session's sensor orientations as tables.
#[derive(Debug, Clone, clap::Args)]
#[group(id = "tables", required = true, multiple = true, args = ["orientations", "csv"])]
pub struct ExportArgs {
    /// Session file (`.ergo`).
    pub file: PathBuf,
    /// OpenSense orientation table to write (`.sto`).
    #[arg(long, value_name = "FILE")]
    pub orientations: Option<PathBuf>,
    /// Orientation CSV to write (with angular rates and free accelerations).
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// World convention of the written files (default: y-up for `.sto`, z-up for CSV).
    #[arg(long, value_enum)]
    pub world: Option<World>,
}

pub fn export(args: &ExportArgs) -> Result<()> {
    let (header, records) = super::replay::load(&args.file)?;
    let mut frames = Vec::new();
    let mut loads = Vec::new();
    for r in records {
        match r {
            Record::Imu(f) => frames.push(*f),
            Record::HandLoad(h) => loads.push((h.timestamp_ns, h.kg)),
            _ => {}
        }
    }
    let create = |p: &Path| -> Result<std::io::BufWriter<std::fs::File>> {
        let file = std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?;
        Ok(std::io::BufWriter::new(file))
    };
    if let Some(p) = &args.orientations {
        let mut out = create(p)?;
        let world = args.world.unwrap_or(World::YUp);
        super::opensim::write_orientations(&frames, header.rate_hz, world, &mut out)
            .and_then(|_| std::io::Write::flush(&mut out))
            .with_context(|| format!("writing {}", p.display()))?;
        eprintln!("{}: {} frames", p.display(), frames.len());
    }
    if let Some(p) = &args.csv {
        let world = args.world.unwrap_or(World::ZUp);
        super::orientation_csv::write(&frames, &loads, header.rate_hz, world, create(p)?)
            .with_context(|| format!("writing {}", p.display()))?;
        eprintln!("{}: {} frames", p.display(), frames.len());
    }
    Ok(())
}
