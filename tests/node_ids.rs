//! Another local user cannot keep the service from starting or hang it through
//! iceoryx2's node-id segment (`/dev/shm/<prefix>…_node.<version>.global_mgmt`): the
//! segment is private to the service's user, a damaged one of ours is replaced, and a
//! foreign one is refused at once with a clear error.

mod common;

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::PathBuf;
use std::time::Duration;

use common::procs::{ergostream, wait_exit, Prefix, Proc};
use common::scenario::Scenario;
use ergostream::ipc::IpcSettings;

/// The node-id segment of `prefix`, made by creating (and dropping) one node.
fn segment(prefix: &Prefix) -> PathBuf {
    let settings = IpcSettings::new(None, Some(&prefix.0)).unwrap();
    drop(settings.node("probe").unwrap());
    std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| {
            let n = p.file_name().unwrap().to_string_lossy();
            n.starts_with(&prefix.0) && n.ends_with(".global_mgmt")
        })
        .expect("iceoryx2 made a node-id segment")
}

fn mode(path: &PathBuf) -> u32 {
    std::fs::metadata(path).unwrap().mode() & 0o777
}

fn served_and_stopped(prefix: &Prefix) {
    Scenario::run(prefix, &["--subject-id", "1"]).stop();
}

#[test]
fn the_node_id_segment_is_private_to_its_user() {
    let prefix = Prefix::new("mgmt_private");
    let path = segment(&prefix);
    assert_eq!(mode(&path), 0o600, "{}", path.display());
    // One left open to everybody by an older version is closed at the next start.
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o666)).unwrap();
    served_and_stopped(&prefix);
    assert_eq!(mode(&path), 0o600);
}

#[test]
fn a_truncated_segment_is_replaced_and_the_service_starts() {
    let prefix = Prefix::new("mgmt_empty");
    let path = segment(&prefix);
    std::fs::File::create(&path).unwrap();
    served_and_stopped(&prefix);
    assert!(std::fs::metadata(&path).unwrap().len() > 0);
}

#[test]
fn a_segment_filled_with_garbage_is_replaced_and_the_service_starts() {
    let prefix = Prefix::new("mgmt_ff");
    let path = segment(&prefix);
    let len = std::fs::metadata(&path).unwrap().len() as usize;
    std::fs::write(&path, vec![0xFF; len]).unwrap();
    served_and_stopped(&prefix);
    assert_ne!(std::fs::read(&path).unwrap(), vec![0xFF; len]);
}

#[test]
fn a_segment_of_another_user_is_refused_at_once() {
    // SAFETY: geteuid(2) has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("skipped: making a file of another user needs root");
        return;
    }
    let prefix = Prefix::new("mgmt_foreign");
    let path = segment(&prefix);
    // Another user created it, empty, before the service's first start.
    std::fs::remove_file(&path).unwrap();
    std::fs::File::create(&path).unwrap();
    std::os::unix::fs::chown(&path, Some(65534), Some(65534)).unwrap();
    let mut run = Proc(
        ergostream(&prefix, &["run", "--subject-id", "1"])
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let status = wait_exit(&mut run, Duration::from_secs(20));
    let mut err = String::new();
    std::io::Read::read_to_string(run.0.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(!status.success());
    assert!(err.contains("belongs to uid 65534"), "{err}");
    assert!(err.contains(&*path.to_string_lossy()), "{err}");
}
