//! `bridge zenoh` on the loopback: unauthenticated and mismatched peers refused (user
//! and password, mutual TLS), every frame they put counted undelivered. (Between hosts
//! in network namespaces: netns_bridge_zenoh.rs.)

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

use common::procs::{wait_for, Prefix};
use common::zenoh::{read_centre, replay, serial, session, sum, Bridge, Reader, ReaderControl, USERS};
use ergostream_proto::ImuFrame;

/// A free TCP port on the loopback.
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A gateway bridge on the loopback exporting imu of subjects 1-5, with `security`
/// (an [auth] or [tls] section, or nothing) appended.
fn loopback_gateway(dir: &Path, name: &str, endpoint: &str, security: &str) -> PathBuf {
    let file = dir.join(format!("{name}.toml"));
    std::fs::write(
        &file,
        format!(
            "site = \"plant\"\nconnect = [\"{endpoint}\"]\nexport = [\"imu\"]\ngateway = \"gw1\"\n\
             subjects = [1, 2, 3, 4, 5]\n{security}"
        ),
    )
    .unwrap();
    file
}

/// Starts a gateway bridge, lets the replay stream for `seconds` and stops it;
/// returns its summary.
fn stream_through(prefix: &Prefix, config: &Path, seconds: u64) -> serde_json::Value {
    let mut b = Bridge::start(None, prefix, config);
    b.wait_ready();
    std::thread::sleep(Duration::from_secs(seconds));
    b.stop()
}

fn centre_reader(prefix: &Prefix) -> (Arc<ReaderControl>, std::thread::JoinHandle<Reader>) {
    let control = Arc::new(ReaderControl::default());
    let reader = read_centre(None, prefix.0.clone(), "centre", control.clone());
    wait_for("the reader", Duration::from_secs(10), || {
        control.ready.load(Ordering::Relaxed)
    });
    (control, reader)
}

#[test]
fn unauthenticated_and_mismatched_peers_are_refused() {
    let _one = serial();
    let dir = tempfile::tempdir().unwrap();
    let (pc, pg) = (Prefix::new("ac"), Prefix::new("ag"));
    let file = session(dir.path(), &pc);
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    std::fs::write(dir.path().join("users.txt"), USERS).unwrap();
    let centre_cfg = dir.path().join("centre.toml");
    std::fs::write(
        &centre_cfg,
        format!(
            "site = \"plant\"\nlisten = [\"{endpoint}\"]\nimport = [\"imu\"]\ngateway = \"centre\"\n\
             [auth]\nusers_file = \"users.txt\"\n"
        ),
    )
    .unwrap();
    let mut centre = Bridge::start(None, &pc, &centre_cfg);
    centre.wait_ready();
    let (control, reader) = centre_reader(&pc);
    let _replay = replay(None, &pg, &file, 1, 5, "gw1");

    let none = loopback_gateway(dir.path(), "none", &endpoint, "");
    let wrong = loopback_gateway(
        dir.path(),
        "wrong",
        &endpoint,
        "[auth]\nuser = \"gw1\"\npassword = \"guessed\"\n",
    );
    let stranger = loopback_gateway(
        dir.path(),
        "stranger",
        &endpoint,
        "[auth]\nuser = \"mallory\"\npassword = \"gw1-secret\"\n",
    );
    for (what, cfg) in [
        ("no credentials", &none),
        ("a wrong password", &wrong),
        ("an unknown user", &stranger),
    ] {
        let s = stream_through(&pg, cfg, 3);
        let (frames, undelivered) = (sum(&s, "exported", "frames"), sum(&s, "exported", "undelivered"));
        assert!(frames > 500, "{what}: the gateway streamed ({frames})");
        assert_eq!(undelivered, frames, "{what}: nothing delivered");
        assert_eq!(
            control.received.load(Ordering::Relaxed),
            0,
            "{what}: frames arrived"
        );
    }
    let good = loopback_gateway(
        dir.path(),
        "good",
        &endpoint,
        "[auth]\nuser = \"gw1\"\npassword = \"gw1-secret\"\n",
    );
    let s = stream_through(&pg, &good, 3);
    let delivered = sum(&s, "exported", "frames") - sum(&s, "exported", "undelivered");
    assert!(
        delivered > 500,
        "the authenticated gateway's frames go through ({s})"
    );

    // A peer speaking another wire format: refused with both names, not misread.
    let mut config = zenoh::Config::default();
    for (k, v) in [
        ("mode", "\"peer\"".to_string()),
        ("connect/endpoints", format!("[\"{endpoint}\"]")),
        ("listen/endpoints", "[]".to_string()),
        ("scouting/multicast/enabled", "false".to_string()),
        ("transport/auth/usrpwd/user", "\"gw2\"".to_string()),
        ("transport/auth/usrpwd/password", "\"gw2-secret\"".to_string()),
    ] {
        config.insert_json5(k, &v).unwrap();
    }
    use zenoh::Wait;
    let session = zenoh::open(config).wait().unwrap();
    let publisher = session
        .declare_publisher("ergostream/plant/1/imu")
        .encoding(
            zenoh::bytes::Encoding::APPLICATION_OCTET_STREAM.with_schema("ergostream.ImuFrame.v1;format=2"),
        )
        .wait()
        .unwrap();
    let before = control.received.load(Ordering::Relaxed);
    let frame = ImuFrame {
        subject_id: 1,
        ..Default::default()
    };
    let bytes = ergostream::bridge::zenoh::payload::as_bytes(&frame).to_vec();
    wait_for("the refusal", Duration::from_secs(15), || {
        publisher
            .put(bytes.clone())
            .attachment(0u64.to_le_bytes())
            .wait()
            .unwrap();
        std::thread::sleep(Duration::from_millis(100));
        centre.count("refused a frame") > 0
    });
    drop(publisher);
    session.close().wait().unwrap();
    let log = centre.log();
    assert!(
        log.contains("format=2") && log.contains(&format!("format={}", ergostream_proto::FORMAT_VERSION)),
        "{log}"
    );
    assert_eq!(
        control.received.load(Ordering::Relaxed),
        before,
        "a refused frame arrived"
    );
    control.stop.store(true, Ordering::Relaxed);
    reader.join().unwrap();
    let c = centre.stop();
    assert!(sum(&c, "imported", "refused") >= 1);
}

#[test]
fn tls_refuses_a_peer_without_the_sites_certificate() {
    let _one = serial();
    let dir = tempfile::tempdir().unwrap();
    let certs = dir.path().join("certs");
    let rogue = dir.path().join("rogue");
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/zenoh/make-certs.sh");
    for (d, hosts) in [
        (&certs, &["centre=127.0.0.1,localhost", "gw1"][..]),
        (&rogue, &["gw1"][..]),
    ] {
        let status = Command::new("bash").arg(script).arg(d).args(hosts).status();
        match status {
            Ok(s) if s.success() => {}
            other => {
                eprintln!("tls_refuses_a_peer_without_the_sites_certificate: skipped: make-certs.sh (openssl) failed: {other:?}");
                return;
            }
        }
    }
    let (pc, pg) = (Prefix::new("tc"), Prefix::new("tg"));
    let file = session(dir.path(), &pc);
    let endpoint = format!("tls/127.0.0.1:{}", free_port());
    let tls = |d: &Path, host: &str| {
        format!(
            "[tls]\nroot_ca = \"{}\"\ncertificate = \"{}\"\nprivate_key = \"{}\"\n",
            certs.join("ca.pem").display(),
            d.join(format!("{host}.pem")).display(),
            d.join(format!("{host}.key")).display()
        )
    };
    let centre_cfg = dir.path().join("centre.toml");
    std::fs::write(
        &centre_cfg,
        format!(
            "site = \"plant\"\nlisten = [\"{endpoint}\"]\nimport = [\"imu\"]\ngateway = \"centre\"\n{}",
            tls(&certs, "centre")
        ),
    )
    .unwrap();
    let mut centre = Bridge::start(None, &pc, &centre_cfg);
    centre.wait_ready();
    let (control, reader) = centre_reader(&pc);
    let _replay = replay(None, &pg, &file, 1, 5, "gw1");

    let outsider = loopback_gateway(dir.path(), "outsider", &endpoint, &tls(&rogue, "gw1"));
    let s = stream_through(&pg, &outsider, 3);
    let (frames, undelivered) = (sum(&s, "exported", "frames"), sum(&s, "exported", "undelivered"));
    assert!(
        frames > 500 && undelivered == frames,
        "a certificate of another CA: {s}"
    );
    assert_eq!(control.received.load(Ordering::Relaxed), 0);

    let member = loopback_gateway(dir.path(), "member", &endpoint, &tls(&certs, "gw1"));
    let s = stream_through(&pg, &member, 3);
    let delivered = sum(&s, "exported", "frames") - sum(&s, "exported", "undelivered");
    assert!(delivered > 500, "the site's certificate goes through: {s}");
    control.drain_and_stop(Duration::from_millis(500));
    let r = reader.join().unwrap();
    assert!(r.subjects.values().map(|s| s.received).sum::<u64>() >= delivered);
    centre.stop();
}
