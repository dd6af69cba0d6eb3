//! iceoryx2's node-id segment: one shared-memory file per prefix,
//! `/dev/shm/<prefix><type hash>_node.<version>.global_mgmt`, holding the counter that
//! makes node ids unique. iceoryx2 0.10 creates it readable and writable by every local
//! user and never removes it, so another user could fill it (node creation then fails)
//! or truncate it (iceoryx2 then waits for it forever, start-up hangs). Before every
//! node is created here the segment is checked:
//!
//! - owned by another user, or not a regular file: refused ([`IpcSetupError::ForeignSegment`]);
//! - ours but empty (truncated, or a creation that never finished within iceoryx2's
//!   creation timeout) or its content refused by iceoryx2: removed and created anew,
//!   with a warning. Node ids stay unique: they also hold the process id and the
//!   creation time, the counter only separates nodes of one process in one instant;
//! - ours and open to others: made private (owner read and write only), and so is a
//!   segment iceoryx2 has just created, as soon as the node exists.
//!
//! What stays open: between iceoryx2 creating a new segment and the mode change
//! (microseconds, once per prefix and boot) another user could open it.

use std::fs::Metadata;
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use iceoryx2::config::Config;
use iceoryx2_bb_elementary::package_version::PackageVersion;

use super::IpcSetupError;

/// Where POSIX shared memory lives on Linux.
const SHM_DIR: &str = "/dev/shm";
/// Owner read and write: the mode a private segment gets.
const PRIVATE_MODE: u32 = 0o600;
/// How often a segment being created is looked at again.
const POLL: Duration = Duration::from_millis(10);

/// The node-id segment of `config`'s prefix, if it exists.
fn find(config: &Config) -> Result<Option<(PathBuf, Metadata)>, IpcSetupError> {
    let prefix = config.global.prefix.to_string();
    let ver = PackageVersion::get();
    let tail = format!(
        "_node.{}_{}_{}{}",
        ver.major(),
        ver.minor(),
        ver.patch(),
        config.global.node.global_mgmt_suffix
    );
    // The type hash between prefix and tail is the same for every prefix: learn it once.
    static NAME_MIDDLE: OnceLock<String> = OnceLock::new();
    if let Some(middle) = NAME_MIDDLE.get() {
        let path = Path::new(SHM_DIR).join(format!("{prefix}{middle}{tail}"));
        return match std::fs::symlink_metadata(&path) {
            Ok(meta) => Ok(Some((path, meta))),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(source) => Err(IpcSetupError::SegmentInspect { path, source }),
        };
    }
    let dir = std::fs::read_dir(SHM_DIR).map_err(|source| IpcSetupError::SegmentInspect {
        path: SHM_DIR.into(),
        source,
    })?;
    for entry in dir.flatten() {
        let name = entry.file_name();
        let Some(middle) = name
            .to_str()
            .and_then(|n| n.strip_prefix(&prefix))
            .and_then(|n| n.strip_suffix(&tail))
        else {
            continue;
        };
        if middle.is_empty() || !middle.bytes().all(|b| b.is_ascii_hexdigit()) {
            continue;
        }
        let path = entry.path();
        let meta = std::fs::symlink_metadata(&path).map_err(|source| IpcSetupError::SegmentInspect {
            path: path.clone(),
            source,
        })?;
        let _ = NAME_MIDDLE.set(middle.to_string());
        return Ok(Some((path, meta)));
    }
    Ok(None)
}

/// Checks the segment before a node is created: refuses a foreign one, repairs a
/// damaged one of ours, makes ours private. Returns within iceoryx2's creation timeout.
pub(super) fn check(config: &Config) -> Result<(), IpcSetupError> {
    // SAFETY: geteuid(2) has no preconditions.
    let uid = unsafe { libc::geteuid() };
    let started = Instant::now();
    loop {
        let Some((path, meta)) = find(config)? else {
            return Ok(());
        };
        if !meta.file_type().is_file() || meta.uid() != uid {
            return Err(IpcSetupError::ForeignSegment {
                path,
                owner: meta.uid(),
                uid,
            });
        }
        let mode = meta.mode() & 0o777;
        if meta.len() == 0 {
            // iceoryx2 creates it write-only and empty, then sizes and opens it.
            let creating = mode & 0o400 == 0;
            if creating && started.elapsed() < config.global.creation_timeout {
                std::thread::sleep(POLL);
                continue;
            }
            return remove_damaged(&path, "empty");
        }
        if mode & 0o077 != 0 {
            make_private(&path)?;
        }
        return Ok(());
    }
}

/// After iceoryx2 refused the segment's content: removes it if it is ours.
pub(super) fn discard_if_ours(config: &Config) -> Result<bool, IpcSetupError> {
    // SAFETY: geteuid(2) has no preconditions.
    let uid = unsafe { libc::geteuid() };
    match find(config)? {
        Some((path, meta)) if meta.file_type().is_file() && meta.uid() == uid => {
            remove_damaged(&path, "refused by iceoryx2")?;
            Ok(true)
        }
        _ => Ok(false),
    }
}

/// After a node was created: the segment iceoryx2 may just have created, made private.
pub(super) fn seal(config: &Config) -> Result<(), IpcSetupError> {
    // SAFETY: geteuid(2) has no preconditions.
    let uid = unsafe { libc::geteuid() };
    match find(config)? {
        Some((path, meta)) if meta.file_type().is_file() && meta.uid() == uid && meta.mode() & 0o077 != 0 => {
            make_private(&path)
        }
        _ => Ok(()),
    }
}

fn make_private(path: &Path) -> Result<(), IpcSetupError> {
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(PRIVATE_MODE)).map_err(|source| {
        IpcSetupError::SegmentInspect {
            path: path.into(),
            source,
        }
    })
}

fn remove_damaged(path: &Path, why: &str) -> Result<(), IpcSetupError> {
    tracing::warn!(
        segment = %path.display(),
        "iceoryx2's node-id segment is damaged ({why}); removed, a new one is created"
    );
    match std::fs::remove_file(path) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(source) => Err(IpcSetupError::SegmentInspect {
            path: path.into(),
            source,
        }),
    }
}
