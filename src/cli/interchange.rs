//! `ergostream import` and `ergostream export`.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, ValueEnum};

use ergostream::session::interchange::{export, import, ExportConfig, Format, ImportConfig, World};

/// Table formats `import` reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FormatArg {
    /// OpenSim OpenSense orientation table.
    Sto,
    /// CSV with the columns in `README.md` (Sessions: CSV import).
    Csv,
    /// Xsens MVN XML export (sensorOrientation, sensorFreeAcceleration), streamed.
    Mvnx,
}

impl From<FormatArg> for Format {
    fn from(f: FormatArg) -> Format {
        match f {
            FormatArg::Sto => Format::Sto,
            FormatArg::Csv => Format::Csv,
            FormatArg::Mvnx => Format::Mvnx,
        }
    }
}

/// Which way is up in a table's world frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum WorldArg {
    /// Our convention: z up.
    ZUp,
    /// OpenSim's ground: y up (x unchanged, so file y = our z, file z = -our y).
    YUp,
}

impl From<WorldArg> for World {
    fn from(w: WorldArg) -> World {
        match w {
            WorldArg::ZUp => World::ZUp,
            WorldArg::YUp => World::YUp,
        }
    }
}

#[derive(Debug, Clone, Args)]
pub struct ImportArgs {
    /// Orientation table (`.sto` or `.csv`) or MVN export (`.mvnx`).
    pub file: PathBuf,
    /// Session file to write (`.ergo`).
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Table format (default: from the file's extension).
    #[arg(long, value_enum)]
    pub format: Option<FormatArg>,
    /// World convention of the table (default: y-up for `.sto`; for CSV its `# world=`
    /// comment, else z-up; not for MVNX, always z-up).
    #[arg(long, value_enum)]
    pub world: Option<WorldArg>,
    /// Column-name map (`column = sensor` lines) for names other than the built-in ones
    /// (not for MVNX, whose sensors are MVN's labels).
    #[arg(long, value_name = "FILE")]
    pub map: Option<PathBuf>,
    /// Frame rate, Hz (default: the table's stated rate, else its time column's; MVNX:
    /// the subject's frameRate, else the frames' time).
    #[arg(long, value_name = "HZ")]
    pub rate: Option<f64>,
    #[arg(long, default_value_t = 1)]
    pub subject: u32,
    /// Replace an existing session file.
    #[arg(long)]
    pub force: bool,
}

pub fn run_import(args: &ImportArgs) -> Result<()> {
    let config = ImportConfig {
        table: args.file.clone(),
        out: args.out.clone(),
        format: args.format.map(Format::from),
        world: args.world.map(World::from),
        map: args.map.clone(),
        rate_hz: args.rate,
        subject: args.subject,
        force: args.force,
    };
    let r = import(&config, |notice| eprintln!("{notice}"))?;
    eprintln!(
        "{}: {} frames at {} Hz; of {} samples, {} with angular rates derived from the \
         orientations, {} without free acceleration (zero)",
        args.out.display(),
        r.frames,
        r.rate_hz,
        r.samples,
        r.derived_rates,
        r.no_free_acc
    );
    Ok(())
}

#[derive(Debug, Clone, Args)]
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
    pub world: Option<WorldArg>,
    /// Replace existing tables.
    #[arg(long)]
    pub force: bool,
}

pub fn run_export(args: &ExportArgs) -> Result<()> {
    let config = ExportConfig {
        session: args.file.clone(),
        orientations: args.orientations.clone(),
        csv: args.csv.clone(),
        world: args.world.map(World::from),
        force: args.force,
    };
    let r = export(&config)?;
    if let Some(d) = &r.damage {
        eprintln!("warning: {d}; exporting the records before it");
    }
    for (path, frames) in &r.written {
        eprintln!("{}: {frames} frames", path.display());
    }
    Ok(())
}
