//! A session's sensor orientations as tables.

use std::path::{Path, PathBuf};

use super::World;
use crate::ergo::format::SessionError;
use crate::ergo::reader;
use crate::interchange::formats::{opensim, orientation_csv};
use crate::support::files::{check_outputs, Output, WriteError};

/// What to export.
#[derive(Debug, Clone)]
pub struct ExportConfig {
    /// Session file (`.ergo`).
    pub session: PathBuf,
    /// OpenSense orientation table to write (`.sto`).
    pub orientations: Option<PathBuf>,
    /// Orientation CSV to write (with angular rates and free accelerations).
    pub csv: Option<PathBuf>,
    /// World convention of the written files (default: y-up for `.sto`, z-up for CSV).
    pub world: Option<World>,
    /// Replace existing tables.
    pub force: bool,
}

/// What an export wrote.
#[derive(Debug)]
pub struct ExportReport {
    /// The files written and the frames in each.
    pub written: Vec<(PathBuf, usize)>,
    /// Why the session was read only in part (its records before the damage are
    /// exported).
    pub damage: Option<SessionError>,
}

/// Why an export failed.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error(transparent)]
    Session(#[from] SessionError),
    /// A table is the session, is given twice, exists (without `force`), or could not
    /// be written.
    #[error(transparent)]
    Output(#[from] WriteError),
}

/// Writes the tables `config` asks for from its session. The tables are checked
/// first ([`check_outputs`]) and appear only when both are complete ([`Output`]).
pub fn export(config: &ExportConfig) -> Result<ExportReport, ExportError> {
    let outputs: Vec<&Path> = [&config.orientations, &config.csv]
        .into_iter()
        .flatten()
        .map(PathBuf::as_path)
        .collect();
    check_outputs(&[&config.session], &outputs, config.force)?;
    let session = reader::read(&config.session)?;
    let loads = session.load_changes();
    let frames = &session.frames;
    let rate_hz = session.header.rate_hz;
    let mut done = Vec::new();
    if let Some(p) = &config.orientations {
        let world = config.world.unwrap_or(World::YUp);
        done.push(write_file(p, |out| {
            opensim::write_orientations(frames, rate_hz, world, out)
        })?);
    }
    if let Some(p) = &config.csv {
        let world = config.world.unwrap_or(World::ZUp);
        done.push(write_file(p, |out| {
            orientation_csv::write(frames, &loads, rate_hz, world, out)
        })?);
    }
    let mut written = Vec::new();
    for out in done {
        written.push((out.target().to_path_buf(), frames.len()));
        out.commit()?;
    }
    Ok(ExportReport {
        written,
        damage: session.damage,
    })
}

/// Writes `path`'s temporary file by `write`; the caller commits it.
fn write_file(
    path: &Path,
    write: impl FnOnce(&mut Output) -> std::io::Result<()>,
) -> Result<Output, ExportError> {
    let mut out = Output::create(path)?;
    write(&mut out).map_err(|source| WriteError::Write {
        file: path.display().to_string(),
        source,
    })?;
    Ok(out)
}
