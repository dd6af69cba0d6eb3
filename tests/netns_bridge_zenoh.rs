//! `bridge zenoh` between hosts: three "hosts" on this machine (network namespaces
//! joined by veth links, each with its own iceoryx2 prefix, so Zenoh is the only path
//! between them): two gateways each replaying 100 subjects at 100 Hz, one centre
//! receiving them; the centre's bridge killed and restarted. (Peers refused, on the
//! loopback: bridge_zenoh.rs.)
//!
//! Needs root and `ip netns`; where the machine does not allow them the tests print why
//! and pass as skipped. `ERGOSTREAM_ZENOH_TEST_SECONDS` sets the three-host test's
//! measured time (default 20 s).

mod common;

use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use common::procs::{wait_for, Prefix, Proc};
use common::zenoh::{
    ip, read_centre, replay, serial, session, sum, Bridge, Namespaces, ReaderControl, USERS,
};
use ergostream::tools::bench::{cpu_of, LatencyHistogram};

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
