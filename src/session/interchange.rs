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

/// `text` without a leading UTF-8 byte-order mark.
pub(crate) fn without_bom(text: &str) -> &str {
    text.strip_prefix('\u{feff}').unwrap_or(text)
}

/// Column-name overrides: lines `column = sensor` (sensor as `SensorSite::name`, e.g.
/// `right_foot`); `#` starts a comment.
pub fn parse_map(text: &str, file: &str) -> Result<Vec<(String, SensorSite)>, TableError> {
    let text = without_bom(text);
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
/// period), and the hand-load changes it gave (sensor time ns, kg). Samples without
/// angular rates or free accelerations in the table are marked
/// [`status::GYRO_DERIVED`] (rates still to be derived: [`derive_rates`]) and
/// [`status::NO_FREE_ACC`].
#[derive(Debug, Clone)]
pub struct Imported {
    pub frames: Vec<ImuFrame>,
    pub hand_loads: Vec<(u64, f64)>,
    pub rate_hz: f64,
    pub ignored: Vec<String>,
    pub duplicate_rows: usize,
}

/// Rates `import` accepts, Hz (the paper's 2.5 Hz filter needs more than 5 Hz).
pub const RATE_RANGE_HZ: std::ops::RangeInclusive<f64> = 10.0..=10_000.0;

/// Largest angular rate (rad/s) and free acceleration (m/s^2) a table may give; beyond
/// them a value is taken as corrupt (sensors saturate near 35 rad/s and 160 m/s^2).
pub const MAX_RATE_RAD_S: f64 = 100.0;
pub const MAX_FREE_ACC_M_S2: f64 = 2000.0;

/// Largest hand load a table may give, kg.
pub const MAX_HAND_LOAD_KG: f64 = 500.0;

/// The clock rate of a table's time column (s), Hz: the mean of the steps up to twice
/// the median, so gaps do not count and jitter and rounded times average out.
pub(crate) fn clock_rate(times: &[f64]) -> Option<f64> {
    let mut steps: Vec<f64> = times
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| *d > 0.0)
        .collect();
    if steps.is_empty() {
        return None;
    }
    steps.sort_by(f64::total_cmp);
    let median = steps[steps.len() / 2];
    let near: Vec<f64> = steps.into_iter().filter(|d| *d <= 2.0 * median).collect();
    let rate = near.len() as f64 / near.iter().sum::<f64>();
    rate.is_finite().then_some(rate)
}

/// [`clock_rate`] as a nominal rate: a whole Hz if within 0.5 %, else to 0.01 Hz.
pub(crate) fn rate_from_times(times: &[f64]) -> Option<f64> {
    clock_rate(times).map(|rate| {
        let whole = rate.round();
        if (rate - whole).abs() <= 0.005 * rate {
            whole
        } else {
            (rate * 100.0).round() / 100.0
        }
    })
}

/// The rate to import at: `--rate` if given, else the table's stated rate, else the
/// one its time column shows. A given or stated rate more than 5 % from the time
/// column's is refused.
pub(crate) fn choose_rate(option: Option<f64>, stated: Option<f64>, times: &[f64]) -> Result<f64, String> {
    let shown = rate_from_times(times);
    let (rate, what) = match (option, stated, shown) {
        (Some(r), ..) => (r, "--rate"),
        (None, Some(r), _) => (r, "the stated rate"),
        (None, None, Some(s)) => (s, "the time column's rate"),
        (None, None, None) => return Err("too few rows to tell the rate: give --rate".into()),
    };
    if let Some(s) = shown.filter(|s| (rate - s).abs() > 0.05 * s) {
        return Err(format!(
            "{what} {rate} Hz disagrees with the time column's {s} Hz"
        ));
    }
    if !RATE_RANGE_HZ.contains(&rate) {
        return Err(format!(
            "rate {rate} Hz is outside {}-{} Hz",
            RATE_RANGE_HZ.start(),
            RATE_RANGE_HZ.end()
        ));
    }
    Ok(rate)
}

/// Collects frames from table rows, then numbers them at the table's rate: times
/// (relative to the first row) to sensor times and sequence numbers, and the checks
/// every format shares.
pub(crate) struct FrameSink {
    subject: u32,
    rows: Vec<(f64, ImuFrame)>,
}

/// Longest session a table may hold, s.
const MAX_DURATION_S: f64 = 1e6;

impl FrameSink {
    pub fn new(subject: u32) -> Self {
        FrameSink {
            subject,
            rows: Vec::new(),
        }
    }

    /// An empty frame for table time `t` (s): sensor time 1 s + `t` - the first row's
    /// time. Rows must come in increasing time.
    pub fn frame_at(&self, t: f64) -> Result<ImuFrame, String> {
        if !t.is_finite() {
            return Err(format!("`{t}` is not a finite time"));
        }
        if let Some(&(last, _)) = self.rows.last() {
            if t <= last {
                return Err(format!("{t} does not follow {last}"));
            }
        }
        let since = t - self.rows.first().map_or(t, |r| r.0);
        if since > MAX_DURATION_S {
            return Err(format!(
                "{since:.0} s after the first row is beyond a session's length"
            ));
        }
        Ok(ImuFrame {
            timestamp_ns: 1_000_000_000 + (since * 1e9).round() as u64,
            subject_id: self.subject,
            ..Default::default()
        })
    }

    pub fn push(&mut self, t: f64, f: ImuFrame) {
        self.rows.push((t, f));
    }

    /// The rows' table times, s.
    pub fn times(&self) -> Vec<f64> {
        self.rows.iter().map(|r| r.0).collect()
    }

    /// The frames numbered: sequence = time since the first row x the time column's
    /// clock rate ([`clock_rate`], else `rate_hz`), rounded, and at least one more than
    /// the previous frame's, so missing rows become gaps while clock jitter neither
    /// drops rows nor invents gaps. A row less than a quarter period after the previous
    /// one is dropped as a duplicate (counted).
    pub fn finish(self, rate_hz: f64) -> (Vec<ImuFrame>, usize) {
        let times = self.times();
        let rate = clock_rate(&times).unwrap_or(rate_hz);
        let first = times.first().copied().unwrap_or(0.0);
        let mut frames: Vec<ImuFrame> = Vec::with_capacity(self.rows.len());
        let mut dropped = 0;
        let mut last: Option<f64> = None;
        for (t, mut f) in self.rows {
            if last.is_some_and(|l| (t - l) * rate < 0.25) {
                dropped += 1;
                continue;
            }
            let at = ((t - first) * rate).round() as u64;
            f.sequence = frames.last().map_or(at, |p| at.max(p.sequence + 1));
            last = Some(t);
            frames.push(f);
        }
        (frames, dropped)
    }
}

/// Sets `site`'s orientation in `f` from a table quaternion `wxyz` in `world`, its rate
/// and free acceleration marked as not given ([`Imported`]); `Ok(false)` when all four
/// components are NaN (a missing sample).
pub(crate) fn set_orientation(
    f: &mut ImuFrame,
    site: SensorSite,
    wxyz: [f64; 4],
    world: World,
) -> Result<bool, String> {
    match wxyz.iter().filter(|x| x.is_nan()).count() {
        0 => {}
        4 => return Ok(false),
        _ => return Err("a partly missing quaternion".into()),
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
    f.samples[i].status |= status::GYRO_DERIVED | status::NO_FREE_ACC;
    f.valid_mask |= 1 << i;
    Ok(true)
}

/// Fills each sensor's angular velocity (sensor frame, rad/s) from its orientations:
/// the mean of the rotation vectors to the previous and the next sample over their
/// time spans (second-order accurate; one-sided at the ends of a run of samples). A
/// sample with neither neighbour keeps zero. Only samples marked
/// [`status::GYRO_DERIVED`].
pub fn derive_rates(frames: &mut [ImuFrame], rate_hz: f64) {
    let max_gap = 1.5 / rate_hz;
    for i in 0..N_SENSORS {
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
            if !present(&frames[k]) || frames[k].samples[i].status & status::GYRO_DERIVED == 0 {
                continue;
            }
            let before = k.checked_sub(1).and_then(|j| rate(&frames[j], &frames[k]));
            let after = frames.get(k + 1).and_then(|n| rate(&frames[k], n));
            let w = match (before, after) {
                (Some(a), Some(b)) => (a + b) / 2.0,
                (Some(a), None) | (None, Some(a)) => a,
                (None, None) => Vector3::zeros(),
            };
            frames[k].samples[i].gyro_sensor = [w.x as f32, w.y as f32, w.z as f32];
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
    /// World convention of the table (default: y-up for `.sto`; for CSV its `# world=`
    /// comment, else z-up).
    #[arg(long, value_enum)]
    pub world: Option<World>,
    /// Column-name map (`column = sensor` lines) for names other than the built-in ones.
    #[arg(long, value_name = "FILE")]
    pub map: Option<PathBuf>,
    /// Frame rate, Hz (default: the table's stated rate, else its time column's).
    #[arg(long, value_name = "HZ")]
    pub rate: Option<f64>,
    #[arg(long, default_value_t = 1)]
    pub subject: u32,
}

/// Refuses to write `output` over `input`.
fn refuse_same_file(input: &Path, output: &Path) -> Result<()> {
    if let (Ok(a), Ok(b)) = (input.canonicalize(), output.canonicalize()) {
        if a == b {
            bail!("{}: the output would overwrite the input", output.display());
        }
    }
    Ok(())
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
        if !RATE_RANGE_HZ.contains(&r) {
            bail!(
                "--rate: {r} Hz is outside {}-{} Hz",
                RATE_RANGE_HZ.start(),
                RATE_RANGE_HZ.end()
            );
        }
    }
    refuse_same_file(&args.file, &args.out)?;
    let bytes = std::fs::read(&args.file).with_context(|| format!("reading {name}"))?;
    let text = String::from_utf8_lossy(&bytes);
    if matches!(text, std::borrow::Cow::Owned(_)) {
        eprintln!("{name}: not valid UTF-8; undecodable bytes replaced (a number holding one is refused)");
    }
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
            super::opensim::read_orientations(&text, &name, world, &map, args.subject, args.rate)?
        }
        Format::Csv => super::orientation_csv::read(&text, &name, args.world, &map, args.subject, args.rate)?,
    };
    let Imported {
        mut frames,
        rate_hz,
        ignored,
        duplicate_rows,
        hand_loads,
    } = imported;
    if !ignored.is_empty() {
        eprintln!(
            "{name}: columns without a sensor, ignored: {}",
            ignored.join(", ")
        );
    }
    if duplicate_rows > 0 {
        eprintln!("{name}: {duplicate_rows} rows less than a quarter period after the previous one, dropped");
    }
    derive_rates(&mut frames, rate_hz);
    if frames.iter().all(|f| f.valid_mask == 0) {
        bail!("{name}: no sample of any sensor: nothing to import");
    }
    let absent = super::absent_sensors(&frames);
    if !absent.is_empty() {
        eprintln!(
            "warning: {name}: no samples of {}: the pipeline calibrates only with all 16 sensors",
            absent.join(", ")
        );
    }
    let (mut samples, mut derived, mut no_acc) = (0usize, 0usize, 0usize);
    for f in &frames {
        let present = f
            .samples
            .iter()
            .enumerate()
            .filter(|(i, _)| f.valid_mask & (1 << i) != 0);
        for (_, s) in present {
            samples += 1;
            derived += usize::from(s.status & status::GYRO_DERIVED != 0);
            no_acc += usize::from(s.status & status::NO_FREE_ACC != 0);
        }
    }
    let out = args.out.display().to_string();
    let file = std::fs::File::create(&args.out).with_context(|| format!("creating {out}"))?;
    let mut w = SessionWriter::new(
        std::io::BufWriter::new(file),
        &Header::new(args.subject, "paper", &format!("import {name}"), rate_hz),
    )?;
    let load = |&(timestamp_ns, kg): &(u64, f64)| {
        Record::HandLoad(ergostream_proto::HandLoad {
            timestamp_ns,
            subject_id: args.subject,
            kg,
            ..Default::default()
        })
    };
    let mut loads = hand_loads.iter().peekable();
    for f in &frames {
        while let Some(l) = loads.next_if(|l| l.0 <= f.timestamp_ns) {
            w.write(&load(l)).with_context(|| format!("writing {out}"))?;
        }
        w.write(&Record::Imu(Box::new(*f)))
            .with_context(|| format!("writing {out}"))?;
    }
    // Changes on rows dropped after the last frame still end the session's load.
    for l in loads {
        w.write(&load(l)).with_context(|| format!("writing {out}"))?;
    }
    w.flush().with_context(|| format!("writing {out}"))?;
    eprintln!(
        "{out}: {} frames at {rate_hz} Hz; of {samples} samples, {derived} with angular rates \
         derived from the orientations, {no_acc} without free acceleration (zero)",
        frames.len()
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
    for p in [&args.orientations, &args.csv].into_iter().flatten() {
        refuse_same_file(&args.file, p)?;
    }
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
