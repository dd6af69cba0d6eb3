//! Any recording `import` reads, taken as a session: so `analyze` and `replay` accept
//! vendor files and tables in one command.

use std::io::Read;
use std::path::{Path, PathBuf};

use super::{import, ImportConfig, ImportError, ImportNotice, ImportReport};
use crate::ergo::format::MAGIC;
use crate::support::files::ReadError;

/// A session to read: the input itself, or a temporary import of it.
#[derive(Debug)]
pub struct SessionInput {
    path: PathBuf,
    /// The temporary folder of an import, removed when this is dropped.
    _temporary: Option<tempfile::TempDir>,
    /// What the import wrote, if the input was not a session.
    pub imported: Option<ImportReport>,
}

impl SessionInput {
    /// The session file to read.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Whether `path` is a file that starts with the session magic.
pub fn is_session(path: &Path) -> Result<bool, ReadError> {
    if path.is_dir() {
        return Ok(false);
    }
    let mut head = [0u8; MAGIC.len()];
    let mut f = std::fs::File::open(path).map_err(|e| ReadError::from_io(e, &path.display().to_string()))?;
    let mut n = 0;
    while n < head.len() {
        match f.read(&mut head[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(ReadError::from_io(e, &path.display().to_string())),
        }
    }
    Ok(n == head.len() && &head == MAGIC)
}

/// `config.table` as a session: itself when it is one ([`is_session`]; the import
/// options are then refused if given), else imported as `import` would (`config`'s
/// format, world, map, rate and subject) into a temporary file; `config.out` and
/// `config.force` are not used.
pub fn as_session(
    mut config: ImportConfig,
    notice: impl FnMut(ImportNotice<'_>),
) -> Result<SessionInput, ImportError> {
    if is_session(&config.table)? {
        if config.format.is_some()
            || config.world.is_some()
            || config.map.is_some()
            || config.rate_hz.is_some()
        {
            return Err(ImportError::OptionsForSession {
                file: config.table.display().to_string(),
            });
        }
        return Ok(SessionInput {
            path: config.table,
            _temporary: None,
            imported: None,
        });
    }
    let dir = tempfile::Builder::new()
        .prefix("ergostream-import-")
        .tempdir()
        .map_err(|source| ReadError::Io {
            file: std::env::temp_dir().display().to_string(),
            source,
        })?;
    config.out = dir.path().join("imported.ergo");
    config.force = false;
    let report = import(&config, notice)?;
    Ok(SessionInput {
        path: config.out,
        _temporary: Some(dir),
        imported: Some(report),
    })
}
