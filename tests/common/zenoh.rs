//! Bridges of `bridge zenoh` and a reader of the centre's gateway, shared by its
//! loopback tests (bridge_zenoh.rs) and its network-namespace tests
//! (netns_bridge_zenoh.rs).

use std::collections::BTreeMap;
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use ergostream::ipc::{GatewaySubscriber, IpcSettings};
use ergostream::support::clock::monotonic_ns;
use ergostream::tools::bench::LatencyHistogram;
use ergostream_proto::{ImuFrame, Topic};
use iceoryx2::prelude::*;

use super::procs::{sigterm, spawn_collecting, wait_exit, Lines, Prefix, Proc};

/// The tests here load the machine; one at a time.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

pub fn serial() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

/// `ergostream args` in namespace `ns` (none: this one) with iceoryx2 prefix `prefix`.
pub fn ergostream_in(ns: Option<&str>, prefix: &Prefix, args: &[&str]) -> Command {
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
pub fn session(dir: &Path, prefix: &Prefix) -> PathBuf {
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

pub fn replay(ns: Option<&str>, prefix: &Prefix, file: &Path, first: u32, n: u32, gateway: &str) -> Proc {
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

pub struct Bridge {
    pub proc: Proc,
    pub out: Lines,
    pub err: Lines,
}

impl Bridge {
    pub fn start(ns: Option<&str>, prefix: &Prefix, config: &Path) -> Self {
        let (proc, out, err) = spawn_collecting(&mut ergostream_in(
            ns,
            prefix,
            &["bridge", "zenoh", "--config", config.to_str().unwrap()],
        ));
        Bridge { proc, out, err }
    }

    pub fn count(&self, needle: &str) -> usize {
        self.err
            .lock()
            .unwrap()
            .iter()
            .filter(|l| l.contains(needle))
            .count()
    }

    pub fn wait_ready(&mut self) {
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

    pub fn log(&self) -> String {
        self.err.lock().unwrap().join("\n")
    }

    /// Stops it (SIGTERM) and returns its summary.
    pub fn stop(mut self) -> serde_json::Value {
        sigterm(&self.proc);
        let status = wait_exit(&mut self.proc, Duration::from_secs(20));
        assert!(status.success(), "bridge failed: {}", self.log());
        std::thread::sleep(Duration::from_millis(100));
        let out = self.out.lock().unwrap();
        let line = out.last().unwrap_or_else(|| panic!("no summary: {}", self.log()));
        serde_json::from_str(line).unwrap()
    }

    pub fn pid(&self) -> u32 {
        self.proc.0.id()
    }
}

pub fn sum(summary: &serde_json::Value, side: &str, field: &str) -> u64 {
    summary[side]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t[field].as_u64().unwrap())
        .sum()
}

/// What the centre's reader saw of one subject.
#[derive(Debug, Default, Clone)]
pub struct Seen {
    pub first: Option<u64>,
    pub last: u64,
    pub received: u64,
    /// Missing runs: (first missing sequence, how many).
    pub holes: Vec<(u64, u64)>,
    /// Received while measuring.
    pub measured: u64,
}

#[derive(Debug, Default)]
pub struct Reader {
    pub subjects: BTreeMap<u32, Seen>,
    pub latency: LatencyHistogram,
}

/// Moves the calling thread into namespace `ns`.
pub fn enter(ns: &str) {
    let f = std::fs::File::open(format!("/run/netns/{ns}")).unwrap();
    // SAFETY: setns(2) on a namespace file we opened; affects this thread only.
    let r = unsafe { libc::setns(f.as_raw_fd(), libc::CLONE_NEWNET) };
    assert_eq!(r, 0, "setns: {}", std::io::Error::last_os_error());
}

/// How the test steers the centre's reader.
#[derive(Default)]
pub struct ReaderControl {
    pub ready: AtomicBool,
    pub measuring: AtomicBool,
    pub stop: AtomicBool,
    pub received: AtomicU64,
}

impl ReaderControl {
    /// Waits until no frame arrived for `quiet` (the stream drained), then stops it.
    pub fn drain_and_stop(&self, quiet: Duration) {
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
pub fn read_centre(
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

pub const USERS: &str = "gw1:gw1-secret\ngw2:gw2-secret\ncentre:centre-secret\n";

/// Runs `ip args`; its error names the command and what `ip` printed.
pub fn ip(args: &[&str]) -> Result<(), String> {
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
pub struct Namespaces(pub Vec<String>);

impl Drop for Namespaces {
    fn drop(&mut self) {
        for n in &self.0 {
            let _ = ip(&["netns", "del", n]);
        }
    }
}
