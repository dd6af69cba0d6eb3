//! Who may speak for a subject, between hosts: `bridge zenoh` in network namespaces
//! joined by veth links (each "host" with its own iceoryx2 prefix, so Zenoh is the only
//! path between them), each test starting from a case that went wrong before:
//!
//! - a centre listening off the loopback with an empty users file and no credentials of
//!   its own (Zenoh then checks no one): refused at start, naming the file; with a real
//!   users file, a peer without credentials delivers nothing;
//! - a floor whose bridge says `subjects = [1]` but which is not subject 1's floor,
//!   started before and after the real suit's floor: its frames are refused and counted
//!   at the centre, every frame of the real suit reaches the centre's services;
//! - a loopback-only bridge whose Zenoh configuration turns multicast scouting on, with
//!   a rogue peer scouting on the network: the bridge is not found and sends it nothing.
//!
//! Plain Zenoh peers (the rogue, a peer without credentials) are this test program run
//! again in another namespace (`helper_plain_zenoh_peer`). Needs root and `ip netns`;
//! where the machine does not allow them the tests print why and pass as skipped.
//! (The same rules on the loopback: bridge_zenoh_trust.rs.)

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use common::procs::{spawn_collecting, wait_exit, wait_for, Lines, Prefix, Proc};
use common::zenoh::{
    ergostream_in, ip, read_centre, replay, serial, session, sum, Bridge, Namespaces, ReaderControl,
};

/// A centre, `ns[0]`, and `n` other hosts `ns[1..=n]`, host `g` joined to the centre by
/// a veth link: the centre is 10.`net`.`g`.1 on it, the host 10.`net`.`g`.2.
struct Hosts {
    ns: Namespaces,
    net: u8,
}

impl Hosts {
    fn centre_addr(&self, host: usize) -> String {
        format!("10.{}.{host}.1", self.net)
    }

    fn host_addr(&self, host: usize) -> String {
        format!("10.{}.{host}.2", self.net)
    }

    /// The centre's end of the link to `host`.
    fn centre_link(&self, host: usize) -> String {
        format!("{}l{host}", self.ns.0[0])
    }

    /// `host`'s end of its link to the centre.
    fn host_link(&self, host: usize) -> String {
        format!("{}l", self.ns.0[host])
    }

    fn name(&self, host: usize) -> Option<&str> {
        Some(self.ns.0[host].as_str())
    }
}

fn make_hosts(tag: &str, net: u8, n: usize) -> Result<Hosts, String> {
    let id = std::process::id() % 100_000;
    let names: Vec<String> = (0..=n).map(|h| format!("zt{id}{tag}{h}")).collect();
    let mut ns = Namespaces(Vec::new());
    for name in &names {
        ip(&["netns", "add", name])?;
        ns.0.push(name.clone());
        ip(&["-n", name, "link", "set", "lo", "up"])?;
    }
    let hosts = Hosts { ns, net };
    for g in 1..=n {
        let (a, b) = (hosts.centre_link(g), hosts.host_link(g));
        ip(&["link", "add", &a, "type", "veth", "peer", "name", &b])?;
        ip(&["link", "set", &a, "netns", &names[0]])?;
        ip(&["link", "set", &b, "netns", &names[g]])?;
        let (ca, ha) = (
            format!("{}/24", hosts.centre_addr(g)),
            format!("{}/24", hosts.host_addr(g)),
        );
        ip(&["-n", &names[0], "addr", "add", &ca, "dev", &a])?;
        ip(&["-n", &names[g], "addr", "add", &ha, "dev", &b])?;
        ip(&["-n", &names[0], "link", "set", &a, "up"])?;
        ip(&["-n", &names[g], "link", "set", &b, "up"])?;
    }
    Ok(hosts)
}

/// The hosts, or why this machine cannot make them (the test is then skipped).
fn hosts_or_skip(test: &str, tag: &str, net: u8, n: usize) -> Option<Hosts> {
    match make_hosts(tag, net, n) {
        Ok(h) => Some(h),
        Err(e) => {
            eprintln!("{test}: skipped: this machine does not allow network namespaces ({e})");
            None
        }
    }
}

/// Starts a bridge that must refuse its configuration; returns what it printed.
fn refused_start(ns: Option<&str>, prefix: &Prefix, config: &Path) -> String {
    let (mut p, _out, err) = spawn_collecting(&mut ergostream_in(
        ns,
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

/// Waits until a sending bridge's every subject has a receiver (`times` such lines).
fn wait_matched(b: &Bridge, centre: &Bridge, times: usize) {
    let start = Instant::now();
    while b.count("every subject has a receiver") < times {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the bridge's keys did not match the centre; bridge:\n{}\ncentre:\n{}",
            b.log(),
            centre.log()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The Zenoh id a bridge's banner shows.
fn banner_zid(b: &Bridge) -> String {
    let log = b.log();
    let line = log
        .lines()
        .find(|l| l.contains("ergostream bridge zenoh: site"))
        .unwrap_or_else(|| panic!("no banner: {log}"));
    line.split("Zenoh id ")
        .nth(1)
        .and_then(|r| r.split(',').next())
        .unwrap_or_else(|| panic!("no Zenoh id in {line}"))
        .to_string()
}

// ---------------------------------------------------------------------------------
// A plain Zenoh peer, run as this test program in another namespace.

/// What a plain Zenoh peer does (environment of `helper_plain_zenoh_peer`).
#[derive(Default)]
struct PlainPeer<'a> {
    listen: Option<&'a str>,
    connect: Option<&'a str>,
    /// Multicast scouting on this interface (and looking for peers with `scout`).
    scout_on: Option<&'a str>,
    /// Counts the samples of this key expression.
    subscribe: Option<&'a str>,
    /// Puts this many IMU frames of subject 1 on `ergostream/plant/1/imu`.
    publish: Option<u32>,
    seconds: f64,
}

/// A plain Zenoh peer running in namespace `ns`, printing what it sees.
struct Helper {
    _proc: Proc,
    out: Lines,
}

impl Helper {
    fn start(ns: &str, p: &PlainPeer) -> Helper {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", ns])
            .arg(std::env::current_exe().unwrap())
            .args([
                "--exact",
                "helper_plain_zenoh_peer",
                "--nocapture",
                "--test-threads=1",
            ])
            .env("ERGOSTREAM_TRUST_HELPER", "1")
            .env("HELPER_SECONDS", p.seconds.to_string())
            .env("RUST_LOG", "warn");
        for (k, v) in [
            ("HELPER_LISTEN", p.listen),
            ("HELPER_CONNECT", p.connect),
            ("HELPER_SCOUT_ON", p.scout_on),
            ("HELPER_SUBSCRIBE", p.subscribe),
        ] {
            if let Some(v) = v {
                c.env(k, v);
            }
        }
        if let Some(n) = p.publish {
            c.env("HELPER_PUBLISH", n.to_string());
        }
        let (proc, out, _err) = spawn_collecting(&mut c);
        let h = Helper { _proc: proc, out };
        wait_for("the plain Zenoh peer", Duration::from_secs(20), || {
            h.value("zid").is_some()
        });
        h
    }

    /// The value of the last `helper NAME VALUE` line (the test harness may print
    /// before it on the same line).
    fn value(&self, name: &str) -> Option<String> {
        let prefix = format!("helper {name} ");
        self.out
            .lock()
            .unwrap()
            .iter()
            .rev()
            .find_map(|l| l.find(&prefix).map(|i| l[i + prefix.len()..].to_string()))
    }

    fn values(&self, name: &str) -> Vec<String> {
        let prefix = format!("helper {name} ");
        self.out
            .lock()
            .unwrap()
            .iter()
            .filter_map(|l| l.find(&prefix).map(|i| l[i + prefix.len()..].to_string()))
            .collect()
    }

    fn done(&self) -> bool {
        self.value("done").is_some()
    }
}

/// Not a test: the plain Zenoh peer `Helper` runs (does nothing unless
/// `ERGOSTREAM_TRUST_HELPER` is set).
#[test]
fn helper_plain_zenoh_peer() {
    if std::env::var_os("ERGOSTREAM_TRUST_HELPER").is_none() {
        return;
    }
    use zenoh::Wait;
    let var = |k: &str| std::env::var(k).ok();
    let seconds: f64 = var("HELPER_SECONDS").and_then(|s| s.parse().ok()).unwrap_or(5.0);
    let mut config = zenoh::Config::default();
    let json = |list: Option<String>| format!("[{}]", list.map(|e| format!("\"{e}\"")).unwrap_or_default());
    config.insert_json5("mode", "\"peer\"").unwrap();
    config
        .insert_json5("listen/endpoints", &json(var("HELPER_LISTEN")))
        .unwrap();
    config
        .insert_json5("connect/endpoints", &json(var("HELPER_CONNECT")))
        .unwrap();
    match var("HELPER_SCOUT_ON") {
        Some(iface) => {
            config.insert_json5("scouting/multicast/enabled", "true").unwrap();
            config
                .insert_json5("scouting/multicast/interface", &format!("\"{iface}\""))
                .unwrap();
        }
        None => config
            .insert_json5("scouting/multicast/enabled", "false")
            .unwrap(),
    }
    let scout_config = config.clone();
    let session = zenoh::open(config).wait().unwrap();
    println!("helper zid {}", session.zid());
    let received = Arc::new(std::sync::atomic::AtomicU64::new(0));
    let _subscriber = var("HELPER_SUBSCRIBE").map(|key| {
        let r = received.clone();
        session
            .declare_subscriber(key)
            .callback(move |_| {
                r.fetch_add(1, Ordering::Relaxed);
            })
            .wait()
            .unwrap()
    });
    let start = Instant::now();
    if var("HELPER_SCOUT_ON").is_some() {
        let scout = zenoh::scout(
            zenoh::config::WhatAmI::Peer | zenoh::config::WhatAmI::Router,
            scout_config,
        )
        .wait()
        .unwrap();
        let until = start + Duration::from_secs_f64(seconds / 2.0);
        while Instant::now() < until {
            if let Ok(Some(hello)) = scout.recv_timeout(Duration::from_millis(200)) {
                println!("helper scouted {}", hello.zid());
            }
        }
        scout.stop();
    }
    if let Some(n) = var("HELPER_PUBLISH").and_then(|n| n.parse::<u32>().ok()) {
        use ergostream::bridge::zenoh::payload;
        use ergostream_proto::ImuFrame;
        let publisher = session
            .declare_publisher("ergostream/plant/1/imu")
            .encoding(payload::encoding::<ImuFrame>())
            .wait()
            .unwrap();
        // Let the route to the peer's subscriber settle.
        std::thread::sleep(Duration::from_secs(1));
        for i in 0..n {
            let frame = ImuFrame {
                subject_id: 1,
                sequence: u64::from(i),
                ..Default::default()
            };
            publisher
                .put(payload::as_bytes(&frame).to_vec())
                .attachment(u64::from(i).to_le_bytes())
                .wait()
                .unwrap();
            std::thread::sleep(Duration::from_millis(10));
        }
        println!("helper put {n}");
    }
    while start.elapsed() < Duration::from_secs_f64(seconds) {
        std::thread::sleep(Duration::from_millis(250));
        println!("helper received {}", received.load(Ordering::Relaxed));
    }
    println!("helper received {}", received.load(Ordering::Relaxed));
    println!("helper done 1");
    session.close().wait().unwrap();
}

// ---------------------------------------------------------------------------------

/// The finding: off the loopback, `[auth] users_file` naming an empty file and no user
/// or password of the bridge's own started, printed `peers authenticated`, and let a
/// peer without credentials deliver 150 of 150 frames.
#[test]
fn an_empty_users_file_off_the_loopback_refuses_to_start() {
    let _one = serial();
    let Some(hosts) = hosts_or_skip(
        "an_empty_users_file_off_the_loopback_refuses_to_start",
        "u",
        81,
        1,
    ) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let pc = Prefix::new("tuc");
    let cfg = dir.path().join("centre.toml");
    let write = |users: &str| {
        std::fs::write(dir.path().join("users.txt"), users).unwrap();
        std::fs::write(
            &cfg,
            format!(
                "site = \"plant\"\nlisten = [\"tcp/{}:7447\"]\nimport = [\"imu\"]\ngateway = \"centre\"\n\
                 [auth]\nusers_file = \"users.txt\"\n",
                hosts.centre_addr(1)
            ),
        )
        .unwrap();
    };
    let users_file = dir.path().join("users.txt").display().to_string();
    for empty in ["", "\n\n   \n"] {
        write(empty);
        let log = refused_start(hosts.name(0), &pc, &cfg);
        assert!(
            log.contains(&users_file) && log.contains("names no peer"),
            "the error names the file: {log}"
        );
        assert!(!log.contains("peers authenticated"), "{log}");
    }

    // With a users file that names a peer, one without credentials delivers nothing.
    write("floor1:floor1-secret\n");
    let mut centre = Bridge::start(hosts.name(0), &pc, &cfg);
    centre.wait_ready();
    let control = Arc::new(ReaderControl::default());
    let reader = read_centre(
        hosts.ns.0.first().cloned(),
        pc.0.clone(),
        "centre",
        control.clone(),
    );
    wait_for("the reader", Duration::from_secs(10), || {
        control.ready.load(Ordering::Relaxed)
    });
    let endpoint = format!("tcp/{}:7447", hosts.centre_addr(1));
    let anonymous = Helper::start(
        &hosts.ns.0[1],
        &PlainPeer {
            connect: Some(&endpoint),
            publish: Some(150),
            seconds: 4.0,
            ..Default::default()
        },
    );
    wait_for("the anonymous peer", Duration::from_secs(30), || anonymous.done());
    assert_eq!(anonymous.value("put").as_deref(), Some("150"));
    control.drain_and_stop(Duration::from_millis(500));
    let r = reader.join().unwrap();
    let c = centre.stop();
    println!(
        "empty users file: refused at start; with a users file, a peer without credentials put 150 frames, \
         {} arrived",
        r.subjects.values().map(|s| s.received).sum::<u64>()
    );
    assert!(r.subjects.is_empty(), "frames arrived: {:?}", r.subjects);
    assert_eq!(sum(&c, "imported", "received"), 0);
}

/// Which floor starts first in [`spoofing_floor`].
#[derive(Clone, Copy, Debug, PartialEq)]
enum First {
    Spoofer,
    RealSuit,
}

/// The finding: a floor configured with `subjects = [1]` but belonging to another floor
/// exported `imu` for subject 1; started first, the centre took its frames and skipped
/// every frame of the real suit; started second, a warning per frame and hundreds of
/// thousands of frames counted lost on the link.
fn spoofing_floor(test: &str, tag: &str, net: u8, first: First) {
    let _one = serial();
    let Some(hosts) = hosts_or_skip(test, tag, net, 2) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let prefixes = [
        Prefix::new(&format!("t{tag}c")),
        Prefix::new(&format!("t{tag}1")),
        Prefix::new(&format!("t{tag}2")),
    ];
    let file = session(dir.path(), &prefixes[0]);
    std::fs::write(
        dir.path().join("users.txt"),
        "floor1:floor1-secret\nfloor2:floor2-secret\n",
    )
    .unwrap();
    let write = |name: &str, text: String| -> PathBuf {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let centre_cfg = write(
        "centre.toml",
        format!(
            r#"site = "plant"
listen = ["tcp/{}:7447", "tcp/{}:7447"]
import = ["imu"]
gateway = "centre"
[auth]
user = "centre"
password = "centre-secret"
users_file = "users.txt"
[[peers]]
user = "floor1"
subjects = ["1-5"]
topics = ["imu"]
[[peers]]
user = "floor2"
subjects = ["11-15"]
topics = ["imu"]
"#,
            hosts.centre_addr(1),
            hosts.centre_addr(2)
        ),
    );
    let floor = |g: usize, subjects: &str| {
        write(
            &format!("floor{g}.toml"),
            format!(
                "site = \"plant\"\nconnect = [\"tcp/{}:7447\"]\nexport = [\"imu\"]\ngateway = \"floor{g}\"\n\
                 subjects = [{subjects}]\n[auth]\nuser = \"floor{g}\"\npassword = \"floor{g}-secret\"\n",
                hosts.centre_addr(g)
            ),
        )
    };
    // Floor 1 carries subjects 1-5; floor 2 claims subject 1, which is not its own.
    let (real_cfg, spoof_cfg) = (floor(1, "1, 2, 3, 4, 5"), floor(2, "1"));

    let mut centre = Bridge::start(hosts.name(0), &prefixes[0], &centre_cfg);
    centre.wait_ready();
    let control = Arc::new(ReaderControl::default());
    let reader = read_centre(
        hosts.ns.0.first().cloned(),
        prefixes[0].0.clone(),
        "centre",
        control.clone(),
    );
    wait_for("the reader", Duration::from_secs(10), || {
        control.ready.load(Ordering::Relaxed)
    });
    let start_real = || {
        let mut b = Bridge::start(hosts.name(1), &prefixes[1], &real_cfg);
        b.wait_ready();
        wait_matched(&b, &centre, 1);
        let r = replay(hosts.name(1), &prefixes[1], &file, 1, 5, "floor1");
        (b, r)
    };
    let start_spoofer = || {
        let mut b = Bridge::start(hosts.name(2), &prefixes[2], &spoof_cfg);
        b.wait_ready();
        wait_matched(&b, &centre, 1);
        let r = replay(hosts.name(2), &prefixes[2], &file, 1, 1, "floor2");
        (b, r)
    };
    let (real, spoofer) = match first {
        First::Spoofer => {
            let s = start_spoofer();
            std::thread::sleep(Duration::from_secs(2));
            (start_real(), s)
        }
        First::RealSuit => {
            let r = start_real();
            std::thread::sleep(Duration::from_secs(2));
            (r, start_spoofer())
        }
    };
    std::thread::sleep(Duration::from_secs(4));
    let ((real_bridge, real_replay), (spoof_bridge, spoof_replay)) = (real, spoofer);
    drop(spoof_replay);
    drop(real_replay);
    std::thread::sleep(Duration::from_secs(1));
    let spoofed = spoof_bridge.stop();
    let real = real_bridge.stop();
    control.drain_and_stop(Duration::from_secs(1));
    let r = reader.join().unwrap();
    let log = centre.log();
    let c = centre.stop();

    let spoofed_put = sum(&spoofed, "exported", "frames") - sum(&spoofed, "exported", "undelivered");
    let real_put = sum(&real, "exported", "frames") - sum(&real, "exported", "undelivered");
    let received: u64 = r.subjects.values().map(|s| s.received).sum();
    let holes: u64 = r.subjects.values().flat_map(|s| &s.holes).map(|h| h.1).sum();
    let refusals = log
        .lines()
        .filter(|l| l.contains("refused the frames of subject 1 from peer `floor2`"))
        .count();
    println!(
        "{test}: the spoofing floor put {spoofed_put} frames for subject 1, the centre refused {} \
         ({:?}); the real floor put {real_put}, the centre's services received {received} \
         ({} subjects, {holes} missing), {} lost on the link, {} sender restarts; {refusals} log line(s)",
        sum(&c, "imported", "forbidden"),
        c["imported"][0]["forbidden_frames"],
        r.subjects.len(),
        sum(&c, "imported", "link_lost"),
        sum(&c, "imported", "sender_restarts"),
    );
    assert!(spoofed_put > 300, "the spoofing floor streamed: {spoofed}");
    assert!(real_put > 1500, "the real floor streamed: {real}");
    // Every spoofed frame refused and counted, for that peer and subject.
    assert_eq!(sum(&c, "imported", "forbidden"), spoofed_put, "{c}");
    assert_eq!(
        c["imported"][0]["forbidden_frames"],
        serde_json::json!([{"peer": "floor2", "subject": 1, "frames": spoofed_put}])
    );
    assert_eq!(refusals, 1, "logged once per peer and subject:\n{log}");
    // Every frame of the real suit reached the centre's services, in order, and none else.
    assert_eq!(r.subjects.len(), 5);
    assert_eq!(received, real_put, "only and all the real floor's frames arrived");
    assert_eq!(holes, 0);
    for (subject, s) in &r.subjects {
        assert_eq!(s.first, Some(0), "subject {subject}: its first frames");
    }
    assert_eq!(sum(&c, "imported", "received"), real_put);
    assert_eq!(sum(&c, "imported", "link_lost"), 0);
    assert_eq!(sum(&c, "imported", "sequence_lost"), 0);
    assert_eq!(sum(&c, "imported", "sender_restarts"), 0);
    assert_eq!(sum(&c, "imported", "refused"), 0);
}

#[test]
fn a_spoofing_floor_started_first_is_refused() {
    spoofing_floor(
        "a_spoofing_floor_started_first_is_refused",
        "f",
        82,
        First::Spoofer,
    );
}

#[test]
fn a_spoofing_floor_started_second_is_refused() {
    spoofing_floor(
        "a_spoofing_floor_started_second_is_refused",
        "s",
        83,
        First::RealSuit,
    );
}

/// The finding: a bridge with a loopback-only configuration whose `zenoh_config` turned
/// multicast scouting on discovered a rogue peer on the network and streamed all its
/// frames to it, unauthenticated, under a `loopback only` banner.
#[test]
fn scouting_from_a_loopback_only_config_is_forced_off() {
    let _one = serial();
    let Some(hosts) = hosts_or_skip("scouting_from_a_loopback_only_config_is_forced_off", "m", 84, 1) else {
        return;
    };
    // The bridge's host is ns[0], the rogue's ns[1].
    let dir = tempfile::tempdir().unwrap();
    let prefix = Prefix::new("tmb");
    let file = session(dir.path(), &prefix);
    let iface = hosts.centre_link(1);
    std::fs::write(
        dir.path().join("zenoh.json5"),
        format!("{{ scouting: {{ multicast: {{ enabled: true, interface: \"{iface}\" }}, gossip: {{ enabled: true }} }} }}"),
    )
    .unwrap();
    let cfg = dir.path().join("floor1.toml");
    std::fs::write(
        &cfg,
        "site = \"plant\"\nlisten = [\"tcp/127.0.0.1:17447\"]\nexport = [\"imu\"]\ngateway = \"floor1\"\n\
         subjects = [1, 2, 3]\nzenoh_config = \"zenoh.json5\"\n",
    )
    .unwrap();
    let mut bridge = Bridge::start(hosts.name(0), &prefix, &cfg);
    bridge.wait_ready();
    let zid = banner_zid(&bridge);
    let log = bridge.log();
    assert!(log.contains("scouting off"), "{log}");
    assert!(log.contains("forced off"), "the forced scouting is told: {log}");
    let _replay = replay(hosts.name(0), &prefix, &file, 1, 3, "floor1");
    // A plain peer beside the bridge answering scouts: the rogue must find it (multicast
    // works between the two hosts) ...
    let decoy_endpoint = format!("tcp/{}:7448", hosts.centre_addr(1));
    let decoy = Helper::start(
        &hosts.ns.0[0],
        &PlainPeer {
            listen: Some(&decoy_endpoint),
            scout_on: Some(&iface),
            seconds: 14.0,
            ..Default::default()
        },
    );
    // ... and the rogue on the network: scouting, listening, taking every key of ours.
    let rogue_endpoint = format!("tcp/{}:7447", hosts.host_addr(1));
    let rogue_iface = hosts.host_link(1);
    let rogue = Helper::start(
        &hosts.ns.0[1],
        &PlainPeer {
            listen: Some(&rogue_endpoint),
            scout_on: Some(&rogue_iface),
            subscribe: Some("ergostream/**"),
            seconds: 8.0,
            ..Default::default()
        },
    );
    wait_for("the rogue", Duration::from_secs(30), || rogue.done());
    let summary = bridge.stop();
    let scouted = rogue.values("scouted");
    let decoy_zid = decoy.value("zid").unwrap();
    let received: u64 = rogue.value("received").unwrap().parse().unwrap();
    println!(
        "scouting: the bridge put {} frames; the rogue scouted {:?} (decoy {decoy_zid}, bridge {zid}) and received {received}",
        sum(&summary, "exported", "frames"),
        scouted
    );
    assert!(
        scouted.contains(&decoy_zid),
        "multicast scouting works between the hosts (the decoy was found): {scouted:?}"
    );
    assert!(
        !scouted.contains(&zid),
        "the bridge answered a scout: {scouted:?}"
    );
    assert!(
        sum(&summary, "exported", "frames") > 500,
        "the bridge streamed: {summary}"
    );
    assert_eq!(received, 0, "the rogue received frames");
    assert_eq!(
        sum(&summary, "exported", "undelivered"),
        sum(&summary, "exported", "frames"),
        "nothing was delivered anywhere: {summary}"
    );
}
