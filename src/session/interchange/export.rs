//! A session's sensor orientations as tables.

use std::path::{Path, PathBuf};

use super::{same_file, World};
use crate::session::format::SessionError;
use crate::session::{opensim, orientation_csv, reader};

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
    #[error("{file}: the output would overwrite the input")]
    SameFile { file: String },
    #[error("creating {file}")]
    Create {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("writing {file}")]
    Write {
        file: String,
        #[source]
        source: std::io::Error,
    },
}

/// Writes the tables `config` asks for from its session.
pub fn export(config: &ExportConfig) -> Result<ExportReport, ExportError> {
    let session = reader::read(&config.session)?;
    let loads = session.load_changes();
    let frames = &session.frames;
    let rate_hz = session.header.rate_hz;
    let outputs = [&config.orientations, &config.csv];
    if let Some(p) = outputs
        .into_iter()
        .flatten()
        .find(|p| same_file(&config.session, p))
    {
        return Err(ExportError::SameFile {
            file: p.display().to_string(),
        });
    }
    let mut written = Vec::new();
    if let Some(p) = &config.orientations {
        let world = config.world.unwrap_or(World::YUp);
        write_file(p, |out| opensim::write_orientations(frames, rate_hz, world, out))?;
        written.push((p.clone(), frames.len()));
    }
    if let Some(p) = &config.csv {
        let world = config.world.unwrap_or(World::ZUp);
        write_file(p, |out| {
            orientation_csv::write(frames, &loads, rate_hz, world, out)
        })?;
        written.push((p.clone(), frames.len()));
    }
    Ok(ExportReport {
        written,
        damage: session.damage,
    })
}

/// Creates `path` and writes it through a buffer by `write`.
fn write_file(
    path: &Path,
    write: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> Result<(), ExportError> {
    let file = || path.display().to_string();
    let created =
        std::fs::File::create(path).map_err(|source| ExportError::Create { file: file(), source })?;
    let mut out = std::io::BufWriter::new(created);
    write(&mut out)
        .and_then(|_| std::io::Write::flush(&mut out))
        .map_err(|source| ExportError::Write { file: file(), source })
}
