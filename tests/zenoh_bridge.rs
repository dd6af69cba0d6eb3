//! `bridge zenoh` between hosts: three "hosts" on this machine (network namespaces
//! joined by veth links, each with its own iceoryx2 prefix, so Zenoh is the only path
//! between them): two gateways each replaying 100 subjects at 100 Hz, one centre
//! receiving them; the centre's bridge killed and restarted; unauthenticated and
//! mismatched peers refused (on the loopback).
//!
//! The namespace tests need root and `ip netns`; where the machine does not allow them
//! they print why and pass as skipped. `ERGOSTREAM_ZENOH_TEST_SECONDS` sets the
//! three-host test's measured time (default 20 s).

mod common;

use std::collections::BTreeMap;
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::procs::{sigterm, spawn_collecting, wait_exit, wait_for, Lines, Prefix, Proc};
use ergostream::bench::{cpu_of, LatencyHistogram};
use ergostream::clock::monotonic_ns;
use ergostream::ipc::{GatewaySubscriber, IpcSettings};
use ergostream_proto::{ImuFrame, Topic};
use iceoryx2::prelude::*;

/// The tests here load the machine; one at a time.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("ip {}: {e}", args.join(" ")))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// Network namespaces removed (with their veth links) when dropped.
struct Namespaces(Vec<String>);

impl Drop for Namespaces {
    fn drop(&mut self) {
        for n in &self.0 {
            let _ = ip(&["netns", "del", n]);
        }
    }
}

/// A centre and two gateways: `ns[0]` the centre, `ns[1]`, `ns[2]` the gateways; the
/// centre is 10.`net`.1.1 towards the first and 10.`net`.2.1 towards the second.
struct Hosts {
    ns: Namespaces,
    net: u8,
}

impl Hosts {
    fn centre_addr(&self, gateway: usize) -> String {
        format!("10.{}.{gateway}.1", self.net)
    }
}

fn three_hosts(tag: &str, net: u8) -> Result<Hosts, String> {
    let id = std::process::id() % 100_000;
    let names: Vec<String> = ["c", "g1", "g2"]
        .iter()
        .map(|h| format!("ez{id}{tag}{h}"))
        .collect();
    let mut ns = Namespaces(Vec::new());
    for n in &names {
        ip(&["netns", "add", n])?;
        ns.0.push(n.clone());
        ip(&["-n", n, "link", "set", "lo", "up"])?;
    }
    for g in 1..=2usize {
        let (a, b) = (format!("ez{id}{tag}c{g}"), format!("ez{id}{tag}g{g}"));
        ip(&["link", "add", &a, "type", "veth", "peer", "name", &b])?;
        ip(&["link", "set", &a, "netns", &names[0]])?;
        ip(&["link", "set", &b, "netns", &names[g]])?;
        ip(&[
            "-n",
            &names[0],
            "addr",
            "add",
            &format!("10.{net}.{g}.1/24"),
            "dev",
            &a,
        ])?;
        ip(&[
            "-n",
            &names[g],
            "addr",
            "add",
            &format!("10.{net}.{g}.2/24"),
            "dev",
            &b,
        ])?;
        ip(&["-n", &names[0], "link", "set", &a, "up"])?;
        ip(&["-n", &names[g], "link", "set", &b, "up"])?;
    }
    Ok(Hosts { ns, net })
}

/// The hosts, or why this machine cannot make them (the test is then skipped).
fn hosts_or_skip(test: &str, tag: &str, net: u8) -> Option<Hosts> {
    match three_hosts(tag, net) {
        Ok(h) => Some(h),
        Err(e) => {
            eprintln!("{test}: skipped: this machine does not allow network namespaces ({e})");
            None
        }
    }
}

/// `ergostream args` in namespace `ns` (none: this one) with iceoryx2 prefix `prefix`.
fn ergostream_in(ns: Option<&str>, prefix: &Prefix, args: &[&str]) -> Command {
    let exe = env!("CARGO_BIN_EXE_ergostream");
    let mut c = match ns {
        Some(ns) => {
            let mut c = Command::new("ip");
            c.args(["netns", "exec", ns, exe]);
            c
        }
        None => Command::new(exe),
    };
    c.args(args)
        .env("ERGOSTREAM_IPC_PREFIX", &prefix.0)
        .env("RUST_LOG", "info,zenoh=warn");
    c
}

/// A session of the paper tasks to replay.
fn session(dir: &Path, prefix: &Prefix) -> PathBuf {
    let file = dir.join("s.ergo");
    let status = ergostream_in(
        None,
        prefix,
        &[
            "simulate",
            "--task",
            "paper-tasks",
            "--duration",
            "30",
            "--noise",
            "none",
            "--fast",
            "--force",
            "--out",
            file.to_str().unwrap(),
        ],
    )
    .stdout(Stdio::null())
    .status()
    .unwrap();
    assert!(status.success());
    file
}

fn replay(ns: Option<&str>, prefix: &Prefix, file: &Path, first: u32, n: u32, gateway: &str) -> Proc {
    let (p, _, _) = spawn_collecting(&mut ergostream_in(
        ns,
        prefix,
        &[
            "replay",
            file.to_str().unwrap(),
            "--fan-out",
            &n.to_string(),
            "--subject",
            &first.to_string(),
            "--stamp-at-send",
            "--loop",
            "--gateway",
            gateway,
        ],
    ));
    p
}

struct Bridge {
    proc: Proc,
    out: Lines,
    err: Lines,
}

impl Bridge {
    fn start(ns: Option<&str>, prefix: &Prefix, config: &Path) -> Self {
        let (proc, out, err) = spawn_collecting(&mut ergostream_in(
            ns,
            prefix,
            &["bridge", "zenoh", "--config", config.to_str().unwrap()],
        ));
        Bridge { proc, out, err }
    }

    fn count(&self, needle: &str) -> usize {
        self.err
            .lock()
            .unwrap()
            .iter()
            .filter(|l| l.contains(needle))
            .count()
    }

    fn wait_ready(&mut self) {
        let start = Instant::now();
        while self.count("ergostream bridge zenoh: site") == 0 {
            if let Some(status) = self.proc.0.try_wait().unwrap() {
                panic!("the bridge exited ({status}): {}", self.log());
            }
            assert!(
                start.elapsed() < Duration::from_secs(30),
                "bridge not ready: {}",
                self.log()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn log(&self) -> String {
        self.err.lock().unwrap().join("\n")
    }

    /// Stops it (SIGTERM) and returns its summary.
    fn stop(mut self) -> serde_json::Value {
        sigterm(&self.proc);
        let status = wait_exit(&mut self.proc, Duration::from_secs(20));
        assert!(status.success(), "bridge failed: {}", self.log());
        std::thread::sleep(Duration::from_millis(100));
        let out = self.out.lock().unwrap();
        let line = out.last().unwrap_or_else(|| panic!("no summary: {}", self.log()));
        serde_json::from_str(line).unwrap()
    }

    fn pid(&self) -> u32 {
        self.proc.0.id()
    }
}

fn sum(summary: &serde_json::Value, side: &str, field: &str) -> u64 {
    summary[side]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t[field].as_u64().unwrap())
        .sum()
}

/// What the centre's reader saw of one subject.
#[derive(Debug, Default, Clone)]
struct Seen {
    first: Option<u64>,
    last: u64,
    received: u64,
    /// Missing runs: (first missing sequence, how many).
    holes: Vec<(u64, u64)>,
    /// Received while measuring.
    measured: u64,
}

#[derive(Debug, Default)]
struct Reader {
    subjects: BTreeMap<u32, Seen>,
    latency: LatencyHistogram,
}

/// Moves the calling thread into namespace `ns`.
fn enter(ns: &str) {
    let f = std::fs::File::open(format!("/run/netns/{ns}")).unwrap();
    // SAFETY: setns(2) on a namespace file we opened; affects this thread only.
    let r = unsafe { libc::setns(f.as_raw_fd(), libc::CLONE_NEWNET) };
    assert_eq!(r, 0, "setns: {}", std::io::Error::last_os_error());
}

/// How the test steers the centre's reader.
#[derive(Default)]
struct ReaderControl {
    ready: AtomicBool,
    measuring: AtomicBool,
    stop: AtomicBool,
    received: AtomicU64,
}

impl ReaderControl {
    /// Waits until no frame arrived for `quiet` (the stream drained), then stops it.
    fn drain_and_stop(&self, quiet: Duration) {
        let mut last = (self.received.load(Ordering::Relaxed), Instant::now());
        let start = Instant::now();
        while last.1.elapsed() < quiet && start.elapsed() < Duration::from_secs(60) {
            std::thread::sleep(Duration::from_millis(50));
            let now = self.received.load(Ordering::Relaxed);
            if now != last.0 {
                last = (now, Instant::now());
            }
        }
        self.stop.store(true, Ordering::Relaxed);
    }
}

/// Reads the centre gateway's IMU frames (in namespace `ns`) until `stop`; latencies
/// only while `measuring`.
fn read_centre(
    ns: Option<String>,
    prefix: String,
    gateway: &'static str,
    control: Arc<ReaderControl>,
) -> std::thread::JoinHandle<Reader> {
    std::thread::spawn(move || {
        let ReaderControl {
            ready,
            measuring,
            stop,
            received,
        } = &*control;
        if let Some(ns) = &ns {
            enter(ns);
        }
        let settings = IpcSettings::new(None, Some(&prefix)).unwrap();
        let node = settings.node("zenoh-test-reader").unwrap();
        let sub = GatewaySubscriber::<ImuFrame>::new(&node, Topic::Imu, gateway).unwrap();
        let ws = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .unwrap();
        let _guard = ws.attach_notification(&sub.listener).unwrap();
        ready.store(true, Ordering::Relaxed);
        let mut r = Reader::default();
        while !stop.load(Ordering::Relaxed) {
            ws.wait_and_process_once_with_timeout(
                |_| CallbackProgression::Continue,
                Duration::from_millis(50),
            )
            .unwrap();
            sub.drain_events();
            while let Some(slice) = sub.receive().unwrap() {
                let now = monotonic_ns();
                let measure = measuring.load(Ordering::Relaxed);
                for f in slice.values() {
                    let s = r.subjects.entry(f.subject_id).or_default();
                    match s.first {
                        None => s.first = Some(f.sequence),
                        Some(_) if f.sequence > s.last + 1 => {
                            s.holes.push((s.last + 1, f.sequence - s.last - 1))
                        }
                        Some(_) => {}
                    }
                    s.last = f.sequence;
                    s.received += 1;
                    received.fetch_add(1, Ordering::Relaxed);
                    if measure {
                        s.measured += 1;
                        r.latency.add_ns(now.saturating_sub(f.timestamp_ns));
                    }
                }
            }
        }
        r
    })
}

const USERS: &str = "gw1:gw1-secret\ngw2:gw2-secret\ncentre:centre-secret\n";

/// Bridge configurations of the three hosts (user/password authentication).
fn configs(dir: &Path, hosts: &Hosts, per_gateway: &[u32]) -> Vec<PathBuf> {
    std::fs::write(dir.join("users.txt"), USERS).unwrap();
    let centre = dir.join("centre.toml");
    std::fs::write(
        &centre,
        format!(
            r#"site = "plant"
listen = ["tcp/{}:7447", "tcp/{}:7447"]
import = ["imu"]
export = ["control", "hand_load"]
gateway = "centre"
[auth]
user = "centre"
password = "centre-secret"
users_file = "users.txt"
"#,
            hosts.centre_addr(1),
            hosts.centre_addr(2)
        ),
    )
    .unwrap();
    let gateway = |g: u32| {
        let file = dir.join(format!("gw{g}.toml"));
        let first = 1 + per_gateway[..g as usize - 1].iter().sum::<u32>();
        let list: Vec<String> = (first..first + per_gateway[g as usize - 1])
            .map(|s| s.to_string())
            .collect();
        std::fs::write(
            &file,
            format!(
                r#"site = "plant"
connect = ["tcp/{}:7447"]
export = ["imu"]
import = ["control", "hand_load"]
gateway = "gw{g}"
subjects = [{}]
[auth]
user = "gw{g}"
password = "gw{g}-secret"
"#,
                hosts.centre_addr(g as usize),
                list.join(", ")
            ),
        )
        .unwrap();
        file
    };
    std::iter::once(centre)
        .chain((1..=per_gateway.len() as u32).map(gateway))
        .collect()
}

/// Waits until a gateway bridge's every subject has a receiver (`times` such lines).
fn wait_matched(b: &Bridge, centre: &Bridge, times: usize) {
    let start = Instant::now();
    while b.count("every subject has a receiver") < times {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the gateway's keys did not match the centre; gateway:\n{}\ncentre:\n{}",
            b.log(),
            centre.log()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn test_seconds() -> f64 {
    std::env::var("ERGOSTREAM_ZENOH_TEST_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20.0)
}

/// What one streaming run showed.
struct Outcome {
    subjects: usize,
    seconds: f64,
    received: u64,
    measured: u64,
    holes: u64,
    late_start: Vec<(u32, Option<u64>)>,
    exported: u64,
    undelivered: u64,
    centre: serde_json::Value,
    latency: LatencyHistogram,
    /// CPU per subject-frame, µs: the centre's bridge, then each gateway's.
    cpu_us: Vec<f64>,
}

impl Outcome {
    fn report(&self, what: &str) -> String {
        let gateways: Vec<String> = self.cpu_us[1..]
            .iter()
            .enumerate()
            .map(|(i, c)| format!("gateway {} {c:.2} µs", i + 1))
            .collect();
        format!(
            "{what}: {} subjects at 100 Hz, {} s measured: {} frames received at the centre ({} measured), \
             {} missing, {} undelivered; latency across the bridge p50 {} µs, p99 {} µs, max {:.0} µs; \
             bridge CPU per subject-frame: {}, centre {:.2} µs",
            self.subjects,
            self.seconds,
            self.received,
            self.measured,
            self.holes,
            self.undelivered,
            self.latency.percentile_us(0.5),
            self.latency.percentile_us(0.99),
            self.latency.max_ns as f64 / 1e3,
            gateways.join(", "),
            self.cpu_us[0],
        )
    }

    /// Nothing lost: every frame put arrived, in order, from each subject's first.
    fn assert_lossless(&self) {
        assert_eq!(self.holes, 0, "frames missing at the centre");
        assert!(
            self.late_start.is_empty(),
            "subjects whose first frames were lost: {:?}",
            self.late_start
        );
        assert_eq!(self.undelivered, 0);
        assert_eq!(
            self.received, self.exported,
            "every frame the gateways put arrived"
        );
        assert_eq!(sum(&self.centre, "imported", "received"), self.exported);
        assert_eq!(sum(&self.centre, "imported", "link_lost"), 0);
        assert_eq!(sum(&self.centre, "imported", "sequence_lost"), 0);
    }
}

/// Gateways replaying `per_gateway[g]` subjects each at 100 Hz through their bridges
/// to the centre for `seconds` (after 3 s of warm-up).
fn stream_hosts(hosts: &Hosts, tag: &str, per_gateway: &[u32], seconds: f64) -> Outcome {
    let dir = tempfile::tempdir().unwrap();
    let prefixes: Vec<Prefix> = (0..=per_gateway.len())
        .map(|i| Prefix::new(&format!("{tag}{i}")))
        .collect();
    let file = session(dir.path(), &prefixes[0]);
    let cfg = configs(dir.path(), hosts, per_gateway);
    let ns = |i: usize| Some(hosts.ns.0[i].as_str());
    let firsts: Vec<u32> = per_gateway
        .iter()
        .scan(1, |next, &n| {
            let first = *next;
            *next += n;
            Some(first)
        })
        .collect();

    let mut centre = Bridge::start(ns(0), &prefixes[0], &cfg[0]);
    centre.wait_ready();
    let control = Arc::new(ReaderControl::default());
    let reader = read_centre(
        Some(hosts.ns.0[0].clone()),
        prefixes[0].0.clone(),
        "centre",
        control.clone(),
    );
    wait_for("the reader", Duration::from_secs(10), || {
        control.ready.load(Ordering::Relaxed)
    });
    let mut gws: Vec<Bridge> = (1..=per_gateway.len())
        .map(|g| Bridge::start(ns(g), &prefixes[g], &cfg[g]))
        .collect();
    for g in &mut gws {
        g.wait_ready();
        wait_matched(g, &centre, 1);
    }
    let replays: Vec<Proc> = (0..per_gateway.len())
        .map(|i| {
            replay(
                ns(i + 1),
                &prefixes[i + 1],
                &file,
                firsts[i],
                per_gateway[i],
                &format!("gw{}", i + 1),
            )
        })
        .collect();
    std::thread::sleep(Duration::from_secs(3));
    let pids: Vec<u32> = std::iter::once(centre.pid())
        .chain(gws.iter().map(Bridge::pid))
        .collect();
    let cpu0: Vec<f64> = pids.iter().map(|&p| cpu_of(p)).collect();
    control.measuring.store(true, Ordering::Relaxed);
    std::thread::sleep(Duration::from_secs_f64(seconds));
    control.measuring.store(false, Ordering::Relaxed);
    let cpu: Vec<f64> = pids.iter().zip(&cpu0).map(|(&p, c0)| cpu_of(p) - c0).collect();
    drop(replays);
    std::thread::sleep(Duration::from_secs(1));
    let summaries: Vec<serde_json::Value> = gws.into_iter().map(Bridge::stop).collect();
    control.drain_and_stop(Duration::from_secs(1));
    let r = reader.join().unwrap();
    let centre = centre.stop();

    let measured =
        |first: u32, n: u32| -> u64 { r.subjects.range(first..first + n).map(|(_, s)| s.measured).sum() };
    let per_gw: Vec<u64> = (0..per_gateway.len())
        .map(|i| measured(firsts[i], per_gateway[i]))
        .collect();
    let all: u64 = per_gw.iter().sum();
    let per = |cpu: f64, frames: u64| cpu * 1e6 / frames.max(1) as f64;
    let cpu_us = std::iter::once(per(cpu[0], all))
        .chain(per_gw.iter().zip(&cpu[1..]).map(|(&f, &c)| per(c, f)))
        .collect();
    Outcome {
        subjects: r.subjects.len(),
        seconds,
        received: r.subjects.values().map(|s| s.received).sum(),
        measured: all,
        holes: r.subjects.values().flat_map(|s| &s.holes).map(|h| h.1).sum(),
        late_start: r
            .subjects
            .iter()
            .filter(|(_, s)| s.first != Some(0))
            .map(|(k, s)| (*k, s.first))
            .collect(),
        exported: summaries.iter().map(|s| sum(s, "exported", "frames")).sum(),
        undelivered: summaries.iter().map(|s| sum(s, "exported", "undelivered")).sum(),
        centre,
        latency: r.latency,
        cpu_us,
    }
}

#[test]
fn three_hosts_forward_every_frame() {
    let _one = serial();
    let Some(hosts) = hosts_or_skip("three_hosts_forward_every_frame", "a", 77) else {
        return;
    };
    const N: u32 = 100;
    let seconds = test_seconds();
    let o = stream_hosts(&hosts, "z", &[N, N], seconds);
    println!("{}", o.report("three hosts"));
    assert_eq!(o.subjects, 2 * N as usize, "subjects seen at the centre");
    o.assert_lossless();
    assert!(
        o.measured > (seconds * 100.0 * 2.0 * N as f64 * 0.95) as u64,
        "the stream ran at 100 Hz"
    );
}

/// The largest load one bridge pair forwards without loss: one gateway with
/// `ERGOSTREAM_ZENOH_STEPS` subjects in turn (default 100,200,400,600,800,1000).
#[test]
#[ignore = "a measurement: minutes of full load"]
fn step_up_the_subjects_of_one_bridge() {
    let _one = serial();
    let Some(hosts) = hosts_or_skip("step_up_the_subjects_of_one_bridge", "s", 79) else {
        return;
    };
    let steps: Vec<u32> = std::env::var("ERGOSTREAM_ZENOH_STEPS")
        .unwrap_or_else(|_| "100,200,400,600,800,1000".into())
        .split(',')
        .filter_map(|s| s.trim().parse().ok())
        .collect();
    for n in steps {
        let o = stream_hosts(&hosts, "s", &[n], test_seconds());
        let lost = o.holes + o.exported.saturating_sub(o.received) + o.undelivered;
        let rate = o.measured as f64 / o.seconds / n as f64;
        println!(
            "{} ({lost} lost, {rate:.1} frames/s per subject)",
            o.report(&format!("one bridge, {n} subjects"))
        );
    }
}

#[test]
fn a_restarted_centre_loses_only_the_outage() {
    let _one = serial();
    let Some(hosts) = hosts_or_skip("a_restarted_centre_loses_only_the_outage", "b", 78) else {
        return;
    };
    const N: u32 = 20;
    let dir = tempfile::tempdir().unwrap();
    let prefixes = [Prefix::new("rc"), Prefix::new("rg1"), Prefix::new("rg2")];
    let file = session(dir.path(), &prefixes[0]);
    let cfg = configs(dir.path(), &hosts, &[N, N]);
    let ns = |i: usize| Some(hosts.ns.0[i].as_str());

    let mut centre = Bridge::start(ns(0), &prefixes[0], &cfg[0]);
    centre.wait_ready();
    let control = Arc::new(ReaderControl::default());
    let reader = read_centre(
        Some(hosts.ns.0[0].clone()),
        prefixes[0].0.clone(),
        "centre",
        control.clone(),
    );
    wait_for("the reader", Duration::from_secs(10), || {
        control.ready.load(Ordering::Relaxed)
    });
    let mut gws: Vec<Bridge> = (1..=2)
        .map(|g| Bridge::start(ns(g), &prefixes[g], &cfg[g]))
        .collect();
    for g in &mut gws {
        g.wait_ready();
        wait_matched(g, &centre, 1);
    }
    let replays: Vec<Proc> = (1..=2u32)
        .map(|g| {
            replay(
                ns(g as usize),
                &prefixes[g as usize],
                &file,
                1 + (g - 1) * N,
                N,
                &format!("gw{g}"),
            )
        })
        .collect();
    std::thread::sleep(Duration::from_secs(3));
    // SIGKILL: no goodbye to the peers.
    drop(centre.proc);
    let killed = Instant::now();
    std::thread::sleep(Duration::from_secs(5));
    let mut centre = Bridge::start(ns(0), &prefixes[0], &cfg[0]);
    centre.wait_ready();
    for g in &gws {
        wait_matched(g, &centre, 2);
    }
    let outage = killed.elapsed();
    std::thread::sleep(Duration::from_secs(4));
    drop(replays);
    std::thread::sleep(Duration::from_secs(1));
    let summaries: Vec<serde_json::Value> = gws.into_iter().map(Bridge::stop).collect();
    control.drain_and_stop(Duration::from_secs(1));
    let r = reader.join().unwrap();
    let centre_summary = centre.stop();

    assert_eq!(r.subjects.len(), 2 * N as usize);
    let missing: u64 = r.subjects.values().flat_map(|s| &s.holes).map(|h| h.1).sum();
    let undelivered: u64 = summaries.iter().map(|s| sum(s, "exported", "undelivered")).sum();
    let exported: u64 = summaries.iter().map(|s| sum(s, "exported", "frames")).sum();
    let received: u64 = r.subjects.values().map(|s| s.received).sum();
    let per_subject: Vec<u64> = r
        .subjects
        .values()
        .map(|s| s.holes.iter().map(|h| h.1).sum())
        .collect();
    println!(
        "restart: centre bridge down {:.2} s (killed, 5 s, restarted, reconnected); {} subjects; \
         missing at the centre {missing} frames ({:?} per subject), sent during the outage \
         (undelivered at the gateways) {undelivered}; {} gaps logged by the restarted bridge",
        outage.as_secs_f64(),
        r.subjects.len(),
        (per_subject.iter().min(), per_subject.iter().max()),
        sum(&centre_summary, "imported", "link_lost") + sum(&centre_summary, "imported", "sequence_lost"),
    );
    for (subject, s) in &r.subjects {
        assert_eq!(s.first, Some(0), "subject {subject}: start lost");
        assert_eq!(
            s.holes.len(),
            1,
            "subject {subject}: one gap, the outage: {:?}",
            s.holes
        );
        assert!(
            s.holes[0].1 >= 500,
            "subject {subject}: the 5 s outage: {:?}",
            s.holes
        );
        assert_eq!(s.received + s.holes[0].1, s.last + 1, "subject {subject}");
    }
    // Frames put while the centre was away are the ones missing, and those the killed
    // bridge had taken from the link but not yet published, or that were on the wire:
    // up to 50 ms of the stream (5 frames per subject; measured 0.5 in a release build,
    // 3.5 in a debug build beside a compiler).
    let slack = 5 * r.subjects.len() as u64;
    assert!(
        missing.abs_diff(undelivered) <= slack,
        "missing {missing}, undelivered {undelivered}"
    );
    assert!(
        exported.abs_diff(received + undelivered) <= slack,
        "put {exported}, received {received}, undelivered {undelivered}"
    );
    assert_eq!(sum(&centre_summary, "imported", "link_lost"), 0);
    assert_eq!(sum(&centre_summary, "imported", "sequence_lost"), 0);
}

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
    let bytes = ergostream::bridge::zenoh::wire::as_bytes(&frame).to_vec();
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
