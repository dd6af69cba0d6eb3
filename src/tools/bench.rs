//! `bench service`: the service under load, as a user runs it. Per subject count N: a
//! session fanned out as N subjects (`replay --fan-out N --stamp-at-send`, on a gateway's
//! stream or on each subject's topics), the service (`run` for subjects 1..N, from the
//! same gateway or topics) and one subscriber of every subject's loads (this process),
//! each its own process on this host. Reported: the service's idle cost before the
//! stream, CPU per subject-frame of each process (from `/proc/<pid>/stat`, and the
//! generator's own count), frames lost on the way, end-to-end latency (IMU frame sent →
//! its loads received), resident memory; and, measured in this process in the same
//! run, the pipeline's own CPU per frame on the same session, to which the service's
//! cost is compared.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use ergostream_proto::{JointFrame, LoadFrame, Topic};
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetAttachmentId;

use crate::ipc::{GatewaySubscriber, IpcError, IpcFrameError, IpcSettings, IpcSetupError, StreamSubscriber};
use crate::support::clock::{monotonic_ns, process_cpu_s};

/// What to run.
#[derive(Debug, Clone)]
pub struct BenchConfig {
    /// The `ergostream` binary to start the generator and the service from.
    pub exe: PathBuf,
    pub subject_counts: Vec<u32>,
    /// Seconds of streaming per subject count (after the session's still N-pose).
    pub duration_s: f64,
    /// Shared-memory prefix; each subject count adds its own suffix.
    pub prefix: String,
    /// Folder for the session and configurations.
    pub work_dir: PathBuf,
    /// Stream through a gateway (many subjects per sample) instead of per-subject
    /// topics.
    pub gateway: bool,
}

/// Seconds the service runs idle (subjects configured, no source) before the stream.
pub const IDLE_S: f64 = 5.0;
/// Gateway name the bench streams through.
const GATEWAY: &str = "bench";
/// Longest session the generator replays, s; a longer stream replays it in a loop
/// (`replay --loop`, sequence numbers and times continuing). A real source holds no
/// recording: a ten-minute session (165 MB at 1 000 subjects) read through at 100 Hz
/// would take a share of the host's shared cache from the service that no suit takes.
pub const GENERATOR_SESSION_S: f64 = 60.0;

/// One subject count's figures.
#[derive(Debug, Clone, Default)]
pub struct BenchRow {
    pub subjects: u32,
    /// Service CPU with no source, share of one core.
    pub idle_core_share: f64,
    /// IMU frames the generator sent, the service received and the loads received.
    pub sent: u64,
    pub service_received: u64,
    pub service_outputs: u64,
    pub loads_received: u64,
    /// CPU per subject-frame, µs.
    pub generator_us: f64,
    pub service_us: f64,
    pub subscriber_us: f64,
    /// IMU frame sent → loads received, µs.
    pub latency_p50_us: f64,
    pub latency_p99_us: f64,
    pub latency_max_us: f64,
    /// Peak resident memory, MB.
    pub generator_mb: f64,
    pub service_mb: f64,
    pub subscriber_mb: f64,
    /// The pipeline's own CPU per frame, µs, measured in this process before the stream.
    pub pipeline_us: f64,
    /// Seconds of the stream (from the subscriber's first loads frame) with frames later
    /// than [`LATE_US`]: (second, late frames, largest latency in µs).
    pub late_seconds: Vec<(u32, u64, u64)>,
}

/// Why a bench could not run.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error("starting `{what}`")]
    Start {
        what: String,
        #[source]
        source: std::io::Error,
    },
    #[error("`{what}` failed: {log}")]
    Failed { what: String, log: String },
    #[error("{0}")]
    Timeout(String),
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error("{file}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
}

/// A child with its standard error collected.
struct Started {
    child: Child,
    log: Arc<Mutex<Vec<String>>>,
}

impl Drop for Started {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn start(exe: &Path, prefix: &str, args: &[&str]) -> Result<Started, BenchError> {
    let mut child = Command::new(exe)
        .args(args)
        .env(crate::ipc::PREFIX_ENV, prefix)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|source| BenchError::Start {
            what: args.join(" "),
            source,
        })?;
    let log = Arc::new(Mutex::new(Vec::new()));
    if let Some(err) = child.stderr.take() {
        let sink = log.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(err).lines().map_while(Result::ok) {
                if let Ok(mut l) = sink.lock() {
                    l.push(line);
                }
            }
        });
    }
    Ok(Started { child, log })
}

/// User + system CPU time of `pid`, s; 0 once it is gone.
pub fn cpu_of(pid: u32) -> f64 {
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
        return 0.0;
    };
    let Some(rest) = stat.rfind(')').map(|i| &stat[i + 2..]) else {
        return 0.0;
    };
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    // SAFETY: sysconf with a valid name.
    (ticks(11) + ticks(12)) / unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64
}

/// Peak resident memory of `pid` (`self` for this process), MB; 0 once it is gone.
pub fn peak_rss_mb(pid: &str) -> f64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1).and_then(|k| k.parse::<f64>().ok()))
        })
        .map_or(0.0, |kb| kb / 1024.0)
}

fn wait_for(what: &str, timeout: Duration, mut done: impl FnMut() -> bool) -> Result<(), BenchError> {
    let start = Instant::now();
    while !done() {
        if start.elapsed() > timeout {
            return Err(BenchError::Timeout(format!("timed out waiting for {what}")));
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    Ok(())
}

/// Latencies up to this are counted in 1 µs bins; longer ones in the last bin.
const LATENCY_BINS_US: usize = 1_000_000;

/// Latencies counted in 1 µs bins (frame timestamp → receipt, one clock).
#[derive(Debug, Clone)]
pub struct LatencyHistogram {
    pub frames: u64,
    bins_us: Vec<u32>,
    pub max_ns: u64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        LatencyHistogram {
            frames: 0,
            bins_us: vec![0; LATENCY_BINS_US + 1],
            max_ns: 0,
        }
    }
}

impl LatencyHistogram {
    pub fn add_ns(&mut self, ns: u64) {
        self.frames += 1;
        self.max_ns = self.max_ns.max(ns);
        self.bins_us[((ns / 1000) as usize).min(LATENCY_BINS_US)] += 1;
    }

    /// The latency below which share `p` of the frames were, µs.
    pub fn percentile_us(&self, p: f64) -> f64 {
        let target = (self.frames as f64 * p).ceil().max(1.0) as u64;
        let mut seen = 0u64;
        for (us, &n) in self.bins_us.iter().enumerate() {
            seen += u64::from(n);
            if seen >= target {
                return us as f64;
            }
        }
        0.0
    }
}

/// Latency above which a frame counts as late in [`BenchRow::late_seconds`], µs.
pub const LATE_US: u64 = 2_000;

/// What the loads subscriber saw.
struct Received {
    frames: u64,
    latency: LatencyHistogram,
    /// Receipt time of the first frame, ns.
    first_ns: Option<u64>,
    /// Per second of the stream from the first frame: frames later than [`LATE_US`], and
    /// the largest latency, µs.
    seconds: Vec<(u64, u64)>,
}

impl Received {
    fn new() -> Self {
        Received {
            frames: 0,
            latency: LatencyHistogram::default(),
            first_ns: None,
            seconds: Vec::with_capacity(4_000),
        }
    }

    fn add(&mut self, loads: &LoadFrame) {
        self.frames += 1;
        let now_ns = monotonic_ns();
        let ns = now_ns.saturating_sub(loads.timestamp_ns);
        self.latency.add_ns(ns);
        let second = ((now_ns - *self.first_ns.get_or_insert(now_ns)) / 1_000_000_000) as usize;
        if second >= self.seconds.len() {
            self.seconds.resize(second + 1, (0, 0));
        }
        let (late, max_us) = &mut self.seconds[second];
        *late += u64::from(ns / 1000 > LATE_US);
        *max_us = (*max_us).max(ns / 1000);
    }

    /// The seconds with a late frame: (second from the first frame, late frames, largest
    /// latency in µs).
    fn late_seconds(&self) -> Vec<(u32, u64, u64)> {
        self.seconds
            .iter()
            .enumerate()
            .filter(|(_, (late, _))| *late > 0)
            .map(|(s, &(late, max_us))| (s as u32, late, max_us))
            .collect()
    }
}

/// Subscribes to every subject's loads (the gateway's stream, or each subject's topic
/// on one WaitSet) until `stop`; signals `ready`.
fn subscribe_all(
    settings: &IpcSettings,
    subjects: u32,
    gateway: bool,
    ready: &AtomicBool,
    stop: &AtomicBool,
) -> Result<Received, IpcError> {
    let node = settings.node(&format!("ergostream-bench-{}", std::process::id()))?;
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(IpcSetupError::WaitSet)?;
    let mut r = Received::new();
    let wait = |on_wake: &mut dyn FnMut(WaitSetAttachmentId<ipc::Service>) -> CallbackProgression| {
        waitset
            .wait_and_process_once_with_timeout(on_wake, Duration::from_millis(100))
            .map(drop)
            .map_err(IpcFrameError::Wait)
    };
    if gateway {
        let sub = GatewaySubscriber::<LoadFrame>::new(&node, Topic::Loads, GATEWAY)?;
        let _guard = waitset
            .attach_notification(&sub.listener)
            .map_err(IpcSetupError::Attach)?;
        ready.store(true, Ordering::Relaxed);
        while !stop.load(Ordering::Relaxed) {
            wait(&mut |_| CallbackProgression::Continue)?;
            // After a notification or the timeout alike: a reader that relied on every
            // notification reaching it would stall if one did not.
            sub.drain_events();
            while let Some(slice) = sub.receive()? {
                slice.values().iter().for_each(|l| r.add(l));
            }
        }
        return Ok(r);
    }
    let subs = (1..=subjects)
        .map(|s| StreamSubscriber::<LoadFrame>::new(&node, Topic::Loads, s))
        .collect::<Result<Vec<_>, _>>()?;
    let mut guards = Vec::with_capacity(subs.len());
    let mut index = ahash::AHashMap::new();
    for (i, s) in subs.iter().enumerate() {
        let g = waitset
            .attach_notification(&s.listener)
            .map_err(IpcSetupError::Attach)?;
        index.insert(WaitSetAttachmentId::from_guard(&g), i);
        guards.push(g);
    }
    ready.store(true, Ordering::Relaxed);
    while !stop.load(Ordering::Relaxed) {
        wait(&mut |id| {
            if let Some(&i) = index.get(&id) {
                let s = &subs[i];
                s.drain_events();
                while let Ok(Some(l)) = s.receive() {
                    r.add(&l);
                }
            }
            CallbackProgression::Continue
        })?;
    }
    Ok(r)
}

/// Frames of the pipeline reference before it is measured (20 s at 100 Hz).
const WARM_UP_FRAMES: usize = 2_000;

/// The pipeline's CPU per frame, µs, on `session`'s frames (after [`WARM_UP_FRAMES`],
/// for about `seconds`; passes repeated with sequence and times shifted), with the service's default configuration
/// and the copy into the wire frames: what `cargo bench --bench pipeline` measures, for
/// `subjects` pipelines fed in turn in one thread (the working set of a service with as
/// many subjects, without any IPC), each subject's frames taken from another point of
/// the session as `replay --fan-out` sends them.
fn pipeline_cost_us(session: &Path, subjects: usize, seconds: f64) -> Result<f64, BenchError> {
    let fail = |what: String| BenchError::Failed {
        what: "the pipeline reference".into(),
        log: what,
    };
    let recorded = crate::ergo::reader::read(session).map_err(|e| fail(e.to_string()))?;
    let model = crate::model::spec::BodySpec::default()
        .build()
        .map_err(|e| fail(e.to_string()))?;
    let mut pipelines =
        crate::pipeline::SubjectPipeline::many(&model, crate::pipeline::PipelineConfig::default(), subjects)
            .map_err(|e| fail(e.to_string()))?;
    let (mut joints, mut loads) = (JointFrame::default(), LoadFrame::default());
    let mut data = crate::dynamics::Data::new(&model);
    let frames = &recorded.frames;
    let (span_seq, span_ns) = (
        frames.last().map_or(1, |f| f.sequence + 1),
        frames.last().map_or(1, |f| f.timestamp_ns + 10_000_000),
    );
    let len = frames.len();
    // Every subject's pipeline is stepped through the first 20 s (each calibrates at
    // its still N-pose) before the measured frames: the service's steady state.
    let warm_up = len.min(WARM_UP_FRAMES);
    let (mut start, mut done) = (0.0, 0u64);
    for k in 0usize.. {
        if k == warm_up {
            (start, done) = (process_cpu_s(), 0);
        }
        let (pass, i) = ((k / len) as u64, k % len);
        let mut g = frames[i];
        g.sequence += pass * span_seq;
        g.timestamp_ns += pass * span_ns;
        // Each subject at another point of the session, as `replay --fan-out` sends.
        for (j, p) in pipelines.iter_mut().enumerate() {
            let from = &frames[(i + j * len / subjects) % len];
            g.samples = from.samples;
            g.valid_mask = from.valid_mask;
            p.process(&model, &g, &mut data)
                .map_err(|e| fail(e.to_string()))?;
            crate::service::fill_outputs(&model, p, &data, &g, &mut joints, &mut loads);
        }
        done += subjects as u64;
        if k >= warm_up && process_cpu_s() - start >= seconds {
            break;
        }
    }
    Ok((process_cpu_s() - start) * 1e6 / done.max(1) as f64)
}

/// Sums a count over the service's per-subject exit lines (`subject 3: 1998 frames
/// received, 0 skipped, 1898 outputs, ...`): `field` is the word after the number.
fn sum_of(log: &[String], field: &str) -> u64 {
    log.iter()
        .filter(|l| l.contains("frames received"))
        .filter_map(|l| {
            let before = l.split(&format!(" {field}")).next()?;
            before.rsplit([' ', ':']).next()?.parse::<u64>().ok()
        })
        .sum()
}

/// Runs the bench for every subject count in turn, calling `row` after each.
pub fn run(config: &BenchConfig, mut row: impl FnMut(&BenchRow)) -> Result<Vec<BenchRow>, BenchError> {
    let io = |file: &Path| {
        let file = file.display().to_string();
        move |source| BenchError::Io { file, source }
    };
    let session = config.work_dir.join("bench.ergo");
    let s = session.display().to_string();
    // The paper tasks' 2 s still N-pose first, then the stream measured.
    let looped = config.duration_s > GENERATOR_SESSION_S;
    let stream_s = config.duration_s + 3.0;
    let duration = format!("{}", config.duration_s.min(GENERATOR_SESSION_S) + 3.0);
    let sim = [
        "simulate",
        "--task",
        "paper-tasks",
        "--duration",
        &duration,
        "--noise",
        "none",
        "--fast",
        "--force",
        "--out",
        &s,
    ];
    let mut made = start(&config.exe, &config.prefix, &sim)?;
    let status = made.child.wait().map_err(io(&session))?;
    if !status.success() {
        let log = made.log.lock().map(|l| l.join("\n")).unwrap_or_default();
        return Err(BenchError::Failed {
            what: "simulate".into(),
            log,
        });
    }
    let mut rows = Vec::new();
    for &n in &config.subject_counts {
        let pipeline_us = pipeline_cost_us(&session, n as usize, 3.0)?;
        let prefix = format!("{}{n}_", config.prefix);
        let cfg = config.work_dir.join(format!("service-{n}.toml"));
        let list: Vec<String> = (1..=n).map(|s| s.to_string()).collect();
        let gateway = if config.gateway {
            format!("gateway = \"{GATEWAY}\"\n")
        } else {
            String::new()
        };
        std::fs::write(&cfg, format!("subjects = [{}]\n{gateway}", list.join(", "))).map_err(io(&cfg))?;
        let c = cfg.display().to_string();
        let mut service = start(&config.exe, &prefix, &["run", "--config", &c])?;
        let serving = || {
            service.log.lock().map_or(0, |l| {
                l.iter()
                    .filter(|l| l.contains("waiting for a still N-pose to calibrate"))
                    .count()
            })
        };
        wait_for(
            "the service's subjects",
            Duration::from_secs(60 + u64::from(n) / 10),
            || serving() >= n as usize,
        )?;
        let idle0 = cpu_of(service.child.id());
        std::thread::sleep(Duration::from_secs_f64(IDLE_S));
        let idle_core_share = (cpu_of(service.child.id()) - idle0) / IDLE_S;
        let settings = IpcSettings::new(None, Some(&prefix))?;
        let (ready, stop) = (Arc::new(AtomicBool::new(false)), Arc::new(AtomicBool::new(false)));
        let subscriber = {
            let (ready, stop, gateway) = (ready.clone(), stop.clone(), config.gateway);
            std::thread::spawn(move || subscribe_all(&settings, n, gateway, &ready, &stop))
        };
        wait_for("the subscriber", Duration::from_secs(60), || {
            ready.load(Ordering::Relaxed)
        })?;
        let (service_cpu0, own_cpu0) = (cpu_of(service.child.id()), process_cpu_s());
        let fan = n.to_string();
        let mut replay = vec![
            "replay",
            &s,
            "--fan-out",
            &fan,
            "--subject",
            "1",
            "--stamp-at-send",
        ];
        if config.gateway {
            replay.extend(["--gateway", GATEWAY]);
        }
        if looped {
            replay.push("--loop");
        }
        let mut generator = start(&config.exe, &prefix, &replay)?;
        let mut generator_mb = 0.0f64;
        let gen_pid = generator.child.id().to_string();
        let (streaming, mut interrupted) = (Instant::now(), false);
        while generator.child.try_wait().map_err(io(&session))?.is_none() {
            generator_mb = generator_mb.max(peak_rss_mb(&gen_pid));
            if looped && !interrupted && streaming.elapsed().as_secs_f64() >= stream_s {
                // SAFETY: kill(2) on our own child's pid; replay stops at SIGINT and
                // reports what it sent.
                unsafe { libc::kill(generator.child.id() as libc::pid_t, libc::SIGINT) };
                interrupted = true;
            }
            std::thread::sleep(Duration::from_millis(200));
        }
        std::thread::sleep(Duration::from_millis(500));
        let service_cpu = cpu_of(service.child.id()) - service_cpu0;
        stop.store(true, Ordering::Relaxed);
        let received = subscriber
            .join()
            .map_err(|_| BenchError::Timeout("the subscriber thread panicked".into()))??;
        let own_cpu = process_cpu_s() - own_cpu0;
        let service_mb = peak_rss_mb(&service.child.id().to_string());
        // SAFETY: kill(2) on our own child's pid.
        unsafe { libc::kill(service.child.id() as libc::pid_t, libc::SIGTERM) };
        let _ = service.child.wait();
        let gen_log = generator.log.lock().map(|l| l.clone()).unwrap_or_default();
        let service_log = service.log.lock().map(|l| l.clone()).unwrap_or_default();
        let sent: u64 = gen_log
            .iter()
            .find_map(|l| l.strip_prefix("replayed ")?.split(' ').next()?.parse().ok())
            .unwrap_or(0);
        let generator_us = gen_log
            .iter()
            .find_map(|l| l.split(" frames (").nth(1)?.split(' ').next()?.parse().ok())
            .unwrap_or(f64::NAN);
        let per = |cpu: f64| cpu * 1e6 / sent.max(1) as f64;
        let r = BenchRow {
            subjects: n,
            idle_core_share,
            sent,
            service_received: sum_of(&service_log, "frames received"),
            service_outputs: sum_of(&service_log, "outputs"),
            loads_received: received.frames,
            generator_us,
            service_us: per(service_cpu),
            subscriber_us: per(own_cpu),
            latency_p50_us: received.latency.percentile_us(0.5),
            latency_p99_us: received.latency.percentile_us(0.99),
            latency_max_us: received.latency.max_ns as f64 * 1e-3,
            generator_mb,
            service_mb,
            subscriber_mb: peak_rss_mb("self"),
            pipeline_us,
            late_seconds: received.late_seconds(),
        };
        row(&r);
        rows.push(r);
    }
    Ok(rows)
}

crate::ipc::ipc_error_from!(BenchError);
