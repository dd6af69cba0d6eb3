//! An orientation table as a session file.

use std::path::{Path, PathBuf};

use ergostream_proto::{status, HandLoad, ImuFrame};

use super::{derive_rates, import_stream, read_map, FrameStream, Imported, TableError, World, RATE_RANGE_HZ};
use crate::ergo::format::{Header, Record, SessionWriter};
use crate::interchange::absent_sensors;
use crate::interchange::formats::mvnx::{self, MvnxError};
use crate::interchange::formats::per_sensor::{self, head_of, Vendor};
use crate::interchange::formats::{movella_dot, opensim, orientation_csv, xsens_mt};
use crate::model::layout::SensorLayout;
use crate::support::files::{check_outputs, excerpt, Output, ReadError, WriteError};

/// Table formats `import` reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// OpenSim OpenSense orientation table.
    Sto,
    /// CSV with the columns in `README.md` (Sessions: CSV import).
    Csv,
    /// Xsens MT Manager text exports, one per sensor ([`crate::interchange::formats::xsens_mt`]).
    XsensMt,
    /// Movella DOT CSV exports, one per sensor ([`crate::interchange::formats::movella_dot`]).
    MovellaDot,
    /// Xsens MVN's XML export, read as a stream ([`crate::interchange::formats::mvnx`]).
    Mvnx,
}

impl Format {
    /// The format a file's extension names (`.sto`, `.csv`, `.mvnx`, any letter case).
    pub fn of(path: &Path) -> Option<Format> {
        match path.extension()?.to_str()?.to_ascii_lowercase().as_str() {
            "sto" => Some(Format::Sto),
            "csv" => Some(Format::Csv),
            "mvnx" => Some(Format::Mvnx),
            _ => None,
        }
    }

    /// The format of a file or folder by its contents: a folder of `.txt` files that
    /// start with `//` lines or a `PacketCounter<tab>` header is `XsensMt`; one of
    /// `.csv` files that start with `sep=` or have a `DeviceTag` line near the top is
    /// `MovellaDot`; a single such file likewise; any other file by [`Format::of`].
    pub fn sniff(path: &Path) -> Option<Format> {
        let vendors: [(&Vendor, Format); 2] = [
            (&xsens_mt::VENDOR, Format::XsensMt),
            (&movella_dot::VENDOR, Format::MovellaDot),
        ];
        let ext_is = |p: &Path, e: &str| p.extension().is_some_and(|x| x.eq_ignore_ascii_case(e));
        let looks = |p: &Path, v: &Vendor| ext_is(p, v.extension) && (v.looks_like)(&head_of(p));
        if path.is_dir() {
            let mut files: Vec<_> = std::fs::read_dir(path)
                .ok()?
                .take(1024)
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.is_file())
                .collect();
            files.sort();
            return vendors
                .into_iter()
                .find(|(v, _)| files.iter().any(|p| looks(p, v)))
                .map(|(_, f)| f);
        }
        vendors
            .into_iter()
            .find(|(v, _)| looks(path, v))
            .map(|(_, f)| f)
            .or_else(|| Format::of(path))
    }
}

/// What to import.
#[derive(Debug, Clone)]
pub struct ImportConfig {
    /// Orientation table (`.sto` or `.csv`), MVN export (`.mvnx`), or a per-sensor
    /// recording: a folder of its files or one of them.
    pub table: PathBuf,
    /// Session file to write (`.ergo`).
    pub out: PathBuf,
    /// Default: [`Format::sniff`].
    pub format: Option<Format>,
    /// Default: y-up for `.sto`; for CSV its `# world=` comment, else z-up.
    pub world: Option<World>,
    /// Sensor-name map file (`name = sensor` lines, or OpenSense's IMU mappings XML).
    pub map: Option<PathBuf>,
    /// Frame rate, Hz (default: the table's stated rate, else its time column's).
    pub rate_hz: Option<f64>,
    pub subject: u32,
    /// Replace an existing `out`.
    pub force: bool,
    /// Refuse per-sensor files whose clocks were not synchronised (Movella DOT)
    /// instead of aligning them on their shared `StartTime` and packet counter.
    pub require_synced_clocks: bool,
}

/// Something the importer noticed and went on.
#[derive(Debug, Clone, Copy)]
pub enum ImportNotice<'a> {
    /// Undecodable bytes in the table were replaced.
    NotUtf8 { file: &'a str },
    /// Columns that name none of our sensors.
    Ignored { file: &'a str, columns: &'a [String] },
    /// Rows closer than a quarter period to the previous one.
    DuplicateRows { file: &'a str, rows: usize },
    /// Sensors without a single sample.
    AbsentSensors {
        file: &'a str,
        sensors: &'a [&'static str],
    },
    /// What a reader skipped, replaced or derived, as a sentence.
    Reader { file: &'a str, message: &'a str },
}

impl std::fmt::Display for ImportNotice<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ImportNotice::NotUtf8 { file } => write!(
                f,
                "{file}: not valid UTF-8; undecodable bytes replaced (a number holding one is refused)"
            ),
            ImportNotice::Ignored { file, columns } => {
                let names: Vec<_> = columns.iter().map(|c| excerpt(c)).collect();
                write!(
                    f,
                    "{file}: columns without a sensor, ignored: {}",
                    names.join(", ")
                )
            }
            ImportNotice::DuplicateRows { file, rows } => write!(
                f,
                "{file}: {rows} rows less than a quarter period after the previous one, dropped"
            ),
            ImportNotice::AbsentSensors { file, sensors } => write!(
                f,
                "{file}: no samples of {}: left out of the session's sensor layout (their joints are assumed)",
                sensors.join(", ")
            ),
            ImportNotice::Reader { file, message } => write!(f, "{file}: {message}"),
        }
    }
}

/// What an import wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportReport {
    pub frames: usize,
    pub rate_hz: f64,
    /// Samples present, those with angular rates derived from the orientations, and
    /// those without free acceleration (zero).
    pub samples: usize,
    pub derived_rates: usize,
    pub no_free_acc: usize,
}

/// Why a table was not imported.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    #[error(
        "{file}: give --format (sto, csv, mvnx, xsens-mt or movella-dot): neither the name nor the contents say"
    )]
    UnknownFormat { file: String },
    /// A problem of a recording's files together (which sensor each is, whether they
    /// overlap and agree).
    #[error("{file}: {message}")]
    Files { file: String, message: String },
    /// An option the format has no use for.
    #[error("{option} does not apply to {format} files: {why}")]
    NotForFormat {
        option: &'static str,
        format: &'static str,
        why: &'static str,
    },
    #[error("--rate: {} Hz is outside {}-{} Hz", crate::support::text::Shown(*rate_hz), RATE_RANGE_HZ.start(), RATE_RANGE_HZ.end())]
    RateOutOfRange { rate_hz: f64 },
    /// The table or the map file could not be read, or is beyond its bounds.
    #[error(transparent)]
    Input(#[from] ReadError),
    #[error(transparent)]
    Table(#[from] TableError),
    #[error("{file} is a session file: --format, --world, --map and --rate are for recordings to import")]
    OptionsForSession { file: String },
    #[error(transparent)]
    Mvnx(#[from] MvnxError),
    #[error("{file}: no sample of any sensor: nothing to import")]
    NoSamples { file: String },
    /// The output is an input, exists (without `force`), or could not be written.
    #[error(transparent)]
    Output(#[from] WriteError),
}

/// Reads the table `config` names and writes its frames (rates derived where it has
/// none) and hand-load changes as a session; `notice` hears what was skipped or
/// replaced on the way. The output is checked first ([`check_outputs`]: not the table
/// or the map, not existing unless `force`) and appears only once complete
/// ([`Output`]).
pub fn import(
    config: &ImportConfig,
    mut notice: impl FnMut(ImportNotice<'_>),
) -> Result<ImportReport, ImportError> {
    let name = config.table.display().to_string();
    let Some(format) = config.format.or_else(|| Format::sniff(&config.table)) else {
        return Err(ImportError::UnknownFormat { file: name });
    };
    if let Some(rate_hz) = config.rate_hz.filter(|r| !RATE_RANGE_HZ.contains(r)) {
        return Err(ImportError::RateOutOfRange { rate_hz });
    }
    let mut inputs = vec![config.table.as_path()];
    inputs.extend(config.map.as_deref());
    check_outputs(&inputs, &[&config.out], config.force)?;
    let map = match &config.map {
        Some(p) => read_map(p)?,
        None => Vec::new(),
    };
    let table = || {
        std::fs::File::open(&config.table).map_err(|source| ReadError::Io {
            file: name.clone(),
            source,
        })
    };
    let (subject, rate) = (config.subject, config.rate_hz);
    let imported = match format {
        Format::Mvnx => return import_mvnx(config, &name, notice),
        Format::Sto => {
            let world = config.world.unwrap_or(World::YUp);
            opensim::read_orientations(table()?, &name, world, &map, subject, rate)?
        }
        Format::Csv => orientation_csv::read(table()?, &name, config.world, &map, subject, rate)?,
        Format::XsensMt => return per_sensor::import(&xsens_mt::VENDOR, config, &map, notice),
        Format::MovellaDot => return per_sensor::import(&movella_dot::VENDOR, config, &map, notice),
    };
    if imported.replaced {
        notice(ImportNotice::NotUtf8 { file: &name });
    }
    let Imported {
        mut frames,
        rate_hz,
        ignored,
        duplicate_rows,
        hand_loads,
        ..
    } = imported;
    if !ignored.is_empty() {
        notice(ImportNotice::Ignored {
            file: &name,
            columns: &ignored,
        });
    }
    if duplicate_rows > 0 {
        notice(ImportNotice::DuplicateRows {
            file: &name,
            rows: duplicate_rows,
        });
    }
    derive_rates(&mut frames, rate_hz);
    if frames.iter().all(|f| f.valid_mask == 0) {
        return Err(ImportError::NoSamples { file: name });
    }
    let absent = absent_sensors(&frames);
    if !absent.is_empty() {
        notice(ImportNotice::AbsentSensors {
            file: &name,
            sensors: &absent,
        });
    }
    let worn = SensorLayout::from_mask(frames.iter().fold(0, |m, f| m | f.valid_mask));
    let header = Header::new(subject, "paper", &format!("import {name}"), rate_hz).with_layout(worn);
    write_session(&config.out, &header, &frames, &hand_loads)?;
    Ok(report(&frames, rate_hz))
}

/// An MVNX file streamed into a session ([`import_stream`]). `--world` and `--map` are
/// refused: MVNX orientations are in MVN's z-up global frame, and its sensors are
/// named by MVN's labels.
fn import_mvnx(
    config: &ImportConfig,
    name: &str,
    notice: impl FnMut(ImportNotice<'_>),
) -> Result<ImportReport, ImportError> {
    let not_for = |option, why| ImportError::NotForFormat {
        option,
        format: "MVNX",
        why,
    };
    if config.world.is_some() {
        return Err(not_for(
            "--world",
            "its orientations are in MVN's global frame, z up",
        ));
    }
    if config.map.is_some() {
        return Err(not_for("--map", "its sensors are named by MVN's 17 labels"));
    }
    check_outputs(&[&config.table], &[&config.out], config.force)?;
    let open = || -> Result<Box<dyn FrameStream>, ImportError> {
        let r = mvnx::open(&config.table, name, config.subject, config.rate_hz)?;
        Ok(Box::new(r))
    };
    import_stream(
        open,
        &config.out,
        name,
        config.subject,
        &format!("import {name}"),
        notice,
    )
}

/// Writes `frames` with each hand-load change (sensor time ns, kg) before the first
/// frame after it.
fn write_session(
    path: &Path,
    header: &Header,
    frames: &[ImuFrame],
    hand_loads: &[(u64, f64)],
) -> Result<(), ImportError> {
    let mut out = Output::create(path)?;
    let write = |out: &mut Output| -> std::io::Result<()> {
        let mut w = SessionWriter::new(out, header)?;
        let load = |&(timestamp_ns, kg): &(u64, f64)| {
            Record::HandLoad(HandLoad {
                timestamp_ns,
                subject_id: header.subject_id,
                kg,
                ..Default::default()
            })
        };
        let mut loads = hand_loads.iter().peekable();
        for f in frames {
            while let Some(l) = loads.next_if(|l| l.0 <= f.timestamp_ns) {
                w.write(&load(l))?;
            }
            w.write(&Record::Imu(Box::new(*f)))?;
        }
        // Changes on rows dropped after the last frame still end the session's load.
        for l in loads {
            w.write(&load(l))?;
        }
        w.flush()
    };
    write(&mut out).map_err(|source| WriteError::Write {
        file: path.display().to_string(),
        source,
    })?;
    Ok(out.commit()?)
}

fn report(frames: &[ImuFrame], rate_hz: f64) -> ImportReport {
    let mut r = ImportReport {
        frames: frames.len(),
        rate_hz,
        samples: 0,
        derived_rates: 0,
        no_free_acc: 0,
    };
    for f in frames {
        let present = f
            .samples
            .iter()
            .enumerate()
            .filter(|(i, _)| f.valid_mask & (1 << i) != 0);
        for (_, s) in present {
            r.samples += 1;
            r.derived_rates += usize::from(s.status & status::GYRO_DERIVED != 0);
            r.no_free_acc += usize::from(s.status & status::NO_FREE_ACC != 0);
        }
    }
    r
}
