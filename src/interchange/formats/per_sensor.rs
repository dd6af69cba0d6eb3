//! Recordings of one file per sensor, read in lock-step as one [`FrameStream`]: Xsens
//! MT Manager text exports ([`super::xsens_mt`]) and Movella DOT CSV exports
//! ([`super::movella_dot`]).
//!
//! Each file is streamed line by line ([`LineReader`]), never read whole; the stream
//! holds one row per file. Before that, a first pass over each file notes which
//! columns have a value in some row and how far its counter and clock go, in memory
//! bounded by its number of columns; a column empty on every row is absent (MT
//! Manager writes time columns it has no values for). What the two formats share:
//! - Columns are matched by name, in any order: a packet counter and the
//!   `SampleTimeFine` clock, the orientation (a quaternion, scalar first; the rotation
//!   matrix `Mat[i][j]`; or Euler angles in degrees, R = Rz(yaw)·Ry(pitch)·Rx(roll)),
//!   and optionally the angular rate (sensor frame), the free acceleration (world
//!   frame, z up, gravity removed) and the acceleration (sensor frame, gravity
//!   included). Without free acceleration it is derived from the acceleration and
//!   the orientation: R·acc − (0, 0, [`STANDARD_GRAVITY`]), and the sample counts as
//!   having one. Without rates they are derived from the orientations
//!   ([`status::GYRO_DERIVED`]).
//! - Counters wrap (a 16-bit packet counter, a 32-bit clock): each file's is unwrapped
//!   by adding the modulus at every step down; a step of more than half the modulus
//!   forward is taken as a step back, which is an error, as is a repeated value. Every
//!   file's first value is unwrapped against the first file's, so a file that starts
//!   just after a wrap lines up with one that starts just before it.
//! - Which sensor a file is: a `--map` entry for one of its ids (the device tag, the
//!   MAC address in its name, written with `-`, `:` or nothing, then the file stem
//!   and its parts after each `_`), else an id that is one of our sensor names or an
//!   OpenSense name. An id another file has too is passed over (the DOT app's default
//!   tag, the date and time in its names) unless it names a sensor, which is refused
//!   naming both files, as are two files of one MAC or two files for one sensor.
//! - The rate: stated (`Update Rate`, `OutputRate`), else the clock's most common step
//!   per packet over each file's first rows (the clock step over the counter step, so
//!   lost packets do not lower it: [`common_step`]); without a stated or given rate,
//!   steps with no clear most common one are an error at the first odd step.
//! - Alignment ([`Align`]): on the packet counter (MT: the files of one recording
//!   share it) or on a time grid of the clock (DOT; see [`clock_alignment`] for
//!   clocks that were not synchronised). A packet or grid point a file lacks is that
//!   sensor's missing sample (per file, the samples lost between its first and last
//!   and the longest gap are noticed); one all files lack is a gap. Files that share
//!   no packet or grid point are refused.
//! - An empty or NaN orientation is a missing sample (counted); a row whose aligning
//!   counter or clock is empty cannot be placed and is skipped (counted); a row cut
//!   short at the end of a file (a recording stopped mid-write) is skipped (counted);
//!   elsewhere a row of the wrong length is an error.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use ergostream_proto::{status, ImuFrame, SensorSite};
use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3};

use crate::dynamics::STANDARD_GRAVITY;
use crate::interchange::columns::site_named;
use crate::interchange::orientation::set_orientation;
use crate::interchange::rate::{choose_shown_rate, common_step, nominal, CommonStep, RateError, CLEAR_SHARE};
use crate::interchange::{
    import_stream, FrameStream, ImportConfig, ImportError, ImportNotice, ImportReport, StreamFacts,
    TableError, World, MAX_FREE_ACC_M_S2, MAX_RATE_RAD_S,
};
use crate::support::files::{check_outputs, excerpt, LineReader, ReadError};

/// A per-sensor format, as data: each vendor's file ([`super::xsens_mt::VENDOR`],
/// [`super::movella_dot::VENDOR`]) gives one, and nothing here names a vendor.
#[derive(Debug)]
pub struct Vendor {
    /// The name `--format` gives.
    pub name: &'static str,
    /// Extension of its files (any letter case).
    pub extension: &'static str,
    /// What the first lines of its files hold, for an error that found none.
    pub looks: &'static str,
    /// The `SampleTimeFine` tick, s.
    pub tick_s: f64,
    /// Angular rate unit of the file, in rad/s.
    pub gyro_scale: f64,
    pub separator: char,
    pub(crate) columns: &'static ColumnNames,
    /// Moduli at which the packet counter and the sample clock wrap.
    pub(crate) counter_modulus: u64,
    pub(crate) clock_modulus: u64,
    /// Files are aligned by their packet counters (one clock for all sensors) rather
    /// than by their sample clocks.
    pub(crate) aligns_by_counter: bool,
    /// The preamble line that states the rate (errors name it).
    pub rate_line: &'static str,
    /// Whether the first lines of a file (`head`, lossy text) look like this format.
    pub looks_like: fn(&str) -> bool,
    /// Reads the preamble and the header row.
    pub(crate) read_preamble: ReadPreamble,
}

/// A vendor's reader of a file's preamble and header row (the file names errors).
pub(crate) type ReadPreamble = fn(&mut LineReader<Box<dyn Read>>, &str) -> Result<Preamble, ImportError>;

impl Vendor {
    pub fn name(&self) -> &'static str {
        self.name
    }

    fn extension(&self) -> &'static str {
        self.extension
    }

    fn tick_s(&self) -> f64 {
        self.tick_s
    }

    fn gyro_scale(&self) -> f64 {
        self.gyro_scale
    }

    fn separator(&self) -> char {
        self.separator
    }

    fn columns(&self) -> &'static ColumnNames {
        self.columns
    }

    /// How the files of one recording are aligned, at `clock_hz` (the clock's rate).
    fn align(&self, clock_hz: f64) -> Align {
        if self.aligns_by_counter {
            Align::Counter
        } else {
            Align::Clock {
                period_ticks: 1.0 / (clock_hz * self.tick_s),
            }
        }
    }
}

/// The column names of a format.
#[derive(Debug)]
pub(crate) struct ColumnNames {
    pub counter: &'static str,
    pub clock: &'static str,
    pub quaternion: [&'static str; 4],
    /// Euler angles roll (about x), pitch (y), yaw (z), degrees.
    pub euler: [&'static str; 3],
    /// Whether `Mat[i][j]` columns occur.
    pub matrix: bool,
    pub acc: [&'static str; 3],
    pub free_acc: [&'static str; 3],
    pub gyro: [&'static str; 3],
}

/// Where a file's orientation is.
#[derive(Debug, Clone)]
enum OrientationColumns {
    /// w, x, y, z.
    Quaternion([usize; 4]),
    /// `Mat[i][j]`, row i, column j of R (sensor → world).
    Matrix([[usize; 3]; 3]),
    /// Roll, pitch, yaw, degrees.
    Euler([usize; 3]),
}

/// A file's columns.
#[derive(Debug, Clone)]
pub(crate) struct Layout {
    names: Vec<String>,
    /// Cells a row has at most (the header's, trailing empty names counted, plus a
    /// trailing separator).
    max_cells: usize,
    pub counter: Option<usize>,
    pub clock: Option<usize>,
    orientation: OrientationColumns,
    acc: Option<[usize; 3]>,
    free_acc: Option<[usize; 3]>,
    gyro: Option<[usize; 3]>,
}

/// What a file says before its rows.
#[derive(Debug, Clone)]
pub(crate) struct Preamble {
    /// Stated rate, Hz, and its line.
    pub rate: Option<(f64, usize)>,
    /// Device tag (DOT).
    pub tag: Option<String>,
    /// When the recording started, as written, and its line (DOT `StartTime`).
    pub start: Option<(String, usize)>,
    /// Whether the sensor's clock was synchronised, as written (DOT `SyncStatus`).
    pub sync: Option<String>,
    pub header_line: usize,
    pub layout: Layout,
}

/// A stated rate (`100.0Hz`, `60Hz`, `60 Hz`, `100`), Hz; `None` unless a positive
/// finite number.
pub(crate) fn parse_hz(text: &str) -> Option<f64> {
    let v = text.trim();
    let number = v
        .strip_suffix("Hz")
        .or_else(|| v.strip_suffix("hz"))
        .unwrap_or(v)
        .trim();
    number.parse::<f64>().ok().filter(|r| r.is_finite() && *r > 0.0)
}

impl Layout {
    /// The layout without the columns that have no value in any row (`filled[k]`:
    /// column k has one): absent columns, not empty values.
    fn drop_empty(&mut self, filled: &[bool]) {
        let has = |k: usize| filled.get(k).copied().unwrap_or(true);
        self.counter = self.counter.filter(|&k| has(k));
        self.clock = self.clock.filter(|&k| has(k));
        for group in [&mut self.acc, &mut self.free_acc, &mut self.gyro] {
            *group = group.filter(|at| at.iter().any(|&k| has(k)));
        }
    }
}

/// Finds the columns of header row `line` (its cells `header`).
pub(crate) fn layout(
    vendor: &'static Vendor,
    header: &str,
    line: usize,
    file: &str,
) -> Result<Layout, TableError> {
    let err = |column: &str, message: String| TableError::in_file(file)(line, column, message);
    let sep = vendor.separator();
    let mut names: Vec<String> = header.split(sep).map(|c| c.trim().to_string()).collect();
    let max_cells = names.len() + 1;
    while names.last().is_some_and(String::is_empty) {
        names.pop();
    }
    if names.len() <= 1 {
        let other = [',', ';', '\t', '|']
            .into_iter()
            .find(|c| *c != sep && header.contains(*c));
        let kind = if sep == '\t' { "tab" } else { "comma" };
        return Err(match other {
            Some(c) => err(
                "header",
                format!(
                    "not {kind}-separated: the header row has `{}` between its names",
                    c.escape_default()
                ),
            ),
            None => err("header", "a header row of one column".into()),
        });
    }
    for (k, n) in names.iter().enumerate() {
        if !n.is_empty() && names[..k].contains(n) {
            return Err(err(n, "a second column of this name".into()));
        }
    }
    let c = vendor.columns();
    let find = |name: &str| names.iter().position(|n| n == name);
    // A group of columns: all present, none, or an error naming the missing one.
    let group = |group: &[&str]| -> Result<Option<Vec<usize>>, TableError> {
        let found: Vec<Option<usize>> = group.iter().map(|n| find(n)).collect();
        match found.iter().position(Option::is_none) {
            None => Ok(Some(found.into_iter().flatten().collect())),
            Some(_) if found.iter().all(Option::is_none) => Ok(None),
            Some(k) => {
                let there = group[found.iter().position(Option::is_some).expect("one is")];
                Err(err(
                    group[k],
                    format!("no such column, though `{there}` is there"),
                ))
            }
        }
    };
    let three = |g: &[&str; 3]| group(g).map(|o| o.map(|v| [v[0], v[1], v[2]]));
    let counter = find(c.counter);
    let clock = find(c.clock);
    let matrix_names: Vec<String> = (1..=3)
        .flat_map(|j| (1..=3).map(move |i| format!("Mat[{i}][{j}]")))
        .collect();
    let matrix_refs: Vec<&str> = matrix_names.iter().map(String::as_str).collect();
    let orientation = if let Some(q) = group(&c.quaternion)? {
        OrientationColumns::Quaternion([q[0], q[1], q[2], q[3]])
    } else if let Some(m) = c.matrix.then(|| group(&matrix_refs)).transpose()?.flatten() {
        // Found in file order column by column: m[3 j + i] is row i, column j.
        let mut at = [[0; 3]; 3];
        for j in 0..3 {
            for i in 0..3 {
                at[i][j] = m[3 * j + i];
            }
        }
        OrientationColumns::Matrix(at)
    } else if let Some(e) = three(&c.euler)? {
        OrientationColumns::Euler(e)
    } else {
        let mut kinds = vec![c.quaternion.join(", ")];
        if c.matrix {
            kinds.push("Mat[1][1] .. Mat[3][3]".into());
        }
        kinds.push(c.euler.join(", "));
        return Err(err(
            "orientation",
            format!("no orientation columns ({})", kinds.join("; or ")),
        ));
    };
    Ok(Layout {
        max_cells,
        counter,
        clock,
        orientation,
        acc: three(&c.acc)?,
        free_acc: three(&c.free_acc)?,
        gyro: three(&c.gyro)?,
        names,
    })
}

/// One sensor's sample of a row: orientation (w, x, y, z; sensor → world, unit),
/// angular rate (rad/s, sensor frame), free acceleration (m/s², world, gravity
/// removed; given or derived).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Sample {
    pub wxyz: [f64; 4],
    pub gyro: Option<[f64; 3]>,
    pub free_acc: Option<[f64; 3]>,
}

/// A data row: its line, its unwrapped counter and clock, its sample (`None`: the
/// orientation is empty or NaN).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Row {
    pub line: usize,
    pub counter: Option<u64>,
    pub clock: Option<u64>,
    pub sample: Option<Sample>,
}

/// A wrapping counter made monotonic.
#[derive(Debug, Clone)]
struct Unwrap {
    modulus: u64,
    /// The raw value unwrapped first values are placed near.
    reference: Option<u64>,
    last: Option<(u64, u64)>,
}

impl Unwrap {
    fn new(modulus: u64, reference: Option<u64>) -> Self {
        Unwrap {
            modulus,
            reference,
            last: None,
        }
    }

    /// `raw` unwrapped: the first value is placed within half the modulus of the
    /// reference (one modulus up, so values stay positive).
    fn next(&mut self, raw: u64) -> Result<u64, String> {
        let m = self.modulus;
        let total = match self.last {
            None => {
                let r = self.reference.unwrap_or(raw);
                let d = (raw + m - r) % m;
                if d < m / 2 {
                    m + r + d
                } else {
                    m + r + d - m
                }
            }
            Some((last_raw, total)) => {
                let d = (raw + m - last_raw) % m;
                if d == 0 {
                    return Err(format!("{raw} repeats the previous row's"));
                }
                if d > m / 2 {
                    return Err(format!("{raw} goes back from the previous row's {last_raw}"));
                }
                total + d
            }
        };
        self.last = Some((raw, total));
        Ok(total)
    }
}

/// Where a file's bytes come from.
#[derive(Debug, Clone)]
pub(crate) enum Source {
    Path(PathBuf),
    Bytes(Arc<[u8]>),
}

/// One input file.
#[derive(Debug, Clone)]
pub(crate) struct Input {
    pub name: String,
    pub source: Source,
    /// Which columns have a value in some row ([`Scan`]); empty before the scan.
    pub filled: Vec<bool>,
}

impl Input {
    fn open(&self) -> Result<Box<dyn Read>, ReadError> {
        Ok(match &self.source {
            Source::Path(p) => Box::new(std::fs::File::open(p).map_err(|source| ReadError::Io {
                file: self.name.clone(),
                source,
            })?),
            Source::Bytes(b) => Box::new(std::io::Cursor::new(b.clone())),
        })
    }
}

/// Largest number of preamble lines before the header row.
pub(crate) const MAX_PREAMBLE_LINES: usize = 200;

/// One sensor file read row by row.
pub(crate) struct SensorFile {
    vendor: &'static Vendor,
    file: String,
    lines: LineReader<Box<dyn Read>>,
    pub preamble: Preamble,
    counter: Unwrap,
    clock: Unwrap,
    /// Rows cut short at the end of the file, skipped.
    pub cut_short: usize,
    /// Rows with an empty or NaN orientation (missing samples).
    pub missing: usize,
    /// Rows whose aligning counter or clock is empty: they cannot be placed, skipped.
    pub unplaced: usize,
}

impl SensorFile {
    /// Opens `input` and reads up to its header row. `reference`: the raw first counter
    /// and clock of the recording's first file (see [`Unwrap`]).
    fn open(
        vendor: &'static Vendor,
        input: &Input,
        reference: (Option<u64>, Option<u64>),
    ) -> Result<Self, ImportError> {
        let mut lines = LineReader::new(input.open()?, &input.name);
        let mut preamble = (vendor.read_preamble)(&mut lines, &input.name)?;
        preamble.layout.drop_empty(&input.filled);
        let (counter_mod, clock_mod) = (vendor.counter_modulus, vendor.clock_modulus);
        Ok(SensorFile {
            vendor,
            file: input.name.clone(),
            lines,
            preamble,
            counter: Unwrap::new(counter_mod, reference.0),
            clock: Unwrap::new(clock_mod, reference.1),
            cut_short: 0,
            missing: 0,
            unplaced: 0,
        })
    }

    /// The next data row (blank lines skipped); `None` at the end.
    fn next_row(&mut self) -> Result<Option<Row>, ImportError> {
        loop {
            let Some((line, text)) = self.lines.next_line()? else {
                return Ok(None);
            };
            if text.trim().is_empty() {
                continue;
            }
            let sep = self.vendor.separator();
            let cells: Vec<&str> = text.split(sep).collect();
            let layout = &self.preamble.layout;
            let err = TableError::in_file(&self.file);
            if cells.len() < layout.names.len() {
                let n = cells.len();
                if self.lines.next_line()?.is_none() {
                    self.cut_short += 1;
                    return Ok(None);
                }
                self.lines.unread();
                return Err(err(
                    line,
                    "row",
                    format!("{n} cells for {} columns", layout.names.len()),
                )
                .into());
            }
            if cells.len() > layout.max_cells
                || cells[layout.names.len()..].iter().any(|c| !c.trim().is_empty())
            {
                return Err(err(
                    line,
                    "row",
                    format!("{} cells for {} columns", cells.len(), layout.names.len()),
                )
                .into());
            }
            let row = parse_row(
                self.vendor,
                layout,
                &cells,
                line,
                &self.file,
                &mut self.counter,
                &mut self.clock,
            )?;
            self.missing += usize::from(row.sample.is_none());
            return Ok(Some(row));
        }
    }
}

/// A cell as a number: `None` when empty; NaN as given.
fn number(cell: &str, line: usize, column: &str, file: &str) -> Result<Option<f64>, TableError> {
    let c = cell.trim();
    if c.is_empty() {
        return Ok(None);
    }
    c.parse::<f64>()
        .map(Some)
        .map_err(|_| TableError::in_file(file)(line, column, format!("`{}` is not a number", excerpt(c))))
}

/// A group of cells as numbers: `None` when all are empty or NaN; partly missing or
/// infinite values are errors.
fn numbers<const N: usize>(
    cells: &[&str],
    at: [usize; N],
    names: &[String],
    line: usize,
    file: &str,
) -> Result<Option<[f64; N]>, TableError> {
    let mut v = [0.0; N];
    let mut absent = None;
    let mut present = None;
    for k in 0..N {
        let name = &names[at[k]];
        match number(cells[at[k]], line, name, file)? {
            Some(x) if x.is_nan() => absent = Some(k),
            None => absent = Some(k),
            Some(x) if !x.is_finite() => {
                return Err(TableError::in_file(file)(
                    line,
                    name,
                    format!("`{x}` is not finite"),
                ));
            }
            Some(x) => {
                v[k] = x;
                present = Some(k);
            }
        }
    }
    match (absent, present) {
        (None, _) => Ok(Some(v)),
        (Some(_), None) => Ok(None),
        (Some(a), Some(p)) => Err(TableError::in_file(file)(
            line,
            &names[at[a]],
            format!("empty or NaN while `{}` has a value", names[at[p]]),
        )),
    }
}

/// An integer counter cell below `modulus`; `None` when empty (a missing value).
fn counter_cell(
    cell: &str,
    modulus: u64,
    line: usize,
    column: &str,
    file: &str,
) -> Result<Option<u64>, TableError> {
    let c = cell.trim();
    match c.parse::<u64>() {
        Ok(v) if v < modulus => Ok(Some(v)),
        Err(_) if c.is_empty() => Ok(None),
        Ok(_) => Err(TableError::in_file(file)(
            line,
            column,
            format!("`{}` is beyond the counter's range (below {modulus})", excerpt(c)),
        )),
        Err(_) => Err(TableError::in_file(file)(
            line,
            column,
            format!("`{}` is not a whole number", excerpt(c)),
        )),
    }
}

/// Largest deviation of a rotation matrix from orthonormal, |RᵀR − I| (entries).
const MAX_MATRIX_ERROR: f64 = 1e-3;

/// Parses a row's cells (as many as the header's at least).
fn parse_row(
    vendor: &'static Vendor,
    layout: &Layout,
    cells: &[&str],
    line: usize,
    file: &str,
    counter: &mut Unwrap,
    clock: &mut Unwrap,
) -> Result<Row, TableError> {
    let err = TableError::in_file(file);
    let names = &layout.names;
    let unwrapped = |at: Option<usize>, u: &mut Unwrap| -> Result<Option<u64>, TableError> {
        let Some(k) = at else { return Ok(None) };
        counter_cell(cells[k], u.modulus, line, &names[k], file)?
            .map(|raw| u.next(raw).map_err(|m| err(line, &names[k], m)))
            .transpose()
    };
    let counter = unwrapped(layout.counter, counter)?;
    let clock = unwrapped(layout.clock, clock)?;
    let (q, column): (Option<UnitQuaternion<f64>>, &str) = match &layout.orientation {
        OrientationColumns::Quaternion(at) => {
            let column = &names[at[0]];
            let q = numbers(cells, *at, names, line, file)?
                .map(|[w, x, y, z]| {
                    let q = Quaternion::new(w, x, y, z);
                    let norm = q.norm();
                    if (norm - 1.0).abs() > 1e-3 {
                        return Err(err(line, column, format!("quaternion norm {norm} is not 1")));
                    }
                    Ok(UnitQuaternion::from_quaternion(q))
                })
                .transpose()?;
            (q, column)
        }
        OrientationColumns::Matrix(at) => {
            let flat = [
                at[0][0], at[0][1], at[0][2], at[1][0], at[1][1], at[1][2], at[2][0], at[2][1], at[2][2],
            ];
            let column = &names[at[0][0]];
            let q = numbers(cells, flat, names, line, file)?
                .map(|v| {
                    let m = Matrix3::from_row_slice(&v);
                    let off = (m.transpose() * m - Matrix3::identity()).abs().max();
                    if off > MAX_MATRIX_ERROR {
                        return Err(err(
                            line,
                            column,
                            format!("Mat is not a rotation: |RᵀR − I| reaches {off:.3e}"),
                        ));
                    }
                    if m.determinant() < 0.0 {
                        return Err(err(
                            line,
                            column,
                            "Mat is a reflection (determinant −1), not a rotation".into(),
                        ));
                    }
                    Ok(UnitQuaternion::from_rotation_matrix(
                        &Rotation3::from_matrix_unchecked(m),
                    ))
                })
                .transpose()?;
            (q, column)
        }
        OrientationColumns::Euler(at) => {
            let q = numbers(cells, *at, names, line, file)?.map(|[roll, pitch, yaw]| {
                UnitQuaternion::from_euler_angles(roll.to_radians(), pitch.to_radians(), yaw.to_radians())
            });
            (q, &names[at[0]])
        }
    };
    let _ = column;
    let Some(q) = q else {
        return Ok(Row {
            line,
            counter,
            clock,
            sample: None,
        });
    };
    let bounded = |v: Option<[f64; 3]>,
                   at: [usize; 3],
                   limit: f64,
                   unit: &str|
     -> Result<Option<[f64; 3]>, TableError> {
        if let Some(v) = v {
            let n = Vector3::from(v).norm();
            if n > limit {
                return Err(err(
                    line,
                    &names[at[0]],
                    format!("|·| = {n:.1} {unit}, beyond {limit} {unit}"),
                ));
            }
        }
        Ok(v)
    };
    let gyro = match layout.gyro {
        Some(at) => {
            let v = numbers(cells, at, names, line, file)?.map(|v| v.map(|x| x * vendor.gyro_scale()));
            bounded(v, at, MAX_RATE_RAD_S, "rad/s")?
        }
        None => None,
    };
    let free_acc = match (layout.free_acc, layout.acc) {
        (Some(at), _) => bounded(
            numbers(cells, at, names, line, file)?,
            at,
            MAX_FREE_ACC_M_S2,
            "m/s²",
        )?,
        (None, Some(at)) => match numbers(cells, at, names, line, file)? {
            Some(acc) => {
                let a = q * Vector3::from(acc) - Vector3::new(0.0, 0.0, STANDARD_GRAVITY);
                bounded(Some([a.x, a.y, a.z]), at, MAX_FREE_ACC_M_S2, "m/s²")?
            }
            None => None,
        },
        (None, None) => None,
    };
    Ok(Row {
        line,
        counter,
        clock,
        sample: Some(Sample {
            wxyz: [q.w, q.i, q.j, q.k],
            gyro,
            free_acc,
        }),
    })
}

/// Longest recording, s (as for tables).
const MAX_DURATION_S: f64 = 1e6;

/// Rows of each file whose clock tells the rate.
const RATE_PROBE_ROWS: usize = 1024;

/// How the files' rows are put into frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Align {
    /// Sequence = unwrapped packet counter − the smallest first one (MT).
    Counter,
    /// Sequence = the nearest point of a grid of `period` clock ticks from the smallest
    /// first clock value; a row more than a quarter period off every point is skipped
    /// (DOT).
    Clock { period_ticks: f64 },
}

/// The files of a recording, each with its sensor, and the rate: what a stream opens.
pub(crate) struct Plan {
    vendor: &'static Vendor,
    inputs: Vec<(Input, SensorSite)>,
    reference: (Option<u64>, Option<u64>),
    rate_hz: f64,
    align: Align,
    subject: u32,
}

/// The files of `path` for `vendor`: the file itself, or the folder's files with the
/// vendor's extension that look like its exports (sorted by name), and those passed
/// over.
fn list_inputs(vendor: &'static Vendor, path: &Path) -> Result<(Vec<Input>, Vec<String>), ImportError> {
    let name = path.display().to_string();
    let io = |source| ReadError::Io {
        file: name.clone(),
        source,
    };
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_dir() {
        return Ok((
            vec![Input {
                name: name.clone(),
                source: Source::Path(path.to_path_buf()),
                filled: Vec::new(),
            }],
            Vec::new(),
        ));
    }
    let mut paths: Vec<PathBuf> = Vec::new();
    for entry in std::fs::read_dir(path).map_err(io)? {
        let p = entry.map_err(io)?.path();
        if p.extension()
            .is_some_and(|e| e.eq_ignore_ascii_case(vendor.extension()))
            && p.is_file()
        {
            paths.push(p);
        }
        if paths.len() > MAX_FILES * 4 {
            break;
        }
    }
    paths.sort();
    let (mut inputs, mut passed) = (Vec::new(), Vec::new());
    for p in paths {
        let n = p.display().to_string();
        if (vendor.looks_like)(&head_of(&p)) {
            inputs.push(Input {
                name: n,
                source: Source::Path(p),
                filled: Vec::new(),
            });
        } else {
            passed.push(n);
        }
    }
    if inputs.is_empty() {
        return Err(ImportError::Files {
            file: name,
            message: format!(
                "no {} files (`*.{}` {}) in this folder",
                vendor.name(),
                vendor.extension(),
                vendor.looks
            ),
        });
    }
    if inputs.len() > MAX_FILES {
        return Err(ImportError::Files {
            file: name,
            message: format!("more than {MAX_FILES} sensor files"),
        });
    }
    Ok((inputs, passed))
}

/// Most sensor files of one recording.
const MAX_FILES: usize = 64;

/// The first 4 KiB of a file as text (empty if it cannot be read).
pub(crate) fn head_of(path: &Path) -> String {
    let mut bytes = Vec::new();
    if let Ok(f) = std::fs::File::open(path) {
        let _ = f.take(4096).read_to_end(&mut bytes);
    }
    String::from_utf8_lossy(&bytes).into_owned()
}

/// A file's candidate ids, in the order a map is searched: for DOT its device tag;
/// the MAC address in its name ([`mac_of`], written `D4:22:CD:00:03:7A`); then the
/// file stem, then each part of it after a `_`, longest first (`MT_0120_00B421E6`
/// gives `0120_00B421E6`, `00B421E6`).
fn ids_of(input: &Input, tag: Option<&str>) -> Vec<String> {
    let mut ids: Vec<String> = tag.into_iter().map(str::to_string).collect();
    let stem = stem_of(input);
    ids.extend(mac_in(&stem));
    for (k, c) in stem.char_indices() {
        if k == 0 {
            ids.push(stem.clone());
        }
        if c == '_' && k + 1 < stem.len() {
            ids.push(stem[k + 1..].to_string());
        }
    }
    ids
}

fn stem_of(input: &Input) -> String {
    Path::new(&input.name)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// The MAC address among the parts of a file stem (split at `_` and spaces).
fn mac_in(stem: &str) -> Option<String> {
    stem.split(['_', ' ']).find_map(|part| mac_of(part, true))
}

/// `text` as a MAC address, written `D4:22:CD:00:03:7A`: six hex pairs separated by
/// `-` or `:`, or twelve hex digits, any letter case; in a file name (`in_name`)
/// twelve decimal digits are a date and time, not a MAC.
pub(crate) fn mac_of(text: &str, in_name: bool) -> Option<String> {
    let t = text.trim();
    let b = t.as_bytes();
    let hex: String = match b.len() {
        17 if (b[2] == b'-' || b[2] == b':') && (2..17).step_by(3).all(|k| b[k] == b[2]) => {
            t.split(b[2] as char).collect()
        }
        12 => t.to_string(),
        _ => return None,
    };
    if hex.len() != 12 || !hex.bytes().all(|c| c.is_ascii_hexdigit()) {
        return None;
    }
    if in_name && b.len() == 12 && hex.bytes().all(|c| c.is_ascii_digit()) {
        return None;
    }
    let hex = hex.to_ascii_uppercase();
    Some(
        (0..6)
            .map(|k| &hex[2 * k..2 * k + 2])
            .collect::<Vec<_>>()
            .join(":"),
    )
}

/// Whether the map's `name` names the file id `id`: equal, or one MAC address written
/// either way.
fn names_id(name: &str, id: &str) -> bool {
    name == id || mac_of(name, false).is_some_and(|m| mac_of(id, false).as_deref() == Some(m.as_str()))
}

/// The id a file is shown by: the first of its tag, its MAC and its stem's part after
/// the last `_` that no other file has (`shared`), else its first id no other has.
fn shown_id(input: &Input, tag: Option<&str>, shared: &dyn Fn(&str) -> bool) -> String {
    let ids = ids_of(input, tag);
    let preferred = [
        tag.map(str::to_string),
        mac_in(&stem_of(input)),
        ids.last().cloned(),
    ];
    preferred
        .into_iter()
        .flatten()
        .find(|id| !shared(id))
        .or_else(|| ids.iter().find(|id| !shared(id)).cloned())
        .or_else(|| ids.last().cloned())
        .unwrap_or_default()
}

impl Plan {
    /// The recording at `config.table` (a file or a folder), each file given its
    /// sensor by `map` ([`crate::interchange::map`]), the rate chosen and the
    /// alignment decided; `note` hears what was passed over and what was decided.
    pub(crate) fn new(
        vendor: &'static Vendor,
        config: &ImportConfig,
        map: &[(String, SensorSite)],
        mut note: impl FnMut(String),
    ) -> Result<Plan, ImportError> {
        let (inputs, passed) = list_inputs(vendor, &config.table)?;
        if !passed.is_empty() {
            let names: Vec<_> = passed.iter().map(|n| excerpt(n).into_owned()).collect();
            note(format!(
                "not {} exports, passed over: {}",
                vendor.name(),
                names.join(", ")
            ));
        }
        let folder = config.table.display().to_string();
        let files_error = |message: String| ImportError::Files {
            file: folder.clone(),
            message,
        };
        let mut probed = Vec::with_capacity(inputs.len());
        for mut input in inputs {
            let probe = Probe::read(vendor, &mut input)?;
            probed.push((input, probe));
        }
        // Which sensor each file is. An id another file has too tells nothing (the DOT
        // app's default tag, the date and time in its names) unless it names a sensor.
        let ids: Vec<Vec<String>> = probed
            .iter()
            .map(|(i, p)| ids_of(i, p.preamble.tag.as_deref()))
            .collect();
        let names: Vec<String> = probed.iter().map(|(i, _)| i.name.clone()).collect();
        let other_with =
            |k: usize, id: &str| (0..ids.len()).find(|&j| j != k && ids[j].iter().any(|x| x == id));
        for (k, (input, _)) in probed.iter().enumerate() {
            let Some(mac) = mac_in(&stem_of(input)) else {
                continue;
            };
            if let Some(j) = (0..k).find(|&j| mac_in(&stem_of(&probed[j].0)).as_deref() == Some(mac.as_str()))
            {
                return Err(files_error(format!(
                    "{} and {} have one MAC address, {mac}: give one file per sensor",
                    names[j], names[k]
                )));
            }
        }
        let named = |id: &str| {
            map.iter()
                .find(|(n, _)| names_id(n, id))
                .map(|(_, s)| *s)
                .or_else(|| site_named(id, &[]))
        };
        let mut sites: Vec<(Input, SensorSite)> = Vec::new();
        let mut shown = Vec::new();
        let mut unknown: Vec<String> = Vec::new();
        let mut probes = Vec::new();
        for (k, (input, probe)) in probed.into_iter().enumerate() {
            let own = |id: &&String| other_with(k, id).is_none();
            let in_map = |id: &String| map.iter().find(|(n, _)| names_id(n, id)).map(|(_, s)| *s);
            let site = ids[k]
                .iter()
                .filter(own)
                .find_map(in_map)
                .or_else(|| ids[k].iter().filter(own).find_map(|id| site_named(id, &[])));
            let tag = probe.preamble.tag.as_deref();
            let id = shown_id(&input, tag, &|id| other_with(k, id).is_some());
            let Some(s) = site else {
                let one = ids[k].iter().find_map(|id| named(id).map(|s| (id, s)));
                if let Some((id, s)) = one {
                    let j = other_with(k, id).expect("the id is shared");
                    return Err(files_error(format!(
                        "{} and {} both have the id `{}`, which names sensor {}: nothing tells them apart",
                        names[j.min(k)],
                        names[j.max(k)],
                        excerpt(id),
                        s.name()
                    )));
                }
                unknown.push(id);
                continue;
            };
            if let Some((other, _)) = sites.iter().find(|(_, t)| *t == s) {
                return Err(files_error(format!(
                    "{} and {} are both sensor {}: give one file per sensor",
                    other.name,
                    input.name,
                    s.name()
                )));
            }
            sites.push((input, s));
            shown.push(id);
            probes.push(probe);
        }
        if !unknown.is_empty() {
            let known = match &config.map {
                Some(m) => format!("the map {} does not name them", m.display()),
                None => "give --map with `id = sensor` lines (or OpenSense's IMU mappings XML)".into(),
            };
            return Err(files_error(format!(
                "no sensor for the ids {} (ids found: {}): {known}",
                unknown.join(", "),
                shown
                    .iter()
                    .chain(unknown.iter())
                    .cloned()
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
        let unused: Vec<&str> = map
            .iter()
            .filter(|(n, _)| {
                !sites.iter().zip(&probes).any(|((i, _), p)| {
                    ids_of(i, p.preamble.tag.as_deref())
                        .iter()
                        .any(|id| names_id(n, id))
                })
            })
            .map(|(n, _)| n.as_str())
            .collect();
        if config.map.is_some() && !unused.is_empty() {
            let names: Vec<_> = unused.iter().take(20).map(|n| excerpt(n).into_owned()).collect();
            note(format!("map entries without a file: {}", names.join(", ")));
        }
        for (p, (i, _)) in probes.iter().zip(&sites) {
            if let Some(s) = p
                .preamble
                .sync
                .as_deref()
                .filter(|s| !s.eq_ignore_ascii_case("synced"))
            {
                note(format!(
                    "{}: SyncStatus `{}`: its clock may not be synchronised with the others'",
                    i.name,
                    excerpt(s)
                ));
            }
        }
        // The rate.
        let stated = probes
            .iter()
            .zip(&sites)
            .find_map(|(p, (i, _))| p.preamble.rate.map(|r| (r, i)));
        for (p, (i, _)) in probes.iter().zip(&sites) {
            if let (Some((r, line)), Some(((s, _), first))) = (p.preamble.rate, stated) {
                if (r - s).abs() > 1e-9 * s {
                    return Err(TableError::in_file(&i.name)(
                        line,
                        vendor.rate_line,
                        format!("{r} Hz, while {} states {s} Hz", first.name),
                    )
                    .into());
                }
            }
        }
        let given = config.rate_hz;
        let mut rate: Option<(f64, &str)> = None;
        let mut clock_step_s = None;
        for (p, (i, _)) in probes.iter().zip(&sites) {
            let stated = p.preamble.rate.map(|r| r.0);
            let r = if p.preamble.layout.clock.is_none() {
                match given.or(stated) {
                    Some(r) => r,
                    None => {
                        return Err(TableError::in_file(&i.name)(
                            p.preamble.header_line,
                            "SampleTimeFine",
                            format!(
                                "no `{}` line and no SampleTimeFine values to tell the rate: give --rate",
                                vendor.rate_line
                            ),
                        )
                        .into())
                    }
                }
            } else {
                let steps = p.steps(vendor.tick_s());
                let common = common_step(&steps.iter().map(|s| s.1).collect::<Vec<_>>());
                let clear = common.filter(|c| c.share >= CLEAR_SHARE);
                if let (Some(c), None, None) = (common, clear, given.or(stated)) {
                    return Err(irregular(vendor, &i.name, &steps, c).into());
                }
                if clock_step_s.is_none() {
                    clock_step_s = clear.map(|c| period_s(&steps, c));
                }
                let shown = clear.map(|c| nominal(1.0 / c.step_s));
                choose_shown_rate(given, stated, shown).map_err(|e| {
                    let (line, field) = match (&e, p.preamble.rate) {
                        (RateError::Disagrees { .. }, Some((_, l))) if given.is_none() => {
                            (l, vendor.rate_line)
                        }
                        _ => (p.preamble.header_line, "SampleTimeFine"),
                    };
                    let message = match e {
                        RateError::Disagrees {
                            from,
                            rate_hz,
                            shown_hz,
                        } => {
                            format!("{from} {rate_hz} Hz disagrees with SampleTimeFine's {shown_hz} Hz")
                        }
                        RateError::TooFewRows => {
                            "too few rows for SampleTimeFine to tell the rate: give --rate".into()
                        }
                        e => e.to_string(),
                    };
                    TableError::in_file(&i.name)(line, field, message)
                })?
            };
            match rate {
                None => rate = Some((r, &i.name)),
                Some((r0, f0)) if (r - r0).abs() > 0.05 * r0 => {
                    return Err(files_error(format!("{} runs at {r} Hz, {f0} at {r0} Hz", i.name)))
                }
                Some(_) => {}
            }
        }
        let rate_hz = rate.map(|r| r.0).expect("at least one file");
        let align = if vendor.aligns_by_counter {
            Align::Counter
        } else {
            clock_alignment(
                vendor,
                config,
                &sites,
                &probes,
                vendor.align(clock_step_s.map_or(rate_hz, |s| 1.0 / s)),
                &mut note,
            )?
        };
        let reference = probes[0].first_raw();
        Ok(Plan {
            vendor,
            inputs: sites,
            reference,
            rate_hz,
            align,
            subject: config.subject,
        })
    }

    /// A plan of one file of bytes as `site` (fuzzing).
    pub(crate) fn of_bytes(
        vendor: &'static Vendor,
        bytes: &[u8],
        rate_hz: Option<f64>,
    ) -> Result<Plan, ImportError> {
        let mut input = Input {
            name: format!("fuzz.{}", vendor.extension()),
            source: Source::Bytes(bytes.into()),
            filled: Vec::new(),
        };
        let probe = Probe::read(vendor, &mut input)?;
        let steps = probe.steps(vendor.tick_s());
        let clear =
            common_step(&steps.iter().map(|s| s.1).collect::<Vec<_>>()).filter(|c| c.share >= CLEAR_SHARE);
        let stated = probe.preamble.rate.map(|r| r.0);
        let rate_hz = match probe.preamble.layout.clock {
            None => rate_hz.or(stated).unwrap_or(100.0),
            Some(_) => choose_shown_rate(rate_hz, stated, clear.map(|c| nominal(1.0 / c.step_s)))
                .map_err(|e| TableError::in_file(&input.name)(0, "rate", e.to_string()))?,
        };
        Ok(Plan {
            vendor,
            reference: probe.first_raw(),
            inputs: vec![(input, SensorSite::RightFoot)],
            rate_hz,
            align: vendor.align(clear.map_or(rate_hz, |c| 1.0 / period_s(&steps, c))),
            subject: 1,
        })
    }

    /// The key a row is placed by.
    fn key(&self, row: &Row) -> Option<u64> {
        match self.align {
            Align::Counter => row.counter,
            Align::Clock { .. } => row.clock,
        }
    }

    /// Opens every file at its first row that can be placed.
    pub(crate) fn open(&self) -> Result<Box<dyn FrameStream>, ImportError> {
        let mut heads = Vec::with_capacity(self.inputs.len());
        for (input, site) in &self.inputs {
            let mut file = SensorFile::open(self.vendor, input, self.reference)?;
            if let Align::Clock { .. } = self.align {
                // The clock places the rows; the packet counter is not read.
                file.preamble.layout.counter = None;
            }
            let mut next = file.next_row()?;
            while next.as_ref().is_some_and(|r| self.key(r).is_none()) {
                file.unplaced += 1;
                next = file.next_row()?;
            }
            if next.is_none() {
                return Err(TableError::in_file(&input.name)(
                    file.lines.line(),
                    "rows",
                    "no data rows".into(),
                )
                .into());
            }
            heads.push(Head {
                file,
                site: *site,
                next: None,
                pending: next,
                last: None,
                placed: 0,
                lost: 0,
                longest_gap: 0,
            });
        }
        let origin = heads
            .iter()
            .filter_map(|h| h.pending.as_ref().and_then(|r| self.key(r)))
            .min()
            .unwrap_or(0);
        let declared = self.inputs.iter().fold(0, |m, (_, s)| m | 1 << *s as u32);
        let mut stream = Lockstep {
            facts: StreamFacts {
                rate_hz: self.rate_hz,
                declared,
            },
            vendor: self.vendor,
            align: self.align,
            origin,
            subject: self.subject,
            heads,
            latest_start: None,
            off_grid: 0,
            on_taken_point: 0,
        };
        for k in 0..stream.heads.len() {
            stream.advance(k)?;
            let first = stream.heads[k].next.as_ref().map(|n| n.0);
            if let Some(idx) = first {
                if stream.latest_start.is_none_or(|(l, _)| idx > l) {
                    stream.latest_start = Some((idx, k));
                }
            }
        }
        Ok(Box::new(stream))
    }
}

/// The error of a file whose clock steps per packet (`steps`: the line of each step's
/// later row, s) have no clear most common one (`c`), when no rate is stated or given:
/// at the first step outside the most common group.
fn irregular(vendor: &Vendor, file: &str, steps: &[(usize, f64, f64)], c: CommonStep) -> TableError {
    let (lo, hi) = c.range;
    let (line, step, _) = steps
        .iter()
        .copied()
        .find(|(_, d, _)| *d < lo || *d > hi)
        .unwrap_or(steps[0]);
    TableError::in_file(file)(
        line,
        "SampleTimeFine",
        format!(
            "a step of {:.3} ms per packet: the steps of the first {} rows are irregular (the most common, {:.3} ms, is {:.0} % of them) and no `{}` line states the rate: give --rate",
            step * 1e3,
            steps.len() + 1,
            c.step_s * 1e3,
            c.share * 100.0,
            vendor.rate_line
        ),
    )
}

/// The clock's period, s: the ticks over the packets of the steps in the most common
/// group `c` (`steps` as [`Probe::steps`]), so rounded steps (8333 and 8334 µs) do not
/// drift.
fn period_s(steps: &[(usize, f64, f64)], c: CommonStep) -> f64 {
    let (lo, hi) = c.range;
    let (ticks, packets) = steps
        .iter()
        .filter(|s| (lo..=hi).contains(&s.1))
        .fold((0.0, 0.0), |(t, n), s| (t + s.1 * s.2, n + s.2));
    if packets > 0.0 {
        ticks / packets
    } else {
        c.step_s
    }
}

/// How files aligned by their clocks (DOT) are put into frames, `on_clock` when the
/// clocks agree: every file's SampleTimeFine span (first to last row) shares an instant
/// with every other's. Clocks that disagree (sensors not synchronised) are aligned on
/// the packet counter when every file states one `StartTime` (packet k of each file at
/// StartTime + k periods), with a warning `note`, unless the config requires synced
/// clocks; with different or missing StartTimes they are refused.
fn clock_alignment(
    vendor: &'static Vendor,
    config: &ImportConfig,
    sites: &[(Input, SensorSite)],
    probes: &[Probe],
    on_clock: Align,
    note: &mut impl FnMut(String),
) -> Result<Align, ImportError> {
    let Align::Clock { period_ticks } = on_clock else {
        return Ok(on_clock);
    };
    let Some(clocks) = probes.iter().map(|p| p.clock).collect::<Option<Vec<Span>>>() else {
        return Ok(on_clock);
    };
    let reference = clocks.first().map(|c| c.first_raw);
    let spans: Vec<(u64, u64)> = clocks
        .iter()
        .map(|c| {
            let first = Unwrap::new(vendor.clock_modulus, reference)
                .next(c.first_raw)
                .unwrap_or(c.first_raw);
            (first, first.saturating_add(c.ticks))
        })
        .collect();
    let late = (0..spans.len()).max_by_key(|&k| spans[k].0);
    let early = (0..spans.len()).min_by_key(|&k| spans[k].1);
    let (Some(late), Some(early)) = (late, early) else {
        return Ok(on_clock);
    };
    let (start, end) = (spans[late].0, spans[early].1);
    if start as f64 <= end as f64 + 0.25 * period_ticks {
        return Ok(on_clock);
    }
    let origin = spans.iter().map(|s| s.0).min().unwrap_or(0);
    let at = |t: u64| t.saturating_sub(origin) as f64 * vendor.tick_s();
    let apart = format!(
        "{} ends at {:.3} s of the clocks before {} starts at {:.3} s",
        sites[early].0.name,
        at(end),
        sites[late].0.name,
        at(start)
    );
    let files_error = |message: String| ImportError::Files {
        file: config.table.display().to_string(),
        message,
    };
    let starts: Vec<Option<&str>> = probes
        .iter()
        .map(|p| p.preamble.start.as_ref().map(|s| s.0.as_str()))
        .collect();
    if let Some(k) = starts.iter().position(Option::is_none) {
        return Err(files_error(format!(
            "{apart}: the files do not overlap (one recording?), and {} has no StartTime line to align them on",
            sites[k].0.name
        )));
    }
    let first = starts[0].unwrap_or_default();
    if starts.iter().any(|s| *s != Some(first)) {
        let mut seen: Vec<&str> = Vec::new();
        for s in starts.iter().flatten() {
            if !seen.contains(s) {
                seen.push(s);
            }
        }
        let list: Vec<String> = seen
            .iter()
            .map(|start| {
                let files: Vec<&str> = sites
                    .iter()
                    .zip(&starts)
                    .filter(|(_, s)| **s == Some(*start))
                    .map(|((i, _), _)| i.name.as_str())
                    .collect();
                format!("StartTime {}: {}", excerpt(start), files.join(", "))
            })
            .collect();
        return Err(files_error(format!(
            "{apart}, and their StartTimes differ ({}): the files are not one recording",
            list.join("; ")
        )));
    }
    if config.require_synced_clocks {
        return Err(files_error(format!(
            "the sensors' clocks were not synchronised ({apart}): refused by --require-synced-clocks (without it they are aligned on their StartTime and PacketCounter)"
        )));
    }
    if let Some(k) = probes.iter().position(|p| p.preamble.layout.counter.is_none()) {
        return Err(TableError::in_file(&sites[k].0.name)(
            probes[k].preamble.header_line,
            "PacketCounter",
            format!("no values: the sensors' clocks were not synchronised ({apart}), and without the counter the files cannot be aligned on their StartTime"),
        )
        .into());
    }
    note(format!(
        "warning: the sensors' clocks were not synchronised ({apart}): aligned on their one StartTime {} and PacketCounter instead (packet k of each file at StartTime + k periods)",
        excerpt(first)
    ));
    Ok(Align::Counter)
}

/// A counter's first value (raw) and how far it goes from there (unwrapped ticks).
#[derive(Debug, Clone, Copy)]
struct Span {
    first_raw: u64,
    ticks: u64,
}

/// A counter column followed through a file's first pass; cells that are no counter
/// value, repeat or go back are passed over (the read proper refuses them).
struct SpanScan {
    column: Option<usize>,
    unwrap: Unwrap,
    /// The first value, raw and unwrapped, and the last unwrapped.
    first: Option<(u64, u64)>,
    last: u64,
}

impl SpanScan {
    fn new(column: Option<usize>, modulus: u64) -> Self {
        SpanScan {
            column,
            unwrap: Unwrap::new(modulus, None),
            first: None,
            last: 0,
        }
    }

    fn see(&mut self, column: usize, cell: &str) {
        if self.column != Some(column) {
            return;
        }
        let Some(raw) = cell.parse::<u64>().ok().filter(|v| *v < self.unwrap.modulus) else {
            return;
        };
        if let Ok(total) = self.unwrap.next(raw) {
            self.first.get_or_insert((raw, total));
            self.last = total;
        }
    }

    fn span(&self) -> Option<Span> {
        self.first.map(|(first_raw, total)| Span {
            first_raw,
            ticks: self.last - total,
        })
    }
}

/// What a first pass over a whole file tells, in bounded memory: which columns have a
/// value in some row (the others are absent), and the spans of its counter and clock.
struct Scan {
    filled: Vec<bool>,
    counter: Option<Span>,
    clock: Option<Span>,
}

/// The first pass over `input` ([`Scan`]).
fn scan(vendor: &'static Vendor, input: &Input) -> Result<Scan, ImportError> {
    let mut lines = LineReader::new(input.open()?, &input.name);
    let layout = (vendor.read_preamble)(&mut lines, &input.name)?.layout;
    let mut filled = vec![false; layout.names.len()];
    let mut counter = SpanScan::new(layout.counter, vendor.counter_modulus);
    let mut clock = SpanScan::new(layout.clock, vendor.clock_modulus);
    let sep = vendor.separator();
    while let Some((_, text)) = lines.next_line()? {
        for (k, cell) in text.split(sep).enumerate().take(filled.len()) {
            let cell = cell.trim();
            if cell.is_empty() {
                continue;
            }
            filled[k] = true;
            counter.see(k, cell);
            clock.see(k, cell);
        }
    }
    Ok(Scan {
        filled,
        counter: counter.span(),
        clock: clock.span(),
    })
}

/// What a file tells before it is streamed: its preamble (columns without a value in
/// any row dropped), the spans of its counter and clock over the whole file, and the
/// line, counter and clock of its first rows with a clock value.
struct Probe {
    preamble: Preamble,
    counter: Option<Span>,
    clock: Option<Span>,
    rows: Vec<(usize, Option<u64>, u64)>,
}

impl Probe {
    /// Scans `input` (setting its filled columns), then reads its first rows.
    fn read(vendor: &'static Vendor, input: &mut Input) -> Result<Probe, ImportError> {
        let Scan {
            filled,
            counter,
            clock,
        } = scan(vendor, input)?;
        input.filled = filled;
        let mut file = SensorFile::open(vendor, input, (None, None))?;
        let layout = &file.preamble.layout;
        let c = vendor.columns();
        let header = |column: &str, message: &str| -> ImportError {
            TableError::in_file(&input.name)(file.preamble.header_line, column, message.into()).into()
        };
        if vendor.aligns_by_counter && layout.counter.is_none() {
            return Err(header(
                c.counter,
                "empty on every row: the files are aligned on it",
            ));
        }
        if !vendor.aligns_by_counter && layout.clock.is_none() {
            return Err(header(
                c.clock,
                "empty on every row: the files are synchronised on it",
            ));
        }
        let mut rows = Vec::new();
        let clocked = layout.clock.is_some();
        while clocked && rows.len() < RATE_PROBE_ROWS {
            let Some(row) = file.next_row()? else { break };
            if let Some(c) = row.clock {
                rows.push((row.line, row.counter, c));
            }
        }
        Ok(Probe {
            preamble: file.preamble,
            counter,
            clock,
            rows,
        })
    }

    /// The raw first counter and clock: what other files' are unwrapped against.
    fn first_raw(&self) -> (Option<u64>, Option<u64>) {
        (self.counter.map(|s| s.first_raw), self.clock.map(|s| s.first_raw))
    }

    /// The clock's steps per packet (s) between the first rows, each with the later
    /// row's line and its packets: the clock step over the counter step where both
    /// rows have a counter (so lost packets do not count), else the clock step.
    fn steps(&self, tick_s: f64) -> Vec<(usize, f64, f64)> {
        self.rows
            .windows(2)
            .map(|w| {
                let ((_, n0, c0), (line, n1, c1)) = (w[0], w[1]);
                let packets = match (n0, n1) {
                    (Some(a), Some(b)) if b > a => (b - a) as f64,
                    _ => 1.0,
                };
                (line, c1.saturating_sub(c0) as f64 * tick_s / packets, packets)
            })
            .collect()
    }
}

/// A file in the stream: its next row with its sequence, the sequence it gave last.
struct Head {
    file: SensorFile,
    site: SensorSite,
    next: Option<(u64, Row)>,
    /// A row read but not yet placed.
    pending: Option<Row>,
    last: Option<u64>,
    /// Sequences given, those skipped between its first and last (lost samples), and
    /// the longest run of those.
    placed: u64,
    lost: u64,
    longest_gap: u64,
}

/// The files read in lock-step.
struct Lockstep {
    facts: StreamFacts,
    vendor: &'static Vendor,
    align: Align,
    origin: u64,
    subject: u32,
    heads: Vec<Head>,
    /// The latest first sequence of any file, and which.
    latest_start: Option<(u64, usize)>,
    /// Rows more than a quarter period off the clock grid.
    off_grid: usize,
    /// Rows on a grid point the file had a row for already.
    on_taken_point: usize,
}

impl Lockstep {
    /// Moves head `k` to its next placeable row.
    fn advance(&mut self, k: usize) -> Result<(), ImportError> {
        loop {
            let h = &mut self.heads[k];
            let row = match h.pending.take() {
                Some(r) => Some(r),
                None => h.file.next_row()?,
            };
            let Some(row) = row else {
                h.next = None;
                if let (Some(last), Some((start, j))) = (h.last, self.latest_start) {
                    if last < start {
                        let what = |seq: u64| match self.align {
                            Align::Counter => format!("packet {seq}"),
                            Align::Clock { period_ticks } => {
                                format!("{:.3} s", seq as f64 * period_ticks * self.vendor.tick_s())
                            }
                        };
                        return Err(ImportError::Files {
                            file: h.file.file.clone(),
                            message: format!(
                                "ends at {} before {} starts at {}: the files do not overlap (one recording?)",
                                what(last),
                                self.heads[j].file.file,
                                what(start)
                            ),
                        });
                    }
                }
                return Ok(());
            };
            let key = match self.align {
                Align::Counter => row.counter,
                Align::Clock { .. } => row.clock,
            };
            let Some(key) = key else {
                self.heads[k].file.unplaced += 1;
                continue;
            };
            let seq = match self.align {
                Align::Counter => key.saturating_sub(self.origin),
                Align::Clock { period_ticks } => {
                    let off = key.saturating_sub(self.origin) as f64;
                    let seq = (off / period_ticks).round();
                    if (off - seq * period_ticks).abs() > 0.25 * period_ticks {
                        self.off_grid += 1;
                        continue;
                    }
                    seq as u64
                }
            };
            if h.last.is_some_and(|l| seq <= l) {
                self.on_taken_point += 1;
                continue;
            }
            let since_s = self.seconds(seq);
            if since_s > MAX_DURATION_S {
                let column = match self.align {
                    Align::Counter => "PacketCounter",
                    Align::Clock { .. } => "SampleTimeFine",
                };
                return Err(TableError::in_file(&self.heads[k].file.file)(
                    row.line,
                    column,
                    format!("{since_s:.0} s after the first sample is beyond a session's length"),
                )
                .into());
            }
            let h = &mut self.heads[k];
            if let Some(l) = h.last {
                let gap = seq - l - 1;
                h.lost += gap;
                h.longest_gap = h.longest_gap.max(gap);
            }
            h.placed += 1;
            h.last = Some(seq);
            h.next = Some((seq, row));
            return Ok(());
        }
    }

    /// Time of sequence `seq` since the first frame, s.
    fn seconds(&self, seq: u64) -> f64 {
        match self.align {
            Align::Counter => seq as f64 / self.facts.rate_hz,
            Align::Clock { period_ticks } => seq as f64 * period_ticks * self.vendor.tick_s(),
        }
    }

    /// Sensor time of sequence `seq`: 1 s + its time since the first frame, ns.
    fn timestamp_ns(&self, seq: u64) -> u64 {
        1_000_000_000u64.saturating_add((self.seconds(seq) * 1e9).round() as u64)
    }
}

impl FrameStream for Lockstep {
    fn facts(&self) -> &StreamFacts {
        &self.facts
    }

    fn next_frame(&mut self) -> Result<Option<ImuFrame>, ImportError> {
        loop {
            let Some(seq) = self
                .heads
                .iter()
                .filter_map(|h| h.next.as_ref().map(|n| n.0))
                .min()
            else {
                return Ok(None);
            };
            let mut f = ImuFrame {
                sequence: seq,
                timestamp_ns: self.timestamp_ns(seq),
                subject_id: self.subject,
                ..Default::default()
            };
            for k in 0..self.heads.len() {
                let h = &self.heads[k];
                let Some((s, row)) = h.next else { continue };
                if s != seq {
                    continue;
                }
                if let Some(sample) = row.sample {
                    let site = h.site;
                    set_orientation(&mut f, site, sample.wxyz, World::ZUp).map_err(|e| {
                        TableError::in_file(&h.file.file)(row.line, "orientation", e.to_string())
                    })?;
                    let s = &mut f.samples[site as usize];
                    if let Some(g) = sample.gyro {
                        s.gyro_sensor = g.map(|x| x as f32);
                        s.status &= !status::GYRO_DERIVED;
                    }
                    if let Some(a) = sample.free_acc {
                        s.free_acc_world = a.map(|x| x as f32);
                        s.status &= !status::NO_FREE_ACC;
                    }
                }
                self.advance(k)?;
            }
            if f.valid_mask != 0 {
                return Ok(Some(f));
            }
        }
    }

    fn notices(&self) -> Vec<String> {
        let mut out = Vec::new();
        for h in &self.heads {
            let p = &h.file.preamble.layout;
            let name = &h.file.file;
            if h.file.missing > 0 {
                out.push(format!(
                    "{name}: {} rows with an empty or NaN orientation: missing samples",
                    h.file.missing
                ));
            }
            if h.file.cut_short > 0 {
                out.push(format!("{name}: its last row is cut short: skipped"));
            }
            if h.file.unplaced > 0 {
                let column = match self.align {
                    Align::Counter => self.vendor.columns().counter,
                    Align::Clock { .. } => self.vendor.columns().clock,
                };
                out.push(format!(
                    "{name}: {} rows with an empty {column}: they cannot be placed, skipped",
                    h.file.unplaced
                ));
            }
            if h.lost > 0 {
                let span = h.placed + h.lost;
                out.push(format!(
                    "{name}: {} of {span} samples lost ({:.1} %) between its first and last, the longest gap {} samples ({:.3} s): missing samples",
                    h.lost,
                    100.0 * h.lost as f64 / span as f64,
                    h.longest_gap,
                    self.seconds(h.longest_gap)
                ));
            }
            if p.free_acc.is_none() && p.acc.is_some() {
                out.push(format!(
                    "{name}: no FreeAcc columns: free acceleration derived from Acc and the orientation (R·Acc − g)"
                ));
            }
        }
        if self.off_grid > 0 {
            out.push(format!(
                "{} rows more than a quarter period from the clock's grid: skipped",
                self.off_grid
            ));
        }
        if self.on_taken_point > 0 {
            out.push(format!(
                "{} rows on a grid point their file had a row for already: skipped",
                self.on_taken_point
            ));
        }
        out
    }
}

/// Imports the recording `config.table` names (a folder of per-sensor files, or one
/// file) as a session; the output is checked first against every input file.
pub(crate) fn import(
    vendor: &'static Vendor,
    config: &ImportConfig,
    map: &[(String, SensorSite)],
    mut notice: impl FnMut(ImportNotice<'_>),
) -> Result<ImportReport, ImportError> {
    let name = config.table.display().to_string();
    if config.world == Some(World::YUp) {
        return Err(ImportError::Files {
            file: name,
            message: format!("{} files are z-up: --world y-up does not apply", vendor.name()),
        });
    }
    let mut notes = Vec::new();
    let plan = Plan::new(vendor, config, map, |n| notes.push(n))?;
    let paths: Vec<PathBuf> = plan
        .inputs
        .iter()
        .filter_map(|(i, _)| match &i.source {
            Source::Path(p) => Some(p.clone()),
            Source::Bytes(_) => None,
        })
        .chain(config.map.clone())
        .collect();
    let inputs: Vec<&Path> = paths.iter().map(PathBuf::as_path).collect();
    check_outputs(&inputs, &[&config.out], config.force)?;
    for n in &notes {
        notice(ImportNotice::Reader {
            file: &name,
            message: n,
        });
    }
    let source = format!("import {name} ({}, {} files)", vendor.name(), plan.inputs.len());
    import_stream(
        || plan.open(),
        &config.out,
        &name,
        config.subject,
        &source,
        notice,
    )
}

/// Reads a single file's bytes as `vendor` to its end or its first error (fuzzing).
pub(crate) fn read_bytes(vendor: &'static Vendor, bytes: &[u8]) {
    let Ok(plan) = Plan::of_bytes(vendor, bytes, None) else {
        return;
    };
    if let Ok(mut s) = plan.open() {
        while let Ok(Some(_)) = s.next_frame() {}
        let _ = s.notices();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counters_unwrap_across_files_and_wraps() {
        let mut u = Unwrap::new(1 << 16, None);
        assert_eq!(u.next(65_534).unwrap(), 65_536 + 65_534);
        assert_eq!(u.next(65_535).unwrap(), 65_536 + 65_535);
        assert_eq!(u.next(1).unwrap(), 65_536 + 65_537);
        assert!(u.next(1).is_err());
        assert!(u.next(0).is_err());
        // A second file starting after the wrap, referenced to the first's start.
        let mut v = Unwrap::new(1 << 16, Some(65_534));
        assert_eq!(v.next(3).unwrap(), 65_536 + 65_539);
        let mut w = Unwrap::new(1 << 16, Some(3));
        assert_eq!(w.next(65_534).unwrap(), 65_536 + 3 - 5);
    }

    #[test]
    fn stems_give_ids_longest_first() {
        let input = Input {
            name: "dir/MT_0120_00B421E6.txt".into(),
            source: Source::Bytes(Arc::from(&b""[..])),
            filled: Vec::new(),
        };
        assert_eq!(
            ids_of(&input, Some("tag")),
            ["tag", "MT_0120_00B421E6", "0120_00B421E6", "00B421E6"]
        );
        assert_eq!(shown_id(&input, None, &|_| false), "00B421E6");
    }

    #[test]
    fn dot_app_names_give_the_mac() {
        let named = |name: &str| Input {
            name: name.into(),
            source: Source::Bytes(Arc::from(&b""[..])),
            filled: Vec::new(),
        };
        let a = named("rec/Xsens DOT_D4-22-CD-00-03-7A_20210301_170505.csv");
        let b = named("rec/Xsens DOT_d422cd00037b_20210301_170505.csv");
        assert_eq!(
            ids_of(&a, Some("Xsens DOT"))[..2],
            ["Xsens DOT", "D4:22:CD:00:03:7A"]
        );
        assert_eq!(ids_of(&b, None)[0], "D4:22:CD:00:03:7B");
        // The tag and the date and time are every file's: the MAC shows it.
        let shared = |id: &str| id == "Xsens DOT" || id.ends_with("170505");
        assert_eq!(shown_id(&a, Some("Xsens DOT"), &shared), "D4:22:CD:00:03:7A");
        for m in ["D4:22:CD:00:03:7A", "d4-22-cd-00-03-7a", "D422CD00037A"] {
            assert!(names_id(m, "D4:22:CD:00:03:7A"), "{m}");
        }
        assert!(!names_id("D4:22:CD:00:03:7B", "D4:22:CD:00:03:7A"));
        // Twelve decimal digits in a name are a date and time; a 16-bit id is no MAC.
        assert_eq!(mac_of("202103011705", true), None);
        assert_eq!(mac_of("00B421E6", true), None);
        assert_eq!(mac_of("D4-22:CD-00-03-7A", false), None);
    }
}
