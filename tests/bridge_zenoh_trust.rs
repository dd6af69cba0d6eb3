//! Who may speak for a subject, on the loopback: configurations that would reach out
//! unauthenticated are refused at start (a connect endpoint off the loopback, scouting
//! without credentials), Zenoh's access control drops frames put under another peer's
//! name, the bridge refuses and counts those of a peer not allowed their subject, and
//! the listener logs the peers that connect and, with Zenoh's handshake log on, those
//! it refuses. (Between hosts in network namespaces: netns_zenoh_trust.rs.)

mod common;

use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

use common::procs::{spawn_collecting, wait_exit, wait_for, Prefix};
use common::zenoh::{ergostream_in, read_centre, replay, serial, session, sum, Bridge, ReaderControl};
use ergostream::bridge::zenoh::payload;
use ergostream_proto::ImuFrame;
use zenoh::Wait;

/// A free TCP port on the loopback.
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Starts a bridge that must refuse its configuration; returns what it printed.
fn refused_start(prefix: &Prefix, config: &Path) -> String {
    let (mut p, _out, err) = spawn_collecting(&mut ergostream_in(
        None,
        prefix,
        &["bridge", "zenoh", "--config", config.to_str().unwrap()],
    ));
    let status = wait_exit(&mut p, Duration::from_secs(30));
    std::thread::sleep(Duration::from_millis(100));
    let log = err.lock().unwrap().join("\n");
    assert!(!status.success(), "the bridge started: {log}");
    assert!(
        !log.contains("ergostream bridge zenoh: site"),
        "the bridge said it runs: {log}"
    );
    log
}

/// The finding: `connect` to an endpoint off the loopback without [auth] or [tls] was
/// accepted, under a `loopback only` banner.
#[test]
fn connect_off_the_loopback_without_authentication_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let prefix = Prefix::new("tco");
    let base = "site = \"plant\"\nexport = [\"imu\"]\ngateway = \"floor1\"\n";
    let plain = write(
        dir.path(),
        "plain.toml",
        &format!("{base}connect = [\"tcp/10.255.0.1:7447\"]\n"),
    );
    let log = refused_start(&prefix, &plain);
    assert!(
        log.contains("connect endpoint `tcp/10.255.0.1:7447` is off the loopback"),
        "{log}"
    );
    // A users file authenticates the peers that connect here, not this bridge.
    write(dir.path(), "users.txt", "centre:centre-secret\n");
    let users_only = write(
        dir.path(),
        "users-only.toml",
        &format!("{base}connect = [\"tcp/10.255.0.1:7447\"]\n[auth]\nusers_file = \"users.txt\"\n"),
    );
    let log = refused_start(&prefix, &users_only);
    assert!(log.contains("connect endpoint `tcp/10.255.0.1:7447`"), "{log}");
    // [tls] covers tls/ endpoints only.
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/zenoh/make-certs.sh");
    let made = std::process::Command::new("bash")
        .arg(script)
        .arg(dir.path().join("certs"))
        .arg("floor1")
        .status();
    if made.is_ok_and(|s| s.success()) {
        let certs = dir.path().join("certs");
        let tls = write(
            dir.path(),
            "tls.toml",
            &format!(
                "{base}connect = [\"tcp/10.255.0.1:7447\"]\n[tls]\nroot_ca = \"{}\"\ncertificate = \"{}\"\n\
                 private_key = \"{}\"\n",
                certs.join("ca.pem").display(),
                certs.join("floor1.pem").display(),
                certs.join("floor1.key").display()
            ),
        );
        let log = refused_start(&prefix, &tls);
        assert!(
            log.contains("connect endpoint `tcp/10.255.0.1:7447`: with [tls]"),
            "{log}"
        );
    } else {
        eprintln!("connect_off_the_loopback_without_authentication_is_refused: TLS case skipped: make-certs.sh (openssl) failed");
    }
    // On the loopback it starts, and the banner says where it connects.
    let _one = serial();
    let lo = write(
        dir.path(),
        "lo.toml",
        &format!("{base}connect = [\"tcp/127.0.0.1:{}\"]\n", free_port()),
    );
    let mut b = Bridge::start(None, &prefix, &lo);
    b.wait_ready();
    let log = b.log();
    assert!(
        log.contains("listening nowhere, connecting on the loopback only"),
        "{log}"
    );
    b.stop();
}

/// The finding's other half: scouting finds peers anywhere and connects to them; it is
/// refused without credentials (forced off otherwise: netns_zenoh_trust.rs).
#[test]
fn scouting_without_credentials_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let prefix = Prefix::new("tsc");
    let cfg = write(
        dir.path(),
        "scout.toml",
        "site = \"plant\"\nlisten = [\"tcp/127.0.0.1:17448\"]\nexport = [\"imu\"]\ngateway = \"floor1\"\n\
         scouting = true\n",
    );
    let log = refused_start(&prefix, &cfg);
    assert!(
        log.contains("scouting = true") && log.contains("[auth] user and password"),
        "{log}"
    );
    // Nor can a Zenoh configuration slip credentials past the checks.
    write(
        dir.path(),
        "zenoh.json5",
        "{ transport: { auth: { usrpwd: { dictionary_file: \"empty.txt\" } } } }",
    );
    let cfg = write(
        dir.path(),
        "sneaky.toml",
        "site = \"plant\"\nlisten = [\"tcp/127.0.0.1:17448\"]\nexport = [\"imu\"]\ngateway = \"floor1\"\n\
         zenoh_config = \"zenoh.json5\"\n",
    );
    let log = refused_start(&prefix, &cfg);
    assert!(
        log.contains("zenoh.json5") && log.contains("dictionary_file"),
        "{log}"
    );
}

/// A raw Zenoh session on the loopback, authenticated as `user`.
fn raw_session(endpoint: &str, user: &str, password: &str) -> zenoh::Session {
    let mut config = zenoh::Config::default();
    for (k, v) in [
        ("mode", "\"peer\"".to_string()),
        ("connect/endpoints", format!("[\"{endpoint}\"]")),
        ("listen/endpoints", "[]".to_string()),
        ("scouting/multicast/enabled", "false".to_string()),
        ("transport/auth/usrpwd/user", format!("\"{user}\"")),
        ("transport/auth/usrpwd/password", format!("\"{password}\"")),
    ] {
        config.insert_json5(k, &v).unwrap();
    }
    zenoh::open(config).wait().unwrap()
}

/// Puts `n` IMU frames of subject 1 on `key`.
fn put_frames(session: &zenoh::Session, key: &str, n: u64) {
    let publisher = session
        .declare_publisher(key.to_string())
        .encoding(payload::encoding::<ImuFrame>())
        .wait()
        .unwrap();
    for i in 0..n {
        let frame = ImuFrame {
            subject_id: 1,
            sequence: i,
            ..Default::default()
        };
        publisher
            .put(payload::as_bytes(&frame).to_vec())
            .attachment(i.to_le_bytes())
            .wait()
            .unwrap();
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Subjects bound to identities: a peer cannot put under another's name (Zenoh's access
/// control drops it before the bridge), and what it puts under its own name for a
/// subject it may not publish is refused, counted and logged once by the bridge.
#[test]
fn a_peer_cannot_speak_for_another_or_for_a_subject_not_its_own() {
    let _one = serial();
    let dir = tempfile::tempdir().unwrap();
    let pc = Prefix::new("tpc");
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    write(dir.path(), "users.txt", "gw1:gw1-secret\ngw2:gw2-secret\n");
    let cfg = write(
        dir.path(),
        "centre.toml",
        &format!(
            "site = \"plant\"\nlisten = [\"{endpoint}\"]\nimport = [\"imu\"]\ngateway = \"centre\"\n\
             [auth]\nusers_file = \"users.txt\"\n\
             [[peers]]\nuser = \"gw1\"\nsubjects = [\"1-5\"]\n\
             [[peers]]\nuser = \"gw2\"\nsubjects = [\"11-15\"]\n"
        ),
    );
    let mut centre = Bridge::start(None, &pc, &cfg);
    centre.wait_ready();
    let control = Arc::new(ReaderControl::default());
    let reader = read_centre(None, pc.0.clone(), "centre", control.clone());
    wait_for("the reader", Duration::from_secs(10), || {
        control.ready.load(Ordering::Relaxed)
    });
    let gw2 = raw_session(&endpoint, "gw2", "gw2-secret");
    std::thread::sleep(Duration::from_secs(1));
    // Under gw1's name and under no name: dropped by Zenoh, never seen.
    put_frames(&gw2, "ergostream/plant/1/imu/gw1", 50);
    put_frames(&gw2, "ergostream/plant/1/imu", 50);
    // Under its own name, a subject of gw1's: refused and counted by the bridge.
    put_frames(&gw2, "ergostream/plant/1/imu/gw2", 50);
    wait_for("the refusals", Duration::from_secs(10), || {
        centre.count("from peer `gw2`") > 0
    });
    gw2.close().wait().unwrap();
    // The real gw1 goes through.
    let gw1 = raw_session(&endpoint, "gw1", "gw1-secret");
    std::thread::sleep(Duration::from_secs(1));
    put_frames(&gw1, "ergostream/plant/1/imu/gw1", 50);
    gw1.close().wait().unwrap();
    control.drain_and_stop(Duration::from_millis(500));
    let r = reader.join().unwrap();
    let log = centre.log();
    let c = centre.stop();
    println!(
        "forged sender: 150 frames put by gw2 for subject 1 (50 under gw1's name, 50 under none, 50 under its own); \
         the centre counted {} forbidden ({}), {} refused; 50 by gw1, {} arrived",
        sum(&c, "imported", "forbidden"),
        c["imported"][0]["forbidden_frames"],
        sum(&c, "imported", "refused"),
        r.subjects.values().map(|s| s.received).sum::<u64>(),
    );
    assert_eq!(r.subjects.len(), 1);
    assert_eq!(r.subjects[&1].received, 50, "gw1's frames, and no other");
    assert_eq!(r.subjects[&1].first, Some(0));
    assert_eq!(sum(&c, "imported", "forbidden"), 50, "{c}");
    assert_eq!(
        c["imported"][0]["forbidden_frames"],
        serde_json::json!([{"peer": "gw2", "subject": 1, "frames": 50}])
    );
    assert_eq!(sum(&c, "imported", "refused"), 0);
    assert_eq!(sum(&c, "imported", "link_lost"), 0);
    let lines: Vec<&str> = log.lines().filter(|l| l.contains("from peer `gw2`")).collect();
    assert_eq!(lines.len(), 1, "once per peer and subject: {lines:?}");
    assert!(
        lines[0].contains("it may publish subjects 11-15 only"),
        "{lines:?}"
    );
    assert!(
        log.contains("peer `gw1` publishes (first frame: subject 1)"),
        "{log}"
    );
}

/// The finding: refused Zenoh peers were not logged at the listener. Zenoh refuses them
/// in its handshake and offers no hook; its own log line (debug level) is what shows
/// the reason, and the bridge logs every peer that does connect, and every frame of a
/// peer not allowed its subject.
#[test]
fn refused_peers_are_logged_at_the_listener() {
    let _one = serial();
    let dir = tempfile::tempdir().unwrap();
    let (pc, pg) = (Prefix::new("trc"), Prefix::new("trg"));
    let file = session(dir.path(), &pc);
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    write(dir.path(), "users.txt", "gw1:gw1-secret\ngw2:gw2-secret\n");
    let cfg = write(
        dir.path(),
        "centre.toml",
        &format!(
            "site = \"plant\"\nlisten = [\"{endpoint}\"]\nimport = [\"imu\"]\ngateway = \"centre\"\n\
             [auth]\nusers_file = \"users.txt\"\n\
             [[peers]]\nuser = \"gw1\"\nsubjects = [\"1-5\"]\n"
        ),
    );
    // The directive of docs/streaming.md, "Security": Zenoh's refusals at the handshake.
    let (proc, out, err) = spawn_collecting(
        ergostream_in(None, &pc, &["bridge", "zenoh", "--config", cfg.to_str().unwrap()]).env(
            "RUST_LOG",
            "info,zenoh=warn,zenoh_transport::unicast::establishment::accept=debug",
        ),
    );
    let mut centre = Bridge { proc, out, err };
    centre.wait_ready();
    let _replay = replay(None, &pg, &file, 1, 5, "gw1");
    let gateway = |name: &str, security: &str| {
        write(
            dir.path(),
            &format!("{name}.toml"),
            &format!(
                "site = \"plant\"\nconnect = [\"{endpoint}\"]\nexport = [\"imu\"]\ngateway = \"gw1\"\n\
                 subjects = [1, 2, 3, 4, 5]\n{security}"
            ),
        )
    };
    let mut zids = Vec::new();
    for (what, security, reason) in [
        ("no credentials", "", "Expected extension"),
        (
            "a wrong password",
            "[auth]\nuser = \"gw1\"\npassword = \"guessed\"\n",
            "Invalid password",
        ),
        (
            "an unknown user",
            "[auth]\nuser = \"mallory\"\npassword = \"x\"\n",
            "Invalid user",
        ),
    ] {
        let before = centre.count(reason);
        let mut b = Bridge::start(None, &pg, &gateway(&what.replace(' ', "-"), security));
        b.wait_ready();
        wait_for(&format!("the refusal of {what}"), Duration::from_secs(15), || {
            centre.count(reason) > before
        });
        zids.push((what, b.log()));
        b.stop();
    }
    // Authenticated, but not allowed subjects 1-5; then the real gw1.
    let mut other = Bridge::start(
        None,
        &pg,
        &gateway("gw2", "[auth]\nuser = \"gw2\"\npassword = \"gw2-secret\"\n"),
    );
    other.wait_ready();
    std::thread::sleep(Duration::from_secs(2));
    other.stop();
    let mut real = Bridge::start(
        None,
        &pg,
        &gateway("gw1", "[auth]\nuser = \"gw1\"\npassword = \"gw1-secret\"\n"),
    );
    real.wait_ready();
    std::thread::sleep(Duration::from_secs(2));
    let real_log = real.log();
    real.stop();
    std::thread::sleep(Duration::from_secs(1));
    let log = centre.log();
    let c = centre.stop();
    let connected = log
        .lines()
        .filter(|l| l.contains("Zenoh peer") && l.contains(" connected ("))
        .count();
    println!(
        "refused peers: {} handshake refusals in the centre's log, {connected} peers connected, \
         {} frames of gw2 forbidden",
        ["Expected extension", "Invalid password", "Invalid user"]
            .iter()
            .map(|r| log.matches(r).count())
            .sum::<usize>(),
        sum(&c, "imported", "forbidden")
    );
    let zid_of = |l: &str| {
        l.lines()
            .find(|x| x.contains("ergostream bridge zenoh: site"))
            .and_then(|x| x.split("Zenoh id ").nth(1))
            .and_then(|x| x.split(',').next())
            .unwrap()
            .to_string()
    };
    for (what, l) in &zids {
        let z = zid_of(l);
        assert!(
            !log.contains(&format!("Zenoh peer {z} connected")),
            "{what}: it connected:\n{log}"
        );
    }
    let z = zid_of(&real_log);
    assert!(log.contains(&format!("Zenoh peer {z} connected")), "{log}");
    assert!(log.contains(&format!("Zenoh peer {z} went away")), "{log}");
    assert_eq!(connected, 2, "gw2 and gw1 connected:\n{log}");
    let gw2_lines = log
        .lines()
        .filter(|l| l.contains("from peer `gw2`: this peer is not in [[peers]]"))
        .count();
    assert_eq!(gw2_lines, 5, "one line per subject of gw2:\n{log}");
    assert!(sum(&c, "imported", "forbidden") > 50, "{c}");
    assert!(
        sum(&c, "imported", "received") > 50,
        "gw1's frames went through: {c}"
    );
}

/// Subjects bound to TLS certificates: a peer is known by its certificate's common
/// name; one listed for other subjects is refused and counted, one not listed has its
/// frames dropped by Zenoh, the listed one goes through.
#[test]
fn tls_peers_are_bound_by_their_certificates_common_name() {
    let _one = serial();
    let dir = tempfile::tempdir().unwrap();
    let certs = dir.path().join("certs");
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/zenoh/make-certs.sh");
    let status = std::process::Command::new("bash")
        .arg(script)
        .arg(&certs)
        .args(["centre=127.0.0.1,localhost", "gw1", "gw2", "gw3"])
        .status();
    if !status.is_ok_and(|s| s.success()) {
        eprintln!(
            "tls_peers_are_bound_by_their_certificates_common_name: skipped: make-certs.sh (openssl) failed"
        );
        return;
    }
    let (pc, pg) = (Prefix::new("tlc"), Prefix::new("tlg"));
    let file = session(dir.path(), &pc);
    let endpoint = format!("tls/127.0.0.1:{}", free_port());
    let tls = |host: &str| {
        format!(
            "[tls]\nroot_ca = \"{}\"\ncertificate = \"{}\"\nprivate_key = \"{}\"\n",
            certs.join("ca.pem").display(),
            certs.join(format!("{host}.pem")).display(),
            certs.join(format!("{host}.key")).display()
        )
    };
    let cfg = write(
        dir.path(),
        "centre.toml",
        &format!(
            "site = \"plant\"\nlisten = [\"{endpoint}\"]\nimport = [\"imu\"]\ngateway = \"centre\"\n{}\
             [[peers]]\ncommon_name = \"gw1\"\nsubjects = [\"1-5\"]\n\
             [[peers]]\ncommon_name = \"gw2\"\nsubjects = [\"11-15\"]\n",
            tls("centre")
        ),
    );
    let mut centre = Bridge::start(None, &pc, &cfg);
    centre.wait_ready();
    let control = Arc::new(ReaderControl::default());
    let reader = read_centre(None, pc.0.clone(), "centre", control.clone());
    wait_for("the reader", Duration::from_secs(10), || {
        control.ready.load(Ordering::Relaxed)
    });
    let _replay = replay(None, &pg, &file, 1, 5, "gw1");
    let gateway = |host: &str| {
        write(
            dir.path(),
            &format!("{host}.toml"),
            &format!(
                "site = \"plant\"\nconnect = [\"{endpoint}\"]\nexport = [\"imu\"]\ngateway = \"gw1\"\n\
                 subjects = [1, 2, 3, 4, 5]\n{}",
                tls(host)
            ),
        )
    };
    let stream = |host: &str| {
        let mut b = Bridge::start(None, &pg, &gateway(host));
        b.wait_ready();
        std::thread::sleep(Duration::from_secs(3));
        let s = b.stop();
        sum(&s, "exported", "frames") - sum(&s, "exported", "undelivered")
    };
    // gw3: the site's certificate, not in [[peers]]: dropped by Zenoh.
    let unlisted = stream("gw3");
    std::thread::sleep(Duration::from_millis(500));
    assert_eq!(
        control.received.load(Ordering::Relaxed),
        0,
        "gw3's frames arrived"
    );
    // gw2: listed for subjects 11-15: refused and counted.
    let other = stream("gw2");
    std::thread::sleep(Duration::from_millis(500));
    assert_eq!(
        control.received.load(Ordering::Relaxed),
        0,
        "gw2's frames arrived"
    );
    // gw1: listed for subjects 1-5: through.
    let member = stream("gw1");
    control.drain_and_stop(Duration::from_millis(500));
    let r = reader.join().unwrap();
    let log = centre.log();
    let c = centre.stop();
    let received: u64 = r.subjects.values().map(|s| s.received).sum();
    println!(
        "TLS peers: gw3 (not listed) put {unlisted}, gw2 (subjects 11-15) put {other}, {} forbidden; \
         gw1 put {member}, {received} arrived",
        sum(&c, "imported", "forbidden")
    );
    assert!(unlisted > 500 && other > 500 && member > 500, "each streamed");
    assert_eq!(sum(&c, "imported", "forbidden"), other, "{c}");
    assert_eq!(received, member, "gw1's frames and no other");
    assert_eq!(
        log.lines()
            .filter(|l| l.contains("from peer `gw2`: it may publish subjects 11-15 only"))
            .count(),
        5,
        "once per subject:\n{log}"
    );
    assert!(
        !log.contains("peer `gw3`"),
        "gw3 never reached the bridge:\n{log}"
    );
}
