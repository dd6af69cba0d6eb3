//! `ergostream import` and `ergostream export`.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, ValueEnum};

use ergostream::interchange::{
    as_session, export, import, ExportConfig, Format, ImportConfig, ImportReport, SessionInput, World,
};

/// Table formats `import` reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FormatArg {
    /// OpenSim OpenSense orientation table.
    Sto,
    /// CSV with the columns in `README.md` (Sessions: CSV import).
    Csv,
    /// Xsens MT Manager text exports: a folder of one `.txt` file per sensor (or one).
    XsensMt,
    /// Movella DOT CSV exports: a folder of one `.csv` file per sensor (or one).
    MovellaDot,
    /// Xsens MVN XML export (sensorOrientation, sensorFreeAcceleration), streamed.
    Mvnx,
}

impl From<FormatArg> for Format {
    fn from(f: FormatArg) -> Format {
        match f {
            FormatArg::Sto => Format::Sto,
            FormatArg::Csv => Format::Csv,
            FormatArg::XsensMt => Format::XsensMt,
            FormatArg::MovellaDot => Format::MovellaDot,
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

/// How to read a recording that is not a session file (`import`, and `analyze` or
/// `replay` of such a recording).
#[derive(Debug, Clone, Default, Args)]
pub struct RecordingArgs {
    /// Format (default: from the contents: `//` lines or a `PacketCounter<tab>` header
    /// in `.txt` files: xsens-mt; `sep=,` or a `DeviceTag` line in `.csv` files:
    /// movella-dot; else the extension: `.sto`, `.csv`, `.mvnx`).
    #[arg(long, value_enum)]
    pub format: Option<FormatArg>,
    /// World convention of the table (default: y-up for `.sto`; for CSV its `# world=`
    /// comment, else z-up; not for MVNX, always z-up).
    #[arg(long, value_enum)]
    pub world: Option<WorldArg>,
    /// Sensor-name map for names other than the built-in ones: `name = sensor` lines
    /// (the sensor bare or quoted, so a TOML file works), or OpenSense's
    /// `myIMUMappings.xml` (by its `.xml` extension or a `<` start). Names: table
    /// columns, Xsens sensor ids, DOT device tags or file stems (not for MVNX, whose
    /// sensors are MVN's labels).
    #[arg(long, value_name = "FILE")]
    pub map: Option<PathBuf>,
    /// Frame rate, Hz (default: the table's stated rate, else its time column's or
    /// SampleTimeFine clock's; MVNX: the subject's frameRate, else the frames' time).
    #[arg(long, value_name = "HZ")]
    pub rate: Option<f64>,
    /// Refuse Movella DOT files whose clocks were not synchronised (default: align
    /// them on their shared StartTime and PacketCounter, with a warning).
    #[arg(long)]
    pub require_synced_clocks: bool,
}

impl RecordingArgs {
    /// The import of `input` as subject `subject` into `out`.
    pub fn import_config(
        &self,
        input: &std::path::Path,
        out: PathBuf,
        subject: u32,
        force: bool,
    ) -> ImportConfig {
        ImportConfig {
            table: input.to_path_buf(),
            out,
            format: self.format.map(Format::from),
            world: self.world.map(World::from),
            map: self.map.clone(),
            rate_hz: self.rate,
            subject,
            force,
            require_synced_clocks: self.require_synced_clocks,
        }
    }

    /// `input` as a session file to read: itself, or imported into a temporary one
    /// (subject `subject`), with what the import noticed and wrote on stderr.
    pub fn session(&self, input: &std::path::Path, subject: u32) -> Result<SessionInput> {
        let config = self.import_config(input, PathBuf::new(), subject, false);
        let s = as_session(config, |notice| eprintln!("{notice}"))?;
        if let Some(r) = &s.imported {
            eprintln!("{}: imported: {}", input.display(), summary(r));
        }
        Ok(s)
    }
}

/// What an import wrote, in a line.
fn summary(r: &ImportReport) -> String {
    format!(
        "{} frames at {} Hz; of {} samples, {} with angular rates derived from the \
         orientations, {} without free acceleration (zero)",
        r.frames, r.rate_hz, r.samples, r.derived_rates, r.no_free_acc
    )
}

#[derive(Debug, Clone, Args)]
pub struct ImportArgs {
    /// Orientation table (`.sto` or `.csv`), Xsens MVN export (`.mvnx`), or a
    /// per-sensor recording (Xsens MT Manager `.txt`, Movella DOT `.csv`): a folder of
    /// its files, or one of them.
    pub file: PathBuf,
    /// Session file to write (`.ergo`).
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    #[command(flatten)]
    pub recording: RecordingArgs,
    #[arg(long, default_value_t = 1)]
    pub subject: u32,
    /// Replace an existing session file.
    #[arg(long)]
    pub force: bool,
}

pub fn run_import(args: &ImportArgs) -> Result<()> {
    let config = args
        .recording
        .import_config(&args.file, args.out.clone(), args.subject, args.force);
    let r = import(&config, |notice| eprintln!("{notice}"))?;
    eprintln!("{}: {}", args.out.display(), summary(&r));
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
